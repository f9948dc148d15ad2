#pragma once
// Batch-norm kernels over a contiguous [N, C, HW] tensor (NCHW with H and W flattened): raw pointers, no
// autograd. Statistics are per channel over the M = N * HW elements of that channel, accumulated in double.
// Work is split across threads by channel, so every channel's sums run in a fixed order (deterministic).
// The `*_ref` twins are naive loops (two-pass statistics) used as test oracles.

#include <cstdint>
#include <functional>

namespace depthmot::core::kernels {

struct BatchNormParams {
  int64_t n = 0, c = 0, hw = 0;  // x is [n, c, hw], contiguous
};

/// Synchronised statistics (SyncBatchNorm): `reduce` sums n doubles over every process in place, and
/// `count` is the number of values per channel over all of them.
struct BatchNormSync {
  std::function<void(double* data, int64_t n)> reduce;
  double count = 0;
};

/// Batch statistics: mean[c] and biased variance var[c] (sum (x - mean)^2 / M). M must be positive.
template <class T>
void batch_norm_stats(const BatchNormParams& p, const T* x, double* mean, double* var);
template <class T>
void batch_norm_stats_ref(const BatchNormParams& p, const T* x, double* mean, double* var);

/// y = (x - mean[c]) * invstd[c] * weight[c] + bias[c]; weight and bias may be null (1 and 0). Fused
/// epilogue: + residual (same layout, may be null), then max(., 0) when relu (NaN stays NaN).
/// y may alias x.
template <class T>
void batch_norm_forward(const BatchNormParams& p, const T* x, const double* mean, const double* invstd,
                        const T* weight, const T* bias, T* y, const T* residual = nullptr, bool relu = false);
template <class T>
void batch_norm_forward_ref(const BatchNormParams& p, const T* x, const double* mean, const double* invstd,
                            const T* weight, const T* bias, T* y);

/// Gradients of batch_norm_forward given grad_out (same layout as x). With `training`, mean and invstd are
/// the batch statistics of x and depend on it, giving the three-term formula
///   grad_x = w invstd (g - mean(g) - xhat mean(g xhat)),  xhat = (x - mean) invstd;
/// otherwise they are constants (running statistics) and grad_x = w invstd g. In both modes
/// grad_weight[c] = sum(g xhat) and grad_bias[c] = sum(g). weight may be null (1); any of grad_x,
/// grad_weight and grad_bias may be null (not computed). With relu_out (the output of a fused ReLU, same
/// layout) grad_out counts only where relu_out > 0, as if ReLU's backward had run first. With `sync` (in
/// training), grad_x uses sum(g) and sum(g xhat) over every process and M = sync->count (mean and invstd
/// are then the global statistics); grad_weight and grad_bias stay this process's sums.
template <class T>
void batch_norm_backward(const BatchNormParams& p, bool training, const T* grad_out, const T* x,
                         const double* mean, const double* invstd, const T* weight, T* grad_x, T* grad_weight,
                         T* grad_bias, const T* relu_out = nullptr, const BatchNormSync* sync = nullptr);
template <class T>
void batch_norm_backward_ref(const BatchNormParams& p, bool training, const T* grad_out, const T* x,
                             const double* mean, const double* invstd, const T* weight, T* grad_x,
                             T* grad_weight, T* grad_bias);

}  // namespace depthmot::core::kernels
