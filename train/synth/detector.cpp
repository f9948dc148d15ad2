#include "train/synth/detector.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/random.h"

namespace depthmot::train::synth {

namespace {

int poisson(core::Generator& rng, double mean) {  // Knuth; means here are small
  const double limit = std::exp(-mean);
  int k = 0;
  for (double p = rng.uniform(); p > limit; p *= rng.uniform()) ++k;
  return k;
}

// Clips tlwh to the image; false when less than 1 px is left in either direction.
bool clip_box(double& x0, double& y0, double& x1, double& y1, int width, int height) {
  x0 = std::clamp(x0, 0.0, double(width));
  x1 = std::clamp(x1, 0.0, double(width));
  y0 = std::clamp(y0, 0.0, double(height));
  y1 = std::clamp(y1, 0.0, double(height));
  return x1 - x0 >= 1 && y1 - y0 >= 1;
}

}  // namespace

std::vector<SimulatedDetection> simulate_detections(const std::vector<Annotation>& annotations, int frame,
                                                    int width, int height, const DetectorOptions& o) {
  if (width < 1 || height < 1 || o.miss_rate < 0 || o.occlusion_miss < 0 || o.min_size < 0 || o.jitter < 0 ||
      o.false_positives < 0 || !std::isfinite(o.false_positives))
    throw std::invalid_argument(
        "[simulate_detections] expected a positive image size and non-negative rates, got " +
        std::to_string(width) + "x" + std::to_string(height) + ", miss " + std::to_string(o.miss_rate) +
        ", false positives " + std::to_string(o.false_positives));
  core::Generator rng(core::splitmix64(o.seed ^ core::splitmix64(uint64_t(frame))));
  std::vector<SimulatedDetection> out;
  for (const Annotation& a : annotations) {
    // Every draw is made for every object, so one object's fate does not shift the others' numbers.
    const double u_miss = rng.uniform(),
                 n[5] = {rng.normal(), rng.normal(), rng.normal(), rng.normal(), rng.normal()};
    const double v = a.visibility_pct >= 0 ? std::clamp(a.visibility_pct / 100.0, 0.0, 1.0) : 1.0;
    const double p_miss =
        std::min(a.w, a.h) < o.min_size ? 0.5 : std::min(1.0, o.miss_rate + o.occlusion_miss * (1 - v));
    if (u_miss < p_miss) continue;
    double x0 = a.x + n[0] * o.jitter * a.w, x1 = a.x + a.w + n[1] * o.jitter * a.w;
    double y0 = a.y + n[2] * o.jitter * a.h, y1 = a.y + a.h + n[3] * o.jitter * a.h;
    if (x1 < x0) std::swap(x0, x1);
    if (y1 < y0) std::swap(y0, y1);
    if (!clip_box(x0, y0, x1, y1, width, height)) continue;
    const double score = std::clamp(0.3 + 0.65 * v + 0.08 * n[4], 0.05, 0.99);
    out.push_back({float(x0), float(y0), float(x1 - x0), float(y1 - y0), float(score), a.cls});
  }
  const double s = width / 960.0;
  for (int k = poisson(rng, o.false_positives); k > 0; --k) {
    const double w = (20 + 60 * rng.uniform()) * s, h = (15 + 45 * rng.uniform()) * s;
    double x0 = rng.uniform() * width - w / 2, y0 = rng.uniform() * height - h / 2;
    double x1 = x0 + w, y1 = y0 + h;
    const double score = 0.1 + 0.5 * rng.uniform();
    if (clip_box(x0, y0, x1, y1, width, height))
      out.push_back({float(x0), float(y0), float(x1 - x0), float(y1 - y0), float(score), 4});
  }
  return out;
}

}  // namespace depthmot::train::synth
