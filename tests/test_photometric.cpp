// The fused photometric error (core/ops/photometric.h): fast kernels vs their scalar twins, the op vs the
// unfused pad / avg_pool2d / elementwise chain it replaces, thread-count independence, a float64 gradcheck.

#include <omp.h>

#include <catch2/catch.hpp>

#include "core/core.h"
#include "core/kernels/photometric.h"
#include "core/ops/photometric.h"
#include "depth/losses.h"
#include "fixtures.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;
using depthmot::testing::require_close;
using depthmot::testing::require_rel_close;

namespace {

// The chain the fused op replaces (monodepth2's compute_reprojection_loss).
Tensor unfused(const Tensor& pred, const Tensor& target, double w) {
  const Tensor l1 = mean(abs(target - pred), {1}, true);
  const Tensor s = mean(depthmot::depth::ssim(pred, target), {1}, true);
  return w * s + (1 - w) * l1;
}

// Images in [0, 1] with some flat patches (SSIM's clamp and abs' zero become active there) and copies of
// pred in target (|target - pred| = 0).
template <class T>
void random_images(Generator& gen, const kernels::PhotometricParams& p, Tensor& pred, Tensor& target) {
  const DType dt = std::is_same_v<T, float> ? DType::Float32 : DType::Float64;
  pred = rand({p.n, p.c, p.h, p.w}, dt, &gen);
  target = rand({p.n, p.c, p.h, p.w}, dt, &gen);
  T *x = pred.data<T>(), *y = target.data<T>();
  for (int64_t i = 0; i < pred.numel(); ++i) {
    const int64_t r = gen.integer(0, 10);
    if (r == 0) y[i] = x[i];
    if (r == 1) x[i] = y[i] = T(0.5);
  }
}

// Fast vs reference on random shapes. float32 tolerances allow for SSIM's cancellation (E[x^2] - mu^2)
// under a different summation order; float64 shows the kernels agree to rounding.
template <class T>
void check_fast_vs_ref(uint64_t seed, double rtol, double atol) {
  const DType dt = std::is_same_v<T, float> ? DType::Float32 : DType::Float64;
  Generator gen(seed);
  for (int trial = 0; trial < 150; ++trial) {
    kernels::PhotometricParams p;
    p.n = gen.integer(1, 3);
    p.c = gen.integer(1, 4);
    p.h = gen.integer(0, 4) == 0 ? gen.integer(33, 80) : gen.integer(2, 9);
    p.w = gen.integer(0, 4) == 0 ? gen.integer(20, 60) : gen.integer(2, 9);
    p.ssim_weight = gen.integer(0, 4) == 0 ? gen.uniform() : 0.85;
    INFO("n " << p.n << " c " << p.c << " " << p.h << "x" << p.w << " weight " << p.ssim_weight);
    Tensor x, y;
    random_images<T>(gen, p, x, y);
    Tensor o = full({p.n, 1, p.h, p.w}, 7.0, dt), orf = empty_like(o);
    kernels::photometric_forward<T>(p, x.data<T>(), y.data<T>(), o.data<T>());
    kernels::photometric_forward_ref<T>(p, x.data<T>(), y.data<T>(), orf.data<T>());
    require_close(o, orf, rtol, atol);
    const Tensor g = randn(o.sizes(), dt, &gen);
    Tensor gx = full(x.sizes(), 7.0, dt), gy = full(x.sizes(), 7.0, dt), gxr = empty_like(gx),
           gyr = empty_like(gy);
    kernels::photometric_backward<T>(p, g.data<T>(), x.data<T>(), y.data<T>(), gx.data<T>(), gy.data<T>());
    kernels::photometric_backward_ref<T>(p, g.data<T>(), x.data<T>(), y.data<T>(), gxr.data<T>(),
                                         gyr.data<T>());
    require_close(gx, gxr, rtol, atol);
    require_close(gy, gyr, rtol, atol);
    // Either gradient alone.
    Tensor gx2 = empty_like(gx), gy2 = empty_like(gy);
    kernels::photometric_backward<T>(p, g.data<T>(), x.data<T>(), y.data<T>(), gx2.data<T>(), nullptr);
    kernels::photometric_backward<T>(p, g.data<T>(), x.data<T>(), y.data<T>(), nullptr, gy2.data<T>());
    require_close(gx2, gx, 0, 0);
    require_close(gy2, gy, 0, 0);
  }
}

}  // namespace

