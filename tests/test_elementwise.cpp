#include <omp.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/core.h"
#include "core/kernels/loops.h"
#include "core/kernels/vec_math.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;
using depthmot::testing::rand_leaf_away;
using depthmot::testing::sliced_leaf;
using depthmot::testing::transposed_leaf;

namespace {

// Gradchecks a unary op on contiguous, transposed, sliced and 0-dim inputs with values in [lo, hi) kept
// `gap` away from the kinks.
void check_unary(const std::function<Tensor(const Tensor&)>& op, double lo, double hi,
                 std::vector<double> kinks = {}) {
  auto f = [&](const std::vector<Tensor>& in) { return op(in[0]); };
  auto away = [&](Tensor t) {
    NoGradGuard guard;
    for (double k : kinks) {
      Tensor near = lt(abs(t - k), scalar_like(0.05, t));
      t.copy_(where(near, t + 0.1, t));
    }
    return t;
  };
  REQUIRE_GRADCHECK(f, {rand_leaf_away({3, 4}, kinks, 0.05, lo, hi)});
  REQUIRE_GRADCHECK(f, {away(transposed_leaf({4, 3}, lo, hi))});
  REQUIRE_GRADCHECK(f, {away(sliced_leaf({2, 3}, lo, hi))});
  REQUIRE_GRADCHECK(f, {rand_leaf_away({}, kinks, 0.05, lo, hi)});
}

// Gradchecks a binary op over equal, broadcast (both ways), scalar and non-contiguous shapes.
void check_binary(const std::function<Tensor(const Tensor&, const Tensor&)>& op, double lo, double hi,
                  double blo, double bhi) {
  auto f = [&](const std::vector<Tensor>& in) { return op(in[0], in[1]); };
  REQUIRE_GRADCHECK(f, {rand_leaf({3, 4}, lo, hi, 1), rand_leaf({3, 4}, blo, bhi, 2)});
  REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 4}, lo, hi, 3), rand_leaf({3, 1}, blo, bhi, 4)});
  REQUIRE_GRADCHECK(f, {rand_leaf({4}, lo, hi, 5), rand_leaf({2, 1, 4}, blo, bhi, 6)});
  REQUIRE_GRADCHECK(f, {rand_leaf({}, lo, hi, 7), rand_leaf({2, 2}, blo, bhi, 8)});
  REQUIRE_GRADCHECK(f, {transposed_leaf({4, 3}, lo, hi, 9), rand_leaf({4, 3}, blo, bhi, 10)});
  REQUIRE_GRADCHECK(f, {rand_leaf({2, 3}, lo, hi, 12), sliced_leaf({2, 3}, blo, bhi)});
}

}  // namespace

TEST_CASE("elementwise: forward values and broadcasting", "[elementwise]") {
  Tensor a = from_vector<float>({1, 2, 3, 4, 5, 6}, {2, 3});
  Tensor b = from_vector<float>({10, 20, 30});
  REQUIRE((a + b).to_vector<float>() == std::vector<float>{11, 22, 33, 14, 25, 36});
  REQUIRE((a - b).sizes() == Shape{2, 3});
  REQUIRE((a * 2.0).to_vector<float>() == std::vector<float>{2, 4, 6, 8, 10, 12});
  REQUIRE((1.0 - a).at({1, 2}) == -5.0);
  REQUIRE((a / b.unsqueeze(0)).at({1, 0}) == Approx(0.4));
  REQUIRE(pow(a, 2.0).at({1, 1}) == 25.0);
  REQUIRE(pow(a, a).at({0, 2}) == 27.0);
  REQUIRE(minimum(a, scalar_like(3.5, a)).to_vector<float>() == std::vector<float>{1, 2, 3, 3.5, 3.5, 3.5});
  REQUIRE(maximum(a, scalar_like(3.5, a)).to_vector<float>() == std::vector<float>{3.5, 3.5, 3.5, 4, 5, 6});
  REQUIRE(clamp(a, 2.0, 4.0).to_vector<float>() == std::vector<float>{2, 2, 3, 4, 4, 4});
  REQUIRE(clamp(a, std::nullopt, 2.0).to_vector<float>() == std::vector<float>{1, 2, 2, 2, 2, 2});
  REQUIRE(abs(-a).to_vector<float>() == a.to_vector<float>());
  REQUIRE(rsqrt(from_vector<double>({4.0})).item() == 0.5);
  REQUIRE(exp(log(a)).at({1, 2}) == Approx(6.0));
  Tensor ai = arange(4);
  REQUIRE((ai + ai).to_vector<int64_t>() == std::vector<int64_t>{0, 2, 4, 6});
}

