#include "train/trainer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>

#include "core/autograd/anomaly.h"
#include "core/autograd/grad_mode.h"
#include "core/io/atomic_file.h"
#include "core/progress.h"
#include "core/random.h"
#include "depth/models.h"
#include "train/checkpoint.h"
#include "train/datasets.h"
#include "train/ema.h"
#include "train/jde_dataset.h"
#include "train/loader.h"
#include "train/optim.h"
#include "train/run_log.h"
#include "train/samples.h"

namespace depthmot::train {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void bad(const std::string& what) {
  throw std::invalid_argument("[run_training] " + what);
}

bool frozen(const std::string& name, const std::vector<std::string>& prefixes) {
  for (const std::string& p : prefixes)
    if (name.compare(0, p.size(), p) == 0) return true;
  return false;
}

std::unique_ptr<Optimizer> make_optimizer(const TrainOptions& o, std::vector<ParamGroup> groups) {
  switch (o.optimizer) {
    case OptimizerKind::kAdam:
      return std::make_unique<Adam>(std::move(groups));
    case OptimizerKind::kAdamW:
      return std::make_unique<AdamW>(std::move(groups));
    case OptimizerKind::kSgd:
      return std::make_unique<SGD>(std::move(groups), SgdOptions{.momentum = o.momentum});
  }
  bad("unknown optimizer");
}

double value_or_nan(const core::Tensor& t) {
  return t.defined() ? t.item() : NAN;
}

std::string describe_terms(const ObjectiveTerms& t) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "total %g, hm %g, wh %g, reg %g, id %g, photometric %g, smoothness %g, s_det %g, s_depth %g",
                value_or_nan(t.total), value_or_nan(t.hm), value_or_nan(t.wh), value_or_nan(t.reg),
                value_or_nan(t.id), value_or_nan(t.photometric), value_or_nan(t.smoothness), t.s_det,
                t.s_depth);
  return buf;
}

// The validation log: OUT/val.csv (columns step, epoch, train_minutes and the validator's names, created at
// the first validation), the TensorBoard scalars val/<name> and OUT/val_curves.png over training minutes.
class Validation {
 public:
  // A resumed run (resumed_step >= 0) keeps the rows up to that step.
  Validation(const std::string& out, int64_t resumed_step)
      : csv_path_((fs::path(out) / "val.csv").string()),
        png_((fs::path(out) / "val_curves.png").string()),
        resumed_step_(resumed_step) {}

  void add(int64_t step, int64_t epoch, double minutes, const std::vector<std::pair<std::string, double>>& v,
           EventWriter& events) {
    std::vector<std::string> names;
    for (const auto& [name, value] : v) names.push_back(name);
    if (!csv_) {
      std::vector<std::string> cols = {"step", "epoch", "train_minutes"};
      cols.insert(cols.end(), names.begin(), names.end());
      const bool append = resumed_step_ >= 0 && fs::exists(csv_path_);
      csv_.emplace(csv_path_, cols, CsvLogOptions{.append = append, .keep_until = double(resumed_step_)});
      if (append) curves_ = read_csv_series(csv_path_, "train_minutes", names);
      curves_.resize(names.size());
      for (size_t k = 0; k < names.size(); ++k) curves_[k].name = names[k], curves_[k].panel = int(k);
    }
    std::vector<double> row = {double(step), double(epoch), minutes};
    std::vector<std::pair<std::string, double>> scalars;
    for (size_t k = 0; k < v.size(); ++k) {
      row.push_back(v[k].second);
      if (std::isfinite(v[k].second)) scalars.emplace_back("val/" + v[k].first, v[k].second);
      curves_.at(k).x.push_back(minutes);
      curves_[k].y.push_back(v[k].second);
    }
    csv_->row(row);
    csv_->flush();
    events.add_scalars(step, scalars);
    events.flush();
    // Values never measured (depth in FairMOT mode, on real video) get no panel.
    std::vector<Series> shown;
    for (const Series& c : curves_)
      if (std::any_of(c.y.begin(), c.y.end(), [](double y) { return std::isfinite(y); })) {
        shown.push_back(c);
        shown.back().panel = int(shown.size()) - 1;
      }
    if (!shown.empty())
      plot_curves(png_, shown, {.title = "validation over training minutes", .columns = 3, .smoothing = 0});
  }

