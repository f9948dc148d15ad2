#include <omp.h>
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/core.h"
#include "core/kernels/conv2d.h"
#include "core/ops/conv_geometry.h"
#include "fixtures.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;
using kernels::ConvGeometry;

namespace {

struct Case {
  int64_t n, cin, h, w, cout, kh, kw, sh, sw, ph, pw, dh, dw, groups;
  bool bias;
};

Conv2dOptions options(int64_t sh, int64_t sw, int64_t ph, int64_t pw, int64_t dh, int64_t dw,
                      int64_t groups) {
  Conv2dOptions o;
  o.stride = {sh, sw};
  o.padding = {ph, pw};
  o.dilation = {dh, dw};
  o.groups = groups;
  return o;
}

ConvGeometry geometry(const Case& c) {
  return conv_geometry({c.n, c.cin, c.h, c.w}, {c.cout, c.cin / c.groups, c.kh, c.kw},
                       options(c.sh, c.sw, c.ph, c.pw, c.dh, c.dw, c.groups));
}

std::string describe(const Case& c) {
  return str_cat("input [", c.n, ", ", c.cin, ", ", c.h, ", ", c.w, "] weight [", c.cout, ", ",
                 c.cin / c.groups, ", ", c.kh, ", ", c.kw, "] stride (", c.sh, ", ", c.sw, ") pad (", c.ph,
                 ", ", c.pw, ") dil (", c.dh, ", ", c.dw, ") groups ", c.groups, c.bias ? " bias" : "");
}

std::vector<float> uniform_floats(size_t n, uint64_t seed) {
  Generator gen(seed);
  std::vector<float> v(n);
  for (float& x : v) x = float(gen.uniform() * 2.0 - 1.0);
  return v;
}

// max |got - want| <= 1e-5 max |want| + 1e-6.
void require_close(const std::vector<float>& got, const std::vector<float>& want, const char* what) {
  REQUIRE(got.size() == want.size());
  double err = 0.0, scale = 0.0;
  for (size_t i = 0; i < got.size(); ++i) {
    err = std::max(err, std::abs(double(got[i]) - double(want[i])));
    scale = std::max(scale, std::abs(double(want[i])));
  }
  INFO(what << ": max error " << err << ", max |reference| " << scale);
  REQUIRE(err <= 1e-5 * scale + 1e-6);
}

// The fast float kernels against the reference loops: forward, backward-input, backward-weight and bias.
void check_against_ref(const Case& c, uint64_t seed) {
  const ConvGeometry p = geometry(c);
  INFO(describe(c) << " -> output " << p.out_h << "x" << p.out_w);
  REQUIRE(p.out_h >= 1);
  REQUIRE(p.out_w >= 1);
  const size_t nx = size_t(p.batch * p.in_channels * p.in_h * p.in_w);
  const size_t nw = size_t(p.out_channels * p.in_per_group() * p.kernel_h * p.kernel_w);
  const size_t ny = size_t(p.batch * p.out_channels * p.out_h * p.out_w);
  const std::vector<float> x = uniform_floats(nx, seed), w = uniform_floats(nw, seed + 1),
                           b = uniform_floats(size_t(p.out_channels), seed + 2),
                           gy = uniform_floats(ny, seed + 3);
  const float* bias = c.bias ? b.data() : nullptr;
  // Outputs start as NaN: every element must be written.
  const float nan = std::nanf("");
  std::vector<float> y(ny, nan), y_ref(ny, nan);
  kernels::conv2d_forward<float>(p, x.data(), w.data(), bias, y.data());
  kernels::conv2d_forward_ref<float>(p, x.data(), w.data(), bias, y_ref.data());
  require_close(y, y_ref, "forward");

  std::vector<float> gx(nx, nan), gx_ref(nx, nan);
  kernels::conv2d_backward_input<float>(p, gy.data(), w.data(), gx.data());
  kernels::conv2d_backward_input_ref<float>(p, gy.data(), w.data(), gx_ref.data());
  require_close(gx, gx_ref, "backward input");

  std::vector<float> gw(nw, nan), gw_ref(nw, nan), gb(size_t(p.out_channels), nan), gb_ref(gb);
  kernels::conv2d_backward_weight<float>(p, x.data(), gy.data(), gw.data(), gb.data());
  kernels::conv2d_backward_weight_ref<float>(p, x.data(), gy.data(), gw_ref.data(), gb_ref.data());
  require_close(gw, gw_ref, "backward weight");
  require_close(gb, gb_ref, "backward bias");
}

}  // namespace