TEST_CASE("elementwise: comparisons, masks and where", "[elementwise]") {
  Tensor a = from_vector<float>({1, 2, 3, 4});
  Tensor b = from_vector<float>({4, 2, 2, 5});
  Tensor m = lt(a, b);
  REQUIRE(m.dtype() == DType::Bool);
  REQUIRE(m.to_vector<int64_t>() == std::vector<int64_t>{1, 0, 0, 1});
  REQUIRE(le(a, b).to_vector<int64_t>() == std::vector<int64_t>{1, 1, 0, 1});
  REQUIRE(gt(a, b).to_vector<int64_t>() == std::vector<int64_t>{0, 0, 1, 0});
  REQUIRE(ge(a, b).to_vector<int64_t>() == std::vector<int64_t>{0, 1, 1, 0});
  REQUIRE(eq(a, b).to_vector<int64_t>() == std::vector<int64_t>{0, 1, 0, 0});
  REQUIRE(ne(a, b).to_vector<int64_t>() == std::vector<int64_t>{1, 0, 1, 1});
  REQUIRE((a > 2.5).to_vector<int64_t>() == std::vector<int64_t>{0, 0, 1, 1});
  REQUIRE(logical_not(m).to_vector<int64_t>() == std::vector<int64_t>{0, 1, 1, 0});
  REQUIRE(logical_and(m, a > 2.5).to_vector<int64_t>() == std::vector<int64_t>{0, 0, 0, 1});
  REQUIRE(logical_or(m, a > 2.5).to_vector<int64_t>() == std::vector<int64_t>{1, 0, 1, 1});
  REQUIRE(where(m, a, b).to_vector<float>() == std::vector<float>{1, 2, 2, 4});
  REQUIRE(where(m, a, scalar_like(0, a)).to_vector<float>() == std::vector<float>{1, 0, 0, 4});
  REQUIRE(sum(m).item() == 2);
  REQUIRE(sum(m).dtype() == DType::Int64);
}

TEST_CASE("elementwise: NaN propagates through minimum, maximum and clamp", "[elementwise]") {
  Tensor a = from_vector<double>({NAN, 1.0});
  Tensor b = from_vector<double>({0.0, NAN});
  for (const Tensor& r : {minimum(a, b), maximum(a, b)}) {
    REQUIRE(std::isnan(r.at({0})));
    REQUIRE(std::isnan(r.at({1})));
  }
  REQUIRE(std::isnan(clamp(a, 0.0, 1.0).at({0})));
}

TEST_CASE("elementwise: errors name the op, dtypes and shapes", "[elementwise][errors]") {
  Tensor a = zeros({2, 3}), b = zeros({4});
  REQUIRE_THROWS_WITH(add(a, b), "[add] expected broadcastable shapes, got [2, 3] and [4]");
  REQUIRE_THROWS_WITH(mul(a, zeros({2, 3}, DType::Float64)),
                      "[mul] expected tensors of one dtype, got float32 and float64");
  REQUIRE_THROWS_WITH(exp(zeros({2}, DType::Int64)), "[exp] expected a float32 or float64 tensor, got int64");
  REQUIRE_THROWS_WITH(where(a, a, a), "[where] expected a bool condition, got float32");
  REQUIRE_THROWS_WITH(where(a > 0.0, a, b), "[where] expected broadcastable shapes, got [2, 3] and [4]");
  REQUIRE_THROWS_WITH(clamp(a, std::nullopt, std::nullopt),
                      "[clamp] expected at least one of min and max, got neither");
  REQUIRE_THROWS_WITH(add(zeros({2}, DType::Bool), zeros({2}, DType::Bool)),
                      "[add] expected a float32, float64 or int64 tensor, got bool");
}

