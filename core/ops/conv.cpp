#include "core/ops/conv.h"

#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/conv2d.h"

namespace depthmot::core {
namespace {

std::string pair_str(const std::array<int64_t, 2>& v) {
  return str_cat("(", v[0], ", ", v[1], ")");
}

kernels::Conv2dParams check_conv2d(const Tensor& input, const Tensor& weight, const Tensor& bias,
                                   const Conv2dOptions& o) {
  const char* op = "conv2d";
  DM_CHECK(input.defined() && weight.defined(), op,
           "expected defined input and weight, got an undefined one");
  DM_CHECK(input.dim() == 4, op, "expected 4-D input [N, C, H, W], got ", input.sizes());
  DM_CHECK(weight.dim() == 4, op, "expected 4-D weight [C_out, C_in / groups, kH, kW], got ", weight.sizes());
  DM_CHECK(is_floating(input.dtype()), op, "expected a float32 or float64 input, got ",
           dtype_name(input.dtype()));
  DM_CHECK(weight.dtype() == input.dtype(), op, "expected a weight of the input's dtype ",
           dtype_name(input.dtype()), ", got ", dtype_name(weight.dtype()));
  DM_CHECK(o.groups >= 1, op, "expected groups >= 1, got ", o.groups);
  DM_CHECK(o.stride[0] >= 1 && o.stride[1] >= 1, op, "expected strides >= 1, got ", pair_str(o.stride));
  DM_CHECK(o.dilation[0] >= 1 && o.dilation[1] >= 1, op, "expected dilations >= 1, got ",
           pair_str(o.dilation));
  DM_CHECK(o.padding[0] >= 0 && o.padding[1] >= 0, op, "expected paddings >= 0, got ", pair_str(o.padding));
  DM_CHECK(weight.size(0) >= 1 && weight.size(1) >= 1 && weight.size(2) >= 1 && weight.size(3) >= 1, op,
           "expected a non-empty weight, got ", weight.sizes());
  DM_CHECK(weight.size(0) % o.groups == 0, op, "expected C_out divisible by groups ", o.groups,
           ", got weight ", weight.sizes());
  DM_CHECK(input.size(1) == weight.size(1) * o.groups, op, "expected input with ", weight.size(1) * o.groups,
           " channels (weight ", weight.sizes(), " x groups ", o.groups, "), got ", input.sizes());
  if (bias.defined()) {
    DM_CHECK(bias.dtype() == input.dtype(), op, "expected a bias of the input's dtype ",
             dtype_name(input.dtype()), ", got ", dtype_name(bias.dtype()));
    DM_CHECK(bias.dim() == 1 && bias.size(0) == weight.size(0), op, "expected bias of shape ",
             Shape{weight.size(0)}, ", got ", bias.sizes());
  }
  kernels::Conv2dParams p;
  p.batch = input.size(0);
  p.in_channels = input.size(1);
  p.in_h = input.size(2);
  p.in_w = input.size(3);
  p.out_channels = weight.size(0);
  p.kernel_h = weight.size(2);
  p.kernel_w = weight.size(3);
  p.stride_h = o.stride[0];
  p.stride_w = o.stride[1];
  p.pad_h = o.padding[0];
  p.pad_w = o.padding[1];
  p.dil_h = o.dilation[0];
  p.dil_w = o.dilation[1];
  p.groups = o.groups;
  kernels::conv2d_output_size(p);
  DM_CHECK(p.out_h >= 1 && p.out_w >= 1, op, "expected an output of at least 1x1, got ", p.out_h, "x",
           p.out_w, " from input ", input.sizes(), " with weight ", weight.sizes(), ", padding ",
           pair_str(o.padding), ", dilation ", pair_str(o.dilation));
  return p;
}

}  // namespace

Tensor conv2d(const Tensor& input, const Tensor& weight, const Tensor& bias, const Conv2dOptions& options) {
  kernels::Conv2dParams p = check_conv2d(input, weight, bias, options);
  const Tensor x = input.contiguous(), w = weight.contiguous();
  if (!grad_mode_enabled() && w.is_same(weight)) {
    // Inference: let the kernel keep its packed copy of these weights (keyed by contents identity).
    p.weight_id = weight.storage()->id();
    p.weight_version = weight.storage()->version();
    p.weight_offset = weight.offset();
  }
  const Tensor b = bias.defined() ? bias.contiguous() : Tensor();
  Tensor out = empty({p.batch, p.out_channels, p.out_h, p.out_w}, input.dtype());
  if (p.batch > 0) {
    dispatch_floating(input.dtype(), "conv2d", [&](auto tag) {
      using T = decltype(tag);
      kernels::conv2d_forward<T>(p, x.data<T>(), w.data<T>(), b.defined() ? b.data<T>() : nullptr,
                                 out.data<T>());
    });
  }
  const bool need_x = input.requires_grad(), need_w = weight.requires_grad();
  const bool need_b = bias.defined() && bias.requires_grad();
  // Save only what the requested gradients read: the input for grad_weight, the weight for grad_input.
  return record("conv2d", out, {input, weight, bias},
                [xs = need_w ? save(x) : SavedTensor(), ws = need_x ? save(w) : SavedTensor(), p, need_x,
                 need_w, need_b](const Tensor& grad) {
                  const Tensor g = grad.contiguous();
                  Tensor gx, gw, gb;
                  if (need_x) gx = empty({p.batch, p.in_channels, p.in_h, p.in_w}, g.dtype());
                  if (need_w)
                    gw = empty({p.out_channels, p.in_per_group(), p.kernel_h, p.kernel_w}, g.dtype());
                  if (need_b) gb = empty({p.out_channels}, g.dtype());
                  if (p.batch == 0) {
                    for (const Tensor& t : {gx, gw, gb})
                      if (t.defined()) t.zero_();
                    return std::vector<Tensor>{gx, gw, gb};
                  }
                  dispatch_floating(g.dtype(), "conv2d", [&](auto tag) {
                    using T = decltype(tag);
                    if (need_x)
                      kernels::conv2d_backward_input<T>(p, g.data<T>(), ws.get().data<T>(), gx.data<T>());
                    if (need_w || need_b)
                      kernels::conv2d_backward_weight<T>(p, need_w ? xs.get().data<T>() : nullptr,
                                                         g.data<T>(), need_w ? gw.data<T>() : nullptr,
                                                         need_b ? gb.data<T>() : nullptr);
                  });
                  return std::vector<Tensor>{gx, gw, gb};
                });
}

}  // namespace depthmot::core
