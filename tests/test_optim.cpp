#include <omp.h>

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/core.h"
#include "core/io/safetensors.h"
#include "fixtures.h"
#include "train/optim.h"

using namespace depthmot;
using core::DType;
using core::Tensor;
using train::LrSchedule;
using train::ParamGroup;

namespace {

// The model of tools/fixtures/optim.py: pred = tanh(x w1^T + b1) w2^T + b2,
// loss = mean((pred - y)^2) * exp(-s) + s; u never gets a gradient.
const std::vector<std::string> kNames = {"w1", "b1", "w2", "b2", "s", "u"};
constexpr double kMaxNorm = 0.61;

struct Model {
  std::map<std::string, Tensor> p;
  Tensor x, y;

  static Model from_fixture(const testing::Fixture& f) {
    Model m;
    for (const std::string& k : kNames)
      m.p[k] = testing::fixture_tensor(f, "init." + k).clone().set_requires_grad();
    m.x = testing::fixture_tensor(f, "x");
    m.y = testing::fixture_tensor(f, "y");
    return m;
  }
  Tensor loss() const {
    Tensor pred = core::linear(core::tanh(core::linear(x, p.at("w1"), p.at("b1"))), p.at("w2"), p.at("b2"));
    return core::mean(core::pow(pred - y, 2.0)) * core::exp(-p.at("s")) + p.at("s");
  }
  std::vector<Tensor> all() const {
    std::vector<Tensor> out;
    for (const std::string& k : kNames) out.push_back(p.at(k));
    return out;
  }
  // The fixture's groups: "model" (w1, b1, w2, b2) and "uncertainty" (s, u).
  std::vector<ParamGroup> groups(double lr0, double wd0, double lr1, double wd1) const {
    return {{"model", {p.at("w1"), p.at("b1"), p.at("w2"), p.at("b2")}, lr0, wd0},
            {"uncertainty", {p.at("s"), p.at("u")}, lr1, wd1}};
  }
};

std::unique_ptr<train::Optimizer> make_optimizer(const std::string& kind, const Model& m) {
  if (kind == "adam") return std::make_unique<train::Adam>(m.groups(0.05, 1e-2, 0.02, 1e-3));
  if (kind == "adamw") return std::make_unique<train::AdamW>(m.groups(0.05, 1e-1, 0.02, 1e-2));
  return std::make_unique<train::SGD>(m.groups(0.2, 1e-2, 0.1, 1e-3), train::SgdOptions{0.9, 0.0, true});
}

const LrSchedule kSchedule = LrSchedule::step_decay({10, 15}, 0.1).with_warmup(5, 0.1);

/// One training step at time t (0-based) as the fixture takes it; returns the clipped norm.
double train_step(const Model& m, train::Optimizer& opt, int64_t t) {
  opt.set_lr_factor(kSchedule.factor(t));
  opt.zero_grad();
  m.loss().backward();
  const double norm = train::clip_grad_norm(m.all(), kMaxNorm);
  opt.step();
  return norm;
}

std::vector<float> values(const Tensor& t) {
  return t.to_vector<float>();
}

}  // namespace

// Parameters agree with PyTorch to rtol 2e-6 + atol 1e-7 after 1, 10 and 20 steps; measured: at most one
// float32 ulp after step 1, a worst |difference| of 1.5e-7 (on values of order 0.1..1) after 10 and 20.
// The differences come from the forward / backward pass (our sums run in another order); the optimisers'
// own arithmetic is bit-exact (next test). Clipped norms agree to 2e-6 (measured 1.4e-7), lrs to 1e-12.
TEST_CASE("optim: Adam, AdamW and SGD (Nesterov) with warm-up + step decay and clipping match torch.optim",
          "[optim]") {
  const testing::Fixture f = testing::load_fixture("optim");
  for (const std::string kind : {"adam", "adamw", "sgd"}) {
    INFO("optimiser " << kind);
    Model m = Model::from_fixture(f);
    auto opt = make_optimizer(kind, m);
    const Tensor norms = testing::fixture_tensor(f, kind + ".grad_norms");
    const Tensor lrs = testing::fixture_tensor(f, kind + ".lrs");
    int clipped = 0;
    for (int64_t t = 0; t < 20; ++t) {
      INFO("step " << t + 1);
      opt->set_lr_factor(kSchedule.factor(t));
      for (int g = 0; g < 2; ++g) REQUIRE(opt->param_groups()[g].lr == Approx(lrs.at({t, g})).epsilon(1e-12));
      const double norm = train_step(m, *opt, t);
      REQUIRE(norm == Approx(norms.at({t})).epsilon(2e-6));
      clipped += norm > kMaxNorm;
      const int64_t done = t + 1;
      if (done == 1 || done == 10 || done == 20) {
        for (const std::string& k : kNames) {
          INFO("parameter " << k);
          testing::require_close(m.p.at(k),
                                 testing::fixture_tensor(f, kind + ".step" + std::to_string(done) + "." + k),
                                 2e-6, 1e-7);
        }
      }
    }
    REQUIRE(clipped > 0);
    REQUIRE(clipped < 20);
    // u has no gradient: skipped, unchanged, and without state.
    REQUIRE(values(m.p.at("u")) == values(testing::fixture_tensor(f, "init.u")));
    const auto state = opt->state_dict();
    REQUIRE(state.count(kind == "sgd" ? "state.4.momentum_buffer" : "state.4.exp_avg") == 1);
    for (const auto& [name, t] : state) REQUIRE(name.rfind("state.5.", 0) != 0);
  }
}

