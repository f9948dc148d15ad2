// SORT baseline (tracker/sort.h): Kalman arithmetic, association rule, life cycle and the golden comparison
// with the official abewley/sort code (fixtures from tools/sort_golden.py).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "tracker/sort.h"

using namespace depthmot::tracker;

namespace {

Detection det(double x1, double y1, double w, double h, double score = 0.9, int cls = 0) {
  Detection d;
  d.box = Box::from_tlwh(x1, y1, w, h);
  d.score = score;
  d.cls = cls;
  return d;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string tok;
  while (std::getline(ss, tok, sep)) out.push_back(tok);
  return out;
}

std::vector<std::vector<double>> read_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<double> r;
    for (const std::string& t : split(line, ',')) r.push_back(std::strtod(t.c_str(), nullptr));
    rows.push_back(r);
  }
  return rows;
}

}  // namespace

TEST_CASE("SORT Kalman filter reproduces filterpy arithmetic on a hand case", "[sort][tracker]") {
  const Eigen::Vector4d z = SortKalman::z_from_tlbr(Eigen::Vector4d(10, 20, 30, 60));
  CHECK(z[0] == 20);
  CHECK(z[1] == 40);
  CHECK(z[2] == 800);
  CHECK(z[3] == 0.5);
  SortState x;
  SortCov P;
  SortKalman::initiate(z, x, P);
  CHECK(P(0, 0) == 10);
  CHECK(P(4, 4) == 1e4);
  CHECK(SortKalman::Q()(6, 6) == 0.01 * 0.01);

  SortKalman::predict(x, P);
  CHECK(x.head<4>() == z);
  CHECK(P(0, 0) == 10011);  // 10 + 1e4 + Q 1
  CHECK(P(0, 4) == 1e4);
  CHECK(P(4, 4) == 1e4 + 0.01);
  CHECK(P(3, 3) == 11);  // r has no velocity
  CHECK(P(2, 6) == 1e4);

  SortKalman::update(x, P, Eigen::Vector4d(22, 40, 800, 0.5));
  // Scalar Kalman gain per (position, velocity) pair: K = P / (P + R).
  CHECK(x[0] == Approx(20 + 2 * 10011.0 / 10012.0).epsilon(1e-14));
  CHECK(x[4] == Approx(2 * 1e4 / 10012.0).epsilon(1e-14));
  CHECK(x[1] == 40);
  // Joseph form equals (I - K H) P for the optimal gain.
  CHECK(P(0, 0) == Approx(10011.0 / 10012.0).epsilon(1e-12));
  CHECK(P(4, 4) == Approx(1e4 + 0.01 - 1e8 / 10012.0).epsilon(1e-12));
  CHECK(P(0, 4) == Approx(1e4 / 10012.0).epsilon(1e-12));
  CHECK(P(2, 2) == Approx(10011.0 * 10 / 10021.0).epsilon(1e-12));
  CHECK(P(3, 3) == Approx(11.0 * 10 / 21.0).epsilon(1e-12));
  CHECK((P - P.transpose()).cwiseAbs().maxCoeff() < 1e-9);

  const Eigen::Vector4d b = SortKalman::tlbr_from_state(x);
  CHECK(b[2] - b[0] == Approx(20).epsilon(1e-12));
  CHECK(b[3] - b[1] == Approx(40).epsilon(1e-12));
}

TEST_CASE("SORT track predict resets a scale velocity that would make the area non-positive",
          "[sort][tracker]") {
  SortTrack t;
  SortKalman::initiate(Eigen::Vector4d(50, 50, 100, 1), t.x, t.P);
  t.x[6] = -150;
  t.time_since_update = 1;
  t.hit_streak = 4;
  t.predict();
  CHECK(t.x[6] == 0);
  CHECK(t.x[2] == 100);
  CHECK(t.age == 1);
  CHECK(t.hit_streak == 0);  // a miss resets the streak
  CHECK(t.time_since_update == 2);
}

