// Tests of the tracker building blocks (trackers.md section 0): boxes, IoU, LAP, Kalman filters.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "tracker/box.h"
#include "tracker/kalman.h"
#include "tracker/lap.h"

using namespace depthmot::tracker;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

void require_vec_close(const Eigen::VectorXd& got, const std::vector<double>& want, double rel = 1e-12) {
  REQUIRE(got.size() == static_cast<Eigen::Index>(want.size()));
  for (size_t i = 0; i < want.size(); ++i) {
    INFO("index " << i << " got " << got[static_cast<Eigen::Index>(i)] << " want " << want[i]);
    REQUIRE(std::abs(got[static_cast<Eigen::Index>(i)] - want[i]) <= rel * std::max(1.0, std::abs(want[i])));
  }
}

// Plain-loop max |a - b| (avoids Eigen's AVX-512 reductions, which trip a GCC 12 false-positive warning).
double max_abs_diff(const KfCov& a, const KfCov& b) {
  double m = 0;
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) m = std::max(m, std::abs(a(i, j) - b(i, j)));
  return m;
}

// Validity of a LapResult and its objective sum(c_ij - limit) (or sum c_ij when limit is infinite).
double check_lap_result(const Eigen::MatrixXd& c, double limit, const LapResult& res) {
  REQUIRE(res.x.size() == static_cast<size_t>(c.rows()));
  REQUIRE(res.y.size() == static_cast<size_t>(c.cols()));
  double obj = 0, total = 0;
  int matched = 0;
  for (int i = 0; i < c.rows(); ++i) {
    if (res.x[i] < 0) continue;
    REQUIRE(res.x[i] < c.cols());
    REQUIRE(res.y[res.x[i]] == i);
    const double v = c(i, res.x[i]);
    REQUIRE(std::isfinite(v));
    if (std::isfinite(limit)) REQUIRE(v < limit);
    obj += std::isfinite(limit) ? v - limit : v;
    total += v;
    ++matched;
  }
  int matched_cols = 0;
  for (int j = 0; j < c.cols(); ++j)
    if (res.y[j] >= 0) {
      REQUIRE(res.x[res.y[j]] == j);
      ++matched_cols;
    }
  REQUIRE(matched == matched_cols);
  REQUIRE(res.cost == Approx(total).margin(1e-12));
  return obj;
}

}  // namespace

TEST_CASE("tracker Box conversions round-trip", "[tracker]") {
  const Box b = Box::from_tlbr(Eigen::Vector4d(10.5, 20, 60.25, 140));
  REQUIRE(b.tlwh() == Eigen::Vector4d(10.5, 20, 49.75, 120));
  REQUIRE(b.tlbr() == Eigen::Vector4d(10.5, 20, 60.25, 140));
  REQUIRE(b.xywh() == Eigen::Vector4d(10.5 + 49.75 / 2, 80, 49.75, 120));
  const Eigen::Vector4d xyah = b.xyah();
  REQUIRE(xyah == Eigen::Vector4d(10.5 + 49.75 / 2, 80, 49.75 / 120, 120));
  REQUIRE(Box::from_xywh(b.xywh()).tlwh() == b.tlwh());  // exact: halves of representable values
  const Box back = Box::from_xyah(xyah);
  for (int i = 0; i < 4; ++i) REQUIRE(back.tlwh()[i] == Approx(b.tlwh()[i]).epsilon(1e-14));
  REQUIRE(Box::from_tlwh(1, 2, 3, 4).tlbr() == Eigen::Vector4d(1, 2, 4, 6));
  REQUIRE(Box::from_tlwh(Eigen::Vector4d(1, 2, 3, 4)).xyah() == Eigen::Vector4d(2.5, 4, 0.75, 4));
}