// The optimisers' arithmetic alone, on one 37-element float32 parameter with gradients from 1e-4 to 10
// given by the fixture: equal to PyTorch's bits (any difference would be a different operation order).
TEST_CASE("optim: three steps from given gradients equal torch.optim's float32 bits", "[optim]") {
  const testing::Fixture f = testing::load_fixture("optim");
  const Tensor grads = testing::fixture_tensor(f, "exact.grads");
  for (const std::string kind : {"adam", "adamw", "sgd", "nesterov"}) {
    INFO("optimiser " << kind);
    Tensor p = testing::fixture_tensor(f, "exact.p0").clone().set_requires_grad();
    std::unique_ptr<train::Optimizer> opt;
    if (kind == "adam") opt = std::make_unique<train::Adam>(std::vector<ParamGroup>{{"", {p}, 0.01, 0.1}});
    if (kind == "adamw") opt = std::make_unique<train::AdamW>(std::vector<ParamGroup>{{"", {p}, 0.01, 0.1}});
    if (kind == "sgd")
      opt = std::make_unique<train::SGD>(std::vector<ParamGroup>{{"", {p}, 0.1, 0.01}},
                                         train::SgdOptions{0.9, 0.1});
    if (kind == "nesterov")
      opt = std::make_unique<train::SGD>(std::vector<ParamGroup>{{"", {p}, 0.1, 0.01}},
                                         train::SgdOptions{0.9, 0.0, true});
    for (int64_t k = 0; k < 3; ++k) {
      p.set_grad(grads.select(0, k).clone());
      opt->step();
    }
    const std::vector<float> got = values(p),
                             want = values(testing::fixture_tensor(f, "exact." + kind + ".p3"));
    int differing = 0;
    for (size_t j = 0; j < got.size(); ++j) {
      INFO("element " << j << ": " << got[j] << " vs " << want[j]);
      differing += got[j] != want[j];
    }
    REQUIRE(differing == 0);
  }
}

TEST_CASE("optim: Adam's first step moves every coordinate by lr against the gradient's sign", "[optim]") {
  Tensor w = core::from_vector<float>({1.0f, -2.0f, 3.0f}).set_requires_grad();
  train::Adam adam({{"w", {w}, 0.1}});
  w.set_grad(core::from_vector<float>({0.5f, -4.0f, 0.0f}));
  adam.step();
  // m = 0.1 g, v = 0.001 g^2, step_size = lr / 0.1, denom = |g| + eps: p -= lr * g / (|g| + eps).
  REQUIRE(w.at({0}) == Approx(0.9).epsilon(1e-6));
  REQUIRE(w.at({1}) == Approx(-1.9).epsilon(1e-6));
  REQUIRE(w.at({2}) == 3.0f);
  const auto state = adam.state_dict();
  REQUIRE(state.at("state.0.step").item() == 1.0);
  REQUIRE(state.at("state.0.step").dtype() == DType::Float32);
  REQUIRE(state.at("state.0.exp_avg").at({1}) == Approx(-0.4));
  REQUIRE(state.at("state.0.exp_avg_sq").at({1}) == Approx(0.016));
  REQUIRE(state.at("param_groups.0.lr").item() == 0.1);
}

