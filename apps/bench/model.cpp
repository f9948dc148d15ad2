// `depthmot-bench model`: a whole network, forward (eval mode, no graph) or forward+backward (training
// mode, gradients of every parameter), median time, GFLOP/s and peak memory of the process.

#include <omp.h>
#include <sys/resource.h>

#include <cstdio>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "apps/bench/bench.h"
#include "apps/bench/train_step.h"
#include "core/core.h"
#include "core/profiler.h"
#include "depth/dla_depth.h"
#include "depth/models.h"
#include "nn/dla.h"
#include "nn/seeded.h"

namespace depthmot::bench {

using core::median;
using core::now_ms;
using core::io::write_file_atomic;
using depth::make_model;
using depth::Model;
namespace {

using namespace core;

// Multiply-adds at 1088x608, batch 1 (docs/benchmarks.md: counted with forward hooks in PyTorch), of the
// architectures --arch offers; conv cost scales with the pixel count. DepthMOT: heads, depth decoder and the
// pose network on one pair.
const std::pair<const char*, double> kReferenceGmac[] = {{"fairmot-dla34", 90.16},
                                                         {"depthmot-dla34", 128.30}};

double reference_gmac(const std::string& arch) {
  for (const auto& [name, gmac] : kReferenceGmac)
    if (arch == name) return gmac;
  throw std::invalid_argument("no reference GMAC of '" + arch + "'");
}

// Every output of one pass (heads, and for DepthMOT the disparities and the pose of (x, x)).
std::vector<Tensor> run(Model& m, const Tensor& x) {
  std::vector<Tensor> outs;
  if (m.fairmot) {
    for (auto& [name, t] : m.fairmot->forward_heads(x)) outs.push_back(t);
  } else {
    depth::DLADepthOutputs o = m.depthmot->forward_all(x);
    for (auto& [name, t] : o.heads) outs.push_back(t);
    for (auto& d : o.disps) outs.push_back(d);
    depth::DLADepthPose p = m.depthmot->forward_pose(x, x, false);
    outs.push_back(p.axisangle);
    outs.push_back(p.translation);
  }
  return outs;
}

}  // namespace

CommandHelp model_help() {
  return {
      "[options]",
      "Times one network on random input with seeded random weights: the forward pass in eval mode without "
      "a graph; with --backward the forward pass in training mode (BatchNorm batch statistics) plus the "
      "backward pass to every parameter, from fixed random cotangents on every output; with --train-step "
      "a whole training step of depthmot-train on a fixed random batch (the objective with every loss, "
      "backward, gradient norm, Adam). Median of R runs after 2 warm-up runs; GFLOP/s = 2 x MACs / time "
      "(x3 for forward+backward; none for a training step); peak memory = the process's maximum resident "
      "set (getrusage). --profile prints the op profiler's table of the timed runs (core/profiler.h; "
      "DEPTHMOT_PROFILE=FILE also writes a Chrome trace)."};
}

void declare_model_options(cli::Parser& p, ModelOptions& o) {
  std::vector<std::string> archs;
  for (const auto& [name, gmac] : kReferenceGmac) archs.push_back(name);
  p.choice("--arch", o.arch, archs, "the network; depthmot-dla34 = heads + depth + pose pair");
  p.size("--input-size", o.width, o.height, "WxH", "network input").range(32, 8192).multiple_of(32);
  p.option("--batch", o.batch, "B", "images per pass").range(1, 64);
  p.flag("--backward", o.backward, "time forward+backward in training mode instead of the forward pass");
  p.flag("--train-step", o.train_step,
         "time a whole training step (objective, backward, Adam) instead of the forward pass");
  p.flag("--profile", o.profile, "print the per-op profile (per step) of the timed runs");
  p.option("--threads", o.threads, "N", "OpenMP threads").range(1, 1024).default_text("all cores");
  p.option("--runs", o.runs, "R", "timed runs after the 2 warm-up runs").range(1, 100000);
  p.option("--json", o.json, "FILE",
           "write {\"arch\", \"input_size\", \"batch\", \"threads\", \"backward\", \"ms\", \"gflops\", "
           "\"peak_rss_mb\"} atomically")
      .writes();
}

int run_model(const ModelOptions& o) {
  const std::string& arch = o.arch;
  const std::string size = std::to_string(o.width) + "x" + std::to_string(o.height);
  const int w = o.width, h = o.height, batch = o.batch, runs = o.runs;
  const bool backward = o.backward;
  if (backward && o.train_step) throw cli::UsageError("--backward and --train-step exclude each other");
  const int threads = o.threads > 0 ? o.threads : omp_get_num_procs();
  const double gmac_1088x608 = reference_gmac(arch);
  omp_set_num_threads(threads);
  Model m = make_model(arch);
  nn::fill_seeded(*m.module, 1);
  m.module->train(backward || o.train_step);
  Generator gen(7);
  const Tensor x = rand({batch, 3, h, w}, DType::Float32, &gen);
  std::vector<Tensor> cotangents;
  if (backward) {
    NoGradGuard no_grad;
    for (const Tensor& out : run(m, x)) cotangents.push_back(randn(out.sizes(), DType::Float32, &gen));
  }
  const std::function<void()> train_step =
      o.train_step ? make_train_step(m, batch, w, h, 11) : std::function<void()>();
  std::vector<double> ms;
  for (int r = 0; r < runs + 2; ++r) {
    m.module->zero_grad();
    if (r == 2 && o.profile) profiler::start();
    const double t0 = now_ms();
    if (train_step) {
      train_step();
    } else if (backward) {
      const std::vector<Tensor> outs = run(m, x);
      Tensor loss;
      for (size_t i = 0; i < outs.size(); ++i) {
        const Tensor term = sum(mul(outs[i], cotangents[i]));
        loss = loss.defined() ? add(loss, term) : term;
      }
      loss.backward();
    } else {
      NoGradGuard no_grad;
      run(m, x);
    }
    const double t1 = now_ms();
    if (r >= 2) ms.push_back(t1 - t0);
    std::fprintf(stderr, "run %d/%d: %.1f ms%s\n", r + 1, runs + 2, t1 - t0, r < 2 ? " (warm-up)" : "");
  }
  if (o.profile) profiler::stop();
  const double med = median(ms);
  const double macs = gmac_1088x608 * 1e9 * batch * (double(w) * h) / (1088.0 * 608.0);
  const double gflops = o.train_step ? 0.0 : (backward ? 3.0 : 1.0) * 2.0 * macs / (med * 1e6);
  const char* pass = o.train_step ? "training step" : backward ? "forward+backward" : "forward";
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double peak_mb = double(usage.ru_maxrss) / 1024.0;
  std::printf("depthmot %s %s batch %d, %d thread(s), %s: %.1f ms (median of %d)", arch.c_str(), size.c_str(),
              batch, threads, pass, med, runs);
  if (gflops > 0) std::printf(", %.1f GFLOP/s", gflops);
  std::printf(", peak RSS %.0f MB\n", peak_mb);
  if (o.profile) std::printf("\n%s", profiler::format_table(profiler::report(), runs).c_str());
  if (!o.json.empty()) {
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "{\"framework\": \"depthmot\", \"arch\": \"%s\", \"input_size\": \"%s\", \"batch\": %d, "
                  "\"threads\": %d, \"backward\": %s, \"train_step\": %s, \"ms\": %.3f, \"gflops\": %.2f, "
                  "\"peak_rss_mb\": %.1f}\n",
                  arch.c_str(), size.c_str(), batch, threads, backward ? "true" : "false",
                  o.train_step ? "true" : "false", med, gflops, peak_mb);
    write_file_atomic(o.json, buf);
  }
  return cli::kExitOk;
}

}  // namespace depthmot::bench
