#pragma once
// Depth and ego-motion metrics with monodepth2's evaluation protocol (evaluate_depth.py compute_errors,
// evaluate_pose.py compute_ate / dump_xyz), plus the masks DepthMOT needs to score depth on objects.
//
// Everything is computed in double from Float32 / Float64 inputs (monodepth2 itself works in float32
// numpy, so its printed numbers can differ from ours in the 6th-7th significant digit).

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/tensor.h"

namespace depthmot::depth {

/// What counts as a valid pixel and how the prediction is scaled before scoring.
struct DepthEvalOptions {
  double min_depth = 1e-3;     // valid: min_depth < gt < max_depth; pred is clamped to [min, max] too
  double max_depth = 80;       // metres (KITTI's 80; DepthMOT's network range is 0.1 - 500)
  bool median_scaling = true;  // pred *= median(gt) / median(pred) over the valid pixels (monocular)
  double pred_scale = 1;       // fixed factor applied first (monodepth2's pred_depth_scale_factor)
};

/// monodepth2's seven numbers. abs_rel = mean |gt - p| / gt, sq_rel = mean (gt - p)^2 / gt, rmse =
/// sqrt(mean (gt - p)^2) (metres), rmse_log = sqrt(mean (ln gt - ln p)^2), a_k = fraction of pixels with
/// max(gt / p, p / gt) < 1.25^k.
struct DepthErrors {
  double abs_rel = 0, sq_rel = 0, rmse = 0, rmse_log = 0, a1 = 0, a2 = 0, a3 = 0;
};

/// One image's result. With no valid pixel, valid_pixels = 0 and every error and the ratio are NaN.
struct ImageDepthErrors {
  DepthErrors errors;
  double ratio = 1;  // the median-scaling ratio used (1 when median_scaling is off)
  int64_t valid_pixels = 0;
};

/// Errors of one image. gt and pred: Float32 or Float64 depth maps [H, W] or [1, H, W] of the same size,
/// in metres (a smaller prediction must be resized to the gt size by the caller first, as monodepth2
/// does with cv2.resize). mask (optional, same size, any dtype, nonzero = keep) further restricts the
/// valid pixels, e.g. to objects (box_mask) or box bottoms (box_bottom_mask). The pipeline: valid =
/// finite gt in (min_depth, max_depth) and mask; p = pred * pred_scale; p *= median(gt) / median(p) when
/// median_scaling (numpy median: mean of the two middle values for an even count); p clamped to
/// [min_depth, max_depth]; errors. Throws std::invalid_argument ("[depth_errors] expected ...") for
/// mismatched shapes, non-floating dtypes, bad options (0 < min_depth < max_depth, pred_scale > 0), a NaN
/// prediction on a valid pixel and, with median_scaling, a median prediction <= 0 (monodepth2 would
/// print NaN / garbage there).
ImageDepthErrors depth_errors(const core::Tensor& gt, const core::Tensor& pred,
                              const DepthEvalOptions& options = {}, const core::Tensor& mask = {});

/// monodepth2's accumulation over a test set: per-image errors averaged with equal weight per image
/// (not per pixel), and the median-scaling ratios summarised as median and std(ratios / median) (numpy's
/// population std, as evaluate_depth.py prints). Images without a valid pixel are counted in skipped()
/// and left out of the means (monodepth2 would turn the whole mean into NaN).
class DepthEvaluator {
 public:
  explicit DepthEvaluator(DepthEvalOptions options = {});
  /// Scores one image (see depth_errors) and returns its result.
  ImageDepthErrors add(const core::Tensor& gt, const core::Tensor& pred, const core::Tensor& mask = {});
  /// Mean of the per-image errors; every field NaN when no image was added.
  DepthErrors mean() const;
  int64_t num_images() const { return static_cast<int64_t>(per_image_.size()); }
  int64_t skipped() const { return skipped_; }
  const std::vector<DepthErrors>& per_image() const { return per_image_; }
  /// The ratios of the scored images (1 each when median_scaling is off).
  const std::vector<double>& ratios() const { return ratios_; }
  /// median(ratios) and std(ratios / median(ratios)); NaN without images.
  double ratio_median() const;
  double ratio_std() const;
  const DepthEvalOptions& options() const { return options_; }

