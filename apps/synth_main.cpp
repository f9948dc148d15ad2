// depthmot-synth: synthetic drone sequences with exact depth, camera poses and VisDrone annotations
// (train/synth/io.h).

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <stdexcept>
#include <string>
#include <vector>

#include "train/synth/io.h"

namespace depthmot::train::synth {
namespace {

bool parse_double(const std::string& s, double& v) {
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return !s.empty() && *end == 0;
}

[[noreturn]] void fail(const std::string& option, const std::string& expects, const std::string& got) {
  throw std::invalid_argument(std::string("depthmot-synth: ") + option + " expects " + expects + ", got " +
                              (got.empty() ? std::string("nothing") : got));
}

long long parse_int(const std::string& option, const std::string& s, long long lo, long long hi) {
  errno = 0;
  char* end = nullptr;
  const long long v = s.empty() ? 0 : std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE || v < lo || v > hi)
    fail(option, "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", s);
  return v;
}

double parse_real(const std::string& option, const std::string& s, double lo, double hi, bool open_lo) {
  double v = 0;
  if (!parse_double(s, v) || !std::isfinite(v) || v > hi || v < lo || (open_lo && v == lo)) {
    char range[96];
    std::snprintf(range, sizeof range, "a number in %s%g, %g]", open_lo ? "(" : "[", lo, hi);
    fail(option, range, s);
  }
  return v;
}


}  // namespace

std::string synth_usage() {
  return "usage: depthmot-synth --out DIR [--seed S] [options]\n\n"
         "Renders synthetic drone sequences (textured ground with roads, cuboid pedestrians, cars, vans,\n"
         "trucks, buses) with exact depth and camera poses, in the VisDrone2019-MOT layout:\n"
         "DIR/sequences/<seq>/0000001.jpg, DIR/annotations/<seq>.txt, plus DIR/depth/<seq>/0000001.png\n"
         "(uint16, cm), DIR/poses/<seq>.txt (camera-to-world 3x4), DIR/calib/<seq>.txt (fx fy cx cy),\n"
         "DIR/preview/<seq>.jpg (four frames with boxes above their depth) and DIR/manifest.json. The same\n"
         "options give byte-identical files.\n\n"
         "  --out DIR            output folder (required)\n"
         "  --seed S             random seed (default 0)\n"
         "  --sequences K        number of sequences synth_0000.. (2)\n"
         "  --frames N           frames per sequence, <= 100000 (100)\n"
         "  --size WxH           image size (960x540)\n"
         "  --objects M          road users per sequence, <= 10000; more = more crowded (40)\n"
         "  --pedestrians P      fraction of pedestrians among them (0.35)\n"
         "  --fps F              frame rate (30)\n"
         "  --speed V            drone forward speed, m/s (6)\n"
         "  --altitude A         mean drone height, m (40)\n"
         "  --pitch D            mean camera depression below the horizon, degrees (50)\n"
         "  --hfov D             horizontal field of view, degrees (70)\n"
         "  --yaw-amplitude D    slow heading oscillation, degrees (12)\n"
         "  --jerk X             sudden camera jerks: rotations up to X degrees per axis and translations "
         "up\n"
         "                       to 0.25 X m per axis, decaying over ~6 frames; 0 = none (0)\n"
         "  --jerk-rate R        probability that a frame starts a jerk (0.05)\n"
         "  --ground IMAGE       image spread over the ground (procedural ground outside it)\n"
         "  --ground-extent E    its width on the ground, m, centred on the flight (300)\n"
         "  --quality Q          JPEG quality (95)\n"
         "  --detections         also write DIR/detections/<seq>.txt: a simulated detector's output\n"
         "                       (MOTChallenge rows frame,-1,x,y,w,h,score,category,-1,-1; misses grow\n"
         "                       with occlusion, low scores on occluded objects; train/synth/detector.h)\n"
         "  --det-miss R         its miss rate on fully visible objects (0.05)\n"
         "  --det-jitter J       its box-edge noise, fraction of the box side (0.04)\n"
         "  --det-fp N           its false positives per frame, mean (1)\n"
         "  --help               this text\n";
}

