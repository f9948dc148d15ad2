// depth/metrics.h: monodepth2's depth errors and pose ATE vs a numpy re-implementation
// (tools/fixtures/depth_metrics.py), hand cases, box masks and argument errors.
//
// Tolerance: both sides compute in float64 from the same float32 maps, so they differ only by summation
// order (numpy's pairwise sums vs our sequential ones), about 1e-15 relative; 1e-9 leaves a wide margin
// while still catching any formula difference (a wrong clamp, mean or median moves values by >= 1e-4).

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "core/core.h"
#include "depth/metrics.h"
#include "tests/fixtures.h"

using namespace depthmot;
using core::Tensor;
using depthmot::testing::fixture_tensor;

namespace {

constexpr double kRel = 1e-9;

std::vector<double> as_vector(const depth::DepthErrors& e) {
  return {e.abs_rel, e.sq_rel, e.rmse, e.rmse_log, e.a1, e.a2, e.a3};
}

void require_values(const std::vector<double>& actual, const std::vector<double>& expected,
                    double rel = kRel) {
  REQUIRE(actual.size() == expected.size());
  for (size_t i = 0; i < actual.size(); ++i) {
    INFO("value " << i << ": " << actual[i] << " vs " << expected[i]);
    REQUIRE(std::abs(actual[i] - expected[i]) <= rel * std::abs(expected[i]) + 1e-12);
  }
}

std::vector<Eigen::Matrix4d> poses_of(const Tensor& t) {
  std::vector<Eigen::Matrix4d> out;
  const std::vector<double> v = t.to_vector<double>();
  for (int64_t n = 0; n < t.size(0); ++n) {
    Eigen::Matrix4d m;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = v[static_cast<size_t>(n * 16 + r * 4 + c)];
    out.push_back(m);
  }
  return out;
}

// Plain loops instead of Eigen fixed-size products: GCC 12's AVX-512 code for those warns here.
Eigen::Matrix4d mul(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  Eigen::Matrix4d c;
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) {
      double v = 0;
      for (int j = 0; j < 4; ++j) v += a(r, j) * b(j, k);
      c(r, k) = v;
    }
  return c;
}

double max_abs_diff(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  double d = 0;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) d = std::max(d, std::abs(a(r, c) - b(r, c)));
  return d;
}

// Rodrigues' formula for the axis-angle (ax, ay, az) (angle = its norm, > 0), then the translation.
Eigen::Matrix4d pose_from(double ax, double ay, double az, double tx, double ty, double tz) {
  const double th = std::sqrt(ax * ax + ay * ay + az * az);
  const double k[3] = {ax / th, ay / th, az / th};
  const double kx[3][3] = {{0, -k[2], k[1]}, {k[2], 0, -k[0]}, {-k[1], k[0], 0}};
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      double kk = 0;
      for (int j = 0; j < 3; ++j) kk += kx[r][j] * kx[j][c];
      m(r, c) = (r == c ? 1.0 : 0.0) + std::sin(th) * kx[r][c] + (1 - std::cos(th)) * kk;
    }
  m(0, 3) = tx;
  m(1, 3) = ty;
  m(2, 3) = tz;
  return m;
}

}  // namespace

TEST_CASE("depth metrics: match monodepth2's formulas (numpy fixture)", "[depth-metrics]") {
  const auto fx = testing::load_fixture("depth_metrics/depth");
  for (const std::string key : {"d0", "d1"}) {
    INFO("case " << key);
    const std::vector<double> o = fixture_tensor(fx, key + ".options").to_vector<double>();
    depth::DepthEvalOptions opt;
    opt.min_depth = o[0];
    opt.max_depth = o[1];
    opt.median_scaling = o[2] != 0;
    opt.pred_scale = o[3];
    depth::DepthEvaluator eval(opt);
    const Tensor errors = fixture_tensor(fx, key + ".errors");
    const std::vector<double> ratios = fixture_tensor(fx, key + ".ratios").to_vector<double>();
    for (int64_t i = 0; i < errors.size(0); ++i) {
      INFO("image " << i);
      const std::string n = std::to_string(i);
      const auto mask_it = fx.find(key + ".mask" + n);
      const Tensor mask = mask_it == fx.end() ? Tensor() : mask_it->second;
      const depth::ImageDepthErrors r =
          eval.add(fixture_tensor(fx, key + ".gt" + n), fixture_tensor(fx, key + ".pred" + n), mask);
      REQUIRE(r.valid_pixels > 0);
      require_values(as_vector(r.errors), errors.select(0, i).to_vector<double>());
      require_values({r.ratio}, {ratios[static_cast<size_t>(i)]});
    }
    CHECK(eval.num_images() == errors.size(0));
    CHECK(eval.skipped() == 0);
    require_values(as_vector(eval.mean()), fixture_tensor(fx, key + ".mean").to_vector<double>());
    require_values({eval.ratio_median(), eval.ratio_std()},
                   fixture_tensor(fx, key + ".ratio_stats").to_vector<double>());
  }
}

