#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "core/core.h"
#include "gradcheck.h"

using namespace depthmot::core;
using depthmot::testing::rand_leaf;

TEST_CASE("autograd: leaves, grad_fn and no_grad", "[autograd]") {
  Tensor x = rand_leaf({3});
  REQUIRE(x.is_leaf());
  Tensor y = exp(x) * 2.0;
  REQUIRE_FALSE(y.is_leaf());
  REQUIRE(y.requires_grad());
  REQUIRE(y.grad_fn()->name() == "mul");
  {
    NoGradGuard guard;
    Tensor z = exp(x);
    REQUIRE_FALSE(z.requires_grad());
    REQUIRE(z.grad_fn() == nullptr);
  }
  REQUIRE(grad_mode_enabled());
  Tensor d = x.detach();
  REQUIRE_FALSE(d.requires_grad());
  REQUIRE(d.storage() == x.storage());
  REQUIRE_FALSE(exp(d).requires_grad());
  REQUIRE_THROWS_WITH(y.set_requires_grad(false),
                      "[set_requires_grad] expected a leaf tensor, got the output of mul (use detach())");
  REQUIRE_THROWS_WITH(x.fill_(0.0),
                      Catch::StartsWith("[fill_] expected a tensor that does not require grad"));
}

TEST_CASE("autograd: simple chain rule and accumulation into .grad", "[autograd]") {
  Tensor x = from_vector<double>({1.0, 2.0, 3.0}).set_requires_grad();
  Tensor y = sum(x * x);
  y.backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{2, 4, 6});
  sum(x * 3.0).backward();  // accumulates
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{5, 7, 9});
  x.reset_grad();
  REQUIRE_FALSE(x.grad().defined());
  sum(x).backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{1, 1, 1});
}

TEST_CASE("autograd: shared subexpressions accumulate", "[autograd]") {
  Tensor x = from_vector<double>({0.5, -1.0}).set_requires_grad();
  Tensor s = x * x;                    // used three times below
  Tensor y = sum(s * s + s + exp(s));  // dy/dx = (2s + 1 + exp(s)) * 2x
  y.backward();
  auto g = x.grad().to_vector<double>();
  for (int i = 0; i < 2; ++i) {
    double xv = i == 0 ? 0.5 : -1.0, sv = xv * xv;
    REQUIRE(g[i] == Approx((2 * sv + 1 + std::exp(sv)) * 2 * xv).epsilon(1e-12));
  }
  Tensor a = rand_leaf({2, 2});
  Tensor b = a + a;  // the same input on both sides of one node
  sum(b).backward();
  REQUIRE(a.grad().to_vector<double>() == std::vector<double>{2, 2, 2, 2});
}

TEST_CASE("autograd: post-accumulate-grad hooks run once per pass, after every path is summed",
          "[autograd]") {
  Tensor x = from_vector<double>({0.5, -1.0}).set_requires_grad();
  Tensor w = from_vector<double>({2.0}).set_requires_grad();
  std::vector<std::vector<double>> seen_x;
  std::vector<std::string> order;
  x.register_post_accumulate_grad_hook([&](const Tensor& leaf) {
    seen_x.push_back(leaf.grad().to_vector<double>());
    order.push_back("x");
  });
  w.register_post_accumulate_grad_hook([&](const Tensor&) { order.push_back("w"); });
  // x reaches the loss along three paths (s * s, s, exp(s)); w along one, near the root.
  Tensor s = x * x;
  sum(s * s + s + exp(s) + w * 3.0).backward();
  REQUIRE(seen_x.size() == 1);
  REQUIRE(seen_x[0] == x.grad().to_vector<double>());
  REQUIRE(seen_x[0][0] == Approx((2 * 0.25 + 1 + std::exp(0.25)) * 2 * 0.5).epsilon(1e-12));
  REQUIRE(order == std::vector<std::string>{"w", "x"});  // w's gradient is final first
  // A second pass accumulates and runs the hook again with the sum.
  sum(x).backward();
  REQUIRE(seen_x.size() == 2);
  REQUIRE(seen_x[1][0] == Approx(seen_x[0][0] + 1).epsilon(1e-12));
  // A pass that does not reach x leaves it alone.
  sum(w).backward();
  REQUIRE(seen_x.size() == 2);
  x.clear_post_accumulate_grad_hooks();
  sum(x).backward();
  REQUIRE(seen_x.size() == 2);
  REQUIRE_THROWS_WITH(s.register_post_accumulate_grad_hook([](const Tensor&) {}),
                      "[register_post_accumulate_grad_hook] expected a leaf that requires grad, got a "
                      "non-leaf");
}

