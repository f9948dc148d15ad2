#pragma once
// Batch normalisation over NCHW activations (PyTorch's F.batch_norm on 4-D input) and its folding into a
// preceding convolution.

#include <functional>

#include "core/tensor.h"

namespace depthmot::core {

/// x [N, C, H, W]; weight, bias, running_mean, running_var [C] of x's dtype, each optional (undefined):
/// no weight / bias means affine = false (1 and 0); no running statistics means track_running_stats =
/// false, allowed in training only.
///
/// training: normalises with the batch statistics of each channel over N * H * W (> 1) elements, the
/// biased variance; if given, the running statistics are updated in place (no autograd) as
///   running_mean = (1 - momentum) running_mean + momentum mean,
///   running_var  = (1 - momentum) running_var  + momentum var * M / (M - 1)   (unbiased, as PyTorch).
/// eval: normalises with the running statistics.
/// y = (x - mean) / sqrt(var + eps) * weight + bias. Differentiable in x, weight and bias: in training the
/// gradient runs through the batch statistics (the fused three-term formula), in eval they are constants.
///
/// sync (training only; may be null): SyncBatchNorm. It sums a vector of doubles over all processes in place;
/// the statistics (mean, biased variance, the count M of the unbiased running variance) are then those of
/// every process's batch together, and so is the gradient through them, as torch.nn.SyncBatchNorm. Every
/// process must make the same calls.
using StatsAllReduce = std::function<void(double* data, int64_t n)>;
Tensor batch_norm2d(const Tensor& x, const Tensor& weight, const Tensor& bias, const Tensor& running_mean,
                    const Tensor& running_var, bool training, double momentum = 0.1, double eps = 1e-5,
                    const StatsAllReduce* sync = nullptr);

/// batch_norm2d with a fused epilogue: relu(batch_norm2d(x, ...) + residual) when relu, else
/// batch_norm2d(x, ...) + residual; residual (x's shape and dtype) may be undefined. One pass over the
/// activation forward and one backward (the ReLU mask is applied inside the backward kernel), with the
/// gradients of the unfused ops (residual included).
Tensor batch_norm2d_act(const Tensor& x, const Tensor& weight, const Tensor& bias, const Tensor& running_mean,
                        const Tensor& running_var, bool training, double momentum, double eps,
                        const Tensor& residual, bool relu, const StatsAllReduce* sync = nullptr);

/// A convolution's parameters: weight [C_out, C_in / groups, kH, kW] (OIHW) and bias [C_out].
struct FoldedConv {
  Tensor weight, bias;
};

/// The convolution equal to conv(conv_weight, conv_bias) followed by eval-mode batch_norm2d:
///   s = bn_weight / sqrt(running_var + eps),  weight = conv_weight * s (per output channel),
///   bias = (conv_bias - running_mean) * s + bn_bias.
/// conv_bias, bn_weight and bn_bias may be undefined (0, 1 and 0). Built from differentiable ops; the
/// result always has a bias.
FoldedConv fold_batch_norm(const Tensor& conv_weight, const Tensor& conv_bias, const Tensor& bn_weight,
                           const Tensor& bn_bias, const Tensor& running_mean, const Tensor& running_var,
                           double eps = 1e-5);

}  // namespace depthmot::core
