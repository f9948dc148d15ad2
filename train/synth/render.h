#pragma once
// Renderer of the synthetic drone world (train/synth/world.h): ground by exact ray-plane intersection,
// vehicles by exact ray-box intersection, pedestrians by exact ray intersection with the ellipsoids and
// capsules of a walking body inside their cuboid, with a z-buffer, and VisDrone-style annotations (the
// boxes bound the cuboid, as annotators' boxes bound a person's whole stride). Rows are rendered
// in parallel (OpenMP); the output does not depend on the number of threads. Eigen only (no OpenCV).
//
// Buffers are row-major, H x W (x 3 for RGB); pixel (col, row) samples the ray through its centre
// (col + 0.5, row + 0.5) (see the image convention in world.h).
#include <array>
#include <cstdint>
#include <vector>

#include "train/dataset.h"
#include "train/synth/world.h"

namespace depthmot::train::synth {

/// Visibility facts of one object in one frame.
struct ObjectView {
  int id = 0;
  ObjectClass cls = ObjectClass::kCar;
  int64_t visible_pixels = 0;  // pixels where the object is the nearest surface (its instance pixels)
  int64_t alone_pixels = 0;    // in-image pixels the object covers when rendered alone
  double occluded = 0;         // 1 - visible / alone (0 when alone_pixels == 0)
  double truncated = 0;        // area fraction of the projected silhouette outside the image
  /// Bounding rectangle of the projected cuboid (its 8 corners; the part in front of the near plane when
  /// the cuboid crosses it), continuous pixels, not clipped to the image.
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

/// One rendered frame.
struct Frame {
  int frame = 0;  // 1-based frame number
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;       // H x W x 3, sRGB-ish 8-bit
  std::vector<float> depth;       // H x W, camera-frame z in metres (not the ray length); 0 = sky
  std::vector<int32_t> instance;  // H x W, object id of the nearest surface, 0 = ground / sky
  Pose pose;                      // camera-to-world
  Intrinsics intrinsics;
  std::vector<ObjectView> views;  // objects whose projection reaches the image (alone_pixels > 0), by id
  /// VisDrone annotations of the objects with visible pixels, ascending id: tlwh = the view's rectangle
  /// clipped to [0, W] x [0, H]; cls = VisDrone category; score 1; truncation_level(truncated);
  /// occlusion_level(occluded); visibility_pct = round(100 * visible / alone).
  std::vector<Annotation> annotations;
};

/// One part of a pedestrian's body in its object frame (world.h: x forward, y left, z up): an ellipsoid
/// (centre `a`, axis-aligned semi-axes `radii`) or a capsule (the points within `radius` of segment a-b).
struct BodyPart {
  enum Kind { kEllipsoid, kCapsule } kind = kEllipsoid;
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero(), radii = Eigen::Vector3d::Zero();
  double radius = 0;
};
/// Part indices of body_parts().
enum BodyPartIndex { kHead, kTorso, kLeftArm, kRightArm, kLeftLeg, kRightLeg, kBodyParts };
/// The body of a pedestrian: head, torso, arms and legs, sized by its cuboid (height, width, length) and
/// posed by its gait: the legs swing by up to ~20 degrees in opposite phase (within the cuboid's length),
/// the arms against them. Every part lies inside the cuboid.
std::array<BodyPart, kBodyParts> body_parts(const ObjectState& s);

/// Camera-frame near plane of the renderer, m.
inline constexpr double kNearPlane = 0.05;

/// Renders frame `index` (0-based) of `world`. Throws std::invalid_argument ("[render_frame] expected
/// ...") for an index outside [0, frames).
Frame render_frame(const World& world, int index);
/// The same into `out`, reusing its buffers (no allocation when the size does not change).
void render_frame(const World& world, int index, Frame& out);

/// VisDrone occlusion level of a hidden fraction: 0 below 1 %, 1 up to 50 %, 2 above.
int occlusion_level(double occluded);
/// VisDrone truncation level of an outside fraction: 0 below 1 %, else 1. VisDrone defines only 1 for
/// 1-50 %; objects more than 50 % outside the image are kept (as 1) so that tracks stay whole up to the
/// border.
int truncation_level(double truncated);

/// Projection of an object: bounding rectangle, silhouette area and its part inside a W x H image.
/// False when the whole cuboid is behind the near plane.
bool project_object(const ObjectState& object, const Pose& pose, const Intrinsics& k, int width, int height,
                    ObjectView& view);

}  // namespace depthmot::train::synth
