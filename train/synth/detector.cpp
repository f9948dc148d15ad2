#include "train/synth/detector.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

namespace depthmot::train::synth {

namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Distributions written out, so the numbers do not depend on the standard library's implementations.
double uniform01(std::mt19937_64& rng) {
  return double(rng() >> 11) * 0x1.0p-53;
}

double normal(std::mt19937_64& rng) {  // Box-Muller
  const double u1 = 1.0 - uniform01(rng), u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

int poisson(std::mt19937_64& rng, double mean) {  // Knuth; means here are small
  const double limit = std::exp(-mean);
  int k = 0;
  for (double p = uniform01(rng); p > limit; p *= uniform01(rng)) ++k;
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
  std::mt19937_64 rng(splitmix64(o.seed ^ splitmix64(uint64_t(frame))));
  std::vector<SimulatedDetection> out;
  for (const Annotation& a : annotations) {
    // Every draw is made for every object, so one object's fate does not shift the others' numbers.
    const double u_miss = uniform01(rng),
                 n[5] = {normal(rng), normal(rng), normal(rng), normal(rng), normal(rng)};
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
    const double w = (20 + 60 * uniform01(rng)) * s, h = (15 + 45 * uniform01(rng)) * s;
    double x0 = uniform01(rng) * width - w / 2, y0 = uniform01(rng) * height - h / 2;
    double x1 = x0 + w, y1 = y0 + h;
    const double score = 0.1 + 0.5 * uniform01(rng);
    if (clip_box(x0, y0, x1, y1, width, height))
      out.push_back({float(x0), float(y0), float(x1 - x0), float(y1 - y0), float(score), 4});
  }
  return out;
}

}  // namespace depthmot::train::synth