TEST_CASE("photometric_error: fast kernels match the reference", "[photometric]") {
  SECTION("float64") {
    check_fast_vs_ref<double>(53, 1e-10, 1e-12);
  }
  SECTION("float32") {
    check_fast_vs_ref<float>(54, 1e-4, 2e-5);
  }
}

TEST_CASE("photometric_error: equals the unfused chain, values and gradients", "[photometric]") {
  Generator gen(59);
  for (const Shape& s : {Shape{2, 3, 7, 9}, Shape{1, 1, 2, 2}, Shape{1, 2, 2, 5}, Shape{2, 3, 40, 3}}) {
    INFO("shape " << shape_str(s));
    kernels::PhotometricParams p{s[0], s[1], s[2], s[3], 0.85};
    Tensor x, y;
    random_images<double>(gen, p, x, y);
    const Tensor g = randn({s[0], 1, s[2], s[3]}, DType::Float64, &gen);
    auto run = [&](bool fused) {
      const Tensor xl = x.clone().set_requires_grad(), yl = y.clone().set_requires_grad();
      const Tensor o = fused ? photometric_error(xl, yl) : unfused(xl, yl, 0.85);
      o.backward(g);
      return std::vector<Tensor>{o, xl.grad(), yl.grad()};
    };
    const auto a = run(true), b = run(false);
    for (size_t i = 0; i < a.size(); ++i) require_close(a[i], b[i], 1e-11, 1e-13);
  }
}

TEST_CASE("photometric_error: results do not depend on the thread count", "[photometric]") {
  // 2 x 3 x 96 x 77 elements: above the kernels' parallel threshold (2^15), so the rows split across threads.
  Generator gen(61);
  const Tensor x = rand({2, 3, 96, 77}, DType::Float32, &gen), y = rand({2, 3, 96, 77}, DType::Float32, &gen);
  auto run = [&] {
    const Tensor xl = x.clone().set_requires_grad(), yl = y.clone().set_requires_grad();
    const Tensor o = photometric_error(xl, yl);
    sum(o * o).backward();
    return std::vector<Tensor>{o, xl.grad(), yl.grad()};
  };
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto one = run();
  omp_set_num_threads(std::max(2, threads));
  const auto many = run();
  omp_set_num_threads(threads);
  for (size_t i = 0; i < one.size(); ++i) REQUIRE(one[i].to_vector<double>() == many[i].to_vector<double>());
}

TEST_CASE("gradcheck: photometric_error", "[gradcheck]") {
  // Values in [0.2, 0.8] keep SSIM's clamp inactive; |target - pred| stays away from 0 at this seed.
  for (const Shape& s : {Shape{2, 3, 4, 5}, Shape{1, 2, 2, 3}}) {
    const Tensor x = rand_leaf(s, 0.2, 0.8, 71), y = rand_leaf(s, 0.2, 0.8, 72);
    REQUIRE_GRADCHECK([](const std::vector<Tensor>& v) { return photometric_error(v[0], v[1], 0.7); },
                      {x, y});
  }
}

TEST_CASE("photometric_error: errors name the op and the shapes", "[photometric][errors]") {
  CHECK_THROWS_WITH(
      photometric_error(zeros({1, 3, 4, 4}), zeros({1, 3, 4, 5})),
      "[photometric_error] expected pred and target [N, C, H, W] of one shape, got [1, 3, 4, 4] "
      "and [1, 3, 4, 5]");
  CHECK_THROWS_WITH(
      photometric_error(zeros({1, 3, 1, 4}), zeros({1, 3, 1, 4})),
      "[photometric_error] expected H, W >= 2 (reflection padding of 1), got input [1, 3, 1, 4]");
  CHECK_THROWS_AS(photometric_error(zeros({1, 3, 4, 4}), zeros({1, 3, 4, 4}), 1.5), std::invalid_argument);
}