SynthOptions parse_synth_args(const std::vector<std::string>& args) {
  SynthOptions o;
  bool have_out = false;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      o.help = true;
      continue;
    }
    if (a.rfind("--", 0) != 0) throw std::invalid_argument("depthmot-synth: unexpected argument " + a);
    if (a == "--detections") {
      o.detections = true;
      continue;
    }
    if (i + 1 >= args.size()) fail(a, "a value", "");
    const std::string& v = args[++i];
    if (a == "--out") {
      if (v.empty()) fail(a, "a folder", v);
      o.out = v, have_out = true;
    } else if (a == "--seed") {
      o.seed = static_cast<uint64_t>(parse_int(a, v, 0, (1ll << 62)));
    } else if (a == "--sequences") {
      o.sequences = static_cast<int>(parse_int(a, v, 1, 9999));
    } else if (a == "--frames") {
      o.frames = static_cast<int>(parse_int(a, v, 1, 100000));
    } else if (a == "--size") {
      const size_t x = v.find('x');
      if (x == std::string::npos) fail(a, "WxH", v);
      errno = 0;
      char *e1 = nullptr, *e2 = nullptr;
      const long w = std::strtol(v.c_str(), &e1, 10);
      const long h = std::strtol(v.c_str() + x + 1, &e2, 10);
      if (x == 0 || e1 != v.c_str() + x || e2 != v.c_str() + v.size() || x + 1 == v.size() ||
          errno == ERANGE || w < 8 || h < 8 || w > 16384 || h > 16384)
        fail(a, "WxH with sides in [8, 16384]", v);
      o.width = static_cast<int>(w), o.height = static_cast<int>(h);
    } else if (a == "--objects") {
      o.objects = static_cast<int>(parse_int(a, v, 0, 10000));
    } else if (a == "--pedestrians") {
      o.pedestrians = parse_real(a, v, 0, 1, false);
    } else if (a == "--fps") {
      o.fps = parse_real(a, v, 0, 1000, true);
    } else if (a == "--speed") {
      o.speed = parse_real(a, v, 0, 200, false);
    } else if (a == "--altitude") {
      o.altitude = parse_real(a, v, 1, 5000, true);
    } else if (a == "--pitch") {
      o.pitch = parse_real(a, v, 0, 89.9, true);
    } else if (a == "--hfov") {
      o.hfov = parse_real(a, v, 1, 169, true);
    } else if (a == "--yaw-amplitude") {
      o.yaw_amplitude = parse_real(a, v, 0, 180, false);
    } else if (a == "--jerk") {
      o.jerk = parse_real(a, v, 0, 45, false);
    } else if (a == "--jerk-rate") {
      o.jerk_rate = parse_real(a, v, 0, 1, false);
    } else if (a == "--ground") {
      if (v.empty()) fail(a, "an image file", v);
      o.ground = v;
    } else if (a == "--ground-extent") {
      o.ground_extent = parse_real(a, v, 0, 1e6, true);
    } else if (a == "--quality") {
      o.quality = static_cast<int>(parse_int(a, v, 1, 100));
    } else if (a == "--det-miss") {
      o.detector.miss_rate = parse_real(a, v, 0, 1, false);
    } else if (a == "--det-jitter") {
      o.detector.jitter = parse_real(a, v, 0, 1, false);
    } else if (a == "--det-fp") {
      o.detector.false_positives = parse_real(a, v, 0, 1000, false);
    } else {
      throw std::invalid_argument("depthmot-synth: unknown option " + a + " (see --help)");
    }
  }
  if (!have_out && !o.help) throw std::invalid_argument("depthmot-synth: --out DIR is required (see --help)");
  // Object states are kept for every frame.
  if (static_cast<int64_t>(o.frames) * std::max(o.objects, 1) > 20000000)
    fail("--frames times --objects", "at most 20000000",
         std::to_string(o.frames) + " x " + std::to_string(o.objects));
  return o;
}

}  // namespace depthmot::train::synth

int main(int argc, char** argv) {
  using namespace depthmot::train::synth;
  try {
    const SynthOptions options = parse_synth_args(std::vector<std::string>(argv + 1, argv + argc));
    if (options.help) {
      std::fputs(synth_usage().c_str(), stdout);
      return 0;
    }
    const auto summaries = write_synth_dataset(options);
    for (const SynthSequenceSummary& s : summaries) {
      int objects = 0, annotated = 0;
      for (const auto& [name, n] : s.objects) objects += n;
      for (const auto& [name, n] : s.annotated) annotated += n;
      std::fprintf(stderr, "%s: %d frames, %d objects (%d annotated), %lld boxes, %zu jerks\n",
                   s.name.c_str(), s.frames, objects, annotated, static_cast<long long>(s.rows),
                   s.jerk_frames.size());
    }
    std::fprintf(stderr, "wrote %s/manifest.json\n", options.out.c_str());
    return 0;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "depthmot-synth: %s\n", e.what());
    return 1;
  }
}
