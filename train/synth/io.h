#pragma once
// depthmot-synth: option parsing and the dataset writer for the synthetic drone world
// (train/synth/world.h, train/synth/render.h).
//
// Output layout under --out DIR (VisDrone2019-MOT plus ground truth VisDrone does not have), for each
// sequence <seq> = synth_0000, synth_0001, ...:
//   DIR/sequences/<seq>/0000001.jpg   RGB frames, 7-digit 1-based frame numbers
//   DIR/annotations/<seq>.txt         `frame,id,x,y,w,h,score,category,truncation,occlusion` integers, rows
//                                     sorted by id then frame; x, y, x + w, y + h are the rounded box edges
//                                     (w, h >= 1); category 1 pedestrian, 4 car, 5 van, 6 truck, 9 bus;
//                                     truncation 0 / 1 (also beyond 50 % outside), occlusion 0 / 1 / 2
//                                     (see train/synth/render.h); objects without a visible pixel absent
//   DIR/depth/<seq>/0000001.png       16-bit PNG, camera-frame z in centimetres (round(100 z)); 0 = sky / no
//                                     depth / beyond 655.35 m
//   DIR/poses/<seq>.txt               `frame r11 r12 r13 t1 r21 r22 r23 t2 r31 r32 r33 t3` (camera-to-world
//                                     3x4, row-major, %.17g), camera axes x right, y down, z forward
//   DIR/calib/<seq>.txt               `fx fy cx cy` (pixels; pixel centres at col + 0.5, row + 0.5)
//   DIR/detections/<seq>.txt          with --detections: train/synth/detector.h's simulated detector,
//                                     MOTChallenge rows frame,-1,x,y,w,h,score,category,-1,-1 by frame
//   DIR/preview/<seq>.jpg             a picture to look at: four frames with boxes and ids above their depth
//   DIR/manifest.json                 tool version, seed, every option, conventions, per sequence: name,
//                                     seed, frames, size, K, jerk frames, object counts, files
// Every file is written atomically; the same options give byte-identical files. Files of an earlier run
// with more sequences / frames are not removed.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "train/synth/detector.h"
#include "train/synth/world.h"

namespace depthmot::train::synth {

inline constexpr const char* kSynthVersion = "1.0";

struct SynthOptions {
  std::string out;  // output folder (required)
  uint64_t seed = 0;
  int sequences = 2, frames = 100, width = 960, height = 540, objects = 40;
  double fps = 30;
  double jerk = 0, jerk_rate = 0.05;  // see train::synth::WorldOptions
  double speed = 6, altitude = 40, pitch = 50, hfov = 70, pedestrians = 0.35, yaw_amplitude = 12;
  bool street = false;                     // the camera moves along a sidewalk (WorldOptions::street)
  std::string ground;                      // optional ground image file (any format OpenCV reads)
  double ground_extent = 300;              // its width on the ground, m
  int quality = 95;                        // JPEG quality 1..100
  bool detections = false;                 // also write DIR/detections/<seq>.txt (a simulated detector)
  train::synth::DetectorOptions detector;  // its rates (the seed is derived from the sequence's)
};

/// World options of sequence `index` (its seed is derived from options.seed and index). The ground image
/// is not loaded here.
train::synth::WorldOptions synth_world_options(const SynthOptions& options, int index);

/// What was written for one sequence.
struct SynthSequenceSummary {
  std::string name;
  int frames = 0;
  std::vector<int> jerk_frames;
  std::map<std::string, int> objects;    // objects of the world per class name
  std::map<std::string, int> annotated;  // objects annotated in at least one frame, per class name
  int64_t rows = 0;                      // annotation rows
};

/// Writes the dataset described above. Shows a progress bar on stderr when it is a terminal (or always with
/// force_progress). Throws std::invalid_argument for bad options (the checks of parse_synth_args and
/// make_world) and std::runtime_error naming the file for an unreadable ground image or a failed write.
std::vector<SynthSequenceSummary> write_synth_dataset(const SynthOptions& options,
                                                      bool force_progress = false);

}  // namespace depthmot::train::synth