TEST_CASE("tracker IoU matches hand-computed values in both conventions", "[tracker]") {
  // tlbr boxes: a = [0,9]^2, b = [5,14]^2, c touches a in the column x = 9, d is disjoint.
  const std::vector<Box> a = {Box::from_tlbr({0, 0, 9, 9})};
  const std::vector<Box> others = {Box::from_tlbr({5, 5, 14, 14}), Box::from_tlbr({9, 0, 18, 9}),
                                   Box::from_tlbr({10, 0, 19, 9})};
  const Eigen::MatrixXd p1 = iou_matrix(a, others, true);
  const Eigen::MatrixXd c0 = iou_matrix(a, others, false);
  REQUIRE(p1.rows() == 1);
  REQUIRE(p1.cols() == 3);
  // +1: areas 10*10, intersection 5*5 -> 25/175; touching column: 1*10 -> 10/190; disjoint -> 0.
  REQUIRE(p1(0, 0) == 25.0 / 175.0);
  REQUIRE(p1(0, 1) == 10.0 / 190.0);
  REQUIRE(p1(0, 2) == 0.0);
  // Continuous: areas 81, intersection 16 -> 16/146; touching -> 0.
  REQUIRE(c0(0, 0) == 16.0 / 146.0);
  REQUIRE(c0(0, 1) == 0.0);
  REQUIRE(c0(0, 2) == 0.0);

  // trackers.md 0.2: 50x120 boxes shifted by 2 px differ in the 3rd decimal.
  const std::vector<Box> s1 = {Box::from_tlwh(0, 0, 50, 120)}, s2 = {Box::from_tlwh(2, 0, 50, 120)};
  REQUIRE(iou_matrix(s1, s2, true)(0, 0) == 5929.0 / 6413.0);   // 49*121 / (2*51*121 - 49*121)
  REQUIRE(iou_matrix(s1, s2, false)(0, 0) == 5760.0 / 6240.0);  // 48*120 / (2*6000 - 5760)
  const Eigen::MatrixXd dist = iou_distance(s1, s2);
  REQUIRE(dist(0, 0) == 1 - 5929.0 / 6413.0);

  // Empty inputs give empty matrices of the right shape.
  REQUIRE(iou_matrix({}, others, true).rows() == 0);
  REQUIRE(iou_matrix({}, others, true).cols() == 3);
  REQUIRE(iou_distance(a, {}).cols() == 0);
  REQUIRE_THROWS_AS(iou_matrix_tlbr(Eigen::MatrixXd::Zero(2, 3), Eigen::MatrixXd::Zero(1, 4), true),
                    std::invalid_argument);
}

TEST_CASE("tracker fuse_score multiplies IoU similarity by the detection score", "[tracker]") {
  Eigen::MatrixXd cost(2, 2);
  cost << 0.2, 0.5, 1.0, 0.0;
  const Eigen::MatrixXd f = fuse_score(cost, Eigen::Vector2d(0.9, 0.5));
  REQUIRE(f(0, 0) == 1 - (1 - 0.2) * 0.9);
  REQUIRE(f(0, 1) == 1 - (1 - 0.5) * 0.5);
  REQUIRE(f(1, 0) == 1.0);
  REQUIRE(f(1, 1) == 0.5);
  REQUIRE(fuse_score(Eigen::MatrixXd(0, 3), Eigen::VectorXd(3)).size() == 0);
  REQUIRE_THROWS_AS(fuse_score(cost, Eigen::VectorXd(3)), std::invalid_argument);
}

TEST_CASE("tracker lapjv threshold acts inside the optimisation", "[tracker]") {
  // trackers.md 0.3: lap returns only (0,0); Hungarian then filter <= 0.8 would give (0,1),(1,0).
  Eigen::MatrixXd c(2, 2);
  c << 0.1, 0.79, 0.79, 2.0;
  const Assignment a = linear_assignment(c, 0.8);
  REQUIRE(a.matches == std::vector<std::pair<int, int>>{{0, 0}});
  REQUIRE(a.unmatched_rows == std::vector<int>{1});
  REQUIRE(a.unmatched_cols == std::vector<int>{1});
  const auto hung = linear_sum_assignment(c);
  REQUIRE(hung == std::vector<std::pair<int, int>>{{0, 1}, {1, 0}});
  int kept = 0;
  for (const auto& [i, j] : hung) kept += c(i, j) <= 0.8;
  REQUIRE(kept == 2);

  const LapResult r = lapjv(c, 0.8);
  REQUIRE(r.x == std::vector<int>{0, -1});
  REQUIRE(r.y == std::vector<int>{0, -1});
  REQUIRE(r.cost == 0.1);
  // Without a limit the optimal complete assignment is returned.
  const LapResult u = lapjv(c);
  REQUIRE(u.x == std::vector<int>{1, 0});
  REQUIRE(u.cost == Approx(1.58));
}

