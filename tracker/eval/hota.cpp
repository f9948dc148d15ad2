// No fused multiply-add: numpy rounds every product and sum, and results must be bit-identical.
#pragma GCC optimize("fp-contract=off")

#include <algorithm>
#include <cmath>

#include "tracker/eval/metrics.h"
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

// Row i of a column-major matrix, contiguous (numpy sums rows of its C-ordered arrays pairwise).
double row_sum(const Eigen::MatrixXd& m, Eigen::Index i) {
  std::vector<double> row(static_cast<size_t>(m.cols()));
  for (Eigen::Index j = 0; j < m.cols(); ++j) row[static_cast<size_t>(j)] = m(i, j);
  return detail::numpy_sum(row.data(), m.cols());
}

// numpy_sum of a length-n array that is zero except at the sorted positions idx (relative to base): the same
// pairwise tree, with all-zero blocks contributing an exact 0.
double sparse_pairwise_sum(const long long* idx, const double* val, size_t cnt, long long base, long long n) {
  if (cnt == 0) return 0.0;
  if (n <= 128) {
    double buf[128] = {};
    for (size_t e = 0; e < cnt; ++e) buf[idx[e] - base] = val[e];
    return detail::numpy_sum(buf, n);
  }
  long long n2 = n / 2;
  n2 -= n2 % 8;
  const size_t split = static_cast<size_t>(std::lower_bound(idx, idx + cnt, base + n2) - idx);
  return sparse_pairwise_sum(idx, val, split, base, n2) +
         sparse_pairwise_sum(idx + split, val + split, cnt - split, base + n2, n - n2);
}

