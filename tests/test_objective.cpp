// train::depthmot_objective against PyTorch: one DepthMOT training objective (released MotDepthLoss,
// uncertainty weighting) of a fixed batch on DLADepth with seeded weights, its terms and the gradient of
// every parameter. Fixture: tools/fixtures/train_step.py (float64 references, and f32err / gerr: PyTorch
// float32's own relative L2 error of each term / gradient, so float32 rounding can be told from a bug).
//
// The model has ~35M parameters, too many gradients to commit. For every parameter the fixture holds the
// gradient's L2 norm and its dot products with 4 pseudo-random vectors r_j (entries uniform in [-1, 1],
// regenerated here from nn/seeded.h's splitmix64 scheme). For an error e = g - g_ref and such an r,
// E[(r . e)^2] = ||e||^2 / 3, so est = sqrt(3 mean_j (r_j . e)^2) / ||g_ref|| is an estimate of the
// relative L2 error ||e|| / ||g_ref|| (unbiased in its square; 4 samples give it within a factor ~2 with
// high probability, so a limit of `tol` catches errors of a few x tol). Small parameters (numel <= 4096:
// biases, BatchNorm weights, the heads' last layers, s_det, s_depth) are compared in full.
//
// The float64 run is the tight check (everything within 1e-8, observed 1e-12) but takes ~20 s, so it is
// hidden: run it with `depthmot_tests "[objective-f64]"`. The float32 run (~6 s) is in the default suite.

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "core/core.h"
#include "depth/dla_depth.h"
#include "nn/seeded.h"
#include "tests/fixtures.h"
#include "train/objective.h"
#include "train/optim.h"

using namespace depthmot;
using core::DType;
using core::Tensor;

