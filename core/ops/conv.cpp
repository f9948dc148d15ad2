#include "core/ops/conv.h"

#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/conv2d.h"
#include "core/ops/activation.h"
#include "core/ops/conv_geometry.h"
#include "core/profiler.h"

namespace depthmot::core {

namespace {

Tensor conv2d_impl(const char* op, const Tensor& input, const Tensor& weight, const Tensor& bias,
                   const Conv2dOptions& options, bool relu) {
  DM_PROFILE_OP(op);
  const kernels::ConvGeometry p = conv_geometry(input, weight, bias, options, "conv2d");
  profiler::add_flops(2 * p.macs());
  DM_CHECK(weight.numel() > 0, "conv2d", "expected a non-empty weight, got ", weight.sizes());
  const Tensor x = input.contiguous(), w = weight.contiguous();
  kernels::WeightIdentity weight_id;
  if (!grad_mode_enabled() && w.is_same(weight)) {
    // Inference: let the kernel keep its packed copy of these weights (keyed by contents identity).
    weight_id.id = weight.storage()->id();
    weight_id.version = weight.storage()->version();
    weight_id.offset = weight.offset();
  }
  const Tensor b = bias.defined() ? bias.contiguous() : Tensor();
  Tensor out = empty({p.batch, p.out_channels, p.out_h, p.out_w}, input.dtype());
  if (p.batch > 0) {
    dispatch_floating(input.dtype(), "conv2d", [&](auto tag) {
      using T = decltype(tag);
      kernels::conv2d_forward<T>(p, x.data<T>(), w.data<T>(), b.defined() ? b.data<T>() : nullptr,
                                 out.data<T>(), weight_id, relu);
    });
  }
  const bool need_x = input.requires_grad(), need_w = weight.requires_grad();
  const bool need_b = bias.defined() && bias.requires_grad();
  // Save only what the requested gradients read: the input for grad_weight, the weight for grad_input.
  // With the fused ReLU the output is saved too: the gradient passes where it is positive.
  const bool track = needs_grad({input, weight, bias});
  return record(
      op, out, {input, weight, bias},
      [xs = need_w ? save(x) : SavedTensor(), ws = need_x ? save(w) : SavedTensor(),
       ys = relu && track ? save(out) : SavedTensor(), p, need_x, need_w, need_b](const Tensor& grad) {
        profiler::add_flops(2 * p.macs() * (int(need_x) + int(need_w)));
        const Tensor g = ys.defined() ? relu_backward(grad, ys.get()) : grad.contiguous();
        Tensor gx, gw, gb;
        if (need_x) gx = empty({p.batch, p.in_channels, p.in_h, p.in_w}, g.dtype());
        if (need_w) gw = empty({p.out_channels, p.in_per_group(), p.kernel_h, p.kernel_w}, g.dtype());
        if (need_b) gb = empty({p.out_channels}, g.dtype());
        if (p.batch == 0) {
          for (const Tensor& t : {gx, gw, gb})
            if (t.defined()) t.zero_();
          return std::vector<Tensor>{gx, gw, gb};
        }
        dispatch_floating(g.dtype(), "conv2d", [&](auto tag) {
          using T = decltype(tag);
          if (need_x) kernels::conv2d_backward_input<T>(p, g.data<T>(), ws.get().data<T>(), gx.data<T>());
          if (need_w || need_b)
            kernels::conv2d_backward_weight<T>(p, need_w ? xs.get().data<T>() : nullptr, g.data<T>(),
                                               need_w ? gw.data<T>() : nullptr,
                                               need_b ? gb.data<T>() : nullptr);
        });
        return std::vector<Tensor>{gx, gw, gb};
      });
}

}  // namespace

Tensor conv2d(const Tensor& input, const Tensor& weight, const Tensor& bias, const Conv2dOptions& options) {
  return conv2d_impl("conv2d", input, weight, bias, options, false);
}

Tensor conv2d_relu(const Tensor& input, const Tensor& weight, const Tensor& bias,
                   const Conv2dOptions& options) {
  return conv2d_impl("conv2d_relu", input, weight, bias, options, true);
}

}  // namespace depthmot::core
