#pragma once
// Global camera-motion estimation for depthmot-track (BoT-SORT tracker/gmc.py, trackers.md 3.2).
//
// Every warp is a 2 x 3 affine H (row-major [[h00, h01, h02], [h10, h11, h12]]) that maps previous-frame
// pixel coordinates to current-frame pixel coordinates of the full-resolution image: p_cur = A p_prev + t
// with A = H[:, :2], t = H[:, 2]. The first frame's warp is the identity.
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace depthmot::pipeline {

/// BoT-SORT GMC method `sparseOptFlow` (GMC.applySparseOptFlow). What one apply() call does:
///  1. gray = BGR -> gray (cv::COLOR_BGR2GRAY; a CV_8UC1 input is used as is), then, if downscale > 1,
///     cv::resize to (cols / downscale, rows / downscale) (integer division, INTER_LINEAR); no blur, no mask.
///  2. corners = goodFeaturesToTrack(gray, maxCorners 1000, qualityLevel 0.01, minDistance 1, blockSize 3,
///     no Harris) on this (current) frame. They are only stored: they become the "previous corners" of the
///     next call. Corners are re-detected on every frame.
///  3. First call (or after reset()): store gray and corners, return the identity.
///  4. Otherwise the previous frame's corners are tracked from the previous gray frame into the current
///     one with calcOpticalFlowPyrLK (OpenCV defaults: 21 x 21 window, 3 pyramid levels, 30 iterations /
///     0.01 eps); pairs with status 1 are (previous corner, tracked position).
///  5. More than 4 pairs: H = estimateAffinePartial2D(prev, cur, RANSAC) with OpenCV's defaults (3 px
///     reprojection threshold, 2000 iterations, confidence 0.99, 10 refinement iterations; OpenCV seeds
///     its RANSAC generator per call, so results are deterministic), then h02 and h12 are multiplied by
///     downscale. 4 pairs or fewer: identity.
///  6. The current gray frame and its corners replace the previous ones.
/// Deviations from the official code, none of which changes a case it handles: the official code crashes
/// when the previous frame had no corners (BoT-SORT issue #78) or when RANSAC fails (None warp); here both
/// return the identity and processing continues. A frame whose size differs from the previous one is
/// treated as a first frame (identity) instead of failing inside LK.
class SparseFlowGmc {
 public:
  /// downscale >= 1 (BoT-SORT's default is 2); throws std::invalid_argument otherwise.
  explicit SparseFlowGmc(int downscale = 2);

  /// Frame: 8-bit BGR (CV_8UC3) or gray (CV_8UC1), non-empty; throws std::invalid_argument otherwise.
  Eigen::Matrix<double, 2, 3> apply(const cv::Mat& frame_bgr);
  /// Forget the previous frame: the next apply() returns the identity.
  void reset();

  int downscale() const { return downscale_; }
  /// Diagnostics of the last apply(): corners detected on its frame, LK pairs with status 1, RANSAC inliers
  /// (0 when RANSAC did not run).
  int last_corners() const { return last_corners_; }
  int last_pairs() const { return last_pairs_; }
  int last_inliers() const { return last_inliers_; }

 private:
  int downscale_;
  bool initialized_ = false;
  cv::Mat prev_gray_;
  std::vector<cv::Point2f> prev_corners_;
  int last_corners_ = 0, last_pairs_ = 0, last_inliers_ = 0;
};

/// Reads a BoT-SORT GMC file (tracker/GMC_files/*/GMC-<seq>.txt, method `file`): one line per call of the
/// tracker's update, "idx h00 h01 h02 h10 h11 h12" (BoT-SORT writes tab-separated fields; any spaces/tabs
/// are accepted here, as is a trailing '\r'). Indices must be 0, 1, 2, ... in order; line 0 is by
/// convention the identity of the first frame (not enforced). Lines that are empty or whitespace-only are
/// skipped. Errors (std::runtime_error "path:line: reason"): wrong number of fields, an index or number
/// that does not parse completely, a non-finite number, an index out of order; "path: cannot open" if the
/// file cannot be read. An empty file gives an empty list.
std::vector<Eigen::Matrix<double, 2, 3>> read_warp_file(const std::string& path);

/// Writes warps in the same format ("idx\th00\th01\th02\th10\th11\th12\n", numbers printed with 17
/// significant digits so read_warp_file returns them bit for bit), atomically (temporary file in the same
/// directory, then rename). Throws std::invalid_argument for non-finite entries, std::runtime_error
/// naming the path if it cannot be written.
void write_warp_file(const std::string& path, const std::vector<Eigen::Matrix<double, 2, 3>>& warps);

}  // namespace depthmot::pipeline
