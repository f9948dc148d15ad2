#pragma once
// MOT metrics with exactly the numbers of TrackEval (JonathonLuiten/TrackEval @ 12c8791, HOTA, CLEAR and
// Identity as computed for MotChallenge2DBox: trackeval/metrics/hota.py, clear.py, identity.py and
// trackeval/datasets/_base_dataset.py `_calculate_box_ious`).
//
// Conventions:
// * Boxes are (x, y, w, h) in pixels, x/y the top-left corner; IoU is TrackEval's `_calculate_box_ious`
//   (computed through x2 = x + w, areas from (x2 - x) * (y2 - y), 0 when an area or the union is <= eps).
// * eps = 2.220446049250313e-16 (numpy's float eps); ratios use the same max(1, .) guards as TrackEval.
// * Counts are stored as integers, ratios as doubles in [0, 1] (not percent). Per-alpha arrays are indexed
//   like `hota_alphas()`: alpha_i = 0.05 + i * 0.05 in double arithmetic (np.arange(0.05, 0.99, 0.05), so
//   some are 1 ulp above k / 20), a pair counts at alpha iff IoU >= alpha - eps.
// * Sums follow numpy's order (pairwise for contiguous reductions) and the library is built without fused
//   multiply-add, so results are bit-identical to TrackEval on the golden and random stress cases.
// * Hungarian matchings are exact optima; when several optima exist (exactly tied scores) the chosen one may
//   differ from scipy's, as may then the results (TrackEval itself leaves that to scipy's internals).
#include <array>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tracker/eval/sequence.h"

namespace depthmot::tracker::eval {

inline constexpr double kEvalEps = 2.220446049250313e-16;  // np.finfo('float').eps
inline constexpr int kNumAlphas = 19;

using AlphaArray = std::array<double, kNumAlphas>;
using AlphaCounts = std::array<long long, kNumAlphas>;

// The 19 HOTA localisation thresholds, bit-identical to np.arange(0.05, 0.99, 0.05).
const AlphaArray& hota_alphas();

// IoU of two xywh boxes (TrackEval's eps rule: 0 if either area or the union is <= eps).
double box_iou(const Eigen::Vector4d& gt_xywh, const Eigen::Vector4d& trk_xywh);

// gt x tracker IoU matrix (rows = gt boxes, columns = tracker boxes); either list may be empty.
Eigen::MatrixXd box_iou_matrix(const std::vector<Eigen::Vector4d>& gt_xywh,
                               const std::vector<Eigen::Vector4d>& trk_xywh);
// The positive entries of box_iou_matrix(gt_xywh, trk_xywh) (same values), ordered by row then column.
SparseSimilarity box_iou_sparse(const std::vector<Eigen::Vector4d>& gt_xywh,
                                const std::vector<Eigen::Vector4d>& trk_xywh);

// TrackEval's HOTA fields. Arrays per alpha; hota0 / loc_a0 / hota_loc_a0 are HOTA(0), LocA(0) and
// HOTALocA(0) (values at alpha = 0.05).
struct HotaResult {
  AlphaArray hota{}, det_a{}, ass_a{}, det_re{}, det_pr{}, ass_re{}, ass_pr{}, loc_a{}, owta{};
  AlphaCounts tp{}, fn{}, fp{};  // HOTA_TP, HOTA_FN, HOTA_FP
  double hota0 = 0, loc_a0 = 0, hota_loc_a0 = 0;
};

// TrackEval's CLEAR fields (MOTP is the mean IoU of the matches, a similarity).
struct ClearResult {
  long long tp = 0, fn = 0, fp = 0, idsw = 0, mt = 0, pt = 0, ml = 0, frag = 0;  // CLR_TP ... Frag
  long long frames = 0;                                                          // CLR_Frames
  double mota = 0, motp = 0, moda = 0, clr_re = 0, clr_pr = 0, mtr = 0, ptr = 0, mlr = 0, smota = 0;
  double clr_f1 = 0, fp_per_frame = 0, motal = 0, motp_sum = 0;
};

// TrackEval's Identity fields.
struct IdentityResult {
  long long idtp = 0, idfn = 0, idfp = 0;
  double idf1 = 0, idr = 0, idp = 0;
};

struct MetricsResult {
  HotaResult hota;
  ClearResult clear;
  IdentityResult identity;
};

// Per-sequence metrics (TrackEval's eval_sequence, including its early returns for an empty tracker or an
// empty gt: there the derived ratios stay as TrackEval leaves them, e.g. CLEAR's MOTA = 0 and CLR_Frames
// = 0 for a sequence without gt). Throws std::invalid_argument if `seq` is inconsistent (sizes, id ranges).
HotaResult compute_hota(const SequenceData& seq);
ClearResult compute_clear(const SequenceData& seq);
IdentityResult compute_identity(const SequenceData& seq);
MetricsResult compute_metrics(const SequenceData& seq);

// TrackEval's combine_sequences: counts summed, AssA/AssRe/AssPr weighted by HOTA_TP, LocA by HOTA_TP,
// MOTP = sum MOTP_sum / sum CLR_TP, all derived fields recomputed. An empty list gives the all-zero
// combination TrackEval would produce (HOTA LocA = 1).
HotaResult combine_sequences(const std::vector<HotaResult>& seqs);
ClearResult combine_sequences(const std::vector<ClearResult>& seqs);
IdentityResult combine_sequences(const std::vector<IdentityResult>& seqs);
MetricsResult combine_sequences(const std::vector<MetricsResult>& seqs);

// Scalar fields under TrackEval's names (its summary_fields; array fields are the plain mean over the 19
// alphas, computed with numpy's summation order; counts as integral doubles):
// HOTA: HOTA DetA AssA DetRe DetPr AssRe AssPr LocA OWTA HOTA(0) LocA(0) HOTALocA(0)
// CLEAR: MOTA MOTP MODA CLR_Re CLR_Pr MTR PTR MLR sMOTA CLR_TP CLR_FN CLR_FP IDSW MT PT ML Frag
// Identity: IDF1 IDR IDP IDTP IDFN IDFP
std::map<std::string, double> summary_fields(const HotaResult& r);
std::map<std::string, double> summary_fields(const ClearResult& r);
std::map<std::string, double> summary_fields(const IdentityResult& r);
std::map<std::string, double> summary_fields(const MetricsResult& r);  // union of the three

// Mean of the 19 alpha values in numpy's (pairwise, 8-accumulator) summation order.
double alpha_mean(const AlphaArray& a);

namespace detail {
// numpy's pairwise summation of a contiguous array (bit-identical to np.sum on 1-D float64 data).
double numpy_sum(const double* data, long long n);
// Throws unless `seq` is self-consistent; `op` names the caller in the message.
void check_sequence(const SequenceData& seq, const char* op);
}  // namespace detail

}  // namespace depthmot::tracker::eval
