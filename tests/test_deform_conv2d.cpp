#include <omp.h>

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <type_traits>
#include <vector>

#include "core/core.h"
#include "core/kernels/deform_conv2d.h"
#include "core/ops/conv_geometry.h"
#include "fixtures.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::Fixture;
using depthmot::testing::fixture_tensor;
using depthmot::testing::load_fixture;
using depthmot::testing::rand_leaf;
using depthmot::testing::rand_leaf_away;
using depthmot::testing::sliced_leaf;
using depthmot::testing::transposed_leaf;
using kernels::ConvGeometry;

namespace {

struct Case {
  int64_t n, c_in, c_out, groups, h, w, kh, kw, sh, sw, ph, pw, dh, dw;
  double reach;  // offsets lie in (-reach, reach)
};

Conv2dOptions options_of(const Case& c) {
  Conv2dOptions o;
  o.stride = {c.sh, c.sw};
  o.padding = {c.ph, c.pw};
  o.dilation = {c.dh, c.dw};
  o.groups = c.groups;
  return o;
}

ConvGeometry geometry_of(const Case& c) {
  return conv_geometry({c.n, c.c_in, c.h, c.w}, {c.c_out, c.c_in / c.groups, c.kh, c.kw}, options_of(c),
                       "deform_conv2d");
}

// Offsets in (-reach, reach) whose fractional parts stay in [0.05, 0.95]: the sampling positions (integer
// base + offset) then keep 0.05 away from the integers, where bilinear interpolation has kinks, and so
// also from the -1 / H borders.
template <class T>
std::vector<T> offsets(int64_t n, double reach, Generator& gen) {
  std::vector<T> v(static_cast<size_t>(n));
  const int64_t span = std::max<int64_t>(1, int64_t(std::ceil(reach)));
  for (auto& x : v) x = T(double(gen.integer(-span, span)) + 0.05 + 0.9 * gen.uniform());
  return v;
}
template <class T>
std::vector<T> uniform(int64_t n, double lo, double hi, Generator& gen) {
  std::vector<T> v(static_cast<size_t>(n));
  for (auto& x : v) x = T(lo + (hi - lo) * gen.uniform());
  return v;
}

// max |a - b| <= rtol * max |b| + atol.
void require_close(const std::vector<float>& a, const std::vector<float>& b, const char* what,
                   double rtol = 1e-5, double atol = 1e-6) {
  REQUIRE(a.size() == b.size());
  double diff = 0, scale = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    diff = std::max(diff, std::abs(double(a[i]) - double(b[i])));
    scale = std::max(scale, std::abs(double(b[i])));
  }
  INFO(what << ": max |a - b| = " << diff << ", max |b| = " << scale);
  REQUIRE(diff <= rtol * scale + atol);
}

template <class T>
void require_close_t(const std::vector<T>& a, const std::vector<T>& b, const char* what) {
  if constexpr (std::is_same_v<T, float>) {
    require_close(a, b, what);
  } else {
    REQUIRE(a.size() == b.size());
    double diff = 0, scale = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      diff = std::max(diff, std::abs(a[i] - b[i]));
      scale = std::max(scale, std::abs(b[i]));
    }
    INFO(what << ": max |a - b| = " << diff << ", max |b| = " << scale);
    REQUIRE(diff <= 1e-12 * scale + 1e-14);
  }
}

double max_abs_diff(const Tensor& a, const Tensor& b) {
  return max(abs(a - b)).item();
}
double max_abs(const Tensor& a) {
  return max(abs(a)).item();
}

// Kernel sizes 1/2/3/4/8, strides 1/2/4, paddings, dilation, groups (incl. depthwise), odd sizes, batch > 1,
// offsets reaching well across the border; the last cases span several tiles of output pixels.
const std::vector<Case> kCases = {
    // n cin cout g  h  w kh kw sh sw ph pw dh dw reach
    {1, 3, 4, 1, 5, 6, 3, 3, 1, 1, 1, 1, 1, 1, 2.0},     {2, 4, 6, 2, 7, 5, 3, 3, 2, 2, 1, 1, 1, 1, 3.0},
    {1, 4, 4, 4, 6, 7, 3, 3, 1, 1, 2, 2, 2, 2, 1.0},     {2, 2, 3, 1, 5, 5, 1, 1, 1, 1, 0, 0, 1, 1, 1.5},
    {1, 3, 2, 1, 9, 8, 4, 4, 2, 2, 1, 1, 1, 1, 4.0},     {1, 2, 4, 2, 6, 9, 3, 2, 1, 4, 0, 1, 1, 2, 6.0},
    {1, 5, 3, 1, 3, 4, 3, 3, 1, 1, 1, 1, 1, 1, 9.0},     {1, 6, 6, 3, 7, 7, 2, 3, 2, 1, 1, 0, 3, 1, 0.5},
    {1, 2, 3, 1, 10, 9, 8, 8, 1, 2, 3, 3, 1, 1, 3.0},    {2, 8, 8, 1, 23, 25, 3, 3, 1, 1, 1, 1, 1, 1, 3.0},
    {1, 16, 12, 4, 30, 21, 3, 3, 1, 1, 1, 1, 1, 1, 2.0},
};

}  // namespace

