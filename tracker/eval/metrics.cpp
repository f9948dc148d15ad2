// No fused multiply-add: numpy rounds every product and sum, and results must be bit-identical.
#pragma GCC optimize("fp-contract=off")

#include "tracker/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <future>
#include <stdexcept>
#include <vector>

#include "tracker/eval/numpy_sum.h"

namespace depthmot::tracker::eval {

const AlphaArray& hota_alphas() {
  static const AlphaArray alphas = [] {
    AlphaArray a{};
    // numpy's arange fills start + i * step (not a running sum, not (i + 1) * step).
    for (int i = 0; i < kNumAlphas; ++i) a[i] = 0.05 + i * 0.05;
    return a;
  }();
  return alphas;
}

double box_iou(const Eigen::Vector4d& a, const Eigen::Vector4d& b) {
  const double ax2 = a[0] + a[2], ay2 = a[1] + a[3];
  const double bx2 = b[0] + b[2], by2 = b[1] + b[3];
  const double inter = std::max(std::min(ax2, bx2) - std::max(a[0], b[0]), 0.0) *
                       std::max(std::min(ay2, by2) - std::max(a[1], b[1]), 0.0);
  const double area1 = (ax2 - a[0]) * (ay2 - a[1]);
  const double area2 = (bx2 - b[0]) * (by2 - b[1]);
  const double uni = area1 + area2 - inter;
  if (area1 <= kEvalEps || area2 <= kEvalEps || uni <= kEvalEps) return 0.0;
  return inter / uni;
}

namespace {

// x1, y1, x2, y2 and area of each box (TrackEval's order of operations), as a structure of arrays, plus
// one scratch row of the same length.
struct BoxArrays {
  double *x1, *y1, *x2, *y2, *area, *scratch;
  explicit BoxArrays(const std::vector<Eigen::Vector4d>& boxes) {
    const size_t n = boxes.size();
    thread_local std::vector<double> buf;
    buf.resize(6 * n);
    x1 = buf.data(), y1 = x1 + n, x2 = y1 + n, y2 = x2 + n, area = y2 + n, scratch = area + n;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector4d& a = boxes[i];
      x1[i] = a[0];
      y1[i] = a[1];
      x2[i] = a[0] + a[2];
      y2[i] = a[1] + a[3];
      area[i] = (x2[i] - a[0]) * (y2[i] - a[1]);
    }
  }
};

}  // namespace

Eigen::MatrixXd box_iou_matrix(const std::vector<Eigen::Vector4d>& gt_xywh,
                               const std::vector<Eigen::Vector4d>& trk_xywh) {
  // box_iou over all pairs, branch-free on a structure of arrays of the gt boxes (the same operations, so
  // the same bits), one output column at a time.
  const size_t r = gt_xywh.size(), c = trk_xywh.size();
  Eigen::MatrixXd out(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c));
  const BoxArrays g(gt_xywh);
  for (size_t j = 0; j < c; ++j) {
    const Eigen::Vector4d& b = trk_xywh[j];
    const double bx2 = b[0] + b[2], by2 = b[1] + b[3];
    const double area2 = (bx2 - b[0]) * (by2 - b[1]);
    double* col = out.data() + j * r;
    for (size_t i = 0; i < r; ++i) {
      const double inter = std::max(std::min(g.x2[i], bx2) - std::max(g.x1[i], b[0]), 0.0) *
                           std::max(std::min(g.y2[i], by2) - std::max(g.y1[i], b[1]), 0.0);
      const double uni = g.area[i] + area2 - inter;
      const bool zero = g.area[i] <= kEvalEps || area2 <= kEvalEps || uni <= kEvalEps;
      col[i] = zero ? 0.0 : inter / uni;
    }
  }
  return out;
}