TEST_CASE("optim: SGD's momentum buffer starts as the gradient, plain SGD keeps no state", "[optim]") {
  Tensor w = core::from_vector<double>({1.0, 2.0}).set_requires_grad();
  train::SGD sgd({{"w", {w}, 0.5}}, {0.9, 0.5, false});
  w.set_grad(core::from_vector<double>({1.0, -1.0}));
  sgd.step();  // buf = g; p -= 0.5 * g
  REQUIRE(w.to_vector<double>() == std::vector<double>{0.5, 2.5});
  sgd.step();  // buf = 0.9 g + 0.5 g = 1.4 g; p -= 0.7 g
  REQUIRE(w.at({0}) == Approx(-0.2));
  REQUIRE(w.at({1}) == Approx(3.2));
  REQUIRE(sgd.state_dict().at("state.0.momentum_buffer").at({0}) == Approx(1.4));

  Tensor v = core::from_vector<float>({1.0f}).set_requires_grad();
  train::SGD plain({{"v", {v}, 0.25, 1.0}});
  v.set_grad(core::from_vector<float>({2.0f}));
  plain.step();  // g + wd * p = 3
  REQUIRE(v.item() == 0.25);
  REQUIRE(plain.state_dict().size() == 2);  // only the group's lr and base_lr
}

TEST_CASE("optim: schedules give the closed-form factors", "[optim]") {
  SECTION("FairMOT step decay: 0-based epochs, x0.1 from each milestone on") {
    const LrSchedule s = LrSchedule::parse_lr_step("20,27");
    REQUIRE(s.factor(0) == 1.0);
    REQUIRE(s.factor(19) == 1.0);
    REQUIRE(s.factor(20) == Approx(0.1).epsilon(1e-15));
    REQUIRE(s.factor(26) == Approx(0.1).epsilon(1e-15));
    REQUIRE(s.factor(27) == Approx(0.01).epsilon(1e-15));
    REQUIRE(s.factor(1000) == Approx(0.01).epsilon(1e-15));
    REQUIRE(LrSchedule::parse_lr_step("").factor(100) == 1.0);
    REQUIRE(LrSchedule::parse_lr_step("5", 0.5).factor(5) == 0.5);
  }
  SECTION("linear warm-up then step decay") {
    const LrSchedule s = LrSchedule::step_decay({10}).with_warmup(4, 0.2);
    REQUIRE(s.factor(0) == Approx(0.2));
    REQUIRE(s.factor(1) == Approx(0.4));
    REQUIRE(s.factor(3) == Approx(0.8));
    REQUIRE(s.factor(4) == 1.0);
    REQUIRE(s.factor(9) == 1.0);
    REQUIRE(s.factor(10) == Approx(0.1));
    // The warm-up on iterations, the decay on epochs.
    REQUIRE(s.factor(2, 10) == Approx(0.6 * 0.1));
    REQUIRE(LrSchedule().factor(7) == 1.0);
  }
  SECTION("cosine: hand values and torch's CosineAnnealingLR") {
    const LrSchedule s = LrSchedule::cosine(10, 0.1);
    REQUIRE(s.factor(0) == 1.0);
    REQUIRE(s.factor(5) == Approx(0.55));
    REQUIRE(s.factor(10) == Approx(0.1));
    REQUIRE(s.factor(15) == Approx(0.1));  // held at eta_min after t_max
    const Tensor lrs = testing::fixture_tensor(testing::load_fixture("optim"), "cosine.lrs");
    for (int64_t t = 0; t <= 10; ++t) REQUIRE(0.1 * s.factor(t) == Approx(lrs.at({t})).epsilon(1e-12));
    const LrSchedule w = LrSchedule::cosine(4).with_warmup(2, 0.5);
    REQUIRE(w.factor(1) == Approx(0.75 * (1 + std::cos(M_PI / 4)) / 2));
  }
  SECTION("set_lr_factor scales each group's base lr") {
    Tensor a = core::zeros({1}).set_requires_grad(), b = core::zeros({1}).set_requires_grad();
    train::SGD sgd({{"a", {a}, 0.1}, {"b", {b}, 0.01}});
    sgd.set_lr_factor(0.5);
    REQUIRE(sgd.param_groups()[0].lr == 0.05);
    REQUIRE(sgd.param_groups()[1].lr == 0.005);
    REQUIRE(sgd.param_groups()[1].base_lr == 0.01);
  }
  SECTION("errors") {
    REQUIRE_THROWS_WITH(
        LrSchedule::parse_lr_step("20;27"),
        "[LrSchedule] expected --lr-step as comma-separated epochs like \"20,27\", got \"20;27\"");
    REQUIRE_THROWS_WITH(LrSchedule::step_decay({27, 20}),
                        "[LrSchedule] expected increasing milestones, got 27 before 20");
    REQUIRE_THROWS_AS(LrSchedule::cosine(0), std::invalid_argument);
    REQUIRE_THROWS_AS(LrSchedule().with_warmup(3, 0.0), std::invalid_argument);
  }
}