TEST_CASE("depth metrics: perfect and constant-factor predictions", "[depth-metrics]") {
  const Tensor gt = core::rand({1, 7, 9}).mul_(30).add_(core::full({1, 7, 9}, 1.0));
  gt.set({0, 2, 3}, 0);    // invalid: below min_depth
  gt.set({0, 4, 5}, 120);  // invalid: above max_depth
  depth::DepthEvalOptions no_median;
  no_median.median_scaling = false;
  const depth::ImageDepthErrors perfect = depth::depth_errors(gt, gt.clone(), no_median);
  CHECK(perfect.valid_pixels == 7 * 9 - 2);
  CHECK(perfect.ratio == 1.0);
  for (double v :
       {perfect.errors.abs_rel, perfect.errors.sq_rel, perfect.errors.rmse, perfect.errors.rmse_log})
    CHECK(v == Approx(0).margin(1e-12));
  CHECK(perfect.errors.a1 == 1.0);
  CHECK(perfect.errors.a3 == 1.0);

  // 0.05 x the truth: perfect after median scaling, off without it.
  const Tensor scaled = gt.clone().mul_(0.05);
  const depth::ImageDepthErrors med = depth::depth_errors(gt, scaled);
  CHECK(med.ratio == Approx(20.0).epsilon(1e-6));
  CHECK(med.errors.abs_rel == Approx(0).margin(1e-6));
  CHECK(med.errors.rmse == Approx(0).margin(1e-5));
  CHECK(med.errors.a1 == 1.0);
  const depth::ImageDepthErrors raw = depth::depth_errors(gt, scaled, no_median);
  CHECK(raw.errors.abs_rel == Approx(0.95).epsilon(1e-6));
  CHECK(raw.errors.a3 == 0.0);
  // The same with a fixed scale instead of the median.
  no_median.pred_scale = 20;
  CHECK(depth::depth_errors(gt.squeeze(0), scaled.squeeze(0), no_median).errors.abs_rel ==
        Approx(0).margin(1e-6));
}

TEST_CASE("depth metrics: no valid pixel, evaluator skipping and errors", "[depth-metrics]") {
  const Tensor gt = core::zeros({4, 5});
  const depth::ImageDepthErrors none = depth::depth_errors(gt, core::ones({4, 5}));
  CHECK(none.valid_pixels == 0);
  CHECK(std::isnan(none.errors.abs_rel));
  CHECK(std::isnan(none.ratio));
  depth::DepthEvaluator eval;
  eval.add(gt, core::ones({4, 5}));
  CHECK(eval.skipped() == 1);
  CHECK(eval.num_images() == 0);
  CHECK(std::isnan(eval.mean().rmse));
  const Tensor good = core::full({4, 5}, 3.0);
  eval.add(good, core::full({4, 5}, 1.5));
  CHECK(eval.num_images() == 1);
  CHECK(eval.ratio_median() == Approx(2.0));
  CHECK(eval.ratio_std() == Approx(0).margin(1e-12));

  try {
    depth::depth_errors(good, core::ones({4, 6}));
    FAIL("expected a throw");
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    CHECK(msg.find("[depth_errors]") != std::string::npos);
    CHECK(msg.find("[4, 5]") != std::string::npos);
    CHECK(msg.find("[4, 6]") != std::string::npos);
  }
  CHECK_THROWS_AS(depth::depth_errors(good, good, {}, core::ones({5, 4})), std::invalid_argument);
  CHECK_THROWS_AS(depth::depth_errors(good, core::ones({4, 5}, core::DType::Int64)), std::invalid_argument);
  CHECK_THROWS_AS(depth::depth_errors(good, core::zeros({4, 5})), std::invalid_argument);  // median 0
  depth::DepthEvalOptions bad;
  bad.min_depth = 10;
  bad.max_depth = 5;
  CHECK_THROWS_AS(depth::depth_errors(good, good, bad), std::invalid_argument);
}