TEST_CASE("deform_conv2d: fast kernels match the reference", "[deform_conv2d]") {
  Generator gen(17);
  for (const Case& c : kCases) {
    for (bool with_mask : {true, false}) {
      CAPTURE(c.n, c.c_in, c.c_out, c.groups, c.h, c.w, c.kh, c.kw, c.sh, c.sw, c.ph, c.pw, c.dh, c.dw,
              with_mask);
      const ConvGeometry p = geometry_of(c);
      const int64_t kk = c.kh * c.kw, np = p.out_h * p.out_w;
      REQUIRE(np > 0);
      const int64_t n_in = c.n * c.c_in * c.h * c.w, n_w = c.c_out * (c.c_in / c.groups) * kk;
      const int64_t n_out = c.n * c.c_out * np, n_off = c.n * 2 * kk * np, n_mask = c.n * kk * np;
      auto x = uniform<float>(n_in, -1, 1, gen), w = uniform<float>(n_w, -1, 1, gen);
      auto b = uniform<float>(c.c_out, -1, 1, gen), gy = uniform<float>(n_out, -1, 1, gen);
      auto off = offsets<float>(n_off, c.reach, gen), m = uniform<float>(n_mask, 0.05, 0.95, gen);
      const float* mp = with_mask ? m.data() : nullptr;

      std::vector<float> y(static_cast<size_t>(n_out), NAN), y_ref(y.size());
      kernels::deform_conv2d_forward(p, x.data(), off.data(), mp, w.data(), b.data(), y.data());
      kernels::deform_conv2d_forward_ref(p, x.data(), off.data(), mp, w.data(), b.data(), y_ref.data());
      require_close(y, y_ref, "output");

      std::vector<float> gx(static_cast<size_t>(n_in), NAN), goff(static_cast<size_t>(n_off), NAN),
          gm(static_cast<size_t>(n_mask), NAN), gw(static_cast<size_t>(n_w), NAN),
          gb(static_cast<size_t>(c.c_out));
      std::vector<float> gx_ref(gx.size()), goff_ref(goff.size()), gm_ref(gm.size()), gw_ref(gw.size()),
          gb_ref(gb.size());
      float* gmp = with_mask ? gm.data() : nullptr;
      kernels::deform_conv2d_backward(p, x.data(), off.data(), mp, w.data(), gy.data(), gx.data(),
                                      goff.data(), gmp, gw.data(), gb.data());
      kernels::deform_conv2d_backward_ref(p, x.data(), off.data(), mp, w.data(), gy.data(), gx_ref.data(),
                                          goff_ref.data(), with_mask ? gm_ref.data() : nullptr, gw_ref.data(),
                                          gb_ref.data());
      require_close(gx, gx_ref, "grad_input");
      require_close(goff, goff_ref, "grad_offset");
      if (with_mask) require_close(gm, gm_ref, "grad_mask");
      require_close(gw, gw_ref, "grad_weight");
      require_close(gb, gb_ref, "grad_bias");

      // Each gradient alone gives the same values as all of them together.
      std::vector<float> only(gx.size(), NAN);
      kernels::deform_conv2d_backward<float>(p, x.data(), off.data(), mp, w.data(), gy.data(), only.data(),
                                             nullptr, nullptr, nullptr, nullptr);
      REQUIRE(only == gx);
      only.assign(gw.size(), NAN);
      kernels::deform_conv2d_backward<float>(p, x.data(), off.data(), mp, w.data(), gy.data(), nullptr,
                                             nullptr, nullptr, only.data(), nullptr);
      REQUIRE(only == gw);
    }
  }
}

namespace {

// Everything the fast kernels compute for one problem.
template <class T>
struct Results {
  std::vector<T> y, gx, goff, gm, gw, gb;
  bool operator==(const Results&) const = default;
};

template <class T>
struct Problem {
  ConvGeometry p;
  std::vector<T> x, w, b, gy, off, m;
  bool with_mask = true, relu = false;

  Problem(const Case& c, bool mask, bool relu_, Generator& gen)
      : p(geometry_of(c)), with_mask(mask), relu(relu_) {
    const int64_t kk = c.kh * c.kw, np = p.out_h * p.out_w;
    x = uniform<T>(c.n * c.c_in * c.h * c.w, -1, 1, gen);
    w = uniform<T>(c.c_out * (c.c_in / c.groups) * kk, -1, 1, gen);
    b = uniform<T>(c.c_out, -1, 1, gen);
    gy = uniform<T>(c.n * c.c_out * np, -1, 1, gen);
    off = offsets<T>(c.n * 2 * kk * np, c.reach, gen);
    m = uniform<T>(c.n * kk * np, 0.05, 0.95, gen);
  }
  const T* mask() const { return with_mask ? m.data() : nullptr; }

