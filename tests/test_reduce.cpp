#include <omp.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <functional>

#include "core/core.h"
#include "core/kernels/reduce.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;
using depthmot::testing::transposed_leaf;

TEST_CASE("reduce: sum, mean, max, min, argmax values", "[reduce]") {
  Tensor x = from_vector<float>({3, 1, 4, 1, 5, 9, 2, 6, 5, 3, 5, 8}, {2, 2, 3});
  REQUIRE(sum(x).item() == 52.0);
  REQUIRE(sum(x, {0}).sizes() == Shape{2, 3});
  REQUIRE(sum(x, {0}).to_vector<float>() == std::vector<float>{5, 7, 9, 4, 10, 17});
  REQUIRE(sum(x, {-1}, true).sizes() == Shape{2, 2, 1});
  REQUIRE(sum(x, {0, 2}).to_vector<float>() == std::vector<float>{21, 31});
  REQUIRE(mean(x, {1}).to_vector<float>() == std::vector<float>{2, 3, 6.5, 2.5, 5.5, 6.5});
  REQUIRE(max(x).item() == 9.0);
  REQUIRE(min(x).item() == 1.0);
  REQUIRE(amax(x, {0, 1}).to_vector<float>() == std::vector<float>{3, 6, 9});
  REQUIRE(amin(x, {2}, true).sizes() == Shape{2, 2, 1});
  auto [v, i] = max(x, 2);
  REQUIRE(v.to_vector<float>() == std::vector<float>{4, 9, 6, 8});
  REQUIRE(i.to_vector<int64_t>() == std::vector<int64_t>{2, 2, 1, 2});
  auto mn = min(x, 1, true);
  REQUIRE(mn.values.sizes() == Shape{2, 1, 3});
  REQUIRE(mn.indices.to_vector<int64_t>() == std::vector<int64_t>{1, 0, 0, 0, 1, 0});
  REQUIRE(argmax(x).item() == 5);
  REQUIRE(argmin(x).item() == 1);  // first occurrence of a tie
  REQUIRE(argmax(x.permute({2, 0, 1}), 0).to_vector<int64_t>() == std::vector<int64_t>{2, 2, 1, 2});
  REQUIRE(argmax(x, 1, true).sizes() == Shape{2, 1, 3});
  REQUIRE(sum(x.transpose(0, 2), {0}).to_vector<float>() == std::vector<float>{8, 13, 15, 16});
  Tensor big = ones({3, 100000}, DType::Float32);
  REQUIRE(sum(big, {1}).to_vector<float>() == std::vector<float>{100000, 100000, 100000});
  REQUIRE(sum(arange(10), {}).item() == 45);
}

TEST_CASE("reduce: errors", "[reduce][errors]") {
  Tensor x = zeros({2, 3});
  REQUIRE_THROWS_WITH(sum(x, {2}), "[sum] expected dim in [-2, 2), got 2");
  REQUIRE_THROWS_WITH(sum(x, {1, -1}), "[sum] expected each dim once, got [1, -1]");
  REQUIRE_THROWS_WITH(mean(arange(3)), "[mean] expected a float32 or float64 tensor, got int64");
  REQUIRE_THROWS_WITH(max(zeros({0, 3}), 0), "[max] expected a non-empty dim 0, got input [0, 3]");
  REQUIRE_THROWS_WITH(amax(zeros({0})), "[amax] expected a non-empty reduction, got input [0]");
}

TEST_CASE("gradcheck: sum", "[gradcheck]") {
  for (auto dims : std::vector<std::vector<int64_t>>{{}, {0}, {1, 2}, {-1}}) {
    for (bool keep : {false, true}) {
      auto f = [&](const std::vector<Tensor>& in) { return sum(in[0], dims, keep); };
      REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 4})});
    }
  }
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return sum(in[0], {0}); }, {transposed_leaf({4, 3})});
}

TEST_CASE("gradcheck: mean", "[gradcheck]") {
  for (auto dims : std::vector<std::vector<int64_t>>{{}, {1}, {0, 2}}) {
    for (bool keep : {false, true}) {
      auto f = [&](const std::vector<Tensor>& in) { return mean(in[0], dims, keep); };
      REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 4})});
    }
  }
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return mean(in[0], {1}, true); },
                    {transposed_leaf({4, 3})});
}