TEST_CASE("tracker lapjv edge cases: empty, all above the limit, inf, rectangular", "[tracker]") {
  for (const auto& [r, cc] : std::vector<std::pair<int, int>>{{0, 0}, {0, 3}, {3, 0}}) {
    const Assignment a = linear_assignment(Eigen::MatrixXd(r, cc), 0.8);
    REQUIRE(a.matches.empty());
    REQUIRE(a.unmatched_rows.size() == static_cast<size_t>(r));
    REQUIRE(a.unmatched_cols.size() == static_cast<size_t>(cc));
    for (int i = 0; i < r; ++i) REQUIRE(a.unmatched_rows[i] == i);
  }
  const Assignment none = linear_assignment(Eigen::MatrixXd::Constant(3, 4, 0.9), 0.8);
  REQUIRE(none.matches.empty());
  REQUIRE(none.unmatched_rows == std::vector<int>{0, 1, 2});
  REQUIRE(none.unmatched_cols == std::vector<int>{0, 1, 2, 3});

  Eigen::MatrixXd c(3, 2);
  c << kInf, 0.3, 0.2, kInf, 1e9, 0.1;
  const Assignment a = linear_assignment(c, 0.5);
  REQUIRE(a.matches == std::vector<std::pair<int, int>>{{1, 0}, {2, 1}});
  REQUIRE(a.unmatched_rows == std::vector<int>{0});
  REQUIRE(a.unmatched_cols.empty());
  // Unlimited with inf entries: avoided when possible.
  const LapResult u = lapjv(c);
  REQUIRE(u.x == std::vector<int>{-1, 0, 1});

  REQUIRE_THROWS_AS(lapjv(Eigen::MatrixXd::Zero(2, 3), kInf, false), std::invalid_argument);
  Eigen::MatrixXd bad = Eigen::MatrixXd::Zero(2, 2);
  bad(0, 1) = std::nan("");
  REQUIRE_THROWS_AS(lapjv(bad, 0.5), std::invalid_argument);
}

TEST_CASE("tracker lapjv equals brute force on random small matrices", "[tracker]") {
  const std::vector<double> limits = {0.3, 0.5, 0.8, 1.5, kInf};
  int checked = 0;
  for (unsigned seed = 0; seed < 600; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> dim(0, 6), kind(0, 9);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    const int r = dim(rng), c = dim(rng);
    const double limit = limits[seed % limits.size()];
    const int style = static_cast<int>(seed / limits.size()) % 3;  // 0 continuous, 1 ties on a grid, 2 + inf
    Eigen::MatrixXd m(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) {
        // Grid k/10 + 0.03 has many equal entries but none equal to a limit.
        double v = style == 1 ? std::floor(uni(rng) * 10) / 10 + 0.03 : uni(rng) * 1.2;
        if (style == 2 && std::isfinite(limit)) {
          const int k = kind(rng);
          if (k == 0) v = kInf;
          if (k == 1) v = 1e6;
        }
        m(i, j) = v;
      }
    INFO("seed " << seed << " shape " << r << "x" << c << " limit " << limit);
    const LapResult res = lapjv(m, limit);
    const double obj = check_lap_result(m, limit, res);
    const double best = brute_force_assignment_objective(m, limit);
    REQUIRE(obj == Approx(best).margin(1e-9));
    if (!std::isfinite(limit)) {
      int matched = 0;
      for (int x : res.x) matched += x >= 0;
      REQUIRE(matched == std::min(r, c));
    }
    // linear_assignment mirrors lapjv with sorted unmatched lists.
    const Assignment a = linear_assignment(m, std::isfinite(limit) ? limit : 1e300);
    for (size_t k = 1; k < a.unmatched_rows.size(); ++k)
      REQUIRE(a.unmatched_rows[k - 1] < a.unmatched_rows[k]);
    for (size_t k = 1; k < a.unmatched_cols.size(); ++k)
      REQUIRE(a.unmatched_cols[k - 1] < a.unmatched_cols[k]);
    REQUIRE(a.matches.size() + a.unmatched_rows.size() == static_cast<size_t>(r));
    REQUIRE(a.matches.size() + a.unmatched_cols.size() == static_cast<size_t>(c));
    ++checked;
  }
  REQUIRE(checked == 600);
}

