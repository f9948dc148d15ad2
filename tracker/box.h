#pragma once
// Box conventions and IoU costs shared by the ByteTrack-family and SORT-family trackers.
//
// Conventions (trackers.md section 0.1): tlwh = (x1, y1, w, h); tlbr = (x1, y1, x2, y2) with
// x2 = x1 + w (no +1); xyah = (cx, cy, w / h, h); xywh = (cx, cy, w, h). Like ByteTrack's STrack, a Box
// stores tlwh and derives everything else with the same floating-point operations as the Python code,
// so a tlbr -> Box -> tlbr round trip reproduces the Python values bit for bit.
#include <Eigen/Core>
#include <vector>

namespace depthmot::tracker {

struct Box {
  double x1 = 0, y1 = 0, w = 0, h = 0;  // tlwh

  static Box from_tlwh(double x1, double y1, double w, double h) { return Box{x1, y1, w, h}; }
  static Box from_tlwh(const Eigen::Vector4d& v) { return Box{v[0], v[1], v[2], v[3]}; }
  // w = x2 - x1, h = y2 - y1 (STrack.tlbr_to_tlwh).
  static Box from_tlbr(const Eigen::Vector4d& v);
  // From a ByteTrack KF mean (cx, cy, a, h): w = a * h, x1 = cx - w / 2 (STrack.tlwh).
  static Box from_xyah(const Eigen::Vector4d& v);
  // From a BoT-SORT KF mean (cx, cy, w, h): x1 = cx - w / 2.
  static Box from_xywh(const Eigen::Vector4d& v);

  Eigen::Vector4d tlwh() const { return {x1, y1, w, h}; }
  Eigen::Vector4d tlbr() const { return {x1, y1, x1 + w, y1 + h}; }
  // (x1 + w / 2, y1 + h / 2, w / h, h) (STrack.tlwh_to_xyah).
  Eigen::Vector4d xyah() const;
  // (x1 + w / 2, y1 + h / 2, w, h) (BoT-SORT STrack.tlwh_to_xywh).
  Eigen::Vector4d xywh() const;
};

// Pairwise IoU, result (a.size() x b.size()).
// plus_one = true: cython_bbox.bbox_overlaps ("+1 pixel": areas (x2-x1+1)(y2-y1+1), intersection sides
//   min(x2)-max(x1)+1, overlap only if both sides > 0), used by ByteTrack / BoT-SORT / SparseTrack /
//   DepthMOT on the boxes' tlbr.
// plus_one = false: SORT / OC-SORT iou_batch (continuous areas, intersection sides clipped at 0; a pair of
//   zero-area boxes gives 0 / 0 = NaN as in numpy).
Eigen::MatrixXd iou_matrix(const std::vector<Box>& a, const std::vector<Box>& b, bool plus_one);
// Same on tlbr rows (N x 4 and M x 4).
Eigen::MatrixXd iou_matrix_tlbr(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, bool plus_one);

// ByteTrack matching.iou_distance: 1 - IoU with the "+1" convention (plus_one selectable).
Eigen::MatrixXd iou_distance(const std::vector<Box>& a, const std::vector<Box>& b, bool plus_one = true);
// The "+1" iou_distance written to out (column-major a.size() x b.size(), out[i + j * a.size()]) without
// allocating: the trackers' hot path.
void iou_distance_into(const std::vector<Box>& a, const std::vector<Box>& b, double* out);

// ByteTrack matching.fuse_score: cost'(i, j) = 1 - (1 - cost(i, j)) * det_scores[j];
// cost is (tracks x detections), det_scores has one entry per column. Empty cost is returned unchanged.
Eigen::MatrixXd fuse_score(const Eigen::MatrixXd& cost, const Eigen::VectorXd& det_scores);
void fuse_score_inplace(Eigen::Ref<Eigen::MatrixXd> cost, const Eigen::VectorXd& det_scores);

}  // namespace depthmot::tracker