TEST_CASE("gradcheck: max", "[gradcheck]") {
  for (int64_t d : {0, 1, -1}) {
    for (bool keep : {false, true}) {
      auto f = [&](const std::vector<Tensor>& in) { return max(in[0], d, keep).values; };
      REQUIRE_GRADCHECK(f, {rand_leaf({3, 4, 2})});
    }
  }
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return max(in[0]); }, {rand_leaf({3, 4})});
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return max(in[0], 0).values; },
                    {transposed_leaf({4, 3})});
}

TEST_CASE("gradcheck: min", "[gradcheck]") {
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return min(in[0], 1).values; }, {rand_leaf({3, 4})});
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return min(in[0]); }, {transposed_leaf({4, 3})});
}

TEST_CASE("gradcheck: amax", "[gradcheck]") {
  REQUIRE_GRADCHECK(
      [](const std::vector<Tensor>& in) {
        return amax(in[0], {0, 2});
      },
      {rand_leaf({3, 4, 2})});
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return amax(in[0], {1}, true); },
                    {transposed_leaf({4, 3})});
}

TEST_CASE("gradcheck: amin", "[gradcheck]") {
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& in) { return amin(in[0], {1}); }, {rand_leaf({3, 4, 2})});
}

TEST_CASE("reduce: tied maxima share the gradient of max() but not of max(dim)", "[reduce]") {
  Tensor x = from_vector<double>({2.0, 2.0, 1.0}).set_requires_grad();
  max(x).backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{0.5, 0.5, 0.0});
  x.reset_grad();
  max(x, 0).values.backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{1.0, 0.0, 0.0});
}

// ---- blocked sums vs the naive reference --------------------------------------------------------------

namespace {

namespace kernels = depthmot::core::kernels;

// A float32 / float64 / int64 / bool tensor in some layout, and the dims to reduce.
struct SumCase {
  const char* name;
  std::function<Tensor(DType)> make;
  std::vector<int64_t> dims;
};

Tensor draw(const Shape& sizes, DType dt, uint64_t seed) {
  Generator gen(seed);
  if (dt == DType::Bool) return lt(rand(sizes, DType::Float32, &gen), scalar_tensor(0.3));
  if (dt == DType::Int64) return randint(-1000, 1000, sizes, &gen);
  // Mixed magnitudes and signs, so the order of summation matters in float32.
  Tensor t = randn(sizes, dt, &gen);
  return mul(t, exp(mul(rand(sizes, dt, &gen), scalar_tensor(8.0, dt))));
}

std::vector<SumCase> sum_cases() {
  auto mk = [](Shape s, uint64_t seed) { return [s, seed](DType dt) { return draw(s, dt, seed); }; };
  return {
      {"row, serial (short rows)", mk({5, 3}, 1), {1}},
      {"row, lanes over grouped rows", mk({50, 7, 9}, 2), {0, 2}},
      {"row, a long row split into blocks", mk({3, 20011}, 3), {1}},
      {"row, the unit-stride dim of a transposed tensor",
       [](DType dt) {
         return draw({130, 257}, dt, 4).t();
       },
       {0}},
      {"row, everything of a transposed tensor",
       [](DType dt) {
         return draw({130, 257}, dt, 4).t();
       },
       {}},
      {"row, NCHW over {0, 2, 3}", mk({3, 5, 13, 17}, 5), {0, 2, 3}},
      {"column, few columns, many rows", mk({2000, 17}, 6), {0}},
      {"column, runs longer than a chunk", mk({3, 2500}, 7), {0}},
      {"column, a kept outer dim", mk({4, 5, 6}, 8), {1}},
      {"column, permuted (strided output)",
       [](DType dt) {
         return draw({6, 7, 8}, dt, 9).permute({2, 0, 1});
       },
       {2}},
      {"column, broadcast (stride 0) reduced dim",
       [](DType dt) {
         return draw({1, 45}, dt, 10).expand({9, 45});
       },
       {0}},
      {"column, NCHW over {0}", mk({7, 3, 5, 11}, 11), {0}},
      {"generic, a stepped slice",
       [](DType dt) {
         return draw({9, 40}, dt, 12).slice(1, 1, 40, 3);
       },
       {1}},
      {"0-dim", mk({}, 13), {}},
      {"size-1 dims only", mk({1, 1}, 14), {1}},
  };
}

// Exact (long double) sums and sums of |x| over the reduced dims, one per output, for any layout.
void exact_sums(const Tensor& x, const std::vector<bool>& reduced, std::vector<long double>& sum,
                std::vector<long double>& abs_sum, std::vector<int64_t>& count) {
  std::vector<double> v = x.to_vector<double>();
  int64_t outputs = 1;
  for (int64_t d = 0; d < x.dim(); ++d)
    if (!reduced[d]) outputs *= x.size(d);
  sum.assign(size_t(outputs), 0);
  abs_sum.assign(size_t(outputs), 0);
  count.assign(size_t(outputs), 0);
  for (size_t i = 0; i < v.size(); ++i) {
    int64_t rem = int64_t(i), o = 0, scale = 1;
    for (int64_t d = x.dim() - 1; d >= 0; --d) {
      int64_t id = rem % x.size(d);
      rem /= x.size(d);
      if (!reduced[d]) {
        o += id * scale;
        scale *= x.size(d);
      }
    }
    sum[size_t(o)] += v[i];
    abs_sum[size_t(o)] += std::abs(v[i]);
    ++count[size_t(o)];
  }
}

std::vector<bool> reduced_mask(int64_t ndim, const std::vector<int64_t>& dims) {
  std::vector<bool> r(size_t(ndim), dims.empty());
  for (int64_t d : dims) r[size_t(d < 0 ? d + ndim : d)] = true;
  return r;
}

}  // namespace