  Results<T> fast() const {
    Results<T> r{std::vector<T>(gy.size(), T(NAN)),  std::vector<T>(x.size(), T(NAN)),
                 std::vector<T>(off.size(), T(NAN)), std::vector<T>(m.size(), T(NAN)),
                 std::vector<T>(w.size(), T(NAN)),   std::vector<T>(b.size(), T(NAN))};
    kernels::deform_conv2d_forward<T>(p, x.data(), off.data(), mask(), w.data(), b.data(), r.y.data(), relu);
    // The backward seed is masked like a ReLU's would be, so that relu changes what flows back too.
    std::vector<T> g = gy;
    if (relu)
      for (size_t i = 0; i < g.size(); ++i) g[i] = r.y[i] > 0 ? g[i] : T(0);
    kernels::deform_conv2d_backward<T>(p, x.data(), off.data(), mask(), w.data(), g.data(), r.gx.data(),
                                       r.goff.data(), with_mask ? r.gm.data() : nullptr, r.gw.data(),
                                       r.gb.data());
    if (!with_mask) r.gm.clear();  // not written
    return r;
  }

  Results<T> ref(const std::vector<T>& fast_y) const {
    Results<T> r{std::vector<T>(gy.size()), std::vector<T>(x.size()), std::vector<T>(off.size()),
                 std::vector<T>(m.size()),  std::vector<T>(w.size()), std::vector<T>(b.size())};
    kernels::deform_conv2d_forward_ref<T>(p, x.data(), off.data(), mask(), w.data(), b.data(), r.y.data());
    std::vector<T> g = gy;
    if (relu) {
      for (auto& v : r.y) v = std::max(v, T(0));
      // Seed from the fast output, so that both see the same ReLU pattern even for outputs near 0.
      for (size_t i = 0; i < g.size(); ++i) g[i] = fast_y[i] > 0 ? g[i] : T(0);
    }
    kernels::deform_conv2d_backward_ref<T>(p, x.data(), off.data(), mask(), w.data(), g.data(), r.gx.data(),
                                           r.goff.data(), with_mask ? r.gm.data() : nullptr, r.gw.data(),
                                           r.gb.data());
    return r;
  }
};

// Channel counts 1, 3, 17, 33, 64 and 136 (> one 128-column reduction block), output channels across 64
// (two weight panels) and not multiples of 16, groups, strides 1-2, dilation, offsets reaching far outside.
const std::vector<Case> kRandomCases = {
    // n cin cout g  h  w kh kw sh sw ph pw dh dw reach
    {1, 1, 1, 1, 7, 9, 3, 3, 1, 1, 1, 1, 1, 1, 2.0},    {2, 3, 5, 1, 8, 6, 3, 3, 2, 2, 1, 1, 1, 1, 3.0},
    {1, 17, 19, 1, 9, 11, 3, 3, 1, 1, 2, 2, 2, 2, 1.5}, {2, 33, 27, 1, 6, 7, 3, 3, 1, 1, 1, 1, 1, 1, 8.0},
    {1, 64, 70, 1, 10, 9, 3, 3, 1, 1, 1, 1, 1, 1, 2.0}, {1, 64, 64, 2, 9, 8, 3, 3, 2, 1, 1, 1, 1, 2, 2.5},
    {2, 34, 6, 2, 5, 8, 3, 2, 1, 2, 1, 0, 2, 1, 6.0},   {1, 136, 20, 1, 5, 6, 3, 3, 1, 1, 1, 1, 1, 1, 1.0},
    {1, 3, 3, 3, 6, 6, 3, 3, 1, 1, 1, 1, 1, 1, 1.0},    {1, 17, 33, 1, 13, 12, 1, 1, 2, 2, 0, 0, 1, 1, 1.5},
};

template <class T>
void check_random_cases(uint64_t seed) {
  Generator gen(seed);
  for (const Case& c : kRandomCases)
    for (bool with_mask : {true, false})
      for (bool relu : {false, true}) {
        CAPTURE(c.n, c.c_in, c.c_out, c.groups, c.h, c.w, c.kh, c.kw, c.sh, c.sw, c.dh, c.dw, with_mask,
                relu);
        const Problem<T> pr(c, with_mask, relu, gen);
        const Results<T> f = pr.fast(), r = pr.ref(f.y);
        require_close_t(f.y, r.y, "output");
        require_close_t(f.gx, r.gx, "grad_input");
        require_close_t(f.goff, r.goff, "grad_offset");
        if (with_mask) require_close_t(f.gm, r.gm, "grad_mask");
        require_close_t(f.gw, r.gw, "grad_weight");
        require_close_t(f.gb, r.gb, "grad_bias");
        if (relu) REQUIRE(*std::min_element(f.y.begin(), f.y.end()) == T(0));
      }
}

}  // namespace