// Expected Kalman numbers below come from tools/fixtures/tracker_kalman_ref.py (numpy 1.24), which implements
// the official kalman_filter.py formulas literally: m = r_[z0, 0]; P = diag(square(std_P0));
// predict: m = m @ F.T; P = multi_dot((F, P, F.T)) + diag(square(std_Q(m_before)));
// update: S = P[:4,:4] + diag(square(std_R(m))); K = solve(S, (P @ H.T).T).T; m += (z1 - m[:4]) @ K.T;
// P -= multi_dot((K, S, K.T)); then predict again; gating: L = cholesky(S[:d,:d]),
// sum(solve(L, (meas[:, :d] - m[:d]).T)**2, axis=0) with d = 4 and d = 2.
// ByteTrack: z0 = (100, 200, 0.5, 120), z1 = (103, 198, 0.52, 118);
// BoT-SORT: z0 = (100, 200, 60, 120), z1 = (103, 198, 62, 118).

TEST_CASE("tracker max_weight_matching equals the full assignment on sparse random weights", "[tracker]") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 200; ++trial) {
    const int r = 1 + trial % 9, c = 1 + (trial * 7) % 11;
    const double density = 0.1 + 0.8 * u(rng);
    Eigen::MatrixXd w = Eigen::MatrixXd::Zero(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j)
        if (u(rng) < density) w(i, j) = trial % 3 == 0 ? std::floor(4 * u(rng)) : u(rng);
    const auto fast = max_weight_matching(w);
    double fast_total = 0, full_total = 0;
    std::vector<int> used_rows(r, 0), used_cols(c, 0);
    for (const auto& [i, j] : fast) {
      CHECK(w(i, j) > 0);
      CHECK(++used_rows[i] == 1);
      CHECK(++used_cols[j] == 1);
      fast_total += w(i, j);
    }
    for (size_t k = 1; k < fast.size(); ++k) CHECK(fast[k - 1].first < fast[k].first);
    for (const auto& [i, j] : linear_sum_assignment(-w)) full_total += w(i, j);
    INFO("trial " << trial);
    CHECK(fast_total == Approx(full_total).margin(1e-12));
    // The edge-list form gives the same pairs (tie choices included), whatever the edge order.
    std::vector<WeightedEdge> edges;
    for (int j = c - 1; j >= 0; --j)
      for (int i = 0; i < r; ++i)
        if (w(i, j) != 0 || trial % 5 == 0) edges.push_back({i, j, w(i, j)});
    CHECK(max_weight_matching(r, c, edges) == fast);
  }
  CHECK(max_weight_matching(2, 3, {}).empty());
  CHECK_THROWS_WITH(max_weight_matching(2, 3, {{2, 0, 1.0}}), Catch::Contains("[max_weight_matching]"));
  CHECK_THROWS_WITH(max_weight_matching(2, 3, {{0, 0, std::nan("")}}), Catch::Contains("NaN"));
  CHECK(max_weight_matching(Eigen::MatrixXd::Zero(3, 0)).empty());
  CHECK(max_weight_matching(Eigen::MatrixXd::Zero(2, 2)).empty());
  Eigen::MatrixXd bad = Eigen::MatrixXd::Zero(1, 1);
  bad(0, 0) = std::nan("");
  CHECK_THROWS_WITH(max_weight_matching(bad), Catch::Contains("[max_weight_matching]"));
}

