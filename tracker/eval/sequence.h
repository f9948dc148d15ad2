#pragma once
// Evaluation input of one sequence, as TrackEval's MotChallenge2DBox hands it to the metrics after loading
// and preprocessing (trackeval_conventions.md).
//
// Timestep t (0-based) is frame t + 1. Ids are relabelled to 0 .. num_*_ids - 1 in ascending order of the
// file ids (TrackEval's relabelling). similarity[t] is the gt x tracker IoU matrix of that timestep stored
// sparsely: only its positive entries, ordered by row then column, row i meaning gt_ids[t][i] and column j
// tracker_ids[t][j]; every absent entry is 0. IoUs are never negative, and no metric counts a pair with
// IoU 0, so this is the whole matrix TrackEval works with, at a fraction of its memory.
#include <Eigen/Core>
#include <vector>

namespace depthmot::tracker::eval {

struct SimilarityEntry {
  int row = 0, col = 0;  // positions in gt_ids[t] / tracker_ids[t]
  double value = 0;      // IoU > 0
};

using SparseSimilarity = std::vector<SimilarityEntry>;

struct SequenceData {
  int num_timesteps = 0;
  int num_gt_ids = 0, num_tracker_ids = 0;
  long long num_gt_dets = 0, num_tracker_dets = 0;
  std::vector<std::vector<int>> gt_ids;       // [t] relabelled gt ids present at t
  std::vector<std::vector<int>> tracker_ids;  // [t] relabelled tracker ids present at t
  std::vector<SparseSimilarity> similarity;   // [t] positive entries of the gt x tracker IoU matrix

  /// Appends a timestep with a dense gt x tracker similarity (ids.size() rows / columns), kept sparse,
  /// and updates the detection counts. Convenience for tests and small callers.
  void add_timestep(std::vector<int> gt, std::vector<int> trk, const Eigen::MatrixXd& dense);
};

/// The positive entries of `dense`, ordered by row then column.
SparseSimilarity sparse_similarity(const Eigen::MatrixXd& dense);

}  // namespace depthmot::tracker::eval
