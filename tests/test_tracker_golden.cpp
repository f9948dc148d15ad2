// ByteTracker against the official ByteTrack Python output (ifzhang/ByteTrack d1bf0191, yolox/tracker).
//
// tests/fixtures/tracker_golden/<name>.{det.txt,expected.txt,cfg} come from tools/bytetrack_golden.py, which
// runs the official BYTETracker (with stand-ins for lap and cython_bbox) on synthetic sequences:
//   det.txt       `frame,-1,x,y,w,h,score,-1,-1,-1` (MOT det rows, '%.17g'), in the order fed to the tracker;
//   expected.txt  `frame,id,x,y,w,h,score`, one row per reported track, in output order (x,y,w,h = tlwh of
//                 the Kalman posterior);
//   cfg           `track_thresh match_thresh track_buffer frame_rate mot20`.
// Both sides build a detection as tlbr = (x, y, x + w, y + h) and call update() on every frame from 1 to
// the last frame of det.txt (empty frames included). Ids and order must match exactly, scores bit for bit,
// boxes within 1e-3 px (the Kalman update differs from numpy/LAPACK by rounding only).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "tracker/byte_tracker.h"

using namespace depthmot::tracker;

namespace {

const std::string kGoldenDir = std::string(DEPTHMOT_FIXTURE_DIR) + "/tracker_golden/";

struct Row {
  int frame = 0;
  int id = 0;
  double v[5] = {0, 0, 0, 0, 0};  // x, y, w, h, score
};

std::vector<std::string> split_commas(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) out.push_back(field);
  return out;
}

double parse_double(const std::string& s, const std::string& where) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0') throw std::runtime_error(where + ": expected a number, got '" + s + "'");
  return v;
}

int parse_int(const std::string& s, const std::string& where) {
  const double v = parse_double(s, where);
  if (v != std::floor(v)) throw std::runtime_error(where + ": expected an integer, got '" + s + "'");
  return static_cast<int>(v);
}

// Rows of a det.txt (id column -1) or expected.txt file, in file order.
std::vector<Row> read_rows(const std::string& path, size_t min_fields) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open (run tools/bytetrack_golden.py)");
  std::vector<Row> rows;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (line.empty()) continue;
    const std::string where = path + ":" + std::to_string(lineno);
    const std::vector<std::string> f = split_commas(line);
    if (f.size() < min_fields)
      throw std::runtime_error(where + ": expected " + std::to_string(min_fields) + " fields, got " +
                               std::to_string(f.size()));
    Row r;
    r.frame = parse_int(f[0], where);
    r.id = parse_int(f[1], where);
    for (int k = 0; k < 5; ++k) r.v[k] = parse_double(f[2 + k], where);
    if (r.frame < 1) throw std::runtime_error(where + ": expected a frame >= 1, got " + f[0]);
    rows.push_back(r);
  }
  return rows;
}

ByteTrackConfig read_cfg(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open (run tools/bytetrack_golden.py)");
  ByteTrackConfig c;
  int mot20 = 0;
  if (!(in >> c.track_thresh >> c.match_thresh >> c.track_buffer >> c.frame_rate >> mot20))
    throw std::runtime_error(path + ":1: expected 'track_thresh match_thresh track_buffer frame_rate mot20'");
  c.fuse_score = mot20 == 0;
  return c;
}

std::string ids_string(const std::vector<int>& ids) {
  std::ostringstream os;
  os << '[';
  for (size_t i = 0; i < ids.size(); ++i) os << (i ? " " : "") << ids[i];
  os << ']';
  return os.str();
}

struct GoldenResult {
  double max_box_diff = 0;
  int frames = 0;
  size_t rows = 0;
};

