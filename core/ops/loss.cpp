#include "core/ops/loss.h"

#include <memory>
#include <vector>

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/ops/softmax.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

int64_t class_dim(const Tensor& input) {
  return input.dim() == 1 ? 0 : 1;
}

void check_loss_args(const char* op, const Tensor& input, const Tensor& target, const Tensor& weight) {
  DM_CHECK(input.defined() && target.defined(), op,
           "expected defined input and target, got an undefined one");
  DM_CHECK(is_floating(input.dtype()), op, "expected a float32 or float64 input, got ",
           dtype_name(input.dtype()));
  DM_CHECK(input.dim() >= 1, op, "expected input of shape [C], [N, C] or [N, C, d1, ...], got ",
           input.sizes());
  DM_CHECK(target.dtype() == DType::Int64, op, "expected an int64 target, got ", dtype_name(target.dtype()));
  Shape want = input.sizes();
  want.erase(want.begin() + class_dim(input));
  DM_CHECK(target.sizes() == want, op, "expected target of shape ", want, ", got ", target.sizes());
  if (!weight.defined()) return;
  const int64_t c = input.size(class_dim(input));
  DM_CHECK(weight.sizes() == Shape{c}, op, "expected weight of shape ", Shape{c}, ", got ", weight.sizes());
  DM_CHECK(weight.dtype() == input.dtype(), op, "expected weight of dtype ", dtype_name(input.dtype()),
           ", got ", dtype_name(weight.dtype()));
}

// Element offset, for each target position in row-major order, of class 0 in a tensor of `sizes`/`strides`.
std::vector<int64_t> position_offsets(const Shape& sizes, const Shape& strides, int64_t cdim) {
  Shape ps, pt;
  for (size_t d = 0; d < sizes.size(); ++d) {
    if (int64_t(d) == cdim) continue;
    ps.push_back(sizes[d]);
    pt.push_back(strides[d]);
  }
  std::vector<int64_t> out(size_t(shape_numel(ps)));
  std::vector<int64_t> idx(ps.size(), 0);
  int64_t off = 0;
  for (size_t p = 0; p < out.size(); ++p) {
    out[p] = off;
    for (int64_t d = int64_t(ps.size()) - 1; d >= 0; --d) {
      off += pt[d];
      if (++idx[d] < ps[d]) break;
      off -= pt[d] * ps[d];
      idx[d] = 0;
    }
  }
  return out;
}

// What the backward needs: per position its class (-1 when ignored) and weight, plus the mean's divisor.
struct NllSaved {
  std::vector<int64_t> cls;
  std::vector<double> w;
  double total_weight = 0;
};

Tensor nll_impl(const char* op, const Tensor& lp, const Tensor& target, int64_t ignore_index,
                Reduction reduction, const Tensor& weight) {
  check_loss_args(op, lp, target, weight);
  const int64_t cdim = class_dim(lp), c = lp.size(cdim);
  Tensor tc = target.contiguous();
  const int64_t* t = tc.data<int64_t>();
  const int64_t positions = tc.numel();
  auto saved = std::make_shared<NllSaved>();
  saved->cls.resize(size_t(positions));
  saved->w.resize(size_t(positions));
  std::vector<double> class_weight = weight.defined() ? weight.to_vector<double>() : std::vector<double>();
  for (int64_t p = 0; p < positions; ++p) {
    const int64_t v = t[p];
    if (v == ignore_index) {
      saved->cls[size_t(p)] = -1;
      continue;
    }
    DM_CHECK(v >= 0 && v < c, op, "expected target values in [0, ", c, ") or ignore_index ", ignore_index,
             ", got ", v);
    saved->cls[size_t(p)] = v;
    saved->w[size_t(p)] = weight.defined() ? class_weight[size_t(v)] : 1.0;
    saved->total_weight += saved->w[size_t(p)];
  }

  std::vector<int64_t> base = position_offsets(lp.sizes(), lp.strides(), cdim);
  const int64_t cstride = lp.stride(cdim);
  Tensor out = reduction == Reduction::None ? empty(target.sizes(), lp.dtype()) : empty({}, lp.dtype());
  dispatch_floating(lp.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    const T* x = lp.data<T>();
    T* o = out.data<T>();
    double acc = 0;
    for (int64_t p = 0; p < positions; ++p) {
      const int64_t k = saved->cls[size_t(p)];
      const double loss = k < 0 ? 0.0 : -saved->w[size_t(p)] * double(x[base[size_t(p)] + k * cstride]);
      if (reduction == Reduction::None) o[p] = T(loss);
      acc += loss;
    }
    if (reduction == Reduction::Sum) o[0] = T(acc);
    if (reduction == Reduction::Mean) o[0] = T(acc / saved->total_weight);  // 0 / 0 = NaN when all ignored
  });

  return record("nll_loss", out, {lp}, [saved, reduction, sizes = lp.sizes(), cdim](const Tensor& g) {
    Tensor gi = zeros(sizes, g.dtype());
    Tensor gc = g.contiguous();
    std::vector<int64_t> gbase = position_offsets(sizes, gi.strides(), cdim);
    const int64_t cstride = gi.stride(cdim);
    dispatch_floating(g.dtype(), "nll_loss_backward", [&](auto tag) {
      using T = decltype(tag);
      T* o = gi.data<T>();
      const T* gp = gc.data<T>();
      const double scale = reduction == Reduction::Mean ? 1.0 / saved->total_weight : 1.0;
      for (size_t p = 0; p < saved->cls.size(); ++p) {
        const int64_t k = saved->cls[p];
        if (k < 0) continue;
        const double gv = reduction == Reduction::None ? double(gp[p]) : double(gp[0]);
        o[gbase[p] + k * cstride] = T(-saved->w[p] * gv * scale);
      }
    });
    return std::vector<Tensor>{gi};
  });
}

}  // namespace

Tensor nll_loss(const Tensor& log_probs, const Tensor& target, int64_t ignore_index, Reduction reduction,
                const Tensor& weight) {
  DM_PROFILE_OP("nll_loss");
  return nll_impl("nll_loss", log_probs, target, ignore_index, reduction, weight);
}

Tensor cross_entropy(const Tensor& logits, const Tensor& target, int64_t ignore_index, Reduction reduction,
                     const Tensor& weight) {
  DM_PROFILE_OP("cross_entropy");
  // Validate first so that errors name cross_entropy rather than log_softmax.
  check_loss_args("cross_entropy", logits, target, weight);
  return nll_impl("cross_entropy", log_softmax(logits, class_dim(logits)), target, ignore_index, reduction,
                  weight);
}

}  // namespace depthmot::core
