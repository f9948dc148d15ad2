#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/core.h"
#include "core/kernels/conv_transpose2d.h"
#include "core/ops/conv_geometry.h"
#include "fixtures.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::Fixture;
using depthmot::testing::fixture_tensor;
using depthmot::testing::load_fixture;
using depthmot::testing::rand_leaf;
using depthmot::testing::sliced_leaf;
using depthmot::testing::transposed_leaf;
using kernels::ConvGeometry;
using kernels::ConvTransposeAlgo;

namespace {

struct Case {
  int64_t n, c_in, c_out, groups, h, w, kh, kw, sh, sw, ph, pw, dh, dw, oph, opw;
};

ConvTranspose2dOptions options_of(const Case& c) {
  ConvTranspose2dOptions o;
  o.stride = {c.sh, c.sw};
  o.padding = {c.ph, c.pw};
  o.dilation = {c.dh, c.dw};
  o.output_padding = {c.oph, c.opw};
  o.groups = c.groups;
  return o;
}

ConvGeometry geometry_of(const Case& c) {
  return conv_transpose_geometry({c.n, c.c_in, c.h, c.w}, {c.c_in, c.c_out / c.groups, c.kh, c.kw},
                                 options_of(c));
}

// max |a - b| <= rtol * max |b| + atol.
void require_close(const std::vector<float>& a, const std::vector<float>& b, double rtol = 1e-5,
                   double atol = 1e-6) {
  REQUIRE(a.size() == b.size());
  double diff = 0, scale = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    diff = std::max(diff, std::abs(double(a[i]) - double(b[i])));
    scale = std::max(scale, std::abs(double(b[i])));
  }
  INFO("max |a - b| = " << diff << ", max |b| = " << scale);
  REQUIRE(diff <= rtol * scale + atol);
}

std::vector<float> random_vector(int64_t n, Generator& gen) {
  return randn({n}, DType::Float32, &gen).to_vector<float>();
}

// A sweep over kernel sizes 1/3/4/8, strides 1/2/3/4, paddings, dilation, output_padding, groups (incl.
// depthwise and channel multipliers), odd sizes and batches > 1.
const std::vector<Case> kCases = {
    // n cin cout g   h  w  kh kw sh sw ph pw dh dw oph opw
    {1, 3, 4, 1, 5, 6, 3, 3, 1, 1, 0, 0, 1, 1, 0, 0},
    {2, 4, 6, 2, 5, 7, 3, 3, 2, 2, 1, 1, 1, 1, 1, 1},
    {1, 5, 5, 5, 7, 9, 4, 4, 2, 2, 1, 1, 1, 1, 0, 0},
    {2, 6, 6, 6, 5, 8, 8, 8, 4, 4, 2, 2, 1, 1, 0, 0},
    {1, 4, 8, 4, 6, 5, 4, 4, 2, 2, 1, 1, 1, 1, 1, 0},
    {1, 8, 4, 4, 5, 5, 3, 3, 1, 1, 1, 1, 1, 1, 0, 0},
    {3, 2, 3, 1, 4, 3, 1, 1, 1, 1, 0, 0, 1, 1, 0, 0},
    {1, 2, 2, 1, 4, 5, 1, 1, 3, 2, 0, 0, 1, 1, 2, 1},
    {1, 3, 3, 3, 6, 7, 3, 3, 2, 3, 2, 1, 2, 2, 1, 0},
    {2, 3, 6, 3, 5, 4, 4, 3, 4, 2, 3, 0, 1, 2, 3, 1},
    {1, 6, 9, 3, 4, 6, 3, 5, 2, 1, 1, 2, 1, 1, 0, 0},
    {1, 16, 16, 1, 4, 4, 3, 3, 2, 2, 1, 1, 1, 1, 1, 1},
    {1, 10, 12, 2, 3, 5, 4, 4, 2, 2, 1, 1, 1, 1, 0, 0},
    {2, 4, 4, 4, 9, 11, 8, 8, 4, 4, 2, 2, 1, 1, 1, 3},
    {1, 2, 4, 2, 3, 3, 2, 2, 5, 5, 0, 0, 1, 1, 4, 0},
    {1, 3, 3, 3, 5, 5, 3, 3, 1, 1, 3, 3, 3, 3, 1, 2},
    {1, 1, 1, 1, 1, 1, 4, 4, 2, 2, 1, 1, 1, 1, 0, 0},
    {1, 4, 2, 1, 6, 6, 3, 3, 2, 2, 0, 0, 1, 1, 0, 1},
    // Large enough to be split across threads.
    {2, 8, 8, 8, 19, 24, 4, 4, 2, 2, 1, 1, 1, 1, 0, 0},
    {1, 32, 32, 1, 16, 15, 3, 3, 2, 2, 1, 1, 1, 1, 1, 1},
};

}  // namespace