 private:
  std::string csv_path_, png_;
  int64_t resumed_step_;
  std::optional<CsvLog> csv_;
  std::vector<Series> curves_;
};

std::string describe_validation(const std::vector<std::pair<std::string, double>>& v) {
  std::string text;
  for (const auto& [name, value] : v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s%s %.4g", text.empty() ? "" : ", ", name.c_str(), value);
    text += buf;
  }
  return text;
}

}  // namespace

void check_train_options(const TrainOptions& o) {
  if (o.arch != "depthmot-dla34" && o.arch != "fairmot-dla34")
    bad("expected an arch of depthmot-dla34 or fairmot-dla34, got '" + o.arch + "'");
  if (o.data.empty()) bad("expected a dataset root (--data), got none");
  if (o.layout != "visdrone" && o.layout != "uavdt" && o.layout != "mot" && o.layout != "jde")
    bad("expected a layout of visdrone, uavdt, mot or jde, got '" + o.layout + "'");
  if (!o.split.empty() && o.layout != "uavdt" && o.layout != "jde")
    bad("expected --split only with the uavdt or jde layout, got --layout " + o.layout);
  if (o.layout == "uavdt" && !o.split.empty()) uavdt_split(o.split);  // throws for an unknown name
  if (!o.jde_base.empty() && o.layout != "jde") bad("expected --jde-base only with --layout jde");
  if (!o.extra_data.empty() && o.extra_layout != "visdrone" && o.extra_layout != "uavdt" &&
      o.extra_layout != "mot")
    bad("expected an --extra-layout of visdrone, uavdt or mot, got '" + o.extra_layout + "'");
  if (o.out.empty()) bad("expected a run folder (--out), got none");
  if (o.arch == "fairmot-dla34" && o.objective.depth)
    bad("expected --no-depth with fairmot-dla34 (it has no depth decoder)");
  if (o.epochs < 1 || o.batch_size < 1 || o.width % 32 || o.height % 32)
    bad("expected epochs, batch size >= 1 and an input size in multiples of 32");
  if (o.frame_gap < 1 || o.frame_gap > 1000)
    bad("expected --frame-gap in [1, 1000], got " + std::to_string(o.frame_gap));
  if (!(o.depth_lr >= 0 && o.depth_lr <= 10))
    bad("expected --depth-lr in [0, 10], got " + std::to_string(o.depth_lr));
  if (o.objective.reid && (o.reid_dim < 1 || o.reid_dim > 4096))
    bad("expected --reid-dim in [1, 4096], got " + std::to_string(o.reid_dim));
  if (o.val_every < 0 || o.val_every_steps < 0)
    bad("expected --val-every and --val-every-steps >= 0, got " + std::to_string(o.val_every) + " and " +
        std::to_string(o.val_every_steps));
  LrSchedule::parse_lr_step(o.lr_step);         // throws on a malformed list
  core::parse_sequence_frame_ranges(o.frames);  // and on a malformed --frames
  if (!(o.zoom >= 1 && o.zoom <= 16) || !(o.zoom_prob >= 0 && o.zoom_prob <= 1))
    bad("expected --zoom in [1, 16] and --zoom-prob in [0, 1], got " + std::to_string(o.zoom) + " and " +
        std::to_string(o.zoom_prob));
  if (!(o.zoom_min >= 1 && o.zoom_min <= o.zoom))
    bad("expected --zoom-min in [1, --zoom = " + std::to_string(o.zoom) + "], got " +
        std::to_string(o.zoom_min));
  if (!(o.appearance >= 0 && o.appearance <= 1))
    bad("expected --appearance in [0, 1], got " + std::to_string(o.appearance));
  if (o.affine && o.objective.depth)
    bad("expected --affine with --no-depth (a random affine breaks the pinhole model of the depth loss)");
  if (!(o.ema >= 0 && o.ema < 1)) bad("expected --ema in [0, 1), got " + std::to_string(o.ema));
  if (!(o.bucket_mb > 0 && o.bucket_mb <= 4096))
    bad("expected --bucket-mb in (0, 4096], got " + std::to_string(o.bucket_mb));
  if (!(o.comm_timeout >= 1 && o.comm_timeout <= 1e6))
    bad("expected --comm-timeout in [1, 1e6] s, got " + std::to_string(o.comm_timeout));
}