namespace {

constexpr uint64_t kDepthmotSeed = 2, kProjSeed = 2000;
constexpr double kOffsetScale = 0.01, kDispScale = 0.1;  // tools/fixtures/models.py's rescalings
constexpr int64_t kSmall = 4096;

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/// The fixture's weights: seeded, then tools/fixtures/models.py's rescalings.
void seed_like_fixture(depth::DLADepth& m) {
  nn::fill_seeded(m, kDepthmotSeed);
  core::NoGradGuard no_grad;
  for (const auto& [name, p] : m.named_parameters()) {
    if (ends_with(name, "conv_offset_mask.weight")) p.mul_(kOffsetScale);
    if (name.rfind("depth_decoder.dispconv_", 0) == 0 && ends_with(name, ".weight")) p.mul_(kDispScale);
  }
}

std::shared_ptr<depth::DLADepth> seeded_depthmot() {
  auto m = std::make_shared<depth::DLADepth>();
  REQUIRE(m->state_dict().size() == 556);
  seed_like_fixture(*m);
  return m;
}

/// The fixture's batch (images and detection targets in `dtype`; K and ind as stored).
train::Batch fixture_batch(const testing::Fixture& fx, DType dtype = DType::Float32) {
  auto in = [&](const std::string& key) { return testing::fixture_tensor(fx, key).to(dtype); };
  train::Batch batch;
  batch.images = {in("batch.prev"), in("batch.cur"), in("batch.next")};
  batch.K = testing::fixture_tensor(fx, "batch.K");
  batch.det.hm = in("batch.hm");
  batch.det.ind = testing::fixture_tensor(fx, "batch.ind");
  batch.det.reg_mask = in("batch.reg_mask");
  batch.det.wh = in("batch.wh");
  batch.det.reg = in("batch.reg");
  return batch;
}

/// g . r with r_i = -1 + 2 u_i, u_i = nn/seeded.h's uniform of (kProjSeed, k, i)
/// (torch_models.seeded_tensor).
double projection(const std::vector<double>& g, uint64_t k) {
  double dot = 0.0;
  const uint64_t base = (kProjSeed * 1000003ull + k) * (uint64_t(1) << 32);
  for (size_t i = 0; i < g.size(); ++i) {
    const double u = double(nn::splitmix64(base + uint64_t(i)) >> 40) * 0x1.0p-24;
    dot += g[i] * (-1.0 + 2.0 * u);
  }
  return dot;
}

double scalar(const testing::Fixture& fx, const std::string& key) {
  return testing::fixture_tensor(fx, key).item();
}

/// max(tol, f32 x PyTorch float32's own error of that value), as tests/test_models.cpp's training checks.
double limit(const testing::Fixture& fx, const std::string& err_key, double tol, double f32) {
  return std::max(tol, f32 * scalar(fx, err_key));
}

/// One objective + backward in `dtype` against the float64 fixture. Limits: terms max(term_tol, f32 x PyTorch
/// float32's error), gradients max(grad_tol, f32 x PyTorch float32's error) (f32 = 0 in float64). Gradients
/// that are zero up to rounding in the reference (the conv biases in front of a training-mode BatchNorm:
/// the DCN biases of the neck) must have a norm below zero_tol x the largest reference gradient norm.
void objective_step(DType dtype, double term_tol, double grad_tol, double f32, double zero_tol) {
  const testing::Fixture fx = testing::load_fixture("train_step");
  auto model = seeded_depthmot();
  if (dtype == DType::Float64) testing::module_to_float64(*model);
  model->train();

  const train::Batch batch = fixture_batch(fx, dtype);

  Tensor s_det = core::from_vector(std::vector<double>{depth::kUncertaintyInitDet}, {1}).to(dtype);
  Tensor s_depth = core::from_vector(std::vector<double>{depth::kUncertaintyInitDepth}, {1}).to(dtype);
  s_det.set_requires_grad();
  s_depth.set_requires_grad();

  train::ObjectiveOptions options;
  options.depth_loss.identity_noise = false;
  const train::ObjectiveTerms terms = train::depthmot_objective(*model, s_det, s_depth, batch, options);
  REQUIRE(terms.total.dim() == 0);
  REQUIRE(terms.total.requires_grad());
  terms.total.backward();

  double worst_term = 0.0;
  const std::vector<std::pair<std::string, Tensor>> values = {{"total", terms.total},
                                                              {"det", terms.det},
                                                              {"hm", terms.hm},
                                                              {"wh", terms.wh},
                                                              {"reg", terms.reg},
                                                              {"depth", terms.depth},
                                                              {"photometric", terms.photometric},
                                                              {"smoothness", terms.smoothness},
                                                              {"scale", core::stack(terms.depth_scales)}};
  for (const auto& [key, value] : values) {
    REQUIRE(value.defined());
    const std::vector<double> a = value.detach().to_vector<double>();
    const std::vector<double> b = testing::fixture_tensor(fx, "loss." + key).to_vector<double>();
    REQUIRE(a.size() == b.size());
    double num = 0.0, den = 0.0;
    for (size_t i = 0; i < a.size(); ++i) {
      num += (a[i] - b[i]) * (a[i] - b[i]);
      den += b[i] * b[i];
    }
    const double err = std::sqrt(num / den), lim = limit(fx, "f32err.loss." + key, term_tol, f32);
    worst_term = std::max(worst_term, err);
    INFO("loss." << key << ": " << a[0] << " vs " << b[0] << ", relative error " << err << " (limit " << lim
                 << ")");
    CHECK(err <= lim);
  }
  CHECK(terms.s_det == Approx(depth::kUncertaintyInitDet).epsilon(1e-6));
  CHECK(terms.s_depth == Approx(depth::kUncertaintyInitDepth).epsilon(1e-6));

  const nn::NamedTensors params = model->named_parameters();
  double max_ref_norm = 0.0;
  for (const auto& [name, param] : params) max_ref_norm = std::max(max_ref_norm, scalar(fx, "gnorm." + name));

  // Every parameter: norm and projections; the small ones in full.
  double worst_norm = 0.0, worst_proj = 0.0, worst_small = 0.0;
  int64_t p = 0, small = 0, zeros = 0;
  for (const auto& [name, param] : params) {
    INFO("parameter " << p << ": " << name);
    const Tensor g = param.grad();
    const std::vector<double> gv =
        g.defined() ? g.contiguous().to_vector<double>() : std::vector<double>(size_t(param.numel()), 0.0);
    const uint64_t index = uint64_t(p++);
    const double ref_norm = scalar(fx, "gnorm." + name);
    double norm2 = 0.0;
    for (double v : gv) norm2 += v * v;
    const double norm = std::sqrt(norm2);
    if (ref_norm <= 1e-12 * max_ref_norm) {
      // Zero up to rounding (or no gradient at all: pose_encoder.encoder.fc is unused).
      INFO("norm " << norm << ", reference " << ref_norm << ", limit " << zero_tol * max_ref_norm);
      CHECK(norm <= zero_tol * max_ref_norm);
      ++zeros;
      continue;
    }
    const double lim = limit(fx, "gerr." + name, grad_tol, f32);
    const std::vector<double> ref_proj = testing::fixture_tensor(fx, "gproj." + name).to_vector<double>();
    REQUIRE(ref_proj.size() == 4);
    const double norm_err = std::abs(norm - ref_norm) / ref_norm;
    double sq = 0.0;
    for (uint64_t j = 0; j < 4; ++j) {
      const double d = projection(gv, 4 * index + j) - ref_proj[j];
      sq += d * d;
    }
    const double proj_err = std::sqrt(3.0 * sq / 4.0) / ref_norm;
    worst_norm = std::max(worst_norm, norm_err);
    worst_proj = std::max(worst_proj, proj_err);
    INFO("norm " << norm << " vs " << ref_norm << " (relative error " << norm_err
                 << "), projection estimate of the relative L2 error " << proj_err << ", limit " << lim);
    CHECK(norm_err <= lim);
    CHECK(proj_err <= lim);
    if (param.numel() <= kSmall) {
      REQUIRE(g.defined());
      const Tensor ref = testing::fixture_tensor(fx, "grad." + name);
      const std::vector<double> rv = ref.to_vector<double>();
      double num = 0.0, den = 0.0;
      for (size_t i = 0; i < rv.size(); ++i) {
        num += (gv[i] - rv[i]) * (gv[i] - rv[i]);
        den += rv[i] * rv[i];
      }
      const double err = std::sqrt(num / den);
      worst_small = std::max(worst_small, err);
      INFO("full gradient: relative L2 error " << err);
      CHECK(err <= lim);
      // Element-wise (max-norm) too where rounding allows: float32's worst element is several times its
      // relative L2 error, so only the float64 run checks it.
      if (f32 == 0.0) testing::require_rel_close(g, ref, grad_tol, 0.0);
      ++small;
    }
  }
  for (const auto& [name, s] : {std::pair<std::string, Tensor>{"s_det", s_det}, {"s_depth", s_depth}}) {
    INFO(name);
    REQUIRE(s.grad().defined());
    testing::require_rel_close(s.grad(), testing::fixture_tensor(fx, "grad." + name),
                               limit(fx, "gerr." + name, term_tol, f32), 0.0);
  }
  // float64 only: the parameters after one Adam step (lr 1e-4) against torch.optim.Adam's on PyTorch's
  // gradients. The first step is lr g / (|g| + eps), about lr sign(g), so float32's gradient rounding flips
  // the sign of every small element and only float64 can be compared.
  if (f32 == 0.0) {
    double worst_adam = 0.0;
    std::vector<Tensor> before;
    std::vector<train::ParamGroup> groups(1);
    groups[0].lr = 1e-4;
    for (const auto& [name, param] : params) {
      before.push_back(param.detach().clone());
      groups[0].params.push_back(param);
    }
    groups[0].params.push_back(s_det);
    groups[0].params.push_back(s_depth);
    train::Adam adam(groups);
    adam.step();
    int64_t k = 0;
    for (const auto& [name, param] : params) {
      INFO("Adam step of parameter " << k << ": " << name);
      const uint64_t index = uint64_t(k);
      const std::vector<double> d = (param.detach() - before[size_t(k++)]).contiguous().to_vector<double>();
      double norm2 = 0.0;
      for (double v : d) norm2 += v * v;
      const double norm = std::sqrt(norm2);
      if (scalar(fx, "gnorm." + name) <= 1e-12 * max_ref_norm) {  // rounding noise: a step far below lr
        CHECK(norm <= 1e-3 * 1e-4 * std::sqrt(double(d.size())));
        continue;
      }
      const std::vector<double> ref = testing::fixture_tensor(fx, "adam." + name).to_vector<double>();
      REQUIRE(ref.size() == 5);
      double sq = 0.0;
      for (uint64_t j = 0; j < 4; ++j) {
        const double e = projection(d, 4 * index + j) - ref[1 + j];
        sq += e * e;
      }
      const double err = std::max(std::abs(norm - ref[0]), std::sqrt(3.0 * sq / 4.0)) / ref[0];
      worst_adam = std::max(worst_adam, err);
      CHECK(err <= 1e-6);
    }
    for (const auto& [name, t] : {std::pair<std::string, Tensor>{"s_det", s_det}, {"s_depth", s_depth}})
      testing::require_rel_close(t.detach(), testing::fixture_tensor(fx, "adam." + name), 1e-12, 0.0);
    WARN("float64 Adam step vs torch.optim.Adam: worst relative error " << worst_adam);
  }
  WARN(core::dtype_name(dtype) << " objective vs PyTorch float64: worst term " << worst_term
                               << ", gradient norms " << worst_norm << ", projection estimate " << worst_proj
                               << ", small gradients in full " << worst_small << " over " << p
                               << " parameters (" << small << " compared in full, " << zeros
                               << " zero to rounding)");
}

}  // namespace

