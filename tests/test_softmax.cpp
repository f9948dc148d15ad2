#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>
#include <vector>

#include "core/core.h"
#include "core/kernels/softmax.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;
using depthmot::testing::transposed_leaf;

namespace {

// A float64 leaf that is view(base) of a fresh [base_sizes] tensor (permuted, sliced, ...).
Tensor view_leaf(const Shape& base_sizes, const std::function<Tensor(const Tensor&)>& view, uint64_t seed,
                 double lo = -1.0, double hi = 1.0) {
  Tensor base = rand_leaf(base_sizes, lo, hi, seed);
  base.set_requires_grad(false);
  return view(base).set_requires_grad();
}

Tensor uniform(const Shape& sizes, DType dtype, uint64_t seed, double lo = -1.0, double hi = 1.0) {
  Generator gen(seed);
  return rand(sizes, dtype, &gen) * (hi - lo) + lo;
}

// Softmax / log_softmax by definition, in double over a contiguous copy.
Tensor naive_softmax(const Tensor& x, int64_t dim, bool log) {
  NoGradGuard guard;
  std::vector<double> v = x.to_vector<double>(), out(v.size());
  const Shape& sizes = x.sizes();
  dim = dim < 0 ? dim + x.dim() : dim;
  int64_t outer = 1, inner = 1, len = sizes[size_t(dim)];
  for (int64_t d = 0; d < dim; ++d) outer *= sizes[size_t(d)];
  for (int64_t d = dim + 1; d < x.dim(); ++d) inner *= sizes[size_t(d)];
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t i = 0; i < inner; ++i) {
      auto at = [&](int64_t j) { return size_t((o * len + j) * inner + i); };
      double mx = -INFINITY, s = 0;
      for (int64_t j = 0; j < len; ++j) mx = std::max(mx, v[at(j)]);
      for (int64_t j = 0; j < len; ++j) s += std::exp(v[at(j)] - mx);
      for (int64_t j = 0; j < len; ++j)
        out[at(j)] = log ? v[at(j)] - mx - std::log(s) : std::exp(v[at(j)] - mx) / s;
    }
  return from_vector<double>(out, sizes);
}

void require_close(const Tensor& got, const std::vector<double>& want, double tol) {
  std::vector<double> g = got.to_vector<double>();
  REQUIRE(g.size() == want.size());
  for (size_t i = 0; i < g.size(); ++i) {
    INFO("element " << i);
    REQUIRE(g[i] == Approx(want[i]).margin(tol).epsilon(tol));
  }
}

Tensor targets(const std::vector<int64_t>& values, Shape sizes = {}) {
  return from_vector<int64_t>(values, sizes);
}

}  // namespace

