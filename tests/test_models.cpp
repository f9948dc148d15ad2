// Whole networks against PyTorch: FairMOT's DLASeg and DepthMOT's DLADepth at full width on small inputs,
// with seeded weights (nn::fill_seeded; tools/torch_models.py fills the PyTorch twins identically), so no
// checkpoint is committed. Fixtures: tools/fixtures/models.py (float64 references; f32err.<key> holds
// PyTorch float32's own relative L2 error against them). Errors are relative L2: ||a - b|| / ||b||.
//
// The float64 tests (1e-10 eval, 1e-9 training step) are hidden because float64 convolutions are slow here
// (~8 s together): run them with `depthmot_tests "[models-f64]"` (or "[models]" for all).
//
// After fill_seeded both sides rescale two weight groups (see condition()): raw seeded DCN offset convs give
// offsets of 15-70 pixels at the deep levels, where float32 PyTorch itself is 1e-4 away from float64, and raw
// dispconv weights saturate the disparity sigmoids (logits of rms ~20).

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "core/core.h"
#include "core/kernels/conv2d.h"
#include "depth/dla_depth.h"
#include "nn/dla.h"
#include "nn/seeded.h"
#include "tests/fixtures.h"

using namespace depthmot;
using core::DType;
using core::Tensor;

namespace {

constexpr uint64_t kFairmotSeed = 1, kDepthmotSeed = 2, kInputSeed = 1000, kCotangentSeed = 1001;
constexpr double kOffsetScale = 0.01, kDispScale = 0.1;

/// torch_models.seeded_tensor: lo + (hi - lo) u_i, u_i = nn/seeded.h's uniform of entry k, element i.
Tensor seeded_tensor(uint64_t seed, uint64_t k, const core::Shape& shape, DType dtype, double lo = 0.0,
                     double hi = 1.0) {
  const int64_t n = core::shape_numel(shape);
  std::vector<double> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const uint64_t x = (seed * 1000003ull + k) * (uint64_t(1) << 32) + uint64_t(i);
    v[size_t(i)] = lo + (hi - lo) * (double(nn::splitmix64(x) >> 40) * 0x1.0p-24);
  }
  return core::from_vector(v).reshape(shape).to(dtype);
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/// The rescalings of tools/fixtures/models.py, applied after fill_seeded.
void condition(nn::Module& m) {
  core::NoGradGuard no_grad;
  for (const auto& [name, p] : m.named_parameters()) {
    if (ends_with(name, "conv_offset_mask.weight")) p.mul_(kOffsetScale);
    if (name.rfind("depth_decoder.dispconv_", 0) == 0 && ends_with(name, ".weight")) p.mul_(kDispScale);
  }
}

double rel_l2(const Tensor& a, const Tensor& b) {
  REQUIRE(a.sizes() == b.sizes());
  const std::vector<double> x = a.to_vector<double>(), y = b.to_vector<double>();
  double num = 0.0, den = 0.0;
  for (size_t i = 0; i < x.size(); ++i) {
    num += (x[i] - y[i]) * (x[i] - y[i]);
    den += y[i] * y[i];
  }
  return std::sqrt(num) / std::sqrt(den);
}

/// Checks actual against fixture key `key` with relative L2 tolerance `tol`, or, when `f32_factor` > 0,
/// with max(tol, f32_factor x PyTorch float32's own error) (for the ill-conditioned training gradients).
void check(const testing::Fixture& fx, const std::string& key, const Tensor& actual, double tol,
           double f32_factor = 0.0) {
  const Tensor expected = testing::fixture_tensor(fx, key);
  const double torch_f32 = testing::fixture_tensor(fx, "f32err." + key).item();
  const double limit = f32_factor > 0.0 ? std::max(tol, f32_factor * torch_f32) : tol;
  const double err = rel_l2(actual, expected);
  INFO(key << ": relative L2 error " << err << " (limit " << limit
           << "; PyTorch float32 vs float64: " << torch_f32 << ")");
  CHECK(err <= limit);
}

Tensor fixture_input(const testing::Fixture& fx, const std::string& sum_key, uint64_t k,
                     const core::Shape& shape, DType dtype) {
  const Tensor x = seeded_tensor(kInputSeed, k, shape, dtype);
  // Regenerated bit for bit: the float64 sums must agree to rounding.
  REQUIRE(core::sum(x.to(DType::Float64)).item() ==
          Approx(testing::fixture_tensor(fx, sum_key).item()).epsilon(1e-12));
  return x;
}

/// One model per type and dtype for the whole run (building and filling DLA-34 takes most of a test's time):
/// fill_seeded + condition() once, snapshot the state_dict, and restore it (values, zero grads) on each use.
template <class M>
struct Cached {
  std::shared_ptr<M> model;
  std::vector<Tensor> snapshot;  // state_dict values in order
};

template <class M>
std::shared_ptr<M> seeded(uint64_t seed, size_t entries, DType dtype) {
  static Cached<M> f32, f64;
  Cached<M>& c = dtype == DType::Float64 ? f64 : f32;
  core::NoGradGuard no_grad;
  if (!c.model) {
    c.model = std::make_shared<M>();
    REQUIRE(c.model->state_dict().size() == entries);
    nn::fill_seeded(*c.model, seed);
    condition(*c.model);
    if (dtype == DType::Float64) testing::module_to_float64(*c.model);
    for (const auto& [name, t] : c.model->state_dict()) c.snapshot.push_back(t.clone());
  }
  const nn::NamedTensors sd = c.model->state_dict();
  for (size_t i = 0; i < sd.size(); ++i) sd[i].second.copy_(c.snapshot[i]);
  c.model->zero_grad();
  return c.model;
}

std::shared_ptr<nn::DLASeg> seeded_fairmot(DType dtype) {
  return seeded<nn::DLASeg>(kFairmotSeed, 404, dtype);
}

std::shared_ptr<depth::DLADepth> seeded_depthmot(DType dtype) {
  return seeded<depth::DLADepth>(kDepthmotSeed, 556, dtype);
}

void fairmot_eval(DType dtype, double tol) {
  const testing::Fixture fx = testing::load_fixture("models_fairmot");
  auto model = seeded_fairmot(dtype);
  model->eval();
  const Tensor x = fixture_input(fx, "eval.input_sum", 0, {1, 3, 64, 64}, dtype);
  core::NoGradGuard no_grad;
  const nn::HeadOutputs out = model->forward_heads(x);
  REQUIRE(out.size() == 4);
  for (const char* head : {"hm", "wh", "id", "reg"}) {
    REQUIRE(out.count(head) == 1);
    CHECK(out.at(head).dtype() == dtype);
    check(fx, std::string("eval.") + head, out.at(head), tol);
  }
}

void depthmot_eval(DType dtype, double tol) {
  const testing::Fixture fx = testing::load_fixture("models_depthmot");
  auto model = seeded_depthmot(dtype);
  model->eval();
  const Tensor cur = fixture_input(fx, "eval.cur_sum", 1, {1, 3, 64, 96}, dtype);
  const Tensor prev = fixture_input(fx, "eval.prev_sum", 2, {1, 3, 64, 96}, dtype);
  core::NoGradGuard no_grad;
  const depth::DLADepthOutputs out = model->forward_all(cur);
  REQUIRE(out.heads.size() == 3);
  for (const char* head : {"hm", "wh", "reg"}) {
    REQUIRE(out.heads.count(head) == 1);
    check(fx, std::string("eval.") + head, out.heads.at(head), tol);
  }
  REQUIRE(out.disps.size() == 4);
  for (size_t s = 0; s < 4; ++s) check(fx, "eval.disp_" + std::to_string(s), out.disps[s], tol);
  const depth::DLADepthPose pose = model->forward_pose(prev, cur, /*invert=*/false);
  check(fx, "eval.axisangle", pose.axisangle, tol);
  check(fx, "eval.translation", pose.translation, tol);
  check(fx, "eval.transform", pose.transform, tol);
}

/// One training-mode forward + backward of the fixture's scalar loss; f32_factor as in check().
void fairmot_train(DType dtype, double tol, double f32_factor) {
  const testing::Fixture fx = testing::load_fixture("models_fairmot_train");
  auto model = seeded_fairmot(dtype);
  model->train();
  const Tensor x = fixture_input(fx, "train.input_sum", 3, {2, 3, 32, 64}, dtype);
  const nn::HeadOutputs out = model->forward_heads(x);
  Tensor loss;
  const std::vector<std::string> order = {"hm", "wh", "id", "reg"};
  for (size_t j = 0; j < order.size(); ++j) {
    const Tensor& y = out.at(order[j]);
    const Tensor cot = seeded_tensor(kCotangentSeed, j, y.sizes(), dtype, -1.0, 1.0);
    const Tensor term = core::sum(core::mul(y, cot));
    loss = loss.defined() ? core::add(loss, term) : term;
  }
  loss.backward();

  check(fx, "train.loss", loss, tol, f32_factor);
  for (const char* head : {"hm", "wh", "reg"})
    check(fx, std::string("train.") + head, out.at(head), tol, f32_factor);
  check(fx, "train.id16", out.at("id").narrow(1, 0, 16), tol, f32_factor);

  const nn::NamedTensors params = model->named_parameters();
  auto param = [&](const std::string& name) {
    for (const auto& [n, p] : params)
      if (n == name) return p;
    FAIL("no parameter " << name);
    return Tensor();
  };
  for (const char* name :
       {"base.base_layer.0.weight", "base.level5.root.bn.weight",
        "dla_up.ida_0.proj_1.conv.conv_offset_mask.bias", "ida_up.up_1.weight", "hm.2.bias"}) {
    const Tensor g = param(name).grad();
    REQUIRE(g.defined());
    check(fx, std::string("grad.") + name, g, tol, f32_factor);
  }
  const Tensor g = param("dla_up.ida_0.proj_1.conv.weight").grad();
  REQUIRE(g.defined());
  check(fx, "grad.dla_up.ida_0.proj_1.conv.weight", g.narrow(0, 0, 2), tol, f32_factor);

  const nn::NamedTensors sd = model->state_dict();
  auto entry = [&](const std::string& name) {
    for (const auto& [n, t] : sd)
      if (n == name) return t;
    FAIL("no state_dict entry " << name);
    return Tensor();
  };
  for (const char* bn : {"base.base_layer.1", "dla_up.ida_0.node_1.actf.0"}) {
    for (const char* stat : {"running_mean", "running_var"}) {
      const std::string name = std::string(bn) + "." + stat;
      check(fx, "bn." + name, entry(name), tol, f32_factor);
    }
    CHECK(entry(std::string(bn) + ".num_batches_tracked").item() == 1.0);
  }
}

}  // namespace

