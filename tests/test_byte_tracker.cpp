// Behavioural tests of the ByteTrack tracker (trackers.md sections 0.8 and 2).
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include "tracker/byte_tracker.h"

using namespace depthmot::tracker;

namespace {

Detection det(double x1, double y1, double w, double h, double score) {
  return Detection{Box::from_tlwh(x1, y1, w, h), score};
}

std::vector<int> ids_of(const std::vector<TrackOutput>& out) {
  std::vector<int> ids;
  for (const auto& t : out) ids.push_back(t.track_id);
  return ids;
}

ByteTrackConfig short_buffer_config() {
  ByteTrackConfig c;
  c.track_buffer = 5;  // max_time_lost = 5 at 30 fps
  return c;
}

}  // namespace

TEST_CASE("ByteTracker keeps one id for a linearly moving object", "[bytetrack]") {
  ByteTracker tracker;
  for (int f = 1; f <= 20; ++f) {
    const Detection d = det(100 + 5.0 * f, 50 + 2.0 * f, 50, 120, 0.9);
    const auto out = tracker.update({d});
    INFO("frame " << f);
    REQUIRE(out.size() == 1);
    CHECK(out[0].track_id == 1);
    CHECK(out[0].score == 0.9);
    // The reported box is the KF posterior, close to (not equal to, after frame 1) the detection.
    CHECK(std::abs(out[0].box.x1 - d.box.x1) < 3.0);
    CHECK(std::abs(out[0].box.y1 - d.box.y1) < 3.0);
    CHECK(std::abs(out[0].box.h - 120) < 1.0);
  }
  CHECK(tracker.last_id() == 1);
  REQUIRE(tracker.tracked_stracks().size() == 1);
  CHECK(tracker.tracked_stracks()[0]->tracklet_len == 19);
  CHECK(tracker.tracked_stracks()[0]->start_frame == 1);
  CHECK(tracker.lost_stracks().empty());
}

TEST_CASE("ByteTracker confirms new tracks in their second frame except on frame 1", "[bytetrack]") {
  ByteTracker tracker;
  // Frame 1: ids follow the input order and both are reported immediately.
  auto out = tracker.update({det(400, 100, 40, 100, 0.8), det(50, 100, 40, 100, 0.9)});
  CHECK(ids_of(out) == std::vector<int>{1, 2});
  out = tracker.update({det(50, 100, 40, 100, 0.9), det(400, 100, 40, 100, 0.8)});
  CHECK(ids_of(out) == std::vector<int>{1, 2});
  // Frame 3: a third object is born (id 3 consumed) but is unconfirmed, hence not reported.
  out =
      tracker.update({det(50, 100, 40, 100, 0.9), det(400, 100, 40, 100, 0.8), det(700, 300, 40, 100, 0.9)});
  CHECK(ids_of(out) == std::vector<int>{1, 2});
  CHECK(tracker.tracked_stracks().size() == 3);
  CHECK_FALSE(tracker.tracked_stracks()[2]->is_activated);
  // Frame 4: matched in the unconfirmed stage -> reported; a fourth object appears once only.
  out = tracker.update({det(50, 100, 40, 100, 0.9), det(400, 100, 40, 100, 0.8), det(700, 300, 40, 100, 0.9),
                        det(200, 400, 40, 100, 0.9)});
  CHECK(ids_of(out) == std::vector<int>{1, 2, 3});
  // Frame 5: the unmatched unconfirmed track 4 is removed and its id burnt; a new object gets id 5.
  out = tracker.update({det(50, 100, 40, 100, 0.9), det(400, 100, 40, 100, 0.8), det(700, 300, 40, 100, 0.9),
                        det(900, 50, 40, 100, 0.9)});
  CHECK(ids_of(out) == std::vector<int>{1, 2, 3});
  CHECK(tracker.removed_ids().count(4) == 1);
  CHECK(tracker.last_id() == 5);
  out = tracker.update({det(50, 100, 40, 100, 0.9), det(400, 100, 40, 100, 0.8), det(700, 300, 40, 100, 0.9),
                        det(900, 50, 40, 100, 0.9)});
  CHECK(ids_of(out) == std::vector<int>{1, 2, 3, 5});
}

TEST_CASE("ByteTracker birth and score thresholds are strict as in the official code", "[bytetrack]") {
  ByteTracker tracker;  // track_thresh 0.5 -> det_thresh 0.6
  CHECK(tracker.det_thresh() == 0.5 + 0.1);
  // 0.55 is a high detection but below the birth threshold; 0.5 (== track_thresh) and 0.3 are ignored.
  auto out = tracker.update({det(0, 0, 40, 100, 0.55), det(200, 0, 40, 100, 0.5), det(400, 0, 40, 100, 0.3)});
  CHECK(out.empty());
  CHECK(tracker.last_id() == 0);
  out = tracker.update({det(0, 0, 40, 100, 0.6)});  // s >= det_thresh is enough
  CHECK(tracker.last_id() == 1);
  // A 0.55 detection cannot create a track but does update an existing (here unconfirmed) one.
  out = tracker.update({det(1, 0, 40, 100, 0.55)});
  REQUIRE(out.size() == 1);
  CHECK(out[0].track_id == 1);
  CHECK(out[0].score == 0.55);
}

