#pragma once
// A simulated object detector for the synthetic world: noisy detections made from a frame's ground-truth
// annotations, so that trackers (and camera-motion compensation under jerks) can be run and scored on
// synthetic sequences before a network is trained. Deterministic: a function of the annotations, the
// frame number and the seed.
//
// Per annotated object with visibility v = visibility_pct / 100 (the unoccluded fraction):
//   miss with probability min(1, miss_rate + occlusion_miss * (1 - v)), or 0.5 when its shorter side is
//   below min_size pixels (small objects are hard);
//   otherwise each box edge moves by N(0, jitter * side length), and the score is
//   clamp(0.3 + 0.65 v + N(0, 0.08), 0.05, 0.99): heavily occluded objects give low-score detections,
//   which is what ByteTrack's second association stage is for.
// Plus Poisson(false_positives) boxes per frame at uniform positions, car-like sizes (20-80 x 15-60 px
// scaled by the image width / 960), scores uniform in [0.1, 0.6), class 4.
// Boxes are clipped to the image; boxes left with a side under 1 px are dropped.
#include <cstdint>
#include <vector>

#include "train/dataset.h"

namespace depthmot::train::synth {

struct DetectorOptions {
  double miss_rate = 0.05;       // miss probability of a fully visible object
  double occlusion_miss = 0.5;   // added miss probability of a fully occluded one (linear in 1 - v)
  double min_size = 6;           // px
  double jitter = 0.04;          // std of each box edge, fraction of the box side
  double false_positives = 1.0;  // mean per frame
  uint64_t seed = 0;
};

/// One detection: tlwh in pixels, score in (0, 1), VisDrone category (1, 4, 5, 6, 9).
struct SimulatedDetection {
  float x = 0, y = 0, w = 0, h = 0;
  float score = 0;
  int cls = 0;
};

/// Detections of one frame (`frame` is 1-based) of a width x height image. Throws std::invalid_argument
/// ("[simulate_detections] expected ...") for negative rates / sizes or a non-positive image size.
std::vector<SimulatedDetection> simulate_detections(const std::vector<Annotation>& annotations, int frame,
                                                    int width, int height, const DetectorOptions& options);

}  // namespace depthmot::train::synth
