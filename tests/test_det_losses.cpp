#include <catch2/catch.hpp>
// FairMOT's detection / ID losses (train/losses.h) and targets (train/targets.h) against PyTorch / numpy
// fixtures written by tools/fixtures/det_losses.py.

#include <cmath>
#include <string>
#include <vector>

#include "core/core.h"
#include "tests/fixtures.h"
#include "tests/gradcheck.h"
#include "train/losses.h"
#include "train/targets.h"

using namespace depthmot;
using core::DType;
using core::Tensor;
using testing::fixture_tensor;
using testing::require_close;

namespace {

Tensor leaf(const Tensor& t, DType dtype = DType::Float64) {
  Tensor out = t.to(dtype).clone().detach();
  out.set_requires_grad(true);
  return out;
}

// A small float64 heatmap target with two exact peaks (positives) and gaussian falloff.
Tensor small_heatmap(int64_t b, int64_t c, int64_t h, int64_t w) {
  Tensor hm = core::zeros({b, c, h, w}, DType::Float32);
  train::draw_umich_gaussian(hm.select(0, 0).select(0, 0), 1, 2, 1);
  train::draw_umich_gaussian(hm.select(0, b - 1).select(0, c - 1), 3, 0, 2);
  return hm.to(DType::Float64);
}

std::vector<train::TargetBox> boxes_from_labels(const Tensor& labels) {
  std::vector<train::TargetBox> boxes;
  for (int64_t i = 0; i < labels.size(0); ++i) {
    train::TargetBox b;
    b.cls = int64_t(labels.at({i, 0}));
    b.id = int64_t(labels.at({i, 1}));
    b.cx = float(labels.at({i, 2}));
    b.cy = float(labels.at({i, 3}));
    b.w = float(labels.at({i, 4}));
    b.h = float(labels.at({i, 5}));
    boxes.push_back(b);
  }
  return boxes;
}

}  // namespace

TEST_CASE("focal_loss matches FairMOT's _neg_loss on _sigmoid logits", "[det][losses]") {
  const auto fx = testing::load_fixture("det_losses");
  for (const std::string c : {"f0", "f1"}) {  // f1: no positive at all (loss = -neg_loss)
    SECTION(c) {
      const Tensor target = fixture_tensor(fx, c + ".target");
      if (c == "f1") REQUIRE(core::sum(target == 1.0).item() == 0);
      for (DType dt : {DType::Float64, DType::Float32}) {
        const double tol = dt == DType::Float64 ? 1e-12 : 1e-5;
        Tensor logits = leaf(fixture_tensor(fx, c + ".logits"), dt);
        Tensor loss = train::focal_loss(logits, target.to(dt));
        REQUIRE(loss.dim() == 0);
        require_close(loss, fixture_tensor(fx, c + ".loss"), tol, tol);
        loss.backward();
        require_close(logits.grad(), fixture_tensor(fx, c + ".grad_logits"), tol, tol);
      }
    }
  }
}

TEST_CASE("reg_l1_loss matches FairMOT's RegL1Loss (mask expanded over C)", "[det][losses]") {
  const auto fx = testing::load_fixture("det_losses");
  for (DType dt : {DType::Float64, DType::Float32}) {
    const double tol = dt == DType::Float64 ? 1e-12 : 1e-5;
    Tensor output = leaf(fixture_tensor(fx, "r0.output"), dt);
    Tensor loss = train::reg_l1_loss(output, fixture_tensor(fx, "r0.mask"), fixture_tensor(fx, "r0.ind"),
                                     fixture_tensor(fx, "r0.target").to(dt));
    require_close(loss, fixture_tensor(fx, "r0.loss"), tol, tol);
    loss.backward();
    require_close(output.grad(), fixture_tensor(fx, "r0.grad_output"), tol, tol);
  }
}

