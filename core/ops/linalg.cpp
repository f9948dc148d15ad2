#include "core/ops/linalg.h"

#include <algorithm>
#include <vector>

#include "core/autograd/engine.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/gemm.h"
#include "core/ops/elementwise.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

void check_operands(const char* op, const Tensor& a, const Tensor& b) {
  DM_CHECK(a.defined() && b.defined(), op, "expected defined tensors, got an undefined one");
  DM_CHECK(is_floating(a.dtype()) && is_floating(b.dtype()), op, "expected float32 or float64 tensors, got ",
           dtype_name(a.dtype()), " and ", dtype_name(b.dtype()));
  DM_CHECK(a.dtype() == b.dtype(), op, "expected tensors of one dtype, got ", dtype_name(a.dtype()), " and ",
           dtype_name(b.dtype()));
}

Shape batch_sizes(const Tensor& t) {
  return Shape(t.sizes().begin(), t.sizes().end() - 2);
}

// Strides of t's batch dims against the broadcast batch shape (0 where t is broadcast).
Shape batch_strides(const Tensor& t, const Shape& batch) {
  Shape st(batch.size(), 0);
  size_t lead = batch.size() - size_t(t.dim() - 2);
  for (size_t i = lead; i < batch.size(); ++i) {
    int64_t d = int64_t(i - lead);
    st[i] = t.size(d) == 1 ? 0 : t.stride(d);
  }
  return st;
}

// a [*a, m, k] @ b [*b, k, n] with broadcast batch dims (shapes already checked); no autograd.
Tensor product(const Tensor& a, const Tensor& b) {
  const int64_t m = a.size(-2), k = a.size(-1), n = b.size(-1);
  Shape batch = broadcast_shapes(batch_sizes(a), batch_sizes(b), "matmul");
  Shape out_sizes = batch;
  out_sizes.push_back(m);
  out_sizes.push_back(n);
  Tensor out = empty(out_sizes, a.dtype());
  const int64_t count = shape_numel(batch);
  if (count == 0 || m == 0 || n == 0) return out;

  Shape as = batch_strides(a, batch), bs = batch_strides(b, batch);
  std::vector<int64_t> ao(static_cast<size_t>(count)), bo(ao), co(ao);
  std::vector<int64_t> idx(batch.size(), 0);
  int64_t aoff = 0, boff = 0;
  for (int64_t i = 0; i < count; ++i) {
    ao[size_t(i)] = aoff;
    bo[size_t(i)] = boff;
    co[size_t(i)] = i * m * n;
    for (int64_t d = int64_t(batch.size()) - 1; d >= 0; --d) {  // odometer over the batch dims
      aoff += as[d];
      boff += bs[d];
      if (++idx[d] < batch[d]) break;
      aoff -= as[d] * batch[d];
      boff -= bs[d] * batch[d];
      idx[d] = 0;
    }
  }
  kernels::GemmParams p;
  p.m = m;
  p.n = n;
  p.k = k;
  p.a_row_stride = a.stride(-2);
  p.a_col_stride = a.stride(-1);
  p.b_row_stride = b.stride(-2);
  p.b_col_stride = b.stride(-1);
  p.c_row_stride = n;
  p.c_col_stride = 1;
  profiler::add_flops(2.0 * double(count) * double(m) * double(n) * double(k));
  dispatch_floating(a.dtype(), "matmul", [&](auto tag) {
    using T = decltype(tag);
    kernels::gemm_batched<T>(p, count, a.data<T>(), ao.data(), b.data<T>(), bo.data(), out.data<T>(),
                             co.data());
  });
  return out;
}

// The differentiable primitive behind matmul, mm and bmm: both operands at least 2-D.
Tensor product_op(const char* name, const Tensor& a, const Tensor& b) {
  Tensor out = product(a, b);
  const bool need_a = a.requires_grad(), need_b = b.requires_grad();
  // Save only what the requested gradients read.
  return record(name, out, {a, b},
                [ad = need_b ? save(a) : SavedTensor(), bd = need_a ? save(b) : SavedTensor(), sa = a.sizes(),
                 sb = b.sizes()](const Tensor& g) {
                  Tensor ga, gb;
                  if (bd.defined()) ga = sum_to(product(g, bd.get().transpose(-1, -2)), sa);
                  if (ad.defined()) gb = sum_to(product(ad.get().transpose(-1, -2), g), sb);
                  return std::vector<Tensor>{ga, gb};
                });
}

}  // namespace

