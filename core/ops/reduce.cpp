#include "core/ops/reduce.h"

#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/reduce.h"
#include "core/ops/elementwise.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

struct Plan {
  std::vector<bool> reduced;
  Shape keep_sizes;  // output shape with keepdim
  Shape out_sizes;   // output shape as requested
  kernels::ReduceGeometry geometry;
};

Plan make_plan(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim, const char* op) {
  Plan p;
  p.reduced.assign(size_t(x.dim()), dims.empty());
  for (int64_t d : dims) {
    int64_t w = wrap_dim(d, x.dim(), op);
    if (x.dim() == 0) continue;
    DM_CHECK(!p.reduced[w], op, "expected each dim once, got ", Shape(dims));
    p.reduced[w] = true;
  }
  for (int64_t d = 0; d < x.dim(); ++d) {
    p.keep_sizes.push_back(p.reduced[d] ? 1 : x.size(d));
    if (!p.reduced[d] || keepdim) p.out_sizes.push_back(p.keep_sizes.back());
  }
  p.geometry = kernels::make_reduce_geometry(x.sizes(), x.strides(), p.reduced);
  return p;
}

Tensor sum_impl(const Tensor& x, const Plan& p, double scale) {
  DType out_dtype = is_floating(x.dtype()) ? x.dtype() : DType::Int64;
  Tensor out = empty(p.out_sizes, out_dtype);
  dispatch_all(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    using O = std::conditional_t<std::is_floating_point_v<T>, T, int64_t>;
    kernels::sum_kernel(x.sizes(), x.strides(), p.reduced, x.data<T>(), out.data<O>(), scale);
  });
  return out;
}

// Extremum over the reduced block: value and the linear index of its first occurrence. NaN wins.
template <class T>
std::pair<T, int64_t> extremum(const kernels::ReduceGeometry& g, const T* base, bool take_max) {
  T best = base[0];
  int64_t at = 0;
  bool first = true;
  kernels::for_each_reduced(g.inner, base, [&](T v, int64_t i) {
    if (first) {
      best = v;
      at = i;
      first = false;
      return;
    }
    if (best != best) return;
    if (v != v || (take_max ? v > best : v < best)) {
      best = v;
      at = i;
    }
  });
  return {best, at};
}

// A contiguous tensor seen as [outer, n, inner] around dim d.
struct DimSplit {
  int64_t outer = 1, n = 1, inner = 1;
};
DimSplit dim_split(const Shape& sizes, int64_t d) {
  DimSplit s;
  for (int64_t k = 0; k < int64_t(sizes.size()); ++k) (k < d ? s.outer : k == d ? s.n : s.inner) *= sizes[k];
  return s;
}

// extremum() over the middle dim of a contiguous [outer, n, inner] block, walking whole rows of `inner`.
// Splits [outer, inner] into units of whole outer rows or inner chunks for the threads.
template <class Fn>
void for_each_chunk(const DimSplit& s, Fn&& fn) {
  const int64_t chunk = std::min<int64_t>(s.inner, 4096), chunks = (s.inner + chunk - 1) / chunk;
  kernels::parallel_for(s.outer * chunks, std::max<int64_t>(1, (1 << 15) / std::max<int64_t>(s.n * chunk, 1)),
                        [&](int64_t begin, int64_t end) {
                          for (int64_t u = begin; u < end; ++u) {
                            const int64_t o = u / chunks, i0 = (u % chunks) * chunk;
                            fn(o, i0, std::min(i0 + chunk, s.inner));
                          }
                        });
}

// extremum() over the middle dim of a contiguous [outer, n, inner] block, walking whole rows of `inner`.
template <class T>
void extremum_contiguous(const DimSplit& s, const T* in, T* v, int64_t* ix, bool take_max) {
  for_each_chunk(s, [&](int64_t o, int64_t i0, int64_t i1) {
    const T* src = in + o * s.n * s.inner;
    T* vo = v + o * s.inner;
    int64_t* io = ix + o * s.inner;
    for (int64_t i = i0; i < i1; ++i) {
      vo[i] = src[i];
      io[i] = 0;
    }
    for (int64_t k = 1; k < s.n; ++k) {
      const T* row = src + k * s.inner;
      for (int64_t i = i0; i < i1; ++i) {
        const T best = vo[i], c = row[i];
        const bool take = best == best && (c != c || (take_max ? c > best : c < best));
        vo[i] = take ? c : best;
        io[i] = take ? k : io[i];
      }
    }
  });
}

Tensor extremum_values(const char* op, const Tensor& x, const std::vector<int64_t>& dims, bool keepdim,
                       bool take_max) {
  Plan p = make_plan(x, dims, keepdim, op);
  DM_CHECK(p.geometry.inner_numel > 0, op, "expected a non-empty reduction, got input ", x.sizes());
  Tensor out = empty(p.out_sizes, x.dtype());
  dispatch_numeric(x.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    const T* in = x.data<T>();
    T* o = out.data<T>();
    kernels::for_each_output(
        p.geometry, [&](int64_t oi, int64_t off) { o[oi] = extremum(p.geometry, in + off, take_max).first; });
  });
  return record(op, out, {x}, [xd = save(x), od = save(out), keep = p.keep_sizes, dims](const Tensor& g) {
    Tensor ok = od.get().reshape(keep);
    Tensor mask = eq(xd, ok).to(xd.get().dtype());
    Tensor count = sum(mask, dims, true);
    return std::vector<Tensor>{mul(mask, div(g.reshape(keep), count))};
  });
}