TEST_CASE("ByteTracker low-score detections keep tracks alive through the second association",
          "[bytetrack]") {
  ByteTracker tracker;
  for (int f = 1; f <= 3; ++f) tracker.update({det(100 + 2.0 * f, 100, 50, 120, 0.9)});
  for (int f = 4; f <= 6; ++f) {
    const auto out = tracker.update({det(100 + 2.0 * f, 100, 50, 120, 0.3)});
    INFO("frame " << f);
    REQUIRE(out.size() == 1);
    CHECK(out[0].track_id == 1);
    CHECK(out[0].score == 0.3);
  }
  // s <= 0.1 is dropped: the track goes lost and is no longer reported.
  auto out = tracker.update({det(114, 100, 50, 120, 0.1)});
  CHECK(out.empty());
  REQUIRE(tracker.lost_stracks().size() == 1);
  CHECK(tracker.lost_stracks()[0]->state == TrackState::kLost);
  // A lost track never joins the low-score stage ...
  out = tracker.update({det(116, 100, 50, 120, 0.3)});
  CHECK(out.empty());
  // ... but is re-found by a high-score detection, with its id and a reset tracklet_len.
  out = tracker.update({det(118, 100, 50, 120, 0.9)});
  REQUIRE(out.size() == 1);
  CHECK(out[0].track_id == 1);
  CHECK(tracker.tracked_stracks()[0]->tracklet_len == 0);
  CHECK(tracker.lost_stracks().empty());
  // Low-score detections alone never create tracks.
  ByteTracker fresh;
  for (int f = 0; f < 3; ++f) CHECK(fresh.update({det(0, 0, 40, 100, 0.4)}).empty());
  CHECK(fresh.last_id() == 0);
}

TEST_CASE("ByteTracker max_time_lost scales the buffer with the frame rate", "[bytetrack]") {
  CHECK(ByteTracker().max_time_lost() == 30);
  ByteTrackConfig c;
  c.frame_rate = 15;
  CHECK(ByteTracker(c).max_time_lost() == 15);
  c.frame_rate = 29;
  CHECK(ByteTracker(c).max_time_lost() == 29);
  c.frame_rate = 0;
  CHECK_THROWS_AS(ByteTracker(c), std::invalid_argument);
}

TEST_CASE("ByteTracker removes tracks lost for more than max_time_lost frames", "[bytetrack]") {
  const Detection d = det(300, 200, 50, 120, 0.9);
  // Last update on frame 3; frames 4.. are empty until the object reappears on frame `back`.
  auto run = [&](int back) {
    ByteTracker tracker(short_buffer_config());
    for (int f = 1; f <= 3; ++f) tracker.update({d});
    for (int f = 4; f < back; ++f) {
      CHECK(tracker.update({}).empty());
    }
    auto out = tracker.update({d});
    return std::make_pair(ids_of(out), ids_of(tracker.update({d})));
  };
  // Gap 6 = max_time_lost + 1: matching runs before the expiry test, so the track is recovered.
  CHECK(run(9).first == std::vector<int>{1});
  // Official quirk: an expired track stays in lost_stracks one more frame and can still be re-found.
  CHECK(run(10).first == std::vector<int>{1});
  // Gap 8: gone. The object is a new, unconfirmed track (id 2) that is reported from its second frame.
  const auto late = run(11);
  CHECK(late.first.empty());
  CHECK(late.second == std::vector<int>{2});

  ByteTracker tracker(short_buffer_config());
  for (int f = 1; f <= 3; ++f) tracker.update({d});
  for (int f = 4; f <= 9; ++f) tracker.update({});
  REQUIRE(tracker.lost_stracks().size() == 1);
  CHECK(tracker.lost_stracks()[0]->state == TrackState::kRemoved);
  tracker.update({});
  CHECK(tracker.lost_stracks().empty());
  CHECK(tracker.removed_ids().count(1) == 1);

  // Official consequence of the same ordering: a track re-found that way keeps its id in removed_stracks,
  // so when it is lost again it is dropped from lost_stracks at once (never recoverable).
  ByteTracker revived(short_buffer_config());
  for (int f = 1; f <= 3; ++f) revived.update({d});
  for (int f = 4; f <= 9; ++f) revived.update({});
  CHECK(ids_of(revived.update({d})) == std::vector<int>{1});
  CHECK(revived.update({}).empty());
  CHECK(revived.lost_stracks().empty());
  CHECK(revived.tracked_stracks().empty());
}