TEST_CASE("softmax: hand-computed values along each dim", "[softmax]") {
  Tensor x = from_vector<double>({1, 2, 3, 1, 1, 1}, {2, 3});
  const double s = std::exp(1.0) + std::exp(2.0) + std::exp(3.0);
  require_close(softmax(x, 1),
                {std::exp(1.0) / s, std::exp(2.0) / s, std::exp(3.0) / s, 1. / 3, 1. / 3, 1. / 3}, 1e-12);
  require_close(
      log_softmax(x, -1),
      {1 - std::log(s), 2 - std::log(s), 3 - std::log(s), -std::log(3.0), -std::log(3.0), -std::log(3.0)},
      1e-12);
  const double e = std::exp(1.0), e2 = std::exp(2.0);
  require_close(softmax(x, 0), {0.5, e / (e + 1), e2 / (e2 + 1), 0.5, 1 / (e + 1), 1 / (e2 + 1)}, 1e-12);
  REQUIRE(softmax(x, 1).sizes() == Shape{2, 3});
  REQUIRE(softmax(x, 1).dtype() == DType::Float64);
  // A 0-dim input is a row of one element.
  REQUIRE(softmax(scalar_tensor(5.0), 0).item() == 1.0);
  REQUIRE(log_softmax(scalar_tensor(5.0), -1).item() == 0.0);
  // A row of -inf has no maximum to subtract: NaN, as in PyTorch.
  Tensor ninf = full({2}, -INFINITY);
  REQUIRE(std::isnan(softmax(ninf, 0).at({0})));
  // Masked (-inf) and far-below entries get exactly 0 on every path and in both dtypes.
  for (DType dtype : {DType::Float32, DType::Float64}) {
    Tensor m = full({3, 37}, -INFINITY, dtype);
    for (int64_t r = 0; r < 3; ++r) {
      m.set({r, 3}, 0.0);
      m.set({r, 20}, -1e4);
      m.set({r, 36}, 1.0);
    }
    for (const Tensor& y : {softmax(m, 1), softmax(m.t().contiguous(), 0), softmax(m.t(), 0)}) {
      std::vector<double> v = y.to_vector<double>();
      int64_t nonzero = 0;
      for (double e : v) nonzero += e != 0.0;
      REQUIRE(nonzero == 6);
      REQUIRE(sum(y).item() == Approx(3.0));
    }
    REQUIRE(std::isinf(log_softmax(m, 1).at({0, 0})));
  }
  // A NaN spreads over its whole row (and only that row), on the dense, lane and strided paths alike.
  Tensor nan_row = from_vector<float>({1, NAN, 2, 3, 4, 5}, {2, 3});
  for (const Tensor& y : {softmax(nan_row, 1), log_softmax(nan_row, 1), softmax(nan_row.t().contiguous(), 0),
                          softmax(nan_row.t(), 0)}) {
    std::vector<float> v = y.contiguous().to_vector<float>();
    const bool transposed = y.size(0) == 3;
    for (int64_t i = 0; i < 6; ++i) {
      const int64_t row = transposed ? i % 2 : i / 3;
      REQUIRE(std::isnan(v[size_t(i)]) == (row == 0));
    }
  }
}

TEST_CASE("softmax: any dim and non-contiguous inputs match a naive reference", "[softmax]") {
  for (DType dtype : {DType::Float32, DType::Float64}) {
    const double tol = dtype == DType::Float32 ? 1e-6 : 1e-12;
    std::vector<Tensor> inputs = {
        uniform({3, 4, 5}, dtype, 1, -4, 4),
        uniform({4, 5, 3}, dtype, 2, -4, 4).permute({2, 0, 1}),
        uniform({3, 8, 5}, dtype, 3, -4, 4).slice(1, 0, 8, 2),
        uniform({1, 4, 5}, dtype, 4, -4, 4).expand({3, 4, 5}),
        uniform({3, 40, 300}, dtype, 5, -4, 4),  // enough rows for the parallel path
    };
    for (const Tensor& x : inputs)
      for (int64_t dim : {0, 1, 2, -1})
        for (bool log : {false, true}) {
          INFO("input " << shape_str(x.sizes()) << " strides " << shape_str(x.strides()) << " dim " << dim);
          Tensor y = log ? log_softmax(x, dim) : softmax(x, dim);
          REQUIRE(y.dtype() == dtype);
          require_close(y, naive_softmax(x, dim, log).to_vector<double>(), tol);
        }
  }
}