TEST_CASE("autograd: backward runs the newest ready node first and a leaf's AccumulateGrad before any",
          "[autograd]") {
  // loss = exp(-s) * chain(x): the small branch of s is created after x's long chain, so s's gradient is
  // final (its hook runs) before the chain is walked, as in PyTorch; a depth-first order would walk the
  // chain first.
  Tensor x = from_vector<double>({0.3, -0.2}).set_requires_grad();
  Tensor s = from_vector<double>({0.5}).set_requires_grad();
  std::vector<std::string> order;
  x.register_post_accumulate_grad_hook([&](const Tensor&) { order.push_back("x"); });
  s.register_post_accumulate_grad_hook([&](const Tensor&) { order.push_back("s"); });
  Tensor chain = x;
  for (int i = 0; i < 20; ++i) chain = tanh(chain) * 1.1;
  const Tensor loss = sum(exp(neg(s)) * sum(chain));
  loss.backward();
  REQUIRE(order == std::vector<std::string>{"s", "x"});
}

TEST_CASE("autograd: gradient sums add in place only into buffers nothing else holds", "[autograd]") {
  // add's backward hands one gradient tensor to both inputs; each input then receives a second gradient.
  // Summing into that shared tensor in place would leak one input's gradient into the other's.
  auto chain = [](Tensor t, int n) {
    for (int k = 0; k < n; ++k) t = t * 1.0;
    return t;
  };
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      for (int order = 0; order < 2; ++order) {
        INFO("chains " << a << " " << b << " order " << order);
        const Tensor x1 = full({3}, 1.0).set_requires_grad(), x2 = full({3}, 2.0).set_requires_grad();
        const Tensor u = x1 * 1.0, v = x2 * 1.0;
        const Tensor s = order ? u + v : v + u;
        const Tensor rest = chain(3.0 * u, a) + chain(5.0 * v, b);
        const Tensor seed = ones({3});  // a contiguous cotangent (sum's would be a broadcast view)
        (order ? s + rest : rest + s).backward(seed);
        REQUIRE(x1.grad().to_vector<double>() == std::vector<double>(3, 4.0));
        REQUIRE(x2.grad().to_vector<double>() == std::vector<double>(3, 6.0));
        REQUIRE(seed.to_vector<double>() == std::vector<double>(3, 1.0));  // the caller's tensor is untouched
      }
  // A gradient sum of many terms (in place after the first add) equals the count.
  const Tensor x = full({4, 5}, 0.5).set_requires_grad();
  const Tensor y = x * 1.0;
  Tensor total = y;
  for (int k = 0; k < 6; ++k) total = total + y * 1.0;
  sum(total).backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>(20, 7.0));
}

TEST_CASE("autograd: backward twice needs retain_graph", "[autograd]") {
  Tensor x = rand_leaf({4});
  Tensor y = sum(exp(x));
  y.backward(Tensor(), /*retain_graph=*/true);
  auto first = x.grad().to_vector<double>();
  y.backward();  // allowed: the graph was retained
  auto second = x.grad().to_vector<double>();
  for (size_t i = 0; i < first.size(); ++i) REQUIRE(second[i] == Approx(2 * first[i]));
  REQUIRE_THROWS_WITH(y.backward(),
                      Catch::Contains("backward through the graph a second time needs retain_graph=true"));
  REQUIRE(y.grad_fn()->released());
}

TEST_CASE("autograd: backward frees saved tensors", "[autograd]") {
  Tensor x = rand_leaf({64});
  Tensor y = exp(x);  // saves its output
  Tensor z = sum(y);
  REQUIRE(y.storage().use_count() == 2);  // y and exp's saved copy
  z.backward();
  REQUIRE(y.storage().use_count() == 1);
  REQUIRE(y.grad_fn()->released());
}

TEST_CASE("autograd: errors for bad roots and gradients", "[autograd][errors]") {
  Tensor x = rand_leaf({2, 2});
  Tensor y = x * 2.0;
  REQUIRE_THROWS_WITH(
      y.backward(),
      "[backward] expected an explicit gradient for a non-scalar output, got none for shape [2, 2]");
  REQUIRE_THROWS_WITH(
      y.backward(ones({3}, DType::Float64)),
      "[backward] expected a gradient of shape [2, 2] and dtype float64 for root 0, got [3] and float64");
  REQUIRE_THROWS_WITH(zeros({1}).backward(),
                      "[backward] expected a tensor that requires grad, got one that does not");
  y.backward(ones({2, 2}, DType::Float64));
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{2, 2, 2, 2});
}

