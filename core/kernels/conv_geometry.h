#pragma once
// The geometry of one 2-D convolution, shared by the conv2d, conv_transpose2d and deform_conv2d kernels.
//
// "Input" and "output" are those of the op's forward pass: input [batch, in_channels, in_h, in_w], output
// [batch, out_channels, out_h, out_w], channels split into `groups` groups. A convolution (conv2d,
// deform_conv2d) maps output pixel (y, x) with tap (i, j) to input pixel
// (y stride_h - pad_h + i dil_h, x stride_w - pad_w + j dil_w); a transposed convolution maps input pixel
// (y, x) with tap (i, j) to that output pixel. The weight layouts are the kernels' (see their headers).
// core/ops/conv_geometry.h fills and validates a ConvGeometry from tensor shapes and op options.

#include <cstdint>

namespace depthmot::core::kernels {

struct ConvGeometry {
  int64_t batch = 1, in_channels = 1, out_channels = 1, groups = 1;
  int64_t in_h = 1, in_w = 1;
  int64_t kernel_h = 1, kernel_w = 1;
  int64_t stride_h = 1, stride_w = 1, pad_h = 0, pad_w = 0, dil_h = 1, dil_w = 1;
  int64_t out_pad_h = 0, out_pad_w = 0;  // transposed convolutions only
  int64_t out_h = 1, out_w = 1;

  int64_t in_per_group() const { return in_channels / groups; }
  int64_t out_per_group() const { return out_channels / groups; }
  int64_t taps() const { return kernel_h * kernel_w; }
  /// Multiply-adds of the forward pass (a transposed convolution's: input pixels x out / groups x taps).
  double macs() const {
    const double pixels = transposed ? double(in_h) * double(in_w) : double(out_h) * double(out_w);
    const double channels = transposed ? double(in_channels) * double(out_per_group())
                                       : double(out_channels) * double(in_per_group());
    return double(batch) * pixels * channels * double(taps());
  }
  bool transposed = false;  // set by conv_transpose_geometry
};

/// Output length of a convolution along one axis: (in + 2 pad - dil (k - 1) - 1) / stride + 1, or 0 when the
/// dilated kernel does not fit in the padded input.
inline int64_t conv_output_size(int64_t in, int64_t kernel, int64_t stride, int64_t pad, int64_t dil) {
  const int64_t span = in + 2 * pad - dil * (kernel - 1) - 1;
  return span < 0 ? 0 : span / stride + 1;
}

/// Output length of a transposed convolution along one axis: (in - 1) stride - 2 pad + dil (k - 1) +
/// out_pad + 1 (may be < 1, which callers must reject).
inline int64_t conv_transpose_output_size(int64_t in, int64_t kernel, int64_t stride, int64_t pad,
                                          int64_t dil, int64_t out_pad) {
  return (in - 1) * stride - 2 * pad + dil * (kernel - 1) + out_pad + 1;
}

}  // namespace depthmot::core::kernels
