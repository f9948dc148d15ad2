#include <omp.h>
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/core.h"
#include "core/kernels/conv2d.h"
#include "core/kernels/conv2d_winograd.h"

using namespace depthmot::core;
using kernels::ConvGeometry;

namespace {

struct Case {
  int64_t n, cin, cout, h, w, ph, pw;
};

ConvGeometry geometry(const Case& c) {
  ConvGeometry p;
  p.batch = c.n;
  p.in_channels = c.cin;
  p.out_channels = c.cout;
  p.in_h = c.h;
  p.in_w = c.w;
  p.kernel_h = p.kernel_w = 3;
  p.pad_h = c.ph;
  p.pad_w = c.pw;
  p.out_h = kernels::conv_output_size(c.h, 3, 1, c.ph, 1);
  p.out_w = kernels::conv_output_size(c.w, 3, 1, c.pw, 1);
  return p;
}

std::string describe(const Case& c) {
  return str_cat("input [", c.n, ", ", c.cin, ", ", c.h, ", ", c.w, "] -> ", c.cout, " channels, pad (", c.ph,
                 ", ", c.pw, ")");
}

std::vector<float> uniform_floats(size_t n, uint64_t seed) {
  Generator gen(seed);
  std::vector<float> v(n);
  for (float& x : v) x = float(gen.uniform() * 2.0 - 1.0);
  return v;
}

std::vector<double> to_double(const std::vector<float>& v) {
  return {v.begin(), v.end()};
}

// F(4x4, 3x3) rounds more than a direct sum (its transforms scale values by up to ~10 before the products
// are summed back), so the bound is relative to the output's scale: max |got - want| <= 1e-4 max |want| +
// 1e-6.
void require_close(const std::vector<float>& got, const std::vector<double>& want) {
  REQUIRE(got.size() == want.size());
  double err = 0.0, scale = 0.0;
  bool finite = true;
  for (size_t i = 0; i < got.size(); ++i) {
    finite = finite && std::isfinite(got[i]);
    err = std::max(err, std::abs(double(got[i]) - want[i]));
    scale = std::max(scale, std::abs(want[i]));
  }
  REQUIRE(finite);
  INFO("max error " << err << ", output scale " << scale);
  REQUIRE(err <= 1e-4 * scale + 1e-6);
}

// Partial tiles (sizes not multiples of 4, images of one pixel), channel counts off the 6-row and
// 16-lane blocks, batches whose quads share a vector group, every pad the path takes.
const Case kCases[] = {
    {1, 1, 1, 1, 1, 1, 1},  {1, 3, 5, 3, 5, 1, 1},    {2, 17, 33, 7, 9, 1, 1}, {1, 33, 17, 13, 6, 1, 1},
    {2, 3, 1, 5, 3, 1, 1},  {1, 16, 32, 9, 21, 1, 1}, {2, 5, 7, 13, 37, 1, 1}, {1, 17, 6, 6, 5, 0, 0},
    {2, 4, 9, 11, 8, 2, 2}, {1, 7, 13, 4, 17, 0, 2},  {1, 2, 3, 3, 3, 0, 0},   {2, 33, 40, 19, 34, 1, 1},
};

// REQUIREs that run() returns the same bits at 1 and at 2 threads.
template <class Run>
void require_same_bits_at_1_and_2_threads(Run run) {
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const std::vector<float> one = run();
  omp_set_num_threads(std::max(2, threads));
  const std::vector<float> two = run();
  omp_set_num_threads(threads);
  REQUIRE(one == two);
}

}  // namespace

TEST_CASE("conv2d winograd: forward matches the float64 reference", "[conv2d][winograd]") {
  uint64_t seed = 1;
  for (const Case& c : kCases) {
    const ConvGeometry p = geometry(c);
    const auto x = uniform_floats(size_t(c.n * c.cin * c.h * c.w), seed++);
    const auto wt = uniform_floats(size_t(c.cout * c.cin * 9), seed++);
    const auto b = uniform_floats(size_t(c.cout), seed++);
    const size_t out_size = size_t(p.batch * p.out_channels * p.out_h * p.out_w);
    std::vector<double> want(out_size);
    const auto xd = to_double(x), wd = to_double(wt), bd = to_double(b);
    for (const bool bias : {false, true})
      for (const bool relu : {false, true}) {
        INFO(describe(c) << (bias ? " bias" : "") << (relu ? " relu" : ""));
        kernels::conv2d_forward_ref<double>(p, xd.data(), wd.data(), bias ? bd.data() : nullptr, want.data());
        if (relu)
          for (double& v : want) v = std::max(v, 0.0);
        std::vector<float> got(out_size, NAN);
        kernels::conv2d_winograd_forward(p, x.data(), wt.data(), bias ? b.data() : nullptr, got.data(), relu);
        require_close(got, want);
        if (relu) REQUIRE(*std::min_element(got.begin(), got.end()) >= 0.0f);
      }
  }
}

