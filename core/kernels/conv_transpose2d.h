#pragma once
// 2-D transposed convolution kernels (raw pointers, no autograd): forward, backward-input and
// backward-weight/bias, each with a naive `*_ref` twin used as the test oracle.
//
// Layouts, all contiguous: input [N, C_in, H, W], weight [C_in, C_out / groups, kH, kW] (PyTorch's), output
// [N, C_out, H_out, W_out]. Input pixel (iy, ix) of channel ci in group g = ci / (C_in / groups) adds
// input * weight[ci, co - g C_out / groups, ky, kx] to output channel co of the same group at
// (iy stride_h - pad_h + ky dil_h, ix stride_w - pad_w + kx dil_w) when that lies inside the output.
// H_out = (H - 1) stride_h - 2 pad_h + dil_h (kH - 1) + out_pad_h + 1, likewise W_out (ConvGeometry's out_h,
// out_w; its in_channels / out_channels are C_in / C_out).
//
// Two fast algorithms:
//  - Direct: gathers over output phases (oy mod stride, ox mod stride) with the x taps as vectorisable
//    row loops, parallel over (image, group) or output channel. Chosen when a group is small
//    (C_in / groups * C_out / groups <= 16), e.g. the depthwise up-sampling layers of DLA.
//  - Gemm: per image and group, col = W_g^T x input_g then col2im (forward); im2col then W_g x col
//    (backward-input); input_g x col^T (backward-weight).
// Both are deterministic: every output element is summed by one thread in a fixed order.

#include <cstdint>

#include "core/kernels/conv_geometry.h"

namespace depthmot::core::kernels {

enum class ConvTransposeAlgo { Auto, Direct, Gemm };

/// The algorithm `algo` resolves to for this geometry (Auto: Direct for small groups, else Gemm).
ConvTransposeAlgo resolve_algo(const ConvGeometry& p, ConvTransposeAlgo algo = ConvTransposeAlgo::Auto);

/// output = conv_transpose2d(input, weight) + bias (bias may be null). Output is overwritten.
template <class T>
void conv_transpose2d_forward(const ConvGeometry& p, const T* input, const T* weight, const T* bias,
                              T* output, ConvTransposeAlgo algo = ConvTransposeAlgo::Auto);
/// grad_input [N, C_in, H, W] (overwritten) from grad_output [N, C_out, H_out, W_out]: a strided conv2d.
template <class T>
void conv_transpose2d_backward_input(const ConvGeometry& p, const T* grad_output, const T* weight,
                                     T* grad_input, ConvTransposeAlgo algo = ConvTransposeAlgo::Auto);
/// grad_weight [C_in, C_out / groups, kH, kW] and grad_bias [C_out] (either may be null), overwritten.
template <class T>
void conv_transpose2d_backward_weight(const ConvGeometry& p, const T* input, const T* grad_output,
                                      T* grad_weight, T* grad_bias,
                                      ConvTransposeAlgo algo = ConvTransposeAlgo::Auto);

/// Naive loops over every (input pixel, tap) with double accumulation; the oracle for the above.
template <class T>
void conv_transpose2d_forward_ref(const ConvGeometry& p, const T* input, const T* weight, const T* bias,
                                  T* output);
template <class T>
void conv_transpose2d_backward_input_ref(const ConvGeometry& p, const T* grad_output, const T* weight,
                                         T* grad_input);
template <class T>
void conv_transpose2d_backward_weight_ref(const ConvGeometry& p, const T* input, const T* grad_output,
                                          T* grad_weight, T* grad_bias);

}  // namespace depthmot::core::kernels
