// No fused multiply-add: numpy rounds every product and sum, and results must be bit-identical.
#pragma GCC optimize("fp-contract=off")

#include <algorithm>
#include <cmath>

#include "tracker/eval/metrics.h"
#include "tracker/lap.h"

namespace depthmot::tracker::eval {
namespace {

// TrackEval's CLEAR._compute_final_fields (integer arithmetic where Python has ints).
void clear_final_fields(ClearResult& r) {
  const double num_gt_ids = static_cast<double>(r.mt + r.ml + r.pt);
  const double tp = static_cast<double>(r.tp), gt = std::max(1.0, static_cast<double>(r.tp + r.fn));
  r.mtr = r.mt / std::max(1.0, num_gt_ids);
  r.mlr = r.ml / std::max(1.0, num_gt_ids);
  r.ptr = r.pt / std::max(1.0, num_gt_ids);
  r.clr_re = tp / gt;
  r.clr_pr = tp / std::max(1.0, static_cast<double>(r.tp + r.fp));
  r.moda = static_cast<double>(r.tp - r.fp) / gt;
  r.mota = static_cast<double>(r.tp - r.fp - r.idsw) / gt;
  r.motp = r.motp_sum / std::max(1.0, tp);
  r.smota = (r.motp_sum - static_cast<double>(r.fp) - static_cast<double>(r.idsw)) / gt;
  r.clr_f1 = tp / std::max(1.0, tp + 0.5 * static_cast<double>(r.fn) + 0.5 * static_cast<double>(r.fp));
  r.fp_per_frame = static_cast<double>(r.fp) / std::max(1.0, static_cast<double>(r.frames));
  if (r.idsw > 0)
    r.motal = (static_cast<double>(r.tp - r.fp) - std::log10(static_cast<double>(r.idsw))) / gt;
  else
    r.motal = static_cast<double>(r.tp - r.fp) / gt;
}

}  // namespace

ClearResult compute_clear(const SequenceData& seq) {
  detail::check_sequence(seq, "compute_clear");
  ClearResult res;
  if (seq.num_tracker_dets == 0) {  // TrackEval's early returns: derived fields left at 0
    res.fn = seq.num_gt_dets;
    res.ml = seq.num_gt_ids;
    res.mlr = 1.0;
    return res;
  }
  if (seq.num_gt_dets == 0) {
    res.fp = seq.num_tracker_dets;
    res.mlr = 1.0;
    return res;
  }
  const int ng = seq.num_gt_ids;
  std::vector<long long> gt_count(ng, 0), matched_count(ng, 0), frag_count(ng, 0);
  // -1 = NaN in TrackEval: last-ever matched tracker id (IDSW) and the match of the previous processed frame.
  std::vector<int> prev_id(ng, -1), prev_step_id(ng, -1);
  const double threshold = 0.5;
  std::vector<WeightedEdge> edges;
  struct Match {
    int row, col;
    double iou;
  };
  std::vector<Match> matched;
  std::vector<char> was_tracked(static_cast<size_t>(ng));

  for (int t = 0; t < seq.num_timesteps; ++t) {
    const auto& gids = seq.gt_ids[t];
    const auto& tids = seq.tracker_ids[t];
    const long long ngt = static_cast<long long>(gids.size()), ntk = static_cast<long long>(tids.size());
    // Empty frames `continue` without touching the previous-frame state (as TrackEval).
    if (ngt == 0) {
      res.fp += ntk;
      continue;
    }
    if (ntk == 0) {
      res.fn += ngt;
      for (int g : gids) gt_count[g] += 1;
      continue;
    }
    // Pairs below the threshold score 0 and are never matched; the rest get the continuity bonus.
    const SparseSimilarity& s = seq.similarity[t];
    edges.clear();
    for (const SimilarityEntry& e : s) {
      if (e.value < threshold - kEvalEps) continue;
      const double bonus =
          tids[static_cast<size_t>(e.col)] == prev_step_id[gids[static_cast<size_t>(e.row)]] ? 1000.0 : 0.0;
      edges.push_back({e.row, e.col, bonus + e.value});
    }
    // (row, col, IoU) of the matches, ascending row; every kept score exceeds eps.
    matched.clear();
    size_t q = 0;
    for (const auto& [i, j] : max_weight_matching(static_cast<int>(ngt), static_cast<int>(ntk), edges)) {
      while (s[q].row != i || s[q].col != j) ++q;
      matched.push_back({i, j, s[q].value});
    }

    for (const auto& [i, j, v] : matched) {
      const int g = gids[static_cast<size_t>(i)], k = tids[static_cast<size_t>(j)];
      if (prev_id[g] >= 0 && prev_id[g] != k) ++res.idsw;
    }
    for (int g : gids) gt_count[g] += 1;
    for (int g = 0; g < ng; ++g) was_tracked[g] = prev_step_id[g] >= 0;
    std::fill(prev_step_id.begin(), prev_step_id.end(), -1);
    double motp = 0.0;
    for (const auto& [i, j, v] : matched) {
      const int g = gids[static_cast<size_t>(i)], k = tids[static_cast<size_t>(j)];
      matched_count[g] += 1;
      prev_id[g] = k;
      prev_step_id[g] = k;
      motp += v;
    }
    for (int g = 0; g < ng; ++g)
      if (!was_tracked[g] && prev_step_id[g] >= 0) frag_count[g] += 1;
    const long long n = static_cast<long long>(matched.size());
    res.tp += n;
    res.fn += ngt - n;
    res.fp += ntk - n;
    if (n > 0) res.motp_sum += motp;
  }

  for (int g = 0; g < ng; ++g) {
    if (gt_count[g] > 0) {
      const double ratio = static_cast<double>(matched_count[g]) / static_cast<double>(gt_count[g]);
      if (ratio > 0.8)
        ++res.mt;
      else if (ratio >= 0.2)
        ++res.pt;
    }
    if (frag_count[g] > 0) res.frag += frag_count[g] - 1;
  }
  res.ml = ng - res.mt - res.pt;
  res.frames = seq.num_timesteps;
  clear_final_fields(res);
  return res;
}

ClearResult combine_sequences(const std::vector<ClearResult>& seqs) {
  ClearResult res;
  for (const auto& s : seqs) {
    res.tp += s.tp;
    res.fn += s.fn;
    res.fp += s.fp;
    res.idsw += s.idsw;
    res.mt += s.mt;
    res.pt += s.pt;
    res.ml += s.ml;
    res.frag += s.frag;
    res.frames += s.frames;
    res.motp_sum += s.motp_sum;
  }
  clear_final_fields(res);
  return res;
}

}  // namespace depthmot::tracker::eval