TEST_CASE("conv2d: fast kernels match the reference on chosen geometries", "[conv2d]") {
  // n, cin, h, w, cout, kh, kw, sh, sw, ph, pw, dh, dw, groups, bias
  const std::vector<Case> cases = {
      {1, 3, 9, 11, 16, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},   // 3x3 same
      {2, 5, 7, 13, 13, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},    // odd channels, batch 2, bias
      {1, 4, 6, 100, 9, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},    // several tiles per row
      {1, 3, 12, 17, 16, 7, 7, 1, 1, 3, 3, 1, 1, 1, false},  // 7x7 first layer
      {1, 6, 15, 21, 10, 7, 7, 2, 2, 3, 3, 1, 1, 1, false},  // 7x7 stride 2
      {1, 16, 5, 5, 24, 1, 1, 1, 1, 0, 0, 1, 1, 1, true},    // 1x1
      {1, 40, 9, 7, 12, 1, 1, 1, 1, 0, 0, 1, 1, 1, false},   // 1x1, K past one register tile
      {1, 33, 6, 8, 7, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},    // K = 297 > one K block
      {1, 8, 11, 12, 16, 3, 3, 2, 2, 1, 1, 1, 1, 1, false},  // stride 2, even input
      {1, 8, 13, 9, 16, 3, 3, 2, 2, 1, 1, 1, 1, 1, true},    // stride 2, odd input
      {1, 4, 13, 14, 5, 3, 3, 3, 3, 1, 1, 1, 1, 1, false},   // stride 3
      {1, 4, 10, 9, 6, 3, 3, 1, 2, 0, 1, 1, 1, 1, false},    // mixed strides, padding
      {1, 5, 12, 12, 6, 3, 3, 1, 1, 2, 2, 2, 2, 1, false},   // dilation 2
      {1, 3, 14, 15, 4, 3, 3, 2, 1, 2, 1, 3, 2, 1, true},    // dilation 3 x 2 with stride
      {1, 6, 9, 9, 4, 5, 5, 1, 1, 2, 2, 1, 1, 1, false},     // 5x5
      {1, 4, 8, 9, 6, 3, 3, 1, 1, 4, 3, 1, 1, 1, false},     // padding larger than the kernel
      {1, 8, 9, 10, 8, 1, 1, 2, 2, 0, 0, 1, 1, 1, false},    // 1x1 stride 2: phases without taps
      {1, 3, 5, 6, 4, 3, 3, 4, 4, 1, 1, 1, 1, 1, false},     // stride > kernel
      {1, 8, 9, 11, 6, 3, 3, 1, 1, 1, 1, 1, 1, 2, true},     // groups 2
      {2, 12, 7, 8, 9, 3, 3, 2, 2, 1, 1, 1, 1, 3, false},    // groups 3, stride 2
      {1, 8, 10, 12, 8, 3, 3, 1, 1, 1, 1, 1, 1, 8, true},    // depthwise
      {2, 6, 9, 7, 12, 3, 3, 2, 2, 1, 1, 1, 1, 6, false},    // depthwise, channel multiplier 2
      {3, 4, 1, 1, 5, 1, 1, 1, 1, 0, 0, 1, 1, 1, true},      // 1x1 images, batch 3
      {2, 3, 1, 1, 4, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},     // 1x1 image, 3x3 kernel all padding
      {1, 2, 3, 2, 3, 3, 3, 1, 1, 0, 1, 1, 1, 1, false},     // input narrower than the kernel
      {1, 3, 2, 50, 5, 2, 4, 1, 3, 0, 2, 1, 1, 1, false},    // rectangular kernel
      {1, 2, 40, 3, 17, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},    // tall narrow image: tiles span rows
      // Wide rows exercise every tiling of the implicit GEMM: many output channels pack flat tiles
      // (stride 1 and 2), few read B in place (direct tiles), also with K over several blocks, and the
      // stride-2 backward phases run direct tiles with strided stores.
      {1, 8, 6, 150, 64, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},
      {1, 8, 7, 300, 40, 3, 3, 2, 2, 1, 1, 1, 1, 1, false},
      {1, 4, 5, 200, 8, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},
      {1, 40, 4, 120, 8, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},
      {1, 4, 6, 210, 16, 3, 3, 2, 2, 1, 1, 1, 1, 1, false},
      {1, 3, 5, 130, 16, 7, 7, 1, 1, 3, 3, 1, 1, 1, false},
      // 32+ output channels per group: backward-weight as a packed GEMM (1x1 reads the input in place).
      {1, 20, 9, 13, 40, 1, 1, 1, 1, 0, 0, 1, 1, 1, true},
      {2, 4, 6, 9, 64, 3, 3, 1, 1, 1, 1, 1, 1, 2, false},
      {1, 3, 26, 25, 33, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},
      // Over 1024 output pixels: backward-weight reduces over several pixel blocks.
      {1, 2, 30, 70, 4, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},
      {1, 2, 60, 70, 5, 3, 3, 2, 1, 1, 1, 1, 1, 1, false},
      {2, 2, 40, 130, 3, 3, 3, 2, 2, 1, 1, 1, 1, 1, false},
  };
  for (size_t i = 0; i < cases.size(); ++i) check_against_ref(cases[i], 100 + 10 * i);
}