// A trained DCN starts from zero offsets, so many stay within a rounding error of 0, where bilinear
// interpolation has its kinks. Base + offset rounded in float32 can land on the integer from below (at row
// 20, any offset in (-1e-6, 0)) and take the slope of the wrong side: up to 1% off in grad_offset at offsets
// of 1e-3 before the kernels split the offset into floor and fraction. The reference samples in double.
TEST_CASE("deform_conv2d: offsets within a rounding error of 0 keep their side of the integer",
          "[deform_conv2d]") {
  Generator gen(23);
  const Case c{2, 16, 16, 1, 24, 32, 3, 3, 1, 1, 1, 1, 1, 1, 0.0};
  const ConvGeometry p = geometry_of(c);
  const int64_t np = p.out_h * p.out_w, n_in = c.n * c.c_in * c.h * c.w, n_w = c.c_out * c.c_in * 9;
  const int64_t n_out = c.n * c.c_out * np, n_off = c.n * 18 * np, n_mask = c.n * 9 * np;
  auto x = uniform<float>(n_in, -1, 1, gen), w = uniform<float>(n_w, -1, 1, gen);
  auto gy = uniform<float>(n_out, -1, 1, gen), m = uniform<float>(n_mask, 0.05, 0.95, gen);
  std::vector<float> off(static_cast<size_t>(n_off));
  const float tiny[] = {0.0f, 1e-9f, -1e-9f, 3e-8f, -3e-8f, 4e-7f, -4e-7f, 1e-3f, -1e-3f};
  for (auto& o : off) o = tiny[gen.integer(0, 8)] * float(0.5 + gen.uniform());
  std::vector<float> y(static_cast<size_t>(n_out)), y_ref(y.size());
  kernels::deform_conv2d_forward<float>(p, x.data(), off.data(), m.data(), w.data(), nullptr, y.data());
  kernels::deform_conv2d_forward_ref<float>(p, x.data(), off.data(), m.data(), w.data(), nullptr,
                                            y_ref.data());
  require_close(y, y_ref, "output");
  std::vector<float> gx(static_cast<size_t>(n_in)), goff(static_cast<size_t>(n_off)),
      gm(static_cast<size_t>(n_mask)), gw(static_cast<size_t>(n_w));
  std::vector<float> gx_ref(gx.size()), goff_ref(goff.size()), gm_ref(gm.size()), gw_ref(gw.size());
  kernels::deform_conv2d_backward<float>(p, x.data(), off.data(), m.data(), w.data(), gy.data(), gx.data(),
                                         goff.data(), gm.data(), gw.data(), nullptr);
  kernels::deform_conv2d_backward_ref<float>(p, x.data(), off.data(), m.data(), w.data(), gy.data(),
                                             gx_ref.data(), goff_ref.data(), gm_ref.data(), gw_ref.data(),
                                             nullptr);
  require_close(gx, gx_ref, "grad_input");
  require_close(goff, goff_ref, "grad_offset");
  require_close(gm, gm_ref, "grad_mask");
  require_close(gw, gw_ref, "grad_weight");
}

TEST_CASE("deform_conv2d: randomized shapes, groups and ReLU match the reference", "[deform_conv2d]") {
  check_random_cases<float>(41);
}

TEST_CASE("deform_conv2d: randomized float64 shapes match the reference", "[deform_conv2d]") {
  check_random_cases<double>(43);
}

TEST_CASE("deform_conv2d: results are bit-identical at 1 and 2 threads", "[deform_conv2d]") {
  // Large enough for several forward tiles and all the backward slices, so that 2 threads really split it;
  // the last weight exceeds L2 (fewer, larger tiles and 2 slices).
  const std::vector<Case> cases = {
      {2, 17, 33, 1, 30, 21, 3, 3, 1, 1, 1, 1, 1, 1, 3.0},
      {1, 64, 64, 2, 24, 30, 3, 3, 1, 1, 1, 1, 1, 1, 12.0},
      {1, 256, 128, 1, 8, 7, 3, 3, 1, 1, 1, 1, 1, 1, 2.0},
  };
  const int threads = omp_get_max_threads();
  Generator gen(5);
  for (const Case& c : cases)
    for (bool relu : {false, true}) {
      CAPTURE(c.c_in, c.groups, relu);
      const Problem<float> pf(c, true, relu, gen);
      const Problem<double> pd(c, false, relu, gen);
      omp_set_num_threads(1);
      const Results<float> f1 = pf.fast();
      const Results<double> d1 = pd.fast();
      omp_set_num_threads(2);
      const Results<float> f2 = pf.fast(), f3 = pf.fast();
      const Results<double> d2 = pd.fast();
      omp_set_num_threads(threads);
      REQUIRE(f1 == f2);
      REQUIRE(f2 == f3);
      REQUIRE(d1 == d2);
      if (c.c_in < 256 || !relu) {
        const Results<float> r = pf.ref(f1.y);
        require_close_t(f1.y, r.y, "output");
        require_close_t(f1.gx, r.gx, "grad_input");
        require_close_t(f1.goff, r.goff, "grad_offset");
        require_close_t(f1.gm, r.gm, "grad_mask");
        require_close_t(f1.gw, r.gw, "grad_weight");
      }
    }
}

