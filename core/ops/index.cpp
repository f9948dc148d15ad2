#include "core/ops/index.h"

#include <algorithm>
#include <limits>
#include <mutex>

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/index.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

Tensor as_1d(const Tensor& t) {
  return t.dim() == 0 ? t.reshape({1}) : t;
}

void check_index_dtype(const Tensor& index, const char* op) {
  DM_CHECK(index.dtype() == DType::Int64, op, "expected an int64 index, got ", dtype_name(index.dtype()));
}

// Throws with the first (row-major) index value outside [0, n). A vectorisable min/max pass keeps the
// common, valid case cheap; only a failing index is scanned again for its first bad value.
void check_index_values(const Tensor& index, int64_t n, int64_t dim, const char* op) {
  if (index.numel() == 0) return;
  const int64_t* p = index.data<int64_t>();
  auto g = kernels::make_geometry<1>(index.sizes(), {index.strides()});
  constexpr int64_t serial = std::numeric_limits<int64_t>::max();  // the lambdas update shared state
  int64_t lo = std::numeric_limits<int64_t>::max(), hi = std::numeric_limits<int64_t>::min();
  std::mutex merge;
  auto range = [&](const int64_t* q, int64_t len, int64_t step) {
    int64_t l = q[0], h = q[0];  // locals: q may alias lo and hi for the compiler
    if (step == 1) {
      for (int64_t i = 0; i < len; ++i) {
        l = std::min(l, q[i]);
        h = std::max(h, q[i]);
      }
    } else {
      for (int64_t i = 0; i < len; ++i) {
        l = std::min(l, q[i * step]);
        h = std::max(h, q[i * step]);
      }
    }
    std::lock_guard<std::mutex> lock(merge);
    lo = std::min(lo, l);
    hi = std::max(hi, h);
  };
  if (index.is_contiguous()) {
    kernels::parallel_for(index.numel(), int64_t(1) << 16,
                          [&](int64_t b, int64_t e) { range(p + b, e - b, 1); });
  } else {
    kernels::for_each_row(
        g,
        [&](const std::array<int64_t, 1>& off, int64_t len, const std::array<int64_t, 1>& st) {
          range(p + off[0], len, st[0]);
        },
        serial);
  }
  if (lo >= 0 && hi < n) return;
  bool found = false;
  int64_t first = 0;
  kernels::for_each_row(
      g,
      [&](const std::array<int64_t, 1>& off, int64_t len, const std::array<int64_t, 1>& st) {
        for (int64_t i = 0; i < len && !found; ++i) {
          const int64_t v = p[off[0] + i * st[0]];
          if (v < 0 || v >= n) {
            found = true;
            first = v;
          }
        }
      },
      serial);
  throw_invalid(op, str_cat("expected index values in [0, ", n, ") for dim ", dim, ", got ", first));
}

// out (any strides) += src scattered along dim d by index, over index's extent; float32, float64, int64.
void scatter_add_into(const Tensor& out, int64_t d, const Tensor& index, const Tensor& src, const char* op) {
  dispatch_numeric(out.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    kernels::scatter_add_kernel(index.sizes(), d, out.data<T>(), out.strides(), src.data<T>(), src.strides(),
                                index.data<int64_t>(), index.strides());
  });
}

// gather without argument checks: a new contiguous tensor of index's shape.
Tensor gather_values(const Tensor& x, int64_t d, const Tensor& index) {
  Tensor out = empty(index.sizes(), x.dtype());
  dispatch_all(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    kernels::gather_kernel(index.sizes(), d, out.data<T>(), out.strides(), x.data<T>(), x.strides(),
                           index.data<int64_t>(), index.strides());
  });
  return out;
}

// Sizes of `sizes` before and after dim d, as the [outer, n, inner] view of a contiguous tensor.
std::pair<int64_t, int64_t> outer_inner(const Shape& sizes, int64_t d) {
  int64_t outer = 1, inner = 1;
  for (int64_t k = 0; k < d; ++k) outer *= sizes[size_t(k)];
  for (size_t k = size_t(d) + 1; k < sizes.size(); ++k) inner *= sizes[k];
  return {outer, inner};
}

}  // namespace

Tensor gather(const Tensor& x, int64_t dim, const Tensor& index) {
  DM_PROFILE_OP("gather");
  check_index_dtype(index, "gather");
  DM_CHECK(std::max<int64_t>(x.dim(), 1) == std::max<int64_t>(index.dim(), 1), "gather",
           "expected an index with as many dims as the input ", x.sizes(), ", got ", index.sizes());
  const int64_t d = wrap_dim(dim, x.dim(), "gather");
  if (x.dim() == 0 || index.dim() == 0) return gather(as_1d(x), d, as_1d(index)).reshape(index.sizes());
  for (int64_t k = 0; k < x.dim(); ++k)
    DM_CHECK(k == d || index.size(k) <= x.size(k), "gather",
             "expected index sizes <= input sizes except in dim ", d, ", got index ", index.sizes(),
             " for input ", x.sizes());
  check_index_values(index, x.size(d), d, "gather");
  Tensor out = gather_values(x, d, index);
  return record("gather", out, {x}, [x_sizes = x.sizes(), d, id = save(index)](const Tensor& g) {
    Tensor gx = zeros(x_sizes, g.dtype());
    scatter_add_into(gx, d, id, g, "gather_backward");
    return std::vector<Tensor>{gx};
  });
}

