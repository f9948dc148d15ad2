// Depth cascade (SparseTrack DCM), DepthMOT's tracker configuration and camera-motion compensation
// (trackers.md sections 3.2, 5.2-5.3 and 6).
#include <catch2/catch.hpp>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <vector>

#include "tracker/byte_tracker.h"
#include "tracker/cascade.h"
#include "tracker/cmc.h"
#include "tracker/lap.h"

using namespace depthmot::tracker;

namespace {

Detection det(double x1, double y1, double w, double h, double score, double depth = 0) {
  Detection d;
  d.box = Box::from_tlwh(x1, y1, w, h);
  d.score = score;
  d.depth = depth;
  return d;
}

std::vector<double> pseudo_depths(const std::vector<double>& bottoms) {
  std::vector<double> keys;
  for (double y2 : bottoms) keys.push_back(2000 - y2);
  return keys;
}

// Track id reported for the detection with input index i (0 if none).
int id_of_detection(const std::vector<TrackOutput>& out, int i) {
  for (const auto& t : out)
    if (t.det_index == i) return t.track_id;
  return 0;
}

}  // namespace

TEST_CASE("depth_levels reproduces SparseTrack's partition", "[tracker][cascade]") {
  using Levels = std::vector<std::vector<int>>;
  // trackers.md 5.2 examples (bottoms y2 -> pseudo-depth 2000 - y2, near first).
  CHECK(depth_levels(pseudo_depths({500, 510, 600, 700, 1000}), 3) == Levels{{4}, {3}, {0, 1, 2}});
  CHECK(depth_levels(pseudo_depths({500, 501}), 3) == Levels{{1}, {0}});
  const Levels eight = depth_levels(pseudo_depths({300, 1000}), 8);
  REQUIRE(eight.size() == 8);
  CHECK(eight.front() == std::vector<int>{1});
  CHECK(eight.back() == std::vector<int>{0});
  for (size_t k = 1; k + 1 < eight.size(); ++k) CHECK(eight[k].empty());
  CHECK(depth_levels({7, 7, 7}, 4) == Levels{{0, 1, 2}});
  CHECK(depth_levels({3, 1, 2}, 1) == Levels{{0, 1, 2}});
  CHECK(depth_levels({}, 3).empty());
  CHECK_THROWS_WITH(depth_levels({1, std::nan("")}, 2), Catch::Contains("[depth_levels]"));
  CHECK_THROWS_WITH(depth_levels({1, 2}, 0), Catch::Contains("levels >= 1"));
}

TEST_CASE("depth_cascade_match with one level is ByteTrack's linear assignment", "[tracker][cascade]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 200), s(20, 60), sc(0.2, 1);
  for (int trial = 0; trial < 50; ++trial) {
    CascadeInput in;
    const int nt = trial % 7, nd = (trial * 3) % 8;
    for (int i = 0; i < nt; ++i) {
      in.track_boxes.push_back(Box::from_tlwh(u(rng), u(rng), s(rng), s(rng)));
      in.track_keys.push_back(u(rng));
    }
    in.det_scores.resize(nd);
    for (int j = 0; j < nd; ++j) {
      in.det_boxes.push_back(Box::from_tlwh(u(rng), u(rng), s(rng), s(rng)));
      in.det_keys.push_back(u(rng));
      in.det_scores[j] = sc(rng);
    }
    const bool fuse = trial % 2 == 0;
    const CascadeResult r = depth_cascade_match(in, 1, 0.8, fuse);
    Eigen::MatrixXd cost = iou_distance(in.track_boxes, in.det_boxes, true);
    if (fuse) cost = fuse_score(cost, in.det_scores);
    const Assignment a = linear_assignment(cost, 0.8);
    INFO("trial " << trial);
    CHECK(r.matches == a.matches);
    if (nt > 0) {
      CHECK(r.unmatched_tracks == a.unmatched_rows);
      CHECK(r.unmatched_dets == a.unmatched_cols);
    } else {
      CHECK(r.unmatched_dets.size() == static_cast<size_t>(nd));
    }
  }
}

