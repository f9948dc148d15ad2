#include "tracker/cascade.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "tracker/lap.h"

namespace depthmot::tracker {

std::vector<std::vector<int>> depth_levels(const std::vector<double>& keys, int levels) {
  if (levels < 1)
    throw std::invalid_argument("[depth_levels] expected levels >= 1, got " + std::to_string(levels));
  if (keys.empty()) return {};
  for (double k : keys)
    if (std::isnan(k)) throw std::invalid_argument("[depth_levels] expected finite depth keys, got NaN");
  const double d_min = *std::min_element(keys.begin(), keys.end());
  const double d_max = *std::max_element(keys.begin(), keys.end());
  std::vector<double> edges;
  if (d_min == d_max) {
    edges = {d_min};
  } else {
    const double step = (d_max - d_min + 1) / levels;
    // numpy.arange(d_min, d_max, step): ceil((stop - start) / step) values start + i * step.
    const auto n = static_cast<int64_t>(std::ceil((d_max - d_min) / step));
    for (int64_t i = 0; i < n; ++i) edges.push_back(d_min + static_cast<double>(i) * step);
    if (edges.back() < d_max) {
      edges.push_back(d_max);
      edges.front() = std::floor(edges.front());
      edges.back() = std::ceil(edges.back());
    }
  }
  // get_sub_mask: a level per edge after the first, the last one closed; a single edge is one closed level.
  std::vector<std::vector<int>> out;
  double lc = edges.front();
  for (double d : edges) {
    const bool last = d == edges.back();
    if (d > edges.front() && !last) {
      std::vector<int> level;
      for (size_t i = 0; i < keys.size(); ++i)
        if (keys[i] >= lc && keys[i] < d) level.push_back(static_cast<int>(i));
      out.push_back(std::move(level));
    } else if (last) {
      std::vector<int> level;
      for (size_t i = 0; i < keys.size(); ++i)
        if (keys[i] >= lc && keys[i] <= d) level.push_back(static_cast<int>(i));
      out.push_back(std::move(level));
    }
    lc = d;
  }
  return out;
}

CascadeResult depth_cascade_match(const CascadeInput& in, int levels, double thresh, bool fuse) {
  const size_t nt = in.track_boxes.size(), nd = in.det_boxes.size();
  if (in.track_keys.size() != nt || in.det_keys.size() != nd ||
      (fuse && static_cast<size_t>(in.det_scores.size()) != nd))
    throw std::invalid_argument(
        "[depth_cascade_match] expected one key per box (and one score per detection), got " +
        std::to_string(nt) + " tracks / " + std::to_string(in.track_keys.size()) + " keys, " +
        std::to_string(nd) + " detections / " + std::to_string(in.det_keys.size()) + " keys / " +
        std::to_string(in.det_scores.size()) + " scores");
  CascadeResult res;
  if (nt == 0) {
    for (size_t j = 0; j < nd; ++j) res.unmatched_dets.push_back(static_cast<int>(j));
    return res;
  }
  const auto det_levels = depth_levels(in.det_keys, levels);
  const auto track_levels = depth_levels(in.track_keys, levels);
  const size_t common = std::min(det_levels.size(), track_levels.size());
  std::vector<int> set_aside_dets, set_aside_tracks;
  for (size_t k = common; k < det_levels.size(); ++k)
    set_aside_dets.insert(set_aside_dets.end(), det_levels[k].begin(), det_levels[k].end());
  for (size_t k = common; k < track_levels.size(); ++k)
    set_aside_tracks.insert(set_aside_tracks.end(), track_levels[k].begin(), track_levels[k].end());

  std::vector<int> left_dets, left_tracks;
  for (size_t k = 0; k < common; ++k) {
    std::vector<int> dets = det_levels[k], tracks = track_levels[k];
    dets.insert(dets.end(), left_dets.begin(), left_dets.end());
    tracks.insert(tracks.end(), left_tracks.begin(), left_tracks.end());
    thread_local std::vector<Box> tb, db;
    thread_local std::vector<double> buf;  // cost matrices reused across calls: no page faults per frame
    tb.clear();
    db.clear();
    Eigen::VectorXd scores(static_cast<Eigen::Index>(dets.size()));
    for (int t : tracks) tb.push_back(in.track_boxes[static_cast<size_t>(t)]);
    for (size_t j = 0; j < dets.size(); ++j) {
      db.push_back(in.det_boxes[static_cast<size_t>(dets[j])]);
      if (fuse) scores[static_cast<Eigen::Index>(j)] = in.det_scores[dets[j]];
    }
    if (buf.size() < tb.size() * db.size()) buf.resize(tb.size() * db.size());
    Eigen::Map<Eigen::MatrixXd> cost(buf.data(), static_cast<Eigen::Index>(tb.size()),
                                     static_cast<Eigen::Index>(db.size()));
    iou_distance_into(tb, db, buf.data());
    if (fuse) fuse_score_inplace(cost, scores);
    const Assignment a = linear_assignment(cost, thresh);
    for (const auto& [r, c] : a.matches)
      res.matches.emplace_back(tracks[static_cast<size_t>(r)], dets[static_cast<size_t>(c)]);
    left_tracks.clear();
    left_dets.clear();
    for (int r : a.unmatched_rows) left_tracks.push_back(tracks[static_cast<size_t>(r)]);
    for (int c : a.unmatched_cols) left_dets.push_back(dets[static_cast<size_t>(c)]);
  }
  res.unmatched_tracks = std::move(left_tracks);
  res.unmatched_tracks.insert(res.unmatched_tracks.end(), set_aside_tracks.begin(), set_aside_tracks.end());
  res.unmatched_dets = std::move(left_dets);
  res.unmatched_dets.insert(res.unmatched_dets.end(), set_aside_dets.begin(), set_aside_dets.end());
  return res;
}

}  // namespace depthmot::tracker
