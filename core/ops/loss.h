#pragma once
// Classification losses with PyTorch semantics (float32 and float64): nll_loss and cross_entropy with
// class-index targets.

#include <cstdint>

#include "core/tensor.h"

namespace depthmot::core {

/// How a per-element loss is reduced (PyTorch's reduction='none' | 'mean' | 'sum').
enum class Reduction { None, Mean, Sum };

/// torch.nn.functional.nll_loss. Layouts, with C classes:
///   log_probs [N, C] or [N, C, d1, d2, ...] (or [C] for a single sample),
///   target Int64 [N] or [N, d1, d2, ...] (or [] for [C]), values in [0, C) or equal to ignore_index,
///   weight optional [C] per-class weights of log_probs' dtype.
/// Each non-ignored position p contributes loss_p = -weight[t_p] * log_probs[n, t_p, d...]; ignored
/// positions contribute 0 with weight 0. None returns the losses in target's shape; Sum their sum (0-dim);
/// Mean their sum divided by the summed weights of the non-ignored positions, which is NaN (0 / 0) when
/// every target is ignored, as in PyTorch. Target values outside [0, C) other than ignore_index throw
/// std::invalid_argument naming the op, the value and C. Differentiable w.r.t. log_probs only.
Tensor nll_loss(const Tensor& log_probs, const Tensor& target, int64_t ignore_index = -100,
                Reduction reduction = Reduction::Mean, const Tensor& weight = Tensor());
/// torch.nn.functional.cross_entropy with class-index targets: nll_loss(log_softmax(logits, class dim), ...),
/// where the class dim is 1 (0 for a 1-D input). Same layouts, reductions and errors as nll_loss.
Tensor cross_entropy(const Tensor& logits, const Tensor& target, int64_t ignore_index = -100,
                     Reduction reduction = Reduction::Mean, const Tensor& weight = Tensor());

}  // namespace depthmot::core
