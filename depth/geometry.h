#pragma once
// monodepth2's camera-geometry helpers as DepthMOT uses them (`lib/utils/depth_utils.py`), differentiable,
// for float32 and float64 tensors (results keep the input's dtype).

#include "core/tensor.h"

namespace depthmot::depth {

using core::Tensor;

struct ScaledDispDepth {
  Tensor scaled_disp, depth;  // both shaped like disp
};

/// disp (sigmoid output in [0, 1], any shape) -> scaled = 1 / max_depth + (1 / min_depth - 1 / max_depth)
/// disp and depth = 1 / scaled. DepthMOT uses min_depth 0.1, max_depth 500.
ScaledDispDepth disp_to_depth(const Tensor& disp, double min_depth, double max_depth);

/// Rodrigues rotation of axis-angle vectors: vec [B, 1, 3] -> [B, 4, 4] (rotation block, row 3 = e3).
/// angle = |vec| (zero gradient at vec = 0, as torch.norm), axis = vec / (angle + 1e-7).
Tensor rot_from_axisangle(const Tensor& vec);
/// translation [B, 1, 3] (or [B, 3]) -> [B, 4, 4] identity with the translation in column 3.
Tensor get_translation_matrix(const Tensor& translation);
/// axisangle, translation [B, 1, 3] -> [B, 4, 4]: T(t) R, or with invert R^T T(-t) (the inverse).
Tensor transformation_from_parameters(const Tensor& axisangle, const Tensor& translation,
                                      bool invert = false);

/// Elementwise sin / cos (float32, float64), differentiable (any number of times).
Tensor sin(const Tensor& x);
Tensor cos(const Tensor& x);

}  // namespace depthmot::depth
