#pragma once
// One training run of DepthMOT (DLA-34 + depth decoder + PoseNet) or FairMOT (DLA-34), the loop behind
// depthmot-train: batches of (t-1, t, t+1) triplets from the DataLoader, the objective of train/objective.h,
// backward, gradient clipping, the optimiser step under a learning-rate schedule; the step log (CSV and
// TensorBoard), loss curves, checkpoints (train/checkpoint.h) and exact resumption.
//
// Run folder OUT:
//   OUT/config.json                  the resolved options (depthmot-train --config reads it back)
//   OUT/log.csv                      one row per step (run_log.h trainer_log_columns())
//   OUT/tensorboard/events.out.tfevents.*   the same scalars for `tensorboard --logdir OUT/tensorboard`
//   OUT/loss_curves.png              redrawn at the end of every epoch and of the run
//   OUT/checkpoints/last.safetensors (+ last.train.safetensors)   every checkpoint_every steps, each epoch
//                                                                 and at a stop
//   OUT/checkpoints/best.safetensors (+ best.train.safetensors)   the checkpoint of the best validation
//                                                                 score so far (with a validator)
//   With an average of the weights (TrainOptions::ema), the weights files hold the average, which
//   validation, depthmot-track and the official code then use; the training state holds the trained
//   weights as "extra.ema_live.<name>", so that a resume continues exactly.
//   OUT/val.csv, OUT/val_curves.png  one row per validation: step, epoch (of that step, 0-based, as in
//                                    log.csv), train_minutes, the validator's values; the curves over
//                                    training minutes
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "train/distributed.h"
#include "train/objective.h"