TEST_CASE("conv2d: fast kernels match the reference on random geometries", "[conv2d]") {
  Generator gen(2024);
  int checked = 0;
  while (checked < 40) {
    Case c{};
    c.groups = std::array<int64_t, 4>{1, 1, 2, 0}[size_t(gen.integer(0, 4))];
    const int64_t per_group_in = gen.integer(1, 7), per_group_out = gen.integer(1, 7);
    c.n = gen.integer(1, 3);
    c.kh = std::array<int64_t, 4>{1, 3, 5, 7}[size_t(gen.integer(0, 4))];
    c.kw = gen.integer(0, 4) == 0 ? std::array<int64_t, 4>{1, 3, 5, 7}[size_t(gen.integer(0, 4))] : c.kh;
    if (c.groups == 0) {  // depthwise
      c.groups = gen.integer(2, 7);
      c.cin = c.groups;
      c.cout = c.groups * gen.integer(1, 3);
    } else {
      c.cin = per_group_in * c.groups;
      c.cout = per_group_out * c.groups;
    }
    c.h = gen.integer(1, 20);
    c.w = gen.integer(1, 60);
    c.sh = gen.integer(1, 4);
    c.sw = gen.integer(0, 2) ? c.sh : gen.integer(1, 4);
    c.dh = gen.integer(0, 4) ? 1 : 2;
    c.dw = gen.integer(0, 4) ? 1 : 2;
    c.ph = gen.integer(0, c.kh / 2 + 2);
    c.pw = gen.integer(0, c.kw / 2 + 2);
    c.bias = gen.integer(0, 2) == 1;
    if (kernels::conv_output_size(c.h, c.kh, c.sh, c.ph, c.dh) < 1 ||
        kernels::conv_output_size(c.w, c.kw, c.sw, c.pw, c.dw) < 1)
      continue;
    check_against_ref(c, 5000 + uint64_t(checked) * 7);
    ++checked;
  }
}