namespace {

// Element strides of a non-overlapping layout of `sizes`: the dims in memory order `order` (last
// innermost), each with a gap (step 2) when gapped[d]. Returns the number of elements it spans.
int64_t layout(const Shape& sizes, const std::vector<size_t>& order, const std::vector<bool>& gapped,
               Shape& strides) {
  strides.assign(sizes.size(), 0);
  int64_t stride = 1;
  for (size_t k = order.size(); k-- > 0;) {
    const size_t d = order[k];
    strides[d] = gapped[d] ? 2 * stride : stride;
    stride = strides[d] * sizes[d];
  }
  return stride;
}

// A contiguous layout or, half the time, dims in a random order with random gaps.
int64_t random_layout(const Shape& sizes, Generator& gen, Shape& strides) {
  std::vector<size_t> order(sizes.size());
  std::vector<bool> gapped(sizes.size(), false);
  for (size_t d = 0; d < order.size(); ++d) order[d] = d;
  if (gen.integer(0, 2) == 1) {
    for (size_t d = order.size(); d > 1; --d)
      std::swap(order[d - 1], order[size_t(gen.integer(0, int64_t(d)))]);
    for (size_t d = 0; d < gapped.size(); ++d) gapped[d] = gen.integer(0, 3) == 0;
  }
  return layout(sizes, order, gapped, strides);
}

// |got - want| <= tol (1 + |want|) wherever want is finite; the same NaN / infinity elsewhere (the NaN
// sentinels of unwritten elements included).
template <class T>
void require_kernel_close(const std::vector<T>& got, const std::vector<T>& want, double tol,
                          const char* what) {
  REQUIRE(got.size() == want.size());
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    const double g = double(got[i]), w = double(want[i]);
    const bool ok = std::isnan(w)   ? std::isnan(g)
                    : std::isinf(w) ? g == w
                                    : std::abs(g - w) <= tol * (1 + std::abs(w));
    if (!ok && bad++ == 0) first = i;
  }
  INFO(what << ": " << bad << " mismatches, first at " << first << ": " << double(got[first]) << " vs "
            << double(want[first]));
  REQUIRE(bad == 0);
}

// Forward and backward of p, fast against reference, each operand in its own random layout; logits in
// (-scale, scale) with a few masked (-inf) entries.
template <class T>
void check_softmax_kernels(const kernels::SoftmaxParams& p, double scale, Generator& gen) {
  Shape xs, ys, gs, gxs;
  const int64_t nx = random_layout(p.sizes, gen, xs), ny = random_layout(p.sizes, gen, ys);
  const int64_t ng = random_layout(p.sizes, gen, gs), ngx = random_layout(p.sizes, gen, gxs);
  std::vector<T> x(static_cast<size_t>(nx)), g(static_cast<size_t>(ng));
  for (T& v : x) v = gen.integer(0, 20) == 0 ? -INFINITY : T(scale * (2 * gen.uniform() - 1));
  for (T& v : g) v = T(2 * gen.uniform() - 1);
  const T nan = std::numeric_limits<T>::quiet_NaN();
  std::vector<T> y(size_t(ny), nan), y_ref(y), gx(size_t(ngx), nan), gx_ref(gx);
  kernels::softmax_forward<T>(p, x.data(), xs.data(), y.data(), ys.data());
  kernels::softmax_forward_ref<T>(p, x.data(), xs.data(), y_ref.data(), ys.data());
  const double tol = sizeof(T) == 4 ? 2e-5 : 1e-12;
  require_kernel_close(y, y_ref, tol, "forward");
  kernels::softmax_backward<T>(p, g.data(), gs.data(), y.data(), ys.data(), gx.data(), gxs.data());
  kernels::softmax_backward_ref<T>(p, g.data(), gs.data(), y.data(), ys.data(), gx_ref.data(), gxs.data());
  require_kernel_close(gx, gx_ref, tol, "backward");
}

}  // namespace

TEST_CASE("softmax: kernels match their naive reference on random shapes, layouts and dims", "[softmax]") {
  // Dense rows, side-by-side rows (more than the 32 lanes of a group at times), strided rows and 0-dim
  // inputs, in both dtypes, with logits up to 1e4.
  Generator gen(2025);
  for (int iter = 0; iter < 300; ++iter) {
    const int64_t nd = gen.integer(0, 5);
    Shape sizes;
    for (int64_t d = 0; d < nd; ++d)
      sizes.push_back(gen.integer(0, 5) == 0 ? gen.integer(30, 70) : gen.integer(1, 6));
    const kernels::SoftmaxParams p{sizes, nd ? gen.integer(0, nd) : 0, gen.integer(0, 2) == 1};
    const double scale = gen.integer(0, 3) == 0 ? 1e4 : 4.0;
    INFO("sizes " << shape_str(sizes) << " dim " << p.dim << " log " << p.log << " scale " << scale);
    check_softmax_kernels<float>(p, scale, gen);
    check_softmax_kernels<double>(p, scale, gen);
  }
}