TEST_CASE("id_loss matches MotLoss's ID branch (normalize, emb_scale, Linear, CE ignore -1)",
          "[det][losses]") {
  const auto fx = testing::load_fixture("det_losses");
  REQUIRE(train::id_emb_scale(10) == Approx(std::sqrt(2.0) * std::log(9.0)).epsilon(1e-15));
  const Tensor mask = fixture_tensor(fx, "i0.mask"), ind = fixture_tensor(fx, "i0.ind");
  const Tensor ids = fixture_tensor(fx, "i0.ids");
  SECTION("weight and bias tensors, float64 and float32") {
    for (DType dt : {DType::Float64, DType::Float32}) {
      const double tol = dt == DType::Float64 ? 1e-12 : 2e-5;
      Tensor map = leaf(fixture_tensor(fx, "i0.id_map"), dt);
      Tensor w = leaf(fixture_tensor(fx, "i0.weight"), dt), b = leaf(fixture_tensor(fx, "i0.bias"), dt);
      Tensor loss = train::id_loss(map, mask, ind, ids, w, b);
      require_close(loss, fixture_tensor(fx, "i0.loss"), tol, tol);
      loss.backward();
      require_close(map.grad(), fixture_tensor(fx, "i0.grad_id_map"), tol, tol);
      require_close(w.grad(), fixture_tensor(fx, "i0.grad_weight"), tol, tol);
      require_close(b.grad(), fixture_tensor(fx, "i0.grad_bias"), tol, tol);
    }
  }
  SECTION("nn::Linear classifier") {
    nn::Linear classifier(8, 10);
    core::NoGradGuard no_grad;
    classifier.weight.copy_(fixture_tensor(fx, "i0.weight"));
    classifier.bias.copy_(fixture_tensor(fx, "i0.bias"));
    const Tensor map = fixture_tensor(fx, "i0.id_map").to(DType::Float32);
    const Tensor loss = train::id_loss(map, mask, ind, ids, classifier);
    require_close(loss, fixture_tensor(fx, "i0.loss"), 2e-5, 2e-5);
  }
}

TEST_CASE("id_loss is 0 (not NaN) when no masked entry has an identity", "[det][losses]") {
  Tensor map = leaf(core::randn({1, 4, 3, 3}, DType::Float64));
  Tensor w = leaf(core::randn({5, 4}, DType::Float64)), b = leaf(core::zeros({5}, DType::Float64));
  const Tensor ind = core::from_vector<int64_t>({0, 4, 8}, {1, 3});
  const Tensor mask = core::from_vector<double>({1, 1, 0}, {1, 3});
  const Tensor ids = core::from_vector<int64_t>({-1, -1, 3}, {1, 3});
  Tensor loss = train::id_loss(map, mask, ind, ids, w, b);
  REQUIRE(loss.item() == 0.0);
  loss.backward();
  REQUIRE(core::max(core::abs(map.grad())).item() == 0.0);
  // An id outside [-1, nID) is an error, as in PyTorch's cross_entropy.
  REQUIRE_THROWS_WITH(train::id_loss(map, mask, ind, core::from_vector<int64_t>({5, 0, 0}, {1, 3}), w, b),
                      Catch::Contains("[id_loss] expected ids in [-1, 5)"));
}

TEST_CASE("gradcheck: focal", "[det][losses][gradcheck]") {
  const Tensor target = small_heatmap(2, 2, 4, 5);
  Tensor logits = testing::rand_leaf({2, 2, 4, 5}, -3.0, 3.0, 21);
  REQUIRE_GRADCHECK([&](const std::vector<Tensor>& in) { return train::focal_loss(in[0], target); },
                    {logits});
  const Tensor empty = core::zeros({2, 2, 4, 5}, DType::Float64);  // the num_pos == 0 branch
  REQUIRE_GRADCHECK([&](const std::vector<Tensor>& in) { return train::focal_loss(in[0], empty); }, {logits});
}

TEST_CASE("gradcheck: reg_l1", "[det][losses][gradcheck]") {
  Tensor output = testing::rand_leaf({2, 3, 4, 5}, -1.0, 1.0, 22);
  const Tensor ind = core::from_vector<int64_t>({0, 7, 19, 7, 3, 12, 12, 0}, {2, 4});  // repeats accumulate
  const Tensor mask = core::from_vector<double>({1, 1, 0, 1, 1, 1, 1, 0}, {2, 4});
  const Tensor target = core::rand({2, 4, 3}, DType::Float64) * 4.0 - 2.0;
  REQUIRE_GRADCHECK(
      [&](const std::vector<Tensor>& in) { return train::reg_l1_loss(in[0], mask, ind, target); }, {output});
}

