// No fused multiply-add: numpy rounds every product and sum, and results must be bit-identical.
#pragma GCC optimize("fp-contract=off")

#include <algorithm>

#include "tracker/eval/metrics.h"
#include "tracker/lap.h"

namespace depthmot::tracker::eval {
namespace {

void identity_final_fields(IdentityResult& r) {
  const double tp = static_cast<double>(r.idtp), fn = static_cast<double>(r.idfn);
  const double fp = static_cast<double>(r.idfp);
  r.idr = tp / std::max(1.0, tp + fn);
  r.idp = tp / std::max(1.0, tp + fp);
  r.idf1 = tp / std::max(1.0, tp + 0.5 * fp + 0.5 * fn);
}

}  // namespace

IdentityResult compute_identity(const SequenceData& seq) {
  detail::check_sequence(seq, "compute_identity");
  IdentityResult res;
  if (seq.num_tracker_dets == 0) {
    res.idfn = seq.num_gt_dets;
    return res;
  }
  if (seq.num_gt_dets == 0) {
    res.idfp = seq.num_tracker_dets;
    return res;
  }
  // w[g, k] = number of frames where gt id g and tracker id k overlap with IoU >= 0.5 (no eps here).
  Eigen::MatrixXd w = Eigen::MatrixXd::Zero(seq.num_gt_ids, seq.num_tracker_ids);
  for (int t = 0; t < seq.num_timesteps; ++t) {
    const Eigen::MatrixXd& s = seq.similarity[t];
    for (Eigen::Index i = 0; i < s.rows(); ++i)
      for (Eigen::Index j = 0; j < s.cols(); ++j)
        if (s(i, j) >= 0.5) w(seq.gt_ids[t][i], seq.tracker_ids[t][j]) += 1;
  }
  // TrackEval minimises IDFN + IDFP over an augmented (gt + tracker) square matrix; that total equals
  // #gt + #trk - 2 * sum(w over matched pairs), so the optimum is the maximum-weight id matching.
  long long idtp = 0;
  for (const auto& [g, k] : max_weight_matching(w)) idtp += static_cast<long long>(w(g, k));
  res.idtp = idtp;
  res.idfn = seq.num_gt_dets - idtp;
  res.idfp = seq.num_tracker_dets - idtp;
  identity_final_fields(res);
  return res;
}

IdentityResult combine_sequences(const std::vector<IdentityResult>& seqs) {
  IdentityResult res;
  for (const auto& s : seqs) {
    res.idtp += s.idtp;
    res.idfn += s.idfn;
    res.idfp += s.idfp;
  }
  identity_final_fields(res);
  return res;
}

}  // namespace depthmot::tracker::eval