TEST_CASE("softmax: large logits stay finite and rows sum to 1", "[softmax]") {
  Tensor x = from_vector<float>({1000, 1001, 1002, -1000, 0, 1000, 1e4, 1e4, -1e4}, {3, 3});
  Tensor y = softmax(x, 1);
  const double s = 1 + std::exp(1.0) + std::exp(2.0);
  require_close(y.slice(0, 0, 1), {1 / s, std::exp(1.0) / s, std::exp(2.0) / s}, 1e-6);
  require_close(y.slice(0, 1, 3), {0, 0, 1, 0.5, 0.5, 0}, 1e-6);
  require_close(sum(y, {1}), {1, 1, 1}, 1e-6);
  require_close(sum(softmax(x.t(), 0), {0}), {1, 1, 1}, 1e-6);
  Tensor ly = log_softmax(x, 1);
  require_close(ly,
                {-std::log(s), 1 - std::log(s), 2 - std::log(s), -2000, -1000, 0, -std::log(2.0),
                 -std::log(2.0), -2e4 - std::log(2.0)},
                1e-6);
  for (float v : ly.to_vector<float>()) REQUIRE(std::isfinite(v));
  REQUIRE(cross_entropy(from_vector<float>({1000, 0}, {1, 2}), targets({1})).item() == Approx(1000.0));
}

TEST_CASE("nll_loss: reductions, class weights and ignore_index", "[softmax]") {
  Tensor lp =
      from_vector<double>({-1.0, -2.0, -3.0, -4.0, -0.5, -1.5, -2.5, -3.5, -0.1, -0.2, -0.3, -0.4}, {3, 4});
  Tensor t = targets({1, 3, -100});
  require_close(nll_loss(lp, t, -100, Reduction::None), {2.0, 3.5, 0.0}, 1e-12);
  REQUIRE(nll_loss(lp, t, -100, Reduction::Sum).item() == Approx(5.5));
  REQUIRE(nll_loss(lp, t).item() == Approx(2.75));
  REQUIRE(nll_loss(lp, t).dim() == 0);
  Tensor w = from_vector<double>({1, 2, 3, 4});
  require_close(nll_loss(lp, t, -100, Reduction::None, w), {4.0, 14.0, 0.0}, 1e-12);
  REQUIRE(nll_loss(lp, t, -100, Reduction::Sum, w).item() == Approx(18.0));
  REQUIRE(nll_loss(lp, t, -100, Reduction::Mean, w).item() == Approx(3.0));  // 18 / (2 + 4)
  Tensor t2 = targets({0, 2, 1});
  REQUIRE(nll_loss(lp, t2, -100, Reduction::Mean, w).item() == Approx((1.0 + 7.5 + 0.4) / 6));
  // An ignore_index inside [0, C) masks that class.
  require_close(nll_loss(lp, t2, 2, Reduction::None), {1.0, 0.0, 0.2}, 1e-12);
  // A single sample: [C] with a 0-dim target.
  Tensor single = nll_loss(lp.select(0, 1), scalar_tensor(2, DType::Int64), -100, Reduction::None);
  REQUIRE(single.dim() == 0);
  REQUIRE(single.item() == Approx(2.5));
}

TEST_CASE("nll_loss: [N, C, H, W] inputs pick the target class per position", "[softmax]") {
  Tensor lp = uniform({2, 3, 2, 2}, DType::Float64, 7, -3, 0);
  Tensor t = targets({0, 1, 2, -100, 2, 2, 0, 1}, {2, 2, 2});
  Tensor w = from_vector<double>({0.5, 1.0, 2.0});
  Tensor none = nll_loss(lp, t, -100, Reduction::None, w);
  REQUIRE(none.sizes() == Shape{2, 2, 2});
  double total = 0, wsum = 0;
  for (int64_t n = 0; n < 2; ++n)
    for (int64_t h = 0; h < 2; ++h)
      for (int64_t x = 0; x < 2; ++x) {
        int64_t c = int64_t(t.at({n, h, x}));
        double want = c < 0 ? 0.0 : -w.at({c}) * lp.at({n, c, h, x});
        REQUIRE(none.at({n, h, x}) == Approx(want));
        total += want;
        wsum += c < 0 ? 0.0 : w.at({c});
      }
  REQUIRE(nll_loss(lp, t, -100, Reduction::Sum, w).item() == Approx(total));
  REQUIRE(nll_loss(lp, t, -100, Reduction::Mean, w).item() == Approx(total / wsum));
  // The same through a channels-last view.
  Tensor nhwc = lp.permute({0, 2, 3, 1}).contiguous().permute({0, 3, 1, 2});
  REQUIRE(nll_loss(nhwc, t, -100, Reduction::Mean, w).item() == Approx(total / wsum));
}