TEST_CASE("conv_transpose2d: direct and gemm kernels match the reference", "[conv_transpose2d]") {
  Generator gen(42);
  for (const Case& c : kCases) {
    const ConvGeometry p = geometry_of(c);
    const int64_t ho = p.out_h, wo = p.out_w;
    CAPTURE(c.n, c.c_in, c.c_out, c.groups, c.h, c.w, c.kh, c.kw, c.sh, c.sw, c.ph, c.pw, c.dh, c.dw, c.oph,
            c.opw);
    REQUIRE(ho > 0);
    REQUIRE(wo > 0);
    const int64_t n_in = c.n * c.c_in * c.h * c.w, n_out = c.n * c.c_out * ho * wo;
    const int64_t n_w = c.c_in * (c.c_out / c.groups) * c.kh * c.kw;
    auto x = random_vector(n_in, gen), wt = random_vector(n_w, gen), b = random_vector(c.c_out, gen);
    auto gy = random_vector(n_out, gen);
    std::vector<float> y_ref(static_cast<size_t>(n_out)), gx_ref(static_cast<size_t>(n_in)),
        gw_ref(static_cast<size_t>(n_w)), gb_ref(static_cast<size_t>(c.c_out));
    kernels::conv_transpose2d_forward_ref(p, x.data(), wt.data(), b.data(), y_ref.data());
    kernels::conv_transpose2d_backward_input_ref(p, gy.data(), wt.data(), gx_ref.data());
    kernels::conv_transpose2d_backward_weight_ref(p, x.data(), gy.data(), gw_ref.data(), gb_ref.data());
    for (ConvTransposeAlgo algo :
         {ConvTransposeAlgo::Direct, ConvTransposeAlgo::Gemm, ConvTransposeAlgo::Auto}) {
      CAPTURE(int(algo));
      std::vector<float> y(size_t(n_out), NAN), gx(size_t(n_in), NAN), gw(size_t(n_w), NAN),
          gb(size_t(c.c_out), NAN);
      kernels::conv_transpose2d_forward(p, x.data(), wt.data(), b.data(), y.data(), algo);
      require_close(y, y_ref);
      kernels::conv_transpose2d_forward(p, x.data(), wt.data(), static_cast<const float*>(nullptr), y.data(),
                                        algo);
      for (int64_t i = 0; i < n_out; ++i) y[size_t(i)] += b[size_t((i / (ho * wo)) % c.c_out)];
      require_close(y, y_ref);
      kernels::conv_transpose2d_backward_input(p, gy.data(), wt.data(), gx.data(), algo);
      require_close(gx, gx_ref);
      kernels::conv_transpose2d_backward_weight(p, x.data(), gy.data(), gw.data(), gb.data(), algo);
      require_close(gw, gw_ref);
      require_close(gb, gb_ref);
    }
  }
}

TEST_CASE("conv_transpose2d: float64 kernels match the reference", "[conv_transpose2d]") {
  Generator gen(5);
  for (const Case& c : {kCases[1], kCases[3], kCases[10]}) {
    const ConvGeometry p = geometry_of(c);
    Tensor x = randn({c.n, c.c_in, c.h, c.w}, DType::Float64, &gen);
    Tensor w = randn({c.c_in, c.c_out / c.groups, c.kh, c.kw}, DType::Float64, &gen);
    Tensor gy = randn({c.n, c.c_out, p.out_h, p.out_w}, DType::Float64, &gen);
    for (ConvTransposeAlgo algo : {ConvTransposeAlgo::Direct, ConvTransposeAlgo::Gemm}) {
      Tensor y = empty(gy.sizes(), DType::Float64), y_ref = empty(gy.sizes(), DType::Float64);
      Tensor gx = empty_like(x), gx_ref = empty_like(x), gw = empty_like(w), gw_ref = empty_like(w);
      kernels::conv_transpose2d_forward<double>(p, x.data<double>(), w.data<double>(), nullptr,
                                                y.data<double>(), algo);
      kernels::conv_transpose2d_forward_ref<double>(p, x.data<double>(), w.data<double>(), nullptr,
                                                    y_ref.data<double>());
      kernels::conv_transpose2d_backward_input(p, gy.data<double>(), w.data<double>(), gx.data<double>(),
                                               algo);
      kernels::conv_transpose2d_backward_input_ref(p, gy.data<double>(), w.data<double>(),
                                                   gx_ref.data<double>());
      kernels::conv_transpose2d_backward_weight<double>(p, x.data<double>(), gy.data<double>(),
                                                        gw.data<double>(), nullptr, algo);
      kernels::conv_transpose2d_backward_weight_ref<double>(p, x.data<double>(), gy.data<double>(),
                                                            gw_ref.data<double>(), nullptr);
      REQUIRE(max(abs(y - y_ref)).item() <= 1e-12 * max(abs(y_ref)).item());
      REQUIRE(max(abs(gx - gx_ref)).item() <= 1e-12 * max(abs(gx_ref)).item());
      REQUIRE(max(abs(gw - gw_ref)).item() <= 1e-12 * max(abs(gw_ref)).item());
    }
  }
}

