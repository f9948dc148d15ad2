#include <omp.h>

#include <catch2/catch.hpp>
#include <cmath>

#include "core/core.h"
#include "core/kernels/batch_norm.h"
#include "fixtures.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::fixture_tensor;
using depthmot::testing::load_fixture;
using depthmot::testing::rand_leaf;
using depthmot::testing::require_close;
using depthmot::testing::require_rel_close;
using depthmot::testing::sliced_leaf;
using depthmot::testing::transposed_leaf;

namespace {

Tensor randn_f32(const Shape& sizes, Generator& gen, double mean = 0.0, double std = 1.0) {
  Tensor t = randn(sizes, DType::Float32, &gen);
  t.mul_(std);
  t.add_(scalar_tensor(mean, DType::Float32));
  return t;
}

// The kernels (fast or reference) on contiguous tensors; returns {y, grad_x, grad_weight, grad_bias}.
struct BnRun {
  Tensor mean, var, y, gx, gw, gb;
};
template <bool Ref>
BnRun run_bn(const Tensor& x, const Tensor& w, const Tensor& b, const Tensor& g, bool training) {
  kernels::BatchNormParams p{x.size(0), x.size(1), x.size(2) * x.size(3)};
  BnRun r;
  r.mean = zeros({p.c}, DType::Float64);
  r.var = zeros({p.c}, DType::Float64);
  Tensor invstd = empty({p.c}, DType::Float64);
  double *m = r.mean.data<double>(), *v = r.var.data<double>(), *is = invstd.data<double>();
  if (training) {
    (Ref ? kernels::batch_norm_stats_ref<float> : kernels::batch_norm_stats<float>)(p, x.data<float>(), m, v);
  } else {
    for (int64_t c = 0; c < p.c; ++c) {
      m[c] = 0.1 * double(c);
      v[c] = 0.5 + 0.25 * double(c);
    }
  }
  for (int64_t c = 0; c < p.c; ++c) is[c] = 1.0 / std::sqrt(v[c] + 1e-5);
  const float* wp = w.defined() ? w.data<float>() : nullptr;
  r.y = empty(x.sizes());
  const float* bp = b.defined() ? b.data<float>() : nullptr;
  if (Ref)
    kernels::batch_norm_forward_ref<float>(p, x.data<float>(), m, is, wp, bp, r.y.data<float>());
  else
    kernels::batch_norm_forward<float>(p, x.data<float>(), m, is, wp, bp, r.y.data<float>());
  r.gx = empty(x.sizes());
  r.gw = empty({p.c});
  r.gb = empty({p.c});
  if (Ref)
    kernels::batch_norm_backward_ref<float>(p, training, g.data<float>(), x.data<float>(), m, is, wp,
                                            r.gx.data<float>(), r.gw.data<float>(), r.gb.data<float>());
  else
    kernels::batch_norm_backward<float>(p, training, g.data<float>(), x.data<float>(), m, is, wp,
                                        r.gx.data<float>(), r.gw.data<float>(), r.gb.data<float>());
  return r;
}

}  // namespace

