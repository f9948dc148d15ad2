#pragma once
// Softmax and log-softmax along one dim, forward and backward (raw pointers, no autograd), float and double,
// each with a naive `_ref` twin used as the test oracle.
//
// Layout: the operands of one call share `sizes` and each has its own element strides (any view: permuted,
// sliced, expanded inputs; outputs must not overlap themselves or the inputs). A row is the 1-D line along
// `dim`; a 0-dim operand (empty sizes) is one row of one element. Forward: per row
// y = exp(x - max) / sum(exp(x - max)) or, with log, y = (x - max) - log(sum(exp(x - max))): the maximum
// is subtracted first, so large logits (1e3 and beyond) do not overflow, and the sums accumulate in double.
// A row of -inf gives NaN (as in PyTorch), a NaN spreads over its row, and entries far below the maximum
// get exactly 0. Backward from the forward's output y and its gradient g: softmax gx = y * (g - sum(g * y)),
// log_softmax gx = g - exp(y) * sum(g).
//
// Three row kernels per direction, equal up to rounding: rows of unit stride in every operand use Eigen's
// vectorised exp; rows along a non-last dim whose last other dim has unit stride in every operand run 32
// neighbouring rows side by side (each step then reads contiguous memory); any other row is a plain loop.
// Rows are split over the OpenMP threads, each computed by one thread in a fixed order, so results do not
// depend on the thread count.

#include <cstdint>
#include <vector>

namespace depthmot::core::kernels {

struct SoftmaxParams {
  std::vector<int64_t> sizes;  // shape of every operand (empty: one element)
  int64_t dim = 0;             // the row dim, in [0, sizes.size()) unless sizes is empty
  bool log = false;            // log_softmax instead of softmax
};

/// y (overwritten) = softmax or log_softmax of x along p.dim; strides have one entry per dim.
template <class T>
void softmax_forward(const SoftmaxParams& p, const T* x, const int64_t* x_strides, T* y,
                     const int64_t* y_strides);
/// grad_x (overwritten) from the forward's output y and grad_y.
template <class T>
void softmax_backward(const SoftmaxParams& p, const T* grad_y, const int64_t* grad_y_strides, const T* y,
                      const int64_t* y_strides, T* grad_x, const int64_t* grad_x_strides);

/// Naive twins: one row at a time, every step in double.
template <class T>
void softmax_forward_ref(const SoftmaxParams& p, const T* x, const int64_t* x_strides, T* y,
                         const int64_t* y_strides);
template <class T>
void softmax_backward_ref(const SoftmaxParams& p, const T* grad_y, const int64_t* grad_y_strides, const T* y,
                          const int64_t* y_strides, T* grad_x, const int64_t* grad_x_strides);

}  // namespace depthmot::core::kernels