TEST_CASE("nll_loss: every target ignored gives a NaN mean and a zero gradient", "[softmax]") {
  Tensor lp = from_vector<double>({-1, -2, -3, -4}, {2, 2}).set_requires_grad();
  Tensor t = targets({-100, -100});
  Tensor mean_loss = nll_loss(lp, t);
  REQUIRE(std::isnan(mean_loss.item()));
  REQUIRE(nll_loss(lp, t, -100, Reduction::Sum).item() == 0.0);
  mean_loss.backward();
  REQUIRE(lp.grad().to_vector<double>() == std::vector<double>(4, 0.0));
}

TEST_CASE("cross_entropy: values and gradient match the closed forms", "[softmax]") {
  Tensor logits = from_vector<double>({1, 2, 3, 1, 1, 1}, {2, 3}).set_requires_grad();
  Tensor t = targets({2, 0});
  Tensor loss = cross_entropy(logits, t);
  const double l0 = std::log(1 + std::exp(-1.0) + std::exp(-2.0)), l1 = std::log(3.0);
  REQUIRE(loss.item() == Approx((l0 + l1) / 2));
  require_close(cross_entropy(logits, t, -100, Reduction::None), {l0, l1}, 1e-12);
  loss.backward();
  // d loss / d logits = (softmax - onehot) / N.
  const double s = std::exp(1.0) + std::exp(2.0) + std::exp(3.0);
  require_close(logits.grad(),
                {std::exp(1.0) / s / 2, std::exp(2.0) / s / 2, (std::exp(3.0) / s - 1) / 2, (1. / 3 - 1) / 2,
                 1. / 6, 1. / 6},
                1e-12);
  // [N, C, H, W] with weights and ignored positions equals nll_loss(log_softmax(x, 1)).
  Tensor x = uniform({2, 4, 3, 2}, DType::Float32, 9, -3, 3);
  Tensor tt = targets({0, 1, 2, 3, -100, 1, 3, 3, 2, 0, -100, 1}, {2, 3, 2});
  Tensor w = from_vector<float>({1, 2, 0.5, 3});
  for (Reduction r : {Reduction::None, Reduction::Sum, Reduction::Mean}) {
    Tensor want = nll_loss(log_softmax(x, 1), tt, -100, r, w);
    require_close(cross_entropy(x, tt, -100, r, w), want.to_vector<double>(), 1e-6);
  }
}