TEST_CASE("depth_cascade_match sets aside the far levels of the larger set", "[tracker][cascade]") {
  // Three tracks at three depths, one detection (one level): only the nearest track level is a candidate,
  // even though the detection overlaps the far track perfectly (trackers.md 5.3 consequences).
  CascadeInput in;
  in.track_boxes = {Box::from_tlwh(0, 0, 50, 50), Box::from_tlwh(300, 0, 50, 50),
                    Box::from_tlwh(600, 0, 50, 50)};
  in.track_keys = {10, 20, 30};
  in.det_boxes = {Box::from_tlwh(600, 0, 50, 50)};
  in.det_keys = {30};
  in.det_scores = Eigen::VectorXd::Ones(1);
  const CascadeResult r = depth_cascade_match(in, 3, 0.8, false);
  CHECK(r.matches.empty());
  CHECK(r.unmatched_dets == std::vector<int>{0});
  CHECK(r.unmatched_tracks == std::vector<int>{0, 1, 2});  // level-0 leftover, then the set-aside levels
  // A detection at the near level is matched there, leftovers carried on.
  in.det_boxes = {Box::from_tlwh(2, 0, 50, 50), Box::from_tlwh(302, 0, 50, 50)};
  in.det_keys = {10, 20};
  in.det_scores = Eigen::VectorXd::Ones(2);
  const CascadeResult r2 = depth_cascade_match(in, 3, 0.8, false);
  CHECK(r2.matches == std::vector<std::pair<int, int>>{{0, 0}, {1, 1}});
  CHECK(r2.unmatched_tracks == std::vector<int>{2});
  CHECK(r2.unmatched_dets.empty());
  in.det_keys = {10};
  CHECK_THROWS_WITH(depth_cascade_match(in, 3, 0.8, false), Catch::Contains("[depth_cascade_match]"));
}

TEST_CASE("DepthMOT configuration: score sets, births and limits of update_depth", "[tracker][depthmot]") {
  const ByteTrackConfig c = ByteTrackConfig::depthmot(0.4);
  CHECK(c.match_thresh == 0.75);
  CHECK(c.second_thresh == 0.3);
  CHECK(c.unconfirmed_thresh == 0.8);
  CHECK_FALSE(c.fuse_score);
  CHECK(c.kalman == KalmanKind::kXywhDepthMot);
  ByteTracker tracker(c);
  CHECK(tracker.det_thresh() == 0.4);
  // Frame 1: s == 0.4 is a low detection (no track), s just above it is born and activated at once.
  auto out = tracker.update({det(0, 0, 40, 80, 0.4), det(200, 0, 40, 80, 0.41)});
  REQUIRE(out.size() == 1);
  CHECK(out[0].det_index == 1);
  // A low detection at exactly conf_thres keeps the track alive through stage 2 (0.1 < s <= conf).
  out = tracker.update({det(201, 0, 40, 80, 0.4)});
  REQUIRE(out.size() == 1);
  CHECK(out[0].track_id == 1);
  CHECK(out[0].det_index == 0);
  // The state is (cx, cy, w, h): the posterior width stays near the measured 40.
  CHECK(tracker.tracked_stracks()[0]->layout == StateLayout::kXywh);
  CHECK(tracker.tracked_stracks()[0]->mean[2] == Approx(40).margin(0.5));
}

TEST_CASE("DepthMOT's prediction quirk: xyah process noise on the xywh state", "[tracker][depthmot]") {
  ByteTrackConfig quirk = ByteTrackConfig::depthmot(), exact = quirk;
  exact.kalman = KalmanKind::kXywh;
  const ByteTrackKalman xyah;
  const BotSortKalman xywh;
  for (const auto& [config, predictor] :
       {std::pair<ByteTrackConfig, const KalmanFilterBase*>{quirk, &xyah},
        std::pair<ByteTrackConfig, const KalmanFilterBase*>{exact, &xywh}}) {
    ByteTracker tracker(config);
    tracker.update({det(0, 0, 40, 80, 0.9)});
    tracker.update({det(2, 0, 40, 80, 0.9)});
    KfMean m = tracker.tracked_stracks()[0]->mean;
    KfCov p = tracker.tracked_stracks()[0]->covariance;
    predictor->predict(m, p);
    tracker.update({});  // unmatched: the track keeps its prediction and becomes lost
    REQUIRE(tracker.lost_stracks().size() == 1);
    const STrack& t = *tracker.lost_stracks()[0];
    double worst = 0;
    for (int i = 0; i < 8; ++i) {
      worst = std::max(worst, std::abs(t.mean[i] - m[i]));
      for (int j = 0; j < 8; ++j) worst = std::max(worst, std::abs(t.covariance(i, j) - p(i, j)));
    }
    CHECK(worst < 1e-9);
  }
}