namespace depthmot::train {

enum class OptimizerKind { kAdam, kAdamW, kSgd };

struct TrainOptions {
  std::string arch = "depthmot-dla34";  // or "fairmot-dla34"
  // Data.
  std::string layout = "visdrone";  // visdrone (also depthmot-synth's output) | uavdt | mot | jde
                                    // (data = FairMOT's data config JSON)
  std::string data;                 // dataset root
  std::string extra_data;           // a second dataset root mixed into every epoch ("" = none): all its
                                    // sequences, read with extra_layout (visdrone | uavdt | mot); the
                                    // class map of `layout` applies to its boxes too, and `frames`
                                    // to its sequences; names must differ from those of `data`
  std::string extra_layout = "visdrone";
  std::vector<std::string> sequences;  // training sequences (all when empty)
  std::string frames;                  // frames trained on, per sequence (core/frame_range.h; "" = all)
  std::string split;                   // uavdt: a uavdt_split() name; jde: the config's key ("" = default)
  std::string jde_base;                // jde: the folder the config's paths are relative to ("" = its own)
  int num_classes = 0;                 // 0: 2 for visdrone (DepthMOT's pedestrian / vehicle), else 1
  int width = 576, height = 320;       // network input
  bool augment = true;                 // HSV jitter and horizontal flips
  double zoom = 1, zoom_prob = 0.5;    // random zoom-in crops (SampleOptions::zoom_max; 1 = off)
  double zoom_min = 1;                 // the smallest zoom of a crop (SampleOptions::zoom_min)
  bool affine = false;                 // FairMOT's random affine (SampleOptions::affine; detection only)
  double appearance = 0;  // contrast / grayscale / blur probability (SampleOptions::appearance_prob)
  int frame_gap = 1;      // triplets (t - gap, t, t + gap), in frame numbers
  int workers = 2;
  // Optimisation.
  int epochs = 30;
  int batch_size = 4;
  double lr = 1e-4;
  double depth_lr = 0;            // > 0: the depth decoder's and pose network's own learning rate (0: lr)
  std::string lr_step = "20,27";  // epochs after which lr x 0.1 (FairMOT's --lr-step)
  int warmup_steps = 0;
  OptimizerKind optimizer = OptimizerKind::kAdam;
  double weight_decay = 0;
  double momentum = 0.9;            // SGD only
  double clip_grad = 0;             // max global gradient norm; 0 = no clipping (the norm is still logged)
  std::vector<std::string> freeze;  // parameter-name prefixes kept fixed
  double ema = 0;  // > 0: an average of the weights with this decay (train/ema.h), which checkpoints hold
  ObjectiveOptions objective;  // loss weights, depth on / off, reid (the ID head, classifier and loss)
  int64_t reid_dim = 128;      // with objective.reid: the ID head's embedding size (FairMOT's reid_dim)
  // Run.
  std::string init;             // checkpoint to start from (non-strict: what fits is loaded)
  std::string resume;           // run folder to continue (its checkpoints/last)
  std::string out;              // run folder
  uint64_t seed = 0;            // initial weights (core::manual_seed), sample order, augmentation, loss noise
  double max_minutes = 0;       // stop cleanly after this much training time (validation excluded); 0 = none
  int64_t max_steps = 0;        // stop cleanly after this many optimiser steps in total; 0 = no limit
  bool detect_anomaly = false;  // core/autograd/anomaly.h for the run: the first op making a NaN / inf throws
  int64_t checkpoint_every = 500;  // steps
  int val_every = 0;               // validate at the end of every val_every-th epoch; 0 = not by epoch
  int64_t val_every_steps = 0;     // validate every val_every_steps steps; 0 = not by step
  bool quiet = false;              // no progress bar
  // Data parallelism (run_training's group; train/distributed.h).
  bool sync_bn = false;        // SyncBatchNorm: training statistics over every rank's batch
  double bucket_mb = 25;       // gradient bucket size (DDP's bucket_cap_mb)
  double comm_timeout = 1800;  // seconds a collective may wait before the job is stopped
  std::string config_json;     // the resolved options, saved in OUT/config.json and the checkpoints
};

/// Why a run ended.
enum class TrainEnd { kFinished, kTimeBudget, kStepBudget, kSignal };

struct TrainResult {
  TrainEnd end = TrainEnd::kFinished;
  int signal = 0;              // with kSignal
  int64_t steps = 0;           // optimiser steps in total (resumed runs count the earlier ones)
  int64_t epoch = 0;           // epoch reached
  double minutes = 0;          // training time of this process
  std::vector<double> losses;  // the total loss of every step of this process
  std::string checkpoint;      // weights written last (OUT/checkpoints/last.safetensors)
  std::string best;            // OUT/checkpoints/best.safetensors when a validation kept one, else ""
  double best_score = 0;       // its score (the validator's first value)
  std::vector<std::pair<std::string, double>> last_validation;  // the values of the last validation
};

/// Scores the weights in a checkpoint file on held-out data: (name, value) pairs, the same names in the same
/// order on every call; the first value is the score `best` is chosen by (higher is better). The binary
/// gives one that tracks held-out sequences (apps/pipeline/validate.h), which train cannot depend on.
using Validator = std::function<std::vector<std::pair<std::string, double>>(const std::string& weights)>;

/// Checks the options (std::invalid_argument naming the option) without touching any file.
void check_train_options(const TrainOptions& options);

/// Trains into options.out, which must not hold a run already unless options.resume names it (nothing of
/// an earlier run is overwritten). `stop` (may be null) is polled before every step: non-zero (a signal
/// number) writes a checkpoint and returns kSignal. `validate` (may be empty) runs on checkpoints/last
/// every val_every epochs / val_every_steps steps and at the end of the run; when its score beats the
/// best so far, the checkpoint is kept as checkpoints/best. A non-finite loss or gradient norm throws
/// std::runtime_error naming the step, the loss terms and the last checkpoint written (which stays intact).
/// Data errors propagate as the readers and the loader throw them (naming the file).
///
/// Data parallel (a `group` of K > 1 ranks, all calling with the same options): rank r trains on the
/// loader's shard r (LoaderOptions::rank), so K ranks at batch size B see the batches of one rank at batch
/// K B; the weights, buffers and loss scalars of rank 0 are broadcast at the start; gradients are averaged
/// by a GradientReducer during backward; the detection losses are normalised by the counts of the whole
/// global batch (LossNormalizers) and the logged losses are the ranks' average. Stop signals, the time
/// budget (rank 0's clock) and non-finite losses are agreed on every step, so all ranks stop together.
/// Rank 0 alone writes OUT and validates; the others write nothing and return their own result.
TrainResult run_training(const TrainOptions& options, const std::atomic<int>* stop = nullptr,
                         const Validator& validate = {}, ProcessGroup* group = nullptr);

}  // namespace depthmot::train
