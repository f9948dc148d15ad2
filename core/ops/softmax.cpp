#include "core/ops/softmax.h"

#include <vector>

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/softmax.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

Tensor softmax_forward(const char* op, const Tensor& x, int64_t dim, bool log) {
  DM_CHECK(x.defined(), op, "expected a defined tensor, got an undefined one");
  const kernels::SoftmaxParams p{x.sizes(), wrap_dim(dim, x.dim(), op), log};
  Tensor out = empty(x.sizes(), x.dtype());
  dispatch_floating(x.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    kernels::softmax_forward<T>(p, x.data<T>(), x.strides().data(), out.data<T>(), out.strides().data());
  });
  return out;
}

Tensor softmax_backward(const Tensor& g, const Tensor& y, int64_t dim, bool log) {
  const kernels::SoftmaxParams p{y.sizes(), dim, log};
  Tensor gx = empty(y.sizes(), y.dtype());
  dispatch_floating(y.dtype(), "softmax_backward", [&](auto tag) {
    using T = decltype(tag);
    kernels::softmax_backward<T>(p, g.data<T>(), g.strides().data(), y.data<T>(), y.strides().data(),
                                 gx.data<T>(), gx.strides().data());
  });
  return gx;
}

Tensor softmax_op(const char* op, const Tensor& x, int64_t dim, bool log) {
  Tensor out = softmax_forward(op, x, dim, log);
  int64_t d = wrap_dim(dim, x.dim(), op);
  return record(op, out, {x}, [yd = save(out), d, log](const Tensor& g) {
    return std::vector<Tensor>{softmax_backward(g, yd, d, log)};
  });
}

}  // namespace

Tensor softmax(const Tensor& x, int64_t dim) {
  DM_PROFILE_OP("softmax");
  return softmax_op("softmax", x, dim, false);
}
Tensor log_softmax(const Tensor& x, int64_t dim) {
  DM_PROFILE_OP("log_softmax");
  return softmax_op("log_softmax", x, dim, true);
}

}  // namespace depthmot::core