TEST_CASE("gradcheck: add", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return add(a, b); }, -1, 1, -1, 1);
}
TEST_CASE("gradcheck: sub", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return sub(a, b); }, -1, 1, -1, 1);
}
TEST_CASE("gradcheck: mul", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return mul(a, b); }, -1, 1, -1, 1);
}
TEST_CASE("gradcheck: div", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return div(a, b); }, -1, 1, 0.5, 2);
}
TEST_CASE("gradcheck: pow", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return pow(a, b); }, 0.5, 2, -1.5, 1.5);
  check_unary([](const Tensor& x) { return pow(x, 3.0); }, -1, 1);
  check_unary([](const Tensor& x) { return pow(x, -0.5); }, 0.5, 2);
}
TEST_CASE("gradcheck: minimum", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return minimum(a, b); }, -1, 1, -1, 1);
}
TEST_CASE("gradcheck: maximum", "[gradcheck]") {
  check_binary([](auto& a, auto& b) { return maximum(a, b); }, -1, 1, -1, 1);
}
TEST_CASE("elementwise: tied minimum/maximum split the gradient", "[elementwise]") {
  Tensor a = from_vector<double>({1.0, 2.0}).set_requires_grad();
  Tensor b = from_vector<double>({1.0, 3.0}).set_requires_grad();
  sum(maximum(a, b)).backward();
  REQUIRE(a.grad().to_vector<double>() == std::vector<double>{0.5, 0.0});
  REQUIRE(b.grad().to_vector<double>() == std::vector<double>{0.5, 1.0});
}
TEST_CASE("gradcheck: neg", "[gradcheck]") {
  check_unary([](const Tensor& x) { return neg(x); }, -1, 1);
}
TEST_CASE("gradcheck: exp", "[gradcheck]") {
  check_unary([](const Tensor& x) { return exp(x); }, -2, 2);
}
TEST_CASE("gradcheck: log", "[gradcheck]") {
  check_unary([](const Tensor& x) { return log(x); }, 0.2, 3);
}
TEST_CASE("gradcheck: sqrt", "[gradcheck]") {
  check_unary([](const Tensor& x) { return sqrt(x); }, 0.2, 3);
}
TEST_CASE("gradcheck: rsqrt", "[gradcheck]") {
  check_unary([](const Tensor& x) { return rsqrt(x); }, 0.2, 3);
}
TEST_CASE("gradcheck: abs", "[gradcheck]") {
  check_unary([](const Tensor& x) { return abs(x); }, -1, 1, {0.0});
}
TEST_CASE("gradcheck: clamp", "[gradcheck]") {
  check_unary([](const Tensor& x) { return clamp(x, -0.5, 0.5); }, -1, 1, {-0.5, 0.5});
  check_unary([](const Tensor& x) { return clamp(x, 0.0, std::nullopt); }, -1, 1, {0.0});
}
TEST_CASE("gradcheck: where", "[gradcheck]") {
  Tensor cond = from_vector<uint8_t>({1, 0, 0, 1, 1, 0}, {2, 3});
  auto f = [&](const std::vector<Tensor>& in) { return where(cond, in[0], in[1]); };
  REQUIRE_GRADCHECK(f, {rand_leaf({2, 3}, -1, 1, 1), rand_leaf({2, 3}, -1, 1, 2)});
  REQUIRE_GRADCHECK(f, {rand_leaf({3}, -1, 1, 3), rand_leaf({2, 1}, -1, 1, 4)});
  REQUIRE_GRADCHECK(f, {transposed_leaf({2, 3}, -1, 1, 5), rand_leaf({}, -1, 1, 6)});
}
TEST_CASE("gradcheck: sigmoid", "[gradcheck]") {
  check_unary([](const Tensor& x) { return sigmoid(x); }, -4, 4);
}
TEST_CASE("gradcheck: tanh", "[gradcheck]") {
  check_unary([](const Tensor& x) { return tanh(x); }, -2, 2);
}
TEST_CASE("gradcheck: relu", "[gradcheck]") {
  check_unary([](const Tensor& x) { return relu(x); }, -1, 1, {0.0});
}
TEST_CASE("gradcheck: elu", "[gradcheck]") {
  check_unary([](const Tensor& x) { return elu(x); }, -2, 2, {0.0});
  check_unary([](const Tensor& x) { return elu(x, 0.5); }, -2, 2, {0.0});
}
TEST_CASE("gradcheck: log_sigmoid", "[gradcheck]") {
  check_unary([](const Tensor& x) { return log_sigmoid(x); }, -5, 5);
}
TEST_CASE("gradcheck: softplus", "[gradcheck]") {
  check_unary([](const Tensor& x) { return softplus(x); }, -5, 5);
  check_unary([](const Tensor& x) { return softplus(x, 2.0, 3.0); }, -3, 3, {1.5});
}

