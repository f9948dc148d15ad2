// `depthmot-bench tracker`: time per frame of ByteTracker::update on synthetic detections.
//
// For each object count N, a deterministic sequence (own xorshift-style RNG, so the same on every platform)
// of N objects moving in a 1920x1080 frame: pedestrian-like boxes (w/h 0.35-0.5, heights shrinking with N so
// that the crowd fits: 75-300 px at N = 10, 24-95 px at N = 500), constant velocity plus jitter, 5% missed
// detections, 10% low-score (0.15-0.45) detections, about N/50 false positives per frame; objects that leave
// the frame are replaced by new ones, so the tracker holds about N tracks. Default ByteTrack parameters
// (0.5, 0.8, buffer 30, 30 fps). Each run replays the sequence on a fresh tracker; the per-frame time is the
// minimum over the runs (the runs do identical work, the minimum drops interference), from which the
// median, p90 (nearest rank) and mean over frames are reported. --write-detections DIR writes the exact
// detections as DIR/objects_<N>.det.txt (MOT det rows, '%.17g') for tools/bench_tracker.py, which times the
// official Python tracker on them; both sides build boxes as tlbr = (x, y, x + w, y + h).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "tracker/byte_tracker.h"

namespace depthmot::bench {

using core::median;
using core::now_ms;
using core::io::write_file_atomic;
namespace {

using tracker::Box;
using tracker::ByteTracker;
using tracker::Detection;

constexpr double kW = 1920, kH = 1080;
constexpr int kMaxObjects = 100000;  // per sequence (--objects)

// splitmix64: tiny, fully specified, platform-independent.
struct Rng {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return double(next() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  double normal() {  // Box-Muller
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }
};

struct Object {
  double cx, cy, vx, vy, w, h, base_score;
};

struct DetRow {
  double x, y, w, h, score;
};

Object spawn(Rng& rng, double h_max) {
  Object o;
  o.h = h_max * std::exp(rng.uniform(std::log(0.25), 0.0));
  o.w = o.h * rng.uniform(0.35, 0.5);
  o.cx = rng.uniform(o.w / 2, kW - o.w / 2);
  o.cy = rng.uniform(o.h / 2, kH - o.h / 2);
  o.vx = 1.5 * rng.normal();
  o.vy = 0.5 * rng.normal();
  o.base_score = rng.uniform(0.6, 0.95);
  return o;
}

// Detections of frames 1..frames (index 0 = frame 1), in the order fed to the tracker.
std::vector<std::vector<DetRow>> make_sequence(int objects, int frames) {
  Rng rng{0x5EEDull * 1000003ull + uint64_t(objects)};
  const double h_max = std::clamp(300.0 * std::sqrt(50.0 / objects), 80.0, 300.0);
  std::vector<Object> objs;
  for (int i = 0; i < objects; ++i) objs.push_back(spawn(rng, h_max));
  std::vector<std::vector<DetRow>> seq(static_cast<size_t>(frames));
  for (int f = 0; f < frames; ++f) {
    auto& dets = seq[size_t(f)];
    for (auto& o : objs) {
      o.cx += o.vx;
      o.cy += o.vy;
      o.h *= 1 + 0.002 * rng.normal();
      o.w *= 1 + 0.002 * rng.normal();
      if (o.cx < 0 || o.cx > kW || o.cy < 0 || o.cy > kH) o = spawn(rng, h_max);  // left: a new object
      const bool last = f == frames - 1;  // the last frame is never empty (it ends the det file)
      if (!last && rng.uniform() < 0.05) continue;
      const double sd = 1.0 + 0.01 * o.h;
      const double w = o.w * (1 + 0.02 * rng.normal()), h = o.h * (1 + 0.02 * rng.normal());
      double x1 = o.cx + sd * rng.normal() - w / 2, y1 = o.cy + sd * rng.normal() - h / 2;
      double x2 = x1 + w, y2 = y1 + h;
      x1 = std::max(x1, 0.0), y1 = std::max(y1, 0.0), x2 = std::min(x2, kW - 1), y2 = std::min(y2, kH - 1);
      if (x2 - x1 < 4 || y2 - y1 < 8) continue;
      const double s = rng.uniform() < 0.1 ? rng.uniform(0.15, 0.45)
                                           : std::clamp(o.base_score + 0.03 * rng.normal(), 0.51, 0.99);
      dets.push_back({x1, y1, x2 - x1, y2 - y1, s});
    }
    const int fps = objects / 50 + (rng.uniform() < (objects % 50) / 50.0 ? 1 : 0);
    for (int k = 0; k < fps; ++k) {
      const double h = rng.uniform(0.25, 1.0) * h_max, w = 0.42 * h;
      dets.push_back({rng.uniform(0, kW - w), rng.uniform(0, kH - h), w, h,
                      rng.uniform() < 0.5 ? rng.uniform(0.6, 0.8) : rng.uniform(0.15, 0.45)});
    }
  }
  return seq;
}

std::string det_file_text(const std::vector<std::vector<DetRow>>& seq) {
  std::string text;
  char buf[256];
  for (size_t f = 0; f < seq.size(); ++f)
    for (const auto& d : seq[f]) {
      std::snprintf(buf, sizeof buf, "%zu,-1,%.17g,%.17g,%.17g,%.17g,%.17g,-1,-1,-1\n", f + 1, d.x, d.y, d.w,
                    d.h, d.score);
      text += buf;
    }
  return text;
}

double percentile_nearest_rank(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const size_t rank = size_t(std::ceil(p * double(v.size())));
  return v[std::max<size_t>(rank, 1) - 1];
}

struct Result {
  int objects;
  double dets_per_frame, tracks_per_frame, median_us, p90_us, mean_us;
};

Result time_sequence(int objects, const std::vector<std::vector<DetRow>>& seq, int runs) {
  std::vector<std::vector<Detection>> frames;
  size_t ndet = 0;
  for (const auto& rows : seq) {
    std::vector<Detection> dets;
    for (const auto& d : rows) {
      const Eigen::Vector4d tlbr(d.x, d.y, d.x + d.w, d.y + d.h);
      dets.push_back(Detection{Box::from_tlbr(tlbr), d.score});
    }
    ndet += dets.size();
    frames.push_back(std::move(dets));
  }
  std::vector<double> best(frames.size(), 1e300);
  size_t ntracks = 0;
  for (int r = 0; r < runs; ++r) {
    ByteTracker tracker;
    for (size_t f = 0; f < frames.size(); ++f) {
      const double t0 = now_ms();
      const auto out = tracker.update(frames[f]);
      const double us = (now_ms() - t0) * 1000.0;
      best[f] = std::min(best[f], us);
      if (r == 0) ntracks += out.size();
    }
  }
  double sum = 0;
  for (double v : best) sum += v;
  const double n = double(frames.size());
  return {objects, double(ndet) / n, double(ntracks) / n, median(best), percentile_nearest_rank(best, 0.9),
          sum / n};
}

}  // namespace

CommandHelp tracker_help() {
  return {
      "[options]",
      "Times ByteTracker::update per frame on synthetic 1920x1080 sequences of N objects (default ByteTrack "
      "parameters); per-frame time = minimum over the runs; prints median / p90 / mean microseconds per "
      "frame and tracks per frame. --write-detections writes DIR/objects_<N>.det.txt (MOT det rows, %.17g) "
      "for tools/bench_tracker.py."};
}

void declare_tracker_options(cli::Parser& p, TrackerOptions& o) {
  p.option("--objects", o.objects, "LIST", "comma-separated object counts N, one sequence each")
      .range(1, kMaxObjects)
      .default_text("10,100,500")
      .on_set([&o] {
        if (o.objects.empty())
          throw cli::UsageError("--objects: expected a comma-separated list of integers in [1, " +
                                std::to_string(kMaxObjects) + "], got ''");
      });
  p.option("--frames", o.frames, "F", "frames per sequence").range(1, 100000);
  p.option("--runs", o.runs, "R", "replays of each sequence on a fresh tracker").range(1, 1000);
  p.option("--json", o.json, "FILE",
           "write {\"tracker\", \"frames\", \"runs\", \"rows\": [{\"objects\", \"dets_per_frame\", "
           "\"tracks_per_frame\", \"median_us\", \"p90_us\", \"mean_us\"}, ...]} atomically")
      .writes();
  p.option("--write-detections", o.write_detections, "DIR",
           "write the detections of each sequence to DIR/objects_<N>.det.txt");
}

int run_tracker(const TrackerOptions& o) {
  const std::vector<int>& objects = o.objects;
  const int frames = o.frames, runs = o.runs;
  const std::string& json = o.json;
  const std::string& det_dir = o.write_detections;
  if (!det_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(det_dir, ec);
    if (ec) throw std::runtime_error("cannot create " + det_dir + ": " + ec.message());
  }

  std::vector<Result> results;
  for (int n : objects) {
    const auto seq = make_sequence(n, frames);
    if (!det_dir.empty()) {
      const std::string path = det_dir + "/objects_" + std::to_string(n) + ".det.txt";
      write_file_atomic(path, det_file_text(seq));
      std::fprintf(stderr, "wrote %s\n", path.c_str());
    }
    std::fprintf(stderr, "objects %d: %d frames x %d runs\n", n, frames, runs);
    results.push_back(time_sequence(n, seq, runs));
  }

  std::printf("ByteTracker::update (depthmot), %d frames, per-frame minimum of %d runs\n\n", frames, runs);
  std::printf("| objects | dets/frame | tracks/frame | median us/frame | p90 us/frame | mean us/frame |\n");
  std::printf("|---:|---:|---:|---:|---:|---:|\n");
  for (const auto& r : results)
    std::printf("| %d | %.1f | %.1f | %.1f | %.1f | %.1f |\n", r.objects, r.dets_per_frame,
                r.tracks_per_frame, r.median_us, r.p90_us, r.mean_us);

  if (!json.empty()) {
    std::string text =
        "{\"framework\": \"depthmot\", \"tracker\": \"bytetrack\", \"frames\": " + std::to_string(frames) +
        ", \"runs\": " + std::to_string(runs) + ", \"rows\": [";
    char buf[512];
    for (size_t i = 0; i < results.size(); ++i) {
      const auto& r = results[i];
      std::snprintf(buf, sizeof buf,
                    "%s\n  {\"objects\": %d, \"dets_per_frame\": %.17g, \"tracks_per_frame\": %.17g, "
                    "\"median_us\": %.17g, \"p90_us\": %.17g, \"mean_us\": %.17g}",
                    i ? "," : "", r.objects, r.dets_per_frame, r.tracks_per_frame, r.median_us, r.p90_us,
                    r.mean_us);
      text += buf;
    }
    text += "\n]}\n";
    write_file_atomic(json, text);
  }
  return cli::kExitOk;
}

}  // namespace depthmot::bench
