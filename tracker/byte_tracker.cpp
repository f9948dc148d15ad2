#include "tracker/byte_tracker.h"

#include <stdexcept>
#include <string>
#include <unordered_map>

#include "tracker/lap.h"

namespace depthmot::tracker {

STrack::STrack(const Box& tlwh, double score_in) : score(score_in), det_tlwh_(tlwh) {}

Box STrack::box() const {
  return has_kf ? Box::from_xyah(mean.head<4>()) : det_tlwh_;
}

void STrack::activate(const ByteTrackKalman& kf, int frame_id_now, int& id_counter) {
  track_id = ++id_counter;
  kf.initiate(det_tlwh_.xyah(), mean, covariance);
  has_kf = true;
  tracklet_len = 0;
  state = TrackState::kTracked;
  if (frame_id_now == 1) is_activated = true;
  frame_id = frame_id_now;
  start_frame = frame_id_now;
}

void STrack::re_activate(const STrack& det, const ByteTrackKalman& kf, int frame_id_now, bool new_id,
                         int* id_counter) {
  kf.update(mean, covariance, det.box().xyah());
  tracklet_len = 0;
  state = TrackState::kTracked;
  is_activated = true;
  frame_id = frame_id_now;
  if (new_id) {
    if (id_counter == nullptr)
      throw std::invalid_argument("[re_activate] expected an id counter with new_id");
    track_id = ++*id_counter;
  }
  score = det.score;
}

void STrack::update(const STrack& det, const ByteTrackKalman& kf, int frame_id_now) {
  frame_id = frame_id_now;
  ++tracklet_len;
  kf.update(mean, covariance, det.box().xyah());
  state = TrackState::kTracked;
  is_activated = true;
  score = det.score;
}

void multi_predict(const std::vector<STrackPtr>& tracks, const ByteTrackKalman& kf) {
  if (tracks.empty()) return;
  std::vector<KfMean> means;
  std::vector<KfCov> covs;
  means.reserve(tracks.size());
  covs.reserve(tracks.size());
  for (const auto& t : tracks) {
    if (!t->has_kf) throw std::invalid_argument("[multi_predict] expected tracks with Kalman state");
    means.push_back(t->mean);
    if (t->state != TrackState::kTracked) means.back()[7] = 0;
    covs.push_back(t->covariance);
  }
  kf.multi_predict(means, covs);
  for (size_t i = 0; i < tracks.size(); ++i) {
    tracks[i]->mean = means[i];
    tracks[i]->covariance = covs[i];
  }
}

std::vector<STrackPtr> joint_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b) {
  std::unordered_set<int> exists;
  std::vector<STrackPtr> res;
  res.reserve(a.size() + b.size());
  for (const auto& t : a) {
    exists.insert(t->track_id);
    res.push_back(t);
  }
  for (const auto& t : b)
    if (exists.insert(t->track_id).second) res.push_back(t);
  return res;
}