TEST_CASE("conv2d winograd: backward-input matches the float64 reference", "[conv2d][winograd]") {
  uint64_t seed = 100;
  for (const Case& c : kCases) {
    INFO(describe(c));
    const ConvGeometry p = geometry(c);
    const auto gy = uniform_floats(size_t(p.batch * p.out_channels * p.out_h * p.out_w), seed++);
    const auto wt = uniform_floats(size_t(c.cout * c.cin * 9), seed++);
    std::vector<double> want(size_t(c.n * c.cin * c.h * c.w));
    const auto gyd = to_double(gy), wd = to_double(wt);
    kernels::conv2d_backward_input_ref<double>(p, gyd.data(), wd.data(), want.data());
    std::vector<float> got(want.size(), NAN);
    kernels::conv2d_winograd_backward_input(p, gy.data(), wt.data(), got.data());
    require_close(got, want);
  }
}

TEST_CASE("conv2d winograd: 1 and 2 threads give the same bits", "[conv2d][winograd]") {
  // Several (block, channel chunk) work items, so two threads split them (and both transform a block).
  const Case cases[] = {{2, 20, 40, 30, 37, 1, 1}, {1, 33, 64, 45, 70, 1, 1}, {2, 17, 33, 13, 29, 0, 2}};
  for (const Case& c : cases) {
    INFO(describe(c));
    const ConvGeometry p = geometry(c);
    const auto x = uniform_floats(size_t(c.n * c.cin * c.h * c.w), 7);
    const auto wt = uniform_floats(size_t(c.cout * c.cin * 9), 8);
    const auto b = uniform_floats(size_t(c.cout), 9);
    const auto gy = uniform_floats(size_t(p.batch * p.out_channels * p.out_h * p.out_w), 10);
    auto run = [&] {
      std::vector<float> y(gy.size()), gx(x.size());
      kernels::conv2d_winograd_forward(p, x.data(), wt.data(), b.data(), y.data(), true);
      kernels::conv2d_winograd_backward_input(p, gy.data(), wt.data(), gx.data());
      y.insert(y.end(), gx.begin(), gx.end());
      return y;
    };
    require_same_bits_at_1_and_2_threads(run);
  }
}

// The weight gradient sums over every tile in the transformed domain, so its bound is relative to the
// gradient's scale as the forward's: max |got - want| <= 1e-4 max |want| + 1e-6 (measured <= 1.1e-5 on the
// DLA-34 shapes).
TEST_CASE("conv2d winograd: backward-weight matches the float64 reference", "[conv2d][winograd]") {
  uint64_t seed = 200;
  std::vector<Case> cases(std::begin(kCases), std::end(kCases));
  // Channel counts on every register-tile shape (16, 32, 48+ input channels; 64+ in column chunks), and
  // tiles in two superblocks (the last case).
  cases.insert(cases.end(), {{1, 33, 17, 13, 6, 2, 0},
                             {2, 17, 3, 7, 9, 0, 1},
                             {1, 70, 27, 9, 11, 1, 1},
                             {2, 32, 9, 5, 18, 1, 2},
                             {1, 1, 33, 3, 5, 2, 2},
                             {1, 40, 100, 40, 72, 1, 1}});
  for (const Case& c : cases) {
    INFO(describe(c));
    const ConvGeometry p = geometry(c);
    const auto x = uniform_floats(size_t(c.n * c.cin * c.h * c.w), seed++);
    const auto gy = uniform_floats(size_t(p.batch * p.out_channels * p.out_h * p.out_w), seed++);
    std::vector<double> want(size_t(c.cout * c.cin * 9));
    const auto xd = to_double(x), gyd = to_double(gy);
    kernels::conv2d_backward_weight_ref<double>(p, xd.data(), gyd.data(), want.data(), nullptr);
    std::vector<float> got(want.size(), NAN);
    kernels::conv2d_winograd_backward_weight(p, x.data(), gy.data(), got.data());
    require_close(got, want);
  }
}

