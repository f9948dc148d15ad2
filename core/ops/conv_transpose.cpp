#include "core/ops/conv_transpose.h"

#include "core/autograd/node.h"
#include "core/kernels/conv_transpose2d.h"
#include "core/ops/conv_geometry.h"
#include "core/profiler.h"

namespace depthmot::core {

constexpr const char* kOp = "conv_transpose2d";

Tensor conv_transpose2d(const Tensor& input, const Tensor& weight, const Tensor& bias,
                        const ConvTranspose2dOptions& options) {
  DM_PROFILE_OP("conv_transpose2d");
  const kernels::ConvGeometry p = conv_transpose_geometry(input, weight, bias, options, kOp);
  profiler::add_flops(2 * p.macs());
  // Detached first so that making them contiguous records nothing.
  const Tensor x = input.detach().contiguous(), w = weight.detach().contiguous();
  const Tensor b = bias.defined() ? bias.detach().contiguous() : Tensor();
  Tensor out = empty({p.batch, p.out_channels, p.out_h, p.out_w}, input.dtype());
  dispatch_floating(input.dtype(), kOp, [&](auto tag) {
    using T = decltype(tag);
    kernels::conv_transpose2d_forward<T>(p, x.data<T>(), w.data<T>(), b.defined() ? b.data<T>() : nullptr,
                                         out.data<T>());
  });
  const bool need_x = input.requires_grad(), need_w = weight.requires_grad();
  const bool need_b = bias.defined() && bias.requires_grad();
  return record(
      kOp, out, {input, weight, bias},
      [p, need_x, need_w, need_b, xs = need_w ? save(x) : SavedTensor(),
       ws = need_x ? save(w) : SavedTensor()](const Tensor& grad) {
        profiler::add_flops(2 * p.macs() * (int(need_x) + int(need_w)));
        const Tensor g = grad.contiguous();
        Tensor gx, gw, gb;
        if (need_x) gx = empty({p.batch, p.in_channels, p.in_h, p.in_w}, g.dtype());
        if (need_w) gw = empty({p.in_channels, p.out_per_group(), p.kernel_h, p.kernel_w}, g.dtype());
        if (need_b) gb = empty({p.out_channels}, g.dtype());
        dispatch_floating(g.dtype(), kOp, [&](auto tag) {
          using T = decltype(tag);
          if (need_x)
            kernels::conv_transpose2d_backward_input<T>(p, g.data<T>(), ws.get().data<T>(), gx.data<T>());
          if (need_w || need_b)
            kernels::conv_transpose2d_backward_weight<T>(p, need_w ? xs.get().data<T>() : nullptr,
                                                         g.data<T>(), need_w ? gw.data<T>() : nullptr,
                                                         need_b ? gb.data<T>() : nullptr);
        });
        return std::vector<Tensor>{gx, gw, gb};
      });
}

}  // namespace depthmot::core
