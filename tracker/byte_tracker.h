#pragma once
// ByteTrack (ifzhang/ByteTrack BYTETracker), trackers.md sections 0.8 and 2.
//
// Boxes are tlwh in original image coordinates (the caller undoes any detector letterbox scale). One
// update() call is one tracker frame: calling it with an empty detection list advances the frame counter
// and ages lost tracks; the official evaluators instead skip update() on frames without detections
// (trackers.md 2.3), so skipping is the caller's choice.
//
// Deliberate deviation: the official id counter is a class attribute shared by all trackers and never
// reset; here each ByteTracker owns its counter, starting at 0 (first id = 1).
#include <memory>
#include <unordered_set>
#include <vector>

#include "tracker/box.h"
#include "tracker/kalman.h"

namespace depthmot::tracker {

struct Detection {
  Box box;  // tlwh
  double score = 0;
};

struct ByteTrackConfig {
  double track_thresh = 0.5;  // high set: s > track_thresh; low set: 0.1 < s < track_thresh
  double match_thresh = 0.8;  // stage-1 cost limit (fused 1 - IoU * s)
  int track_buffer = 30;      // max_time_lost = int(frame_rate / 30.0 * track_buffer)
  int frame_rate = 30;
  bool fuse_score = true;  // official `mot20 = True` <=> fuse_score = false
};

// Hard-coded constants of BYTETracker.update.
inline constexpr double kByteLowThresh = 0.1;          // low set needs s > 0.1
inline constexpr double kByteSecondThresh = 0.5;       // stage-2 limit on 1 - IoU
inline constexpr double kByteUnconfirmedThresh = 0.7;  // unconfirmed-stage limit on fused cost
inline constexpr double kByteDuplicateThresh = 0.15;   // remove_duplicate_stracks: 1 - IoU < 0.15
// Birth threshold offset: det_thresh = track_thresh + 0.1 (evaluated in double, as in Python).
inline constexpr double kByteBirthOffset = 0.1;

enum class TrackState { kNew = 0, kTracked = 1, kLost = 2, kRemoved = 3 };

// ByteTrack STrack (+ BaseTrack). Fields mirror the Python attributes; a detection is an STrack without
// Kalman state (has_kf = false), whose box is the detection itself.
class STrack {
 public:
  STrack(const Box& tlwh, double score);

  // tlwh from the Kalman mean (w = a * h, x1 = cx - w / 2, y1 = cy - h / 2) or the raw box if no KF state.
  Box box() const;
  int end_frame() const { return frame_id; }

  // New track: consumes the next id from id_counter (pre-increment), KF initiate from the box; activated
  // only on tracker frame 1.
  void activate(const ByteTrackKalman& kf, int frame_id_now, int& id_counter);
  // Lost (or just-removed) track matched again: KF update with det's box, tracklet_len = 0, Tracked,
  // activated, score = det score. new_id consumes a fresh id (unused by ByteTrack itself).
  void re_activate(const STrack& det, const ByteTrackKalman& kf, int frame_id_now, bool new_id = false,
                   int* id_counter = nullptr);
  // Tracked / unconfirmed track matched: KF update, tracklet_len += 1, Tracked, activated, score.
  void update(const STrack& det, const ByteTrackKalman& kf, int frame_id_now);
  void mark_lost() { state = TrackState::kLost; }
  void mark_removed() { state = TrackState::kRemoved; }

  TrackState state = TrackState::kNew;
  bool is_activated = false;
  int track_id = 0;
  int start_frame = 0;
  int frame_id = 0;  // last frame the track was updated
  int tracklet_len = 0;
  double score = 0;
  bool has_kf = false;
  KfMean mean = KfMean::Zero();  // (cx, cy, a, h, vcx, vcy, va, vh)
  KfCov covariance = KfCov::Zero();

 private:
  Box det_tlwh_;
};

using STrackPtr = std::shared_ptr<STrack>;

// STrack.multi_predict: batched KF predict, vh (index 7) zeroed first for tracks not in state Tracked.
void multi_predict(const std::vector<STrackPtr>& tracks, const ByteTrackKalman& kf);
// Union keeping a's order then b's new ids (dedupe by track_id).
std::vector<STrackPtr> joint_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b);
// Members of a whose track_id is not in b, preserving a's order.
std::vector<STrackPtr> sub_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b);
// Every (tracked, lost) pair with 1 - IoU(+1) < 0.15: the one with the shorter history
// (frame_id - start_frame) is dropped from its list, the tracked one on a tie. Both lists are modified.
void remove_duplicate_stracks(std::vector<STrackPtr>& tracked, std::vector<STrackPtr>& lost);

struct TrackOutput {
  int track_id = 0;
  Box box;  // tlwh of the Kalman posterior
  double score = 0;
};

// Official result-file filter (tools/track.py): keep w * h > min_box_area and w / h <= aspect_ratio_thresh.
bool passes_output_filter(const TrackOutput& t, double min_box_area = 10, double aspect_ratio_thresh = 1.6);

class ByteTracker {
 public:
  explicit ByteTracker(ByteTrackConfig config = {});

  // One tracker frame (BYTETracker.update, trackers.md 2.2). Returns the activated tracks of
  // tracked_stracks in list order.
  std::vector<TrackOutput> update(const std::vector<Detection>& detections);

  const ByteTrackConfig& config() const { return config_; }
  int frame_id() const { return frame_id_; }
  double det_thresh() const { return det_thresh_; }
  int max_time_lost() const { return max_time_lost_; }
  // Last id handed out (0 before any track was created).
  int last_id() const { return id_counter_; }
  const std::vector<STrackPtr>& tracked_stracks() const { return tracked_stracks_; }
  const std::vector<STrackPtr>& lost_stracks() const { return lost_stracks_; }
  // Ids of every track ever put in removed_stracks.
  const std::unordered_set<int>& removed_ids() const { return removed_ids_; }

 private:
  ByteTrackConfig config_;
  double det_thresh_;
  int max_time_lost_;
  int frame_id_ = 0;
  int id_counter_ = 0;
  ByteTrackKalman kf_;
  std::vector<STrackPtr> tracked_stracks_;
  std::vector<STrackPtr> lost_stracks_;
  std::unordered_set<int> removed_ids_;
};

}  // namespace depthmot::tracker
