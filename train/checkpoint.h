#pragma once
// Training checkpoints: the weights in a file the official code loads, and everything else a run needs to
// continue exactly in a second file beside it.
//
// <dir>/<name>.safetensors        the model's state_dict under PyTorch's names (float32; BatchNorm's
//                                 num_batches_tracked as int64), metadata {"format": "pt", "arch", "epoch",
//                                 "step", "run_token"}; loads with safetensors.torch.load_file +
//                                 model.load_state_dict, and in depthmot-track / -infer / -inspect --arch.
// <dir>/<name>.train.safetensors  "optimizer.<key>" (the optimiser's state_dict), "extra.<key>" (trained
//                                 tensors outside the model, e.g. the uncertainty weights s_det / s_depth),
//                                 metadata {"epoch", "step", "batch_in_epoch", "best_metric",
//                                 "train_minutes", "rng", "config", "run_token"}.
// Both are written atomically (temporary + fsync + rename), the training state first, and the previous
// training state is kept as <name>.prev.train.safetensors until the new weights are in place. A crash at any
// moment therefore leaves a complete pair: the new one, or the previous weights beside the previous training
// state (the shared run_token says which). load_train_checkpoint takes the complete pair, and refuses files
// that match no training state. A failed save (disk full) puts the previous training state back, and a save
// removes the temporaries that killed processes left beside its files.
#include <cstdint>
#include <limits>
#include <map>
#include <string>

#include "core/tensor.h"
#include "nn/module.h"

namespace depthmot::train {

/// What a run needs besides the model weights to continue where it stopped.
struct TrainState {
  int64_t epoch = 0;           // epoch being trained (0-based)
  int64_t step = 0;            // optimiser steps done
  int64_t batch_in_epoch = 0;  // batches of `epoch` already consumed (the loader's position)
  double best_metric = -std::numeric_limits<double>::infinity();  // best validation score so far
  double train_minutes = 0;  // training time so far, over every process of the run (validation excluded)
  std::string rng;           // core::Generator::state() of the run's generator
  std::string config;        // the resolved configuration (JSON)
  std::map<std::string, core::Tensor> optimizer;  // the optimiser's state_dict
  std::map<std::string, core::Tensor> extra;      // trained tensors outside the model
};

/// Writes <dir>/<name>.safetensors and <dir>/<name>.train.safetensors (see the header comment), creating
/// `dir`. Throws std::runtime_error naming the file and the reason on a failed write; the previous pair
/// stays in place and loadable.
void save_train_checkpoint(const std::string& dir, const std::string& name, const nn::Module& model,
                           const std::string& arch, const TrainState& state);

/// Loads the pair written by save_train_checkpoint: the weights into `model` strictly (a mismatch throws
/// std::runtime_error listing missing / unexpected / wrong-shape keys) and returns the training state of
/// the same save (<name>.train.safetensors, or <name>.prev.train.safetensors after a save that a crash
/// interrupted). Throws std::runtime_error naming the file when one is missing or unreadable, or when no
/// training state comes from the save that wrote the weights.
TrainState load_train_checkpoint(const std::string& dir, const std::string& name, nn::Module& model);

/// Paths of the pair.
std::string weights_path(const std::string& dir, const std::string& name);
std::string train_state_path(const std::string& dir, const std::string& name);
std::string previous_train_state_path(const std::string& dir, const std::string& name);

}  // namespace depthmot::train