TEST_CASE("tracker ByteTrackKalman initiate/predict/update match the numpy reference", "[tracker]") {
  const ByteTrackKalman kf;
  KfMean m;
  KfCov p;
  kf.initiate(KfMeasurement(100, 200, 0.5, 120), m, p);
  // Hand: P0 std = (h/10, h/10, 1e-2, h/10, h/16, h/16, 1e-5, h/16) with h = 120.
  require_vec_close(m, {100, 200, 0.5, 120, 0, 0, 0, 0});
  require_vec_close(p.diagonal(), {144, 144, 1e-4, 144, 56.25, 56.25, 1e-10, 56.25});
  REQUIRE(max_abs_diff(p, KfCov(p.diagonal().asDiagonal())) == 0);

  // One predict by hand: x std 12 -> var 144 + 56.25 + (120/20)^2 = 236.25; cross x-vx = 56.25.
  KfMean m1 = m;
  KfCov p1 = p;
  kf.predict(m1, p1);
  REQUIRE(p1(0, 0) == Approx(144 + 56.25 + 36).epsilon(1e-15));
  REQUIRE(p1(0, 4) == 56.25);
  REQUIRE(p1(4, 4) == Approx(56.25 + 0.75 * 0.75).epsilon(1e-15));

  kf.update(m1, p1, KfMeasurement(103, 198, 0.52, 118));
  kf.predict(m1, p1);
  require_vec_close(
      m1,
      {1.0322314049586777e+02, 1.9785123966942149e+02, 5.0039215725105723e-01, 1.1785123966942149e+02,
       6.1983471074380170e-01, -4.1322314049586778e-01, 1.9607842945021166e-10, -4.1322314049586778e-01},
      1e-11);
  require_vec_close(p1.row(0).transpose(), {126.27250956218839, 0, 0, 0, 52.628615702479344, 0, 0, 0});
  require_vec_close(p1.row(3).transpose(), {0, 0, 0, 126.27250956218839, 0, 0, 0, 52.628615702479344});
  require_vec_close(p1.row(6).transpose(), {0, 0, 2.9803921374471367e-10, 0, 0, 0, 2.9999999901960791e-10, 0},
                    1e-9);

  Eigen::MatrixXd meas(2, 4);
  meas << 105, 197, 0.5, 121, 90, 210, 0.4, 100;
  require_vec_close(kf.gating_distance(m1, p1, meas), {0.08571044100278606, 4.961058066504699}, 1e-10);
  require_vec_close(kf.gating_distance(m1, p1, meas, true), {0.02411157852083409, 2.0028213928107377}, 1e-10);
}

TEST_CASE("tracker BotSortKalman initiate/predict/update match the numpy reference", "[tracker]") {
  const BotSortKalman kf;
  KfMean m;
  KfCov p;
  kf.initiate(KfMeasurement(100, 200, 60, 120), m, p);
  // Hand: P0 std = (w/10, h/10, w/10, h/10, w/16, h/16, w/16, h/16) with w = 60, h = 120.
  require_vec_close(p.diagonal(), {36, 144, 36, 144, 14.0625, 56.25, 14.0625, 56.25});
  kf.predict(m, p);
  kf.update(m, p, KfMeasurement(103, 198, 62, 118));
  kf.predict(m, p);
  require_vec_close(m,
                    {103.22314049586777, 197.8512396694215, 62.14876033057851, 117.85123966942149,
                     0.6198347107438017, -0.4132231404958678, 0.4132231404958678, -0.4132231404958678},
                    1e-11);
  require_vec_close(p.row(0).transpose(), {32.354766793593335, 0, 0, 0, 13.157153925619836, 0, 0, 0});
  require_vec_close(p.row(3).transpose(), {0, 0, 0, 126.27250956218839, 0, 0, 0, 52.628615702479344});
  require_vec_close(p.row(6).transpose(), {0, 0, 13.157153925619834, 0, 0, 0, 11.446527783706715, 0});
  Eigen::MatrixXd meas(2, 4);
  meas << 105, 197, 60, 121, 90, 210, 40, 100;
  require_vec_close(kf.gating_distance(m, p, meas), {0.2511413326100186, 18.735298379584023}, 1e-10);
  require_vec_close(kf.gating_distance(m, p, meas, true), {0.07965338643380779, 5.078798207461087}, 1e-10);
}

