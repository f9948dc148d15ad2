#include "core/ops/conv_geometry.h"

#include <array>
#include <string>

#include "core/check.h"

namespace depthmot::core {
namespace {

using kernels::ConvGeometry;

Shape pair(const std::array<int64_t, 2>& a) {
  return {a[0], a[1]};
}

// Checks the ranks and the options both directions share, and fills every field but the output channels and
// size. `weight_layout` names the direction's weight dims.
ConvGeometry input_geometry(const char* op, const Shape& input, const Shape& weight,
                            const char* weight_layout, const std::array<int64_t, 2>& stride,
                            const std::array<int64_t, 2>& padding, const std::array<int64_t, 2>& dilation,
                            int64_t groups) {
  DM_CHECK(input.size() == 4, op, "expected a 4-D input [N, C_in, H, W], got ", input);
  DM_CHECK(weight.size() == 4, op, "expected a 4-D weight ", weight_layout, ", got ", weight);
  DM_CHECK(groups >= 1, op, "expected groups >= 1, got ", groups);
  DM_CHECK(stride[0] >= 1 && stride[1] >= 1, op, "expected stride >= 1, got ", pair(stride));
  DM_CHECK(dilation[0] >= 1 && dilation[1] >= 1, op, "expected dilation >= 1, got ", pair(dilation));
  DM_CHECK(padding[0] >= 0 && padding[1] >= 0, op, "expected padding >= 0, got ", pair(padding));
  ConvGeometry g;
  g.batch = input[0];
  g.in_channels = input[1];
  g.in_h = input[2];
  g.in_w = input[3];
  g.kernel_h = weight[2];
  g.kernel_w = weight[3];
  g.stride_h = stride[0];
  g.stride_w = stride[1];
  g.pad_h = padding[0];
  g.pad_w = padding[1];
  g.dil_h = dilation[0];
  g.dil_w = dilation[1];
  g.groups = groups;
  return g;
}

// `settings` lists the options that set the output size, for the message.
void check_output(const char* op, const ConvGeometry& g, const Shape& input, const Shape& weight,
                  const std::string& settings) {
  DM_CHECK(g.out_h >= 1 && g.out_w >= 1, op, "expected an output of at least 1x1, got ", g.out_h, "x",
           g.out_w, " from input ", input, " with weight ", weight, ", ", settings);
}

void check_tensors(const char* op, const Tensor& input, const Tensor& weight) {
  DM_CHECK(input.defined() && weight.defined(), op,
           "expected defined input and weight, got an undefined one");
  DM_CHECK(is_floating(input.dtype()), op, "expected a float32 or float64 input, got ",
           dtype_name(input.dtype()));
  DM_CHECK(weight.dtype() == input.dtype(), op, "expected a weight of the input's dtype ",
           dtype_name(input.dtype()), ", got ", dtype_name(weight.dtype()));
}

void check_bias(const char* op, const ConvGeometry& g, const Tensor& input, const Tensor& weight,
                const Tensor& bias) {
  if (!bias.defined()) return;
  DM_CHECK(bias.dtype() == input.dtype(), op, "expected a bias of the input's dtype ",
           dtype_name(input.dtype()), ", got ", dtype_name(bias.dtype()));
  DM_CHECK(bias.sizes() == Shape{g.out_channels}, op, "expected bias of shape ", Shape{g.out_channels},
           " for weight ", weight.sizes(), " and groups = ", g.groups, ", got ", bias.sizes());
}

}  // namespace

ConvGeometry conv_geometry(const Shape& input, const Shape& weight, const Conv2dOptions& o, const char* op) {
  ConvGeometry g = input_geometry(op, input, weight, "[C_out, C_in / groups, kH, kW]", o.stride, o.padding,
                                  o.dilation, o.groups);
  g.out_channels = weight[0];
  DM_CHECK(g.out_channels % g.groups == 0, op, "expected groups dividing the ", g.out_channels,
           " output channels, got groups = ", g.groups, " for weight ", weight);
  DM_CHECK(g.in_channels == weight[1] * g.groups, op, "expected input with ", weight[1] * g.groups,
           " channels for weight ", weight, " and groups = ", g.groups, ", got ", input);
  g.out_h = kernels::conv_output_size(g.in_h, g.kernel_h, g.stride_h, g.pad_h, g.dil_h);
  g.out_w = kernels::conv_output_size(g.in_w, g.kernel_w, g.stride_w, g.pad_w, g.dil_w);
  check_output(op, g, input, weight,
               str_cat("padding ", pair(o.padding), " and dilation ", pair(o.dilation)));
  return g;
}

ConvGeometry conv_transpose_geometry(const Shape& input, const Shape& weight, const ConvTranspose2dOptions& o,
                                     const char* op) {
  ConvGeometry g = input_geometry(op, input, weight, "[C_in, C_out / groups, kH, kW]", o.stride, o.padding,
                                  o.dilation, o.groups);
  for (int d = 0; d < 2; ++d)
    DM_CHECK(o.output_padding[d] >= 0 &&
                 (o.output_padding[d] < o.stride[d] || o.output_padding[d] < o.dilation[d]),
             op, "expected output_padding smaller than stride or dilation, got output_padding ",
             pair(o.output_padding), " with stride ", pair(o.stride), " and dilation ", pair(o.dilation));
  DM_CHECK(weight[0] % g.groups == 0, op, "expected groups dividing the ", weight[0],
           " input channels, got groups = ", g.groups, " for weight ", weight);
  DM_CHECK(g.in_channels == weight[0], op, "expected input with ", weight[0], " channels for weight ", weight,
           ", got ", input);
  g.out_channels = weight[1] * g.groups;
  g.transposed = true;
  g.out_pad_h = o.output_padding[0];
  g.out_pad_w = o.output_padding[1];
  g.out_h =
      kernels::conv_transpose_output_size(g.in_h, g.kernel_h, g.stride_h, g.pad_h, g.dil_h, g.out_pad_h);
  g.out_w =
      kernels::conv_transpose_output_size(g.in_w, g.kernel_w, g.stride_w, g.pad_w, g.dil_w, g.out_pad_w);
  check_output(op, g, input, weight,
               str_cat("stride ", pair(o.stride), ", padding ", pair(o.padding), ", output_padding ",
                       pair(o.output_padding), " and dilation ", pair(o.dilation)));
  return g;
}

ConvGeometry conv_geometry(const Tensor& input, const Tensor& weight, const Tensor& bias,
                           const Conv2dOptions& o, const char* op) {
  check_tensors(op, input, weight);
  const ConvGeometry g = conv_geometry(input.sizes(), weight.sizes(), o, op);
  check_bias(op, g, input, weight, bias);
  return g;
}

ConvGeometry conv_transpose_geometry(const Tensor& input, const Tensor& weight, const Tensor& bias,
                                     const ConvTranspose2dOptions& o, const char* op) {
  check_tensors(op, input, weight);
  const ConvGeometry g = conv_transpose_geometry(input.sizes(), weight.sizes(), o, op);
  check_bias(op, g, input, weight, bias);
  return g;
}

}  // namespace depthmot::core