TEST_CASE("batch_norm2d: matches PyTorch in forward and backward and the running-stat update",
          "[batch_norm2d]") {
  // Case layout: params = [training, affine, track_running_stats], hyper = [momentum, eps].
  auto fx = load_fixture("batch_norm2d");
  for (int k = 0; k < 6; ++k) {
    std::string key(1, 'c');
    key.append(std::to_string(k));
    INFO(key);
    auto params = fixture_tensor(fx, key + ".params").to_vector<int64_t>();
    auto hyper = fixture_tensor(fx, key + ".hyper").to_vector<double>();
    const bool training = params[0] != 0, affine = params[1] != 0, track = params[2] != 0;
    Tensor x = fixture_tensor(fx, key + ".input").clone().set_requires_grad();
    Tensor w, b, rm, rv;
    if (affine) {
      w = fixture_tensor(fx, key + ".weight").clone().set_requires_grad();
      b = fixture_tensor(fx, key + ".bias").clone().set_requires_grad();
    }
    if (track) {
      rm = fixture_tensor(fx, key + ".running_mean").clone();
      rv = fixture_tensor(fx, key + ".running_var").clone();
    }
    Tensor y = batch_norm2d(x, w, b, rm, rv, training, hyper[0], hyper[1]);
    require_close(y, fixture_tensor(fx, key + ".out"), 1e-10, 1e-12);
    if (track) {
      require_close(rm, fixture_tensor(fx, key + ".running_mean_out"), 1e-12, 1e-14);
      require_close(rv, fixture_tensor(fx, key + ".running_var_out"), 1e-12, 1e-14);
    }
    y.backward(fixture_tensor(fx, key + ".grad_out"));
    require_close(x.grad(), fixture_tensor(fx, key + ".grad_input"), 1e-9, 1e-11);
    if (affine) {
      require_close(w.grad(), fixture_tensor(fx, key + ".grad_weight"), 1e-10, 1e-12);
      require_close(b.grad(), fixture_tensor(fx, key + ".grad_bias"), 1e-10, 1e-12);
    }
  }
}

TEST_CASE("batch_norm2d: fast kernels match the reference", "[batch_norm2d]") {
  Generator gen(3);
  const std::vector<Shape> shapes = {{2, 3, 5, 7},  {1, 1, 1, 2},  {3, 4, 1, 1},  {1, 5, 17, 3},
                                     {4, 2, 9, 11}, {2, 16, 8, 8}, {1, 3, 64, 65}};
  for (const Shape& s : shapes)
    for (double offset : {0.0, 100.0}) {  // a large mean stresses the variance computation
      for (int variant = 0; variant < 4; ++variant) {
        const bool training = variant < 2, affine = variant % 2 == 0;
        INFO("shape " << shape_str(s) << " offset " << offset << " training " << training << " affine "
                      << affine);
        Tensor x = randn_f32(s, gen, offset, 2.0);
        Tensor g = randn_f32(s, gen);
        Tensor w = affine ? randn_f32({s[1]}, gen, 1.0, 0.3) : Tensor();
        Tensor b = affine ? randn_f32({s[1]}, gen) : Tensor();
        BnRun fast = run_bn<false>(x, w, b, g, training), ref = run_bn<true>(x, w, b, g, training);
        require_rel_close(fast.mean, ref.mean, 1e-12, 0);
        require_rel_close(fast.var, ref.var, 1e-9, 0);
        require_rel_close(fast.y, ref.y);
        require_rel_close(fast.gx, ref.gx);
        require_rel_close(fast.gw, ref.gw);
        require_rel_close(fast.gb, ref.gb);
      }
    }
}

TEST_CASE("batch_norm2d: training uses batch statistics and updates running ones in place",
          "[batch_norm2d]") {
  Generator gen(5);
  Tensor x = randn({4, 3, 5, 6}, DType::Float64, &gen);
  Tensor rm = zeros({3}, DType::Float64), rv = ones({3}, DType::Float64);
  Tensor y = batch_norm2d(x, Tensor(), Tensor(), rm, rv, true, 0.2);
  Tensor mean = sum(x, {0, 2, 3}) / 120.0;
  Tensor centred = x - mean.view({1, 3, 1, 1});
  Tensor var = sum(centred * centred, {0, 2, 3}) / 120.0;
  require_close(y, centred / sqrt(var + 1e-5).view({1, 3, 1, 1}), 1e-12, 1e-12);
  require_close(rm, mean * 0.2, 1e-12, 1e-14);
  require_close(rv, 0.8 + var * (120.0 / 119.0) * 0.2, 1e-12, 1e-14);
  // Per-channel outputs have zero mean and unit (biased) variance.
  require_close(sum(y, {0, 2, 3}), zeros({3}, DType::Float64), 0, 1e-10);
  // Eval with those running statistics is an affine map; non-contiguous inputs and running stats work.
  Tensor xt = x.transpose(2, 3);
  Tensor rm2 = zeros({6}, DType::Float64).slice(0, 0, 6, 2),
         rv2 = ones({6}, DType::Float64).slice(0, 1, 6, 2);
  rm2.copy_(rm);
  rv2.copy_(rv);
  Tensor e = batch_norm2d(xt, Tensor(), Tensor(), rm2, rv2, false);
  require_close(e, (xt - rm.view({1, 3, 1, 1})) / sqrt(rv + 1e-5).view({1, 3, 1, 1}), 1e-12, 1e-12);
  require_close(rm2, rm, 0, 0);
  // Float32 follows the same path.
  Tensor xf = x.to(DType::Float32);
  Tensor yf = batch_norm2d(xf, Tensor(), Tensor(), Tensor(), Tensor(), true);
  require_close(yf, y, 1e-5, 1e-5);
}

