#include "core/kernels/softmax.h"

// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics as inlined into Eigen
// (GCC bug 105593); it is not about this code.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>
#pragma GCC diagnostic pop

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "core/kernels/loops.h"

namespace depthmot::core::kernels {
namespace {

// Neighbouring rows processed together when the rows themselves are strided (see Rows::lanes).
constexpr int64_t kLanes = 32;

// The 1-D rows of N same-shaped operands along one dim, each operand with its own strides.
template <size_t N>
struct Rows {
  std::vector<int64_t> outer_sizes;                   // the other dims
  std::array<std::vector<int64_t>, N> outer_strides;  // their strides per operand
  std::array<int64_t, N> step{};                      // stride along the row per operand
  int64_t len = 1;                                    // row length
  int64_t count = 1;                                  // number of rows
  // Softmax over a non-last dim (e.g. classes of [N, C, H, W]) walks memory with a large stride. When the
  // last other dim has unit stride in every operand, `lanes` (its size) neighbouring rows sit side by side
  // and are processed kLanes at a time, so every step along the rows reads contiguous memory.
  int64_t lanes = 1;
};

template <size_t N>
Rows<N> make_rows(const std::vector<int64_t>& sizes, int64_t dim,
                  const std::array<const int64_t*, N>& strides) {
  Rows<N> r;
  if (sizes.empty()) return r;  // a 0-dim tensor is one row of one element
  for (size_t d = 0; d < sizes.size(); ++d) {
    if (int64_t(d) == dim) {
      r.len = sizes[d];
      for (size_t k = 0; k < N; ++k) r.step[k] = strides[k][d];
      continue;
    }
    r.outer_sizes.push_back(sizes[d]);
    for (size_t k = 0; k < N; ++k) r.outer_strides[k].push_back(strides[k][d]);
    r.count *= sizes[d];
  }
  if (r.outer_sizes.empty() || r.outer_sizes.back() <= 1 || r.len <= 1) return r;
  bool unit_lanes = true, unit_rows = true;
  for (size_t k = 0; k < N; ++k) {
    unit_lanes = unit_lanes && r.outer_strides[k].back() == 1;
    unit_rows = unit_rows && r.step[k] == 1;
  }
  if (unit_lanes && !unit_rows) r.lanes = r.outer_sizes.back();
  return r;
}

// fn(offsets, width) for groups of `width` neighbouring rows (width 1 unless r.lanes > 1; row j of a group
// starts at offsets + j in every operand). Groups are split across threads when the work is large; each row
// is handled by one thread in a fixed order, so results do not vary from run to run.
template <size_t N, class Fn>
void for_each_row_of(const Rows<N>& r, Fn&& fn) {
  if (r.len == 0 || r.count == 0) return;
  const int64_t chunks = (r.lanes + kLanes - 1) / kLanes;  // groups per run of lanes
  const int64_t nd = int64_t(r.outer_sizes.size()) - (r.lanes > 1 ? 1 : 0);
  const int64_t groups = r.count / r.lanes * chunks;
  const int64_t grain = std::max<int64_t>(1, (1 << 14) / (r.len * std::min(r.lanes, kLanes)));
  parallel_for(groups, grain, [&](int64_t begin, int64_t end) {
    for (int64_t group = begin; group < end; ++group) {
      std::array<int64_t, N> off{};
      const int64_t chunk = group % chunks;
      int64_t rem = group / chunks;
      for (int64_t d = nd - 1; d >= 0; --d) {
        int64_t i = rem % r.outer_sizes[d];
        rem /= r.outer_sizes[d];
        for (size_t k = 0; k < N; ++k) off[k] += i * r.outer_strides[k][d];
      }
      for (size_t k = 0; k < N; ++k) off[k] += chunk * kLanes;
      fn(off, std::min(kLanes, r.lanes - chunk * kLanes));
    }
  });
}

template <class T>
using ArrayMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
template <class T>
using ConstArrayMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>;
template <class T>
using Lane = Eigen::Array<T, Eigen::Dynamic, 1, Eigen::ColMajor, kLanes, 1>;  // on the stack

// Three row kernels per direction, equal up to rounding (max, exp, sum in double): dense rows use Eigen's
// vectorised exp (std::exp would dominate the cost), groups of neighbouring strided rows (Rows::lanes) are
// vectorised across the rows, and any other strided row is a plain loop.
// log = false: softmax; log = true: log_softmax. All -inf rows give NaN, as in PyTorch.

// Eigen's exp returns denormals instead of 0 far below the underflow limit (4e-309 for a double -inf);
// flush them so that masked (-inf) entries get exactly 0, as with std::exp.
template <class E>
auto flushed_exp(const E& z) {
  using T = typename E::Scalar;
  const T lo = std::log(std::numeric_limits<T>::denorm_min());
  return (z < lo).select(T(0), z.exp());
}

template <class T>
void dense_forward(const T* x, T* y, int64_t n, bool log) {
  ConstArrayMap<T> xv(x, n);
  ArrayMap<T> yv(y, n);
  const T mx = xv.maxCoeff();  // a NaN reaches every output through the sum either way
  if (log) {
    const double acc = flushed_exp(xv - mx).template cast<double>().sum();
    yv = (xv - mx) - T(std::log(acc));
  } else {
    yv = flushed_exp(xv - mx);
    yv *= T(1.0 / yv.template cast<double>().sum());
  }
}

// w rows: row j starts at x + j / y + j, and steps by sx / sy.
template <class T>
void lanes_forward(const T* x, int64_t sx, T* y, int64_t sy, int64_t n, int64_t w, bool log) {
  Lane<T> mx = Lane<T>::Constant(w, -std::numeric_limits<T>::infinity());
  for (int64_t i = 0; i < n; ++i) mx = mx.max(ConstArrayMap<T>(x + i * sx, w));
  Lane<double> acc = Lane<double>::Zero(w);
  for (int64_t i = 0; i < n; ++i) {
    if (log) {
      acc += flushed_exp(ConstArrayMap<T>(x + i * sx, w) - mx).template cast<double>();
    } else {
      ArrayMap<T> yi(y + i * sy, w);
      yi = flushed_exp(ConstArrayMap<T>(x + i * sx, w) - mx);
      acc += yi.template cast<double>();
    }
  }
  const Lane<T> scale =
      log ? Lane<T>(acc.log().template cast<T>()) : Lane<T>(acc.inverse().template cast<T>());
  for (int64_t i = 0; i < n; ++i) {
    ArrayMap<T> yi(y + i * sy, w);
    if (log) {
      yi = (ConstArrayMap<T>(x + i * sx, w) - mx) - scale;
    } else {
      yi *= scale;
    }
  }
}

template <class T>
void strided_forward(const T* x, int64_t sx, T* y, int64_t sy, int64_t n, bool log) {
  T mx = -std::numeric_limits<T>::infinity();
  for (int64_t i = 0; i < n; ++i) mx = x[i * sx] > mx ? x[i * sx] : mx;
  double acc = 0;
  for (int64_t i = 0; i < n; ++i) {
    const T e = std::exp(x[i * sx] - mx);
    if (!log) y[i * sy] = e;
    acc += double(e);
  }
  const T scale = log ? T(std::log(acc)) : T(1.0 / acc);
  for (int64_t i = 0; i < n; ++i) {
    if (log) {
      y[i * sy] = (x[i * sx] - mx) - scale;
    } else {
      y[i * sy] *= scale;
    }
  }
}

// Backward from the output y: softmax gx = y * (g - sum(g * y)); log_softmax gx = g - exp(y) * sum(g).
template <class T>
void dense_backward(T* o, const T* g, const T* y, int64_t n, bool log) {
  ConstArrayMap<T> gv(g, n), yv(y, n);
  ArrayMap<T> ov(o, n);
  if (log) {
    ov = gv - flushed_exp(yv) * T(gv.template cast<double>().sum());
  } else {
    ov = yv * (gv - T((gv.template cast<double>() * yv.template cast<double>()).sum()));
  }
}

template <class T>
void lanes_backward(T* o, int64_t so, const T* g, int64_t sg, const T* y, int64_t sy, int64_t n, int64_t w,
                    bool log) {
  Lane<double> acc = Lane<double>::Zero(w);
  for (int64_t i = 0; i < n; ++i) {
    ConstArrayMap<T> gi(g + i * sg, w), yi(y + i * sy, w);
    if (log) {
      acc += gi.template cast<double>();
    } else {
      acc += gi.template cast<double>() * yi.template cast<double>();
    }
  }
  const Lane<T> total = acc.template cast<T>();
  for (int64_t i = 0; i < n; ++i) {
    ConstArrayMap<T> gi(g + i * sg, w), yi(y + i * sy, w);
    ArrayMap<T> oi(o + i * so, w);
    if (log) {
      oi = gi - flushed_exp(yi) * total;
    } else {
      oi = yi * (gi - total);
    }
  }
}

template <class T>
void strided_backward(T* o, int64_t so, const T* g, int64_t sg, const T* y, int64_t sy, int64_t n, bool log) {
  double acc = 0;
  for (int64_t i = 0; i < n; ++i) acc += log ? double(g[i * sg]) : double(g[i * sg]) * double(y[i * sy]);
  const T total = T(acc);
  for (int64_t i = 0; i < n; ++i)
    o[i * so] = log ? g[i * sg] - std::exp(y[i * sy]) * total : y[i * sy] * (g[i * sg] - total);
}

}  // namespace

template <class T>
void softmax_forward(const SoftmaxParams& p, const T* x, const int64_t* x_strides, T* y,
                     const int64_t* y_strides) {
  const Rows<2> rows = make_rows<2>(p.sizes, p.dim, {x_strides, y_strides});
  const int64_t n = rows.len, sx = rows.step[0], sy = rows.step[1];
  const bool dense = sx == 1 && sy == 1, log = p.log;
  for_each_row_of(rows, [&](const std::array<int64_t, 2>& off, int64_t w) {
    if (dense) {
      dense_forward(x + off[0], y + off[1], n, log);
    } else if (w > 1) {
      lanes_forward(x + off[0], sx, y + off[1], sy, n, w, log);
    } else {
      strided_forward(x + off[0], sx, y + off[1], sy, n, log);
    }
  });
}

template <class T>
void softmax_backward(const SoftmaxParams& p, const T* grad_y, const int64_t* grad_y_strides, const T* y,
                      const int64_t* y_strides, T* grad_x, const int64_t* grad_x_strides) {
  const Rows<3> rows = make_rows<3>(p.sizes, p.dim, {grad_x_strides, grad_y_strides, y_strides});
  const int64_t n = rows.len, so = rows.step[0], sg = rows.step[1], sy = rows.step[2];
  const bool dense = so == 1 && sg == 1 && sy == 1, log = p.log;
  for_each_row_of(rows, [&](const std::array<int64_t, 3>& off, int64_t w) {
    if (dense) {
      dense_backward(grad_x + off[0], grad_y + off[1], y + off[2], n, log);
    } else if (w > 1) {
      lanes_backward(grad_x + off[0], so, grad_y + off[1], sg, y + off[2], sy, n, w, log);
    } else {
      strided_backward(grad_x + off[0], so, grad_y + off[1], sg, y + off[2], sy, n, log);
    }
  });
}

// ---------------------------------------------------------------------------------------------------------
// References.

namespace {

// fn(offsets) with the offsets of the first element of every row, one row at a time.
template <size_t N, class Fn>
void for_each_row_ref(const SoftmaxParams& p, const std::array<const int64_t*, N>& strides, Fn&& fn) {
  const int64_t nd = int64_t(p.sizes.size());
  int64_t count = 1;
  for (int64_t d = 0; d < nd; ++d) count *= d == p.dim ? 1 : p.sizes[size_t(d)];
  for (int64_t row = 0; row < count; ++row) {
    std::array<int64_t, N> off{};
    int64_t rem = row;
    for (int64_t d = nd - 1; d >= 0; --d) {
      if (d == p.dim) continue;
      const int64_t i = rem % p.sizes[size_t(d)];
      rem /= p.sizes[size_t(d)];
      for (size_t k = 0; k < N; ++k) off[k] += i * strides[k][d];
    }
    fn(off);
  }
}

// Length and per-operand steps of the rows.
template <size_t N>
int64_t row_len(const SoftmaxParams& p, const std::array<const int64_t*, N>& strides,
                std::array<int64_t, N>& step) {
  step.fill(0);
  if (p.sizes.empty()) return 1;
  for (size_t k = 0; k < N; ++k) step[k] = strides[k][p.dim];
  return p.sizes[size_t(p.dim)];
}

}  // namespace

template <class T>
void softmax_forward_ref(const SoftmaxParams& p, const T* x, const int64_t* x_strides, T* y,
                         const int64_t* y_strides) {
  std::array<int64_t, 2> st;
  const int64_t n = row_len<2>(p, {x_strides, y_strides}, st);
  for_each_row_ref<2>(p, {x_strides, y_strides}, [&](const std::array<int64_t, 2>& off) {
    double mx = -std::numeric_limits<double>::infinity(), sum = 0.0;
    for (int64_t i = 0; i < n; ++i) mx = std::max(mx, double(x[off[0] + i * st[0]]));
    for (int64_t i = 0; i < n; ++i) sum += std::exp(double(x[off[0] + i * st[0]]) - mx);
    for (int64_t i = 0; i < n; ++i) {
      const double z = double(x[off[0] + i * st[0]]) - mx;
      y[off[1] + i * st[1]] = T(p.log ? z - std::log(sum) : std::exp(z) / sum);
    }
  });
}

template <class T>
void softmax_backward_ref(const SoftmaxParams& p, const T* grad_y, const int64_t* grad_y_strides, const T* y,
                          const int64_t* y_strides, T* grad_x, const int64_t* grad_x_strides) {
  const std::array<const int64_t*, 3> strides{grad_x_strides, grad_y_strides, y_strides};
  std::array<int64_t, 3> st;
  const int64_t n = row_len<3>(p, strides, st);
  for_each_row_ref<3>(p, strides, [&](const std::array<int64_t, 3>& off) {
    auto g = [&](int64_t i) { return double(grad_y[off[1] + i * st[1]]); };
    auto yv = [&](int64_t i) { return double(y[off[2] + i * st[2]]); };
    double total = 0.0;
    for (int64_t i = 0; i < n; ++i) total += p.log ? g(i) : g(i) * yv(i);
    for (int64_t i = 0; i < n; ++i)
      grad_x[off[0] + i * st[0]] = T(p.log ? g(i) - std::exp(yv(i)) * total : yv(i) * (g(i) - total));
  });
}

#define DM_INSTANTIATE(T)                                                                                   \
  template void softmax_forward<T>(const SoftmaxParams&, const T*, const int64_t*, T*, const int64_t*);     \
  template void softmax_backward<T>(const SoftmaxParams&, const T*, const int64_t*, const T*,               \
                                    const int64_t*, T*, const int64_t*);                                    \
  template void softmax_forward_ref<T>(const SoftmaxParams&, const T*, const int64_t*, T*, const int64_t*); \
  template void softmax_backward_ref<T>(const SoftmaxParams&, const T*, const int64_t*, const T*,           \
                                        const int64_t*, T*, const int64_t*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
