// Fused paths against their unfused twins: conv2d_relu, batch_norm2d_act, add_relu (float64 gradchecks and
// float32 equality with the chains of single ops), and nn's conv -> BN -> ReLU fusion with its fold cache.
#include <catch2/catch.hpp>

#include "core/core.h"
#include "core/kernels/conv2d.h"
#include "nn/fused.h"
#include "nn/layers.h"
#include "nn/seeded.h"
#include "tests/gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;
namespace nn = depthmot::nn;

namespace {

double max_abs_diff(const Tensor& a, const Tensor& b) {
  return max(abs(a.to(DType::Float64) - b.to(DType::Float64))).item();
}
double max_abs(const Tensor& a) {
  return max(abs(a.to(DType::Float64))).item();
}

Conv2dOptions pad1() {
  Conv2dOptions o;
  o.padding = {1, 1};
  return o;
}

}  // namespace

TEST_CASE("gradcheck: conv2d_relu", "[gradcheck]") {
  auto f = [](const std::vector<Tensor>& in) { return conv2d_relu(in[0], in[1], in[2], pad1()); };
  REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 5, 4}, -1, 1, 1), rand_leaf({4, 3, 3, 3}, -1, 1, 2),
                        rand_leaf({4}, -0.5, 0.5, 3)});
}

TEST_CASE("gradcheck: batch_norm2d_act", "[gradcheck]") {
  Tensor rm = rand_leaf({3}, -0.5, 0.5, 21).detach(), rv = rand_leaf({3}, 0.5, 1.5, 22).detach();
  for (bool training : {true, false})
    for (bool residual : {true, false})
      for (bool relu : {true, false}) {
        INFO("training " << training << " residual " << residual << " relu " << relu);
        auto f = [&](const std::vector<Tensor>& in) {
          return batch_norm2d_act(in[0], in[1], in[2], rm, rv, training, 0.1, 1e-5,
                                  residual ? in[3] : Tensor(), relu);
        };
        REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 3, 4}, -2, 2, 1), rand_leaf({3}, 0.5, 1.5, 3),
                              rand_leaf({3}, -1, 1, 4), rand_leaf({2, 3, 3, 4}, -1, 1, 5)});
      }
}

TEST_CASE("gradcheck: add_relu", "[gradcheck]") {
  auto f = [](const std::vector<Tensor>& in) { return add_relu(in[0], in[1]); };
  REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 4}, -1, 1, 1), rand_leaf({2, 3, 4}, -1, 1, 2)});
  REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 4}, -1, 1, 3), rand_leaf({3, 1}, -1, 1, 4)});  // broadcast
}

TEST_CASE("fused: conv2d_relu equals relu(conv2d) bit for bit, forward and backward, on every kernel path",
          "[fused]") {
  // Direct channel-vector (32 outputs), generic (5 outputs, stride 2), Winograd (3x3 s1 with enough pixels).
  struct Case {
    int64_t ci, co, h, w, stride;
  };
  for (const Case c : {Case{8, 32, 9, 11, 1}, Case{3, 5, 7, 6, 2}, Case{16, 16, 40, 44, 1}}) {
    INFO("ci " << c.ci << " co " << c.co << " " << c.h << "x" << c.w << " stride " << c.stride);
    Generator gen(5);
    Conv2dOptions o = pad1();
    o.stride = {c.stride, c.stride};
    const Tensor x0 = randn({2, c.ci, c.h, c.w}, DType::Float32, &gen);
    const Tensor w0 = randn({c.co, c.ci, 3, 3}, DType::Float32, &gen) * 0.2;
    const Tensor b0 = randn({c.co}, DType::Float32, &gen);
    Tensor x1 = x0.clone().set_requires_grad(), w1 = w0.clone().set_requires_grad(),
           b1 = b0.clone().set_requires_grad();
    Tensor x2 = x0.clone().set_requires_grad(), w2 = w0.clone().set_requires_grad(),
           b2 = b0.clone().set_requires_grad();
    const Tensor fused = conv2d_relu(x1, w1, b1, o);
    const Tensor chain = relu(conv2d(x2, w2, b2, o));
    CHECK(max_abs_diff(fused, chain) == 0.0);
    const Tensor g = randn(fused.sizes(), DType::Float32, &gen);
    sum(mul(fused, g)).backward();
    sum(mul(chain, g)).backward();
    CHECK(max_abs_diff(x1.grad(), x2.grad()) == 0.0);
    CHECK(max_abs_diff(w1.grad(), w2.grad()) == 0.0);
    CHECK(max_abs_diff(b1.grad(), b2.grad()) == 0.0);
  }
}