TEST_CASE("optim: clip_grad_norm follows torch.nn.utils.clip_grad_norm_", "[optim]") {
  Tensor a = core::zeros({2}).set_requires_grad(), b = core::zeros({1}).set_requires_grad();
  Tensor none = core::zeros({3}).set_requires_grad();
  auto set = [&] {
    a.set_grad(core::from_vector<float>({3.0f, 0.0f}));
    b.set_grad(core::from_vector<float>({-4.0f}));
  };
  SECTION("clips to max_norm / (total + 1e-6)") {
    set();
    REQUIRE(train::clip_grad_norm({a, b, none}, 1.0) == 5.0);
    REQUIRE(a.grad().at({0}) == Approx(0.6).epsilon(1e-6));
    REQUIRE(b.grad().at({0}) == Approx(-0.8).epsilon(1e-6));
    REQUIRE(!none.grad().defined());
  }
  SECTION("leaves gradients alone when the norm is below max_norm") {
    set();
    REQUIRE(train::clip_grad_norm({a, b}, 5.0) == 5.0);  // coef = 5 / (5 + 1e-6) < 1: scales
    REQUIRE(a.grad().at({0}) < 3.0f);
    set();
    REQUIRE(train::clip_grad_norm({a, b}, 6.0) == 5.0);
    REQUIRE(a.grad().at({0}) == 3.0f);
    REQUIRE(b.grad().at({0}) == -4.0f);
  }
  SECTION("other norms, no gradients, non-finite norms") {
    set();
    REQUIRE(train::clip_grad_norm({a, b}, 100.0, INFINITY) == 4.0);
    REQUIRE(train::clip_grad_norm({a, b}, 100.0, 1.0) == 7.0);
    REQUIRE(train::clip_grad_norm({none}, 1.0) == 0.0);
    a.set_grad(core::from_vector<float>({NAN, 1.0f}));
    REQUIRE(std::isnan(train::clip_grad_norm({a, b}, 1.0)));
    REQUIRE(a.grad().at({1}) == 1.0f);
    a.set_grad(core::from_vector<float>({INFINITY, 1.0f}));
    REQUIRE(std::isinf(train::clip_grad_norm({a, b}, 1.0)));
    REQUIRE_THROWS_WITH(train::clip_grad_norm({a}, -1.0), "[clip_grad_norm] expected max_norm >= 0, got -1");
  }
}

TEST_CASE("optim: clip_grad_norm's blocked L2 norm matches a plain double sum at any thread count", "[optim]") {
  // Sizes around the block (2^14) and parallel (2^15) thresholds; the norm is summed per block in lanes.
  core::Generator gen(89);
  std::vector<Tensor> params;
  double expect = 0;
  for (int64_t n : {1, 31, 33, 16384, 16385, 32768, 100003}) {
    Tensor p = core::zeros({n}).set_requires_grad();
    p.set_grad(core::randn({n}, DType::Float32, &gen));
    for (double v : p.grad().to_vector<double>()) expect += v * v;
    params.push_back(p);
  }
  expect = std::sqrt(expect);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const double one = train::clip_grad_norm(params, INFINITY);
  omp_set_num_threads(std::max(2, threads));
  const double many = train::clip_grad_norm(params, INFINITY);
  omp_set_num_threads(threads);
  REQUIRE(one == many);
  REQUIRE(one == Approx(expect).epsilon(1e-13));
}

