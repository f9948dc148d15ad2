#include "tracker/sort.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "tracker/lap.h"

// Keep a*b+c as two roundings (no FMA contraction) so scalar formulas match numpy.
#pragma GCC optimize("fp-contract=off")

namespace depthmot::tracker {

namespace {

// Plain ascending-k product for these tiny fixed-size matrices (keeps Eigen's GEMM kernels out).
template <int R, int K, int C>
Eigen::Matrix<double, R, C> mul(const Eigen::Matrix<double, R, K>& a, const Eigen::Matrix<double, K, C>& b) {
  Eigen::Matrix<double, R, C> out;
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < C; ++j) {
      double acc = 0;
      for (int k = 0; k < K; ++k) acc += a(i, k) * b(k, j);
      out(i, j) = acc;
    }
  return out;
}

// numpy.linalg.inv = LAPACK gesv(S, I): LU with partial pivoting, then forward / back substitution per
// column.
Eigen::Matrix4d inverse4(Eigen::Matrix4d lu) {
  int perm[4] = {0, 1, 2, 3};
  for (int c = 0; c < 4; ++c) {
    int p = c;
    for (int r = c + 1; r < 4; ++r)
      if (std::abs(lu(r, c)) > std::abs(lu(p, c))) p = r;
    if (p != c) {
      lu.row(p).swap(lu.row(c));
      std::swap(perm[p], perm[c]);
    }
    for (int r = c + 1; r < 4; ++r) {
      lu(r, c) /= lu(c, c);
      for (int k = c + 1; k < 4; ++k) lu(r, k) -= lu(r, c) * lu(c, k);
    }
  }
  Eigen::Matrix4d inv;
  for (int j = 0; j < 4; ++j) {
    double v[4];
    for (int i = 0; i < 4; ++i) v[i] = perm[i] == j ? 1.0 : 0.0;
    for (int i = 1; i < 4; ++i)
      for (int k = 0; k < i; ++k) v[i] -= lu(i, k) * v[k];
    for (int i = 3; i >= 0; --i) {
      for (int k = i + 1; k < 4; ++k) v[i] -= lu(i, k) * v[k];
      v[i] /= lu(i, i);
    }
    for (int i = 0; i < 4; ++i) inv(i, j) = v[i];
  }
  return inv;
}

}  // namespace

Eigen::Matrix<double, 7, 7> SortKalman::F() {
  Eigen::Matrix<double, 7, 7> f = Eigen::Matrix<double, 7, 7>::Identity();
  f(0, 4) = f(1, 5) = f(2, 6) = 1;
  return f;
}

Eigen::Matrix<double, 4, 7> SortKalman::H() {
  Eigen::Matrix<double, 4, 7> h = Eigen::Matrix<double, 4, 7>::Zero();
  h.leftCols<4>().setIdentity();
  return h;
}

Eigen::Matrix4d SortKalman::R() {
  Eigen::Matrix4d r = Eigen::Matrix4d::Identity();
  r.bottomRightCorner<2, 2>() *= 10.0;
  return r;
}

SortCov SortKalman::P0() {
  SortCov p = SortCov::Identity();
  p.bottomRightCorner<3, 3>() *= 1000.0;
  p *= 10.0;
  return p;
}

SortCov SortKalman::Q() {
  // Same multiplications as sort.py: Q[-1, -1] *= 0.01, then Q[4:, 4:] *= 0.01.
  SortCov q = SortCov::Identity();
  q(6, 6) *= 0.01;
  q.bottomRightCorner<3, 3>() *= 0.01;
  return q;
}

Eigen::Vector4d SortKalman::z_from_tlbr(const Eigen::Vector4d& b) {
  const double w = b[2] - b[0], h = b[3] - b[1];
  return {b[0] + w / 2.0, b[1] + h / 2.0, w * h, w / h};
}

Eigen::Vector4d SortKalman::tlbr_from_state(const SortState& x) {
  const double w = std::sqrt(x[2] * x[3]);
  const double h = x[2] / w;
  return {x[0] - w / 2.0, x[1] - h / 2.0, x[0] + w / 2.0, x[1] + h / 2.0};
}