TEST_CASE("conv2d: channel-vector kernels match the reference", "[conv2d]") {
  // Output channels per group a multiple of 32 take the channel-vector forward (kernels/conv2d_cv.cpp);
  // input channels per group a multiple of 32 with stride 1 take its backward-input. Widths cover every
  // tile width (4..8 pixels, one tile narrower than 4) and border patches on both sides.
  // n, cin, h, w, cout, kh, kw, sh, sw, ph, pw, dh, dw, groups, bias
  const std::vector<Case> cases = {
      {1, 32, 5, 34, 32, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},   // 34 = 7 + 7 + 7 + 7 + 6
      {2, 64, 6, 17, 64, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},  // batch 2, two channel blocks
      {1, 32, 4, 3, 32, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},    // one tile narrower than 4
      {1, 32, 3, 1, 32, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},   // 1 pixel wide: every tap but one in padding
      {1, 7, 9, 29, 64, 3, 3, 2, 2, 1, 1, 1, 1, 1, false},   // stride 2, odd input channels
      {1, 6, 12, 40, 64, 7, 7, 2, 2, 3, 3, 1, 1, 1, false},  // ResNet-18 conv1
      {1, 32, 6, 23, 32, 3, 3, 3, 1, 2, 0, 1, 1, 1, true},   // stride 3 x 1, uneven padding
      {1, 32, 8, 26, 32, 3, 3, 1, 1, 2, 2, 2, 2, 1, false},  // dilation 2
      {1, 32, 7, 21, 32, 5, 3, 1, 1, 1, 4, 1, 1, 1, true},   // rectangular, padding past the kernel
      {1, 64, 5, 19, 32, 1, 1, 1, 1, 0, 0, 1, 1, 1, true},   // 1x1
      {1, 40, 4, 11, 96, 1, 1, 2, 2, 0, 0, 1, 1, 1, false},  // 1x1 stride 2
      {1, 64, 6, 13, 64, 3, 3, 1, 1, 1, 1, 1, 1, 2, true},   // groups 2 of 32
      {1, 32, 3, 5, 32, 3, 3, 1, 1, 0, 0, 1, 1, 1, false},   // no padding: a 1 x 3 output
      {1, 33, 9, 30, 32, 3, 3, 1, 1, 1, 1, 1, 1, 1, false},  // 33 input channels: forward only
  };
  for (size_t i = 0; i < cases.size(); ++i) check_against_ref(cases[i], 900 + 10 * i);
  Generator gen(77);
  for (int i = 0; i < 12; ++i) {
    Case c{};
    c.groups = gen.integer(1, 3);
    c.cin = c.groups * (gen.integer(0, 2) ? 32 : gen.integer(1, 40));
    c.cout = c.groups * 32 * gen.integer(1, 3);
    c.n = gen.integer(1, 3);
    c.kh = std::array<int64_t, 3>{1, 3, 5}[size_t(gen.integer(0, 3))];
    c.kw = gen.integer(0, 3) ? c.kh : 3;
    c.sh = c.sw = gen.integer(0, 3) ? 1 : 2;
    c.dh = c.dw = gen.integer(0, 4) ? 1 : 2;
    c.ph = gen.integer(0, c.kh / 2 + 2);
    c.pw = gen.integer(0, c.kw / 2 + 2);
    c.h = gen.integer(std::max<int64_t>(1, c.dh * (c.kh - 1) + 1 - 2 * c.ph), 9);
    c.w = gen.integer(std::max<int64_t>(1, c.dw * (c.kw - 1) + 1 - 2 * c.pw), 45);
    c.bias = gen.integer(0, 2) == 1;
    check_against_ref(c, 7000 + uint64_t(i) * 13);
  }
}

