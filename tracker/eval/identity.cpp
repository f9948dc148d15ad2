// No fused multiply-add: numpy rounds every product and sum, and results must be bit-identical.
#pragma GCC optimize("fp-contract=off")

#include <algorithm>

#include "tracker/eval/metrics.h"
#include "tracker/eval/numpy_sum.h"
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
  // w[g, k] = number of frames where gt id g and tracker id k overlap with IoU >= 0.5 (no eps here),
  // kept for the pairs that occur.
  detail::PairTable table;
  std::vector<long long> count;
  const long long nk = seq.num_tracker_ids;
  for (int t = 0; t < seq.num_timesteps; ++t)
    for (const SimilarityEntry& e : seq.similarity[t]) {
      if (!(e.value >= 0.5)) continue;
      const size_t p = static_cast<size_t>(table.index(seq.gt_ids[t][static_cast<size_t>(e.row)] * nk +
                                                       seq.tracker_ids[t][static_cast<size_t>(e.col)]));
      if (p == count.size()) count.push_back(0);
      ++count[p];
    }
  std::vector<WeightedEdge> edges;
  for (size_t p = 0; p < count.size(); ++p) {
    const long long key = table.keys()[p];
    edges.push_back({static_cast<int>(key / nk), static_cast<int>(key % nk), static_cast<double>(count[p])});
  }
  // TrackEval minimises IDFN + IDFP over an augmented (gt + tracker) square matrix; that total equals
  // #gt + #trk - 2 * sum(w over matched pairs), so the optimum is the maximum-weight id matching.
  // Edges are passed in ascending (g, k) order, as the dense matrix would give them.
  std::sort(edges.begin(), edges.end(), [](const WeightedEdge& a, const WeightedEdge& b) {
    return a.row != b.row ? a.row < b.row : a.col < b.col;
  });
  long long idtp = 0;
  for (const auto& [g, k] : max_weight_matching(seq.num_gt_ids, seq.num_tracker_ids, edges)) {
    const auto it = std::lower_bound(
        edges.begin(), edges.end(), std::make_pair(g, k),
        [](const WeightedEdge& e, const std::pair<int, int>& x) { return std::make_pair(e.row, e.col) < x; });
    idtp += static_cast<long long>(it->weight);
  }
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
