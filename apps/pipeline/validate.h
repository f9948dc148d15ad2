#pragma once
// Validation of a checkpoint on held-out sequences (depthmot-train --val-every): every sequence is tracked
// with the network (run_tracking) and scored with the dataset's protocol (tracker/eval: HOTA / MOTA / IDF1
// / IDSW of all sequences combined); where a sequence has depthmot-synth's ground truth (ROOT/depth/<seq>/,
// ROOT/poses/<seq>.txt), the same pass also scores the network's depth (monodepth2's median-scaled errors
// on every `depth_stride`-th frame, valid pixels 0.1 m < gt < 500 m: DepthMOT's depth range) and its
// pose (snippet ATE of 5 frames, depth/metrics.h).
//
// Layouts: visdrone (ROOT/sequences/<seq>/, ROOT/annotations/<seq>.txt; depthmot-synth writes it) and mot
// (ROOT/<seq>/ with seqinfo.ini, img1/ and gt/gt.txt).
#include <cstdint>
#include <string>
#include <vector>

#include "apps/pipeline/tracking.h"
#include "core/frame_range.h"

namespace depthmot::pipeline {

struct ValidationSetup {
  std::string root;
  std::string layout = "visdrone";     // visdrone | mot
  std::vector<std::string> sequences;  // empty: every sequence of ROOT
  /// Frames tracked and scored per sequence (each range as a sequence of its own, frame A its frame 1).
  core::SequenceFrameRanges frames;
  std::string arch;  // depthmot-dla34 | fairmot-dla34
  int input_w = 576, input_h = 320;
  CmcMode cmc = CmcMode::kNone;                   // kNone, kGmc or kPose (DepthMOT)
  TrackerKind tracker = TrackerKind::kByteTrack;  // at its default thresholds
  int depth_stride = 5;                           // frames between two depth evaluations
  std::string results_dir;  // tracker results <dir>/<seq>.txt (replaced by every validation)
  /// With depth truth: <dir>/<seq>_<frame>.png of frames 1, 51, 101 (frame | predicted | true depth,
  /// inverse depth on one colour scale, the prediction median-scaled); "" = none.
  std::string depth_images_dir;
};

/// Scores of one validation; NaN where nothing was measured (no depth truth, FairMOT).
struct ValidationScores {
  double hota = 0, mota = 0, idf1 = 0;
  int64_t idsw = 0;
  double depth_abs_rel = 0, depth_a1 = 0, pose_ate = 0;
  /// abs rel of a constant depth map (median-scaled: the truth's median everywhere), what a network that
  /// learned no structure scores; depth_abs_rel means something only below it.
  double depth_abs_rel_flat = 0;
  double seconds = 0;  // wall time of the validation
  /// With more than one sequence: (name, HOTA) of each, in validation order.
  std::vector<std::pair<std::string, double>> sequence_hota;
  /// (name, value) pairs in a fixed order: HOTA MOTA IDF1 IDSW depth_abs_rel depth_a1
  /// depth_abs_rel_flat pose_ate, then HOTA:<sequence> for each of sequence_hota.
  std::vector<std::pair<std::string, double>> named() const;
};

/// The sequence names a setup validates on: setup.sequences, else every sequence folder of ROOT, sorted.
/// Throws std::runtime_error naming the folder when one is missing or none is found, and
/// std::invalid_argument for another layout.
std::vector<std::string> validation_sequences(const ValidationSetup& setup);

/// The depthmot-track options validate_checkpoint() tracks sequence `seq` with.
TrackOptions validation_track_options(const std::string& weights, const ValidationSetup& setup,
                                      const std::string& seq);

/// Tracks and scores every sequence with the weights in `weights` (see the header comment). Throws what
/// run_tracking and the evaluation throw (naming the file).
ValidationScores validate_checkpoint(const std::string& weights, const ValidationSetup& setup);

}  // namespace depthmot::pipeline