TEST_CASE("conv_transpose2d: the op takes strided views and matches the kernels", "[conv_transpose2d]") {
  Generator gen(9);
  const Case c = kCases[1];
  Tensor base = randn({c.n, c.c_in, c.h, 2 * c.w}, DType::Float32, &gen);
  Tensor x = base.slice(3, 0, 2 * c.w, 2);  // non-contiguous
  Tensor w = randn({c.c_out / c.groups, c.c_in, c.kh, c.kw}, DType::Float32, &gen).transpose(0, 1);
  Tensor b = randn({c.c_out}, DType::Float32, &gen);
  Tensor y = conv_transpose2d(x, w, b, options_of(c));
  const ConvGeometry p = geometry_of(c);
  REQUIRE(y.sizes() == Shape{c.n, c.c_out, p.out_h, p.out_w});
  Tensor xc = x.contiguous(), wc = w.contiguous();
  std::vector<float> y_ref(static_cast<size_t>(y.numel()));
  kernels::conv_transpose2d_forward_ref(p, xc.data<float>(), wc.data<float>(), b.data<float>(), y_ref.data());
  require_close(y.to_vector<float>(), y_ref);
}

TEST_CASE("conv_transpose2d: matches PyTorch's F.conv_transpose2d", "[conv_transpose2d]") {
  // tools/fixtures/conv_transpose2d.py; params = [stride_h, stride_w, pad_h, pad_w, out_pad_h, out_pad_w,
  // dil_h, dil_w, groups, has_bias]. Float64 throughout.
  const Fixture f = load_fixture("conv_transpose2d");
  int cases = 0;
  for (const auto& [key, value] : f) {
    if (key.size() < 7 || key.substr(key.size() - 7) != ".params") continue;
    const std::string c = key.substr(0, key.size() - 6);
    CAPTURE(c);
    const std::vector<int64_t> q = value.to_vector<int64_t>();
    REQUIRE(q.size() == 10);
    ConvTranspose2dOptions o;
    o.stride = {q[0], q[1]};
    o.padding = {q[2], q[3]};
    o.output_padding = {q[4], q[5]};
    o.dilation = {q[6], q[7]};
    o.groups = q[8];
    Tensor x = fixture_tensor(f, c + "input").clone().set_requires_grad();
    Tensor w = fixture_tensor(f, c + "weight").clone().set_requires_grad();
    Tensor b = q[9] ? fixture_tensor(f, c + "bias").clone().set_requires_grad() : Tensor();
    Tensor y = conv_transpose2d(x, w, b, o);
    depthmot::testing::require_close(y, fixture_tensor(f, c + "out"), 1e-10, 1e-12);
    y.backward(fixture_tensor(f, c + "grad_out"));
    depthmot::testing::require_close(x.grad(), fixture_tensor(f, c + "grad_input"), 1e-10, 1e-12);
    depthmot::testing::require_close(w.grad(), fixture_tensor(f, c + "grad_weight"), 1e-10, 1e-12);
    if (q[9]) depthmot::testing::require_close(b.grad(), fixture_tensor(f, c + "grad_bias"), 1e-10, 1e-12);
    ++cases;
  }
  REQUIRE(cases == 5);
}

TEST_CASE("conv_transpose2d: DLA up-sampling shapes", "[conv_transpose2d]") {
  // Depthwise k4 s2 p1 and k8 s4 p2 both up-sample to 4x and 2x the size, exactly.
  Tensor x1 = zeros({1, 3, 5, 7}), w1 = zeros({3, 1, 4, 4});
  ConvTranspose2dOptions o1;
  o1.stride = {2, 2};
  o1.padding = {1, 1};
  o1.groups = 3;
  REQUIRE(conv_transpose2d(x1, w1, Tensor(), o1).sizes() == Shape{1, 3, 10, 14});
  Tensor w2 = zeros({3, 1, 8, 8});
  ConvTranspose2dOptions o2 = o1;
  o2.stride = {4, 4};
  o2.padding = {2, 2};
  REQUIRE(conv_transpose2d(x1, w2, Tensor(), o2).sizes() == Shape{1, 3, 20, 28});
}

