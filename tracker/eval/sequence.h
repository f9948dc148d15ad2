#pragma once
// Evaluation input of one sequence, as TrackEval's MotChallenge2DBox hands it to the metrics after loading
// and preprocessing (trackeval_conventions.md).
//
// Timestep t (0-based) is frame t + 1. Ids are relabelled to 0 .. num_*_ids - 1 in ascending order of the
// file ids (TrackEval's relabelling); similarity[t] is the gt x tracker IoU matrix of that timestep, rows in
// the order of gt_ids[t], columns in the order of tracker_ids[t].
#include <Eigen/Core>
#include <vector>

namespace depthmot::tracker::eval {

struct SequenceData {
  int num_timesteps = 0;
  int num_gt_ids = 0, num_tracker_ids = 0;
  long long num_gt_dets = 0, num_tracker_dets = 0;
  std::vector<std::vector<int>> gt_ids;       // [t] relabelled gt ids present at t
  std::vector<std::vector<int>> tracker_ids;  // [t] relabelled tracker ids present at t
  std::vector<Eigen::MatrixXd> similarity;    // [t] gt_ids[t].size() x tracker_ids[t].size()
};

}  // namespace depthmot::tracker::eval