TEST_CASE("SORT association takes the unique-candidate shortcut or the full LAP", "[sort][tracker]") {
  SECTION("shortcut when every row and column has at most one IoU above the threshold") {
    Eigen::MatrixXd iou(2, 3);
    iou << 0.8, 0.1, 0.0, 0.05, 0.0, 0.6;
    const SortAssociation a = sort_associate(iou, 0.3);
    CHECK(a.used_shortcut);
    CHECK(a.matches == std::vector<std::pair<int, int>>{{0, 0}, {1, 2}});
    CHECK(a.unmatched_dets.empty());
    CHECK(a.unmatched_trks == std::vector<int>{1});
  }
  SECTION("LAP maximises total IoU where a greedy choice would not") {
    Eigen::MatrixXd iou(2, 2);
    iou << 0.5, 0.4, 0.45, 0.1;
    const SortAssociation a = sort_associate(iou, 0.3);
    CHECK_FALSE(a.used_shortcut);
    CHECK(a.matches == std::vector<std::pair<int, int>>{{0, 1}, {1, 0}});
  }
  SECTION("post-filter rejects LAP pairs below the threshold, appended after the non-candidates") {
    Eigen::MatrixXd iou(3, 2);
    iou << 0.0, 0.01, 0.9, 0.5, 0.25, 0.0;
    const SortAssociation a = sort_associate(iou, 0.3);
    CHECK_FALSE(a.used_shortcut);
    CHECK(a.matches == std::vector<std::pair<int, int>>{{1, 0}});
    CHECK(a.unmatched_dets == std::vector<int>{2, 0});
    CHECK(a.unmatched_trks == std::vector<int>{1});
  }
  SECTION("IoU equal to the threshold goes through the LAP and is kept") {
    Eigen::MatrixXd iou(1, 1);
    iou << 0.3;
    const SortAssociation a = sort_associate(iou, 0.3);
    CHECK_FALSE(a.used_shortcut);
    CHECK(a.matches == std::vector<std::pair<int, int>>{{0, 0}});
  }
  SECTION("empty matrices match nothing") {
    const SortAssociation a = sort_associate(Eigen::MatrixXd(0, 2), 0.3);
    CHECK(a.matches.empty());
    CHECK(a.unmatched_trks == std::vector<int>{0, 1});
  }
}

TEST_CASE("SORT hides a track after a miss until its streak reaches min_hits", "[sort][tracker]") {
  SortTracker tracker;                       // max_age 1, min_hits 3
  std::map<int, std::vector<int>> reported;  // frame -> ids
  for (int f = 1; f <= 12; ++f) {
    std::vector<Detection> dets;
    if (f != 6) dets.push_back(det(100 + 3 * f, 50, 40, 100, 0.5 + 0.01 * f, 2));
    if (f >= 5) dets.push_back(det(400, 300 - 2 * f, 50, 120, 0.7, 1));
    const std::vector<TrackOutput> out = tracker.update(dets);
    for (const TrackOutput& o : out) {
      reported[f].push_back(o.track_id);
      REQUIRE(o.det_index >= 0);
      CHECK(o.score == dets[static_cast<size_t>(o.det_index)].score);
      CHECK(o.cls == dets[static_cast<size_t>(o.det_index)].cls);
      CHECK(std::abs(o.box.x1 - dets[static_cast<size_t>(o.det_index)].box.x1) < 5);
    }
  }
  // Track 1: frames 1-3 (start of sequence), 4-5 (streak >= 3), missed on 6, hidden on 7-8, back on 9.
  // Track 2 (born on frame 5): first reported on its 4th consecutive detection, frame 8; ids in reverse
  // creation order.
  for (int f : {1, 2, 3, 4, 5}) CHECK(reported[f] == std::vector<int>{1});
  for (int f : {6, 7}) CHECK(reported[f].empty());
  CHECK(reported[8] == std::vector<int>{2});
  for (int f : {9, 10, 11, 12}) CHECK(reported[f] == std::vector<int>{2, 1});
  CHECK(tracker.last_id() == 2);
}