TEST_CASE("gradcheck: conv_transpose2d", "[gradcheck][conv_transpose2d]") {
  auto run = [](const Case& c, Tensor x, Tensor w, Tensor b) {
    auto f = [&](const std::vector<Tensor>& in) {
      return conv_transpose2d(in[0], in[1], in.size() > 2 ? in[2] : Tensor(), options_of(c));
    };
    if (b.defined()) {
      REQUIRE_GRADCHECK(f, {x, w, b});
    } else {
      REQUIRE_GRADCHECK(f, {x, w});
    }
  };
  // Depthwise k4 s2 p1 (DLA's up_*), contiguous, with bias.
  Case a{1, 2, 2, 2, 3, 4, 4, 4, 2, 2, 1, 1, 1, 1, 0, 0};
  run(a, rand_leaf({1, 2, 3, 4}, -1, 1, 1), rand_leaf({2, 1, 4, 4}, -1, 1, 2), rand_leaf({2}, -1, 1, 3));
  // Groups 2 with channel multiplier, stride 2, output_padding, dilation; non-contiguous input and weight.
  Case g{2, 4, 6, 2, 3, 3, 3, 2, 2, 2, 1, 0, 1, 2, 1, 1};
  run(g, sliced_leaf({2, 4, 3, 3}, -1, 1, 4), transposed_leaf({4, 3, 3, 2}, -1, 1, 5),
      rand_leaf({6}, -1, 1, 6));
  // Dense (gemm path), k8 s4 p2, no bias.
  Case d{1, 3, 6, 1, 2, 3, 8, 8, 4, 4, 2, 2, 1, 1, 0, 0};
  run(d, rand_leaf({1, 3, 2, 3}, -1, 1, 7), sliced_leaf({3, 6, 8, 8}, -1, 1, 8), Tensor());
}

TEST_CASE("conv_transpose2d: errors name the shapes", "[conv_transpose2d][errors]") {
  Tensor x = zeros({1, 4, 5, 5}), w = zeros({4, 2, 3, 3});
  ConvTranspose2dOptions o;
  REQUIRE_THROWS_WITH(conv_transpose2d(zeros({4, 5, 5}), w),
                      "[conv_transpose2d] expected a 4-D input [N, C_in, H, W], got [4, 5, 5]");
  REQUIRE_THROWS_WITH(
      conv_transpose2d(x, zeros({4, 2, 3})),
      "[conv_transpose2d] expected a 4-D weight [C_in, C_out / groups, kH, kW], got [4, 2, 3]");
  REQUIRE_THROWS_WITH(
      conv_transpose2d(zeros({1, 3, 5, 5}), w),
      "[conv_transpose2d] expected input with 4 channels for weight [4, 2, 3, 3], got [1, 3, 5, 5]");
  o.groups = 3;
  REQUIRE_THROWS_WITH(
      conv_transpose2d(x, w, Tensor(), o),
      "[conv_transpose2d] expected groups dividing the 4 input channels, got groups = 3 for weight "
      "[4, 2, 3, 3]");
  o.groups = 2;
  REQUIRE_THROWS_WITH(
      conv_transpose2d(x, w, zeros({2}), o),
      "[conv_transpose2d] expected bias of shape [4] for weight [4, 2, 3, 3] and groups = 2, got [2]");
  o = {};
  o.stride = {2, 2};
  o.output_padding = {2, 0};
  REQUIRE_THROWS_WITH(conv_transpose2d(x, w, Tensor(), o),
                      "[conv_transpose2d] expected output_padding smaller than stride or dilation, got "
                      "output_padding [2, 0] with stride [2, 2] and dilation [1, 1]");
  o = {};
  o.padding = {3, 3};
  REQUIRE_THROWS_WITH(
      conv_transpose2d(zeros({1, 4, 1, 1}), w, Tensor(), o),
      "[conv_transpose2d] expected an output of at least 1x1, got -3x-3 from input [1, 4, 1, 1] with weight "
      "[4, 2, 3, 3], stride [1, 1], padding [3, 3], output_padding [0, 0] and dilation [1, 1]");
  REQUIRE_THROWS_WITH(conv_transpose2d(x, zeros({4, 2, 3, 3}, DType::Float64)),
                      "[conv_transpose2d] expected a weight of the input's dtype float32, got float64");
}
