#pragma once
// depthmot-bench subcommands (one source file each). Per subcommand <cmd>:
//   <Cmd>Options                 its options; the initial values are the defaults
//   <cmd>_help()                 the usage line and the description its --help shows before the options
//   declare_<cmd>_options(p, o)  declares the options on p, bound to the fields of o, with their ranges
//   run_<cmd>(o)                 runs the measurement and prints it; returns cli::kExitOk, or cli::kExitData
//                                when a measurement failed; throws cli::UsageError for a check across
//                                options (before any work) and other exceptions for a failed run.
// apps/bench_main.cpp turns them into the cli::Command of each subcommand.

#include <string>
#include <vector>

#include "apps/cli/cli.h"
#include "core/io/atomic_file.h"
#include "core/io/json.h"
#include "core/progress.h"

namespace depthmot::bench {

/// What a subcommand's help says before its options (cli::Parser's usage and description).
struct CommandHelp {
  std::string usage, description;
};

/// `depthmot-bench layers`: the conv / deconv / DCN layers of DLA-34 and ResNet-18 (apps/bench/layers.cpp).
inline constexpr int kLayersMinRuns = 7;
struct LayersOptions {
  int threads = 0;  // 0: all cores
  int runs = kLayersMinRuns;
  std::string json, filter;
  bool list = false;
};
CommandHelp layers_help();
void declare_layers_options(cli::Parser& p, LayersOptions& o);
int run_layers(const LayersOptions& o);

/// `depthmot-bench model`: whole networks, forward or forward+backward, with peak memory
/// (apps/bench/model.cpp).
struct ModelOptions {
  std::string arch = "fairmot-dla34";
  int width = 1088, height = 608;
  int batch = 1;
  int threads = 0;  // 0: all cores
  int runs = 7;
  bool backward = false;
  bool train_step = false;
  bool profile = false;
  std::string json;
};
CommandHelp model_help();
void declare_model_options(cli::Parser& p, ModelOptions& o);
int run_model(const ModelOptions& o);

/// `depthmot-bench ops`: elementwise, activation and reduction kernels (apps/bench/ops.cpp).
inline constexpr int kOpsMinRepeats = 7;
struct OpsOptions {
  int threads = 0;  // 0: OpenMP's default
  int repeats = 11;
  std::string json;
};
CommandHelp ops_help();
void declare_ops_options(cli::Parser& p, OpsOptions& o);
int run_ops(const OpsOptions& o);

/// `depthmot-bench tracker`: association time per frame of the trackers (apps/bench/tracker.cpp).
struct TrackerOptions {
  std::vector<int> objects = {10, 100, 500};
  int frames = 300, runs = 3;
  std::string json, write_detections;
};
CommandHelp tracker_help();
void declare_tracker_options(cli::Parser& p, TrackerOptions& o);
int run_tracker(const TrackerOptions& o);

/// `depthmot-bench allreduce`: the gradient sum over the ranks of an mpirun job (apps/bench/allreduce.cpp).
struct AllreduceOptions {
  std::vector<int64_t> sizes = {4, 1024, 16384, 262144, 1048576, 4194304, 26214400, 104857600};
  int runs = 20;
  std::string json;
  // The overlap profile of a training step: buckets, when each is ready in backward, the wait after it.
  std::string model;  // "" = no profile; else an arch (fairmot-dla34, depthmot-dla34)
  int width = 1088, height = 608, batch = 1, steps = 3;
};
CommandHelp allreduce_help();
void declare_allreduce_options(cli::Parser& p, AllreduceOptions& o);
int run_allreduce(const AllreduceOptions& o);

/// `depthmot-bench loader`: batch build time and consumer wait of the training DataLoader
/// (apps/bench/loader.cpp).
struct LoaderOptions {
  std::string data, layout = "visdrone";
  int batch = 4, width = 1088, height = 608, workers = 2, batches = 20, prefetch = 2;
  double consume_ms = 300;
  bool spin = false, augment = false, letterbox = false;
};
CommandHelp loader_help();
void declare_loader_options(cli::Parser& p, LoaderOptions& o);
/// Also a usage error: --layout other than visdrone without --data (the look-alike folder is VisDrone).
int run_loader(const LoaderOptions& o);

}  // namespace depthmot::bench
