// depthmot-synth: synthetic drone sequences with exact depth, camera poses and VisDrone annotations
// (train/synth/io.h).
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include "apps/cli/cli.h"
#include "train/synth/io.h"

namespace {

using depthmot::train::synth::SynthOptions;

// DIR is written fresh: a non-empty DIR is refused unless --overwrite names an earlier depthmot-synth output
// (its manifest.json), whose generated folders are then removed; nothing else is ever deleted.
void prepare_output(const std::string& dir, bool overwrite) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  if (!fs::is_directory(dir, ec))
    throw depthmot::cli::UsageError("--out " + dir + ": exists and is not a folder");
  if (fs::is_empty(dir, ec)) return;
  const bool earlier = fs::is_regular_file(fs::path(dir) / "manifest.json", ec);
  if (!overwrite)
    throw depthmot::cli::UsageError("--out " + dir + ": folder is not empty" +
                                    (earlier
                                         ? "; --overwrite replaces the earlier depthmot-synth output in it"
                                         : "; choose a new folder"));
  if (!earlier)
    throw depthmot::cli::UsageError(
        "--out " + dir + ": holds no depthmot-synth output (no manifest.json); refusing to replace it");
  for (const char* name : {"sequences", "annotations", "depth", "poses", "calib", "preview", "detections"})
    fs::remove_all(fs::path(dir) / name, ec);
  fs::remove(fs::path(dir) / "manifest.json", ec);
}

void declare(depthmot::cli::Parser& p, SynthOptions& o, bool& overwrite) {
  p.group("output");
  p.option("--out", o.out, "DIR", "output folder").writes(depthmot::cli::PathKind::kDirectory).required();
  p.flag("--overwrite", overwrite,
         "replace an earlier depthmot-synth output in DIR (its manifest.json); without it a non-empty DIR "
         "is refused");
  p.option("--quality", o.quality, "Q", "JPEG quality").range(1, 100);
  p.group("world");
  p.option("--seed", o.seed, "S", "random seed").range(0, double(1ll << 62));
  p.option("--sequences", o.sequences, "K", "number of sequences synth_0000..").range(1, 9999);
  p.option("--frames", o.frames, "N", "frames per sequence").range(1, 100000);
  p.size("--size", o.width, o.height, "WxH", "image size").range(8, 16384);
  p.option("--objects", o.objects, "M", "road users per sequence; more = more crowded").range(0, 10000);
  p.option("--pedestrians", o.pedestrians, "P", "fraction of pedestrians among them").range(0, 1);
  p.option("--fps", o.fps, "F", "frame rate").greater_than(0).max(1000);
  p.group("camera");
  p.option("--speed", o.speed, "V", "drone forward speed, m/s").range(0, 200);
  p.option("--altitude", o.altitude, "A", "mean drone height, m").greater_than(1).max(5000);
  p.option("--pitch", o.pitch, "D", "mean camera depression below the horizon, degrees")
      .greater_than(0)
      .max(89.9);
  p.option("--hfov", o.hfov, "D", "horizontal field of view, degrees").greater_than(1).max(169);
  p.option("--yaw-amplitude", o.yaw_amplitude, "D", "slow heading oscillation, degrees").range(0, 180);
  p.flag("--street", o.street,
         "the camera moves along an east-west road 1.5 m beyond its sidewalk, looking 35 degrees across "
         "it (with --altitude 1.7 --pitch 5 --speed 0: a static camera at eye height, as in "
         "MOTChallenge's street scenes)");
  p.option(
       "--jerk", o.jerk, "X",
       "sudden camera jerks: rotations up to X degrees per axis and translations up to 0.25 X m per axis, "
       "decaying over ~6 frames; 0 = none")
      .range(0, 45);
  p.option("--jerk-rate", o.jerk_rate, "R", "probability that a frame starts a jerk").range(0, 1);
  p.option("--ground", o.ground, "IMAGE", "image spread over the ground (procedural ground outside it)")
      .must_exist(depthmot::cli::PathKind::kFile)
      .no_default();
  p.option("--ground-extent", o.ground_extent, "E", "its width on the ground, m, centred on the flight")
      .greater_than(0)
      .max(1e6);
  p.group("simulated detector");
  p.flag("--detections", o.detections,
         "also write DIR/detections/<seq>.txt: a simulated detector's output (MOTChallenge rows "
         "frame,-1,x,y,w,h,score,category,-1,-1; misses grow with occlusion, low scores on occluded objects; "
         "train/synth/detector.h)");
  p.option("--det-miss", o.detector.miss_rate, "R", "its miss rate on fully visible objects").range(0, 1);
  p.option("--det-jitter", o.detector.jitter, "J", "its box-edge noise, fraction of the box side")
      .range(0, 1);
  p.option("--det-fp", o.detector.false_positives, "N", "its false positives per frame, mean").range(0, 1000);
  p.allow_config();
}

int synthesize(const SynthOptions& o, bool overwrite) {
  // Object states are kept for every frame.
  if (int64_t(o.frames) * std::max(o.objects, 1) > 20000000)
    throw depthmot::cli::UsageError("--frames times --objects: expected at most 20000000, got " +
                                    std::to_string(o.frames) + " x " + std::to_string(o.objects));
  prepare_output(o.out, overwrite);
  for (const auto& s : depthmot::train::synth::write_synth_dataset(o)) {
    int objects = 0, annotated = 0;
    for (const auto& [name, n] : s.objects) objects += n;
    for (const auto& [name, n] : s.annotated) annotated += n;
    std::fprintf(stderr, "%s: %d frames, %d objects (%d annotated), %lld boxes, %zu jerks\n", s.name.c_str(),
                 s.frames, objects, annotated, static_cast<long long>(s.rows), s.jerk_frames.size());
  }
  std::fprintf(stderr, "wrote %s/manifest.json\n", o.out.c_str());
  return depthmot::cli::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  SynthOptions o;
  depthmot::cli::Parser p(
      "depthmot-synth", "--out DIR [--seed S] [options]",
      "Renders synthetic drone sequences (textured ground with roads, walking pedestrians, cuboid cars, "
      "vans, trucks, buses; --street: a camera at eye height) with exact depth and camera poses, in the "
      "VisDrone2019-MOT layout: "
      "DIR/sequences/<seq>/0000001.jpg, "
      "DIR/annotations/<seq>.txt, plus DIR/depth/<seq>/0000001.png (uint16, cm), DIR/poses/<seq>.txt "
      "(camera-to-world 3x4), DIR/calib/<seq>.txt (fx fy cx cy), DIR/preview/<seq>.jpg (four frames with "
      "boxes "
      "above their depth) and DIR/manifest.json. The same options give byte-identical files.");
  bool overwrite = false;
  declare(p, o, overwrite);
  return depthmot::cli::run(argc, argv, p, [&] { return synthesize(o, overwrite); });
}
