#pragma once
// The synthetic drone world of depthmot-synth: a flat textured ground with a road grid, a pinhole camera
// flying a smooth 6-DoF trajectory (with optional sudden jerks; or, with `street`, moving at eye height
// beside a road), and road users moving on the ground: cuboid cars, vans, trucks and buses, and
// pedestrians drawn as walking bodies inside their cuboid. Everything is a deterministic function of the
// options and the seed; rendering lives in train/synth/render.h. Eigen only (no OpenCV).
//
// World frame: X east, Y north, Z up, metres; the ground is the plane Z = 0.
// Camera frame (OpenCV): x right, y down, z forward, metres. A pose is camera-to-world:
// X_world = R X_cam + t (t = camera centre in the world).
// Image coordinates are continuous: pixel (col, row) covers [col, col + 1) x [row, row + 1), its centre
// is (col + 0.5, row + 0.5); K maps camera points to these coordinates (default cx = W / 2, cy = H / 2).
// Road grid: roads along X (east-west) at Y = k * road_spacing_y and roads along Y (north-south) at
// X = k * road_spacing_x for every integer k; each road has 2 lanes per direction (kLaneWidth each,
// driving on the right) and a sidewalk on both sides.
// Motion: vehicles drive straight along their lane (they do not turn); all vehicles of one lane share its
// speed (6-13 m/s) plus their own small speed oscillation (<= 1 m), and are spaced so that vehicles of a
// lane never overlap; crossing traffic may pass through each other inside intersections. Pedestrians walk
// along a sidewalk (0.7-1.6 m/s, or stand still) with a sinusoidal sideways wander; they may overlap.
// A walking pedestrian's cuboid is 1.5 times as long (along its heading) as it is wide, room for the
// stride; a standing one's is square.
// Each object is placed where a random pixel of a random frame sees the ground (snapped to the nearest
// lane or sidewalk), so most objects enter and leave the view during the sequence. Placement uses the
// jerk-free trajectory: the jerk options change the camera only.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace depthmot::train::synth {

inline constexpr double kLaneWidth = 3.5;                 // m
inline constexpr double kRoadHalfWidth = 2 * kLaneWidth;  // m, centre line to road edge
inline constexpr double kSidewalkWidth = 3.0;             // m, beyond the road edge
inline constexpr double kStride = 1.4;                    // m walked per walking cycle (two steps)

/// Object classes with VisDrone category numbers.
enum class ObjectClass { kPedestrian = 1, kCar = 4, kVan = 5, kTruck = 6, kBus = 9 };
/// The VisDrone category of a class (1 pedestrian, 4 car, 5 van, 6 truck, 9 bus).
inline int visdrone_category(ObjectClass c) {
  return static_cast<int>(c);
}
/// "pedestrian", "car", "van", "truck", "bus".
const char* class_name(ObjectClass c);

/// Pinhole intrinsics in pixels (see the image convention above).
struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Eigen::Matrix3d matrix() const;
};

/// Camera-to-world rigid transform (X_world = rotation * X_cam + translation).
struct Pose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  /// [R | t], 3x4, row-major when read row by row.
  Eigen::Matrix<double, 3, 4> matrix() const;
};

/// Camera orientation from heading (yaw, radians counter-clockwise from +X), depression (pitch, radians
/// below the horizon, > 0 looks down) and roll (radians, about the optical axis, clockwise in the image
/// for > 0). Returns the camera-to-world rotation, columns = camera x, y, z axes in world coordinates.
Eigen::Matrix3d look_rotation(double yaw, double pitch, double roll);

