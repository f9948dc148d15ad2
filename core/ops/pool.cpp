#include "core/ops/pool.h"

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/pool2d.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

Shape pair(const std::array<int64_t, 2>& a) {
  return Shape{a[0], a[1]};
}

kernels::Pool2dParams make_params(const char* op, const Tensor& x, const Pool2dOptions& o) {
  DM_CHECK(x.defined(), op, "expected a defined input, got an undefined one");
  DM_CHECK(x.dim() == 4, op, "expected a 4-D input [N, C, H, W], got ", x.sizes());
  DM_CHECK(is_floating(x.dtype()), op, "expected a float32 or float64 tensor, got ", dtype_name(x.dtype()));
  DM_CHECK(x.size(2) > 0 && x.size(3) > 0, op, "expected non-empty spatial dims, got input ", x.sizes());
  DM_CHECK(o.kernel[0] > 0 && o.kernel[1] > 0, op, "expected a positive kernel, got kernel ", pair(o.kernel));
  DM_CHECK(o.stride[0] >= 0 && o.stride[1] >= 0, op,
           "expected a non-negative stride (0 = kernel), got stride ", pair(o.stride));
  DM_CHECK(o.dilation[0] > 0 && o.dilation[1] > 0, op, "expected a positive dilation, got dilation ",
           pair(o.dilation));
  DM_CHECK(o.padding[0] >= 0 && o.padding[1] >= 0 && 2 * o.padding[0] <= o.kernel[0] &&
               2 * o.padding[1] <= o.kernel[1],
           op, "expected padding between 0 and half the kernel, got padding ", pair(o.padding),
           " for kernel ", pair(o.kernel));
  kernels::Pool2dParams p;
  p.planes = x.size(0) * x.size(1);
  p.in_h = x.size(2);
  p.in_w = x.size(3);
  p.kernel_h = o.kernel[0];
  p.kernel_w = o.kernel[1];
  p.stride_h = o.stride[0] ? o.stride[0] : o.kernel[0];
  p.stride_w = o.stride[1] ? o.stride[1] : o.kernel[1];
  p.pad_h = o.padding[0];
  p.pad_w = o.padding[1];
  p.dilation_h = o.dilation[0];
  p.dilation_w = o.dilation[1];
  p.out_h = kernels::pool_output_size(p.in_h, p.kernel_h, p.stride_h, p.pad_h, p.dilation_h, o.ceil_mode);
  p.out_w = kernels::pool_output_size(p.in_w, p.kernel_w, p.stride_w, p.pad_w, p.dilation_w, o.ceil_mode);
  DM_CHECK(p.out_h >= 1 && p.out_w >= 1, op, "expected an output of at least 1x1, got output size ",
           Shape{p.out_h, p.out_w}, " for input ", x.sizes());
  return p;
}

Shape out_shape(const Tensor& x, const kernels::Pool2dParams& p) {
  return Shape{x.size(0), x.size(1), p.out_h, p.out_w};
}

MaxPool2dResult max_pool_impl(const Tensor& x, const Pool2dOptions& options, bool with_indices) {
  const kernels::Pool2dParams p = make_params("max_pool2d", x, options);
  const Tensor xc = x.contiguous();
  MaxPool2dResult r;
  r.values = empty(out_shape(x, p), x.dtype());
  if (with_indices) r.indices = empty(out_shape(x, p), DType::Int64);
  dispatch_floating(x.dtype(), "max_pool2d", [&](auto tag) {
    using T = decltype(tag);
    kernels::max_pool2d_forward<T>(p, xc.data<T>(), r.values.data<T>(),
                                   with_indices ? r.indices.data<int64_t>() : nullptr);
  });
  if (!with_indices) return r;
  r.values =
      record("max_pool2d", r.values, {x}, [p, sizes = x.sizes(), id = save(r.indices)](const Tensor& g) {
        const Tensor gc = g.contiguous();
        Tensor gx = empty(sizes, g.dtype());
        dispatch_floating(g.dtype(), "max_pool2d_backward", [&](auto tag) {
          using T = decltype(tag);
          kernels::max_pool2d_backward<T>(p, gc.data<T>(), id.get().data<int64_t>(), gx.data<T>());
        });
        return std::vector<Tensor>{gx};
      });
  return r;
}

}  // namespace

MaxPool2dResult max_pool2d_with_indices(const Tensor& x, const Pool2dOptions& options) {
  return max_pool_impl(x, options, true);
}

Tensor max_pool2d(const Tensor& x, const Pool2dOptions& options) {
  DM_PROFILE_OP("max_pool2d");
  return max_pool_impl(x, options, x.defined() && needs_grad({x})).values;
}

Tensor avg_pool2d(const Tensor& x, const Pool2dOptions& options, bool count_include_pad,
                  std::optional<int64_t> divisor_override) {
  DM_PROFILE_OP("avg_pool2d");
  DM_CHECK(options.dilation[0] == 1 && options.dilation[1] == 1, "avg_pool2d",
           "expected dilation [1, 1] for average pooling, got dilation ", pair(options.dilation));
  kernels::Pool2dParams p = make_params("avg_pool2d", x, options);
  DM_CHECK(!divisor_override || *divisor_override != 0, "avg_pool2d",
           "expected a nonzero divisor_override, got 0");
  p.count_include_pad = count_include_pad;
  p.divisor_override = divisor_override.value_or(0);
  const Tensor xc = x.contiguous();
  Tensor y = empty(out_shape(x, p), x.dtype());
  dispatch_floating(x.dtype(), "avg_pool2d", [&](auto tag) {
    using T = decltype(tag);
    kernels::avg_pool2d_forward<T>(p, xc.data<T>(), y.data<T>());
  });
  return record("avg_pool2d", y, {x}, [p, sizes = x.sizes()](const Tensor& g) {
    const Tensor gc = g.contiguous();
    Tensor gx = empty(sizes, g.dtype());
    dispatch_floating(g.dtype(), "avg_pool2d_backward", [&](auto tag) {
      using T = decltype(tag);
      kernels::avg_pool2d_backward<T>(p, gc.data<T>(), gx.data<T>());
    });
    return std::vector<Tensor>{gx};
  });
}

}  // namespace depthmot::core
