#pragma once
// Fused image-similarity losses.

#include "core/tensor.h"

namespace depthmot::core {

/// monodepth2's photometric reprojection error (compute_reprojection_loss) in one pass each way:
/// pred, target [N, C, H, W] (H, W >= 2, one shape and dtype) -> [N, 1, H, W] =
///   ssim_weight mean_c dssim(pred, target) + (1 - ssim_weight) mean_c |target - pred|,
/// dssim = clamp((1 - SSIM) / 2, 0, 1) over reflection-padded 3x3 windows with C1 = 0.01^2, C2 = 0.03^2
/// (kernels/photometric.h has the formula). Equal to that chain of pad / avg_pool2d / elementwise ops, with
/// their gradient conventions; differentiable in both inputs.
Tensor photometric_error(const Tensor& pred, const Tensor& target, double ssim_weight = 0.85);

}  // namespace depthmot::core