TEST_CASE("objective: DepthMOT training objective and every gradient match PyTorch (float32)",
          "[objective]") {
  // Float32 is far from the 1e-4 one would like, on both sides: PyTorch float32 is itself up to 4e-2
  // (relative L2) away from float64 on the backbone gradients (training-mode BatchNorm over 12 values per
  // channel at level5), and our float32 gradients of the depth decoder are ~1.5e-3 away where PyTorch's
  // are 1e-5 .. 4e-4 (our float32 reductions over the 12288 full-resolution pixels accumulate less
  // accurately; the float64 test below agrees to 1e-12, so this is rounding, not a different formula).
  // Limits: terms max(3e-5, 3 x PyTorch's error), gradients max(5e-3, 3 x PyTorch's error).
  objective_step(DType::Float32, 3e-5, 5e-3, 3.0, 1e-8);
}

TEST_CASE("objective: DepthMOT training objective and every gradient match PyTorch (float64)",
          "[.][objective][objective-f64]") {
  objective_step(DType::Float64, 1e-10, 1e-8, 0.0, 1e-12);
}

TEST_CASE("objective: --no-depth and FairMOT's MotLoss weighting", "[objective]") {
  const testing::Fixture fx = testing::load_fixture("train_step");
  train::Batch batch;
  batch.images = {Tensor(), testing::fixture_tensor(fx, "batch.cur"), Tensor()};
  batch.det.hm = testing::fixture_tensor(fx, "batch.hm");
  batch.det.ind = testing::fixture_tensor(fx, "batch.ind");
  batch.det.reg_mask = testing::fixture_tensor(fx, "batch.reg_mask");
  batch.det.wh = testing::fixture_tensor(fx, "batch.wh");
  batch.det.reg = testing::fixture_tensor(fx, "batch.reg");
  batch.det.ids =
      core::from_vector(std::vector<int64_t>{0, 1, 2, 0, 0, 0, 0, 0, 3, -1, 0, 0, 0, 0, 0, 0}, {2, 8});
  const Tensor s_det = core::from_vector(std::vector<float>{-1.85f}, {1}).set_requires_grad();
  const Tensor s_id = core::from_vector(std::vector<float>{-1.05f}, {1}).set_requires_grad();
  const double e_det = std::exp(1.85), e_id = std::exp(1.05);

  // DLADepth without depth: the heads only (no neighbour frames, no K needed), det from the fixture.
  auto depthmot = seeded_depthmot();
  depthmot->train();
  train::ObjectiveOptions no_depth;
  no_depth.depth = false;
  train::ObjectiveTerms t = train::depthmot_objective(*depthmot, s_det, Tensor(), batch, no_depth);
  CHECK(!t.depth.defined());
  CHECK(t.det.item() == Approx(testing::fixture_tensor(fx, "loss.det").item()).epsilon(3e-5));
  CHECK(t.total.item() == Approx(0.5 * (e_det * t.det.item() - 1.85)).epsilon(1e-6));
  no_depth.multi_loss = train::MultiLoss::Fix;
  t = train::depthmot_objective(*depthmot, Tensor(), Tensor(), batch, no_depth);
  CHECK(t.total.item() == Approx(t.det.item()).epsilon(1e-6));

  // FairMOT DLASeg with an ID head and classifier: MotLoss's uncertainty and fix combinations.
  core::Generator gen(7);
  nn::DLASegOptions seg_options;
  seg_options.heads = {{"hm", 5}, {"wh", 4}, {"id", 16}, {"reg", 2}};
  seg_options.gen = &gen;
  nn::DLASeg seg(seg_options);
  seg.train();
  nn::Linear classifier(16, 4, true, &gen);
  train::ObjectiveOptions reid;
  reid.reid = true;
  t = train::fairmot_objective(seg, s_det, s_id, batch, reid, &classifier);
  REQUIRE(t.id.defined());
  CHECK(t.id.item() > 0.0);
  CHECK(t.total.item() ==
        Approx(0.5 * (e_det * t.det.item() + e_id * t.id.item() - 1.85 - 1.05)).epsilon(1e-5));
  CHECK(t.s_id == Approx(-1.05).epsilon(1e-6));
  t.total.backward();
  REQUIRE(s_id.grad().defined());
  CHECK(s_id.grad().item() == Approx(0.5 * (1.0 - e_id * t.id.item())).epsilon(1e-5));
  REQUIRE(classifier.weight.grad().defined());
  reid.multi_loss = train::MultiLoss::Fix;
  t = train::fairmot_objective(seg, Tensor(), Tensor(), batch, reid, &classifier);
  CHECK(t.total.item() == Approx(t.det.item() + 0.1 * t.id.item()).epsilon(1e-5));
  reid.reid = false;
  t = train::fairmot_objective(seg, Tensor(), Tensor(), batch, reid, &classifier);
  CHECK(!t.id.defined());
  CHECK(t.total.item() == Approx(t.det.item()).epsilon(1e-6));
  // Missing pieces are errors.
  CHECK_THROWS_AS(train::fairmot_objective(seg, Tensor(), Tensor(), batch, {}, nullptr),
                  std::invalid_argument);
  CHECK_THROWS_AS(train::depthmot_objective(*depthmot, s_det, s_id, batch, {}), std::invalid_argument);
}