namespace {

// Python dict semantics of sub_stracks: position of the first occurrence, value of the last one.
std::vector<STrackPtr> sub_by_ids(const std::vector<STrackPtr>& a, const std::unordered_set<int>& ids) {
  std::unordered_map<int, size_t> slot;
  std::vector<STrackPtr> res;
  for (const auto& t : a) {
    if (ids.count(t->track_id)) continue;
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

}  // namespace

std::vector<STrackPtr> sub_stracks(const std::vector<STrackPtr>& a, const std::vector<STrackPtr>& b) {
  std::unordered_set<int> ids;
  for (const auto& t : b) ids.insert(t->track_id);
  return sub_by_ids(a, ids);
}

void remove_duplicate_stracks(std::vector<STrackPtr>& tracked, std::vector<STrackPtr>& lost) {
  if (tracked.empty() || lost.empty()) return;
  const Eigen::MatrixXd pdist = iou_distance(boxes_of(tracked), boxes_of(lost), true);
  std::vector<bool> dup_a(tracked.size(), false), dup_b(lost.size(), false);
  for (size_t p = 0; p < tracked.size(); ++p)
    for (size_t q = 0; q < lost.size(); ++q) {
      if (!(pdist(static_cast<Eigen::Index>(p), static_cast<Eigen::Index>(q)) < kByteDuplicateThresh))
        continue;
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
      det_thresh_(config.track_thresh + kByteBirthOffset),
      max_time_lost_(static_cast<int>(config.frame_rate / 30.0 * config.track_buffer)) {
  if (config.frame_rate <= 0 || config.track_buffer < 0)
    throw std::invalid_argument("[ByteTracker] expected frame_rate > 0 and track_buffer >= 0, got " +
                                std::to_string(config.frame_rate) + " and " +
                                std::to_string(config.track_buffer));
}

std::vector<TrackOutput> ByteTracker::update(const std::vector<Detection>& dets) {
  ++frame_id_;
  std::vector<STrackPtr> activated, refind, lost, removed;

  // Step 1: split detections (input order kept: it decides new-track ids).
  std::vector<STrackPtr> detections, detections_second;
  for (const auto& d : dets) {
    if (d.score > config_.track_thresh)
      detections.push_back(std::make_shared<STrack>(d.box, d.score));
    else if (d.score > kByteLowThresh && d.score < config_.track_thresh)
      detections_second.push_back(std::make_shared<STrack>(d.box, d.score));
  }

  // Step 2: unconfirmed vs activated; the pool (tracked then lost) is predicted, unconfirmed are not.
  std::vector<STrackPtr> unconfirmed, tracked;
  for (const auto& t : tracked_stracks_) (t->is_activated ? tracked : unconfirmed).push_back(t);
  const std::vector<STrackPtr> pool = joint_stracks(tracked, lost_stracks_);
  multi_predict(pool, kf_);

  // Stage 1: high-score detections vs the whole pool.
  Eigen::MatrixXd dists = iou_distance(boxes_of(pool), boxes_of(detections), true);
  if (config_.fuse_score) dists = fuse_score(dists, scores_of(detections));
  // A matched Tracked track is updated, a matched Lost one re-activated (official order of both lists).
  auto apply_matches = [&](const Assignment& a, const std::vector<STrackPtr>& tracks,
                           const std::vector<STrackPtr>& dets) {
    for (const auto& [it, id] : a.matches) {
      const STrackPtr& track = tracks[static_cast<size_t>(it)];
      const STrack& det = *dets[static_cast<size_t>(id)];
      if (track->state == TrackState::kTracked) {
        track->update(det, kf_, frame_id_);
        activated.push_back(track);
      } else {
        track->re_activate(det, kf_, frame_id_);
        refind.push_back(track);
      }
    }
  };
  const Assignment first = linear_assignment(dists, config_.match_thresh);
  apply_matches(first, pool, detections);

  // Stage 2: low-score detections vs the unmatched pool tracks that are still Tracked (no score fusion).
  std::vector<STrackPtr> r_tracked;
  for (int i : first.unmatched_rows)
    if (pool[static_cast<size_t>(i)]->state == TrackState::kTracked)
      r_tracked.push_back(pool[static_cast<size_t>(i)]);
  dists = iou_distance(boxes_of(r_tracked), boxes_of(detections_second), true);
  const Assignment second = linear_assignment(dists, kByteSecondThresh);
  apply_matches(second, r_tracked, detections_second);
  for (int it : second.unmatched_rows) {
    const STrackPtr& track = r_tracked[static_cast<size_t>(it)];
    if (track->state != TrackState::kLost) {
      track->mark_lost();
      lost.push_back(track);
    }
  }

  // Unconfirmed stage: leftover high detections vs last frame's new tracks (at their initial position).
  std::vector<STrackPtr> left;
  for (int j : first.unmatched_cols) left.push_back(detections[static_cast<size_t>(j)]);
  dists = iou_distance(boxes_of(unconfirmed), boxes_of(left), true);
  if (config_.fuse_score) dists = fuse_score(dists, scores_of(left));
  const Assignment third = linear_assignment(dists, kByteUnconfirmedThresh);
  for (const auto& [it, id] : third.matches) {
    const STrackPtr& track = unconfirmed[static_cast<size_t>(it)];
    track->update(*left[static_cast<size_t>(id)], kf_, frame_id_);
    activated.push_back(track);
  }
  for (int it : third.unmatched_rows) {
    const STrackPtr& track = unconfirmed[static_cast<size_t>(it)];
    track->mark_removed();
    removed.push_back(track);
  }

  // Births.
  for (int j : third.unmatched_cols) {
    const STrackPtr& track = left[static_cast<size_t>(j)];
    if (track->score < det_thresh_) continue;
    track->activate(kf_, frame_id_, id_counter_);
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
  lost_stracks_ = sub_by_ids(lost_stracks_, removed_ids_);
  for (const auto& t : removed) removed_ids_.insert(t->track_id);
  remove_duplicate_stracks(tracked_stracks_, lost_stracks_);

  std::vector<TrackOutput> out;
  for (const auto& t : tracked_stracks_)
    if (t->is_activated) out.push_back(TrackOutput{t->track_id, t->box(), t->score});
  return out;
}

}  // namespace depthmot::tracker
