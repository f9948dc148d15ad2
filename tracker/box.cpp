#include "tracker/box.h"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

// Keep a*b+c as two roundings (no FMA contraction) so values match numpy bit for bit.
#pragma GCC optimize("fp-contract=off")

namespace depthmot::tracker {

Box Box::from_tlbr(const Eigen::Vector4d& v) {
  return Box{v[0], v[1], v[2] - v[0], v[3] - v[1]};
}

Box Box::from_xyah(const Eigen::Vector4d& v) {
  const double w = v[2] * v[3];
  return Box{v[0] - w / 2, v[1] - v[3] / 2, w, v[3]};
}

Box Box::from_xywh(const Eigen::Vector4d& v) {
  return Box{v[0] - v[2] / 2, v[1] - v[3] / 2, v[2], v[3]};
}

Eigen::Vector4d Box::xyah() const {
  return {x1 + w / 2, y1 + h / 2, w / h, h};
}

Eigen::Vector4d Box::xywh() const {
  return {x1 + w / 2, y1 + h / 2, w, h};
}

namespace {

Eigen::MatrixXd to_tlbr_rows(const std::vector<Box>& boxes) {
  Eigen::MatrixXd m(static_cast<Eigen::Index>(boxes.size()), 4);
  for (size_t i = 0; i < boxes.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = boxes[i].tlbr().transpose();
  return m;
}

}  // namespace

Eigen::MatrixXd iou_matrix_tlbr(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, bool plus_one) {
  if ((a.rows() > 0 && a.cols() != 4) || (b.rows() > 0 && b.cols() != 4))
    throw std::invalid_argument("[iou_matrix] expected N x 4 and M x 4 tlbr boxes, got " +
                                std::to_string(a.rows()) + " x " + std::to_string(a.cols()) + " and " +
                                std::to_string(b.rows()) + " x " + std::to_string(b.cols()));
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(a.rows(), b.rows());
  for (Eigen::Index k = 0; k < b.rows(); ++k) {
    if (plus_one) {
      // Operation order of cython_bbox.bbox_overlaps.
      const double box_area = (b(k, 2) - b(k, 0) + 1) * (b(k, 3) - b(k, 1) + 1);
      for (Eigen::Index n = 0; n < a.rows(); ++n) {
        const double iw = std::min(a(n, 2), b(k, 2)) - std::max(a(n, 0), b(k, 0)) + 1;
        if (!(iw > 0)) continue;
        const double ih = std::min(a(n, 3), b(k, 3)) - std::max(a(n, 1), b(k, 1)) + 1;
        if (!(ih > 0)) continue;
        const double ua = (a(n, 2) - a(n, 0) + 1) * (a(n, 3) - a(n, 1) + 1) + box_area - iw * ih;
        out(n, k) = iw * ih / ua;
      }
    } else {
      // Operation order of SORT's iou_batch (numpy maximum/minimum).
      for (Eigen::Index n = 0; n < a.rows(); ++n) {
        const double xx1 = std::max(a(n, 0), b(k, 0)), yy1 = std::max(a(n, 1), b(k, 1));
        const double xx2 = std::min(a(n, 2), b(k, 2)), yy2 = std::min(a(n, 3), b(k, 3));
        const double w = std::max(0.0, xx2 - xx1), h = std::max(0.0, yy2 - yy1);
        const double wh = w * h;
        out(n, k) =
            wh / ((a(n, 2) - a(n, 0)) * (a(n, 3) - a(n, 1)) + (b(k, 2) - b(k, 0)) * (b(k, 3) - b(k, 1)) - wh);
      }
    }
  }
  return out;
}

Eigen::MatrixXd iou_matrix(const std::vector<Box>& a, const std::vector<Box>& b, bool plus_one) {
  return iou_matrix_tlbr(to_tlbr_rows(a), to_tlbr_rows(b), plus_one);
}

void iou_distance_into(const std::vector<Box>& a, const std::vector<Box>& b, double* out) {
  // Structure of arrays of a's tlbr and "+1" areas, reused across calls (per thread).
  thread_local std::vector<double> soa;
  const size_t n = a.size();
  soa.resize(5 * n);
  double *x1 = soa.data(), *y1 = x1 + n, *x2 = y1 + n, *y2 = x2 + n, *area = y2 + n;
  for (size_t i = 0; i < n; ++i) {
    x1[i] = a[i].x1;
    y1[i] = a[i].y1;
    x2[i] = a[i].x1 + a[i].w;
    y2[i] = a[i].y1 + a[i].h;
    area[i] = (x2[i] - x1[i] + 1) * (y2[i] - y1[i] + 1);
  }
  for (size_t k = 0; k < b.size(); ++k) {
    const double bx1 = b[k].x1, by1 = b[k].y1, bx2 = b[k].x1 + b[k].w, by2 = b[k].y1 + b[k].h;
    const double box_area = (bx2 - bx1 + 1) * (by2 - by1 + 1);
    double* col = out + k * n;
    // Branch-free form of the loop above (same operations, so the same bits where the pair overlaps).
    for (size_t i = 0; i < n; ++i) {
      const double iw = std::min(x2[i], bx2) - std::max(x1[i], bx1) + 1;
      const double ih = std::min(y2[i], by2) - std::max(y1[i], by1) + 1;
      const double inter = iw * ih;
      const double ua = area[i] + box_area - inter;
      col[i] = 1 - (iw > 0 && ih > 0 ? inter / ua : 0.0);
    }
  }
}

Eigen::MatrixXd iou_distance(const std::vector<Box>& a, const std::vector<Box>& b, bool plus_one) {
  if (!plus_one) return (1.0 - iou_matrix(a, b, false).array()).matrix();
  Eigen::MatrixXd out(static_cast<Eigen::Index>(a.size()), static_cast<Eigen::Index>(b.size()));
  iou_distance_into(a, b, out.data());
  return out;
}

void fuse_score_inplace(Eigen::Ref<Eigen::MatrixXd> cost, const Eigen::VectorXd& det_scores) {
  if (cost.size() == 0) return;
  if (det_scores.size() != cost.cols())
    throw std::invalid_argument("[fuse_score] expected one score per column (" + std::to_string(cost.cols()) +
                                "), got " + std::to_string(det_scores.size()));
  for (Eigen::Index j = 0; j < cost.cols(); ++j)
    for (Eigen::Index i = 0; i < cost.rows(); ++i) cost(i, j) = 1 - (1 - cost(i, j)) * det_scores[j];
}

Eigen::MatrixXd fuse_score(const Eigen::MatrixXd& cost, const Eigen::VectorXd& det_scores) {
  if (cost.size() == 0) return cost;
  if (det_scores.size() != cost.cols())
    throw std::invalid_argument("[fuse_score] expected one score per column (" + std::to_string(cost.cols()) +
                                "), got " + std::to_string(det_scores.size()));
  Eigen::MatrixXd out = cost;
  fuse_score_inplace(out, det_scores);
  return out;
}

}  // namespace depthmot::tracker