TEST_CASE("reduce: blocked sums match the naive reference and the double-accumulation bound", "[reduce]") {
  for (const SumCase& c : sum_cases()) {
    for (DType dt : {DType::Float32, DType::Float64, DType::Int64, DType::Bool}) {
      INFO(c.name << ", " << dtype_name(dt));
      Tensor x = c.make(dt);
      std::vector<bool> reduced = reduced_mask(x.dim(), c.dims);
      Tensor got = sum(x, c.dims);
      // The naive twin on the same strided memory.
      Tensor ref = empty(got.sizes(), got.dtype());
      dispatch_all(dt, [&](auto tag) {
        using T = decltype(tag);
        using O = std::conditional_t<std::is_floating_point_v<T>, T, int64_t>;
        kernels::sum_ref(x.sizes(), x.strides(), reduced, x.data<T>(), ref.data<O>(), 1.0);
      });
      std::vector<long double> exact, abs_sum;
      std::vector<int64_t> count;
      exact_sums(x, reduced, exact, abs_sum, count);
      auto gv = got.to_vector<double>(), rv = ref.to_vector<double>();
      REQUIRE(gv.size() == exact.size());
      if (!is_floating(dt)) {
        REQUIRE(gv == rv);
        for (size_t o = 0; o < gv.size(); ++o) REQUIRE(gv[o] == double(exact[o]));
        continue;
      }
      // |fast - exact| <= n 2^-53 sum |x| (double accumulation) + half an ulp of the output type.
      const double out_eps = dt == DType::Float32 ? 0x1p-24 : 0x1p-53;
      double diff = 0, scale = 0;
      for (size_t o = 0; o < gv.size(); ++o) {
        const long double bound = count[o] * 0x1p-53L * abs_sum[o] + out_eps * std::abs(exact[o]);
        REQUIRE(std::abs(gv[o] - exact[o]) <= bound);
        diff = std::max(diff, std::abs(gv[o] - rv[o]));
        scale = std::max(scale, std::abs(rv[o]));
      }
      REQUIRE(diff <= 1e-5 * scale + 1e-30);
      // mean divides the same sums.
      if (x.numel() > 0) {
        auto mv = mean(x, c.dims, true).to_vector<double>();
        for (size_t o = 0; o < mv.size(); ++o)
          REQUIRE(mv[o] == Approx(double(exact[o] / count[o])).epsilon(1e-5));
      }
    }
  }
}