TEST_CASE("deform_conv2d: samples outside the image are 0", "[deform_conv2d]") {
  // Offsets of +-100 move every tap out of the image: the output is the bias alone and nothing flows back
  // except to the bias.
  Tensor x = ones({1, 2, 4, 5}).set_requires_grad(), w = ones({3, 2, 3, 3}).set_requires_grad();
  Tensor b = from_vector<float>({1, 2, 3}).set_requires_grad();
  Tensor off = full({1, 18, 4, 5}, 100.5).set_requires_grad(),
         m = full({1, 9, 4, 5}, 0.5).set_requires_grad();
  Conv2dOptions o;
  o.padding = {1, 1};
  Tensor y = deform_conv2d(x, off, m, w, b, o);
  REQUIRE(y.sizes() == Shape{1, 3, 4, 5});
  REQUIRE(y.at({0, 2, 1, 3}) == 3.0);
  sum(y).backward();
  REQUIRE(max_abs(x.grad()) == 0.0);
  REQUIRE(max_abs(off.grad()) == 0.0);
  REQUIRE(max_abs(m.grad()) == 0.0);
  REQUIRE(max_abs(w.grad()) == 0.0);
  REQUIRE(b.grad().to_vector<float>() == std::vector<float>{20, 20, 20});
  // With zero offsets and unit mask it is an ordinary zero-padded convolution: an all-ones 3x3 kernel over
  // ones counts the taps inside the image.
  Tensor y0 = deform_conv2d(x.detach(), zeros({1, 18, 4, 5}), Tensor(), w.detach(), Tensor(), o);
  REQUIRE(y0.at({0, 0, 0, 0}) == 2 * 4);
  REQUIRE(y0.at({0, 1, 1, 1}) == 2 * 9);
  REQUIRE(y0.at({0, 2, 3, 4}) == 2 * 4);
}

TEST_CASE("deform_conv2d: float64 kernels match the reference", "[deform_conv2d]") {
  Generator gen(3);
  for (const Case& c : {kCases[1], kCases[4], kCases[8], kCases[9]}) {
    const ConvGeometry p = geometry_of(c);
    const int64_t kk = c.kh * c.kw, ho = p.out_h, wo = p.out_w;
    Tensor x = from_vector(uniform<double>(c.n * c.c_in * c.h * c.w, -1, 1, gen), {c.n, c.c_in, c.h, c.w});
    Tensor off = from_vector(offsets<double>(c.n * 2 * kk * ho * wo, c.reach, gen), {c.n, 2 * kk, ho, wo});
    Tensor m = from_vector(uniform<double>(c.n * kk * ho * wo, 0.05, 0.95, gen), {c.n, kk, ho, wo});
    Tensor w = from_vector(uniform<double>(c.c_out * c.c_in / c.groups * kk, -1, 1, gen),
                           {c.c_out, c.c_in / c.groups, c.kh, c.kw});
    Tensor gy = from_vector(uniform<double>(c.n * c.c_out * ho * wo, -1, 1, gen), {c.n, c.c_out, ho, wo});
    Tensor y = empty_like(gy), y_ref = empty_like(gy);
    kernels::deform_conv2d_forward<double>(p, x.data<double>(), off.data<double>(), m.data<double>(),
                                           w.data<double>(), nullptr, y.data<double>());
    kernels::deform_conv2d_forward_ref<double>(p, x.data<double>(), off.data<double>(), m.data<double>(),
                                               w.data<double>(), nullptr, y_ref.data<double>());
    REQUIRE(max_abs_diff(y, y_ref) <= 1e-12 * max_abs(y_ref));
    std::vector<Tensor> fast, ref;
    for (auto* out : {&fast, &ref})
      for (const Tensor& like : {x, off, m, w}) out->push_back(empty_like(like));
    kernels::deform_conv2d_backward<double>(p, x.data<double>(), off.data<double>(), m.data<double>(),
                                            w.data<double>(), gy.data<double>(), fast[0].data<double>(),
                                            fast[1].data<double>(), fast[2].data<double>(),
                                            fast[3].data<double>(), nullptr);
    kernels::deform_conv2d_backward_ref<double>(
        p, x.data<double>(), off.data<double>(), m.data<double>(), w.data<double>(), gy.data<double>(),
        ref[0].data<double>(), ref[1].data<double>(), ref[2].data<double>(), ref[3].data<double>(), nullptr);
    for (size_t i = 0; i < fast.size(); ++i) {
      CAPTURE(i);
      REQUIRE(max_abs_diff(fast[i], ref[i]) <= 1e-12 * max_abs(ref[i]));
    }
  }
}

