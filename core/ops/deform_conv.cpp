#include "core/ops/deform_conv.h"

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/deform_conv2d.h"
#include "core/ops/activation.h"
#include "core/ops/conv_geometry.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

constexpr const char* kOp = "deform_conv2d";

void check_dtype(const Tensor& t, const Tensor& input, const char* what) {
  DM_CHECK(t.dtype() == input.dtype(), kOp, "expected ", what, " of the input's dtype ",
           dtype_name(input.dtype()), ", got ", dtype_name(t.dtype()));
}

// The conv2d geometry and tensor checks, then those of offset [N, 2 kH kW, H_out, W_out] and mask
// [N, kH kW, H_out, W_out].
kernels::ConvGeometry check_deform(const Tensor& input, const Tensor& offset, const Tensor& mask,
                                   const Tensor& weight, const Tensor& bias, const Conv2dOptions& o) {
  const kernels::ConvGeometry p = conv_geometry(input, weight, bias, o, kOp);
  DM_CHECK(offset.defined(), kOp, "expected a defined offset, got an undefined one");
  check_dtype(offset, input, "an offset");
  const Shape offset_shape{p.batch, 2 * p.taps(), p.out_h, p.out_w};
  DM_CHECK(offset.sizes() == offset_shape, kOp, "expected offset of shape ", offset_shape, " for input ",
           input.sizes(), " and weight ", weight.sizes(), ", got ", offset.sizes());
  if (mask.defined()) {
    check_dtype(mask, input, "a mask");
    const Shape mask_shape{p.batch, p.taps(), p.out_h, p.out_w};
    DM_CHECK(mask.sizes() == mask_shape, kOp, "expected mask of shape ", mask_shape, " for input ",
             input.sizes(), " and weight ", weight.sizes(), ", got ", mask.sizes());
  }
  return p;
}

// Detached first so that making them contiguous records nothing.
Tensor plain(const Tensor& t) {
  return t.defined() ? t.detach().contiguous() : Tensor();
}

template <class T>
const T* ptr(const Tensor& t) {
  return t.defined() ? t.data<T>() : nullptr;
}
template <class T>
T* out_ptr(const Tensor& t) {
  return t.defined() ? t.data<T>() : nullptr;
}

}  // namespace

namespace {

Tensor deform_impl(const char* op, const Tensor& input, const Tensor& offset, const Tensor& mask,
                   const Tensor& weight, const Tensor& bias, const Conv2dOptions& options, bool relu) {
  DM_PROFILE_OP(op);
  const kernels::ConvGeometry p = check_deform(input, offset, mask, weight, bias, options);
  profiler::add_flops(2 * p.macs());
  const Tensor x = plain(input), off = plain(offset), m = plain(mask), w = plain(weight), b = plain(bias);
  Tensor out = empty({p.batch, p.out_channels, p.out_h, p.out_w}, input.dtype());
  dispatch_floating(input.dtype(), kOp, [&](auto tag) {
    using T = decltype(tag);
    kernels::deform_conv2d_forward<T>(p, x.data<T>(), off.data<T>(), ptr<T>(m), w.data<T>(), ptr<T>(b),
                                      out.data<T>(), relu);
  });
  struct Needs {
    bool x, off, m, w, b;
  };
  const Needs need{input.requires_grad(), offset.requires_grad(), mask.defined() && mask.requires_grad(),
                   weight.requires_grad(), bias.defined() && bias.requires_grad()};
  const bool need_samples = need.x || need.off || need.m || need.w;
  auto keep = [&](const Tensor& t) { return need_samples ? save(t) : SavedTensor(); };
  const bool track = needs_grad({input, offset, mask, weight, bias});
  return record(op, out, {input, offset, mask, weight, bias},
                [p, need, xs = keep(x), offs = keep(off), ms = keep(m), ws = keep(w),
                 ys = relu && track ? save(out) : SavedTensor()](const Tensor& grad) {
                  profiler::add_flops(2 * p.macs() * (int(need.x) + int(need.w)));
                  const Tensor g = ys.defined() ? relu_backward(grad, ys.get()) : grad.contiguous();
                  auto make = [&](bool needed, const Shape& sizes) {
                    return needed ? empty(sizes, g.dtype()) : Tensor();
                  };
                  const int64_t kk = p.taps();
                  Tensor gx = make(need.x, {p.batch, p.in_channels, p.in_h, p.in_w});
                  Tensor goff = make(need.off, {p.batch, 2 * kk, p.out_h, p.out_w});
                  Tensor gm = make(need.m, {p.batch, kk, p.out_h, p.out_w});
                  Tensor gw = make(need.w, {p.out_channels, p.in_per_group(), p.kernel_h, p.kernel_w});
                  Tensor gb = make(need.b, {p.out_channels});
                  dispatch_floating(g.dtype(), kOp, [&](auto tag) {
                    using T = decltype(tag);
                    auto in = [](const SavedTensor& s) { return s.defined() ? ptr<T>(s.get()) : nullptr; };
                    kernels::deform_conv2d_backward<T>(p, in(xs), in(offs), in(ms), in(ws), g.data<T>(),
                                                       out_ptr<T>(gx), out_ptr<T>(goff), out_ptr<T>(gm),
                                                       out_ptr<T>(gw), out_ptr<T>(gb));
                  });
                  return std::vector<Tensor>{gx, goff, gm, gw, gb};
                });
}

}  // namespace

Tensor deform_conv2d(const Tensor& input, const Tensor& offset, const Tensor& mask, const Tensor& weight,
                     const Tensor& bias, const Conv2dOptions& options) {
  return deform_impl(kOp, input, offset, mask, weight, bias, options, false);
}

Tensor deform_conv2d_relu(const Tensor& input, const Tensor& offset, const Tensor& mask, const Tensor& weight,
                          const Tensor& bias, const Conv2dOptions& options) {
  return deform_impl("deform_conv2d_relu", input, offset, mask, weight, bias, options, true);
}

}  // namespace depthmot::core
