// No fused multiply-add: numpy rounds every product and sum, and results must be bit-identical.
#pragma GCC optimize("fp-contract=off")

#include <algorithm>
#include <cmath>

#include "tracker/eval/metrics.h"
#include "tracker/eval/numpy_sum.h"
#include "tracker/lap.h"

namespace depthmot::tracker::eval {
namespace {

// TrackEval's HOTA._compute_final_fields.
void hota_final_fields(HotaResult& r) {
  for (int a = 0; a < kNumAlphas; ++a) {
    const double tp = static_cast<double>(r.tp[a]), fn = static_cast<double>(r.fn[a]);
    const double fp = static_cast<double>(r.fp[a]);
    r.det_re[a] = tp / std::max(1.0, tp + fn);
    r.det_pr[a] = tp / std::max(1.0, tp + fp);
    r.det_a[a] = tp / std::max(1.0, tp + fn + fp);
    r.hota[a] = std::sqrt(r.det_a[a] * r.ass_a[a]);
    r.owta[a] = std::sqrt(r.det_re[a] * r.ass_a[a]);
  }
  r.hota0 = r.hota[0];
  r.loc_a0 = r.loc_a[0];
  r.hota_loc_a0 = r.hota0 * r.loc_a0;
}

}  // namespace

HotaResult compute_hota(const SequenceData& seq) {
  detail::check_sequence(seq, "compute_hota");
  HotaResult res;
  if (seq.num_tracker_dets == 0 || seq.num_gt_dets == 0) {
    // TrackEval returns early without computing the derived fields.
    for (int a = 0; a < kNumAlphas; ++a) {
      if (seq.num_tracker_dets == 0)
        res.fn[a] = seq.num_gt_dets;
      else
        res.fp[a] = seq.num_tracker_dets;
      res.loc_a[a] = 1.0;
    }
    res.loc_a0 = 1.0;
    return res;
  }
  const int ng = seq.num_gt_ids, nk = seq.num_tracker_ids;
  std::vector<double> gt_count(ng, 0.0), trk_count(nk, 0.0);

  // Pass 1: soft (normalised) co-occurrence of the gt id / tracker id pairs. TrackEval keeps dense
  // ng x nk grids; only pairs that overlap in some frame can be nonzero, so they are numbered as they
  // appear (entry_pair) and each pair's contributions are summed in frame order as numpy does.
  size_t num_entries = 0;
  for (const auto& s : seq.similarity) num_entries += s.size();
  detail::PairTable table(num_entries / 8 + 16);
  std::vector<int> entry_pair(num_entries);
  std::vector<double> acc;
  std::vector<double> col_sum, row_sum, vals;
  std::vector<int> cols;
  size_t e0 = 0;
  for (int t = 0; t < seq.num_timesteps; ++t) {
    const SparseSimilarity& s = seq.similarity[t];
    const auto& gids = seq.gt_ids[t];
    const auto& tids = seq.tracker_ids[t];
    const size_t r = gids.size(), c = tids.size();
    // similarity.sum(0): rows added in order, except that a single column is contiguous (pairwise).
    col_sum.assign(c, 0.0);
    if (c == 1) {
      vals.clear();
      cols.clear();
      for (const auto& e : s) {
        cols.push_back(e.row);
        vals.push_back(e.value);
      }
      if (!s.empty()) col_sum[0] = detail::sparse_numpy_sum(cols.data(), vals.data(), s.size(), (long long)r);
    } else {
      for (const auto& e : s) col_sum[static_cast<size_t>(e.col)] += e.value;
    }
    // similarity.sum(1): each row pairwise.
    row_sum.assign(r, 0.0);
    for (size_t b = 0; b < s.size();) {
      size_t e = b;
      vals.clear();
      cols.clear();
      for (; e < s.size() && s[e].row == s[b].row; ++e) {
        cols.push_back(s[e].col);
        vals.push_back(s[e].value);
      }
      row_sum[static_cast<size_t>(s[b].row)] =
          detail::sparse_numpy_sum(cols.data(), vals.data(), e - b, static_cast<long long>(c));
      b = e;
    }
    for (size_t q = 0; q < s.size(); ++q) {
      const SimilarityEntry& e = s[q];
      const double v = e.value;
      const double denom = col_sum[static_cast<size_t>(e.col)] + row_sum[static_cast<size_t>(e.row)] - v;
      const int p = table.index(static_cast<long long>(gids[static_cast<size_t>(e.row)]) * nk +
                                tids[static_cast<size_t>(e.col)]);
      if (static_cast<size_t>(p) == acc.size()) acc.push_back(0.0);
      acc[static_cast<size_t>(p)] += denom > kEvalEps ? v / denom : 0.0;
      entry_pair[e0 + q] = p;
    }
    e0 += s.size();
    for (int g : gids) gt_count[g] += 1;
    for (int k : tids) trk_count[k] += 1;
  }
  // Pairs renumbered in ascending grid order (numpy's summation order over the dense grid).
  const std::vector<long long>& first_seen = table.keys();
  const size_t num_pairs = first_seen.size();
  std::vector<int> by_key(num_pairs);
  for (size_t p = 0; p < num_pairs; ++p) by_key[p] = static_cast<int>(p);
  std::sort(by_key.begin(), by_key.end(), [&](int a, int b) { return first_seen[a] < first_seen[b]; });
  std::vector<long long> keys(num_pairs);
  std::vector<int> rank(num_pairs);
  std::vector<double> align(num_pairs);
  for (size_t q = 0; q < num_pairs; ++q) {
    const size_t p = static_cast<size_t>(by_key[q]);
    keys[q] = first_seen[p];
    rank[p] = static_cast<int>(q);
    align[q] = acc[p] / (gt_count[keys[q] / nk] + trk_count[keys[q] % nk] - acc[p]);
  }
  for (int& p : entry_pair) p = rank[static_cast<size_t>(p)];

  // Pass 2: one matching per frame (maximising alignment * IoU), evaluated at every alpha. A pair
  // counts at alpha iff IoU >= alpha - eps, a prefix of the ascending alphas.
  const AlphaArray& alphas = hota_alphas();
  std::vector<std::array<int, kNumAlphas>> matches(num_pairs, std::array<int, kNumAlphas>{});
  std::vector<WeightedEdge> edges;
  AlphaArray loc_sum{};
  e0 = 0;
  for (int t = 0; t < seq.num_timesteps; ++t) {
    const SparseSimilarity& s = seq.similarity[t];
    const long long ngt = static_cast<long long>(seq.gt_ids[t].size());
    const long long ntk = static_cast<long long>(seq.tracker_ids[t].size());
    if (ngt == 0 || ntk == 0) {
      for (int a = 0; a < kNumAlphas; ++a) (ngt == 0 ? res.fp[a] += ntk : res.fn[a] += ngt);
      continue;
    }
    edges.clear();
    for (size_t q = 0; q < s.size(); ++q)
      edges.push_back({s[q].row, s[q].col, align[static_cast<size_t>(entry_pair[e0 + q])] * s[q].value});
    std::array<long long, kNumAlphas> n{};
    AlphaArray loc{};
    // Matched pairs come in ascending row order, as scipy's; edges are ordered by row then column.
    size_t q = 0;
    for (const auto& [i, j] : max_weight_matching(static_cast<int>(ngt), static_cast<int>(ntk), edges)) {
      while (s[q].row != i || s[q].col != j) ++q;
      const double v = s[q].value;
      auto& m = matches[static_cast<size_t>(entry_pair[e0 + q])];
      for (int a = 0; a < kNumAlphas && v >= alphas[a] - kEvalEps; ++a) {
        ++n[a];
        loc[a] += v;
        m[a] += 1;
      }
    }
    for (int a = 0; a < kNumAlphas; ++a) {
      res.tp[a] += n[a];
      res.fn[a] += ngt - n[a];
      res.fp[a] += ntk - n[a];
      if (n[a] > 0) loc_sum[a] += loc[a];
    }
    e0 += s.size();
  }

  // Association scores: numpy sums the dense row-major grid pairwise; zero entries are skipped exactly.
  const long long grid = static_cast<long long>(ng) * nk;
  std::vector<double> ta(num_pairs), tr(num_pairs), tp(num_pairs);
  for (int a = 0; a < kNumAlphas; ++a) {
    for (size_t p = 0; p < num_pairs; ++p) {
      const double m = matches[p][a], gc = gt_count[keys[p] / nk], tc = trk_count[keys[p] % nk];
      ta[p] = m * (m / std::max(1.0, gc + tc - m));
      tr[p] = m * (m / std::max(1.0, gc));
      tp[p] = m * (m / std::max(1.0, tc));
    }
    const double denom = std::max(1.0, static_cast<double>(res.tp[a]));
    res.ass_a[a] = detail::sparse_numpy_sum(keys.data(), ta.data(), num_pairs, grid) / denom;
    res.ass_re[a] = detail::sparse_numpy_sum(keys.data(), tr.data(), num_pairs, grid) / denom;
    res.ass_pr[a] = detail::sparse_numpy_sum(keys.data(), tp.data(), num_pairs, grid) / denom;
    res.loc_a[a] = std::max(1e-10, loc_sum[a]) / std::max(1e-10, static_cast<double>(res.tp[a]));
  }
  hota_final_fields(res);
  return res;
}

HotaResult combine_sequences(const std::vector<HotaResult>& seqs) {
  HotaResult res;
  AlphaArray loc{};
  for (const auto& s : seqs)
    for (int a = 0; a < kNumAlphas; ++a) {
      res.tp[a] += s.tp[a];
      res.fn[a] += s.fn[a];
      res.fp[a] += s.fp[a];
    }
  for (const auto& s : seqs)
    for (int a = 0; a < kNumAlphas; ++a) {
      const double w = static_cast<double>(s.tp[a]);
      res.ass_re[a] += s.ass_re[a] * w;
      res.ass_pr[a] += s.ass_pr[a] * w;
      res.ass_a[a] += s.ass_a[a] * w;
      loc[a] += s.loc_a[a] * w;
    }
  for (int a = 0; a < kNumAlphas; ++a) {
    const double tp = static_cast<double>(res.tp[a]);
    res.ass_re[a] /= std::max(1.0, tp);
    res.ass_pr[a] /= std::max(1.0, tp);
    res.ass_a[a] /= std::max(1.0, tp);
    res.loc_a[a] = std::max(1e-10, loc[a]) / std::max(1e-10, tp);
  }
  hota_final_fields(res);
  return res;
}

}  // namespace depthmot::tracker::eval