void SortKalman::initiate(const Eigen::Vector4d& z, SortState& x, SortCov& P) {
  x.setZero();
  x.head<4>() = z;
  P = P0();
}

void SortKalman::predict(SortState& x, SortCov& P) {
  // F only adds velocities, so F x and (F P) F^T reduce to explicit sums; the association below is the one
  // of numpy's dot (exact zeros added elsewhere do not change the result).
  for (int i = 0; i < 3; ++i) x[i] = x[i] + x[i + 4];
  SortCov fp = P;
  for (int i = 0; i < 3; ++i) fp.row(i) = P.row(i) + P.row(i + 4);
  SortCov fpf = fp;
  for (int j = 0; j < 3; ++j) fpf.col(j) = fp.col(j) + fp.col(j + 4);
  P = fpf + Q();
}

void SortKalman::update(SortState& x, SortCov& P, const Eigen::Vector4d& z) {
  const Eigen::Matrix4d r = R();
  const Eigen::Vector4d y = z - x.head<4>();
  const Eigen::Matrix<double, 7, 4> pht = P.leftCols<4>();  // P H^T
  const Eigen::Matrix4d s = P.topLeftCorner<4, 4>() + r;    // H P H^T + R
  const Eigen::Matrix4d si = inverse4(s);
  const Eigen::Matrix<double, 7, 4> k = mul<7, 4, 4>(pht, si);
  x = x + mul<7, 4, 1>(k, y);
  SortCov i_kh = SortCov::Identity();
  i_kh.leftCols<4>() -= k;  // I - K H
  const SortCov a = mul<7, 7, 7>(i_kh, P);
  const Eigen::Matrix<double, 7, 4> kr = mul<7, 4, 4>(k, r);
  P = mul<7, 7, 7>(a, i_kh.transpose()) + mul<7, 4, 7>(kr, k.transpose());
}

Eigen::Vector4d SortTrack::predict() {
  if (x[6] + x[2] <= 0) x[6] *= 0.0;
  SortKalman::predict(x, P);
  age += 1;
  if (time_since_update > 0) hit_streak = 0;
  time_since_update += 1;
  return tlbr();
}

void SortTrack::update(const Eigen::Vector4d& tlbr) {
  time_since_update = 0;
  hits += 1;
  hit_streak += 1;
  SortKalman::update(x, P, SortKalman::z_from_tlbr(tlbr));
}

SortAssociation sort_associate(const Eigen::MatrixXd& iou, double thr) {
  SortAssociation out;
  const int nd = static_cast<int>(iou.rows()), nt = static_cast<int>(iou.cols());
  std::vector<std::pair<int, int>> cand;
  if (nd > 0 && nt > 0) {
    std::vector<int> row_sum(nd, 0), col_sum(nt, 0);
    for (int d = 0; d < nd; ++d)
      for (int t = 0; t < nt; ++t)
        if (iou(d, t) > thr) ++row_sum[d], ++col_sum[t];
    const int max_row = *std::max_element(row_sum.begin(), row_sum.end());
    const int max_col = *std::max_element(col_sum.begin(), col_sum.end());
    if (max_row == 1 && max_col == 1) {
      out.used_shortcut = true;
      for (int d = 0; d < nd; ++d)
        for (int t = 0; t < nt; ++t)
          if (iou(d, t) > thr) cand.emplace_back(d, t);
    } else {
      Eigen::MatrixXd cost(nd, nt);
      for (int d = 0; d < nd; ++d)
        for (int t = 0; t < nt; ++t) cost(d, t) = std::isfinite(iou(d, t)) ? -iou(d, t) : 0.0;
      cand = linear_sum_assignment(cost);
    }
  }
  std::vector<char> det_cand(nd, 0), trk_cand(nt, 0);
  for (const auto& [d, t] : cand) det_cand[d] = trk_cand[t] = 1;
  for (int d = 0; d < nd; ++d)
    if (!det_cand[d]) out.unmatched_dets.push_back(d);
  for (int t = 0; t < nt; ++t)
    if (!trk_cand[t]) out.unmatched_trks.push_back(t);
  for (const auto& [d, t] : cand) {
    const double v = iou(d, t);
    if (!std::isfinite(v) || v < thr) {
      out.unmatched_dets.push_back(d);
      out.unmatched_trks.push_back(t);
    } else {
      out.matches.emplace_back(d, t);
    }
  }
  return out;
}