TEST_CASE("activation: values match closed forms, also far in the tails", "[elementwise]") {
  Tensor x = from_vector<double>({-800.0, -1.0, 0.0, 2.0, 800.0});
  auto s = sigmoid(x).to_vector<double>();
  REQUIRE(s[0] == 0.0);
  REQUIRE(s[1] == Approx(1 / (1 + std::exp(1.0))));
  REQUIRE(s[4] == 1.0);
  auto ls = log_sigmoid(x).to_vector<double>();
  REQUIRE(ls[0] == Approx(-800.0));
  REQUIRE(ls[2] == Approx(-std::log(2.0)));
  REQUIRE(ls[4] == 0.0);
  auto sp = softplus(x).to_vector<double>();
  REQUIRE(sp[0] == 0.0);
  REQUIRE(sp[3] == Approx(std::log1p(std::exp(2.0))));
  REQUIRE(sp[4] == 800.0);
  auto e = elu(x).to_vector<double>();
  REQUIRE(e[1] == Approx(std::exp(-1.0) - 1));
  REQUIRE(e[3] == 2.0);
  REQUIRE(relu(x).to_vector<double>() == std::vector<double>{0, 0, 0, 2, 800});
  REQUIRE(tanh(x).at({1}) == Approx(std::tanh(-1.0)));
}

// ---- vectorised kernels vs naive std:: references ------------------------------------------------------

namespace {

namespace vec = depthmot::core::kernels::vec;

// Distance in units in the last place (0 for two NaNs or for +0 and -0, huge for NaN against a number).
int64_t ulp_distance(float a, float b) {
  if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b) ? 0 : int64_t(1) << 40;
  auto ordered = [](float f) {
    int32_t i;
    std::memcpy(&i, &f, sizeof i);
    return i < 0 ? -int64_t(i & 0x7fffffff) : int64_t(i);
  };
  return std::abs(ordered(a) - ordered(b));
}

// Every 32771st float32 bit pattern (all exponents, both signs, NaNs included) plus the edge values of the
// functions below: zeros, denormals, the overflow / underflow limits of exp, the clamps, +-1000, +-inf.
std::vector<float> wide_inputs() {
  std::vector<float> v;
  for (uint64_t bits = 0; bits < (uint64_t(1) << 32); bits += 32771) {
    uint32_t b = uint32_t(bits);
    float f;
    std::memcpy(&f, &b, sizeof f);
    v.push_back(f);
  }
  const float inf = std::numeric_limits<float>::infinity();
  for (float f : {0.0f,      1e-45f,      1e-40f,        1.17549435e-38f,
                  1e-30f,    1e-8f,       5.9604645e-8f, 1e-4f,
                  0.1f,      0.34657359f, 0.5f,          1.0f,
                  2.0f,      9.0f,        9.1f,          10.0f,
                  17.0f,     20.0f,       87.3f,         88.0f,
                  88.72283f, 88.7229f,    89.0f,         103.9f,
                  104.0f,    1000.0f,     3.4028235e38f, inf}) {
    v.push_back(f);
    v.push_back(-f);
  }
  v.push_back(std::numeric_limits<float>::quiet_NaN());
  v.push_back(-1.0f + 5.9604645e-8f);  // log1p just above -1
  return v;
}

// Applies a float32 tensor op and checks every element against `ref` (double math rounded to float).
void check_ulps(const char* name, const std::function<Tensor(const Tensor&)>& op,
                const std::function<double(double)>& ref, int64_t max_ulps, const std::vector<float>& in) {
  std::vector<float> out = op(from_vector<float>(in)).to_vector<float>();
  int64_t worst = 0;
  float at = 0;
  for (size_t i = 0; i < in.size(); ++i) {
    int64_t d = ulp_distance(out[i], float(ref(double(in[i]))));
    if (d > worst) {
      worst = d;
      at = in[i];
    }
  }
  INFO(name << ": worst " << worst << " ulp at x = " << at);
  REQUIRE(worst <= max_ulps);
}