SparseSimilarity box_iou_sparse(const std::vector<Eigen::Vector4d>& gt_xywh,
                                const std::vector<Eigen::Vector4d>& trk_xywh) {
  // box_iou_matrix one row at a time on a structure of arrays of the tracker boxes (the same operations in
  // the same order, so the same bits), keeping the positive entries.
  SparseSimilarity out;
  const size_t r = gt_xywh.size(), c = trk_xywh.size();
  if (r == 0 || c == 0) return out;
  const BoxArrays t(trk_xywh);
  double *x1 = t.x1, *y1 = t.y1, *x2 = t.x2, *y2 = t.y2, *area = t.area, *row = t.scratch;
  for (size_t i = 0; i < r; ++i) {
    const Eigen::Vector4d& a = gt_xywh[i];
    const double ax2 = a[0] + a[2], ay2 = a[1] + a[3];
    const double area1 = (ax2 - a[0]) * (ay2 - a[1]);
    for (size_t j = 0; j < c; ++j)
      row[j] = std::max(std::min(ax2, x2[j]) - std::max(a[0], x1[j]), 0.0) *
               std::max(std::min(ay2, y2[j]) - std::max(a[1], y1[j]), 0.0);
    // Most pairs do not overlap: divide only where the intersection is positive.
    for (size_t j = 0; j < c; ++j) {
      const double inter = row[j];
      if (!(inter > 0.0)) continue;
      const double uni = area1 + area[j] - inter;
      if (area1 <= kEvalEps || area[j] <= kEvalEps || uni <= kEvalEps) continue;
      const double iou = inter / uni;
      if (iou > 0.0) out.push_back({static_cast<int>(i), static_cast<int>(j), iou});
    }
  }
  return out;
}

SparseSimilarity sparse_similarity(const Eigen::MatrixXd& dense) {
  SparseSimilarity out;
  for (Eigen::Index i = 0; i < dense.rows(); ++i)
    for (Eigen::Index j = 0; j < dense.cols(); ++j)
      if (dense(i, j) > 0.0 || std::isnan(dense(i, j)))
        out.push_back({static_cast<int>(i), static_cast<int>(j), dense(i, j)});
  return out;
}

void SequenceData::add_timestep(std::vector<int> gt, std::vector<int> trk, const Eigen::MatrixXd& dense) {
  if (dense.rows() != static_cast<Eigen::Index>(gt.size()) ||
      dense.cols() != static_cast<Eigen::Index>(trk.size()))
    throw std::invalid_argument("[SequenceData::add_timestep] expected a " + std::to_string(gt.size()) +
                                " x " + std::to_string(trk.size()) + " similarity, got " +
                                std::to_string(dense.rows()) + " x " + std::to_string(dense.cols()));
  ++num_timesteps;
  num_gt_dets += static_cast<long long>(gt.size());
  num_tracker_dets += static_cast<long long>(trk.size());
  gt_ids.push_back(std::move(gt));
  tracker_ids.push_back(std::move(trk));
  similarity.push_back(sparse_similarity(dense));
}

namespace detail {

double numpy_sum(const double* a, long long n) {
  constexpr long long kBuffer = 8192;
  double res = pairwise_sum(a, std::min(n, kBuffer));
  for (long long i = kBuffer; i < n; i += kBuffer) res += pairwise_sum(a + i, std::min(kBuffer, n - i));
  return res;
}

void check_sequence(const SequenceData& seq, const char* op) {
  const std::string name = std::string("[") + op + "] expected ";
  const auto t = static_cast<size_t>(seq.num_timesteps);
  if (seq.num_timesteps < 0 || seq.gt_ids.size() != t || seq.tracker_ids.size() != t ||
      seq.similarity.size() != t)
    throw std::invalid_argument(
        name + "gt_ids, tracker_ids and similarity of num_timesteps = " + std::to_string(seq.num_timesteps) +
        " entries, got " + std::to_string(seq.gt_ids.size()) + ", " + std::to_string(seq.tracker_ids.size()) +
        ", " + std::to_string(seq.similarity.size()));
  long long ngt = 0, ntrk = 0;
  for (size_t k = 0; k < t; ++k) {
    const long long r = static_cast<long long>(seq.gt_ids[k].size());
    const long long c = static_cast<long long>(seq.tracker_ids[k].size());
    long long prev = -1;
    for (const SimilarityEntry& e : seq.similarity[k]) {
      const long long key = e.row * c + e.col;
      if (e.row < 0 || e.row >= r || e.col < 0 || e.col >= c || key <= prev)
        throw std::invalid_argument(name + "similarity entries inside the " + std::to_string(r) + " x " +
                                    std::to_string(c) + " matrix, ordered by row then column, at timestep " +
                                    std::to_string(k) + ", got (" + std::to_string(e.row) + ", " +
                                    std::to_string(e.col) + ")");
      if (!(e.value > 0.0) || !std::isfinite(e.value))
        throw std::invalid_argument(name + "finite positive similarities at timestep " + std::to_string(k) +
                                    ", got " + std::to_string(e.value));
      prev = key;
    }
    for (int id : seq.gt_ids[k])
      if (id < 0 || id >= seq.num_gt_ids)
        throw std::invalid_argument(name + "gt ids in [0, " + std::to_string(seq.num_gt_ids) + "), got " +
                                    std::to_string(id) + " at timestep " + std::to_string(k));
    for (int id : seq.tracker_ids[k])
      if (id < 0 || id >= seq.num_tracker_ids)
        throw std::invalid_argument(name + "tracker ids in [0, " + std::to_string(seq.num_tracker_ids) +
                                    "), got " + std::to_string(id) + " at timestep " + std::to_string(k));
    ngt += static_cast<long long>(seq.gt_ids[k].size());
    ntrk += static_cast<long long>(seq.tracker_ids[k].size());
  }
  if (ngt != seq.num_gt_dets || ntrk != seq.num_tracker_dets)
    throw std::invalid_argument(name + "num_gt_dets / num_tracker_dets = " + std::to_string(ngt) + " / " +
                                std::to_string(ntrk) + " (the id lists), got " +
                                std::to_string(seq.num_gt_dets) + " / " +
                                std::to_string(seq.num_tracker_dets));
}

}  // namespace detail