TEST_CASE("deform_conv2d: the op takes strided views and matches the kernels", "[deform_conv2d]") {
  Generator gen(23);
  const Case c = kCases[1];
  const ConvGeometry p = geometry_of(c);
  const int64_t kk = c.kh * c.kw, ho = p.out_h, wo = p.out_w;
  Tensor x =
      from_vector(uniform<float>(c.n * c.c_in * c.h * 2 * c.w, -1, 1, gen), {c.n, c.c_in, c.h, 2 * c.w})
          .slice(3, 0, 2 * c.w, 2);
  Tensor off = from_vector(offsets<float>(c.n * 2 * kk * ho * wo, c.reach, gen), {2 * kk, c.n, ho, wo})
                   .transpose(0, 1);
  Tensor m = from_vector(uniform<float>(c.n * kk * ho * wo, 0.05, 0.95, gen), {c.n, kk, ho, wo});
  Tensor w = from_vector(uniform<float>(c.c_out * c.c_in / c.groups * kk, -1, 1, gen),
                         {c.c_out, c.c_in / c.groups, c.kh, c.kw});
  Tensor y = deform_conv2d(x, off, m, w, Tensor(), options_of(c));
  REQUIRE(y.sizes() == Shape{c.n, c.c_out, ho, wo});
  Tensor xc = x.contiguous(), offc = off.contiguous();
  std::vector<float> y_ref(static_cast<size_t>(y.numel()));
  kernels::deform_conv2d_forward_ref<float>(p, xc.data<float>(), offc.data<float>(), m.data<float>(),
                                            w.data<float>(), nullptr, y_ref.data());
  require_close(y.to_vector<float>(), y_ref, "output");
}

namespace {
// Fixture params = [stride_h, stride_w, pad_h, pad_w, dil_h, dil_w, groups, has_mask, has_bias].
Conv2dOptions fixture_options(const std::vector<int64_t>& q) {
  Conv2dOptions o;
  o.stride = {q[0], q[1]};
  o.padding = {q[2], q[3]};
  o.dilation = {q[4], q[5]};
  o.groups = q[6];
  return o;
}
Tensor leaf(const Fixture& f, const std::string& key) {
  return fixture_tensor(f, key).clone().set_requires_grad();
}
void require_fixture_close(const Tensor& actual, const Fixture& f, const std::string& key) {
  INFO(key);
  depthmot::testing::require_close(actual, fixture_tensor(f, key), 1e-10, 1e-12);
}
}  // namespace

TEST_CASE("deform_conv2d: matches torchvision.ops.deform_conv2d", "[deform_conv2d]") {
  // tools/fixtures/deform_conv2d.py, float64. Agreement confirms that torchvision's offset / mask layout is
  // DCNv2's (channel 2k = dy, 2k + 1 = dx of tap k; mask channel k) and the border rules.
  const Fixture f = load_fixture("deform_conv2d");
  int cases = 0;
  for (const auto& [key, value] : f) {
    if (key[0] != 'c' || key.size() < 7 || key.substr(key.size() - 7) != ".params") continue;
    const std::string c = key.substr(0, key.size() - 6);
    CAPTURE(c);
    const std::vector<int64_t> q = value.to_vector<int64_t>();
    REQUIRE(q.size() == 9);
    Tensor x = leaf(f, c + "input"), off = leaf(f, c + "offset"), w = leaf(f, c + "weight");
    Tensor m = q[7] ? leaf(f, c + "mask") : Tensor(), b = q[8] ? leaf(f, c + "bias") : Tensor();
    Tensor y = deform_conv2d(x, off, m, w, b, fixture_options(q));
    require_fixture_close(y, f, c + "out");
    y.backward(fixture_tensor(f, c + "grad_out"));
    require_fixture_close(x.grad(), f, c + "grad_input");
    require_fixture_close(off.grad(), f, c + "grad_offset");
    require_fixture_close(w.grad(), f, c + "grad_weight");
    if (q[7]) require_fixture_close(m.grad(), f, c + "grad_mask");
    if (q[8]) require_fixture_close(b.grad(), f, c + "grad_bias");
    ++cases;
  }
  REQUIRE(cases == 3);
}