Tensor matmul(const Tensor& a, const Tensor& b) {
  DM_PROFILE_OP("matmul");
  check_operands("matmul", a, b);
  DM_CHECK(a.dim() >= 1 && b.dim() >= 1, "matmul", "expected tensors with at least 1 dim, got ", a.sizes(),
           " and ", b.sizes());
  const int64_t k = a.size(-1);
  DM_CHECK(k == (b.dim() == 1 ? b.size(0) : b.size(-2)), "matmul", "expected matching inner dims, got ",
           a.sizes(), " and ", b.sizes());
  // A 1-D operand becomes a matrix; the dim added for it is removed from the result.
  Tensor a2 = a.dim() == 1 ? a.unsqueeze(0) : a;
  Tensor b2 = b.dim() == 1 ? b.unsqueeze(1) : b;
  Shape ab = batch_sizes(a2), bb = batch_sizes(b2);
  for (size_t i = 1; i <= std::min(ab.size(), bb.size()); ++i) {
    int64_t x = ab[ab.size() - i], y = bb[bb.size() - i];
    DM_CHECK(x == y || x == 1 || y == 1, "matmul", "expected broadcastable batch dims, got ", a.sizes(),
             " and ", b.sizes());
  }
  Tensor out;
  if (a2.dim() > 2 && b2.dim() == 2) {
    // [*, m, k] @ [k, n]: fold the batch into the rows for one large product (as PyTorch does).
    Shape sizes = a2.sizes();
    sizes.back() = b2.size(1);
    int64_t rows = shape_numel(Shape(sizes.begin(), sizes.end() - 1));
    out = product_op("matmul", a2.reshape({rows, k}), b2).view(sizes);
  } else {
    out = product_op("matmul", a2, b2);
  }
  if (a.dim() == 1) out = out.squeeze(-2);
  if (b.dim() == 1) out = out.squeeze(-1);
  return out;
}

Tensor mm(const Tensor& a, const Tensor& b) {
  DM_PROFILE_OP("mm");
  check_operands("mm", a, b);
  DM_CHECK(a.dim() == 2 && b.dim() == 2, "mm", "expected 2-D tensors, got ", a.sizes(), " and ", b.sizes());
  DM_CHECK(a.size(1) == b.size(0), "mm", "expected matching inner dims, got ", a.sizes(), " and ", b.sizes());
  return product_op("mm", a, b);
}

Tensor bmm(const Tensor& a, const Tensor& b) {
  DM_PROFILE_OP("bmm");
  check_operands("bmm", a, b);
  DM_CHECK(a.dim() == 3 && b.dim() == 3, "bmm", "expected 3-D tensors, got ", a.sizes(), " and ", b.sizes());
  DM_CHECK(a.size(0) == b.size(0), "bmm", "expected equal batch sizes, got ", a.sizes(), " and ", b.sizes());
  DM_CHECK(a.size(2) == b.size(1), "bmm", "expected matching inner dims, got ", a.sizes(), " and ",
           b.sizes());
  return product_op("bmm", a, b);
}

Tensor linear(const Tensor& x, const Tensor& weight, const Tensor& bias) {
  DM_PROFILE_OP("linear");
  DM_CHECK(x.defined() && weight.defined(), "linear",
           "expected defined input and weight, got an undefined one");
  DM_CHECK(weight.dim() == 2, "linear", "expected a 2-D weight [out, in], got ", weight.sizes());
  DM_CHECK(x.dim() >= 1 && x.size(-1) == weight.size(1), "linear", "expected input of shape [*, ",
           weight.size(1), "] for weight ", weight.sizes(), ", got ", x.sizes());
  check_operands("linear", x, weight);
  if (bias.defined()) {
    DM_CHECK(bias.sizes() == Shape{weight.size(0)}, "linear", "expected bias of shape ",
             Shape{weight.size(0)}, ", got ", bias.sizes());
    check_operands("linear", x, bias);
  }
  Tensor y = matmul(x, weight.t());
  return bias.defined() ? add(y, bias) : y;
}

}  // namespace depthmot::core