TEST_CASE("gradcheck: id_ce", "[det][losses][gradcheck]") {
  Tensor map = testing::rand_leaf({2, 4, 3, 3}, -1.0, 1.0, 23);
  Tensor w = testing::rand_leaf({6, 4}, -0.5, 0.5, 24), b = testing::rand_leaf({6}, -0.1, 0.1, 25);
  const Tensor ind = core::from_vector<int64_t>({0, 4, 8, 2, 2, 5}, {2, 3});
  const Tensor mask = core::from_vector<double>({1, 1, 0, 1, 1, 1}, {2, 3});
  const Tensor ids = core::from_vector<int64_t>({3, -1, 2, 0, 5, 1}, {2, 3});
  REQUIRE_GRADCHECK(
      [&](const std::vector<Tensor>& in) { return train::id_loss(in[0], mask, ind, ids, in[1], in[2]); },
      {map, w, b});
}

TEST_CASE("det_loss is MotLoss's weighted sum without the uncertainty part", "[det][losses]") {
  const int64_t b = 2, h = 4, w = 5, k = 3;
  train::DetOutputs out;
  out.hm = leaf(core::randn({b, 1, h, w}, DType::Float64));
  out.wh = leaf(core::randn({b, 4, h, w}, DType::Float64));
  out.reg = leaf(core::randn({b, 2, h, w}, DType::Float64));
  out.id = leaf(core::randn({b, 4, h, w}, DType::Float64));
  train::DetBatch batch;
  batch.hm = small_heatmap(b, 1, h, w);
  batch.reg_mask = core::from_vector<double>({1, 1, 0, 1, 0, 0}, {b, k});
  batch.ind = core::from_vector<int64_t>({7, 2, 0, 18, 0, 0}, {b, k});
  batch.wh = core::rand({b, k, 4}, DType::Float64);
  batch.reg = core::rand({b, k, 2}, DType::Float64);
  batch.ids = core::from_vector<int64_t>({1, 2, 0, 0, 0, 0}, {b, k});
  const train::DetLossWeights weights;
  REQUIRE((weights.hm == 1.0 && weights.wh == 0.1 && weights.off == 1.0 && weights.id == 1.0));

  const train::DetLossParts no_id = train::det_loss(out, batch);
  REQUIRE_FALSE(no_id.id.defined());
  const double hm = train::focal_loss(out.hm, batch.hm).item();
  const double wh = train::reg_l1_loss(out.wh, batch.reg_mask, batch.ind, batch.wh).item();
  const double off = train::reg_l1_loss(out.reg, batch.reg_mask, batch.ind, batch.reg).item();
  CHECK(no_id.hm.item() == hm);
  CHECK(no_id.wh.item() == wh);
  CHECK(no_id.off.item() == off);
  CHECK(no_id.det.item() == Approx(hm + 0.1 * wh + off).epsilon(1e-14));
  CHECK(no_id.total.item() == no_id.det.item());

  nn::Linear classifier(4, 7);
  classifier.weight = leaf(classifier.weight);
  classifier.bias = leaf(classifier.bias);
  const train::DetLossParts parts = train::det_loss(out, batch, {1.0, 0.1, 1.0, 0.5}, &classifier);
  REQUIRE(parts.id.defined());
  const double id = train::id_loss(out.id, batch.reg_mask, batch.ind, batch.ids, classifier).item();
  CHECK(parts.id.item() == Approx(id).epsilon(1e-14));
  CHECK(parts.total.item() == Approx(parts.det.item() + 0.5 * id).epsilon(1e-14));
  parts.total.backward();
  for (const Tensor& t : {out.hm, out.wh, out.reg, out.id, classifier.weight})
    CHECK(core::max(core::abs(t.grad())).item() > 0);
}