TEST_CASE("deform_conv2d: FairMOT's DCN (chunk, cat, sigmoid of the 27-channel conv) matches torchvision",
          "[deform_conv2d]") {
  // o1, o2, m = chunk(om, 3, dim=1); offset = cat(o1, o2); mask = sigmoid(m), as DCNv2's DCN module does.
  const Fixture f = load_fixture("deform_conv2d");
  const std::string c = "f0.";
  const std::vector<int64_t> q = fixture_tensor(f, c + "params").to_vector<int64_t>();
  Tensor x = leaf(f, c + "input"), om = leaf(f, c + "om"), w = leaf(f, c + "weight"), b = leaf(f, c + "bias");
  REQUIRE(om.size(1) == 27);
  std::vector<Tensor> parts = chunk(om, 3, 1);
  Tensor y = deform_conv2d(x, cat({parts[0], parts[1]}, 1), sigmoid(parts[2]), w, b, fixture_options(q));
  require_fixture_close(y, f, c + "out");
  y.backward(fixture_tensor(f, c + "grad_out"));
  require_fixture_close(x.grad(), f, c + "grad_input");
  require_fixture_close(om.grad(), f, c + "grad_om");
  require_fixture_close(w.grad(), f, c + "grad_weight");
  require_fixture_close(b.grad(), f, c + "grad_bias");
}

TEST_CASE("gradcheck: deform_conv2d", "[gradcheck][deform_conv2d]") {
  const std::vector<double> integers = {-3, -2, -1, 0, 1, 2, 3};
  auto run = [&](const Case& c, Tensor x, Tensor w, bool with_mask, bool with_bias, uint64_t seed) {
    const ConvGeometry p = geometry_of(c);
    const int64_t kk = c.kh * c.kw, ho = p.out_h, wo = p.out_w;
    // Offsets 0.1 away from the integers keep every sample off the kinks of bilinear interpolation.
    Tensor off = rand_leaf_away({c.n, 2 * kk, ho, wo}, integers, 0.1, -c.reach, c.reach, seed);
    Tensor m = rand_leaf({c.n, kk, ho, wo}, 0.1, 0.9, seed + 1);
    Tensor b = rand_leaf({c.c_out}, -1, 1, seed + 2);
    std::vector<Tensor> in{x, off, w};
    if (with_mask) in.push_back(m);
    if (with_bias) in.push_back(b);
    auto f = [&](const std::vector<Tensor>& t) {
      return deform_conv2d(t[0], t[1], with_mask ? t[3] : Tensor(), t[2],
                           with_bias ? t[with_mask ? 4 : 3] : Tensor(), options_of(c));
    };
    REQUIRE_GRADCHECK(f, in);
  };
  // FairMOT's DCN geometry (3x3, stride 1, pad 1) with mask and bias, offsets reaching across the border.
  Case a{1, 2, 3, 1, 4, 5, 3, 3, 1, 1, 1, 1, 1, 1, 2.0};
  run(a, rand_leaf({1, 2, 4, 5}, -1, 1, 1), rand_leaf({3, 2, 3, 3}, -1, 1, 2), true, true, 3);
  // Groups, stride 2, dilation, batch 2; non-contiguous input and weight; no mask.
  Case g{2, 4, 2, 2, 5, 4, 2, 3, 2, 2, 1, 0, 2, 1, 1.5};
  run(g, sliced_leaf({2, 4, 5, 4}, -1, 1, 4), transposed_leaf({2, 2, 2, 3}, -1, 1, 5), false, true, 6);
  // Depthwise with mask, no bias.
  Case d{1, 3, 3, 3, 4, 4, 3, 3, 1, 1, 1, 1, 1, 1, 1.0};
  run(d, rand_leaf({1, 3, 4, 4}, -1, 1, 7), rand_leaf({3, 1, 3, 3}, -1, 1, 8), true, false, 9);
}

