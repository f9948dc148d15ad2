#pragma once
// Pinhole camera helpers of monodepth2 as DepthMOT's MotDepthLoss uses them (BackprojectDepth, Project3D,
// the KITTI-average intrinsics). All functions are differentiable and keep the inputs' dtype.

#include <cstdint>

#include "core/tensor.h"

namespace depthmot::depth {

using core::Tensor;

struct Intrinsics {
  Tensor K, inv_K;  // [4, 4] each; inv_K is the exact inverse (= torch.pinverse(K) for this invertible K)
};

/// monodepth2's KITTI-average intrinsics scaled to a W x H image, used by DepthMOT for every dataset:
/// fx = 0.58 W, fy = 1.92 H, cx = 0.5 W, cy = 0.5 H, homogeneous last row and column.
Intrinsics kitti_intrinsics(int64_t width, int64_t height, core::DType dtype = core::DType::Float32);

/// monodepth2 BackprojectDepth: depth [B, 1, H, W], inv_K [B, 4, 4] (or [4, 4], shared) ->
/// points [B, 4, H * W] = [depth * inv_K[:3, :3] [x, y, 1]^T; 1] for the pixel grid x = column, y = row
/// (row-major flattening, index y * W + x).
Tensor backproject(const Tensor& depth, const Tensor& inv_K);

/// monodepth2 Project3D: points [B, 4, N = H * W], K and T [B, 4, 4] (or [4, 4]) -> pix_coords
/// [B, H, W, 2] holding (x, y) for grid_sample: P = (K T)[:, :3], cam = P points,
/// pix = cam[:2] / (cam[2] + 1e-7), then (pix / (W - 1) - 0.5) * 2 for x and (pix / (H - 1) - 0.5) * 2
/// for y (monodepth2's normalisation, used with align_corners=False as it does).
Tensor project(const Tensor& points, const Tensor& K, const Tensor& T, int64_t height, int64_t width);

/// project(backproject(depth, inv_K), K, T, H, W) in one pass each way (the depth loss's warp grids): depth
/// [B, 1, H, W] (H, W >= 2), inv_K, K, T [B, 4, 4] or [4, 4] -> pix_coords [B, H, W, 2]. Only (K T)[:3] and
/// inv_K[:3, :3] enter, through small differentiable matmuls, so gradients reach depth, inv_K, K and T as
/// through the unfused pair; the per-pixel work and its gradient are one fused op, "reproject". Its sums
/// over pixels (the 3x3 and 3x4 matrix gradients) run per row in double and are added in row order, so
/// results do not depend on the thread count.
Tensor reproject(const Tensor& depth, const Tensor& inv_K, const Tensor& K, const Tensor& T);

}  // namespace depthmot::depth