TEST_CASE("models: fill_seeded reproduces tools/torch_models.py bit for bit", "[models][seeded]") {
  const testing::Fixture fx = testing::load_fixture("models_fairmot");
  // The cached model: its checked entries are untouched by condition().
  const auto model = seeded_fairmot(DType::Float32);
  int checked = 0;
  for (const auto& [name, t] : model->state_dict()) {
    const auto it = fx.find("seeded." + name);
    if (it == fx.end()) continue;
    INFO(name);
    REQUIRE(t.sizes() == it->second.sizes());
    REQUIRE(t.dtype() == it->second.dtype());
    CHECK(t.to_vector<double>() == it->second.to_vector<double>());
    ++checked;
  }
  CHECK(checked == 6);
}

TEST_CASE("models: FairMOT DLA-34 matches PyTorch (seeded weights, eval)", "[models][fairmot]") {
  fairmot_eval(DType::Float32, 1e-5);
}

TEST_CASE("models: FairMOT DLA-34 matches PyTorch in float64 (seeded weights, eval)",
          "[.][models][models-f64][fairmot]") {
  fairmot_eval(DType::Float64, 1e-10);
}

TEST_CASE("models: FairMOT DLA-34 training step matches PyTorch in float64 (BN batch statistics, gradients)",
          "[.][models][models-f64][fairmot][train]") {
  fairmot_train(DType::Float64, 1e-9, 0.0);
}