TEST_CASE("SORT deletes a track after more than max_age missed frames", "[sort][tracker]") {
  for (int max_age : {1, 2}) {
    SortTracker tracker(SortConfig{max_age, 3, 0.3});
    int last_out_id = 0;
    for (int f = 1; f <= 12; ++f) {
      std::vector<Detection> dets;
      if (f != 5 && f != 6) dets.push_back(det(100 + 2 * f, 80, 40, 100));
      const std::vector<TrackOutput> out = tracker.update(dets);
      if (f == 5) CHECK(tracker.tracks().size() == 1);
      if (f == 6) CHECK(tracker.tracks().size() == (max_age == 1 ? 0u : 1u));
      if (!out.empty()) last_out_id = out.back().track_id;
    }
    CHECK(last_out_id == (max_age == 1 ? 2 : 1));
  }
}

TEST_CASE("SORT drops tracks with a NaN prediction and validates its input", "[sort][tracker]") {
  SortTracker tracker;
  // A zero-width box gives s = r = 0, so the predicted height is 0 / 0 = NaN.
  tracker.update({det(10, 10, 0, 20), det(100, 100, 30, 60)});
  CHECK(tracker.tracks().size() == 2);
  const std::vector<TrackOutput> out = tracker.update({});
  CHECK(out.empty());
  REQUIRE(tracker.tracks().size() == 1);
  CHECK(tracker.tracks()[0].track_id == 2);
  CHECK(tracker.frame_count() == 2);
  CHECK_THROWS_AS(tracker.update({det(NAN, 1, 2, 3)}), std::invalid_argument);
  CHECK_THROWS_AS(SortTracker(SortConfig{-1, 3, 0.3}), std::invalid_argument);
}

TEST_CASE("SORT matches the official sort.py on synthetic sequences", "[sort][tracker][golden]") {
  const std::string dir = std::string(DEPTHMOT_FIXTURE_DIR) + "/tracker_sort/";
  std::ifstream manifest(dir + "manifest.txt");
  REQUIRE(manifest);
  std::string name;
  int max_age = 0, min_hits = 0;
  double thr = 0;
  int sequences = 0, shortcut_frames = 0, lap_frames = 0;
  size_t rows_compared = 0;
  double max_diff = 0;
  while (manifest >> name >> max_age >> min_hits >> thr) {
    INFO("sequence " << name);
    ++sequences;
    const auto det_rows = read_csv(dir + name + ".det.txt");
    const auto exp_rows = read_csv(dir + name + ".expected.txt");
    int last_frame = 0;
    std::map<int, std::vector<Detection>> dets;
    for (const auto& r : det_rows) {
      REQUIRE(r.size() == 10);
      const int f = static_cast<int>(r[0]);
      dets[f].push_back(det(r[2], r[3], r[4], r[5], r[6]));
      last_frame = std::max(last_frame, f);
    }
    std::map<int, std::vector<std::vector<double>>> expected;
    for (const auto& r : exp_rows) expected[static_cast<int>(r[0])].push_back(r);

    SortTracker tracker(SortConfig{max_age, min_hits, thr});
    for (int f = 1; f <= last_frame; ++f) {
      INFO("frame " << f);
      const std::vector<TrackOutput> out = tracker.update(dets[f]);
      if (tracker.tracks().size() > 0 && !dets[f].empty())
        ++(tracker.last_used_shortcut() ? shortcut_frames : lap_frames);
      const auto& exp = expected[f];
      REQUIRE(out.size() == exp.size());
      for (size_t i = 0; i < out.size(); ++i) {
        CHECK(out[i].track_id == static_cast<int>(exp[i][1]));
        const Eigen::Vector4d got = out[i].box.tlwh();
        for (int k = 0; k < 4; ++k) max_diff = std::max(max_diff, std::abs(got[k] - exp[i][2 + k]));
        ++rows_compared;
      }
    }
  }
  CHECK(sequences == 5);
  CHECK(rows_compared > 800);
  CHECK(shortcut_frames > 0);
  CHECK(lap_frames > 0);
  WARN("SORT golden: " << rows_compared << " rows, max |box difference| = " << max_diff
                       << ", shortcut frames " << shortcut_frames << ", LAP frames " << lap_frames);
  CHECK(max_diff < 1e-6);
}
