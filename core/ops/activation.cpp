#include "core/ops/activation.h"

#include <cmath>

#include "core/autograd/engine.h"
#include "core/autograd/node.h"
#include "core/kernels/vec_math.h"
#include "core/ops/map.h"
#include "core/profiler.h"

namespace depthmot::core {

using detail::map1;
using detail::map2;
using detail::vmap1;
using detail::vmap2;
namespace vec = kernels::vec;

// The lambdas are generic over the value type V: double, float, or a float32 packet (vec::F32), so one
// formula serves both dtypes (see detail::vmap1). Constants are written V(c) to take the right width.

Tensor sigmoid(const Tensor& x) {
  DM_PROFILE_OP("sigmoid");
  Tensor out = vmap1("sigmoid", x, [](auto v) { return vec::sigmoid(v); });
  return record("sigmoid", out, {x}, [od = save(out)](const Tensor& g) {
    return std::vector<Tensor>{
        map2("sigmoid_backward", g, od, [](auto gv, auto y) { return gv * y * (1 - y); })};
  });
}

Tensor tanh(const Tensor& x) {
  DM_PROFILE_OP("tanh");
  Tensor out = vmap1(
      "tanh", x, [](auto v) { return vec::tanh(v); }, 4);
  return record("tanh", out, {x}, [od = save(out)](const Tensor& g) {
    return std::vector<Tensor>{
        map2("tanh_backward", g, od, [](auto gv, auto y) { return gv * (1 - y * y); })};
  });
}

Tensor relu_backward(const Tensor& grad, const Tensor& output) {
  return map2("relu_backward", grad, output, [](auto gv, auto y) { return y > 0 ? gv : decltype(gv)(0); });
}

Tensor relu(const Tensor& x) {
  DM_PROFILE_OP("relu");
  // !(v <= 0) rather than v > 0: NaN propagates, as in PyTorch.
  Tensor out = map1<detail::Types::Numeric>("relu", x, [](auto v) { return !(v <= 0) ? v : decltype(v)(0); });
  return record("relu", out, {x},
                [od = save(out)](const Tensor& g) { return std::vector<Tensor>{relu_backward(g, od)}; });
}

Tensor add_relu(const Tensor& a, const Tensor& b) {
  DM_PROFILE_OP("add_relu");
  Tensor out = map2<detail::Types::Floating>("add_relu", a, b, [](auto x, auto y) {
    const auto v = x + y;
    return !(v <= 0) ? v : decltype(v)(0);
  });
  return record("add_relu", out, {a, b}, [od = save(out), sa = a.sizes(), sb = b.sizes()](const Tensor& g) {
    const Tensor m = relu_backward(g, od);
    return std::vector<Tensor>{sum_to(m, sa), sum_to(m, sb)};
  });
}

Tensor elu(const Tensor& x, double alpha) {
  DM_PROFILE_OP("elu");
  Tensor out = vmap1("elu", x, [alpha](auto v) {
    using V = decltype(v);
    return vec::select(v > V(0.0f), v, V(alpha) * vec::expm1(v));
  });
  // With alpha > 0, y > 0 exactly where x > 0, so only the output is kept (not the input as well).
  const bool from_output = alpha > 0;
  return record("elu", out, {x},
                [xd = from_output ? SavedTensor() : save(x), od = save(out), alpha](const Tensor& g) {
                  if (!xd.defined())
                    return std::vector<Tensor>{vmap2(
                        "elu_backward", g, od,
                        [alpha](auto gv, auto y) {
                          using V = decltype(y);
                          return vec::select(y > V(0.0f), gv, gv * (y + V(alpha)));
                        },
                        1)};
                  Tensor gx = detail::map3("elu_backward", xd, g, od, [alpha](auto v, auto gv, auto y) {
                    using T = decltype(v);
                    return v > 0 ? gv : gv * (y + T(alpha));
                  });
                  return std::vector<Tensor>{gx};
                });
}

Tensor log_sigmoid(const Tensor& x) {
  DM_PROFILE_OP("log_sigmoid");
  Tensor out = vmap1(
      "log_sigmoid", x, [](auto v) { return vec::log_sigmoid(v); }, 4);
  return record("log_sigmoid", out, {x}, [xd = save(x)](const Tensor& g) {
    return std::vector<Tensor>{
        vmap2("log_sigmoid_backward", g, xd, [](auto gv, auto v) { return gv * vec::sigmoid(-v); })};
  });
}

Tensor softplus(const Tensor& x, double beta, double threshold) {
  DM_PROFILE_OP("softplus");
  // Linear above the threshold (PyTorch's rule); below it the stable max(z, 0) + log1p(exp(-|z|)), which is
  // log1p(exp(z)) without its overflow for large thresholds.
  Tensor out = vmap1(
      "softplus", x,
      [beta, threshold](auto v) {
        using V = decltype(v);
        V z = v * V(beta);
        return vec::select(z > V(threshold), v, vec::softplus(z) / V(beta));
      },
      4);
  return record("softplus", out, {x}, [xd = save(x), beta, threshold](const Tensor& g) {
    return std::vector<Tensor>{vmap2("softplus_backward", g, xd, [beta, threshold](auto gv, auto v) {
      using V = decltype(v);
      V z = v * V(beta);
      return vec::select(z > V(threshold), gv, gv * vec::sigmoid(z));
    })};
  });
}

}  // namespace depthmot::core
