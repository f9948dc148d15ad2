#pragma once
// 2-D convolution kernels (raw pointers, no autograd): forward, backward-input and backward-weight/bias.
//
// Layouts, all contiguous: input [N, C_in, H, W], weight [C_out, C_in / groups, kH, kW] (OIHW), bias [C_out],
// output [N, C_out, H_out, W_out]. Output pixel (y, x) with tap (i, j) reads input pixel
// (y * stride_h - pad_h + i * dil_h, x * stride_w - pad_w + j * dil_w), zero outside the image; output
// channel o reads input channels [g * C_in / groups, (g + 1) * C_in / groups) with g = o / (C_out / groups).
//
// float: implicit-im2col GEMM on the sgemm micro-kernels, one code path for every geometry (1x1, 3x3, 7x7,
// strides, dilations, groups). Output pixels are tiled 48 at a time; a tile's B operand (im2col rows) is
// either read in place from the NCHW source through row pointers ("direct" tiles: unit stride along x,
// every tap inside the row; no packing at all, so 1x1 stride-1 convs are a plain GEMM on the input) or
// packed straight from it (borders, strides, short rows), whichever the planner's cost model prefers.
// Backward-input is the same GEMM over grad_output with the transposed weight, split into
// stride_h x stride_w phases of the input grid (each a stride-1 correlation with a subset of the taps, run
// interleaved with the others so that their strided stores share cache lines; no col2im scatter).
// Backward-weight is grad_output x im2col(input)^T: with >= 32 output channels per group a packed GEMM over
// pixel blocks (im2col rows transposed into B panels); with fewer, the dot micro-kernel along pixels, reading
// the im2col rows in place when the stride along x is 1. The bias gradient is a separate sum.
// Work is split over the OpenMP threads by output tiles (forward, backward-input) or by weight columns
// (backward-weight); every element is summed in one fixed order, so results do not depend on the thread
// count.
// With AVX-512 and output (forward, backward-weight) or input (stride-1 backward-input) channels per group
// a multiple of 32, the passes run the channel-vector kernels of conv2d_cv.h instead, which keep 32 channels
// in the vector lanes and broadcast pixels straight from NCHW (faster on every DLA-34 / ResNet-18 layer
// with such channel counts; see docs/benchmarks.md).
// 3x3 stride-1 convolutions with enough channels and pixels run Winograd F(4x4, 3x3) instead, forward,
// backward-input and backward-weight (conv2d_winograd.h: about 10x the direct path's rounding error, still
// ~1e-5 of the output scale); set_winograd_enabled(false), or DEPTHMOT_WINOGRAD=0 in the environment, keeps
// every convolution on the direct kernels. double: the reference loops (used by the float64 gradchecks).

#include <cstdint>

#include "core/kernels/conv_geometry.h"

namespace depthmot::core::kernels {

/// Identity of a weight's contents (storage id, element offset, version; id 0 = unknown). When set, the
/// forward may reuse weights it packed before for the same contents (inference: the weights do not change
/// between frames); the caller guarantees that equal identities mean equal values.
struct WeightIdentity {
  uint64_t id = 0, version = 0;
  int64_t offset = 0;
};

/// out = conv(input, weight) + bias (bias may be null), then max(out, 0) when relu (NaN stays NaN).
template <class T>
void conv2d_forward(const ConvGeometry& p, const T* input, const T* weight, const T* bias, T* out,
                    const WeightIdentity& weight_id = {}, bool relu = false);
/// Whether 3x3 stride-1 float convolutions may take the Winograd path (default: on unless the environment
/// has DEPTHMOT_WINOGRAD=0). Process-wide; not for use while convolutions run on other threads.
bool winograd_enabled();
void set_winograd_enabled(bool enabled);

/// grad_input = d<out, grad_out>/d input (overwritten).
template <class T>
void conv2d_backward_input(const ConvGeometry& p, const T* grad_out, const T* weight, T* grad_input);
/// grad_weight (may be null) and grad_bias (may be null) of <out, grad_out>, overwritten.
template <class T>
void conv2d_backward_weight(const ConvGeometry& p, const T* input, const T* grad_out, T* grad_weight,
                            T* grad_bias);

/// Naive loop twins of the three passes (the test oracle; the float64 path). Sums in double for float.
template <class T>
void conv2d_forward_ref(const ConvGeometry& p, const T* input, const T* weight, const T* bias, T* out);
template <class T>
void conv2d_backward_input_ref(const ConvGeometry& p, const T* grad_out, const T* weight, T* grad_input);
template <class T>
void conv2d_backward_weight_ref(const ConvGeometry& p, const T* input, const T* grad_out, T* grad_weight,
                                T* grad_bias);

}  // namespace depthmot::core::kernels