double ref_sigmoid(double x) {
  return x >= 0 ? 1 / (1 + std::exp(-x)) : std::exp(x) / (1 + std::exp(x));
}
double ref_log_sigmoid(double x) {
  return std::min(x, 0.0) - std::log1p(std::exp(-std::abs(x)));
}
double ref_softplus(double x) {
  return x > 20 ? x : std::log1p(std::exp(x));
}

// Float32 operands of a [rows, cols] op in the layouts the kernels special-case: contiguous, transposed,
// stepped slice, broadcast row, broadcast scalar.
std::vector<Tensor> layouts(int64_t rows, int64_t cols, double lo, double hi, uint64_t seed) {
  Generator gen(seed);
  auto draw = [&](const Shape& s) {
    Tensor t = rand(s, DType::Float32, &gen);
    t.mul_(hi - lo);
    t.add_(scalar_tensor(lo));
    return t;
  };
  return {draw({rows, cols}), draw({cols, rows}).t(), draw({rows, 2 * cols + 1}).slice(1, 1, 2 * cols + 1, 2),
          draw({1, cols}).expand({rows, cols}), draw({}).expand({rows, cols})};
}

// Max |a - b| <= rtol * max |b| + atol over two float tensors of one shape (b the reference).
void require_close(const Tensor& a, const Tensor& b, double rtol = 1e-5, double atol = 1e-30) {
  REQUIRE(a.sizes() == b.sizes());
  auto av = a.to_vector<double>(), bv = b.to_vector<double>();
  double diff = 0, scale = 0;
  for (size_t i = 0; i < av.size(); ++i) {
    if (std::isnan(bv[i])) {
      REQUIRE(std::isnan(av[i]));
      continue;
    }
    diff = std::max(diff, std::abs(av[i] - bv[i]));
    scale = std::max(scale, std::abs(bv[i]));
  }
  INFO("max |a - b| = " << diff << ", max |b| = " << scale);
  REQUIRE(diff <= rtol * scale + atol);
}

// ref applied elementwise in double to a float tensor of any layout, as a contiguous float tensor.
Tensor naive_map(const Tensor& x, const std::function<double(double)>& ref) {
  std::vector<double> v = x.to_vector<double>();
  std::vector<float> r(v.size());
  for (size_t i = 0; i < v.size(); ++i) r[i] = float(ref(v[i]));
  return from_vector<float>(r, x.sizes());
}

}  // namespace

TEST_CASE("elementwise: vectorised float32 math is within 1-2 ulp of std:: over every exponent",
          "[elementwise]") {
  const std::vector<float> in = wide_inputs();
  // Primitives within 1 ulp of the double result rounded to float (AVX-512 polynomials; std:: otherwise).
  check_ulps(
      "exp", [](const Tensor& x) { return exp(x); }, [](double x) { return std::exp(x); }, 1, in);
  check_ulps(
      "log", [](const Tensor& x) { return log(x); }, [](double x) { return std::log(x); }, 1, in);
  check_ulps(
      "sqrt", [](const Tensor& x) { return sqrt(x); }, [](double x) { return std::sqrt(x); }, 0, in);
  check_ulps(
      "elu (expm1)", [](const Tensor& x) { return elu(x); },
      [](double x) { return x > 0 ? x : std::expm1(x); }, 1, in);
  // Composites within 2 ulp.
  check_ulps(
      "tanh", [](const Tensor& x) { return tanh(x); }, [](double x) { return std::tanh(x); }, 2, in);
  check_ulps(
      "sigmoid", [](const Tensor& x) { return sigmoid(x); }, ref_sigmoid, 2, in);
  check_ulps(
      "log_sigmoid", [](const Tensor& x) { return log_sigmoid(x); }, ref_log_sigmoid, 2, in);
  check_ulps(
      "softplus", [](const Tensor& x) { return softplus(x); }, ref_softplus, 2, in);
  check_ulps(
      "rsqrt", [](const Tensor& x) { return rsqrt(x); }, [](double x) { return 1 / std::sqrt(x); }, 1, in);
}