TEST_CASE("softmax: errors name the op, shapes, dtypes and bad targets", "[softmax][errors]") {
  REQUIRE_THROWS_WITH(softmax(zeros({2, 3}), 2), "[softmax] expected dim in [-2, 2), got 2");
  REQUIRE_THROWS_WITH(log_softmax(zeros({2}, DType::Int64), 0),
                      "[log_softmax] expected a float32 or float64 tensor, got int64");
  REQUIRE_THROWS_WITH(cross_entropy(zeros({4, 5}), zeros({3}, DType::Int64)),
                      "[cross_entropy] expected target of shape [4], got [3]");
  REQUIRE_THROWS_WITH(cross_entropy(zeros({4, 5}), zeros({4})),
                      "[cross_entropy] expected an int64 target, got float32");
  REQUIRE_THROWS_WITH(cross_entropy(zeros({4, 5}), targets({0, 1, 7, 2})),
                      "[cross_entropy] expected target values in [0, 5) or ignore_index -100, got 7");
  REQUIRE_THROWS_AS(cross_entropy(zeros({4, 5}), targets({0, 1, 7, 2})), std::invalid_argument);
  REQUIRE_THROWS_WITH(nll_loss(zeros({2, 3}), targets({-1, 0})),
                      "[nll_loss] expected target values in [0, 3) or ignore_index -100, got -1");
  REQUIRE_THROWS_WITH(nll_loss(zeros({2, 3}), targets({3, 5}), 3, Reduction::Sum, zeros({3})),
                      "[nll_loss] expected target values in [0, 3) or ignore_index 3, got 5");
  REQUIRE_NOTHROW(nll_loss(zeros({2, 3}), targets({-7, 0}), -7));
  REQUIRE_THROWS_WITH(nll_loss(zeros({2, 5}), targets({0, 1}), -100, Reduction::Mean, zeros({4})),
                      "[nll_loss] expected weight of shape [5], got [4]");
  REQUIRE_THROWS_WITH(
      nll_loss(zeros({2, 5}), targets({0, 1}), -100, Reduction::Mean, zeros({5}, DType::Float64)),
      "[nll_loss] expected weight of dtype float32, got float64");
  REQUIRE_THROWS_WITH(nll_loss(zeros({2, 5, 3, 4}), zeros({2, 4, 3}, DType::Int64)),
                      "[nll_loss] expected target of shape [2, 3, 4], got [2, 4, 3]");
  REQUIRE_THROWS_WITH(nll_loss(zeros({2, 3}, DType::Int64), targets({0, 1})),
                      "[nll_loss] expected a float32 or float64 input, got int64");
  REQUIRE_THROWS_WITH(nll_loss(zeros({}), zeros({}, DType::Int64)),
                      "[nll_loss] expected input of shape [C], [N, C] or [N, C, d1, ...], got []");
}

TEST_CASE("gradcheck: softmax", "[gradcheck]") {
  auto permuted = [](const Tensor& t) { return t.permute({2, 0, 1}); };
  auto sliced = [](const Tensor& t) { return t.slice(-1, 0, t.size(-1), 2); };
  for (int64_t dim : {0, 1, -1}) {
    auto f = [dim](const std::vector<Tensor>& in) { return softmax(in[0], dim); };
    REQUIRE_GRADCHECK(f, {rand_leaf({3, 4}, -2, 2, 1)});
    REQUIRE_GRADCHECK(f, {transposed_leaf({4, 3}, -2, 2, 2)});
    REQUIRE_GRADCHECK(f, {view_leaf({3, 8}, sliced, 3, -2, 2)});
    REQUIRE_GRADCHECK(f, {view_leaf({3, 4, 2}, permuted, 4, -2, 2)});
  }
  auto f0 = [](const std::vector<Tensor>& in) { return softmax(in[0], 0); };
  REQUIRE_GRADCHECK(f0, {rand_leaf({5}, -2, 2, 5)});
  REQUIRE_GRADCHECK(f0, {rand_leaf({}, -2, 2, 6)});
}

TEST_CASE("gradcheck: log_softmax", "[gradcheck]") {
  auto permuted = [](const Tensor& t) { return t.permute({2, 0, 1}); };
  auto sliced = [](const Tensor& t) { return t.slice(-1, 0, t.size(-1), 2); };
  for (int64_t dim : {0, 1, -1}) {
    auto f = [dim](const std::vector<Tensor>& in) { return log_softmax(in[0], dim); };
    REQUIRE_GRADCHECK(f, {rand_leaf({3, 4}, -2, 2, 1)});
    REQUIRE_GRADCHECK(f, {transposed_leaf({4, 3}, -2, 2, 2)});
    REQUIRE_GRADCHECK(f, {view_leaf({3, 8}, sliced, 3, -2, 2)});
    REQUIRE_GRADCHECK(f, {view_leaf({3, 4, 2}, permuted, 4, -2, 2)});
  }
  auto f0 = [](const std::vector<Tensor>& in) { return log_softmax(in[0], 0); };
  REQUIRE_GRADCHECK(f0, {rand_leaf({5}, -2, 2, 5)});
}

