#pragma once
// The ByteTrack-family tracker: ByteTrack (ifzhang/ByteTrack BYTETracker, trackers.md 0.8 and 2) and
// DepthMOT's Tracker_d (6), with SparseTrack's depth cascade (5.3) and camera-motion compensation.
//
// Boxes are tlwh in original image coordinates (the caller undoes any detector letterbox scale). One
// update() call is one tracker frame: calling it with an empty detection list advances the frame counter
// and ages lost tracks; the official evaluators instead skip update() on frames without detections
// (trackers.md 2.3), so skipping is the caller's choice.
//
// Deliberate deviation: the official id counter is a class attribute shared by all trackers and never
// reset; here each ByteTracker owns its counter, starting at 0 (first id = 1).
#include <limits>
#include <memory>
#include <unordered_set>
#include <vector>

#include "tracker/box.h"
#include "tracker/cmc.h"
#include "tracker/kalman.h"

namespace depthmot::tracker {

/// One detection of a frame: tlwh box in original image coordinates, confidence, class (0-based; the
/// tracker itself ignores it, per-class tracking runs one tracker per class) and an optional per-box depth
/// value for the depth cascade (DepthMOT: round(1000 * mean disparity of the box's bottom row); NaN when
/// unknown).
struct Detection {
  Box box;  // tlwh
  double score = 0;
  int cls = 0;
  double depth = std::numeric_limits<double>::quiet_NaN();
};

/// Which Kalman filter a tracker runs (trackers.md 0.5, 0.6, 6.4).
enum class KalmanKind {
  kXyah,          // ByteTrack / FairMOT (cx, cy, a, h)
  kXywh,          // BoT-SORT / SparseTrack (cx, cy, w, h); lost tracks zero vw and vh before predict
  kXywhDepthMot,  // DepthMOT's released code: initiate / update (cx, cy, w, h), predict with the (x, y, a, h)
                  // noise (1e-2 / 1e-5 for the width slot), only vh zeroed for lost tracks
};

/// Where the depth cascade takes each box's depth key from.
enum class DepthSource {
  kDisparity,  // Detection::depth is a disparity-like value (larger = nearer; DepthMOT: round(1000 disp))
  kDepth,      // Detection::depth is a depth (larger = farther)
  kPseudo,     // SparseTrack's pseudo-depth H - y2 of the box (larger = farther), computed by the tracker
};

/// Configuration of the ByteTrack-family tracker. Comparisons follow the official code: high set
/// s > track_thresh; low set low_thresh < s < track_thresh (<= with low_includes_track_thresh); births
/// need s >= track_thresh + birth_offset; a pair can match only if its cost is < the stage's limit.
struct ByteTrackConfig {
  double track_thresh = 0.5;
  double low_thresh = 0.1;
  bool low_includes_track_thresh = false;  // DepthMOT: 0.1 < s <= conf_thres
  double birth_offset = 0.1;               // det_thresh = track_thresh + birth_offset (in double)
  double match_thresh = 0.8;               // stage-1 limit on (fused) 1 - IoU
  double second_thresh = 0.5;              // stage-2 limit on 1 - IoU (never fused)
  double unconfirmed_thresh = 0.7;         // unconfirmed-stage limit on (fused) 1 - IoU
  double duplicate_thresh = 0.15;          // remove_duplicate_stracks: 1 - IoU below this
  bool remove_duplicates = true;
  int track_buffer = 30;  // max_time_lost = int(frame_rate / 30.0 * track_buffer)
  double frame_rate = 30;
  bool fuse_score = true;  // stage 1 and unconfirmed stage (official `mot20 = True` <=> false)
  KalmanKind kalman = KalmanKind::kXyah;
  // Depth cascade: levels of stage 1 and stage 2 (1 = plain IoU matching, as ByteTrack and DepthMOT's
  // released code), the key's source and its order (near_first: nearest level matched first).
  int depth_levels = 1;
  int depth_levels_low = 1;
  DepthSource depth_source = DepthSource::kDisparity;
  bool near_first = true;

  /// ByteTrack's defaults (demo_track.py): 0.5 / 0.8 / 30, fuse_score on.
  static ByteTrackConfig bytetrack();
  /// DepthMOT's Tracker_d.update_depth with conf_thres (0.4 default): high s > conf, low 0.1 < s <= conf,
  /// births s >= conf, limits 0.75 / 0.3 / 0.8 on plain 1 - IoU, kXywhDepthMot, one depth level.
  static ByteTrackConfig depthmot(double conf_thres = 0.4);
};

/// Per-frame extra inputs of ByteTracker::update.
struct FrameContext {
  int image_height = 0;                    // for DepthSource::kPseudo (0: SparseTrack's 2000)
  const Affine2x3* warp = nullptr;         // global motion, previous -> current frame (GMC, warp file)
  const PoseCompensation* pose = nullptr;  // DepthMOT pose compensation (needs the previous frame)
};

enum class TrackState { kNew = 0, kTracked = 1, kLost = 2, kRemoved = 3 };

/// ByteTrack STrack (+ BaseTrack, DepthMOT's STrack_d). Fields mirror the Python attributes; a detection is
/// an STrack without Kalman state (has_kf = false), whose box is the detection itself.
class STrack {
 public:
  STrack(const Box& tlwh, double score, int cls = 0, double depth = std::numeric_limits<double>::quiet_NaN(),
         int det_index = -1);

