#pragma once
// softmax / log_softmax with PyTorch semantics (float32 and float64); the classification losses built on
// them are in core/ops/loss.h.
//
// They work along any dim of any strided input and return a new contiguous tensor of the same shape. They
// subtract the row maximum first, so large logits (1e3 and beyond) do not overflow; sums accumulate in
// double (kernels: core/kernels/softmax.h).

#include <cstdint>

#include "core/tensor.h"

namespace depthmot::core {

/// exp(x - max) / sum(exp(x - max)) along `dim` (negative dims count from the end; a 0-dim input is one row
/// of one element). Backward: y * (g - sum(g * y)).
Tensor softmax(const Tensor& x, int64_t dim);
/// (x - max) - log(sum(exp(x - max))) along `dim`. Backward: g - exp(y) * sum(g).
Tensor log_softmax(const Tensor& x, int64_t dim);

}  // namespace depthmot::core
