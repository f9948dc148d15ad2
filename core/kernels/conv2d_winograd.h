#pragma once
// Winograd F(4x4, 3x3) convolution for float 3x3 stride-1 convolutions (AVX-512 only; raw pointers, no
// autograd). Layouts as conv2d.h: input [N, C_in, H, W], weight [C_out, C_in, 3, 3] (OIHW), bias [C_out],
// output [N, C_out, H_out, W_out], all contiguous.
//
// The output is cut into 4x4 tiles (6x6 input windows). Four tiles in a row make a "quad" (16 output
// columns); four quads, from anywhere in the batch, fill the 16 vector lanes of a "group" (lane 4 j + i =
// tile j of quad i, the order an in-register 4x4 transpose of the quads' rows gives). Per block of up to
// 4 groups (64 tiles):
//   input transform  V[36][C_in][slots]    = B^T d B per channel (masked loads at the borders),
//   36 GEMMs         M[36][C_out][slots]   = U[36][C_out][C_in] x V (U = G g G^T, C_out padded to 6 k),
//   output transform out = A^T m A + bias, optional ReLU, stored straight into NCHW (partial tiles masked).
// Threads take contiguous runs of (block, output-channel chunk); every output element is computed by one
// fixed sequence of operations, so results do not depend on the thread count.
// Rounding: the transforms scale values by up to ~100 before the products are summed back, so errors are
// about 10x the direct path's (measured max |error| / max |output|: 7e-6 at 64 channels, 2e-5 at 512).

#include "core/kernels/conv2d.h"

namespace depthmot::core::kernels {

/// True when the Winograd path applies and is expected to be faster than conv2d_forward's direct path:
/// AVX-512 build, 3x3 kernel, stride 1, dilation 1, groups 1, pads <= 2, at least 8 input channels, and
/// an output that fills at least 64 tile slots (4x4 tiles, rows of tiles padded to multiples of 4) with at
/// least 6 output pixels per slot (e.g. 19 x 34 at batch 1, not 10 x 18 at batch 2).
bool conv2d_winograd_forward_applicable(const ConvGeometry& p);
/// out = conv(input, weight) + bias (bias may be null), then max(out, 0) when relu (NaN stays NaN).
/// Requires the geometry conditions of conv2d_winograd_forward_applicable (not its speed rule). The
/// weights are transformed on every call (into a block of the caching allocator).
void conv2d_winograd_forward(const ConvGeometry& p, const float* input, const float* weight,
                             const float* bias, float* out, bool relu);
/// True when conv2d_winograd_backward_input applies and is expected to be faster: the same rules on the
/// transposed problem (grad_out's out_channels reduced, grad_input's in_h x in_w produced).
bool conv2d_winograd_backward_input_applicable(const ConvGeometry& p);
/// grad_input (overwritten) of a 3x3 stride-1 conv: the Winograd convolution of grad_out with the weight
/// flipped and its channels swapped, padded by 2 - pad.
void conv2d_winograd_backward_input(const ConvGeometry& p, const float* grad_out, const float* weight,
                                    float* grad_input);
/// True when conv2d_winograd_backward_weight applies and is expected to be clearly (> 10%) faster than
/// conv2d_backward_weight's direct path: the forward's geometry rules, at least 12 input and 8 output
/// channels, and at least 16 4x4 output tiles (over the batch) with at least 8 output pixels per tile
/// (e.g. 16 x 16 at batch 1, not 10 x 18).
bool conv2d_winograd_backward_weight_applicable(const ConvGeometry& p);
/// grad_weight [C_out, C_in, 3, 3] (overwritten) of <conv(input, weight), grad_out>, no bias gradient:
/// input [N, C_in, H, W], grad_out [N, C_out, H_out, W_out]. Requires the geometry conditions of
/// conv2d_winograd_forward_applicable. dU = sum over tiles of (A dY A^T) * (B^T d B) per position of the
/// 6x6 transformed tile (36 GEMMs reducing over tiles), then grad_weight = G^T dU G. Thread-count
/// independent (fixed reduction order); measured max |error| / max |grad_weight| up to 1.1e-5 (16
/// channels at 320 x 576, batch 2: the most tiles), about 2x-5x the direct path's.
void conv2d_winograd_backward_weight(const ConvGeometry& p, const float* input, const float* grad_out,
                                     float* grad_weight);

}  // namespace depthmot::core::kernels