TEST_CASE("elementwise: packet log1p and expm1 are within 1 ulp of std::", "[elementwise]") {
  std::vector<float> in = wide_inputs();
  in.resize(in.size() / vec::kWidth * vec::kWidth);
  std::vector<float> e(in.size()), l(in.size());
  for (size_t i = 0; i < in.size(); i += vec::kWidth) {
    vec::store(&e[i], vec::expm1(vec::load(&in[i])));
    vec::store(&l[i], vec::log1p(vec::load(&in[i])));
  }
  int64_t worst_e = 0, worst_l = 0;
  for (size_t i = 0; i < in.size(); ++i) {
    worst_e = std::max(worst_e, ulp_distance(e[i], float(std::expm1(double(in[i])))));
    worst_l = std::max(worst_l, ulp_distance(l[i], float(std::log1p(double(in[i])))));
  }
  REQUIRE(worst_e <= 1);
  REQUIRE(worst_l <= 1);
  // Signed zeros and the special values.
  const float inf = std::numeric_limits<float>::infinity();
  float specials[16] = {-0.0f, 0.0f,  -1.0f, inf,   -inf,  NAN,   -2.0f, 1e-40f,
                        -0.0f, -0.0f, -0.0f, -0.0f, -0.0f, -0.0f, -0.0f, -0.0f};
  float lp[16], em[16], th[16];
  for (int64_t i = 0; i < 16; i += vec::kWidth) {
    vec::store(lp + i, vec::log1p(vec::load(specials + i)));
    vec::store(em + i, vec::expm1(vec::load(specials + i)));
    vec::store(th + i, vec::tanh(vec::load(specials + i)));
  }
  REQUIRE(std::signbit(lp[0]));
  REQUIRE(std::signbit(em[0]));
  REQUIRE(std::signbit(th[0]));
  REQUIRE(lp[2] == -inf);
  REQUIRE(lp[3] == inf);
  REQUIRE(std::isnan(lp[5]));
  REQUIRE(std::isnan(lp[6]));
  REQUIRE(lp[7] == 1e-40f);
  REQUIRE(em[3] == inf);
  REQUIRE(em[4] == -1.0f);
  REQUIRE(std::isnan(em[5]));
  REQUIRE(th[3] == 1.0f);
  REQUIRE(th[4] == -1.0f);
  REQUIRE(std::isnan(th[5]));
}

TEST_CASE("elementwise: sigmoid, softplus and log_sigmoid are stable at +-1000 and +-inf", "[elementwise]") {
  const double inf = std::numeric_limits<double>::infinity();
  for (DType dt : {DType::Float32, DType::Float64}) {
    // exp(-100) = 3.7e-44 is a denormal in float32, with 5 significant bits.
    const double tiny = std::exp(-100.0), eps = dt == DType::Float32 ? 0.05 : 1e-12;
    Tensor x = from_vector<double>({-inf, -1000.0, -100.0, 0.0, 100.0, 1000.0, inf}).to(dt);
    auto s = sigmoid(x).to_vector<double>();
    REQUIRE(s == std::vector<double>{0, 0, s[2], 0.5, 1, 1, 1});
    REQUIRE(s[2] == Approx(tiny).epsilon(eps));
    auto ls = log_sigmoid(x).to_vector<double>();
    REQUIRE(ls == std::vector<double>{-inf, -1000, -100, ls[3], ls[4], 0, 0});
    REQUIRE(ls[3] == Approx(-std::log(2.0)));
    REQUIRE(ls[4] == Approx(-tiny).epsilon(eps));
    auto sp = softplus(x).to_vector<double>();
    REQUIRE(sp == std::vector<double>{0, 0, sp[2], sp[3], 100, 1000, inf});
    REQUIRE(sp[2] == Approx(tiny).epsilon(eps));
    REQUIRE(sp[3] == Approx(std::log(2.0)));
    // A threshold beyond the float range of exp: the stable form does not overflow.
    REQUIRE(softplus(x, 1.0, 1e30).to_vector<double>()[5] == 1000.0);
    auto t = tanh(x).to_vector<double>();
    REQUIRE(t == std::vector<double>{-1, -1, -1, 0, 1, 1, 1});
    Tensor nan = full({3}, NAN, dt);
    for (const Tensor& r :
         {sigmoid(nan), tanh(nan), log_sigmoid(nan), softplus(nan), exp(nan), log(nan), elu(nan), relu(nan)})
      REQUIRE(std::isnan(r.at({2})));
  }
}

