#pragma once
// Camera-motion compensation of Kalman predictions (applied after predict, before matching).
//
// * Affine (BoT-SORT multi_gmc, trackers.md 3.2): H = [A | t] maps previous-frame pixels to current-frame
//   pixels. On a BoT-SORT (cx, cy, w, h, vcx, vcy, vw, vh) state, M = diag(A, A, A, A), mean <- M mean,
//   mean[0:2] += t, P <- M P M^T. On a ByteTrack (cx, cy, a, h, ...) state (not in BoT-SORT) the centre
//   and its velocity are mapped by A, h and vh scaled by s = sqrt(|det A|), a and va kept, P <- M P M^T
//   with that linear map.
// * Pose (DepthMOT multi_pmc, trackers.md 6.3): the predicted box's bottom corners (x1, y2) and (x2, y2)
//   are back-projected with the PREVIOUS frame's depth map, moved by the relative camera pose and projected
//   again; velocities and covariance are kept.
#include <Eigen/Core>

#include "tracker/box.h"
#include "tracker/kalman.h"

namespace depthmot::tracker {

using Affine2x3 = Eigen::Matrix<double, 2, 3>;

/// Kalman state layouts of the ByteTrack family.
enum class StateLayout { kXyah, kXywh };

/// Applies H to one Kalman state (see the file comment).
void apply_affine(const Affine2x3& H, StateLayout layout, KfMean& mean, KfCov& cov);

/// A depth map: camera-frame z (not ray length) per pixel, row-major, width x height (depth[y * width + x]).
struct DepthView {
  const float* data = nullptr;
  int width = 0, height = 0;
  float at(int x, int y) const { return data[static_cast<size_t>(y) * static_cast<size_t>(width) + x]; }
};

/// Pose-based compensation of one frame.
struct PoseCompensation {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // intrinsics in original-image pixels
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();  // previous camera frame -> current camera frame
  DepthView depth;                                  // previous frame's depth, original image size
  // false: the released code (x1, x2, y2 moved, the top edge y1 kept); true: the paper (the box moves with
  // its bottom edge, height kept).
  bool keep_height = false;
};

/// Pixel (u, v) of the previous frame -> current frame: depth sampled at (int(u), int(v)) truncated toward
/// zero and clamped to the map, X = depth K^-1 [u, v, 1], (K T [X, 1])[0:3] divided by z + 1e-7.
Eigen::Vector2d map_pixel(const PoseCompensation& pc, double u, double v);

/// The compensated tlwh box of a predicted box.
Box compensate_box(const PoseCompensation& pc, const Box& predicted);

/// Writes a tlwh box into mean[0:4] in the given layout (velocities and covariance untouched).
void set_box(StateLayout layout, const Box& box, KfMean& mean);

}  // namespace depthmot::tracker