TrainResult run_training(const TrainOptions& o, const std::atomic<int>* stop, const Validator& validate,
                         ProcessGroup* group) {
  check_train_options(o);
  ProcessGroup single;
  ProcessGroup& pg = group ? *group : single;
  const int ranks = pg.size();
  const bool dist = ranks > 1;
  const bool lead = pg.rank() == 0;  // writes OUT and validates
  pg.set_timeout(o.comm_timeout);
  pg.set_interrupt(stop);
  struct AnomalyScope {  // restores the process-wide switch, also when the run throws
    bool previous = core::anomaly_detection_enabled();
    explicit AnomalyScope(bool on) { core::set_anomaly_detection(on || previous); }
    ~AnomalyScope() { core::set_anomaly_detection(previous); }
  } anomaly(o.detect_anomaly);
  const double start_ms = core::now_ms();
  const std::string ckpt_dir = (fs::path(o.out) / "checkpoints").string();
  if (o.resume.empty() && fs::exists(weights_path(ckpt_dir, "last")))
    bad("expected a new run folder, got '" + o.out +
        "', which already holds a run (checkpoints/last); use --resume " + o.out +
        " to continue it or another --out");

  // Data: triplets of the training sequences.
  DatasetOptions dopt;
  dopt.sequences = o.sequences;
  if (o.layout == "uavdt" && !o.split.empty()) dopt.uavdt_split = o.split;
  if (o.layout == "mot") dopt.mot_classes = {1};  // FairMOT's MOT labels: pedestrians; the rest is ignored
  DatasetIndex index;
  if (o.layout == "jde") {
    JdeOptions jo;
    if (!o.split.empty()) jo.split = o.split;
    index = read_jde(o.data, o.jde_base, jo);
  } else {
    index = load_dataset(o.layout, o.data, dopt);
  }
  if (!o.extra_data.empty()) {
    DatasetOptions eopt;
    if (o.extra_layout == "mot") eopt.mot_classes = {1};
    DatasetIndex extra = load_dataset(o.extra_layout, o.extra_data, eopt);
    for (SequenceRecord& s : extra.sequences) {
      for (const SequenceRecord& t : index.sequences)
        if (t.name == s.name)
          bad("expected --extra-data sequences named apart from --data's, got '" + s.name + "' in both");
      index.sequences.push_back(std::move(s));
    }
  }
  keep_frames(index, core::parse_sequence_frame_ranges(o.frames));
  verify_images(index, dopt);  // a bad image stops the run now, not hours in
  const bool reid = o.objective.reid;
  const int64_t num_ids = reid ? assign_global_ids(index) : 0;
  if (reid && num_ids < 3)
    bad("expected at least 3 identities for --reid (FairMOT's embedding scale needs nID >= 3), got " +
        std::to_string(num_ids));
  SampleOptions so;
  so.width = o.width;
  so.height = o.height;
  const bool depthmot = o.arch == "depthmot-dla34";
  so.resize = depthmot ? ResizeMode::Plain : ResizeMode::Letterbox;
  so.hsv = so.flip = o.augment;
  so.zoom_max = o.zoom;
  so.zoom_min = o.zoom_min;
  so.zoom_prob = o.zoom_prob;
  so.affine = o.affine;
  so.appearance_prob = o.appearance;
  so.frame_gap = o.frame_gap;
  so.for_depth = o.objective.depth;
  so.seed = o.seed;
  if (o.layout == "visdrone") {
    so.class_map = depthmot_visdrone_class_map();
    so.num_classes = 2;
  }
  if (o.layout == "mot") so.class_map = {{1, 0}};
  if (o.num_classes > 0) so.num_classes = o.num_classes;
  LoaderOptions lo;
  lo.batch_size = o.batch_size;
  lo.seed = o.seed;
  lo.workers = o.workers;
  lo.rank = pg.rank();
  lo.world_size = ranks;
  DataLoader loader(std::move(index), so, lo);
  if (loader.batches_per_epoch() < 1)
    bad("expected at least one batch of " + std::to_string(o.batch_size) + " triplets, got " +
        std::to_string(loader.refs().size()) + " triplets");

  // Model, uncertainty weights, optimiser. The seed also fixes the initial weights (PyTorch's manual_seed).
  core::manual_seed(o.seed);
  depth::Model model = depth::make_model(o.arch, so.num_classes, reid ? o.reid_dim : 0);
  // The ID classifier belongs to the loss, as MotLoss's: in the optimiser and the training state, not in
  // the model's weights.
  std::optional<nn::Linear> classifier;
  if (reid) classifier.emplace(o.reid_dim, num_ids);
  core::Generator gen(o.seed);
  if (!o.init.empty()) {
    const std::string report = depth::load_weights(model, o.init, false);
    if (lead) std::fprintf(stderr, "depthmot-train: %s\n", report.c_str());
  }
  core::Tensor s_det = core::full({1}, depth::kUncertaintyInitDet).set_requires_grad();
  core::Tensor s_depth = core::full({1}, depth::kUncertaintyInitDepth).set_requires_grad();
  core::Tensor s_id = core::full({1}, kUncertaintyInitId).set_requires_grad();
  // Groups: the detector (and with --depth-lr the depth decoder and pose network apart), then the loss's
  // own parameters (FairMOT adds them to the same Adam).
  const bool depth_group = o.depth_lr > 0 && depthmot;
  std::vector<ParamGroup> groups(depth_group ? 3 : 2);
  groups[0].name = "model";
  groups.back().name = "uncertainty";
  for (ParamGroup& g : groups) g.lr = o.lr, g.weight_decay = o.weight_decay;
  if (depth_group) groups[1].name = "depth", groups[1].lr = o.depth_lr;
  for (auto& [name, p] : model.module->named_parameters()) {
    if (frozen(name, o.freeze)) {
      p.set_requires_grad(false);
      continue;
    }
    const bool depth_part = name.rfind("depth_decoder.", 0) == 0 || name.rfind("pose_", 0) == 0;
    groups[depth_group && depth_part ? 1 : 0].params.push_back(p);
  }
  groups.back().params = {s_det};
  if (o.objective.depth) groups.back().params.push_back(s_depth);
  if (reid) {
    groups.back().params.push_back(s_id);
    groups.back().params.push_back(classifier->weight);
    groups.back().params.push_back(classifier->bias);
  }
  std::unique_ptr<Optimizer> opt = make_optimizer(o, std::move(groups));
  const std::vector<core::Tensor> params = all_params(opt->param_groups());
  const LrSchedule schedule = LrSchedule::parse_lr_step(o.lr_step).with_warmup(o.warmup_steps, 0.1);

  TrainState state;
  state.config = o.config_json;
  if (!o.resume.empty()) {
    state = load_train_checkpoint((fs::path(o.resume) / "checkpoints").string(), "last", *model.module);
    opt->load_state_dict(state.optimizer);
    core::NoGradGuard g;
    if (state.extra.count("s_det")) s_det.copy_(state.extra.at("s_det"));
    if (state.extra.count("s_depth")) s_depth.copy_(state.extra.at("s_depth"));
    if (reid) {  // the weights loaded, so the run was trained with --reid
      const core::Tensor& w = state.extra.at("classifier.weight");
      if (w.sizes() != classifier->weight.sizes())
        throw std::runtime_error(o.resume + ": classifier.weight is " + core::shape_str(w.sizes()) +
                                 ", this dataset needs " + core::shape_str(classifier->weight.sizes()));
      s_id.copy_(state.extra.at("s_id"));
      classifier->weight.copy_(w);
      classifier->bias.copy_(state.extra.at("classifier.bias"));
    }
    gen.set_state(state.rng);
    state.config = o.config_json;
    if (lead)
      std::fprintf(stderr, "depthmot-train: resuming %s at step %lld (epoch %lld, batch %lld)\n",
                   o.resume.c_str(), static_cast<long long>(state.step),
                   static_cast<long long>(state.epoch + 1), static_cast<long long>(state.batch_in_epoch));
  }
  const bool resumed = !o.resume.empty();
  // With an average, the loaded weights are the average and the training state holds the trained ones.
  const std::string live_prefix = "ema_live.";
  std::optional<WeightAverage> average;
  if (o.ema > 0) average.emplace(*model.module, o.ema);
  if (resumed && std::any_of(state.extra.begin(), state.extra.end(),
                             [&](const auto& e) { return e.first.rfind(live_prefix, 0) == 0; })) {
    core::NoGradGuard g;
    for (auto& [name, t] : model.module->state_dict()) {
      const auto it = state.extra.find(live_prefix + name);
      if (it == state.extra.end() || it->second.sizes() != t.sizes())
        throw std::runtime_error(o.resume + ": the training state has no trained weights for " + name);
      t.copy_(it->second);
    }
    if (!average && lead)
      std::fprintf(stderr,
                   "depthmot-train: note: the run kept an average of the weights (--ema); this one "
                   "continues from the trained weights without one\n");
  }
  ObjectiveOptions objective = o.objective;
  objective.depth_loss.gen = &gen;

  // Data parallel: rank 0's state everywhere, then the reducer's hooks and synchronised BatchNorm.
  std::optional<ProcessGroup> bn_group;
  std::optional<GradientReducer> reducer;
  if (dist) {
    std::vector<core::Tensor> shared = {s_det, s_depth, s_id};
    for (auto& [name, t] : model.module->state_dict()) shared.push_back(t);
    if (classifier) shared.push_back(classifier->weight), shared.push_back(classifier->bias);
    broadcast_tensors(pg, shared, 0, "rank 0's initial weights");
    if (o.sync_bn) {
      bn_group = pg.duplicate();
      convert_sync_batchnorm(*model.module, *bn_group);
    }
    reducer.emplace(pg, params, int64_t(o.bucket_mb * (1 << 20)));
  }

  std::optional<CsvLog> csv_log;
  std::optional<EventWriter> event_log;
  const std::string csv_path = (fs::path(o.out) / "log.csv").string();
  const std::vector<std::string> cols = trainer_log_columns();
  if (lead) {
    fs::create_directories(o.out);
    if (!o.config_json.empty())
      core::io::write_file_atomic((fs::path(o.out) / "config.json").string(), o.config_json + "\n");
    // A resumed run drops what a crashed one logged after its checkpoint.
    csv_log.emplace(csv_path, cols, CsvLogOptions{.append = resumed, .keep_until = double(state.step)});
    event_log.emplace((fs::path(o.out) / "tensorboard").string(),
                      EventWriterOptions{.purge_from_step = resumed ? state.step + 1 : -1});
  }
  // The curves: columns of the step log by panel; a resumed run redraws its whole history.
  const std::vector<std::pair<std::string, int>> curve_panels = {
      {"total", 0}, {"hm", 1}, {"wh", 1}, {"reg", 1}, {"photometric", 2}, {"smoothness", 2}, {"lr", 3}};
  std::vector<std::string> curve_names;
  std::vector<size_t> curve_cols;
  for (const auto& [name, panel] : curve_panels) {
    curve_names.push_back(name);
    curve_cols.push_back(size_t(std::find(cols.begin(), cols.end(), name) - cols.begin()));
  }
  std::vector<Series> curves(curve_panels.size());
  if (resumed && lead) curves = read_csv_series(csv_path, "step", curve_names);
  for (size_t k = 0; k < curves.size(); ++k)
    curves[k].name = curve_names[k], curves[k].panel = curve_panels[k].second;
  // Training time excludes validation; a resumed run continues the count of the one it resumes.
  const double minutes_before = state.train_minutes;
  double val_ms = 0;
  auto train_minutes = [&] { return (core::now_ms() - start_ms - val_ms) / 60000.0; };
  auto save = [&](int64_t epoch, int64_t batch, const char* name = "last") {
    state.epoch = epoch;
    state.batch_in_epoch = batch;
    state.train_minutes = minutes_before + train_minutes();
    if (!lead) return;
    state.optimizer = opt->state_dict();
    state.extra = {{"s_det", s_det.detach()}, {"s_depth", s_depth.detach()}};
    if (reid)
      state.extra.insert({{"s_id", s_id.detach()},
                          {"classifier.weight", classifier->weight.detach()},
                          {"classifier.bias", classifier->bias.detach()}});
    state.rng = gen.state();
    if (!average) return save_train_checkpoint(ckpt_dir, name, *model.module, o.arch, state);
    average->swap();  // the weights file gets the average
    for (auto& [key, t] : average->held()) state.extra.emplace(live_prefix + key, t);
    try {
      save_train_checkpoint(ckpt_dir, name, *model.module, o.arch, state);
    } catch (...) {
      average->swap();
      throw;
    }
    average->swap();
  };
  auto plot = [&] {
    if (lead && !curves[0].x.empty())
      plot_curves((fs::path(o.out) / "loss_curves.png").string(), curves, {.title = o.arch + " training"});
  };

  TrainResult result;
  result.checkpoint = weights_path(ckpt_dir, "last");
  if (fs::exists(weights_path(ckpt_dir, "best")))
    result.best = weights_path(ckpt_dir, "best"), result.best_score = state.best_metric;
  const int64_t per_epoch = loader.batches_per_epoch();
  const bool show = lead && !o.quiet;
  core::ProgressBar bar("train", !show ? 0 : (o.epochs - state.epoch) * per_epoch - state.batch_in_epoch,
                        false);
  int64_t done_here = 0;
  bool ended = false;
  Validation val(o.out, resumed ? state.step : -1);
  int slowest_rank = 0;
  double slowest_wait_ms = 0;
  // Fault injection for the tests: DEPTHMOT_FAULT_NAN=RANK:STEP makes that rank's loss NaN at that step.
  int fault_nan_rank = -1;
  long long fault_nan_step = 0;
  if (const char* f = std::getenv("DEPTHMOT_FAULT_NAN"))
    if (std::sscanf(f, "%d:%lld", &fault_nan_rank, &fault_nan_step) != 2)
      bad("expected DEPTHMOT_FAULT_NAN=RANK:STEP, got '" + std::string(f) + "'");
  int64_t validated_step = -1;
  // Scores checkpoints/last, just written at (epoch, batch); a better score keeps it as best and rewrites
  // last so that a resumed run knows the best score.
  int64_t step_epoch = state.epoch;  // the epoch of the last step (log.csv's epoch column)
  auto run_validation = [&](int64_t epoch, int64_t batch) {
    if (!validate || !lead || validated_step == state.step) return;
    const double t0 = core::now_ms();
    const std::vector<std::pair<std::string, double>> v = validate(result.checkpoint);
    val.add(state.step, step_epoch, state.train_minutes, v, *event_log);
    result.last_validation = v;
    validated_step = state.step;
    const bool better = !v.empty() && v[0].second > state.best_metric;
    const double seconds = (core::now_ms() - t0) / 1000;
    val_ms += 1000 * seconds;  // before the saves below, which record the training minutes
    if (better) {
      const double t1 = core::now_ms();
      state.best_metric = result.best_score = v[0].second;
      save(epoch, batch, "best");
      save(epoch, batch);
      result.best = weights_path(ckpt_dir, "best");
      val_ms += core::now_ms() - t1;
    }
    if (show)
      std::fprintf(stderr, "\ndepthmot-train: validation at step %lld: %s (%.0f s)%s\n",
                   static_cast<long long>(state.step), describe_validation(v).c_str(), seconds,
                   better ? ", the best so far" : "");
  };
  for (int64_t epoch = state.epoch; epoch < o.epochs && !ended; ++epoch) {
    loader.start_epoch(epoch, epoch == state.epoch ? state.batch_in_epoch : 0);
    Batch batch;
    for (int64_t b = epoch == state.epoch ? state.batch_in_epoch : 0;; ++b) {
      const double minutes = train_minutes();
      // A stop signal on any rank and rank 0's time budget end the run on every rank at the same step.
      std::array<double, 2> agreed = {stop && stop->load() != 0 ? 1.0 : 0.0,
                                      lead && o.max_minutes > 0 && minutes >= o.max_minutes ? 1.0 : 0.0};
      pg.allreduce_sum(agreed.data(), 2, "the start of step " + std::to_string(state.step + 1));
      TrainEnd why = TrainEnd::kFinished;
      if (agreed[0] > 0)
        why = TrainEnd::kSignal, result.signal = stop && stop->load() != 0 ? stop->load() : 15;
      else if (agreed[1] > 0)
        why = TrainEnd::kTimeBudget;
      else if (o.max_steps > 0 && state.step >= o.max_steps)
        why = TrainEnd::kStepBudget;
      if (why != TrainEnd::kFinished) {
        save(epoch, b);
        result.end = why;
        ended = true;
        break;
      }
      if (!loader.next(&batch)) break;  // every rank has the same number of batches
      // Data parallel: the detection losses are normalised by the counts of the whole global batch.
      LossNormalizers norm;
      if (dist)
        norm = global_normalizers(batch.det, pg,
                                  "the loss denominators of step " + std::to_string(state.step + 1));
      objective.det_norm = dist ? &norm : nullptr;
      const double t0 = core::now_ms();
      model.module->train();
      nn::Linear* cls = classifier ? &*classifier : nullptr;
      const ObjectiveTerms t =
          depthmot ? depthmot_objective(*model.depthmot, s_det, s_depth, batch, objective, s_id, cls)
                   : fairmot_objective(*model.fairmot, s_det, s_id, batch, objective, cls);
      opt->zero_grad();
      // The logged terms are the ranks' average; a non-finite loss on any rank stops every rank.
      std::vector<double> terms = {
          t.total.item(),     value_or_nan(t.hm),          value_or_nan(t.wh),        value_or_nan(t.reg),
          value_or_nan(t.id), value_or_nan(t.photometric), value_or_nan(t.smoothness)};
      if (fault_nan_step > 0 && fault_nan_step == state.step + 1 && fault_nan_rank == pg.rank())
        terms[0] = NAN;
      std::vector<int> bad_ranks;
      if (dist) {
        std::vector<double> shared(terms.size() + 2 * size_t(ranks), 0.0);
        for (size_t k = 0; k < terms.size(); ++k) shared[k] = std::isfinite(terms[k]) ? terms[k] : 0.0;
        shared[terms.size() + size_t(pg.rank())] = std::isfinite(terms[0]) ? 0.0 : 1.0;
        shared[terms.size() + size_t(ranks + pg.rank())] = batch.wait_ms;
        pg.allreduce_sum(shared.data(), int64_t(shared.size()),
                         "the losses of step " + std::to_string(state.step + 1));
        for (int r = 0; r < ranks; ++r)
          if (shared[terms.size() + size_t(r)] > 0) bad_ranks.push_back(r);
        for (size_t k = 0; k < terms.size(); ++k)
          if (std::isfinite(terms[k])) terms[k] = shared[k] / ranks;
        slowest_wait_ms = 0;
        for (int r = 0; r < ranks; ++r) {
          const double w = shared[terms.size() + size_t(ranks + r)];
          if (w >= slowest_wait_ms) slowest_wait_ms = w, slowest_rank = r;
        }
      } else if (!std::isfinite(terms[0])) {
        bad_ranks.push_back(0);
      }
      const double total = terms[0];
      auto non_finite = [&](const std::string& what) {
        const std::string last = fs::exists(result.checkpoint)
                                     ? "the last checkpoint, " + result.checkpoint + ", is intact"
                                     : "no checkpoint was written yet";
        std::string where;
        if (dist) {
          where = " on rank";
          for (size_t k = 0; k < bad_ranks.size(); ++k)
            where += (k ? ", " : " ") + std::to_string(bad_ranks[k]);
          where += " of " + std::to_string(ranks) + " (every rank stops)";
        }
        return std::runtime_error("depthmot-train: non-finite " + what + " at step " +
                                  std::to_string(state.step + 1) + where + " (" + describe_terms(t) + "); " +
                                  last);
      };
      if (!bad_ranks.empty()) throw non_finite("loss");
      if (reducer) reducer->begin();
      t.total.backward();
      if (reducer) reducer->finish();
      const double norm2 = clip_grad_norm(params, o.clip_grad > 0 ? o.clip_grad : INFINITY);
      if (!std::isfinite(norm2)) throw non_finite("gradient norm");
      const double factor = schedule.factor(state.step, epoch);
      opt->set_lr_factor(factor);
      opt->step();
      ++state.step;
      if (average) average->update(state.step);
      ++done_here;
      step_epoch = epoch;
      result.losses.push_back(total);
      const double step_ms = core::now_ms() - t0;
      const double lr = o.lr * factor;
      const std::vector<double> row = {double(state.step),
                                       double(epoch),
                                       total,
                                       terms[1],
                                       terms[2],
                                       terms[3],
                                       terms[4],
                                       terms[5],
                                       terms[6],
                                       t.s_det,
                                       t.s_depth,
                                       lr,
                                       norm2,
                                       1000.0 * o.batch_size * ranks / (step_ms + batch.wait_ms),
                                       batch.wait_ms};
      if (lead) {
        csv_log->row(row);
        std::vector<std::pair<std::string, double>> scalars;
        for (size_t k = 2; k < cols.size(); ++k)
          if (std::isfinite(row[k])) scalars.emplace_back("train/" + cols[k], row[k]);
        event_log->add_scalars(state.step, scalars);
        if (dist) csv_log->flush(), event_log->flush();  // a failing rank ends the job by MPI_Abort
        for (size_t k = 0; k < curves.size(); ++k) {
          curves[k].x.push_back(double(state.step));
          curves[k].y.push_back(row[curve_cols[k]]);
        }
      }
      char suffix[160];
      if (dist)
        std::snprintf(suffix, sizeof suffix, "epoch %lld  loss %.4f  %d ranks, slowest data r%d %.0f ms",
                      static_cast<long long>(epoch + 1), total, ranks, slowest_rank, slowest_wait_ms);
      else
        std::snprintf(suffix, sizeof suffix, "epoch %lld  loss %.4f", static_cast<long long>(epoch + 1),
                      total);
      if (show) bar.update(done_here, suffix);
      const bool validate_now = o.val_every_steps > 0 && state.step % o.val_every_steps == 0;
      if (validate_now || (o.checkpoint_every > 0 && state.step % o.checkpoint_every == 0))
        save(epoch, b + 1);
      if (validate_now) run_validation(epoch, b + 1);
    }
    if (!ended) {
      save(epoch + 1, 0);
      plot();
      if (o.val_every > 0 && (epoch + 1) % o.val_every == 0) run_validation(epoch + 1, 0);
    }
  }
  if (show) bar.finish();
  if (ended) plot();  // a finished run drew them at its last epoch's end
  // The weights a run ends with are always scored (not after a signal: the user wants out).
  if (result.end != TrainEnd::kSignal) run_validation(state.epoch, state.batch_in_epoch);
  if (lead) event_log->flush(), csv_log->flush();
  result.steps = state.step;
  result.epoch = state.epoch;
  result.minutes = train_minutes();
  return result;
}

}  // namespace depthmot::train