TEST_CASE("models: FairMOT DLA-34 training step in float32 is as close to PyTorch as float32 allows",
          "[models][fairmot][train]") {
  // BN batch statistics over 4 values per channel at level5 make this ill-conditioned: PyTorch float32 is
  // up to 4e-2 (gradients) away from float64, so the limit is 3x PyTorch's own error on the direct
  // convolution kernels. The Winograd 3x3 path rounds about 10x more per layer (conv2d_winograd.h), which
  // measured up to 3.2x PyTorch's error here: 5x for it.
  SECTION("direct convolutions") {
    struct DirectOnly {  // restored even when a REQUIRE throws
      DirectOnly() { core::kernels::set_winograd_enabled(false); }
      ~DirectOnly() { core::kernels::set_winograd_enabled(true); }
    } direct;
    fairmot_train(DType::Float32, 1e-5, 3.0);
  }
  SECTION("Winograd 3x3 convolutions") {
    fairmot_train(DType::Float32, 1e-5, 5.0);
  }
}

TEST_CASE("models: DepthMOT DLADepth matches PyTorch (seeded weights, eval)", "[models][depthmot]") {
  depthmot_eval(DType::Float32, 1e-5);
}

TEST_CASE("models: DepthMOT DLADepth matches PyTorch in float64 (seeded weights, eval)",
          "[.][models][models-f64][depthmot]") {
  depthmot_eval(DType::Float64, 1e-10);
}