TEST_CASE("ByteTracker drops duplicate tracked/lost pairs", "[bytetrack]") {
  const ByteTrackKalman kf;
  int counter = 0;
  auto make = [&](double x1, int start, int last) {
    auto t = std::make_shared<STrack>(Box::from_tlwh(x1, 0, 50, 100), 0.9);
    t->activate(kf, StateLayout::kXyah, start, counter);
    t->frame_id = last;
    return t;
  };
  SECTION("shorter history loses, the tracked one on a tie") {
    auto a = make(0, 1, 10), b = make(1, 5, 10), c = make(500, 1, 10);  // a~b duplicates (IoU > 0.85)
    auto d = make(502, 1, 10), e = make(1000, 1, 10);                   // c~d tie
    std::vector<STrackPtr> tracked{a, c, e}, lost{b, d};
    remove_duplicate_stracks(tracked, lost);
    REQUIRE(tracked.size() == 2);
    CHECK(tracked[0]->track_id == a->track_id);
    CHECK(tracked[1]->track_id == e->track_id);
    REQUIRE(lost.size() == 1);
    CHECK(lost[0]->track_id == d->track_id);
  }
  SECTION("a tracked track with the shorter history is dropped") {
    auto a = make(0, 3, 10), b = make(0, 1, 10);
    std::vector<STrackPtr> tracked{a}, lost{b};
    remove_duplicate_stracks(tracked, lost);
    CHECK(tracked.empty());
    CHECK(lost.size() == 1);
  }
  SECTION("inside update") {
    ByteTracker tracker;
    // Two nearly identical boxes on frame 1 -> two tracks; frame 2 matches one, the other goes lost and is
    // then a duplicate with the shorter history.
    tracker.update({det(100, 100, 50, 120, 0.9), det(101, 100, 50, 120, 0.8)});
    const auto out = tracker.update({det(100, 100, 50, 120, 0.9)});
    CHECK(ids_of(out) == std::vector<int>{1});
    CHECK(tracker.lost_stracks().empty());
    CHECK(tracker.tracked_stracks().size() == 1);
  }
}

TEST_CASE("ByteTracker joint_stracks and sub_stracks keep list order", "[bytetrack]") {
  std::vector<STrackPtr> all;
  for (int i = 0; i < 4; ++i) {
    all.push_back(std::make_shared<STrack>(Box::from_tlwh(0, 0, 1, 1), 0.9));
    all.back()->track_id = i + 1;
  }
  const auto j = joint_stracks({all[2], all[0]}, {all[0], all[3], all[1]});
  REQUIRE(j.size() == 4);
  CHECK(j[0]->track_id == 3);
  CHECK(j[1]->track_id == 1);
  CHECK(j[2]->track_id == 4);
  CHECK(j[3]->track_id == 2);
  const auto s = sub_stracks(j, {all[0], all[1]});
  REQUIRE(s.size() == 2);
  CHECK(s[0]->track_id == 3);
  CHECK(s[1]->track_id == 4);
}

TEST_CASE("ByteTracker handles empty frames", "[bytetrack]") {
  ByteTracker tracker;
  CHECK(tracker.update({}).empty());
  CHECK(tracker.frame_id() == 1);
  // First detections arrive on tracker frame 2: not frame 1, so the track is unconfirmed at birth.
  CHECK(tracker.update({det(10, 10, 40, 100, 0.9)}).empty());
  CHECK(ids_of(tracker.update({det(11, 10, 40, 100, 0.9)})) == std::vector<int>{1});
  // An empty frame makes the track lost (not reported); it is re-found the next frame with the same id.
  CHECK(tracker.update({}).empty());
  CHECK(tracker.lost_stracks().size() == 1);
  CHECK(ids_of(tracker.update({det(12, 10, 40, 100, 0.9)})) == std::vector<int>{1});
  CHECK(tracker.frame_id() == 5);

  ByteTrackConfig c;
  c.fuse_score = false;  // mot20 mode behaves the same on this sequence
  ByteTracker mot20(c);
  CHECK(ids_of(mot20.update({det(10, 10, 40, 100, 0.9)})) == std::vector<int>{1});
  CHECK(ids_of(mot20.update({det(11, 10, 40, 100, 0.9)})) == std::vector<int>{1});
}

TEST_CASE("ByteTracker output filter matches tools/track.py", "[bytetrack]") {
  CHECK(passes_output_filter(TrackOutput{1, Box::from_tlwh(0, 0, 40, 100), 0.9}));
  CHECK_FALSE(passes_output_filter(TrackOutput{1, Box::from_tlwh(0, 0, 170, 100), 0.9}));  // w / h > 1.6
  CHECK_FALSE(passes_output_filter(TrackOutput{1, Box::from_tlwh(0, 0, 2, 5), 0.9}));      // area 10
}