SortTracker::SortTracker(SortConfig config) : config_(config) {
  if (config_.max_age < 0 || config_.min_hits < 0 || !std::isfinite(config_.iou_threshold))
    throw std::invalid_argument(
        "[SortTracker] expected max_age >= 0, min_hits >= 0 and a finite iou_threshold, "
        "got " +
        std::to_string(config_.max_age) + ", " + std::to_string(config_.min_hits) + ", " +
        std::to_string(config_.iou_threshold));
}

std::vector<TrackOutput> SortTracker::update(const std::vector<Detection>& dets) {
  const int nd = static_cast<int>(dets.size());
  Eigen::MatrixXd det_tlbr(nd, 4);
  for (int i = 0; i < nd; ++i) {
    const Eigen::Vector4d b = dets[i].box.tlbr();
    if (!b.allFinite())
      throw std::invalid_argument(
          "[SortTracker::update] expected finite detection boxes, got a non-finite box "
          "at index " +
          std::to_string(i));
    det_tlbr.row(i) = b.transpose();
  }
  ++frame_count_;

  // 1. Predict every track; drop those whose prediction is not finite.
  std::vector<Eigen::Vector4d> preds;
  std::vector<SortTrack> kept;
  kept.reserve(tracks_.size());
  for (SortTrack& t : tracks_) {
    const Eigen::Vector4d p = t.predict();
    t.det_index = -1;
    if (!p.allFinite()) continue;
    preds.push_back(p);
    kept.push_back(std::move(t));
  }
  tracks_ = std::move(kept);

  // 2. Associate detections (rows) with predicted boxes (columns).
  SortAssociation assoc;
  last_used_shortcut_ = false;
  if (tracks_.empty()) {
    for (int i = 0; i < nd; ++i) assoc.unmatched_dets.push_back(i);
  } else {
    Eigen::MatrixXd trk_tlbr(static_cast<Eigen::Index>(preds.size()), 4);
    for (size_t i = 0; i < preds.size(); ++i)
      trk_tlbr.row(static_cast<Eigen::Index>(i)) = preds[i].transpose();
    assoc = sort_associate(iou_matrix_tlbr(det_tlbr, trk_tlbr, false), config_.iou_threshold);
    last_used_shortcut_ = assoc.used_shortcut;
  }

  // 3. Update matched tracks.
  for (const auto& [d, t] : assoc.matches) {
    SortTrack& trk = tracks_[t];
    trk.update(det_tlbr.row(d).transpose());
    trk.score = dets[d].score;
    trk.cls = dets[d].cls;
    trk.depth = dets[d].depth;
    trk.det_index = d;
  }

  // 4. New tracks, in the official order of unmatched detections.
  for (int d : assoc.unmatched_dets) {
    SortTrack trk;
    SortKalman::initiate(SortKalman::z_from_tlbr(det_tlbr.row(d).transpose()), trk.x, trk.P);
    trk.track_id = ++id_counter_;
    trk.score = dets[d].score;
    trk.cls = dets[d].cls;
    trk.depth = dets[d].depth;
    trk.det_index = d;
    tracks_.push_back(std::move(trk));
  }

  // 5. Output in reverse creation order, then delete dead tracks.
  std::vector<TrackOutput> out;
  for (auto it = tracks_.rbegin(); it != tracks_.rend(); ++it) {
    if (it->time_since_update < 1 &&
        (it->hit_streak >= config_.min_hits || frame_count_ <= config_.min_hits)) {
      TrackOutput o;
      o.track_id = it->track_id;
      o.box = Box::from_tlbr(it->tlbr());
      o.score = it->score;
      o.cls = it->cls;
      o.depth = it->depth;
      o.det_index = it->det_index;
      out.push_back(o);
    }
  }
  tracks_.erase(std::remove_if(tracks_.begin(), tracks_.end(),
                               [&](const SortTrack& t) { return t.time_since_update > config_.max_age; }),
                tracks_.end());
  return out;
}

}  // namespace depthmot::tracker
