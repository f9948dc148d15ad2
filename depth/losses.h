#pragma once
// DepthMOT's self-supervised depth / pose objective (`src/lib/trains/mot_depth.py`, MotDepthLoss, with
// monodepth2 semantics) and its uncertainty weighting with the detection loss. All differentiable; the
// functions work on float32 and float64 tensors and keep the input dtype.

#include <cstdint>
#include <vector>

#include "core/random.h"
#include "core/tensor.h"

namespace depthmot::depth {

using core::Tensor;

/// monodepth2 SSIM dissimilarity: x, y [B, C, H, W] -> [B, C, H, W] = clamp((1 - SSIM_n / SSIM_d) / 2, 0, 1)
/// with reflection padding 1, 3x3 average pooling of x, y, x^2, y^2, x y, C1 = 0.01^2, C2 = 0.03^2.
Tensor ssim(const Tensor& x, const Tensor& y);

/// Reprojection error [B, 1, H, W] = 0.85 mean_c ssim(pred, target) + 0.15 mean_c |target - pred|,
/// for pred, target [B, 3, H, W] (any C works); the fused core::photometric_error.
Tensor photometric_error(const Tensor& pred, const Tensor& target);

/// Edge-aware smoothness (monodepth2 get_smooth_loss on the mean-normalised disparity, as MotDepthLoss):
/// d = disp / (mean_{H,W}(disp) + 1e-7) per image and channel, then
/// mean(|dx d| exp(-mean_c |dx img|)) + mean(|dy d| exp(-mean_c |dy img|)) (a 0-dim tensor).
/// disp [B, 1, h, w], img [B, C, h, w] at the same resolution; h, w >= 2.
Tensor smoothness_loss(const Tensor& disp, const Tensor& img);

struct DepthLossOptions {
  double min_depth = 0.1;  // DepthMOT's --min_depth / --max_depth (monodepth2 uses max 100)
  double max_depth = 500.0;
  double smooth_weight = 1e-3;  // smoothness weight at scale 0; scale s uses smooth_weight / 2^s
  /// The 1e-5 N(0, 1) noise added to the identity reprojection errors (monodepth2's tie-break). Off gives
  /// a deterministic loss (tests, fixtures).
  bool identity_noise = true;
  core::Generator* gen = nullptr;  // noise source; null = core::default_generator()
};

struct DepthLossResult {
  Tensor loss;                       // 0-dim: mean over the scales (before DepthMOT's x50, see below)
  std::vector<Tensor> scale_losses;  // 0-dim per scale: reprojection mean + weighted smoothness
  std::vector<Tensor> warped_prev, warped_next;  // scale-s warps of frames t-1 / t+1 [B, 3, H, W]
};

/// MotDepthLoss.compute_depth_loss (without the x50). Inputs:
///   disps: the decoder's disparities, scale s shaped [B, 1, H / 2^s, W / 2^s] (at least one scale;
///          DepthMOT passes 4, the image at scale s is resized to disp s's size);
///   target, prev, next: frames t, t-1, t+1 [B, 3, H, W];
///   T_prev, T_next: map_0_{-1} and map_0_{+1} [B, 4, 4] (points of camera t to camera t-1 / t+1);
///   K, inv_K: [B, 4, 4] or [4, 4] intrinsics for H x W (kitti_intrinsics(W, H)).
/// Per scale: upsample disp bilinearly (align_corners false) to H x W, disp_to_depth, back-project,
/// project with each pose, grid_sample the source (border, align_corners false), photometric errors of
/// the warps and of the unwarped sources (identity, + optional noise), per-pixel minimum over the four,
/// its mean, + smooth_weight / 2^s * smoothness_loss(disp_s, target resized bilinearly to disp_s).
/// Gradients reach disps, the poses and K / inv_K (and the source images through the warps); the identity
/// errors are computed without gradient (the frames are data in training).
DepthLossResult depth_loss(const std::vector<Tensor>& disps, const Tensor& target, const Tensor& prev,
                           const Tensor& next, const Tensor& T_prev, const Tensor& T_next, const Tensor& K,
                           const Tensor& inv_K, const DepthLossOptions& options = {});

/// DepthMOT's --multi_loss uncertainty:
/// 0.5 (exp(-s_det) det + exp(-s_depth) gamma depth + s_det + s_depth), with depth_loss's result as
/// `depth` (gamma = 50 is MotDepthLoss's `depth_loss *= 50`). s_det, s_depth are learned scalars (shape
/// [1] or 0-dim), initialised to kUncertaintyInitDet / kUncertaintyInitDepth.
Tensor uncertainty_loss(const Tensor& det, const Tensor& depth, const Tensor& s_det, const Tensor& s_depth,
                        double gamma = 50.0);
inline constexpr double kUncertaintyInitDet = -1.85;
inline constexpr double kUncertaintyInitDepth = -1.05;

}  // namespace depthmot::depth