TEST_CASE("conv2d winograd: backward-weight gives the same bits at 1 and 2 threads", "[conv2d][winograd]") {
  // Several superblocks of tiles (16 channels at 96 x 160) and one superblock split over many items.
  const Case cases[] = {{2, 16, 16, 96, 160, 1, 1}, {1, 96, 40, 21, 30, 1, 1}};
  for (const Case& c : cases) {
    INFO(describe(c));
    const ConvGeometry p = geometry(c);
    const auto x = uniform_floats(size_t(c.n * c.cin * c.h * c.w), 30);
    const auto gy = uniform_floats(size_t(p.batch * p.out_channels * p.out_h * p.out_w), 31);
    auto run = [&] {
      std::vector<float> gw(size_t(c.cout * c.cin * 9));
      kernels::conv2d_winograd_backward_weight(p, x.data(), gy.data(), gw.data());
      return gw;
    };
    require_same_bits_at_1_and_2_threads(run);
  }
}

TEST_CASE("conv2d winograd: applies only to 3x3 stride-1 ungrouped convolutions where it is faster",
          "[conv2d][winograd]") {
  const ConvGeometry p = geometry({1, 64, 64, 152, 272, 1, 1});
#if defined(__AVX512F__)
  for (const Case& c : {Case{1, 64, 64, 152, 272, 1, 1}, Case{1, 512, 512, 19, 34, 1, 1},
                        Case{2, 64, 256, 80, 144, 1, 1}, Case{1, 8, 8, 152, 272, 0, 2}}) {
    INFO(describe(c));
    REQUIRE(kernels::conv2d_winograd_forward_applicable(geometry(c)));
    REQUIRE(kernels::conv2d_winograd_backward_input_applicable(geometry(c)));
  }
  // Too few tile slots (8 x 8, 10 x 18 at batch 2: the weight transform is not amortised), too few
  // reduction channels.
  REQUIRE(!kernels::conv2d_winograd_forward_applicable(geometry({1, 64, 64, 8, 8, 1, 1})));
  REQUIRE(!kernels::conv2d_winograd_forward_applicable(geometry({2, 512, 512, 10, 18, 1, 1})));
  REQUIRE(!kernels::conv2d_winograd_forward_applicable(geometry({1, 4, 16, 152, 272, 1, 1})));
  REQUIRE(kernels::conv2d_winograd_backward_input_applicable(geometry({1, 4, 16, 152, 272, 1, 1})));
  REQUIRE(!kernels::conv2d_winograd_backward_input_applicable(geometry({1, 16, 4, 152, 272, 1, 1})));
  // Backward-weight: enough tiles (10 x 18 at batch 2, not batch 1), 12 input and 8 output channels, and
  // images more than a couple of pixels wide.
  for (const Case& c : {Case{2, 64, 64, 80, 144, 1, 1}, Case{2, 512, 512, 10, 18, 1, 1},
                        Case{2, 64, 27, 80, 144, 1, 1}, Case{1, 16, 8, 80, 144, 1, 1}}) {
    INFO(describe(c));
    REQUIRE(kernels::conv2d_winograd_backward_weight_applicable(geometry(c)));
  }
  for (const Case& c : {Case{1, 512, 512, 10, 18, 1, 1}, Case{1, 8, 16, 80, 144, 1, 1},
                        Case{1, 16, 4, 80, 144, 1, 1}, Case{1, 64, 64, 200, 1, 1, 1}}) {
    INFO(describe(c));
    REQUIRE(!kernels::conv2d_winograd_backward_weight_applicable(geometry(c)));
  }
#endif
  auto rejected = [](ConvGeometry q) {
    return !kernels::conv2d_winograd_forward_applicable(q) &&
           !kernels::conv2d_winograd_backward_input_applicable(q) &&
           !kernels::conv2d_winograd_backward_weight_applicable(q);
  };
  ConvGeometry q = p;
  q.stride_h = q.stride_w = 2;
  q.out_h = 76;
  q.out_w = 136;
  REQUIRE(rejected(q));
  q = p;
  q.kernel_h = q.kernel_w = 5;
  q.pad_h = q.pad_w = 2;
  REQUIRE(rejected(q));
  q = p;
  q.dil_h = q.dil_w = 2;
  q.pad_h = q.pad_w = 2;
  REQUIRE(rejected(q));
  q = p;
  q.groups = 2;
  REQUIRE(rejected(q));
  q = p;
  q.pad_h = q.pad_w = 3;
  q.out_h = 156;
  q.out_w = 276;
  REQUIRE(rejected(q));
}