TEST_CASE("objective: DepthMOT with --reid adds FairMOT's ID term under its own weight", "[objective]") {
  const testing::Fixture fx = testing::load_fixture("train_step");
  depth::DLADepthOptions mo;
  mo.heads = {{"hm", 5}, {"wh", 4}, {"id", 16}, {"reg", 2}};
  depth::DLADepth model(mo);
  seed_like_fixture(model);
  model.train();
  train::Batch batch = fixture_batch(fx);
  batch.det.ids =
      core::from_vector(std::vector<int64_t>{0, 1, 2, 0, 0, 0, 0, 0, 3, -1, 0, 0, 0, 0, 0, 0}, {2, 8});
  const Tensor s_det = core::full({1}, depth::kUncertaintyInitDet).set_requires_grad();
  const Tensor s_depth = core::full({1}, depth::kUncertaintyInitDepth).set_requires_grad();
  const Tensor s_id = core::full({1}, train::kUncertaintyInitId).set_requires_grad();
  core::Generator gen(3);
  nn::Linear classifier(16, 4, true, &gen);
  train::ObjectiveOptions options;
  options.depth_loss.identity_noise = false;

  const train::ObjectiveTerms plain = train::depthmot_objective(model, s_det, s_depth, batch, options);
  CHECK(!plain.id.defined());
  options.reid = true;
  const train::ObjectiveTerms with_id =
      train::depthmot_objective(model, s_det, s_depth, batch, options, s_id, &classifier);
  REQUIRE(with_id.id.defined());
  const Tensor id_head = model.forward_heads(batch.images[1]).at("id");
  const double id =
      train::id_loss(id_head, batch.det.reg_mask, batch.det.ind, batch.det.ids, classifier).item();
  CHECK(with_id.id.item() == Approx(id).epsilon(1e-5));
  CHECK(with_id.total.item() ==
        Approx(plain.total.item() + 0.5 * (std::exp(1.05) * id - 1.05)).epsilon(1e-5));
  CHECK(with_id.s_id == Approx(train::kUncertaintyInitId).epsilon(1e-6));
  CHECK(with_id.depth.item() == plain.depth.item());
  with_id.total.backward();
  REQUIRE(s_id.grad().defined());
  CHECK(s_id.grad().item() == Approx(0.5 * (1.0 - std::exp(1.05) * id)).epsilon(1e-4));
  REQUIRE(classifier.weight.grad().defined());
  for (const auto& [name, p] : model.named_parameters())
    if (name == "id.2.weight") CHECK(p.grad().defined());

  // The fixed sum adds FairMOT's 0.1 id; without the classifier there is no ID term.
  options.multi_loss = train::MultiLoss::Fix;
  const train::ObjectiveTerms fix_plain = train::depthmot_objective(model, {}, {}, batch, options);
  const train::ObjectiveTerms fix_id =
      train::depthmot_objective(model, {}, {}, batch, options, {}, &classifier);
  CHECK(!fix_plain.id.defined());
  CHECK(fix_id.total.item() == Approx(fix_plain.total.item() + 0.1 * id).epsilon(1e-5));
}

TEST_CASE("objective: options and errors", "[objective]") {
  const Tensor K = core::from_vector(std::vector<double>{50, 0, 48, 0, 120, 32, 0, 0, 1}, {1, 3, 3});
  const depth::Intrinsics cam = train::intrinsics_from_batch(K, DType::Float64);
  REQUIRE(cam.K.sizes() == core::Shape{1, 4, 4});
  const Tensor eye = core::matmul(cam.K, cam.inv_K);
  const std::vector<double> e = eye.to_vector<double>();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) CHECK(e[size_t(i * 4 + j)] == Approx(i == j ? 1.0 : 0.0).margin(1e-12));
  CHECK_THROWS_AS(train::intrinsics_from_batch(core::zeros({1, 3, 3}, DType::Float64), DType::Float64),
                  std::invalid_argument);
  CHECK_THROWS_AS(train::intrinsics_from_batch(core::zeros({3, 3}), DType::Float32), std::invalid_argument);
}
