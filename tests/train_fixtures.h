#pragma once
// Tiny training runs for the trainer and validation tests: a depthmot-synth dataset of 4-frame sequences
// (2 triplets each, the ends skipped: 2 steps an epoch at batch 1) and options for a 128x96 run on it.
#include <fstream>
#include <string>
#include <vector>

#include "tests/fixtures.h"
#include "train/synth/io.h"
#include "train/trainer.h"

namespace depthmot::testing {

/// `sequences` sequences synth_0000.. of `frames` frames, 256x192, 12 objects, in d/synth; returns that root.
inline std::string tiny_synth_dataset(const TempDir& d, int sequences = 1, int frames = 4) {
  train::synth::SynthOptions s;
  s.out = d.file("synth");
  s.seed = 3;
  s.sequences = sequences;
  s.frames = frames;
  s.width = 256;
  s.height = 192;
  s.objects = 12;
  train::synth::write_synth_dataset(s);
  return s.out;
}

/// DepthMOT at 128x96, batch 1, 2 epochs, no loader threads, no progress bar, seed 9, into `out`.
inline train::TrainOptions tiny_train_options(const std::string& data, const std::string& out) {
  train::TrainOptions o;
  o.data = data;
  o.out = out;
  o.width = 128;
  o.height = 96;
  o.batch_size = 1;
  o.workers = 0;
  o.epochs = 2;
  o.lr = 1e-4;
  o.seed = 9;
  o.quiet = true;
  o.checkpoint_every = 1000;
  o.config_json = "{\"test\": true}";
  return o;
}

/// The lines of a text file.
inline std::vector<std::string> lines_of(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) lines.push_back(l);
  return lines;
}

}  // namespace depthmot::testing
