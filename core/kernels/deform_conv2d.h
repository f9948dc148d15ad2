#pragma once
// Modulated deformable convolution (DCNv2, one deformable group) kernels: raw pointers, no autograd, each
// with a naive `*_ref` twin used as the test oracle.
//
// Layouts, all contiguous: input [N, C_in, H, W]; offset [N, 2 kH kW, H_out, W_out] with channel 2k the y
// (row) and 2k + 1 the x offset of tap k = i kW + j; mask [N, kH kW, H_out, W_out] (null means all ones);
// weight [C_out, C_in / groups, kH, kW]; bias [C_out]; output [N, C_out, H_out, W_out].
// Tap k of output (oy, ox) samples channel ci at y = oy stride_h - pad_h + i dil_h + dy and
// x = ox stride_w - pad_w + j dil_w + dx: bilinear interpolation of the four neighbours with those outside
// the image taken as 0, and 0 altogether unless -1 < y < H and -1 < x < W (DCNv2's rules). The sample is
// multiplied by the mask, and output = sum over (ci in the group, k) of weight * sample, plus bias.
//
// Sampling splits each offset into floor and fraction before the integer base is added, so that the
// fraction is exact in float32 and a sample within a rounding error of an integer keeps its side (as the
// reference, which samples in double; the gradient's kinks lie there).
//
// The fast kernels work on tiles of output pixels of one image. The input is first copied into a
// zero-bordered channels-last image, so that a bilinear sample of all the channels of a group at one point
// is four contiguous vector loads (no bounds checks) times four weights computed once per (pixel, tap).
// Deformable im2col fills a pixel-major column buffer [tile, run of (tap, channel) columns] (up to 576 at a
// time, all the taps of a pixel in one go), whose blocks of 128 columns are multiplied with the weight on a
// register-blocked 6 x 64 micro-kernel into a pixel-major output tile, which is transposed into the output
// with the bias (and the ReLU) added. Backward, per run of columns: the column gradient dY^T x W, one
// sampling pass that yields grad_offset and grad_mask (from four per-neighbour channel sums) and scatters
// grad_input into channels-last partial images, and grad_weight += dY x col. The tiles are cut into a fixed
// number of slices (4, or 2 for a weight larger than L2), each summed in order into its own partial images
// and grad_weight by one thread, and the partials are added in slice order: results depend neither on the
// run nor on the thread count. Float32 runs on AVX-512 when compiled for it; float64 runs the same loops in
// plain C++. The per-thread buffers (up to five input-sized images for the backward) are kept between calls.

#include <cstdint>

#include "core/kernels/conv_geometry.h"

namespace depthmot::core::kernels {

/// output (overwritten) = deform_conv2d(input, offset, mask, weight) + bias, or max(0, that) with relu; mask
/// and bias may be null.
template <class T>
void deform_conv2d_forward(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                           const T* weight, const T* bias, T* output, bool relu = false);

/// Gradients from grad_output [N, C_out, H_out, W_out], each overwritten and skipped when null: grad_input
/// (like input), grad_offset (like offset), grad_mask (like mask; needs mask), grad_weight (like weight),
/// grad_bias [C_out].
template <class T>
void deform_conv2d_backward(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                            const T* weight, const T* grad_output, T* grad_input, T* grad_offset,
                            T* grad_mask, T* grad_weight, T* grad_bias);

/// Direct loops over every (output, channel, tap), bilinear sampling in double; the oracle for the above.
template <class T>
void deform_conv2d_forward_ref(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                               const T* weight, const T* bias, T* output);
template <class T>
void deform_conv2d_backward_ref(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                                const T* weight, const T* grad_output, T* grad_input, T* grad_offset,
                                T* grad_mask, T* grad_weight, T* grad_bias);

}  // namespace depthmot::core::kernels