TEST_CASE("batch_norm2d: results do not depend on the thread count", "[batch_norm2d]") {
  // 48 planes of 33 x 31: more planes than the kernels' grain (2^15 / plane elements = 32), so they split
  // across threads.
  Generator gen(9);
  Tensor x = randn_f32({6, 8, 33, 31}, gen, 3.0), g = randn_f32({6, 8, 33, 31}, gen);
  Tensor w = randn_f32({8}, gen), b = randn_f32({8}, gen);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  BnRun one = run_bn<false>(x, w, b, g, true);
  omp_set_num_threads(std::max(2, threads));
  BnRun many = run_bn<false>(x, w, b, g, true);
  omp_set_num_threads(threads);
  REQUIRE(one.y.to_vector<float>() == many.y.to_vector<float>());
  REQUIRE(one.gx.to_vector<float>() == many.gx.to_vector<float>());
  REQUIRE(one.gw.to_vector<float>() == many.gw.to_vector<float>());
}

TEST_CASE("gradcheck: batch_norm2d", "[gradcheck]") {
  for (bool training : {true, false})
    for (bool affine : {true, false}) {
      INFO("training " << training << " affine " << affine);
      Tensor rm = rand_leaf({3}, -0.5, 0.5, 21).detach(), rv = rand_leaf({3}, 0.5, 1.5, 22).detach();
      auto f = [&](const std::vector<Tensor>& in) {
        return batch_norm2d(in[0], affine ? in[1] : Tensor(), affine ? in[2] : Tensor(), rm, rv, training);
      };
      Tensor w = rand_leaf({3}, 0.5, 1.5, 3), b = rand_leaf({3}, -1, 1, 4);
      REQUIRE_GRADCHECK(f, {rand_leaf({2, 3, 3, 4}, -2, 2, 1), w, b});
      REQUIRE_GRADCHECK(
          f, {transposed_leaf({3, 2, 2, 3}, -2, 2, 5).transpose(0, 1).detach().set_requires_grad(), w, b});
      REQUIRE_GRADCHECK(f, {sliced_leaf({3, 3, 2, 2}, -2, 2), sliced_leaf({3}, 0.5, 1.5), b});
      REQUIRE_GRADCHECK(f, {transposed_leaf({2, 3, 1, 2}, -1, 1, 8), w, b});
    }
  // Without running statistics (track_running_stats = false).
  auto f = [](const std::vector<Tensor>& in) {
    return batch_norm2d(in[0], in[1], in[2], Tensor(), Tensor(), true);
  };
  REQUIRE_GRADCHECK(f, {rand_leaf({1, 2, 1, 3}, -1, 1, 9), rand_leaf({2}, 0.5, 1.5, 10), rand_leaf({2})});
}