  /// tlwh from the Kalman mean in the track's layout, or the raw box without Kalman state.
  Box box() const;
  int end_frame() const { return frame_id; }

  /// New track: consumes the next id from id_counter (pre-increment), KF initiate from the box in `layout`;
  /// activated only on tracker frame 1.
  void activate(const KalmanFilterBase& kf, StateLayout layout, int frame_id_now, int& id_counter);
  /// Lost (or just-removed) track matched again: KF update with det's box, tracklet_len = 0, Tracked,
  /// activated, score / class / depth of det.
  void re_activate(const STrack& det, const KalmanFilterBase& kf, int frame_id_now);
  /// Tracked / unconfirmed track matched: KF update, tracklet_len += 1, Tracked, activated, det's score.
  void update(const STrack& det, const KalmanFilterBase& kf, int frame_id_now);
  void mark_lost() { state = TrackState::kLost; }
  void mark_removed() { state = TrackState::kRemoved; }

  TrackState state = TrackState::kNew;
  bool is_activated = false;
  int track_id = 0;
  int start_frame = 0;
  int frame_id = 0;  // last frame the track was updated
  int tracklet_len = 0;
  double score = 0;
  int cls = 0;
  double depth;   // depth value of the last matched detection
  int det_index;  // input index of the last matched detection
  bool has_kf = false;
  StateLayout layout = StateLayout::kXyah;
  KfMean mean = KfMean::Zero();  // (cx, cy, a or w, h, velocities)
  KfCov covariance = KfCov::Zero();

 private:
  void take_detection(const STrack& det);
  Box det_tlwh_;
};

using STrackPtr = std::shared_ptr<STrack>;

/// STrack.multi_predict: batched predict with `kf`; before it, tracks not in state Tracked get vh (index 7)
/// zeroed, and also vw (index 6) when zero_vw (BoT-SORT).
void multi_predict(const std::vector<STrackPtr>& tracks, const KalmanFilterBase& kf, bool zero_vw = false);
/// Union keeping a's order then b's new ids (dedupe by track_id).
std::vector<STrackPtr> joint_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b);
/// Members of a whose track_id is not in b, preserving a's order.
std::vector<STrackPtr> sub_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b);
/// Every (tracked, lost) pair with 1 - IoU(+1) < thresh: the one with the shorter history
/// (frame_id - start_frame) is dropped from its list, the tracked one on a tie. Both lists are modified.
void remove_duplicate_stracks(std::vector<STrackPtr>& tracked, std::vector<STrackPtr>& lost,
                              double thresh = 0.15);

/// A reported track: id, tlwh box of the Kalman posterior, score and class of its last matched detection,
/// its depth value, and the index of the detection it was matched to in this frame's input (-1 if none).
struct TrackOutput {
  int track_id = 0;
  Box box;  // tlwh of the Kalman posterior
  double score = 0;
  int cls = 0;
  double depth = std::numeric_limits<double>::quiet_NaN();
  int det_index = -1;
};

/// Official result-file filter (tools/track.py): keep w * h > min_box_area and w / h <= aspect_ratio_thresh.
bool passes_output_filter(const TrackOutput& t, double min_box_area = 10, double aspect_ratio_thresh = 1.6);

/// The ByteTrack-family tracker: ByteTrack, DepthMOT and variants by configuration.
class ByteTracker {
 public:
  explicit ByteTracker(ByteTrackConfig config = {});

  /// One tracker frame (BYTETracker.update, trackers.md 2.2; DepthMOT update_depth, 6.2-6.3): predict,
  /// camera-motion compensation of the predicted pool and the unconfirmed tracks (ctx.warp, then
  /// ctx.pose), stage 1 (depth cascade with depth_levels), stage 2, unconfirmed stage, births, expiry,
  /// list rebuild and duplicate removal. Returns the activated tracks of tracked_stracks in list order.
  std::vector<TrackOutput> update(const std::vector<Detection>& detections, const FrameContext& ctx = {});

  const ByteTrackConfig& config() const { return config_; }
  int frame_id() const { return frame_id_; }
  double det_thresh() const { return det_thresh_; }
  int max_time_lost() const { return max_time_lost_; }
  /// Last id handed out (0 before any track was created).
  int last_id() const { return id_counter_; }
  const std::vector<STrackPtr>& tracked_stracks() const { return tracked_stracks_; }
  const std::vector<STrackPtr>& lost_stracks() const { return lost_stracks_; }
  /// Ids of every track ever put in removed_stracks.
  const std::unordered_set<int>& removed_ids() const { return removed_ids_; }

 private:
  double depth_key(const STrack& t, int image_height) const;

  ByteTrackConfig config_;
  double det_thresh_;
  int max_time_lost_;
  int frame_id_ = 0;
  int id_counter_ = 0;
  StateLayout layout_;
  ByteTrackKalman kf_xyah_;
  BotSortKalman kf_xywh_;
  const KalmanFilterBase* kf_update_;
  const KalmanFilterBase* kf_predict_;
  std::vector<STrackPtr> tracked_stracks_;
  std::vector<STrackPtr> lost_stracks_;
  std::unordered_set<int> removed_ids_;
};

}  // namespace depthmot::tracker