TEST_CASE("autograd: a node returning a wrongly shaped gradient is caught", "[autograd][errors]") {
  Tensor x = rand_leaf({3});
  Tensor y = record("bad_op", x.detach().clone(), {x},
                    [](const Tensor&) { return std::vector<Tensor>{zeros({4}, DType::Float64)}; });
  REQUIRE_THROWS_WITH(
      sum(y).backward(),
      "[backward] bad_op returned a gradient of shape [4] float64 for input 0 of shape [3] float64");
}

TEST_CASE("autograd: a 10,000-op chain runs and frees without recursion", "[autograd]") {
  Tensor x = rand_leaf({8});
  Tensor y = x;
  for (int i = 0; i < 10000; ++i) y = y * 1.0001;
  sum(y).backward();
  double expected = std::pow(1.0001, 10000);
  for (double g : x.grad().to_vector<double>()) REQUIRE(g == Approx(expected).epsilon(1e-9));
  // A far deeper graph that is never backpropagated: its destruction must not overflow the stack.
  Tensor z = x;
  for (int i = 0; i < 200000; ++i) z = z + 1.0;
  z = Tensor();
  SUCCEED("destroyed");
}

TEST_CASE("autograd: sum_to undoes broadcasting", "[autograd]") {
  Tensor g = ones({2, 3, 4}, DType::Float64);
  REQUIRE(sum_to(g, {3, 1}).sizes() == Shape{3, 1});
  REQUIRE(sum_to(g, {3, 1}).at({1, 0}) == 8.0);
  REQUIRE(sum_to(g, {}).item() == 24.0);
  REQUIRE(sum_to(g, {1, 3, 4}).at({0, 2, 3}) == 2.0);
  REQUIRE_THROWS_WITH(sum_to(g, {2, 4}), "[sum_to] expected a shape [2, 3, 4] broadcasts from, got [2, 4]");
}

TEST_CASE("autograd: gradients reach non-contiguous leaves", "[autograd]") {
  Tensor x = depthmot::testing::transposed_leaf({3, 2});
  REQUIRE_FALSE(x.is_contiguous());
  sum(x * from_vector<double>({1.0, 2.0})).backward();
  REQUIRE(x.grad().sizes() == Shape{3, 2});
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{1, 2, 1, 2, 1, 2});
}

TEST_CASE("autograd: modifying a saved tensor in place before backward is an error", "[autograd][errors]") {
  Tensor x = rand_leaf({3});
  Tensor w = from_vector<double>({1.0, 2.0, 3.0});
  Tensor y = sum(x * w);  // mul saves w
  w.mul_(2.0);
  REQUIRE_THROWS_WITH(y.backward(),
                      Catch::StartsWith("[backward] expected saved tensors unchanged since the forward, "
                                        "got one of shape [3] modified by an in-place operation"));
  Tensor z = sum(x + w);  // add saves nothing, so later updates of w are harmless
  w.fill_(0.0);
  z.backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{1, 1, 1});
}

TEST_CASE("autograd: recording an op whose output is its input's own handle", "[autograd]") {
  Tensor x = rand_leaf({2});
  Tensor y = record("identity", x, {x}, [](const Tensor& g) { return std::vector<Tensor>{g * 3.0}; });
  REQUIRE_FALSE(y.is_same(x));
  REQUIRE(x.is_leaf());
  REQUIRE(y.storage() == x.storage());
  sum(y).backward();
  REQUIRE(x.grad().to_vector<double>() == std::vector<double>{3, 3});
}

TEST_CASE("autograd: anomaly detection names the first op that makes a NaN / inf, forward or backward",
          "[autograd]") {
  const Tensor neg = from_vector<double>({-1.0, 2.0}).set_requires_grad();
  CHECK_NOTHROW(log(neg));  // off: NaN flows on, as in PyTorch
  {
    AnomalyGuard on;
    CHECK_THROWS_WITH(log(neg),
                      "[detect_anomaly] forward: log produced a non-finite value in its output (nan at "
                      "element 0 of [2]) from finite inputs");
    // sqrt(0) is finite, its gradient 0.5 / sqrt(0) is not.
    const Tensor zero = from_vector<double>({0.0, 4.0}).set_requires_grad();
    const Tensor y = sqrt(zero);
    CHECK_THROWS_WITH(sum(y).backward(),
                      Catch::StartsWith("[detect_anomaly] backward: sqrt produced a non-finite "
                                        "value in the gradient for its input 0 (inf at element 0"));
    // A leaf that already holds a NaN is named as such.
    const Tensor nan_leaf = from_vector<double>({NAN, 1.0}).set_requires_grad();
    CHECK_THROWS_WITH(nan_leaf * 2.0,
                      Catch::Contains("but its input 0 was already non-finite (nan at element 0"));
  }
  CHECK_FALSE(anomaly_detection_enabled());
}