// detail::numpy_sum of a length-n array that is zero except at the ascending indices idx (values val):
// pairwise sums over buffers of 8192 elements, added in order.
double sparse_numpy_sum(const long long* idx, const double* val, size_t cnt, long long base, long long n) {
  constexpr long long kBuffer = 8192;
  double res = 0.0;
  for (long long start = 0; start < n; start += kBuffer) {
    const long long m = std::min(kBuffer, n - start);
    const size_t lo = static_cast<size_t>(std::lower_bound(idx, idx + cnt, base + start) - idx);
    const size_t hi = static_cast<size_t>(std::lower_bound(idx, idx + cnt, base + start + m) - idx);
    const double block = sparse_pairwise_sum(idx + lo, val + lo, hi - lo, base + start, m);
    res = start == 0 ? block : res + block;
  }
  return res;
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
  // ng x nk grids; only pairs that overlap in some frame can be nonzero, so they are kept sparse, keyed by
  // their row-major grid index, with each pair's contributions summed in frame order as numpy does.
  std::vector<std::pair<long long, double>> contrib;
  for (int t = 0; t < seq.num_timesteps; ++t) {
    const Eigen::MatrixXd& s = seq.similarity[t];
    const auto& gids = seq.gt_ids[t];
    const auto& tids = seq.tracker_ids[t];
    const Eigen::Index r = s.rows(), c = s.cols();
    Eigen::VectorXd col_sum = Eigen::VectorXd::Zero(c), rsum(r);
    if (c == 1) {
      // A single column is contiguous in numpy too: pairwise order.
      if (r > 0) col_sum[0] = detail::numpy_sum(s.data(), r);
    } else {
      for (Eigen::Index i = 0; i < r; ++i)
        for (Eigen::Index j = 0; j < c; ++j) col_sum[j] += s(i, j);
    }
    for (Eigen::Index i = 0; i < r; ++i) rsum[i] = row_sum(s, i);
    for (Eigen::Index i = 0; i < r; ++i)
      for (Eigen::Index j = 0; j < c; ++j) {
        if (!(s(i, j) > 0.0)) continue;
        const double denom = col_sum[j] + rsum[i] - s(i, j);
        contrib.emplace_back(static_cast<long long>(gids[i]) * nk + tids[j],
                             denom > kEvalEps ? s(i, j) / denom : 0.0);
      }
    for (int g : gids) gt_count[g] += 1;
    for (int k : tids) trk_count[k] += 1;
  }
  std::stable_sort(contrib.begin(), contrib.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<long long> keys;
  std::vector<double> align;
  for (const auto& [key, v] : contrib) {
    if (keys.empty() || keys.back() != key) {
      keys.push_back(key);
      align.push_back(0.0);
    }
    align.back() += v;
  }
  contrib = {};
  for (size_t p = 0; p < keys.size(); ++p) {
    const double pm = align[p];
    align[p] = pm / (gt_count[keys[p] / nk] + trk_count[keys[p] % nk] - pm);
  }
  auto pair_index = [&keys, nk](int g, int k) {
    return static_cast<size_t>(
        std::lower_bound(keys.begin(), keys.end(), static_cast<long long>(g) * nk + k) - keys.begin());
  };

  // Pass 2: one matching per frame (maximising alignment * IoU), evaluated at every alpha.
  const AlphaArray& alphas = hota_alphas();
  std::vector<std::array<int, kNumAlphas>> matches(keys.size(), std::array<int, kNumAlphas>{});
  AlphaArray loc_sum{};
  for (int t = 0; t < seq.num_timesteps; ++t) {
    const auto& gids = seq.gt_ids[t];
    const auto& tids = seq.tracker_ids[t];
    const long long ngt = static_cast<long long>(gids.size()), ntk = static_cast<long long>(tids.size());
    if (ngt == 0 || ntk == 0) {
      for (int a = 0; a < kNumAlphas; ++a) (ngt == 0 ? res.fp[a] += ntk : res.fn[a] += ngt);
      continue;
    }
    const Eigen::MatrixXd& s = seq.similarity[t];
    // Pairs with zero similarity pass no alpha threshold, so only the positive scores need matching.
    Eigen::MatrixXd score(ngt, ntk);
    for (Eigen::Index i = 0; i < ngt; ++i)
      for (Eigen::Index j = 0; j < ntk; ++j)
        score(i, j) = s(i, j) > 0.0 ? align[pair_index(gids[i], tids[j])] * s(i, j) : 0.0;
    const auto pairs = max_weight_matching(score);
    for (int a = 0; a < kNumAlphas; ++a) {
      long long n = 0;
      double loc = 0.0;
      for (const auto& [i, j] : pairs) {
        if (!(s(i, j) >= alphas[a] - kEvalEps)) continue;
        ++n;
        loc += s(i, j);
        matches[pair_index(gids[i], tids[j])][a] += 1;  // s > 0 here, so the pair is known
      }
      res.tp[a] += n;
      res.fn[a] += ngt - n;
      res.fp[a] += ntk - n;
      if (n > 0) loc_sum[a] += loc;
    }
  }

  // Association scores: numpy sums the dense row-major grid pairwise; zero entries are skipped exactly.
  const long long grid = static_cast<long long>(ng) * nk;
  std::vector<double> ta(keys.size()), tr(keys.size()), tp(keys.size());
  for (int a = 0; a < kNumAlphas; ++a) {
    for (size_t p = 0; p < keys.size(); ++p) {
      const double m = matches[p][a], gc = gt_count[keys[p] / nk], tc = trk_count[keys[p] % nk];
      ta[p] = m * (m / std::max(1.0, gc + tc - m));
      tr[p] = m * (m / std::max(1.0, gc));
      tp[p] = m * (m / std::max(1.0, tc));
    }
    const double denom = std::max(1.0, static_cast<double>(res.tp[a]));
    res.ass_a[a] = sparse_numpy_sum(keys.data(), ta.data(), keys.size(), 0, grid) / denom;
    res.ass_re[a] = sparse_numpy_sum(keys.data(), tr.data(), keys.size(), 0, grid) / denom;
    res.ass_pr[a] = sparse_numpy_sum(keys.data(), tp.data(), keys.size(), 0, grid) / denom;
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