TEST_CASE("depth cascade keeps the ids of two overlapping objects that plain IoU matching swaps",
          "[tracker][cascade]") {
  // A (near, disparity 800) and B (far, disparity 200) overlap heavily; on frame 6 a noisy frame puts each
  // detection closer to the other object's track than to its own, so the IoU-optimal assignment swaps them.
  auto frame = [](int f) {
    if (f < 6)
      return std::vector<Detection>{det(100, 100, 50, 100, 0.9, 800), det(130, 100, 50, 100, 0.9, 200)};
    return std::vector<Detection>{det(120, 100, 50, 100, 0.9, 800), det(110, 100, 50, 100, 0.9, 200)};
  };
  auto run = [&](int levels, DepthSource source) {
    ByteTrackConfig c = ByteTrackConfig::depthmot();
    c.depth_levels = levels;
    c.depth_source = source;
    ByteTracker tracker(c);
    std::vector<TrackOutput> out;
    for (int f = 1; f <= 6; ++f) out = tracker.update(frame(f), FrameContext{});
    return std::pair{id_of_detection(out, 0), id_of_detection(out, 1)};
  };
  const auto plain = run(1, DepthSource::kDisparity);
  CHECK(plain == std::pair{2, 1});  // swapped
  const auto cascaded = run(2, DepthSource::kDisparity);
  CHECK(cascaded == std::pair{1, 2});
  // Mean depth instead of disparity (larger = farther) with the same geometry.
  auto run_depth = [&] {
    ByteTrackConfig c = ByteTrackConfig::depthmot();
    c.depth_levels = 2;
    c.depth_source = DepthSource::kDepth;
    ByteTracker tracker(c);
    std::vector<TrackOutput> out;
    for (int f = 1; f <= 6; ++f) {
      auto dets = frame(f);
      for (auto& d : dets) d.depth = 1000.0 / d.depth;
      out = tracker.update(dets);
    }
    return std::pair{id_of_detection(out, 0), id_of_detection(out, 1)};
  };
  CHECK(run_depth() == std::pair{1, 2});
  // Without depth values the cascade cannot run.
  ByteTrackConfig c = ByteTrackConfig::depthmot();
  c.depth_levels = 2;
  ByteTracker tracker(c);
  Detection d = det(0, 0, 10, 10, 0.9);
  d.depth = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(tracker.update({d, det(50, 0, 10, 10, 0.9, 3)}), Catch::Contains("finite depth"));
}

TEST_CASE("pseudo-depth cascade (SparseTrack) separates objects by their bottom edge", "[tracker][cascade]") {
  // A is nearer (bottom edge lower in the image) than B; same swap geometry as above, vertically offset.
  auto frame = [](int f) {
    if (f < 6) return std::vector<Detection>{det(100, 120, 50, 100, 0.9), det(130, 100, 50, 100, 0.9)};
    return std::vector<Detection>{det(120, 120, 50, 100, 0.9), det(110, 100, 50, 100, 0.9)};
  };
  auto run = [&](int levels) {
    ByteTrackConfig c = ByteTrackConfig::bytetrack();
    c.fuse_score = false;
    c.depth_levels = levels;
    c.depth_source = DepthSource::kPseudo;
    ByteTracker tracker(c);
    std::vector<TrackOutput> out;
    FrameContext ctx;
    ctx.image_height = 480;
    for (int f = 1; f <= 6; ++f) out = tracker.update(frame(f), ctx);
    return std::pair{id_of_detection(out, 0), id_of_detection(out, 1)};
  };
  CHECK(run(1) == std::pair{2, 1});
  CHECK(run(2) == std::pair{1, 2});
}

TEST_CASE("apply_affine is BoT-SORT's multi_gmc on the xywh state", "[tracker][cmc]") {
  Affine2x3 H;
  H << 0.99, -0.05, 12, 0.05, 0.99, -7;
  KfMean mean;
  mean << 100, 50, 40, 80, 1, 2, 0.1, 0.2;
  KfCov cov = KfCov::Identity();
  cov(0, 5) = cov(5, 0) = 0.3;
  KfMean m = mean;
  KfCov p = cov;
  apply_affine(H, StateLayout::kXywh, m, p);
  // Reference with plain loops: mean' = M mean + t, P' = M P M^T, M = kron(I4, A).
  auto m_at = [&](int i, int j) { return i / 2 == j / 2 ? H(i % 2, j % 2) : 0.0; };
  double worst_mean = 0, worst_cov = 0;
  for (int i = 0; i < 8; ++i) {
    double e = i < 2 ? H(i, 2) : 0.0;
    for (int j = 0; j < 8; ++j) e += m_at(i, j) * mean[j];
    worst_mean = std::max(worst_mean, std::abs(m[i] - e));
    for (int j = 0; j < 8; ++j) {
      double c = 0;
      for (int a = 0; a < 8; ++a)
        for (int b = 0; b < 8; ++b) c += m_at(i, a) * cov(a, b) * m_at(j, b);
      worst_cov = std::max(worst_cov, std::abs(p(i, j) - c));
    }
  }
  CHECK(worst_mean < 1e-12);
  CHECK(worst_cov < 1e-12);
  // xyah: the centre moves affinely, the aspect ratio is kept and the height scales with sqrt(det A).
  KfMean m2;
  m2 << 100, 50, 0.5, 80, 1, 2, 0, 0.2;
  KfCov p2 = KfCov::Identity();
  apply_affine(H, StateLayout::kXyah, m2, p2);
  CHECK(m2[0] == Approx(0.99 * 100 - 0.05 * 50 + 12));
  CHECK(m2[1] == Approx(0.05 * 100 + 0.99 * 50 - 7));
  CHECK(m2[2] == 0.5);
  CHECK(m2[3] == Approx(80 * std::sqrt(0.99 * 0.99 + 0.05 * 0.05)));
}