TEST_CASE("depth metrics: box and box-bottom masks", "[depth-metrics]") {
  // Box x 1.5 .. 4.2, y 0.7 .. 3.9 -> columns 1..4, rows 0..3; a second box hanging off the bottom right.
  const std::vector<depth::PixelBox> boxes{{1.5, 0.7, 2.7, 3.2}, {6.2, 4.0, 5.0, 9.0}};
  const Tensor m = depth::box_mask(boxes, 6, 8);
  REQUIRE(m.dtype() == core::DType::Bool);
  int64_t count = 0;
  for (int64_t y = 0; y < 6; ++y)
    for (int64_t x = 0; x < 8; ++x) {
      const bool in1 = x >= 1 && x <= 4 && y >= 0 && y <= 3, in2 = x >= 6 && y >= 4;
      INFO("pixel " << x << ", " << y);
      CHECK((m.at({y, x}) != 0) == (in1 || in2));
      count += m.at({y, x}) != 0;
    }
  CHECK(count == 16 + 4);
  const Tensor b = depth::box_bottom_mask(boxes, 6, 8, 2);
  for (int64_t y = 0; y < 6; ++y)
    for (int64_t x = 0; x < 8; ++x) {
      const bool in1 = x >= 1 && x <= 4 && (y == 2 || y == 3), in2 = x >= 6 && (y == 4 || y == 5);
      INFO("pixel " << x << ", " << y);
      CHECK((b.at({y, x}) != 0) == (in1 || in2));
    }
  // Bottom row only, a box above the image and an empty box cover nothing more.
  const Tensor r1 = depth::box_bottom_mask({{1.5, 0.7, 2.7, 3.2}, {0, -9, 3, 4}, {2, 2, 0, 3}}, 6, 8);
  double total = 0;
  for (double v : r1.to_vector<double>()) total += v;
  CHECK(total == 4);
  CHECK(r1.at({3, 1}) != 0);
  CHECK_THROWS_AS(depth::box_bottom_mask(boxes, 6, 8, 0), std::invalid_argument);
  // Restricting the errors to the box bottoms.
  const Tensor gt = core::full({6, 8}, 10.0), pred = core::full({6, 8}, 10.0);
  pred.set({3, 2}, 20.0);
  depth::DepthEvalOptions o;
  o.median_scaling = false;
  const auto e = depth::depth_errors(gt, pred, o, r1);
  CHECK(e.valid_pixels == 4);
  CHECK(e.errors.abs_rel == Approx(0.25));
  CHECK(e.errors.a1 == Approx(0.75));
}

TEST_CASE("pose metrics: ATE and rotation errors match monodepth2's formulas (numpy fixture)",
          "[depth-metrics]") {
  const auto fx = testing::load_fixture("depth_metrics/pose");
  const auto gt = poses_of(fixture_tensor(fx, "p0.gt"));
  const auto pred = poses_of(fixture_tensor(fx, "p0.pred"));
  const std::vector<double> ates = fixture_tensor(fx, "p0.ates").to_vector<double>();
  const std::vector<double> stats = fixture_tensor(fx, "p0.ate_stats").to_vector<double>();
  const std::vector<double> rot = fixture_tensor(fx, "p0.rot_deg").to_vector<double>();

  const depth::PoseErrors abs = depth::pose_errors(gt, pred);
  require_values(abs.ates, ates);
  require_values(abs.scales, fixture_tensor(fx, "p0.scales").to_vector<double>());
  require_values({abs.ate_mean, abs.ate_std}, {stats[0], stats[1]});
  require_values(abs.rot_errors_deg, rot);
  require_values({abs.rot_mean_deg, abs.rot_median_deg},
                 fixture_tensor(fx, "p0.rot_stats").to_vector<double>());
  CHECK(abs.scales[0] > 2.0);  // the prediction is at 0.37 scale

  // The same from relative predictions in either convention.
  const depth::PoseErrors next = depth::pose_errors_relative(
      gt, poses_of(fixture_tensor(fx, "p0.pred_rel_next")), depth::RelativePose::kNextInCurrent);
  require_values(next.ates, ates);
  require_values(next.rot_errors_deg, rot);
  const depth::PoseErrors c2n = depth::pose_errors_relative(
      gt, poses_of(fixture_tensor(fx, "p0.pred_rel_c2n")), depth::RelativePose::kCurrentToNext);
  require_values(c2n.ates, ates);

  depth::PoseEvalOptions rms;
  rms.norm = depth::AteNorm::kRmse;
  const depth::PoseErrors r = depth::pose_errors(gt, pred, rms);
  require_values(r.ates, fixture_tensor(fx, "p0.ates_rmse").to_vector<double>());
  require_values({r.ate_mean, r.ate_std}, {stats[2], stats[3]});

  depth::PoseEvalOptions full;
  full.include_short_tail = false;
  const depth::PoseErrors f = depth::pose_errors(gt, pred, full);
  REQUIRE(f.ates.size() == gt.size() - 4);
  require_values(f.ates, std::vector<double>(ates.begin(), ates.begin() + static_cast<long>(f.ates.size())));
}

