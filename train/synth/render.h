#pragma once
// Renderer of the synthetic drone world (train/synth/world.h): ground by exact ray-plane intersection,
// cuboids by exact ray-box intersection with a z-buffer, and VisDrone-style annotations. Rows are rendered
// in parallel (OpenMP); the output does not depend on the number of threads. Eigen only (no OpenCV).
//
// Buffers are row-major, H x W (x 3 for RGB); pixel (col, row) samples the ray through its centre
// (col + 0.5, row + 0.5) (see the image convention in world.h).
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