TEST_CASE("optim: Adam, AdamW and SGD steps give the same bits at any thread count", "[optim]") {
  // 100,003 elements is above the parallel threshold (2^15), so the updates split across threads; 7 is not.
  auto run = [](const std::string& kind, int threads) {
    core::Generator gen(17);
    std::vector<Tensor> params;
    for (int64_t n : {int64_t(100003), int64_t(7)})
      params.push_back(core::randn({n}, DType::Float32, &gen).set_requires_grad());
    const std::vector<ParamGroup> groups{{"", params, 0.01, 0.1}};
    std::unique_ptr<train::Optimizer> opt;
    if (kind == "adam") opt = std::make_unique<train::Adam>(groups);
    if (kind == "adamw") opt = std::make_unique<train::AdamW>(groups);
    if (kind == "sgd") opt = std::make_unique<train::SGD>(groups, train::SgdOptions{0.9, 0.1});
    if (kind == "nesterov") opt = std::make_unique<train::SGD>(groups, train::SgdOptions{0.9, 0.0, true});
    const int saved = omp_get_max_threads();
    omp_set_num_threads(threads);
    for (int step = 0; step < 3; ++step) {
      for (Tensor& p : params) p.set_grad(core::randn(p.sizes(), DType::Float32, &gen));
      opt->step();
    }
    omp_set_num_threads(saved);
    std::vector<float> out;
    for (const Tensor& p : params) {
      const std::vector<float> v = values(p);
      out.insert(out.end(), v.begin(), v.end());
    }
    return out;
  };
  for (const std::string kind : {"adam", "adamw", "sgd", "nesterov"}) {
    INFO("optimiser " << kind);
    const std::vector<float> one = run(kind, 1), many = run(kind, std::max(2, omp_get_max_threads()));
    REQUIRE(one.size() == 100010);
    REQUIRE(one == many);
    REQUIRE(one != run(kind == "sgd" ? "adam" : "sgd", 1));  // the updates differ, so the check can fail
  }
}

TEST_CASE("optim: state saved mid-run and loaded into a fresh optimiser continues bit-identically",
          "[optim]") {
  const testing::Fixture f = testing::load_fixture("optim");
  testing::TempDir dir("optim_state");
  for (const std::string kind : {"adam", "adamw", "sgd"}) {
    INFO("optimiser " << kind);
    Model straight = Model::from_fixture(f);
    auto opt = make_optimizer(kind, straight);
    for (int64_t t = 0; t < 20; ++t) train_step(straight, *opt, t);

    Model first = Model::from_fixture(f);
    auto opt1 = make_optimizer(kind, first);
    for (int64_t t = 0; t < 12; ++t) train_step(first, *opt1, t);
    const std::string path = dir.file(kind + ".safetensors");
    core::io::save_safetensors(path, opt1->state_dict());

    Model resumed = Model::from_fixture(f);
    for (const std::string& k : kNames) {
      core::NoGradGuard no_grad;
      resumed.p.at(k).copy_(first.p.at(k));
    }
    auto opt2 = make_optimizer(kind, resumed);
    opt2->load_state_dict(core::io::load_safetensors(path));
    REQUIRE(opt2->param_groups()[0].lr == opt1->param_groups()[0].lr);
    for (int64_t t = 12; t < 20; ++t) train_step(resumed, *opt2, t);
    for (const std::string& k : kNames) {
      INFO("parameter " << k);
      REQUIRE(values(resumed.p.at(k)) == values(straight.p.at(k)));
    }
    const auto a = opt->state_dict(), b = opt2->state_dict();
    REQUIRE(a.size() == b.size());
    for (const auto& [name, t] : a) {
      INFO(name);
      REQUIRE(t.to_vector<double>() == b.at(name).to_vector<double>());
    }
  }
}

