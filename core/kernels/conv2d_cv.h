#pragma once
// "Channel-vector" convolution kernels (float, AVX-512 only): the vector lanes run along output channels
// (blocks of 32 = two zmm), the other GEMM operand is broadcast one float at a time straight from the
// NCHW source, so borders, strides and dilations cost nothing in the inner loop. Layouts as conv2d.h
// (NCHW activations, OIHW weights, all contiguous). The conv2d.h entry points dispatch here when
// `*_applicable` says so and fall back to the implicit-GEMM kernels otherwise.

#include "core/kernels/conv2d.h"

namespace depthmot::core::kernels {

/// Output channels per register block of the channel-vector kernels.
inline constexpr int64_t kCvBlock = 32;

/// True when conv2d_cv_forward handles p (AVX-512 build, out_per_group a multiple of kCvBlock, ...).
bool conv2d_cv_forward_applicable(const ConvGeometry& p);
/// out = conv(input, weight) + bias (bias may be null); requires conv2d_cv_forward_applicable(p).
void conv2d_cv_forward(const ConvGeometry& p, const float* input, const float* weight, const float* bias,
                       float* out, const WeightIdentity& weight_id);

/// True when conv2d_cv_backward_input handles p (stride 1; in_per_group a multiple of kCvBlock, ...).
bool conv2d_cv_backward_input_applicable(const ConvGeometry& p);
/// grad_input (overwritten) of a stride-1 conv: the forward kernel on grad_out with the flipped,
/// transposed weight.
void conv2d_cv_backward_input(const ConvGeometry& p, const float* grad_out, const float* weight,
                              float* grad_input);

/// True when conv2d_cv_backward_weight handles p.
bool conv2d_cv_backward_weight_applicable(const ConvGeometry& p);
/// grad_weight (overwritten, OIHW) = sum over images and output pixels of grad_out x im2col(input).
void conv2d_cv_backward_weight(const ConvGeometry& p, const float* input, const float* grad_out,
                               float* grad_weight);

}  // namespace depthmot::core::kernels