TEST_CASE("elementwise: float32 math matches naive std:: loops on tails, strided and broadcast inputs",
          "[elementwise]") {
  struct Fn {
    const char* name;
    std::function<Tensor(const Tensor&)> op;
    std::function<double(double)> ref;
  };
  const std::vector<Fn> fns = {
      {"exp", [](const Tensor& x) { return exp(x); }, [](double x) { return std::exp(x); }},
      {"log", [](const Tensor& x) { return log(abs(x)); }, [](double x) { return std::log(std::abs(x)); }},
      {"sqrt", [](const Tensor& x) { return sqrt(abs(x)); }, [](double x) { return std::sqrt(std::abs(x)); }},
      {"rsqrt", [](const Tensor& x) { return rsqrt(abs(x)); },
       [](double x) { return 1 / std::sqrt(std::abs(x)); }},
      {"sigmoid", [](const Tensor& x) { return sigmoid(x); }, ref_sigmoid},
      {"tanh", [](const Tensor& x) { return tanh(x); }, [](double x) { return std::tanh(x); }},
      {"elu", [](const Tensor& x) { return elu(x, 0.5); },
       [](double x) { return x > 0 ? x : double(0.5f) * std::expm1(x); }},
      {"log_sigmoid", [](const Tensor& x) { return log_sigmoid(x); }, ref_log_sigmoid},
      {"softplus", [](const Tensor& x) { return softplus(x, 2.0, 5.0); },
       [](double x) { return 2 * x > 5 ? x : std::log1p(std::exp(2 * x)) / 2; }},
  };
  for (const Fn& fn : fns) {
    INFO(fn.name);
    // Odd lengths: no packet, one partial packet, full packets plus a tail.
    for (int64_t n : {1, 7, 15, 16, 17, 33, 1031}) {
      Tensor x = layouts(1, n, -12, 12, uint64_t(n))[0].reshape({n});
      require_close(fn.op(x), naive_map(x, fn.ref));
    }
    for (int64_t rows : {1, 3, 9}) {
      for (const Tensor& x : layouts(rows, 19, -12, 12, uint64_t(rows))) {
        Tensor got = fn.op(x);
        require_close(got, naive_map(x, fn.ref));
        // Every float32 element goes through the same packet code, whatever its layout.
        REQUIRE(got.to_vector<float>() == fn.op(x.contiguous()).to_vector<float>());
      }
    }
  }
}

TEST_CASE("elementwise: vectorised backwards match naive std:: formulas in float32", "[elementwise]") {
  for (const Tensor& x0 : layouts(5, 37, -15, 15, 3)) {
    Tensor x = x0.contiguous().set_requires_grad();
    Tensor g = layouts(5, 37, -1, 1, 4)[0];
    log_sigmoid(x).backward(g);
    Tensor want = naive_map(x.detach(), [](double v) { return ref_sigmoid(-v); });
    require_close(x.grad(), mul(g, want));
    x.reset_grad();
    softplus(x, 2.0, 5.0).backward(g);
    want = naive_map(x.detach(), [](double v) { return 2 * v > 5 ? 1 : ref_sigmoid(2 * v); });
    require_close(x.grad(), mul(g, want));
  }
}

