#pragma once
// SORT (abewley/sort @ 2236dff5, sort.py), trackers.md sections 0.2, 0.3, 0.7 and 1.
//
// * Boxes: Detection::box is tlwh in image pixels; like the official demo (dets[:, 2:4] += dets[:, 0:2])
//   the tracker works on tlbr = (x1, y1, x1 + w, y1 + h). Reported boxes are the Kalman posterior,
//   converted back with w = x2 - x1, h = y2 - y1.
// * Scores are ignored: there is no score threshold, every detection passed in takes part in association
//   and may start a track (filter detections before calling update() if needed). TrackOutput::score / cls /
//   depth are copied from the track's last matched detection for the caller's convenience only.
// * There is no camera-motion compensation: SORT is a pure image-plane constant-velocity tracker.
// * update() must be called once per frame, also with an empty detection list (as the official code
//   requires); an empty call still predicts, ages and may delete tracks.
// * Track ids: each SortTracker owns its counter (official KalmanBoxTracker.count, reset to 0 per tracker);
//   the reported id is official id + 1, so the first track is 1. Ids are consumed at creation, so tracks
//   that never get reported leave gaps, as in the official output.
// * Degenerate detections (w or h <= 0) give a NaN or negative-area Kalman state exactly as in numpy; such
//   tracks are deleted on the next predict (the official NaN removal; here any non-finite predicted
//   coordinate deletes the track, whereas sort.py only tests NaN and would misalign its track list on an
//   infinite prediction). Non-finite detection coordinates are rejected with std::invalid_argument.
#include <Eigen/Core>
#include <limits>
#include <utility>
#include <vector>

#include "tracker/box.h"
#include "tracker/byte_tracker.h"

namespace depthmot::tracker {

struct SortConfig {
  int max_age = 1;             // a track is deleted when time_since_update > max_age (checked after output)
  int min_hits = 3;            // reported iff hit_streak >= min_hits or frame_count <= min_hits
  double iou_threshold = 0.3;  // shortcut uses IoU > thr, the post-filter rejects IoU < thr
};

// SORT Kalman state (cx, cy, s = w * h, r = w / h, vx, vy, vs) and its covariance.
using SortState = Eigen::Matrix<double, 7, 1>;
using SortCov = Eigen::Matrix<double, 7, 7>;

// KalmanBoxTracker's filterpy KalmanFilter (dim_x 7, dim_z 4) with SORT's constant matrices:
// F = I + (x, y, s) <- velocity; H = [I4, 0]; R = diag(1, 1, 10, 10); P0 = diag(10, 10, 10, 10, 1e4, 1e4,
// 1e4); Q = diag(1, 1, 1, 1, 0.01, 0.01, 1e-4). Arithmetic follows filterpy.kalman.KalmanFilter: predict: x =
// F x, P = (F P) F^T + Q; update: y = z - H x, S = H P H^T + R, K = P H^T inv(S), x = x + K y, P = (I - K H)
// P (I - K H)^T + K R K^T (Joseph form).
struct SortKalman {
  static Eigen::Matrix<double, 7, 7> F();
  static Eigen::Matrix<double, 4, 7> H();
  static Eigen::Matrix4d R();
  static SortCov P0();
  static SortCov Q();

  // convert_bbox_to_z: w = x2 - x1, h = y2 - y1, (x1 + w / 2, y1 + h / 2, w * h, w / h).
  static Eigen::Vector4d z_from_tlbr(const Eigen::Vector4d& tlbr);
  // convert_x_to_bbox: w = sqrt(s * r), h = s / w, (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2).
  static Eigen::Vector4d tlbr_from_state(const SortState& x);

  // New track: x = (z, 0, 0, 0), P = P0.
  static void initiate(const Eigen::Vector4d& z, SortState& x, SortCov& P);
  // Plain filterpy predict (the vs reset rule is applied by SortTrack::predict).
  static void predict(SortState& x, SortCov& P);
  static void update(SortState& x, SortCov& P, const Eigen::Vector4d& z);
};

// KalmanBoxTracker: counters as in sort.py plus the last matched detection's attributes.
struct SortTrack {
  int track_id = 0;  // reported id (official id + 1)
  SortState x = SortState::Zero();
  SortCov P = SortCov::Zero();
  int time_since_update = 0;
  int hits = 0;
  int hit_streak = 0;
  int age = 0;
  double score = 0;
  int cls = 0;
  double depth = std::numeric_limits<double>::quiet_NaN();
  int det_index = -1;  // index in the current frame's input, -1 when not matched this frame

  // vs reset (if s + vs <= 0 then vs = 0), KF predict, age += 1, hit_streak = 0 if time_since_update > 0,
  // time_since_update += 1. Returns the predicted tlbr box.
  Eigen::Vector4d predict();
  // KF update with a tlbr box; time_since_update = 0, hits += 1, hit_streak += 1.
  void update(const Eigen::Vector4d& tlbr);
  Eigen::Vector4d tlbr() const { return SortKalman::tlbr_from_state(x); }
};

// Result of associate_detections_to_trackers.
struct SortAssociation {
  std::vector<std::pair<int, int>> matches;  // (detection, track), in the order the official code yields
  // Official order: detections absent from the candidate matching (ascending), then those whose candidate
  // pair was rejected by the post-filter (in matching order). New ids are handed out in this order.
  std::vector<int> unmatched_dets;
  std::vector<int> unmatched_trks;  // same construction for the tracks
  bool used_shortcut = false;       // true if the unique-candidate shortcut produced the candidates
};

// SORT association on a (detections x tracks) IoU matrix (trackers.md 0.3): if the boolean matrix
// IoU > thr has at most one true per row and per column and at least one true overall, its pairs (row-major
// order) are the candidates; otherwise linear_sum_assignment on -IoU (complete rectangular assignment, no
// limit). Candidates with IoU < thr are then rejected (IoU == thr is kept). An empty matrix gives no match.
// Non-finite IoU entries (only from degenerate boxes; the official scipy call would raise) count as IoU 0
// in the LAP and are rejected by the post-filter.
SortAssociation sort_associate(const Eigen::MatrixXd& iou, double iou_threshold);

class SortTracker {
 public:
  explicit SortTracker(SortConfig config = {});

  // One frame of Sort.update (trackers.md 1). Returns the reported tracks in reverse creation order, each
  // with its posterior tlwh box, id, and the score / cls / depth / index of the detection matched this frame.
  std::vector<TrackOutput> update(const std::vector<Detection>& dets);

  const SortConfig& config() const { return config_; }
  int frame_count() const { return frame_count_; }
  // Last id handed out (0 before any track was created).
  int last_id() const { return id_counter_; }
  // Live tracks in creation order.
  const std::vector<SortTrack>& tracks() const { return tracks_; }
  // Whether the last update() association went through the unique-candidate shortcut (false if it had no
  // tracks or no detections).
  bool last_used_shortcut() const { return last_used_shortcut_; }

 private:
  SortConfig config_;
  int frame_count_ = 0;
  int id_counter_ = 0;
  bool last_used_shortcut_ = false;
  std::vector<SortTrack> tracks_;
};

}  // namespace depthmot::tracker