TEST_CASE("deform_conv2d: errors name the shapes", "[deform_conv2d][errors]") {
  Tensor x = zeros({1, 4, 5, 5}), w = zeros({6, 4, 3, 3}), off = zeros({1, 18, 5, 5}),
         m = zeros({1, 9, 5, 5});
  Conv2dOptions o;
  o.padding = {1, 1};
  REQUIRE_THROWS_WITH(deform_conv2d(zeros({4, 5, 5}), off, m, w, Tensor(), o),
                      "[deform_conv2d] expected a 4-D input [N, C_in, H, W], got [4, 5, 5]");
  REQUIRE_THROWS_WITH(deform_conv2d(x, off, m, zeros({6, 4, 3}), Tensor(), o),
                      "[deform_conv2d] expected a 4-D weight [C_out, C_in / groups, kH, kW], got [6, 4, 3]");
  REQUIRE_THROWS_WITH(
      deform_conv2d(zeros({1, 3, 5, 5}), off, m, w, Tensor(), o),
      "[deform_conv2d] expected input with 4 channels for weight [6, 4, 3, 3] and groups = 1, got "
      "[1, 3, 5, 5]");
  REQUIRE_THROWS_WITH(
      deform_conv2d(x, zeros({1, 27, 5, 5}), m, w, Tensor(), o),
      "[deform_conv2d] expected offset of shape [1, 18, 5, 5] for input [1, 4, 5, 5] and weight "
      "[6, 4, 3, 3], got [1, 27, 5, 5]");
  REQUIRE_THROWS_WITH(
      deform_conv2d(x, off, m, w),
      "[deform_conv2d] expected offset of shape [1, 18, 3, 3] for input [1, 4, 5, 5] and weight "
      "[6, 4, 3, 3], got [1, 18, 5, 5]");
  REQUIRE_THROWS_WITH(deform_conv2d(x, off, zeros({1, 18, 5, 5}), w, Tensor(), o),
                      "[deform_conv2d] expected mask of shape [1, 9, 5, 5] for input [1, 4, 5, 5] and weight "
                      "[6, 4, 3, 3], got [1, 18, 5, 5]");
  REQUIRE_THROWS_WITH(
      deform_conv2d(x, off, m, w, zeros({4}), o),
      "[deform_conv2d] expected bias of shape [6] for weight [6, 4, 3, 3] and groups = 1, got [4]");
  o.groups = 4;
  REQUIRE_THROWS_WITH(
      deform_conv2d(x, off, m, w, Tensor(), o),
      "[deform_conv2d] expected groups dividing the 6 output channels, got groups = 4 for weight "
      "[6, 4, 3, 3]");
  o.groups = 1;
  REQUIRE_THROWS_WITH(deform_conv2d(x, off.to(DType::Float64), m, w, Tensor(), o),
                      "[deform_conv2d] expected an offset of the input's dtype float32, got float64");
  REQUIRE_THROWS_WITH(deform_conv2d(zeros({1, 4, 1, 1}), zeros({1, 18, 1, 1}), Tensor(), w),
                      "[deform_conv2d] expected an output of at least 1x1, got 0x0 from input [1, 4, 1, 1] "
                      "with weight [6, 4, 3, 3], padding [0, 0] and dilation [1, 1]");
}

TEST_CASE("gradcheck: deform_conv2d_relu", "[gradcheck][deform_conv2d]") {
  const std::vector<double> integers = {-3, -2, -1, 0, 1, 2, 3};
  const Case c{1, 2, 3, 1, 4, 5, 3, 3, 1, 1, 1, 1, 1, 1, 2.0};
  const ConvGeometry p = geometry_of(c);
  Tensor off = rand_leaf_away({1, 18, p.out_h, p.out_w}, integers, 0.1, -c.reach, c.reach, 3);
  Tensor m = rand_leaf({1, 9, p.out_h, p.out_w}, 0.1, 0.9, 4);
  auto f = [&](const std::vector<Tensor>& t) {
    return deform_conv2d_relu(t[0], t[1], t[3], t[2], t[4], options_of(c));
  };
  REQUIRE_GRADCHECK(f, {rand_leaf({1, 2, 4, 5}, -1, 1, 1), off, rand_leaf({3, 2, 3, 3}, -1, 1, 2), m,
                        rand_leaf({3}, -1, 1, 5)});
}

TEST_CASE("deform_conv2d_relu equals relu(deform_conv2d) in float32, forward and backward",
          "[deform_conv2d]") {
  Generator gen(12);
  const Tensor x0 = randn({2, 8, 9, 11}, DType::Float32, &gen);
  const Tensor off0 = randn({2, 18, 9, 11}, DType::Float32, &gen);
  const Tensor m0 = rand({2, 9, 9, 11}, DType::Float32, &gen);
  const Tensor w0 = randn({16, 8, 3, 3}, DType::Float32, &gen) * 0.2, b0 = randn({16}, DType::Float32, &gen);
  Conv2dOptions o;
  o.padding = {1, 1};
  std::vector<Tensor> a, b;
  for (const Tensor& t : {x0, off0, m0, w0, b0}) {
    a.push_back(t.clone().set_requires_grad());
    b.push_back(t.clone().set_requires_grad());
  }
  const Tensor fused = deform_conv2d_relu(a[0], a[1], a[2], a[3], a[4], o);
  const Tensor chain = relu(deform_conv2d(b[0], b[1], b[2], b[3], b[4], o));
  REQUIRE(max(abs(fused - chain)).item() == 0.0);
  const Tensor g = randn(fused.sizes(), DType::Float32, &gen);
  sum(mul(fused, g)).backward();
  sum(mul(chain, g)).backward();
  for (size_t i = 0; i < a.size(); ++i) CHECK(max(abs(a[i].grad() - b[i].grad())).item() == 0.0);
}