TEST_CASE("conv2d: float kernels give the same bits with 1 and 2 threads", "[conv2d]") {
  // Few output channels (dot backward-weight; the 7x7 one splits its output channels over the threads),
  // many (GEMM backward-weight, columns split per thread) and multiples of 32 (channel-vector kernels).
  for (const Case& c : {Case{2, 16, 23, 61, 24, 3, 3, 2, 1, 1, 1, 1, 1, 1, true},
                        Case{1, 3, 9, 130, 16, 7, 7, 1, 1, 3, 3, 1, 1, 1, true},
                        Case{1, 8, 20, 50, 40, 3, 3, 1, 1, 1, 1, 1, 1, 1, true},
                        Case{1, 32, 9, 37, 64, 3, 3, 1, 1, 1, 1, 1, 1, 1, true}}) {
    INFO(describe(c));
    const ConvGeometry p = geometry(c);
    const size_t nx = size_t(p.batch * p.in_channels * p.in_h * p.in_w);
    const size_t nw = size_t(p.out_channels * p.in_per_group() * p.kernel_h * p.kernel_w);
    const size_t ny = size_t(p.batch * p.out_channels * p.out_h * p.out_w), nb = size_t(p.out_channels);
    const std::vector<float> x = uniform_floats(nx, 1), w = uniform_floats(nw, 2), b = uniform_floats(nb, 3),
                             gy = uniform_floats(ny, 4);
    auto run = [&] {
      std::vector<float> y(ny), gx(nx), gw(nw), gb(nb);
      kernels::conv2d_forward<float>(p, x.data(), w.data(), b.data(), y.data());
      kernels::conv2d_backward_input<float>(p, gy.data(), w.data(), gx.data());
      kernels::conv2d_backward_weight<float>(p, x.data(), gy.data(), gw.data(), gb.data());
      y.insert(y.end(), gx.begin(), gx.end());
      y.insert(y.end(), gw.begin(), gw.end());
      y.insert(y.end(), gb.begin(), gb.end());
      return y;
    };
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    const std::vector<float> one = run();
    omp_set_num_threads(std::max(2, threads));
    const std::vector<float> two = run(), again = run();
    omp_set_num_threads(threads);
    REQUIRE(one == two);
    REQUIRE(two == again);
  }
}

TEST_CASE("conv2d: forward and gradients match PyTorch (fixture), in float64 and float32", "[conv2d]") {
  // params = [stride_h, stride_w, pad_h, pad_w, dil_h, dil_w, groups, has_bias].
  using depthmot::testing::fixture_tensor;
  using depthmot::testing::require_close;
  const auto fx = depthmot::testing::load_fixture("conv2d");
  int cases = 0;
  for (int k = 0; fx.count(str_cat("c", k, ".params")); ++k, ++cases) {
    const std::string key = str_cat("c", k);
    INFO("case " << key);
    const std::vector<int64_t> q = fixture_tensor(fx, key + ".params").to_vector<int64_t>();
    const Conv2dOptions o = options(q[0], q[1], q[2], q[3], q[4], q[5], q[6]);
    const bool has_bias = q[7] != 0;
    for (DType dtype : {DType::Float64, DType::Float32}) {
      INFO("dtype " << dtype_name(dtype));
      // float32 runs the fast kernels: compare at float precision.
      const double rtol = dtype == DType::Float64 ? 1e-12 : 1e-4,
                   atol = dtype == DType::Float64 ? 1e-12 : 1e-4;
      Tensor x = fixture_tensor(fx, key + ".input").to(dtype).clone().set_requires_grad();
      Tensor w = fixture_tensor(fx, key + ".weight").to(dtype).clone().set_requires_grad();
      Tensor b =
          has_bias ? fixture_tensor(fx, key + ".bias").to(dtype).clone().set_requires_grad() : Tensor();
      Tensor y = conv2d(x, w, b, o);
      REQUIRE(y.dtype() == dtype);
      require_close(y, fixture_tensor(fx, key + ".out"), rtol, atol);
      y.backward(fixture_tensor(fx, key + ".grad_out").to(dtype));
      require_close(x.grad(), fixture_tensor(fx, key + ".grad_input"), rtol, atol);
      require_close(w.grad(), fixture_tensor(fx, key + ".grad_weight"), rtol, atol);
      if (has_bias) require_close(b.grad(), fixture_tensor(fx, key + ".grad_bias"), rtol, atol);
    }
  }
  REQUIRE(cases >= 5);
}