double alpha_mean(const AlphaArray& a) {
  return (0.0 + detail::numpy_sum(a.data(), kNumAlphas)) / kNumAlphas;
}

MetricsResult compute_metrics(const SequenceData& seq) {
  // HOTA on a second thread: the three metrics only read `seq`.
  auto hota = std::async(std::launch::async, [&seq] { return compute_hota(seq); });
  MetricsResult out;
  out.clear = compute_clear(seq);
  out.identity = compute_identity(seq);
  out.hota = hota.get();
  return out;
}

MetricsResult combine_sequences(const std::vector<MetricsResult>& seqs) {
  std::vector<HotaResult> h;
  std::vector<ClearResult> c;
  std::vector<IdentityResult> i;
  for (const auto& s : seqs) {
    h.push_back(s.hota);
    c.push_back(s.clear);
    i.push_back(s.identity);
  }
  return {combine_sequences(h), combine_sequences(c), combine_sequences(i)};
}

std::map<std::string, double> summary_fields(const HotaResult& r) {
  return {{"HOTA", alpha_mean(r.hota)},    {"DetA", alpha_mean(r.det_a)},
          {"AssA", alpha_mean(r.ass_a)},   {"DetRe", alpha_mean(r.det_re)},
          {"DetPr", alpha_mean(r.det_pr)}, {"AssRe", alpha_mean(r.ass_re)},
          {"AssPr", alpha_mean(r.ass_pr)}, {"LocA", alpha_mean(r.loc_a)},
          {"OWTA", alpha_mean(r.owta)},    {"HOTA(0)", r.hota0},
          {"LocA(0)", r.loc_a0},           {"HOTALocA(0)", r.hota_loc_a0}};
}

std::map<std::string, double> summary_fields(const ClearResult& r) {
  auto d = [](long long v) { return static_cast<double>(v); };
  return {{"MOTA", r.mota},     {"MOTP", r.motp},    {"MODA", r.moda},    {"CLR_Re", r.clr_re},
          {"CLR_Pr", r.clr_pr}, {"MTR", r.mtr},      {"PTR", r.ptr},      {"MLR", r.mlr},
          {"sMOTA", r.smota},   {"CLR_TP", d(r.tp)}, {"CLR_FN", d(r.fn)}, {"CLR_FP", d(r.fp)},
          {"IDSW", d(r.idsw)},  {"MT", d(r.mt)},     {"PT", d(r.pt)},     {"ML", d(r.ml)},
          {"Frag", d(r.frag)}};
}

std::map<std::string, double> summary_fields(const IdentityResult& r) {
  auto d = [](long long v) { return static_cast<double>(v); };
  return {{"IDF1", r.idf1},    {"IDR", r.idr},      {"IDP", r.idp},
          {"IDTP", d(r.idtp)}, {"IDFN", d(r.idfn)}, {"IDFP", d(r.idfp)}};
}

std::map<std::string, double> summary_fields(const MetricsResult& r) {
  auto out = summary_fields(r.hota);
  out.merge(summary_fields(r.clear));
  out.merge(summary_fields(r.identity));
  return out;
}

}  // namespace depthmot::tracker::eval