TEST_CASE("det losses reject bad shapes and dtypes", "[det][losses]") {
  const Tensor x = core::zeros({1, 2, 3, 4}, DType::Float64);
  REQUIRE_THROWS_WITH(train::focal_loss(x, core::zeros({1, 2, 3, 5}, DType::Float64)),
                      Catch::StartsWith("[focal_loss] expected target [1, 2, 3, 4]"));
  REQUIRE_THROWS_WITH(train::focal_loss(core::zeros({2, 3, 4}), core::zeros({2, 3, 4})),
                      Catch::StartsWith("[focal_loss] expected hm_logits [B, C, H, W], got"));
  REQUIRE_THROWS_WITH(train::focal_loss(x, core::zeros({1, 2, 3, 4}, DType::Float32)),
                      Catch::StartsWith("[focal_loss] expected target of dtype"));
  const Tensor ind = core::zeros({1, 3}, DType::Int64), mask = core::ones({1, 3}, DType::Float64);
  REQUIRE_THROWS_WITH(train::reg_l1_loss(x, mask, ind, core::zeros({1, 3, 3}, DType::Float64)),
                      Catch::StartsWith("[reg_l1_loss] expected target [B, K, C] = [1, 3, 2], got"));
  REQUIRE_THROWS_WITH(train::reg_l1_loss(x, mask, core::zeros({1, 3}, DType::Float64), mask),
                      Catch::StartsWith("[reg_l1_loss] expected ind Int64 [B, K]"));
  REQUIRE_THROWS_WITH(train::reg_l1_loss(x, core::ones({1, 4}), ind, core::zeros({1, 3, 2}, DType::Float64)),
                      Catch::StartsWith("[reg_l1_loss] expected mask [1, 3] like ind"));
  REQUIRE_THROWS_AS(train::reg_l1_loss(x, mask, core::full({1, 3}, 12.0, DType::Int64),
                                       core::zeros({1, 3, 2}, DType::Float64)),
                    std::invalid_argument);  // index outside H * W
  REQUIRE_THROWS_WITH(train::id_loss(x, mask, ind, ind, core::zeros({5, 3}, DType::Float64), Tensor()),
                      Catch::StartsWith("[id_loss] expected cls_weight [nID, D] with D = 2"));
}

TEST_CASE("gaussian_radius matches CenterNet bit for bit, gaussian2d to 1 ulp", "[det][targets]") {
  const auto fx = testing::load_fixture("det_targets");
  const Tensor hw = fixture_tensor(fx, "radius.hw");
  for (int64_t i = 0; i < hw.size(0); ++i) {
    INFO("h " << hw.at({i, 0}) << " w " << hw.at({i, 1}));
    CHECK(train::gaussian_radius(hw.at({i, 0}), hw.at({i, 1})) == fixture_tensor(fx, "radius.r").at({i}));
    CHECK(train::gaussian_radius(hw.at({i, 0}), hw.at({i, 1}), 0.5) ==
          fixture_tensor(fx, "radius.r05").at({i}));
  }
  const std::vector<double> g = train::gaussian2d(7, 7.0 / 6.0);
  // numpy's SIMD exp and glibc's may differ in the last bit of a double; the float32 heatmaps built from
  // these values match exactly (next test).
  require_close(core::from_vector(g, {7, 7}), fixture_tensor(fx, "gauss.r3"), 1e-15, 0);
}