TEST_CASE("elementwise: arithmetic fast paths equal per-element float arithmetic", "[elementwise]") {
  Generator gen(5);
  auto r = [&](const Shape& s) { return randn(s, DType::Float32, &gen); };
  Tensor big = r({2, 3, 5, 7});
  std::vector<std::pair<Tensor, Tensor>> pairs = {
      {r({3, 5, 7}), r({3, 5, 7})},              // contiguous
      {big, r({1, 3, 1, 1})},                    // row broadcast ([N, C, H, W] + [1, C, 1, 1])
      {r({1, 3, 1, 1}), big},                    // ... on the left
      {big, r({7})},                             // last-dim broadcast
      {big, r({})},                              // scalar
      {r({}), big},                              // scalar on the left
      {r({7, 5}).t(), r({5, 7})},                // transposed
      {r({4, 9}).slice(1, 0, 9, 2), r({4, 1})},  // stepped slice with a broadcast column
  };
  using Op = std::function<Tensor(const Tensor&, const Tensor&)>;
  using Ref = std::function<double(float, float)>;
  const std::vector<std::pair<Op, Ref>> ops = {
      {[](auto& a, auto& b) { return add(a, b); }, [](float a, float b) { return a + b; }},
      {[](auto& a, auto& b) { return sub(a, b); }, [](float a, float b) { return a - b; }},
      {[](auto& a, auto& b) { return mul(a, b); }, [](float a, float b) { return a * b; }},
      {[](auto& a, auto& b) { return div(a, b); }, [](float a, float b) { return a / b; }},
      {[](auto& a, auto& b) { return minimum(a, b); }, [](float a, float b) { return std::min(a, b); }},
      {[](auto& a, auto& b) { return maximum(a, b); }, [](float a, float b) { return std::max(a, b); }},
      {[](auto& a, auto& b) { return lt(a, b); }, [](float a, float b) { return double(a < b); }},
      {[](auto& a, auto& b) { return ge(a, b); }, [](float a, float b) { return double(a >= b); }},
      {[](auto& a, auto& b) { return where(gt(a, b), a, b); },
       [](float a, float b) { return a > b ? a : b; }},
      {[](auto& a, auto& b) { return where(gt(a, b), a, scalar_like(0.0, a)); },
       [](float a, float b) { return a > b ? a : 0.0f; }},
      {[](auto& a, auto&) { return clamp(a, -0.5, 0.25); },
       [](float a, float) { return std::min(std::max(a, -0.5f), 0.25f); }},
      {[](auto& a, auto&) { return pow(a, 2.0); }, [](float a, float) { return a * a; }},
  };
  for (auto& [a, b] : pairs) {
    Shape sizes = broadcast_shapes(a.sizes(), b.sizes(), "test");
    Tensor ae = a.expand(sizes).contiguous(), be = b.expand(sizes).contiguous();
    auto av = ae.to_vector<float>(), bv = be.to_vector<float>();
    for (auto& [op, ref] : ops) {
      Tensor got = op(a.expand(sizes), b);  // expand: the unary ops (clamp, pow) see broadcast inputs too
      REQUIRE(got.sizes() == sizes);
      auto gv = got.to_vector<double>();
      for (size_t i = 0; i < gv.size(); ++i) REQUIRE(gv[i] == ref(av[i], bv[i]));
    }
  }
}

TEST_CASE("elementwise: int64 clamp with one bound, abs of -0 is +0", "[elementwise]") {
  REQUIRE(!std::signbit(abs(from_vector<float>({-0.0f})).item()));
  REQUIRE(abs(from_vector<int64_t>({-3, 0, 4})).to_vector<int64_t>() == std::vector<int64_t>{3, 0, 4});
  REQUIRE(clamp(arange(5), 1.0, std::nullopt).to_vector<int64_t>() == std::vector<int64_t>{1, 1, 2, 3, 4});
  REQUIRE(clamp(arange(5), std::nullopt, 2.0).to_vector<int64_t>() == std::vector<int64_t>{0, 1, 2, 2, 2});
  // min > max gives max everywhere, as torch.clamp.
  REQUIRE(clamp(arange(3), 2.0, 1.0).to_vector<int64_t>() == std::vector<int64_t>{1, 1, 1});
}

TEST_CASE("elementwise: results do not depend on the thread count", "[elementwise]") {
  const int threads = omp_get_max_threads();
  Generator gen(8);
  Tensor x = randn({3, 70001}, DType::Float32, &gen), b = randn({3, 1}, DType::Float32, &gen);
  REQUIRE(x.numel() >= depthmot::core::kernels::kParallelThreshold);
  auto run = [&] {
    return std::vector<std::vector<float>>{exp(x).to_vector<float>(), tanh(x.t()).to_vector<float>(),
                                           softplus(x).to_vector<float>(), add(x, b).to_vector<float>()};
  };
  omp_set_num_threads(1);
  auto one = run();
  omp_set_num_threads(std::max(2, threads));
  auto two = run();
  omp_set_num_threads(threads);
  REQUIRE(one == two);
}