// Runs one sequence; REQUIREs per-frame equality of ids (in order) and scores and the box tolerance.
GoldenResult run_golden(const std::string& name) {
  const ByteTrackConfig cfg = read_cfg(kGoldenDir + name + ".cfg");
  const std::vector<Row> det_rows = read_rows(kGoldenDir + name + ".det.txt", 7);
  const std::vector<Row> exp_rows = read_rows(kGoldenDir + name + ".expected.txt", 7);
  REQUIRE(!det_rows.empty());
  std::map<int, std::vector<Detection>> dets;
  for (const Row& r : det_rows) {
    const Eigen::Vector4d tlbr(r.v[0], r.v[1], r.v[0] + r.v[2], r.v[1] + r.v[3]);
    dets[r.frame].push_back(Detection{Box::from_tlbr(tlbr), r.v[4]});
  }
  std::map<int, std::vector<Row>> expected;
  for (const Row& r : exp_rows) expected[r.frame].push_back(r);
  const int last = std::max(dets.rbegin()->first, expected.empty() ? 0 : expected.rbegin()->first);

  ByteTracker tracker(cfg);
  GoldenResult res;
  const std::vector<Detection> none;
  const std::vector<Row> no_rows;
  for (int f = 1; f <= last; ++f) {
    const auto it = dets.find(f);
    const std::vector<TrackOutput> out = tracker.update(it == dets.end() ? none : it->second);
    const auto et = expected.find(f);
    const std::vector<Row>& want = et == expected.end() ? no_rows : et->second;
    std::vector<int> got_ids, want_ids;
    for (const auto& t : out) got_ids.push_back(t.track_id);
    for (const auto& r : want) want_ids.push_back(r.id);
    INFO(name << " frame " << f << ": ours " << ids_string(got_ids) << ", official " << ids_string(want_ids));
    REQUIRE(got_ids == want_ids);
    for (size_t i = 0; i < out.size(); ++i) {
      const Box& b = out[i].box;
      const double got[4] = {b.x1, b.y1, b.w, b.h};
      double diff = 0;
      for (int k = 0; k < 4; ++k) diff = std::max(diff, std::abs(got[k] - want[i].v[k]));
      INFO("track " << want[i].id << " box diff " << diff << " score ours " << out[i].score << " official "
                    << want[i].v[4]);
      REQUIRE(diff <= 1e-3);
      REQUIRE(out[i].score == want[i].v[4]);
      res.max_box_diff = std::max(res.max_box_diff, diff);
    }
    res.rows += out.size();
  }
  res.frames = last;
  return res;
}

}  // namespace

TEST_CASE("ByteTracker reproduces the official ByteTrack output frame by frame", "[tracker-golden]") {
  const std::string name = GENERATE(as<std::string>{}, "default_mixed", "mot20_crowd", "mot17_t06_m09",
                                    "thresh07", "fps10", "fps25", "buffer8_fps25");
  const GoldenResult r = run_golden(name);
  // Shown with -s: the largest |ours - official| over all reported box coordinates of the sequence.
  INFO(name << ": " << r.frames << " frames, " << r.rows << " reported tracks, max box difference "
            << r.max_box_diff << " px");
  CHECK(r.rows > 300);
}

TEST_CASE("ByteTrack golden fixtures use the configurations they are named after", "[tracker-golden]") {
  // Guards against regenerating the fixtures with a changed configuration list.
  const ByteTrackConfig mot20 = read_cfg(kGoldenDir + "mot20_crowd.cfg");
  CHECK_FALSE(mot20.fuse_score);
  const ByteTrackConfig t07 = read_cfg(kGoldenDir + "thresh07.cfg");
  CHECK(t07.track_thresh == 0.7);
  CHECK(ByteTracker(t07).det_thresh() == 0.7999999999999999);  // 0.7 + 0.1 in double, not 0.8
  CHECK(ByteTracker(read_cfg(kGoldenDir + "fps10.cfg")).max_time_lost() == 10);
  CHECK(ByteTracker(read_cfg(kGoldenDir + "fps25.cfg")).max_time_lost() == 25);
  CHECK(ByteTracker(read_cfg(kGoldenDir + "buffer8_fps25.cfg")).max_time_lost() == 6);
}