TEST_CASE("gradcheck: conv2d", "[gradcheck][conv2d]") {
  using depthmot::testing::sliced_leaf;
  using depthmot::testing::transposed_leaf;
  auto with = [](Conv2dOptions o, bool bias) {
    return
        [o, bias](const std::vector<Tensor>& in) { return conv2d(in[0], in[1], bias ? in[2] : Tensor(), o); };
  };
  // 3x3 same padding, with bias.
  REQUIRE_GRADCHECK(
      with(options(1, 1, 1, 1, 1, 1, 1), true),
      {rand_leaf({2, 2, 5, 4}, -1, 1, 1), rand_leaf({3, 2, 3, 3}, -1, 1, 2), rand_leaf({3}, -1, 1, 3)});
  // Stride 2, groups 2, no bias.
  REQUIRE_GRADCHECK(with(options(2, 2, 1, 1, 1, 1, 2), false),
                    {rand_leaf({1, 4, 6, 7}, -1, 1, 4), rand_leaf({4, 2, 3, 3}, -1, 1, 5)});
  // Dilation 2 x 1, rectangular kernel, mixed strides.
  REQUIRE_GRADCHECK(
      with(options(1, 2, 2, 1, 2, 1, 1), true),
      {rand_leaf({1, 2, 7, 6}, -1, 1, 6), rand_leaf({2, 2, 3, 2}, -1, 1, 7), rand_leaf({2}, -1, 1, 8)});
  // Depthwise 1x1 ... 5x5 with a non-contiguous (sliced) input and a transposed weight.
  REQUIRE_GRADCHECK(with(options(1, 1, 2, 2, 1, 1, 3), false),
                    {sliced_leaf({1, 3, 5, 5}, -1, 1), rand_leaf({3, 1, 5, 5}, -1, 1, 9)});
  REQUIRE_GRADCHECK(with(options(1, 1, 0, 0, 1, 1, 1), true),
                    {rand_leaf({2, 3, 3, 4}, -1, 1, 10), transposed_leaf({2, 3, 1, 1}, -1, 1, 11),
                     rand_leaf({2}, -1, 1, 12)});
}

TEST_CASE("conv2d: only the gradients that are needed are computed", "[conv2d]") {
  Generator gen(3);
  Tensor x = randn({1, 2, 5, 5}, DType::Float32, &gen);
  Tensor w = randn({3, 2, 3, 3}, DType::Float32, &gen).set_requires_grad();
  Tensor b = randn({3}, DType::Float32, &gen);
  Tensor y = conv2d(x, w, b, options(1, 1, 1, 1, 1, 1, 1));
  REQUIRE(y.sizes() == Shape{1, 3, 5, 5});
  y.backward(ones_like(y));
  REQUIRE(w.grad().defined());
  REQUIRE_FALSE(x.grad().defined());
  REQUIRE_FALSE(b.grad().defined());
  // The weight gradient of an all-ones cotangent is the sum of the input over each tap's window.
  NoGradGuard guard;
  double expect = 0.0;
  for (int64_t i = 0; i < 5; ++i)
    for (int64_t j = 1; j < 5; ++j) expect += x.at({0, 1, i, j});  // tap (1, 2) of input channel 1
  REQUIRE(w.grad().at({2, 1, 1, 2}) == Approx(expect).epsilon(1e-5));
  // No grad mode: no graph.
  Tensor z = conv2d(x, w, b);
  REQUIRE(z.grad_fn() == nullptr);
  REQUIRE(z.sizes() == Shape{1, 3, 3, 3});
}