TEST_CASE("fold_batch_norm: equals a convolution followed by eval batch_norm2d", "[batch_norm2d]") {
  Generator gen(13);
  const int64_t ci = 4, co = 6;
  Tensor x = randn({2, ci, 7, 6}, DType::Float64, &gen);
  Tensor bw = rand({co}, DType::Float64, &gen) + 0.5, bb = randn({co}, DType::Float64, &gen);
  Tensor rm = randn({co}, DType::Float64, &gen), rv = rand({co}, DType::Float64, &gen) + 0.2;
  // 3x3, stride 2, padding 1, two groups; then a 1x1 without a bias and without BN affine parameters.
  struct Variant {
    Shape weight;
    Conv2dOptions options;
    bool conv_bias, bn_affine;
  };
  const std::vector<Variant> variants = {{{co, ci / 2, 3, 3}, {{2, 2}, {1, 1}, {1, 1}, 2}, true, true},
                                         {{co, ci, 1, 1}, {}, false, true},
                                         {{co, ci, 3, 3}, {{1, 1}, {1, 1}, {1, 1}, 1}, true, false}};
  for (size_t v = 0; v < variants.size(); ++v) {
    INFO("variant " << v);
    const Variant& var = variants[v];
    Tensor cw = randn(var.weight, DType::Float64, &gen);
    Tensor cb = var.conv_bias ? randn({co}, DType::Float64, &gen) : Tensor();
    Tensor bn_w = var.bn_affine ? bw : Tensor(), bn_b = var.bn_affine ? bb : Tensor();
    Tensor expected = batch_norm2d(conv2d(x, cw, cb, var.options), bn_w, bn_b, rm, rv, false, 0.1, 1e-3);
    FoldedConv f = fold_batch_norm(cw, cb, bn_w, bn_b, rm, rv, 1e-3);
    REQUIRE(f.weight.sizes() == cw.sizes());
    REQUIRE(f.bias.sizes() == Shape{co});
    require_close(conv2d(x, f.weight, f.bias, var.options), expected, 1e-12, 1e-12);
  }
}

TEST_CASE("batch_norm2d: errors name the shapes", "[batch_norm2d][errors]") {
  Tensor x = zeros({2, 3, 4, 4});
  Tensor c3 = ones({3}), c4 = ones({4});
  REQUIRE_THROWS_WITH(batch_norm2d(zeros({2, 3, 4}), c3, c3, c3, c3, false),
                      "[batch_norm2d] expected a 4-D input [N, C, H, W], got [2, 3, 4]");
  REQUIRE_THROWS_WITH(batch_norm2d(x, c4, c3, c3, c3, false),
                      "[batch_norm2d] expected weight of shape [3] for input [2, 3, 4, 4], got [4]");
  REQUIRE_THROWS_WITH(batch_norm2d(x, c3, c3, ones({3, 1}), c3, false),
                      "[batch_norm2d] expected running_mean of shape [3] for input [2, 3, 4, 4], got [3, 1]");
  REQUIRE_THROWS_WITH(batch_norm2d(x, c3, ones({3}, DType::Float64), c3, c3, false),
                      "[batch_norm2d] expected bias of dtype float32, got float64");
  REQUIRE_THROWS_WITH(batch_norm2d(x, c3, c3, Tensor(), Tensor(), false),
                      "[batch_norm2d] expected running_mean and running_var in eval mode, got neither");
  REQUIRE_THROWS_WITH(batch_norm2d(x, c3, c3, c3, Tensor(), true),
                      "[batch_norm2d] expected both running_mean and running_var or neither, got only "
                      "running_mean");
  REQUIRE_THROWS_WITH(batch_norm2d(zeros({1, 3, 1, 1}), c3, c3, c3, c3, true),
                      "[batch_norm2d] expected more than 1 value per channel when training, got input "
                      "[1, 3, 1, 1]");
  REQUIRE_THROWS_WITH(
      batch_norm2d(zeros({2, 3, 4, 4}, DType::Int64), Tensor(), Tensor(), Tensor(), Tensor(), true),
      "[batch_norm2d] expected a float32 or float64 tensor, got int64");
  REQUIRE_THROWS_WITH(
      fold_batch_norm(zeros({4, 3, 3}), Tensor(), Tensor(), Tensor(), c4, c4),
      "[fold_batch_norm] expected a 4-D conv weight [C_out, C_in / groups, kH, kW], got [4, 3, 3]");
  REQUIRE_THROWS_WITH(
      fold_batch_norm(zeros({4, 3, 3, 3}), Tensor(), Tensor(), Tensor(), c3, c4),
      "[fold_batch_norm] expected running_mean of shape [4] for conv weight [4, 3, 3, 3], got [3]");
}