/// One object at one frame: a cuboid standing on the ground.
struct ObjectState {
  int id = 0;  // 1-based, unique per sequence
  ObjectClass cls = ObjectClass::kCar;
  double x = 0, y = 0;                       // world position of the centre of the cuboid's bottom face, m
  double heading = 0;                        // radians counter-clockwise from +X (the object's length axis)
  double length = 0, width = 0, height = 0;  // m, along heading / across / up
  uint32_t look = 0;                         // colour and texture seed
  /// Pedestrians only: the walking cycle's phase (radians; one cycle is kStride m walked) and its
  /// amplitude (0 standing still, 1 walking). The body inside the cuboid is drawn from them (render.h).
  double gait_phase = 0, gait_amplitude = 0;
  /// Object-to-world transform: object frame origin at (x, y, 0), x forward (heading), y left, z up; the
  /// cuboid is [-length/2, length/2] x [-width/2, width/2] x [0, height] in it.
  Eigen::Matrix3d rotation() const;
  /// The 8 corners in world coordinates (bit 0: +length, bit 1: +width, bit 2: top).
  std::vector<Eigen::Vector3d> corners() const;
};

/// A user image spread over a ground rectangle (RGB8, row-major H x W x 3; image row 0 at north = y1,
/// column 0 at west = x0). Outside the rectangle the procedural ground is drawn.
struct GroundImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // world extent, m
};

struct WorldOptions {
  uint64_t seed = 0;
  int width = 960, height = 540;  // image size, pixels
  int frames = 100;
  double fps = 30;
  int objects = 40;  // road users placed along the flight (most of them pass through the view)
  double pedestrian_fraction = 0.35;
  double speed = 6;               // camera forward speed, m/s
  double altitude = 40;           // mean camera height above the ground, m
  double pitch_deg = 50;          // mean depression angle of the optical axis below the horizon
  double hfov_deg = 70;           // horizontal field of view (fy = fx: square pixels)
  double yaw_amplitude_deg = 12;  // slow heading oscillation
  bool street = false;      // the camera stands 1.5 m beyond a sidewalk of the road along X at Y = 0, moves
                            // along the road (east or west) and looks 35 degrees off it, across the road
  double jerk = 0;          // jerk size: rotation impulses up to `jerk` degrees about each axis and
                            // translation impulses up to 0.25 * jerk m per axis; 0 = none
  double jerk_rate = 0.05;  // probability that a frame (from frame 2 on) starts a jerk
  double road_spacing_x = 90, road_spacing_y = 70;  // m
  bool has_ground_image = false;
  GroundImage ground_image;          // used when has_ground_image; an all-zero extent is replaced by a square
  double ground_image_extent = 300;  // of this width (m) centred on the flight's mean ground point
};

/// A generated sequence: per-frame camera poses and object states (frame index 0 = frame number 1).
struct World {
  WorldOptions options;
  Intrinsics intrinsics;
  std::vector<Pose> poses;                        // one per frame
  std::vector<std::vector<ObjectState>> objects;  // per frame: every object of the sequence
  std::vector<int> jerk_frames;                   // 1-based frame numbers where a jerk starts
  int frames() const { return static_cast<int>(poses.size()); }
};

/// Builds the world of `options`. Throws std::invalid_argument ("[make_world] expected ..., got ...") for
/// non-positive sizes / frames / fps, negative objects / jerk, altitude <= 1, pitch outside (0, 90),
/// hfov outside (1, 170), rates outside [0, 1], or a ground image whose buffer does not match its size.
World make_world(const WorldOptions& options);

/// Intrinsics for an image size and horizontal field of view (degrees): fx = fy = W / (2 tan(hfov / 2)),
/// cx = W / 2, cy = H / 2.
Intrinsics intrinsics_for(int width, int height, double hfov_deg);

/// Ground colour (RGB in [0, 1]) at world point (x, y), with texture details finer than `footprint` (m,
/// the size of a pixel on the ground) faded out to limit aliasing.
Eigen::Vector3f ground_color(const WorldOptions& options, double x, double y, double footprint);

/// 32-bit integer hash (deterministic, platform independent).
uint32_t hash32(uint32_t a, uint32_t b = 0, uint32_t c = 0);

}  // namespace depthmot::train::synth