TEST_CASE("conv2d: argument errors name the shapes", "[conv2d][errors]") {
  const Tensor x = zeros({1, 6, 5, 5}), w = zeros({4, 3, 3, 3});
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5}), w),
                      "[conv2d] expected a 4-D input [N, C_in, H, W], got [1, 3, 5]");
  REQUIRE_THROWS_WITH(conv2d(x, zeros({4, 3, 3})),
                      "[conv2d] expected a 4-D weight [C_out, C_in / groups, kH, kW], got [4, 3, 3]");
  REQUIRE_THROWS_WITH(
      conv2d(x, zeros({4, 4, 3, 3}), Tensor(), options(1, 1, 0, 0, 1, 1, 2)),
      "[conv2d] expected input with 8 channels for weight [4, 4, 3, 3] and groups = 2, got [1, 6, 5, 5]");
  REQUIRE_THROWS_WITH(conv2d(x, w),
                      "[conv2d] expected input with 3 channels for weight [4, 3, 3, 3] and groups = 1, "
                      "got [1, 6, 5, 5]");
  REQUIRE_THROWS_WITH(
      conv2d(x, zeros({3, 2, 3, 3}), Tensor(), options(1, 1, 0, 0, 1, 1, 3 - 1)),
      "[conv2d] expected groups dividing the 3 output channels, got groups = 2 for weight [3, 2, 3, 3]");
  REQUIRE_THROWS_WITH(
      conv2d(zeros({1, 1, 2, 5}), zeros({1, 1, 3, 3})),
      "[conv2d] expected an output of at least 1x1, got 0x3 from input [1, 1, 2, 5] with weight "
      "[1, 1, 3, 3], padding [0, 0] and dilation [1, 1]");
  REQUIRE_THROWS_WITH(
      conv2d(zeros({1, 1, 5, 5}), zeros({1, 1, 3, 3}), Tensor(), options(1, 1, 0, 0, 3, 1, 1)),
      "[conv2d] expected an output of at least 1x1, got 0x3 from input [1, 1, 5, 5] with weight "
      "[1, 1, 3, 3], padding [0, 0] and dilation [3, 1]");
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5, 5}), w, zeros({3})),
                      "[conv2d] expected bias of shape [4] for weight [4, 3, 3, 3] and groups = 1, got [3]");
  REQUIRE_THROWS_WITH(
      conv2d(zeros({1, 3, 5, 5}), w, zeros({4, 1})),
      "[conv2d] expected bias of shape [4] for weight [4, 3, 3, 3] and groups = 1, got [4, 1]");
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5, 5}), w, Tensor(), options(0, 1, 0, 0, 1, 1, 1)),
                      "[conv2d] expected stride >= 1, got [0, 1]");
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5, 5}), w, Tensor(), options(1, 1, -1, 0, 1, 1, 1)),
                      "[conv2d] expected padding >= 0, got [-1, 0]");
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5, 5}), w, Tensor(), options(1, 1, 0, 0, 1, 1, 0)),
                      "[conv2d] expected groups >= 1, got 0");
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5, 5}, DType::Float64), w),
                      "[conv2d] expected a weight of the input's dtype float64, got float32");
  REQUIRE_THROWS_WITH(conv2d(zeros({1, 3, 5, 5}, DType::Int64), w),
                      "[conv2d] expected a float32 or float64 input, got int64");
}

TEST_CASE("conv2d: inference reuses packed weights only while their contents are unchanged", "[conv2d]") {
  // Under NoGradGuard the channel-vector forward keeps its packed copy of the weight, keyed by storage
  // identity and version: in-place updates and new tensors must not see a stale copy.
  Generator gen(31);
  const Tensor x = randn({1, 8, 6, 10}, DType::Float32, &gen);
  Tensor w = randn({32, 8, 3, 3}, DType::Float32, &gen);
  Conv2dOptions o;
  o.padding = {1, 1};
  NoGradGuard no_grad;
  auto reference = [&](const Tensor& weight) {
    const Tensor x64 = x.to(DType::Float64), w64 = weight.to(DType::Float64);
    return conv2d(x64, w64, Tensor(), o).to(DType::Float32).to_vector<float>();
  };
  auto close = [](const std::vector<float>& a, const std::vector<float>& b) {
    double err = 0.0;
    for (size_t i = 0; i < a.size(); ++i) err = std::max(err, std::abs(double(a[i]) - double(b[i])));
    return err < 1e-4;
  };
  const std::vector<float> first = conv2d(x, w, Tensor(), o).to_vector<float>();
  CHECK(close(first, reference(w)));
  CHECK(conv2d(x, w, Tensor(), o).to_vector<float>() == first);  // cached: same bits
  w.mul_(2.0);                                                   // in place: version bumps
  CHECK(close(conv2d(x, w, Tensor(), o).to_vector<float>(), reference(w)));
  const Tensor w2 = randn({32, 8, 3, 3}, DType::Float32, &gen);  // another tensor, maybe the same address
  CHECK(close(conv2d(x, w2, Tensor(), o).to_vector<float>(), reference(w2)));
  const Tensor view = cat({w2, w}, 0).narrow(0, 32, 32);  // same values as w at an offset of a new storage
  CHECK(close(conv2d(x, view, Tensor(), o).to_vector<float>(), reference(w)));
}
