#include "tracker/byte_tracker.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <unordered_map>

#include "tracker/cascade.h"
#include "tracker/lap.h"

namespace depthmot::tracker {

ByteTrackConfig ByteTrackConfig::bytetrack() {
  return ByteTrackConfig{};
}

ByteTrackConfig ByteTrackConfig::depthmot(double conf_thres) {
  ByteTrackConfig c;
  c.track_thresh = conf_thres;
  c.low_includes_track_thresh = true;
  c.birth_offset = 0;
  c.match_thresh = 0.75;
  c.second_thresh = 0.3;
  c.unconfirmed_thresh = 0.8;
  c.fuse_score = false;
  c.kalman = KalmanKind::kXywhDepthMot;
  return c;
}

STrack::STrack(const Box& tlwh, double score_in, int cls_in, double depth_in, int det_index_in)
    : score(score_in), cls(cls_in), depth(depth_in), det_index(det_index_in), det_tlwh_(tlwh) {}

Box STrack::box() const {
  if (!has_kf) return det_tlwh_;
  return layout == StateLayout::kXywh ? Box::from_xywh(mean.head<4>()) : Box::from_xyah(mean.head<4>());
}

namespace {

KfMeasurement measurement(const Box& b, StateLayout layout) {
  return layout == StateLayout::kXywh ? b.xywh() : b.xyah();
}

}  // namespace

void STrack::activate(const KalmanFilterBase& kf, StateLayout layout_in, int frame_id_now, int& id_counter) {
  track_id = ++id_counter;
  layout = layout_in;
  kf.initiate(measurement(det_tlwh_, layout), mean, covariance);
  has_kf = true;
  tracklet_len = 0;
  state = TrackState::kTracked;
  if (frame_id_now == 1) is_activated = true;
  frame_id = frame_id_now;
  start_frame = frame_id_now;
}

void STrack::take_detection(const STrack& det) {
  score = det.score;
  cls = det.cls;
  depth = det.depth;
  det_index = det.det_index;
}

void STrack::re_activate(const STrack& det, const KalmanFilterBase& kf, int frame_id_now) {
  kf.update(mean, covariance, measurement(det.box(), layout));
  tracklet_len = 0;
  state = TrackState::kTracked;
  is_activated = true;
  frame_id = frame_id_now;
  take_detection(det);
}

void STrack::update(const STrack& det, const KalmanFilterBase& kf, int frame_id_now) {
  frame_id = frame_id_now;
  ++tracklet_len;
  kf.update(mean, covariance, measurement(det.box(), layout));
  state = TrackState::kTracked;
  is_activated = true;
  take_detection(det);
}

void multi_predict(const std::vector<STrackPtr>& tracks, const KalmanFilterBase& kf, bool zero_vw) {
  for (const auto& t : tracks)
    if (!t->has_kf) throw std::invalid_argument("[multi_predict] expected tracks with Kalman state");
  for (const auto& t : tracks) {
    if (t->state != TrackState::kTracked) {
      t->mean[7] = 0;
      if (zero_vw) t->mean[6] = 0;
    }
    kf.predict_batched(t->mean, t->covariance);
  }
}

namespace {

// Sorted ids of `tracks` in a per-thread buffer (these list operations run several times per frame: no
// hash-set nodes to allocate).
std::vector<int>& sorted_ids(const std::vector<STrackPtr>& tracks, int slot) {
  thread_local std::vector<int> buffers[2];
  std::vector<int>& ids = buffers[slot];
  ids.clear();
  for (const auto& t : tracks) ids.push_back(t->track_id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

bool contains(const std::vector<int>& sorted, int id) {
  return std::binary_search(sorted.begin(), sorted.end(), id);
}

}  // namespace

std::vector<STrackPtr> joint_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b) {
  std::vector<int>& exists = sorted_ids(a, 0);
  std::vector<STrackPtr> res = a;
  res.reserve(a.size() + b.size());
  for (const auto& t : b) {
    const auto it = std::lower_bound(exists.begin(), exists.end(), t->track_id);
    if (it != exists.end() && *it == t->track_id) continue;
    exists.insert(it, t->track_id);
    res.push_back(t);
  }
  return res;
}

namespace {

// Python dict semantics of sub_stracks: the members of a not removed, at the position of an id's first
// occurrence with the value of its last one (lists hold each id once in practice: then a plain filter).
template <typename Removed>
std::vector<STrackPtr> sub_by_ids(const std::vector<STrackPtr>& a, Removed removed) {
  const std::vector<int>& ids = sorted_ids(a, 1);
  const bool unique = std::adjacent_find(ids.begin(), ids.end()) == ids.end();
  std::vector<STrackPtr> res;
  res.reserve(a.size());
  if (unique) {
    for (const auto& t : a)
      if (!removed(t->track_id)) res.push_back(t);
    return res;
  }
  std::unordered_map<int, size_t> slot;
  for (const auto& t : a) {
    if (removed(t->track_id)) continue;
    auto [it, inserted] = slot.emplace(t->track_id, res.size());
    if (inserted)
      res.push_back(t);
    else
      res[it->second] = t;
  }
  return res;
}

std::vector<Box> boxes_of(const std::vector<STrackPtr>& tracks) {
  std::vector<Box> out;
  out.reserve(tracks.size());
  for (const auto& t : tracks) out.push_back(t->box());
  return out;
}

Eigen::VectorXd scores_of(const std::vector<STrackPtr>& tracks) {
  Eigen::VectorXd s(static_cast<Eigen::Index>(tracks.size()));
  for (size_t i = 0; i < tracks.size(); ++i) s[static_cast<Eigen::Index>(i)] = tracks[i]->score;
  return s;
}

template <typename Container>
const STrackPtr& at(const Container& c, int i) {
  return c[static_cast<size_t>(i)];
}

}  // namespace

std::vector<STrackPtr> sub_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b) {
  const std::vector<int>& ids = sorted_ids(b, 0);
  return sub_by_ids(a, [&](int id) { return contains(ids, id); });
}

void remove_duplicate_stracks(std::vector<STrackPtr>& tracked, std::vector<STrackPtr>& lost, double thresh) {
  if (tracked.empty() || lost.empty()) return;
  const Eigen::MatrixXd pdist = iou_distance(boxes_of(tracked), boxes_of(lost), true);
  std::vector<bool> dup_a(tracked.size(), false), dup_b(lost.size(), false);
  for (size_t p = 0; p < tracked.size(); ++p)
    for (size_t q = 0; q < lost.size(); ++q) {
      if (!(pdist(static_cast<Eigen::Index>(p), static_cast<Eigen::Index>(q)) < thresh)) continue;
      const int time_p = tracked[p]->frame_id - tracked[p]->start_frame;
      const int time_q = lost[q]->frame_id - lost[q]->start_frame;
      if (time_p > time_q)
        dup_b[q] = true;
      else
        dup_a[p] = true;
    }
  std::vector<STrackPtr> res_a, res_b;
  for (size_t p = 0; p < tracked.size(); ++p)
    if (!dup_a[p]) res_a.push_back(tracked[p]);
  for (size_t q = 0; q < lost.size(); ++q)
    if (!dup_b[q]) res_b.push_back(lost[q]);
  tracked = std::move(res_a);
  lost = std::move(res_b);
}

bool passes_output_filter(const TrackOutput& t, double min_box_area, double aspect_ratio_thresh) {
  const bool vertical = t.box.w / t.box.h > aspect_ratio_thresh;
  return t.box.w * t.box.h > min_box_area && !vertical;
}

ByteTracker::ByteTracker(ByteTrackConfig config)
    : config_(config),
      det_thresh_(config.track_thresh + config.birth_offset),
      max_time_lost_(static_cast<int>(config.frame_rate / 30.0 * config.track_buffer)),
      layout_(config.kalman == KalmanKind::kXyah ? StateLayout::kXyah : StateLayout::kXywh),
      kf_update_(config.kalman == KalmanKind::kXyah ? static_cast<const KalmanFilterBase*>(&kf_xyah_)
                                                    : &kf_xywh_),
      kf_predict_(config.kalman == KalmanKind::kXywh ? static_cast<const KalmanFilterBase*>(&kf_xywh_)
                                                     : &kf_xyah_) {
  if (!(config.frame_rate > 0) || config.track_buffer < 0)
    throw std::invalid_argument("[ByteTracker] expected frame_rate > 0 and track_buffer >= 0, got " +
                                std::to_string(config.frame_rate) + " and " +
                                std::to_string(config.track_buffer));
  if (config.depth_levels < 1 || config.depth_levels_low < 1)
    throw std::invalid_argument("[ByteTracker] expected depth levels >= 1, got " +
                                std::to_string(config.depth_levels) + " and " +
                                std::to_string(config.depth_levels_low));
}

double ByteTracker::depth_key(const STrack& t, int image_height) const {
  double d;
  bool larger_is_nearer;
  if (config_.depth_source == DepthSource::kPseudo) {
    const Box b = t.box();
    d = (image_height > 0 ? image_height : 2000) - (b.y1 + b.h);
    larger_is_nearer = false;
  } else {
    d = t.depth;
    larger_is_nearer = config_.depth_source == DepthSource::kDisparity;
    if (!std::isfinite(d))
      throw std::invalid_argument(
          "[ByteTracker] expected a finite depth for every detection with depth_levels > 1, got " +
          std::to_string(d));
  }
  // The cascade matches ascending keys first.
  return larger_is_nearer == config_.near_first ? -d : d;
}

std::vector<TrackOutput> ByteTracker::update(const std::vector<Detection>& dets, const FrameContext& ctx) {
  ++frame_id_;
  std::vector<STrackPtr> activated, refind, lost, removed;

  // Step 1: split detections (input order kept: it decides new-track ids).
  std::vector<STrackPtr> detections, detections_second;
  for (size_t i = 0; i < dets.size(); ++i) {
    const Detection& d = dets[i];
    const bool high = d.score > config_.track_thresh;
    const bool low = d.score > config_.low_thresh &&
                     (config_.low_includes_track_thresh ? !high : d.score < config_.track_thresh);
    if (high || low)
      (high ? detections : detections_second)
          .push_back(std::make_shared<STrack>(d.box, d.score, d.cls, d.depth, static_cast<int>(i)));
  }

  // Step 2: unconfirmed vs activated; the pool (tracked then lost) is predicted, unconfirmed are not.
  std::vector<STrackPtr> unconfirmed, tracked;
  for (const auto& t : tracked_stracks_) (t->is_activated ? tracked : unconfirmed).push_back(t);
  const std::vector<STrackPtr> pool = joint_stracks(tracked, lost_stracks_);
  multi_predict(pool, *kf_predict_, config_.kalman == KalmanKind::kXywh);

  // Camera motion on the predicted pool and on the (unpredicted) unconfirmed tracks.
  for (const std::vector<STrackPtr>* list : std::array<const std::vector<STrackPtr>*, 2>{&pool, &unconfirmed})
    for (const auto& t : *list) {
      if (ctx.warp != nullptr) apply_affine(*ctx.warp, layout_, t->mean, t->covariance);
      if (ctx.pose != nullptr) set_box(layout_, compensate_box(*ctx.pose, t->box()), t->mean);
    }

  // A matched Tracked track is updated, a matched Lost one re-activated (official order of both lists).
  auto apply_match = [&](const STrackPtr& track, const STrack& det) {
    if (track->state == TrackState::kTracked) {
      track->update(det, *kf_update_, frame_id_);
      activated.push_back(track);
    } else {
      track->re_activate(det, *kf_update_, frame_id_);
      refind.push_back(track);
    }
  };
  auto cascade = [&](const std::vector<STrackPtr>& tracks, const std::vector<STrackPtr>& ds, int levels,
                     double thresh, bool fuse) {
    CascadeInput in{boxes_of(tracks), {}, boxes_of(ds), {}, scores_of(ds)};
    for (const auto& t : tracks) in.track_keys.push_back(levels > 1 ? depth_key(*t, ctx.image_height) : 0);
    for (const auto& d : ds) in.det_keys.push_back(levels > 1 ? depth_key(*d, ctx.image_height) : 0);
    CascadeResult r = depth_cascade_match(in, levels, thresh, fuse);
    for (const auto& [it, id] : r.matches) apply_match(at(tracks, it), *at(ds, id));
    return r;
  };

  // Stage 1: high-score detections vs the whole pool.
  const CascadeResult first =
      cascade(pool, detections, config_.depth_levels, config_.match_thresh, config_.fuse_score);

  // Stage 2: low-score detections vs the unmatched pool tracks that are still Tracked (no score fusion).
  std::vector<STrackPtr> r_tracked;
  for (int i : first.unmatched_tracks)
    if (at(pool, i)->state == TrackState::kTracked) r_tracked.push_back(at(pool, i));
  const CascadeResult second =
      cascade(r_tracked, detections_second, config_.depth_levels_low, config_.second_thresh, false);
  for (int it : second.unmatched_tracks) {
    const STrackPtr& track = at(r_tracked, it);
    if (track->state != TrackState::kLost) {
      track->mark_lost();
      lost.push_back(track);
    }
  }

  // Unconfirmed stage: leftover high detections vs last frame's new tracks (at their initial position).
  std::vector<STrackPtr> left;
  for (int j : first.unmatched_dets) left.push_back(at(detections, j));
  Eigen::MatrixXd dists = iou_distance(boxes_of(unconfirmed), boxes_of(left), true);
  if (config_.fuse_score) dists = fuse_score(dists, scores_of(left));
  const Assignment third = linear_assignment(dists, config_.unconfirmed_thresh);
  for (const auto& [it, id] : third.matches) {
    const STrackPtr& track = at(unconfirmed, it);
    track->update(*at(left, id), *kf_update_, frame_id_);
    activated.push_back(track);
  }
  for (int it : third.unmatched_rows) {
    const STrackPtr& track = at(unconfirmed, it);
    track->mark_removed();
    removed.push_back(track);
  }

  // Births.
  for (int j : third.unmatched_cols) {
    const STrackPtr& track = at(left, j);
    if (track->score < det_thresh_) continue;
    track->activate(*kf_update_, layout_, frame_id_, id_counter_);
    activated.push_back(track);
  }

  // Expiry of lost tracks (matching already happened, so a track is recoverable up to max_time_lost).
  for (const auto& track : lost_stracks_)
    if (frame_id_ - track->end_frame() > max_time_lost_) {
      track->mark_removed();
      removed.push_back(track);
    }

  // Merge, in the official order: lost_stracks is filtered by the removed list *before* this frame's
  // removals are appended, so a track expired now stays in lost_stracks (state Removed) for one more
  // frame and can still be re-found by a high-score detection then.
  std::vector<STrackPtr> still_tracked;
  for (const auto& t : tracked_stracks_)
    if (t->state == TrackState::kTracked) still_tracked.push_back(t);
  tracked_stracks_ = joint_stracks(joint_stracks(still_tracked, activated), refind);
  lost_stracks_ = sub_stracks(lost_stracks_, tracked_stracks_);
  lost_stracks_.insert(lost_stracks_.end(), lost.begin(), lost.end());
  lost_stracks_ = sub_by_ids(lost_stracks_, [&](int id) { return removed_ids_.count(id) > 0; });
  for (const auto& t : removed) removed_ids_.insert(t->track_id);
  if (config_.remove_duplicates)
    remove_duplicate_stracks(tracked_stracks_, lost_stracks_, config_.duplicate_thresh);

  std::vector<TrackOutput> out;
  for (const auto& t : tracked_stracks_)
    if (t->is_activated)
      out.push_back(TrackOutput{t->track_id, t->box(), t->score, t->cls, t->depth,
                                t->frame_id == frame_id_ ? t->det_index : -1});
  return out;
}

}  // namespace depthmot::tracker
