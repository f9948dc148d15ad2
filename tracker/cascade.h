#pragma once
// Depth cascade matching (SparseTrack DCM, trackers.md 5.2-5.3; DepthMOT's depth_cascade_matching is the
// same code on its per-box depth value).
//
// Each set (tracks, detections) is partitioned separately into at most L levels of a scalar key (SparseTrack:
// pseudo-depth 2000 - y2; DepthMOT: 1000 x disparity); levels are matched in ascending key order, the
// leftovers of level k joining the candidates of level k + 1. With L = 1 this is one plain assignment over
// all tracks and detections in input order.
#include <Eigen/Core>
#include <utility>
#include <vector>

#include "tracker/box.h"

namespace depthmot::tracker {

/// SparseTrack get_deep_range + get_sub_mask: indices of `keys` per level, each ascending. With d_min ==
/// d_max one level holds everything; otherwise edges = d_min + i * (d_max - d_min + 1) / L (numpy arange,
/// while < d_max), then d_max; first edge floored, last ceiled; level k = [e_k, e_k+1), the last one closed.
/// Levels can be empty and there may be fewer than L of them. Empty keys give no levels; NaN keys throw.
std::vector<std::vector<int>> depth_levels(const std::vector<double>& keys, int levels);

/// One cascade stage's inputs: boxes and keys of tracks (rows) and detections (columns), detection scores.
struct CascadeInput {
  std::vector<Box> track_boxes;
  std::vector<double> track_keys;
  std::vector<Box> det_boxes;
  std::vector<double> det_keys;
  Eigen::VectorXd det_scores;  // used only when fuse is set
};

struct CascadeResult {
  std::vector<std::pair<int, int>> matches;  // (track, detection), in the order the cascade made them
  std::vector<int> unmatched_tracks;         // DCM order: leftovers of the last level, then set-aside levels
  std::vector<int> unmatched_dets;           // same order; it decides the ids of new tracks
};

/// DCM with `levels` levels and cost limit `thresh` on 1 - IoU (+1 convention), fused with detection scores
/// when `fuse`. Levels of the larger set beyond the other's level count are set aside unmatched. With no
/// tracks every detection is unmatched (input order); with no detections every track is.
CascadeResult depth_cascade_match(const CascadeInput& in, int levels, double thresh, bool fuse);

}  // namespace depthmot::tracker