TEST_CASE("pose metrics: scaled trajectory, chaining and errors", "[depth-metrics]") {
  std::vector<Eigen::Matrix4d> gt{pose_from(0.1, -0.2, 0.3, 1, 2, 3)};
  for (int t = 0; t < 7; ++t)
    gt.push_back(mul(gt.back(), pose_from(0.02, 0.05 * t + 0.01, -0.01, 0.3, -0.1, 1.0 + 0.1 * t)));
  // The same motion at 0.25 scale in another world frame.
  std::vector<Eigen::Matrix4d> rel = depth::relative_poses(gt);
  for (auto& t : rel)
    for (int r = 0; r < 3; ++r) t(r, 3) *= 0.25;
  std::vector<Eigen::Matrix4d> pred = depth::chain_relative_poses(rel);
  REQUIRE(pred.size() == gt.size());
  CHECK(max_abs_diff(pred[0], Eigen::Matrix4d::Identity()) == 0);
  for (auto& p : pred) p = mul(pose_from(-0.4, 0.2, 0.1, 5, 0, -2), p);
  const depth::PoseErrors e = depth::pose_errors(gt, pred);
  REQUIRE(e.ates.size() == gt.size() - 1);
  for (size_t i = 0; i < e.ates.size(); ++i) {
    CHECK(e.ates[i] == Approx(0).margin(1e-12));
    CHECK(e.scales[i] == Approx(4.0).epsilon(1e-12));
  }
  CHECK(e.rot_mean_deg == Approx(0).margin(1e-5));

  // Chaining round trip in the current-to-next convention.
  const auto c2n = depth::relative_poses(gt, depth::RelativePose::kCurrentToNext);
  const auto back = depth::chain_relative_poses(c2n, depth::RelativePose::kCurrentToNext);
  for (size_t t = 0; t < gt.size(); ++t) CHECK(max_abs_diff(mul(gt[0], back[t]), gt[t]) < 1e-9);

  // A 10 degree rotation error on one step.
  std::vector<Eigen::Matrix4d> rel_bad = depth::relative_poses(gt);
  rel_bad[2] = mul(rel_bad[2], pose_from(0, 0, 10.0 * 3.14159265358979323846 / 180.0, 0, 0, 0));
  const depth::PoseErrors eb = depth::pose_errors_relative(gt, rel_bad, depth::RelativePose::kNextInCurrent);
  CHECK(eb.rot_errors_deg[2] == Approx(10.0).epsilon(1e-9));
  CHECK(eb.rot_median_deg == Approx(0).margin(1e-5));

  double s = 0;
  CHECK(depth::snippet_ate({{0, 0, 0}, {2, 0, 0}}, {{1, 1, 1}, {2, 1, 1}}, depth::AteNorm::kMonodepth2, &s) ==
        Approx(0).margin(1e-12));
  CHECK(s == Approx(2.0));
  try {
    depth::pose_errors(gt, std::vector<Eigen::Matrix4d>(gt.begin(), gt.end() - 1));
    FAIL("expected a throw");
  } catch (const std::invalid_argument& ex) {
    CHECK(std::string(ex.what()).find("[pose_errors]") != std::string::npos);
  }
  std::vector<Eigen::Matrix4d> broken = gt;
  broken[3](3, 0) = 0.5;
  CHECK_THROWS_AS(depth::pose_errors(gt, broken), std::invalid_argument);
  CHECK_THROWS_AS(depth::pose_errors_relative(gt, rel, depth::RelativePose::kNextInCurrent, {1}),
                  std::invalid_argument);
  CHECK_THROWS_AS(depth::snippet_ate({}, {}), std::invalid_argument);
}