Tensor scatter_add(const Tensor& x, int64_t dim, const Tensor& index, const Tensor& src) {
  DM_PROFILE_OP("scatter_add");
  check_index_dtype(index, "scatter_add");
  DM_CHECK(x.dtype() == src.dtype(), "scatter_add", "expected x and src of one dtype, got ",
           dtype_name(x.dtype()), " and ", dtype_name(src.dtype()));
  const int64_t nd = std::max<int64_t>(x.dim(), 1);
  DM_CHECK(std::max<int64_t>(index.dim(), 1) == nd && std::max<int64_t>(src.dim(), 1) == nd, "scatter_add",
           "expected x, index and src with one number of dims, got ", x.sizes(), ", ", index.sizes(), " and ",
           src.sizes());
  const int64_t d = wrap_dim(dim, x.dim(), "scatter_add");
  if (x.dim() == 0 || index.dim() == 0 || src.dim() == 0)
    return scatter_add(as_1d(x), d, as_1d(index), as_1d(src)).reshape(x.sizes());
  for (int64_t k = 0; k < x.dim(); ++k)
    DM_CHECK(index.size(k) <= src.size(k) && (k == d || index.size(k) <= x.size(k)), "scatter_add",
             "expected index sizes <= src sizes, and <= x sizes except in dim ", d, ", got index ",
             index.sizes(), " for x ", x.sizes(), " and src ", src.sizes());
  check_index_values(index, x.size(d), d, "scatter_add");
  Tensor out = empty(x.sizes(), x.dtype());
  out.copy_(x);
  scatter_add_into(out, d, index, src.detach(), "scatter_add");
  return record("scatter_add", out, {x, src},
                [d, id = save(index), src_sizes = src.sizes(), nx = x.requires_grad(),
                 ns = src.requires_grad()](const Tensor& g) {
                  Tensor gs;
                  if (ns) {
                    gs = gather_values(g, d, id);
                    if (gs.sizes() != src_sizes) {  // src elements beyond the index's extent got no gradient
                      Tensor z = zeros(src_sizes, g.dtype());
                      Tensor slot = z;
                      for (int64_t k = 0; k < z.dim(); ++k) slot = slot.narrow(k, 0, id.get().size(k));
                      slot.copy_(gs);
                      gs = z;
                    }
                  }
                  return std::vector<Tensor>{nx ? g : Tensor(), gs};
                });
}

Tensor index_select(const Tensor& x, int64_t dim, const Tensor& index) {
  DM_PROFILE_OP("index_select");
  check_index_dtype(index, "index_select");
  DM_CHECK(index.dim() <= 1, "index_select", "expected a 1-D int64 index, got ", index.sizes());
  const int64_t d = wrap_dim(dim, x.dim(), "index_select");
  if (x.dim() == 0) {
    DM_CHECK(index.numel() == 1, "index_select", "expected a single index for a 0-dim input, got ",
             index.sizes());
    return index_select(x.reshape({1}), 0, index.reshape({1})).reshape({});
  }
  Tensor idx = index.reshape({-1}).contiguous();
  check_index_values(idx, x.size(d), d, "index_select");
  const int64_t n = x.size(d), m = idx.numel();
  Shape out_sizes = x.sizes();
  out_sizes[size_t(d)] = m;
  Tensor out = empty(out_sizes, x.dtype());
  const auto oi = outer_inner(x.sizes(), d);
  const int64_t outer = oi.first, inner = oi.second;
  // Contiguous slices turn each selected slice into one memcpy per outer index.
  Tensor xc = x.detach().contiguous();
  const int64_t es = int64_t(dtype_size(x.dtype()));
  kernels::index_select_rows(static_cast<char*>(out.raw_data()), static_cast<const char*>(xc.raw_data()),
                             outer, n, m, inner * es, idx.data<int64_t>());
  return record("index_select", out, {x}, [x_sizes = x.sizes(), idx, n, m, outer, inner](const Tensor& g) {
    Tensor gc = g.contiguous();
    Tensor gx = zeros(x_sizes, g.dtype());
    dispatch_floating(g.dtype(), "index_select_backward", [&](auto tag) {
      using T = decltype(tag);
      kernels::index_add_rows(gx.data<T>(), gc.data<T>(), outer, n, m, inner, idx.data<int64_t>());
    });
    return std::vector<Tensor>{gx};
  });
}

}  // namespace depthmot::core