TEST_CASE("optim: load_state_dict lists every mismatch and changes nothing", "[optim]") {
  Tensor w = core::zeros({2, 3}).set_requires_grad(), s = core::zeros({}).set_requires_grad();
  train::Adam adam({{"model", {w}, 0.1}, {"unc", {s}, 0.1}});
  w.set_grad(core::ones({2, 3}));
  s.set_grad(core::ones({}));
  adam.step();
  auto state = adam.state_dict();
  REQUIRE(state.size() == 10);
  const auto good = state;
  state["state.0.exp_avg"] = core::zeros({3, 2});
  state.erase("state.1.exp_avg_sq");
  state["state.2.exp_avg"] = core::zeros({1});
  state["state.0.momentum_buffer"] = core::zeros({2, 3});
  state["param_groups.0.lr"] = core::zeros({2}, DType::Float64);
  state["extra"] = core::zeros({1});
  try {
    adam.load_state_dict(state);
    FAIL("no exception");
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    INFO(msg);
    REQUIRE(
        msg.rfind("[Adam.load_state_dict] expected the state of this Adam (2 parameters in 2 groups), got 6 "
                  "mismatches: ",
                  0) == 0);
    REQUIRE_THAT(msg,
                 Catch::Contains("'state.0.exp_avg' is float32 [3, 2] where float32 [2, 3] is expected"));
    REQUIRE_THAT(msg, Catch::Contains("'state.1.exp_avg_sq' is missing"));
    REQUIRE_THAT(msg, Catch::Contains("'state.2.exp_avg' names parameter 2 of 2"));
    REQUIRE_THAT(msg, Catch::Contains("unknown state key 'state.0.momentum_buffer'"));
    REQUIRE_THAT(msg, Catch::Contains("'param_groups.0.lr' is float64 [2] where a 0-dim floating tensor"));
    REQUIRE_THAT(msg, Catch::Contains("unknown name 'extra'"));
  }
  // Nothing changed: the state is still the one saved before.
  const auto after = adam.state_dict();
  for (const auto& [name, t] : good) REQUIRE(after.at(name).to_vector<double>() == t.to_vector<double>());
  // An SGD state does not fit an Adam.
  train::SGD sgd({{"model", {w}, 0.1}, {"unc", {s}, 0.1}}, {0.9});
  sgd.step();
  REQUIRE_THROWS_WITH(adam.load_state_dict(sgd.state_dict()),
                      Catch::Contains("unknown state key 'state.0.momentum_buffer'"));
}

TEST_CASE("optim: bad arguments throw std::invalid_argument in the house format", "[optim]") {
  Tensor w = core::zeros({2}).set_requires_grad();
  REQUIRE_THROWS_WITH(train::Adam({{"model", {w}, -1.0}}),
                      "[Adam] expected lr >= 0, got -1 in group 0 ('model')");
  REQUIRE_THROWS_WITH(train::AdamW({{"", {w}, 0.1, -0.5}}),
                      "[AdamW] expected weight_decay >= 0, got -0.5 in group 0");
  REQUIRE_THROWS_WITH(train::Adam({{"", {w}}}, {1.0, 0.999}), "[Adam] expected beta1 in [0, 1), got 1");
  REQUIRE_THROWS_WITH(train::Adam({{"", {w}}}, {0.9, -0.1}), "[Adam] expected beta2 in [0, 1), got -0.1");
  REQUIRE_THROWS_WITH(train::Adam({{"", {w}}}, {0.9, 0.999, -1e-8}), "[Adam] expected eps >= 0, got -1e-08");
  REQUIRE_THROWS_WITH(train::Adam(std::vector<ParamGroup>{}),
                      "[Adam] expected at least one parameter, got 0 groups holding none");
  REQUIRE_THROWS_WITH(train::Adam({{"a", {}}, {"b", {}}}),
                      "[Adam] expected at least one parameter, got 2 groups holding none");
  REQUIRE_THROWS_WITH(
      train::SGD({{"a", {w}}, {"b", {w}}}),
      "[SGD] expected each parameter once, got parameter 0 again as parameter 1 in group 1 ('b')");
  REQUIRE_THROWS_WITH(train::SGD({{"a", {core::arange(3)}}}),
                      "[SGD] expected a floating-point parameter, got int64 as parameter 0 in group 0 ('a')");
  REQUIRE_THROWS_WITH(
      train::SGD({{"a", {Tensor()}}}),
      "[SGD] expected defined parameters, got an undefined tensor as parameter 0 in group 0 ('a')");
  REQUIRE_THROWS_WITH(train::SGD({{"a", {w}}}, {-0.9}), "[SGD] expected momentum >= 0, got -0.9");
  REQUIRE_THROWS_WITH(
      train::SGD({{"a", {w}}}, {0.9, 0.1, true}),
      "[SGD] expected momentum > 0 and dampening == 0 with Nesterov, got momentum 0.9 and dampening 0.1");
  Tensor t = core::zeros({2, 3}).t();
  REQUIRE_THROWS_AS(train::SGD({{"a", {t}}}), std::invalid_argument);
}