TEST_CASE("build_targets matches FairMOT's JointDataset target code", "[det][targets]") {
  const auto fx = testing::load_fixture("det_targets");
  for (int i = 0; i < 5; ++i) {
    const std::string c = std::string("t").append(std::to_string(i));
    SECTION(c) {
      const std::vector<int64_t> p = fixture_tensor(fx, c + ".params").to_vector<int64_t>();
      const Tensor labels = fixture_tensor(fx, c + ".labels");
      const auto t =
          train::build_targets(boxes_from_labels(labels), p[0], p[1], p[2], p[3], p[4] != 0, false);
      require_close(t.hm, fixture_tensor(fx, c + ".hm"), 0, 0);
      require_close(t.ind, fixture_tensor(fx, c + ".ind"), 0, 0);
      require_close(t.reg_mask, fixture_tensor(fx, c + ".reg_mask"), 0, 0);
      require_close(t.wh, fixture_tensor(fx, c + ".wh"), 0, 0);
      require_close(t.reg, fixture_tensor(fx, c + ".reg"), 0, 0);
      require_close(t.ids, fixture_tensor(fx, c + ".ids"), 0, 0);
      CHECK(t.dropped == std::max<int64_t>(0, labels.size(0) - p[3]));
      if (i == 2) CHECK(t.dropped == 3);  // 8 boxes, K = 5
    }
  }
}

TEST_CASE("build_targets drops boxes beyond max_objs and counts them", "[det][targets]") {
  std::vector<train::TargetBox> boxes;
  for (int i = 0; i < 10; ++i) boxes.push_back({0, i, 1.5f + float(i), 2.25f, 2.0f, 3.0f});
  const auto t = train::build_targets(boxes, 1, 6, 16, 3, true, false);
  CHECK(t.dropped == 7);
  CHECK(t.reg_mask.to_vector<float>() == std::vector<float>{1, 1, 1});
  CHECK(t.ids.to_vector<int64_t>() == std::vector<int64_t>{0, 1, 2});
  CHECK(t.ind.to_vector<int64_t>() == std::vector<int64_t>{2 * 16 + 1, 2 * 16 + 2, 2 * 16 + 3});
  CHECK(t.hm.at({0, 2, 4}) == 0.0f);  // box 3's center was not drawn
  CHECK(t.wh.to_vector<float>() == std::vector<float>{1, 1.5f, 1, 1.5f, 1, 1.5f, 1, 1.5f, 1, 1.5f, 1, 1.5f});
  CHECK(t.reg.at({0, 0}) == 0.5f);
  CHECK(t.reg.at({0, 1}) == 0.25f);
  const auto none = train::build_targets(boxes, 1, 6, 16, 0, false, false);
  CHECK(none.dropped == 10);
  CHECK(none.wh.sizes() == core::Shape{0, 2});
  CHECK(core::sum(none.hm).item() == 0.0);
  REQUIRE_THROWS_WITH(train::build_targets({{2, 0, 1, 1, 1, 1}}, 2, 6, 16, 4),
                      Catch::StartsWith("[build_targets] expected box classes in [0, 2), got 2"));
}

TEST_CASE("collate_targets stacks images into the batch det_loss reads", "[det][targets]") {
  const std::vector<train::TargetBox> a{{0, 3, 2.5f, 1.5f, 2.0f, 2.0f}}, b{{1, -1, 6.2f, 3.7f, 4.0f, 3.0f}};
  const auto ta = train::build_targets(a, 2, 5, 8, 4), tb = train::build_targets(b, 2, 5, 8, 4);
  const train::DetBatch batch = train::collate_targets({ta, tb});
  CHECK(batch.hm.sizes() == core::Shape{2, 2, 5, 8});
  CHECK(batch.wh.sizes() == core::Shape{2, 4, 4});
  CHECK(batch.ind.to_vector<int64_t>() == std::vector<int64_t>{1 * 8 + 2, 0, 0, 0, 3 * 8 + 6, 0, 0, 0});
  CHECK(batch.ids.at({1, 0}) == -1);
  CHECK(batch.hm.at({1, 1, 3, 6}) == 1.0);
  train::DetOutputs out;
  out.hm = core::zeros({2, 2, 5, 8});
  out.wh = core::zeros({2, 4, 5, 8});
  out.reg = core::zeros({2, 2, 5, 8});
  const train::DetLossParts parts = train::det_loss(out, batch);
  CHECK(std::isfinite(parts.total.item()));
  const auto other = train::build_targets(a, 2, 5, 9, 4);
  REQUIRE_THROWS_WITH(train::collate_targets({ta, other}),
                      Catch::StartsWith("[collate_targets] expected hm"));
}