TEST_CASE("reduce: sums of empty tensors are 0 and means NaN", "[reduce]") {
  REQUIRE(sum(zeros({0, 3}), {0}).to_vector<float>() == std::vector<float>{0, 0, 0});
  REQUIRE(sum(zeros({3, 0}), {0}).numel() == 0);
  REQUIRE(sum(zeros({0}, DType::Int64)).item() == 0);
  REQUIRE(std::isnan(mean(zeros({0, 2}), {0}).at({1})));
}

TEST_CASE("reduce: sums do not depend on the thread count", "[reduce]") {
  const int threads = omp_get_max_threads();
  std::vector<std::pair<Tensor, std::vector<int64_t>>> cases = {
      {draw({3, 100003}, DType::Float32, 1), {}},             // one output, many row blocks
      {draw({64, 4099}, DType::Float32, 2), {1}},             // many rows
      {draw({2, 16, 67, 67}, DType::Float32, 3), {0, 2, 3}},  // NCHW channel sums
      {draw({20000, 33}, DType::Float32, 4), {0}},            // column blocks along the reduced dim
      {draw({9, 16, 1500}, DType::Float64, 5), {0}},          // many column chunks
  };
  for (auto& c : cases) REQUIRE(c.first.numel() >= kernels::kParallelThreshold);
  auto run = [&] {
    std::vector<std::vector<double>> r;
    for (auto& [x, dims] : cases) r.push_back(sum(x, dims).to_vector<double>());
    return r;
  };
  omp_set_num_threads(1);
  auto one = run();
  omp_set_num_threads(std::max(2, threads));
  auto two = run();
  omp_set_num_threads(threads);
  REQUIRE(one == two);
}

TEST_CASE("reduce: max / min over a dim agree between the contiguous and the strided path", "[reduce]") {
  // The contiguous path walks rows of the trailing dims; a transposed copy of the same values takes the
  // generic path. NaNs (which win) and ties (the first index wins) included.
  Generator gen(83);
  for (int trial = 0; trial < 60; ++trial) {
    const Shape s{gen.integer(1, 4), gen.integer(1, 6), gen.integer(2, 7), gen.integer(2, 90)};
    Tensor x = randn(s, DType::Float32, &gen);
    float* xp = x.data<float>();
    for (int64_t i = 0; i < x.numel(); ++i) {
      const int64_t r = gen.integer(0, 30);
      if (r == 0) xp[i] = NAN;
      if (r < 5) xp[i] = 0.25f;
    }
    const Tensor strided = x.transpose(2, 3).contiguous().transpose(2, 3);
    REQUIRE_FALSE(strided.is_contiguous());
    for (int64_t d = 0; d < 4; ++d)
      for (bool take_max : {true, false}) {
        INFO("shape " << shape_str(s) << " dim " << d << " max " << take_max);
        const ValuesIndices a = take_max ? max(x, d) : min(x, d);
        const ValuesIndices b = take_max ? max(strided, d) : min(strided, d);
        REQUIRE(a.indices.to_vector<int64_t>() == b.indices.to_vector<int64_t>());
        const auto va = a.values.to_vector<double>(), vb = b.values.to_vector<double>();
        for (size_t i = 0; i < va.size(); ++i)
          REQUIRE((va[i] == vb[i] || (va[i] != va[i] && vb[i] != vb[i])));
        // The backward scatters the cotangent to the winners.
        const Tensor xl = x.clone().set_requires_grad();
        const Tensor g = randn(a.values.sizes(), DType::Float32, &gen);
        (take_max ? max(xl, d) : min(xl, d)).values.backward(g);
        const Tensor expect = scatter_add(zeros(s), d, a.indices.unsqueeze(d), g.unsqueeze(d));
        REQUIRE(xl.grad().to_vector<double>() == expect.to_vector<double>());
      }
  }
}
