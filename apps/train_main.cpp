// depthmot-train: trains DepthMOT (DLA-34 + depth decoder + PoseNet) or FairMOT (DLA-34) (train/trainer.h).
#include <omp.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "apps/cli/cli.h"
#include "apps/cli/signals.h"
#include "apps/pipeline/validate.h"
#include "depth/models.h"
#include "train/trainer.h"

namespace {

using depthmot::pipeline::CmcMode;
using depthmot::pipeline::TrackerKind;
using depthmot::pipeline::ValidationSetup;
using depthmot::train::TrainOptions;

// Validation options beside the trainer's: where the held-out sequences are and how they are tracked.
struct ValOptions {
  std::string data;  // "" = --data
  std::vector<std::string> sequences;
  std::string frames;  // core::SequenceFrameRanges text
  CmcMode cmc = CmcMode::kNone;
  TrackerKind tracker = TrackerKind::kByteTrack;
  int width = 0, height = 0;  // 0: the training input size
  int depth_stride = 5;
};

void declare(depthmot::cli::Parser& p, TrainOptions& o, ValOptions& v, int& threads) {
  using depthmot::cli::PathKind;
  using depthmot::train::OptimizerKind;
  p.group("data");
  p.option("--data", o.data, "PATH",
           "dataset root (depthmot-synth's output is a VisDrone layout); jde: FairMOT's data config JSON")
      .required()
      .must_exist(PathKind::kAny);
  p.choice("--layout", o.layout, {"visdrone", "uavdt", "mot", "jde"},
           "the dataset's layout (train/datasets.h, train/jde_dataset.h)");
  p.option("--sequences", o.sequences, "LIST", "training sequences").default_text("all");
  p.option("--extra-data", o.extra_data, "DIR",
           "a second dataset mixed into every epoch (all its sequences; --frames and the class map of "
           "--layout apply to it too; e.g. depthmot-synth's street scenes beside real video)")
      .must_exist(PathKind::kDirectory)
      .no_default();
  p.choice("--extra-layout", o.extra_layout, {"visdrone", "uavdt", "mot"}, "the layout of --extra-data");
  p.option("--frames", o.frames, "RANGES",
           "frames trained on: A-B for every sequence, or SEQ:A-B items, comma-separated (A-: to the end); "
           "triplets never reach outside them")
      .validate([](const std::string& t) { depthmot::core::parse_sequence_frame_ranges(t); })
      .default_text("all");
  p.option("--split", o.split, "NAME",
           "uavdt: official-train | official-test | depthmot-train | depthmot-test | all; jde: the data "
           "config's key")
      .default_text("uavdt all, jde train");
  p.option("--jde-base", o.jde_base, "DIR", "jde: the folder the config's paths are relative to")
      .must_exist(PathKind::kDirectory)
      .default_text("the config's folder");
  p.option("--num-classes", o.num_classes, "C", "heatmap classes")
      .range(1, 1000)
      .default_text("2 for visdrone (pedestrian / vehicle), else 1");
  p.size("--input-size", o.width, o.height, "WxH", "network input").range(32, 8192).multiple_of(32);
  p.flag("--no-augment", o.augment, false, "no HSV jitter or flips");
  p.option("--zoom", o.zoom, "Z",
           "random zoom-in: a crop of 1/z of the frame, z log-uniform in [--zoom-min, Z], the same for the "
           "three frames (boxes and K follow), so that near objects are seen too (1: off)")
      .range(1, 16);
  p.option("--zoom-min", o.zoom_min, "Z",
           "the smallest zoom: with --zoom-prob 1, a network trained on crops of a frame at --input-size "
           "sees it at Z to --zoom times the scale of the whole frame")
      .range(1, 16);
  p.option("--zoom-prob", o.zoom_prob, "P", "probability of a zoomed sample").range(0, 1);
  p.option("--appearance", o.appearance, "P",
           "contrast (x0.5-1.5), grayscale and Gaussian blur (sigma 0.5-2 px), each with probability P, the "
           "same for the three frames: colour and sharpness stop being cues of the training scene (0: off)")
      .range(0, 1);
  p.flag("--affine", o.affine, true,
         "FairMOT's random affine on every sample: rotation +-5 degrees, scale 0.5-1.2, translation 0.1, "
         "shear +-2 degrees (detection only: needs --no-depth)");
  p.option("--frame-gap", o.frame_gap, "G",
           "triplets (t - G, t, t + G): a wider baseline for the depth and pose networks on high-frame-rate "
           "video")
      .range(1, 1000);
  p.option("--workers", o.workers, "N", "loader threads (0: batches built by the training thread)")
      .range(0, 64);
  p.group("model");
  p.choice("--arch", o.arch, depthmot::depth::arch_names(), "the network");
  p.flag("--no-depth", o.objective.depth, false,
         "detection loss only (plain FairMOT; needed with fairmot-dla34)");
  p.flag("--reid", o.objective.reid,
         "train an ID head (FairMOT's embedding + classifier + cross-entropy with its own uncertainty "
         "weight); off by default, as DepthMOT trains");
  p.option("--reid-dim", o.reid_dim, "D", "embedding size of the ID head").range(1, 4096);
  p.option("--init", o.init, "CKPT",
           "start from these weights (FairMOT, DepthMOT, CenterNet or ours; what fits is "
           "loaded, the rest reported)")
      .must_exist(PathKind::kFile)
      .no_default();
  p.option("--freeze", o.freeze, "PREFIXES", "parameter-name prefixes kept fixed (e.g. base.)").no_default();
  p.option("--hm-weight", o.objective.det.hm, "W", "heatmap loss weight").min(0);
  p.option("--wh-weight", o.objective.det.wh, "W", "box-size loss weight").min(0);
  p.option("--off-weight", o.objective.det.off, "W", "centre-offset loss weight").min(0);
  p.group("optimisation");
  p.option("--epochs", o.epochs, "N", "epochs").range(1, 100000);
  p.option("--batch-size", o.batch_size, "B", "triplets per step").range(1, 256);
  p.option("--lr", o.lr, "LR", "learning rate (FairMOT: 1e-4 for batch 12; scale it)")
      .greater_than(0)
      .max(10);
  p.option("--depth-lr", o.depth_lr, "LR",
           "learning rate of the depth decoder and the pose network (monodepth2 trains them at 1e-4)")
      .greater_than(0)
      .max(10)
      .default_text("--lr");
  p.option("--lr-step", o.lr_step, "LIST", "epochs after which the lr is multiplied by 0.1");
  p.option("--warmup-steps", o.warmup_steps, "N", "linear warm-up from 0.1 x lr").range(0, 10000000);
  p.choice("--optimizer", o.optimizer,
           {{"adam", OptimizerKind::kAdam}, {"adamw", OptimizerKind::kAdamW}, {"sgd", OptimizerKind::kSgd}},
           "the optimiser");
  p.option("--weight-decay", o.weight_decay, "WD", "L2 (adam, sgd) or decoupled (adamw) weight decay")
      .range(0, 1);
  p.option("--momentum", o.momentum, "M", "sgd momentum").range(0, 1);
  p.option("--ema", o.ema, "DECAY",
           "keep an average of the weights, as ByteTrack's ModelEMA (decay 0.9998 there), with TensorFlow's "
           "warm-up min(DECAY, (1 + n) / (10 + n)) at step n; checkpoints, validation and depthmot-track use "
           "the average (0: off)")
      .range(0, 0.999999);
  p.option("--clip-grad", o.clip_grad, "NORM", "clip the global gradient norm (0: no clipping)").min(0);
  p.group("run");
  p.option("--out", o.out, "DIR", "run folder: config, logs, TensorBoard, curves, checkpoints")
      .writes(PathKind::kDirectory)
      .required();
  p.option("--resume", o.resume, "DIR", "continue the run in DIR from its last checkpoint")
      .must_exist(PathKind::kDirectory)
      .updated_by_outputs()
      .no_default();
  p.option("--seed", o.seed, "S",
           "seed of the initial weights, the sample order, augmentation and the loss noise");
  p.option("--max-minutes", o.max_minutes, "M", "stop cleanly (checkpoint written) after M minutes")
      .min(0)
      .default_text("no limit");
  p.flag("--detect-anomaly", o.detect_anomaly,
         "check every op's output and gradient for NaN / inf and stop at the first, naming the op (slow)");
  p.option("--max-steps", o.max_steps, "N", "stop cleanly after N optimiser steps in total")
      .min(0)
      .default_text("no limit");
  p.option("--checkpoint-every", o.checkpoint_every, "N",
           "write checkpoints/last every N steps (and each epoch)")
      .range(1, 100000000);
  p.group("validation");
  p.option("--val-every", o.val_every, "N",
           "track the validation sequences and score them at the end of every N-th epoch (0: never; the "
           "run's last weights are always scored when there are validation sequences)")
      .range(0, 100000);
  p.option("--val-every-steps", o.val_every_steps, "N", "also every N optimiser steps (0: never)")
      .range(0, 100000000);
  p.option("--val-data", v.data, "DIR", "dataset root of the validation sequences (same layout as --data)")
      .must_exist(PathKind::kDirectory)
      .default_text("--data");
  p.option("--val-sequences", v.sequences, "LIST",
           "validation sequences; they must not be training sequences of the same root")
      .default_text("all of --val-data; none without --val-data");
  p.option("--val-frames", v.frames, "RANGES",
           "frames validated on, as --frames (e.g. PETS09-S2L1:601-795): each sequence's range is tracked "
           "and scored as a sequence of its own; on a training sequence they must not meet its --frames")
      .validate([](const std::string& t) { depthmot::core::parse_sequence_frame_ranges(t); })
      .default_text("all");
  p.choice("--val-cmc", v.cmc, {{"none", CmcMode::kNone}, {"gmc", CmcMode::kGmc}, {"pose", CmcMode::kPose}},
           "camera-motion compensation when tracking them (pose: the network's own depth and pose)");
  p.choice("--val-tracker", v.tracker,
           {{"bytetrack", TrackerKind::kByteTrack}, {"depthmot", TrackerKind::kDepthMot}},
           "the tracker, at its defaults (depthmot: DepthMOT's update_depth, conf_thres 0.4)");
  p.size("--val-input-size", v.width, v.height, "WxH",
         "network input when validating, e.g. the frames' own size for a network trained on --zoom crops")
      .range(32, 8192)
      .multiple_of(32)
      .default_text("--input-size");
  p.option("--val-depth-stride", v.depth_stride, "K", "score the depth of every K-th frame (synthetic data)")
      .range(1, 100000);
  p.group("data parallel (mpirun -np K depthmot-train ..., or srun)");
  p.flag("--sync-bn", o.sync_bn,
         "synchronised BatchNorm: training statistics over every rank's batch (torch.nn.SyncBatchNorm)");
  p.option("--bucket-mb", o.bucket_mb, "MB",
           "gradient bucket size: each bucket's average starts once its gradients are ready (DDP's "
           "bucket_cap_mb)")
      .greater_than(0)
      .max(4096);
  p.option("--comm-timeout", o.comm_timeout, "S",
           "seconds a rank waits for the others (rank 0's validation included) before the job is stopped")
      .range(1, 1000000);
  p.option("--threads", threads, "N", "OpenMP threads (per rank)").range(1, 1024).default_text("all cores");
  p.flag("--quiet", o.quiet, "no progress bar");
  p.allow_config();
}

// The validation setup, or none without validation sequences; refuses validation sequences that are also
// training sequences of the same root, and options that need validation sequences without them.
std::optional<ValidationSetup> validation_setup(const TrainOptions& o, const ValOptions& v) {
  const bool wanted = o.val_every > 0 || o.val_every_steps > 0;
  if (v.data.empty() && v.sequences.empty()) {
    if (wanted)
      throw std::invalid_argument("--val-every needs validation sequences (--val-data or --val-sequences)");
    return std::nullopt;
  }
  ValidationSetup s;
  s.root = v.data.empty() ? o.data : v.data;
  s.layout = o.layout;
  s.sequences = v.sequences;
  s.arch = o.arch;
  s.input_w = v.width > 0 ? v.width : o.width;
  s.input_h = v.height > 0 ? v.height : o.height;
  s.cmc = v.cmc;
  s.tracker = v.tracker;
  s.depth_stride = v.depth_stride;
  s.results_dir = (std::filesystem::path(o.out) / "val" / "results").string();
  s.depth_images_dir = (std::filesystem::path(o.out) / "val" / "depth").string();
  if (s.cmc == CmcMode::kPose && o.arch != "depthmot-dla34")
    throw std::invalid_argument("--val-cmc pose needs --arch depthmot-dla34");
  s.frames = depthmot::core::parse_sequence_frame_ranges(v.frames);
  const depthmot::core::SequenceFrameRanges trained = depthmot::core::parse_sequence_frame_ranges(o.frames);
  std::error_code ec;
  const bool same_root = std::filesystem::equivalent(s.root, o.data, ec);
  if (!o.extra_data.empty() && std::filesystem::equivalent(s.root, o.extra_data, ec))
    throw std::invalid_argument(
        "--val-data '" + s.root +
        "' is --extra-data, whose sequences are all trained on; validate on another root");
  // A missing sequence or annotation file stops us now.
  for (const std::string& seq : depthmot::pipeline::validation_sequences(s)) {
    if (!same_root) break;
    const bool is_trained =
        o.sequences.empty() || std::find(o.sequences.begin(), o.sequences.end(), seq) != o.sequences.end();
    if (!is_trained || !trained.of(seq).overlaps(s.frames.of(seq))) continue;
    const std::string apart = " (training frames " + trained.of(seq).text() + ", validation frames " +
                              s.frames.of(seq).text() + "; --frames / --val-frames can keep them apart)";
    if (o.sequences.empty())
      throw std::invalid_argument(
          "--val-sequences of the training root need --sequences for training (else they are trained on)" +
          apart);
    throw std::invalid_argument("validation sequence '" + seq + "' is also a training sequence" + apart);
  }
  return s;
}

const char* end_text(depthmot::train::TrainEnd e) {
  switch (e) {
    case depthmot::train::TrainEnd::kFinished:
      return "finished";
    case depthmot::train::TrainEnd::kTimeBudget:
      return "time budget reached";
    case depthmot::train::TrainEnd::kStepBudget:
      return "step budget reached";
    case depthmot::train::TrainEnd::kSignal:
      return "stopped by a signal";
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  TrainOptions o;
  int threads = 0;
  depthmot::cli::Parser p(
      "depthmot-train", "--data DIR --out DIR [options]",
      "Trains DepthMOT (DLA-34 + depth decoder + PoseNet, the detection loss and the "
      "self-supervised depth and pose loss under the learned uncertainty weighting) or, with "
      "--arch fairmot-dla34 --no-depth, FairMOT, on (t-1, t, t+1) triplets of a VisDrone, "
      "UAVDT or MOTChallenge dataset. SIGINT / SIGTERM write a checkpoint and exit 130 / 143. Under "
      "mpirun -np K (or srun), K ranks train data-parallel: rank r reads shard r of every epoch, "
      "gradients are averaged over the ranks during backward, rank 0 writes the run folder "
      "(docs/distributed.md).");
  ValOptions v;
  declare(p, o, v, threads);
  return depthmot::cli::run(argc, argv, p, [&] {
    o.config_json = p.to_json();
    std::optional<ValidationSetup> val;
    try {
      depthmot::train::check_train_options(o);
      val = validation_setup(o, v);
    } catch (const std::invalid_argument& e) {
      throw depthmot::cli::UsageError(e.what());
    }
    if (threads > 0) omp_set_num_threads(threads);
    depthmot::train::DistributedRuntime dist(nullptr, nullptr);
    depthmot::train::ProcessGroup& world = dist.world();
    const bool lead = world.rank() == 0;
    if (!lead) o.quiet = true;
    if (world.size() > 1 && lead)
      std::fprintf(stderr, "depthmot-train: %d ranks x batch %d (global batch %d)%s\n", world.size(),
                   o.batch_size, world.size() * o.batch_size, o.sync_bn ? ", synchronised BatchNorm" : "");
    depthmot::train::Validator validate;
    if (val && lead)
      validate = [&](const std::string& weights) {
        return depthmot::pipeline::validate_checkpoint(weights, *val).named();
      };
    depthmot::cli::StopOnSignals signals;
    depthmot::train::TrainResult r;
    try {
      r = depthmot::train::run_training(o, &depthmot::cli::stop_signal(), validate, &world);
    } catch (const std::exception& e) {
      // One rank's error ends the job at once (MPI_Abort), instead of the others waiting in a collective.
      if (world.size() > 1) world.abort(e.what());
      throw;
    }
    if (!lead)
      return r.end == depthmot::train::TrainEnd::kSignal ? depthmot::cli::exit_status_for_signal(r.signal)
                                                         : depthmot::cli::kExitOk;
    std::fprintf(stderr, "depthmot-train: %s after %lld steps (%.1f min of training); weights %s\n",
                 end_text(r.end), static_cast<long long>(r.steps), r.minutes, r.checkpoint.c_str());
    if (!r.best.empty())
      std::fprintf(stderr, "depthmot-train: best validation HOTA %.4f: %s\n", r.best_score, r.best.c_str());
    return r.end == depthmot::train::TrainEnd::kSignal ? depthmot::cli::exit_status_for_signal(r.signal)
                                                       : depthmot::cli::kExitOk;
  });
}
