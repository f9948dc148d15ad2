#pragma once
// Fills and validates the kernels' ConvGeometry (core/kernels/conv_geometry.h) for conv2d, deform_conv2d and
// conv_transpose2d: one set of checks, worded alike for the three ops. Failures throw std::invalid_argument
// "[op] expected ..., got ..." naming the shapes involved.

#include "core/kernels/conv_geometry.h"
#include "core/ops/conv.h"
#include "core/ops/conv_transpose.h"
#include "core/tensor.h"

namespace depthmot::core {

/// Geometry of a convolution (conv2d, deform_conv2d): input [N, C_in, H, W] and weight
/// [C_out, C_in / groups, kH, kW] give output [N, C_out, H_out, W_out] with
/// H_out = (H + 2 pad - dil (kH - 1) - 1) / stride + 1 (likewise W_out), which must be at least 1x1.
kernels::ConvGeometry conv_geometry(const Shape& input, const Shape& weight, const Conv2dOptions& options,
                                    const char* op = "conv2d");
/// Geometry of a transposed convolution: input [N, C_in, H, W] and weight [C_in, C_out / groups, kH, kW] give
/// output [N, C_out, H_out, W_out] with H_out = (H - 1) stride - 2 pad + dil (kH - 1) + output_padding + 1
/// (likewise W_out), which must be at least 1x1; output_padding must be smaller than stride or dilation.
kernels::ConvGeometry conv_transpose_geometry(const Shape& input, const Shape& weight,
                                              const ConvTranspose2dOptions& options,
                                              const char* op = "conv_transpose2d");

/// As above from the op's tensors, after the tensor checks: input and weight defined, float32 or float64 of
/// one dtype; bias, when defined, of that dtype and shape [C_out].
kernels::ConvGeometry conv_geometry(const Tensor& input, const Tensor& weight, const Tensor& bias,
                                    const Conv2dOptions& options, const char* op = "conv2d");
kernels::ConvGeometry conv_transpose_geometry(const Tensor& input, const Tensor& weight, const Tensor& bias,
                                              const ConvTranspose2dOptions& options,
                                              const char* op = "conv_transpose2d");

}  // namespace depthmot::core