TEST_CASE("fused: batch_norm2d_act equals batch_norm2d, + residual, relu in float32", "[fused]") {
  Generator gen(9);
  for (bool training : {true, false})
    for (bool residual : {true, false}) {
      INFO("training " << training << " residual " << residual);
      const Tensor x0 = randn({2, 5, 6, 7}, DType::Float32, &gen),
                   r0 = randn({2, 5, 6, 7}, DType::Float32, &gen);
      const Tensor w0 = rand({5}, DType::Float32, &gen) + 0.5, bb0 = randn({5}, DType::Float32, &gen);
      Tensor rm1 = zeros({5}), rv1 = ones({5}), rm2 = zeros({5}), rv2 = ones({5});
      Tensor x1 = x0.clone().set_requires_grad(), w1 = w0.clone().set_requires_grad(),
             b1 = bb0.clone().set_requires_grad(), res1 = r0.clone().set_requires_grad();
      Tensor x2 = x0.clone().set_requires_grad(), w2 = w0.clone().set_requires_grad(),
             b2 = bb0.clone().set_requires_grad(), res2 = r0.clone().set_requires_grad();
      const Tensor fused =
          batch_norm2d_act(x1, w1, b1, rm1, rv1, training, 0.1, 1e-5, residual ? res1 : Tensor(), true);
      Tensor chain = batch_norm2d(x2, w2, b2, rm2, rv2, training);
      if (residual) chain = chain + res2;
      chain = relu(chain);
      CHECK(max_abs_diff(fused, chain) <= 1e-6 * max_abs(chain));
      CHECK(max_abs_diff(rm1, rm2) == 0.0);
      CHECK(max_abs_diff(rv1, rv2) == 0.0);
      const Tensor g = randn(fused.sizes(), DType::Float32, &gen);
      sum(mul(fused, g)).backward();
      sum(mul(chain, g)).backward();
      for (auto [a, b] : {std::pair{x1, x2}, {w1, w2}, {b1, b2}})
        CHECK(max_abs_diff(a.grad(), b.grad()) <= 1e-5 * (max_abs(b.grad()) + 1e-6));
      if (residual) CHECK(max_abs_diff(res1.grad(), res2.grad()) == 0.0);
    }
}

TEST_CASE("fused: Sequential conv -> BN -> ReLU folds in eval mode, refolds when a statistic changes",
          "[fused]") {
  Generator gen(4);
  auto seq = std::make_shared<nn::Sequential>();
  auto conv = seq->push_back(std::make_shared<nn::Conv2d>(6, 8, 3, nn::conv_options(1, 1), false, &gen));
  auto bn = seq->push_back(std::make_shared<nn::BatchNorm2d>(8));
  seq->push_back(std::make_shared<nn::ReLU>());
  nn::fill_seeded(*seq, 3);  // non-trivial BN weight, bias and running statistics
  const Tensor x = randn({1, 6, 12, 10}, DType::Float32, &gen);
  auto chain = [&] {
    return relu(batch_norm2d(conv2d(x, conv->weight, Tensor(), conv->options), bn->weight, bn->bias,
                             bn->running_mean, bn->running_var, false));
  };
  seq->eval();
  NoGradGuard no_grad;
  const Tensor y1 = seq->forward(x);
  REQUIRE(nn::folds(*bn));
  REQUIRE(conv->fold_cache.weight.defined());
  CHECK(max_abs_diff(y1, chain()) <= 1e-5 * max_abs(y1));
  const uint64_t folded_storage = conv->fold_cache.weight.storage()->id();
  seq->forward(x);
  CHECK(conv->fold_cache.weight.storage()->id() == folded_storage);  // reused
  bn->running_mean.add_(full({8}, 0.25));
  const Tensor y2 = seq->forward(x);
  CHECK(conv->fold_cache.weight.storage()->id() != folded_storage);  // refolded
  CHECK(max_abs_diff(y2, chain()) <= 1e-5 * max_abs(y2));
  CHECK(max_abs_diff(y1, y2) > 0.0);
}

TEST_CASE("fused: conv_bn_act with a residual, and the DCN chain, match the unfused layers in eval mode",
          "[fused]") {
  Generator gen(8);
  nn::Conv2d conv(8, 8, 3, nn::conv_options(1, 1), false, &gen);
  nn::BatchNorm2d bn(8);
  nn::DCN dcn(8, 8, 3, 1, 1, 1, 1, &gen);
  nn::fill_seeded(conv, 1);
  nn::fill_seeded(bn, 2);
  nn::fill_seeded(dcn, 3);
  bn.eval();
  const Tensor x = randn({1, 8, 9, 13}, DType::Float32, &gen), r = randn({1, 8, 9, 13}, DType::Float32, &gen);
  NoGradGuard no_grad;
  const Tensor fused = nn::conv_bn_act(conv, bn, x, r, true);
  const Tensor chain = relu(bn.forward(conv.forward(x)) + r);
  CHECK(max_abs_diff(fused, chain) <= 1e-5 * max_abs(chain));
  const Tensor dfused = nn::dcn_bn_relu(dcn, bn, x);
  const Tensor dchain = relu(bn.forward(dcn.forward(x)));
  CHECK(max_abs_diff(dfused, dchain) <= 1e-5 * max_abs(dchain));
}