TEST_CASE("pose compensation maps box corners through depth and relative pose", "[tracker][cmc]") {
  const int w = 64, h = 48;
  std::vector<float> depth(static_cast<size_t>(w * h), 20.0f);
  PoseCompensation pc;
  pc.K << 50, 0, 32, 0, 50, 24, 0, 0, 1;
  pc.depth = DepthView{depth.data(), w, h};
  // Identity pose: pixels stay (up to the 1e-7 in the division).
  Eigen::Vector2d p = map_pixel(pc, 10.5, 30.25);
  CHECK(p[0] == Approx(10.5).margin(1e-6));
  CHECK(p[1] == Approx(30.25).margin(1e-6));
  // Camera moved 2 m right and 1 m down: a point at depth 20 shifts by -f t / z = (-5, -2.5) px.
  pc.T(0, 3) = -2;
  pc.T(1, 3) = -1;
  p = map_pixel(pc, 10.5, 30.25);
  CHECK(p[0] == Approx(5.5).margin(1e-6));
  CHECK(p[1] == Approx(27.75).margin(1e-6));
  // Released code: x1, x2, y2 move, the top edge stays; paper: the height stays.
  const Box b = Box::from_tlwh(10, 10, 8, 20);
  Box c = compensate_box(pc, b);
  CHECK(c.x1 == Approx(5).margin(1e-6));
  CHECK(c.w == Approx(8).margin(1e-6));
  CHECK(c.y1 == 10);
  CHECK(c.h == Approx(17.5).margin(1e-6));
  pc.keep_height = true;
  c = compensate_box(pc, b);
  CHECK(c.y1 == Approx(7.5).margin(1e-6));
  CHECK(c.h == Approx(20).margin(1e-9));
  // Corners outside the map sample the clamped border depth; a missing map is an error.
  pc.depth.data = nullptr;
  CHECK_THROWS_WITH(map_pixel(pc, 0, 0), Catch::Contains("[map_pixel]"));
}

TEST_CASE("camera compensation keeps ids through a camera jerk that breaks plain prediction",
          "[tracker][cmc]") {
  // Three objects on a wall 20 m away, static in the world; the camera (f = 500) drifts slowly and then
  // jumps 3 m sideways between frames 10 and 11: every object shifts 75 px, more than its 40 px width.
  const int w = 640, h = 480;
  std::vector<float> depth(static_cast<size_t>(w * h), 20.0f);
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  auto camera_x = [](int f) { return 0.04 * f + (f >= 11 ? 3.0 : 0.0); };  // metres
  auto frame_dets = [&](int f) {
    std::vector<Detection> dets;
    for (int i = 0; i < 3; ++i) {
      const double x = 150 + 120.0 * i - 500 * camera_x(f) / 20;
      dets.push_back(det(x, 200 + 10.0 * i, 40, 80, 0.9, 500));
    }
    return dets;
  };
  enum class Mode { kNone, kPose, kWarp };
  auto run = [&](Mode mode) {
    ByteTracker tracker(ByteTrackConfig::depthmot());
    std::map<int, std::vector<int>> ids;  // detection index -> ids over frames
    for (int f = 1; f <= 20; ++f) {
      PoseCompensation pc;
      pc.K = K;
      pc.depth = DepthView{depth.data(), w, h};
      pc.T(0, 3) = -(camera_x(f) - camera_x(f - 1));
      Affine2x3 H = Affine2x3::Zero();
      H(0, 0) = H(1, 1) = 1;
      H(0, 2) = -500 * (camera_x(f) - camera_x(f - 1)) / 20;
      FrameContext ctx;
      if (f > 1 && mode == Mode::kPose) ctx.pose = &pc;
      if (f > 1 && mode == Mode::kWarp) ctx.warp = &H;
      const auto out = tracker.update(frame_dets(f), ctx);
      for (int i = 0; i < 3; ++i) ids[i].push_back(id_of_detection(out, i));
    }
    return ids;
  };
  const auto plain = run(Mode::kNone);
  // Plain Kalman prediction loses all three at the jump: new tracks, which are unconfirmed for a frame.
  for (int i = 0; i < 3; ++i) {
    CHECK(plain.at(i)[9] == i + 1);
    CHECK(plain.at(i)[10] == 0);
    CHECK(plain.at(i)[19] > 3);
  }
  for (Mode mode : {Mode::kPose, Mode::kWarp}) {
    const auto comp = run(mode);
    for (int i = 0; i < 3; ++i) CHECK(comp.at(i) == std::vector<int>(20, i + 1));
  }
}