TEST_CASE("gradcheck: nll_loss", "[gradcheck]") {
  Tensor t = targets({1, 4, -100, 0});
  Tensor w = from_vector<double>({0.5, 1.0, 2.0, 1.5, 3.0});
  for (Reduction r : {Reduction::None, Reduction::Sum, Reduction::Mean}) {
    auto plain = [&](const std::vector<Tensor>& in) { return nll_loss(in[0], t, -100, r); };
    auto weighted = [&](const std::vector<Tensor>& in) { return nll_loss(in[0], t, -100, r, w); };
    REQUIRE_GRADCHECK(plain, {rand_leaf({4, 5}, -3, 0, 1)});
    REQUIRE_GRADCHECK(weighted, {rand_leaf({4, 5}, -3, 0, 2)});
    REQUIRE_GRADCHECK(weighted, {transposed_leaf({4, 5}, -3, 0, 3)});
  }
  Tensor t4 = targets({0, 2, -100, 1, 2, 2, 0, 1}, {2, 2, 2});
  Tensor w3 = from_vector<double>({2.0, 0.5, 1.0});
  for (Reduction r : {Reduction::None, Reduction::Mean}) {
    auto f = [&](const std::vector<Tensor>& in) { return nll_loss(in[0], t4, -100, r, w3); };
    REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 2, 2}, -3, 0, 4)});
  }
  auto single = [](const std::vector<Tensor>& in) {
    return nll_loss(in[0], scalar_tensor(2, DType::Int64), -100, Reduction::None);
  };
  REQUIRE_GRADCHECK(single, {rand_leaf({4}, -3, 0, 5)});
}

TEST_CASE("gradcheck: cross_entropy", "[gradcheck]") {
  Tensor t = targets({1, 4, -100, 0});
  Tensor w = from_vector<double>({0.5, 1.0, 2.0, 1.5, 3.0});
  auto nhwc = [](const Tensor& b) {
    return b.permute({0, 3, 1, 2});
  };  // channels-last storage, [N, C, H, W] view
  Tensor t4 = targets({0, 2, -100, 1, 2, 2, 0, -100}, {2, 2, 2});
  Tensor w3 = from_vector<double>({2.0, 0.5, 1.0});
  for (Reduction r : {Reduction::None, Reduction::Sum, Reduction::Mean}) {
    auto plain = [&](const std::vector<Tensor>& in) { return cross_entropy(in[0], t, -100, r); };
    auto weighted = [&](const std::vector<Tensor>& in) { return cross_entropy(in[0], t, -100, r, w); };
    auto spatial = [&](const std::vector<Tensor>& in) { return cross_entropy(in[0], t4, -100, r, w3); };
    REQUIRE_GRADCHECK(plain, {rand_leaf({4, 5}, -2, 2, 1)});
    REQUIRE_GRADCHECK(weighted, {rand_leaf({4, 5}, -2, 2, 2)});
    REQUIRE_GRADCHECK(weighted, {transposed_leaf({4, 5}, -2, 2, 3)});
    REQUIRE_GRADCHECK(spatial, {rand_leaf({2, 3, 2, 2}, -2, 2, 4)});
    REQUIRE_GRADCHECK(spatial, {view_leaf({2, 2, 2, 3}, nhwc, 5, -2, 2)});
  }
  // An ignore_index inside [0, C), and a single [C] sample with a 0-dim target.
  auto in_range = [](const std::vector<Tensor>& in) {
    return cross_entropy(in[0], targets({1, 2, 2, 0}), 2);
  };
  REQUIRE_GRADCHECK(in_range, {rand_leaf({4, 3}, -2, 2, 6)});
  auto single = [](const std::vector<Tensor>& in) {
    return cross_entropy(in[0], scalar_tensor(3, DType::Int64));
  };
  REQUIRE_GRADCHECK(single, {rand_leaf({5}, -2, 2, 7)});
}