ValuesIndices extremum_dim(const char* op, const Tensor& x, int64_t dim, bool keepdim, bool take_max) {
  int64_t d = wrap_dim(dim, x.dim(), op);
  Plan p = make_plan(x, {d}, keepdim, op);
  DM_CHECK(p.geometry.inner_numel > 0, op, "expected a non-empty dim ", d, ", got input ", x.sizes());
  Tensor values = empty(p.out_sizes, x.dtype());
  Tensor indices = empty(p.out_sizes, DType::Int64);
  const DimSplit split = dim_split(x.sizes(), d);
  dispatch_numeric(x.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    const T* in = x.data<T>();
    T* v = values.data<T>();
    int64_t* ix = indices.data<int64_t>();
    if (x.is_contiguous()) {
      extremum_contiguous(split, in, v, ix, take_max);
      return;
    }
    kernels::for_each_output(p.geometry, [&](int64_t oi, int64_t off) {
      auto [best, at] = extremum(p.geometry, in + off, take_max);
      v[oi] = best;
      ix[oi] = at;
    });
  });
  values = record(op, values, {x},
                  [sizes = x.sizes(), d, id = save(indices), keep = p.keep_sizes](const Tensor& g) {
                    // Scatter g back to the winning positions along d.
                    Tensor z = zeros(sizes, g.dtype());
                    Tensor gk = g.reshape(keep).contiguous();
                    Tensor ik = id.get().reshape(keep).contiguous();
                    const DimSplit split = dim_split(sizes, d);
                    dispatch_floating(g.dtype(), "max_backward", [&](auto tag) {
                      using T = decltype(tag);
                      T* zp = z.data<T>();
                      const T* gp = gk.data<T>();
                      const int64_t* idx = ik.data<int64_t>();
                      for_each_chunk(split, [&](int64_t o, int64_t i0, int64_t i1) {
                        T* zo = zp + o * split.n * split.inner;
                        for (int64_t i = i0; i < i1; ++i)
                          zo[idx[o * split.inner + i] * split.inner + i] = gp[o * split.inner + i];
                      });
                    });
                    return std::vector<Tensor>{z};
                  });
  return {values, indices};
}

}  // namespace

Tensor sum(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  DM_PROFILE_OP("sum");
  Plan p = make_plan(x, dims, keepdim, "sum");
  Tensor out = sum_impl(x, p, 1.0);
  return record("sum", out, {x}, [sizes = x.sizes(), keep = p.keep_sizes](const Tensor& g) {
    return std::vector<Tensor>{g.reshape(keep).expand(sizes)};
  });
}

Tensor mean(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  DM_PROFILE_OP("mean");
  DM_CHECK(is_floating(x.dtype()), "mean", "expected a float32 or float64 tensor, got ",
           dtype_name(x.dtype()));
  Plan p = make_plan(x, dims, keepdim, "mean");
  int64_t n = p.geometry.inner_numel;
  Tensor out = sum_impl(x, p, 1.0 / double(n));
  return record("mean", out, {x}, [sizes = x.sizes(), keep = p.keep_sizes, n](const Tensor& g) {
    return std::vector<Tensor>{mul(g.reshape(keep), scalar_like(1.0 / double(n), g)).expand(sizes)};
  });
}

Tensor amax(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  DM_PROFILE_OP("amax");
  return extremum_values("amax", x, dims, keepdim, true);
}
Tensor amin(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  DM_PROFILE_OP("amin");
  return extremum_values("amin", x, dims, keepdim, false);
}
Tensor max(const Tensor& x) {
  DM_PROFILE_OP("max");
  return extremum_values("max", x, {}, false, true);
}
Tensor min(const Tensor& x) {
  DM_PROFILE_OP("min");
  return extremum_values("min", x, {}, false, false);
}

ValuesIndices max(const Tensor& x, int64_t dim, bool keepdim) {
  DM_PROFILE_OP("max");
  return extremum_dim("max", x, dim, keepdim, true);
}
ValuesIndices min(const Tensor& x, int64_t dim, bool keepdim) {
  DM_PROFILE_OP("min");
  return extremum_dim("min", x, dim, keepdim, false);
}

Tensor argmax(const Tensor& x, int64_t dim, bool keepdim) {
  DM_PROFILE_OP("argmax");
  NoGradGuard guard;
  return extremum_dim("argmax", x, dim, keepdim, true).indices;
}
Tensor argmin(const Tensor& x, int64_t dim, bool keepdim) {
  DM_PROFILE_OP("argmin");
  NoGradGuard guard;
  return extremum_dim("argmin", x, dim, keepdim, false).indices;
}
Tensor argmax(const Tensor& x) {
  DM_PROFILE_OP("argmax");
  return argmax(x.detach().reshape({-1}), 0);
}
Tensor argmin(const Tensor& x) {
  DM_PROFILE_OP("argmin");
  return argmin(x.detach().reshape({-1}), 0);
}

}  // namespace depthmot::core
