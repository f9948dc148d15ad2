// `depthmot-bench model`: a whole network, forward (eval mode, no graph) or forward+backward (training
// mode, gradients of every parameter), median time, GFLOP/s and peak memory of the process.

#include <omp.h>
#include <sys/resource.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "depth/models.h"
#include "core/core.h"
#include "depth/dla_depth.h"
#include "nn/dla.h"
#include "nn/seeded.h"

namespace depthmot::bench {

using core::io::write_file_atomic;
using core::median;
using core::now_ms;
using depth::Model;
using depth::make_model;
namespace {

using namespace core;

// Multiply-adds at 1088x608, batch 1 (docs/benchmarks.md: counted with forward hooks in PyTorch); conv
// cost scales with the pixel count. DepthMOT: heads, depth decoder and the pose network on one pair.
double reference_gmac(const std::string& arch) {
  return arch == "fairmot-dla34" ? 90.16 : 128.30;
}

void model_usage(FILE* out) {
  std::fprintf(
      out,
      "usage: depthmot-bench model [--arch A] [--input-size WxH] [--batch B] [--backward]\n"
      "                            [--threads N] [--runs R] [--json FILE]\n\n"
      "Times one network on random input with seeded random weights: the forward pass in eval mode\n"
      "without a graph, or with --backward the forward pass in training mode (BatchNorm batch\n"
      "statistics) plus the backward pass to every parameter, from fixed random cotangents on every\n"
      "output. Median of R runs (default 7) after 2 warm-up runs; GFLOP/s = 2 x MACs / time (x3 for\n"
      "forward+backward); peak memory = the process's maximum resident set (getrusage).\n"
      "  --arch A          fairmot-dla34 (default) or depthmot-dla34 (heads + depth + pose pair)\n"
      "  --input-size WxH  default 1088x608\n"
      "  --batch B         default 1\n"
      "  --threads N       OpenMP threads (default: all cores)\n"
      "  --json FILE       write {\"arch\", \"input_size\", \"batch\", \"threads\", \"backward\", \"ms\",\n"
      "                    \"gflops\", \"peak_rss_mb\"} atomically\n");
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

int bench_model(int argc, char** argv) {
  std::string arch = "fairmot-dla34", size = "1088x608", json;
  int batch = 1, threads = omp_get_num_procs(), runs = 7;
  bool backward = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--help" || a == "-h") {
      model_usage(stdout);
      return 0;
    } else if (a == "--arch" && has_value) {
      arch = argv[++i];
    } else if (a == "--input-size" && has_value) {
      size = argv[++i];
    } else if (a == "--batch" && has_value) {
      batch = std::atoi(argv[++i]);
    } else if (a == "--threads" && has_value) {
      threads = std::atoi(argv[++i]);
    } else if (a == "--runs" && has_value) {
      runs = std::atoi(argv[++i]);
    } else if (a == "--json" && has_value) {
      json = argv[++i];
    } else if (a == "--backward") {
      backward = true;
    } else {
      std::fprintf(stderr, "depthmot-bench model: unexpected argument '%s'\n\n", a.c_str());
      model_usage(stderr);
      return 2;
    }
  }
  int w = 0, h = 0;
  if (std::sscanf(size.c_str(), "%dx%d", &w, &h) != 2 || w <= 0 || h <= 0 || w % 32 || h % 32 || batch < 1 ||
      runs < 1 || threads < 1) {
    std::fprintf(stderr,
                 "depthmot-bench model: expected --input-size WxH (multiples of 32), --batch, --runs and "
                 "--threads >= 1\n");
    return 2;
  }
  omp_set_num_threads(threads);
  Model m = make_model(arch);
  nn::fill_seeded(*m.module, 1);
  m.module->train(backward);
  Generator gen(7);
  const Tensor x = rand({batch, 3, h, w}, DType::Float32, &gen);
  std::vector<Tensor> cotangents;
  if (backward) {
    NoGradGuard no_grad;
    for (const Tensor& o : run(m, x)) cotangents.push_back(randn(o.sizes(), DType::Float32, &gen));
  }
  std::vector<double> ms;
  for (int r = 0; r < runs + 2; ++r) {
    m.module->zero_grad();
    const double t0 = now_ms();
    if (backward) {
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
  const double med = median(ms);
  const double macs = reference_gmac(arch) * 1e9 * batch * (double(w) * h) / (1088.0 * 608.0);
  const double gflops = (backward ? 3.0 : 1.0) * 2.0 * macs / (med * 1e6);
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double peak_mb = double(usage.ru_maxrss) / 1024.0;
  std::printf(
      "depthmot %s %s batch %d, %d thread(s), %s: %.1f ms (median of %d), %.1f GFLOP/s, peak RSS %.0f MB\n",
      arch.c_str(), size.c_str(), batch, threads, backward ? "forward+backward" : "forward", med, runs,
      gflops, peak_mb);
  if (!json.empty()) {
    char buf[512];
    std::snprintf(
        buf, sizeof buf,
        "{\"framework\": \"depthmot\", \"arch\": \"%s\", \"input_size\": \"%s\", \"batch\": %d, "
        "\"threads\": %d, \"backward\": %s, \"ms\": %.3f, \"gflops\": %.2f, \"peak_rss_mb\": %.1f}\n",
        arch.c_str(), size.c_str(), batch, threads, backward ? "true" : "false", med, gflops, peak_mb);
    write_file_atomic(json, buf);
  }
  return 0;
}

}  // namespace depthmot::bench