TEST_CASE("tracker Kalman multi_predict equals repeated predict", "[tracker]") {
  const ByteTrackKalman byte;
  const BotSortKalman bot;
  for (const KalmanFilterBase* kf :
       {static_cast<const KalmanFilterBase*>(&byte), static_cast<const KalmanFilterBase*>(&bot)}) {
    std::vector<KfMean> means(3);
    std::vector<KfCov> covs(3);
    kf->initiate(KfMeasurement(10, 20, 0.4, 50), means[0], covs[0]);
    kf->initiate(KfMeasurement(300, 120, 30, 80), means[1], covs[1]);
    kf->initiate(KfMeasurement(50, 60, 12, 33), means[2], covs[2]);
    kf->update(means[2], covs[2], KfMeasurement(51, 59, 12.5, 34));  // non-diagonal covariance
    means[1][7] = 0.5;
    std::vector<KfMean> ref_m = means;
    std::vector<KfCov> ref_c = covs;
    for (size_t i = 0; i < 3; ++i) kf->predict(ref_m[i], ref_c[i]);
    kf->multi_predict(means, covs);
    for (size_t i = 0; i < 3; ++i) {
      REQUIRE(means[i] == ref_m[i]);
      // numpy groups the sums differently in multi_predict; identical up to rounding.
      REQUIRE(max_abs_diff(covs[i], ref_c[i]) <= 1e-12 * max_abs_diff(ref_c[i], KfCov::Zero()));
      if (i < 2) REQUIRE(covs[i] == ref_c[i]);  // diagonal input: a single addition per entry, exact
    }
    std::vector<KfMean> empty_m;
    std::vector<KfCov> empty_c;
    kf->multi_predict(empty_m, empty_c);
    REQUIRE(empty_m.empty());
    std::vector<KfCov> wrong(1);
    REQUIRE_THROWS_AS(kf->multi_predict(means, wrong), std::invalid_argument);
  }
}

TEST_CASE("tracker Kalman gating distance of a known case and chi2inv95", "[tracker]") {
  const ByteTrackKalman kf;
  KfMean m;
  KfCov p;
  kf.initiate(KfMeasurement(100, 200, 0.5, 120), m, p);
  // Projected covariance is diagonal: S = diag(144 + 36, 144 + 36, 1e-4 + 1e-2, 144 + 36).
  KfMeasurement pm;
  KfMeasCov s;
  kf.project(m, p, pm, s);
  REQUIRE(s(0, 0) == 180.0);
  REQUIRE(s(2, 2) == Approx(0.0101).epsilon(1e-14));
  const double sx = std::sqrt(180.0);
  Eigen::MatrixXd meas(3, 4);
  meas << 100 + sx, 200, 0.5, 120,                  // 1 sigma in x -> 1
      100 + 2 * sx, 200 - 3 * sx, 0.5, 120,         // -> 4 + 9
      100, 200, 0.5 + std::sqrt(0.0101), 120 + sx;  // -> 1 + 1, but 0 with only_position
  require_vec_close(kf.gating_distance(m, p, meas), {1, 13, 2}, 1e-12);
  require_vec_close(kf.gating_distance(m, p, meas, true), {1, 13, 0}, 1e-12);
  require_vec_close(kf.gating_distance(m, p, meas, false, GatingMetric::kGaussian),
                    {180, 13 * 180, 0.0101 + 180}, 1e-12);
  REQUIRE(chi2inv95(4) == 9.4877);
  REQUIRE(chi2inv95(2) == 5.9915);
  REQUIRE(chi2inv95(9) == 16.919);
  REQUIRE_THROWS_AS(chi2inv95(10), std::invalid_argument);
}