 private:
  DepthEvalOptions options_;
  std::vector<DepthErrors> per_image_;
  std::vector<double> ratios_;
  int64_t skipped_ = 0;
};

/// A box in image pixels: x, y = top-left corner, w, h = size (tlwh).
struct PixelBox {
  double x = 0, y = 0, w = 0, h = 0;
};

/// Bool [H, W] mask of the pixels inside any box. Pixel rows / columns follow DepthMOT's _get_depth:
/// the box corners are truncated towards zero, columns int(x) .. int(x + w) and rows int(y) .. int(y + h)
/// inclusive, clipped to the image (boxes with w or h <= 0 and boxes fully outside cover nothing).
core::Tensor box_mask(const std::vector<PixelBox>& boxes, int64_t height, int64_t width);

/// Bool [H, W] mask of each box's bottom `rows` rows, where DepthMOT samples a box's depth: the bottom row
/// is y1 = min(int(y + h), H - 1) and the band is rows max(y1 - rows + 1, int(y), 0) .. y1, columns as in
/// box_mask. A box whose bottom lies above the image (y + h < 0) covers nothing (DepthMOT's Python would
/// wrap the negative row index). rows >= 1 (else std::invalid_argument).
core::Tensor box_bottom_mask(const std::vector<PixelBox>& boxes, int64_t height, int64_t width,
                             int64_t rows = 1);

// ---------------------------------------------------------------------------------------------------
// Pose. Absolute poses are 4x4 camera-to-world matrices G_t (a point in camera t coordinates maps to
// world as G_t [p; 1]); the last row must be [0 0 0 1].

/// How a relative pose T_t between frames t and t+1 is meant.
enum class RelativePose {
  /// T_t = G_t^-1 G_{t+1}: the pose of camera t+1 in camera t's frame; it maps points from camera t+1
  /// coordinates to camera t coordinates. Chaining: G_0 = I, G_{t+1} = G_t T_t (monodepth2's dump_xyz).
  kNextInCurrent,
  /// T_t = G_{t+1}^-1 G_t: maps points from camera t coordinates to camera t+1 coordinates, which is what
  /// monodepth2's PoseDecoder output for frames (t, t+1) means in training (invert=False). Chaining:
  /// G_0 = I, G_{t+1} = G_t T_t^-1.
  kCurrentToNext,
};

/// The relative poses T_0 .. T_{n-2} of absolute camera-to-world poses, in the given convention.
std::vector<Eigen::Matrix4d> relative_poses(const std::vector<Eigen::Matrix4d>& cam_to_world,
                                            RelativePose convention = RelativePose::kNextInCurrent);

/// Absolute camera-to-world poses G_0 = I, G_1, ..., G_n from n relative poses (see RelativePose).
std::vector<Eigen::Matrix4d> chain_relative_poses(const std::vector<Eigen::Matrix4d>& relative,
                                                  RelativePose convention = RelativePose::kNextInCurrent);

/// How the ATE of one snippet is normalised.
enum class AteNorm {
  kMonodepth2,  // sqrt(sum_i ||s p_i - g_i||^2) / N, what evaluate_pose.py (from SfMLearner) prints
  kRmse,        // sqrt(sum_i ||s p_i - g_i||^2 / N), the usual root-mean-square
};

struct PoseEvalOptions {
  int64_t snippet_length = 5;      // frames per snippet (monodepth2's track_length)
  bool include_short_tail = true;  // monodepth2 starts a snippet at every frame but the last, so the last
                                   // snippet_length - 2 snippets are shorter; false keeps full ones only
  AteNorm norm = AteNorm::kMonodepth2;
};

/// compute_ate of one snippet of N >= 1 positions: pred is shifted so pred_0 = gt_0, then scale s =
/// sum(g . p) / sum(p . p) (0 when every p is 0), then the error by `norm`. Writes s to *scale if given.
/// Throws std::invalid_argument for sizes that differ or are 0.
double snippet_ate(const std::vector<Eigen::Vector3d>& gt, const std::vector<Eigen::Vector3d>& pred,
                   AteNorm norm = AteNorm::kMonodepth2, double* scale = nullptr);

/// Pose results over a sequence.
struct PoseErrors {
  std::vector<double> ates;            // one per snippet, in start-frame order
  std::vector<double> scales;          // the per-snippet alignment scales
  double ate_mean = 0, ate_std = 0;    // mean and population std (np.std) of ates
  std::vector<double> rot_errors_deg;  // one per consecutive pair t, t+1: angle of R_gt^T R_pred, degrees
  double rot_mean_deg = 0, rot_median_deg = 0;
};

/// ATE over snippets and relative rotation errors of n >= 2 gt and predicted camera-to-world poses. A
/// snippet starting at frame i holds frames i .. i + L - 1 (cut at the end), and its positions are those
/// of the chained relative poses, i.e. the translations of G_i^-1 G_{i+k}: relative to the snippet's first
/// frame, in that frame's axes. (monodepth2 builds its gt snippets from inv(G_{t-1}^-1 G_t), which does not
/// telescope into the snippet's frame; we use the geometric relative poses for both sides.) The rotation
/// error of pair t is the angle of R_gt^T R_pred of the relative poses T_t, clamped acos, in degrees.
/// Throws std::invalid_argument for mismatched counts, fewer than 2 poses, snippet_length < 2 or a last
/// row that is not [0 0 0 1].
PoseErrors pose_errors(const std::vector<Eigen::Matrix4d>& gt_cam_to_world,
                       const std::vector<Eigen::Matrix4d>& pred_cam_to_world,
                       const PoseEvalOptions& options = {});

/// The same from n - 1 predicted relative poses (chained with chain_relative_poses in `convention`).
PoseErrors pose_errors_relative(const std::vector<Eigen::Matrix4d>& gt_cam_to_world,
                                const std::vector<Eigen::Matrix4d>& pred_relative, RelativePose convention,
                                const PoseEvalOptions& options = {});

}  // namespace depthmot::depth
