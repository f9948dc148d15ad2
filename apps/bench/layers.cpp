// depthmot-bench: times our kernels on the layer shapes of DepthMOT (FairMOT's DLA-34 at 1x3x608x1088 and the
// ResNet-18 pose net at 1x6x192x640).
//
// `layers` times each layer's forward (under NoGradGuard) and forward+backward (weight and bias gradients,
// plus the input gradient except for the rows marked *) as the median of R >= 7 runs after 3 warm-up runs.
// GFLOP/s = 2 x MACs / median time; forward+backward counts 3x the forward FLOPs (2x for the * rows, which
// have no input gradient). tools/bench_torch.py runs the same rows under PyTorch and writes the same JSON.

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "core/core.h"

namespace depthmot::bench {

using core::median;
using core::now_ms;
using core::io::json_escape;
using core::io::write_file_atomic;

namespace {

using namespace core;

constexpr int kWarmup = 3;

enum class Kind { Conv, ConvTranspose, Dcn };

// One benchmark row: a layer applied to a 1 x cin x h x w float32 input.
struct Layer {
  const char* name;
  Kind kind;
  int64_t cin, cout, k, stride, pad, groups;
  bool bias;
  bool input_grad;  // false for the * rows (the first conv of a network sees the image)
  int64_t h, w;
};

// clang-format off
const Layer kLayers[] = {
    {"base 3->16 7x7 s1",       Kind::Conv,          3,    16,  7, 1, 3, 1,  false, false, 608, 1088},
    {"level0 16->16 3x3",       Kind::Conv,          16,   16,  3, 1, 1, 1,  false, true,  608, 1088},
    {"level1 16->32 3x3 s2",    Kind::Conv,          16,   32,  3, 2, 1, 1,  false, true,  608, 1088},
    {"32->32 3x3",              Kind::Conv,          32,   32,  3, 1, 1, 1,  false, true,  304, 544},
    {"level2 32->64 3x3 s2",    Kind::Conv,          32,   64,  3, 2, 1, 1,  false, true,  304, 544},
    {"64->64 3x3",              Kind::Conv,          64,   64,  3, 1, 1, 1,  false, true,  152, 272},
    {"128->128 3x3",            Kind::Conv,          128,  128, 3, 1, 1, 1,  false, true,  76,  136},
    {"256->256 3x3",            Kind::Conv,          256,  256, 3, 1, 1, 1,  false, true,  38,  68},
    {"512->512 3x3",            Kind::Conv,          512,  512, 3, 1, 1, 1,  false, true,  19,  34},
    {"head 64->256 3x3 +b",     Kind::Conv,          64,   256, 3, 1, 1, 1,  true,  true,  152, 272},
    {"1x1 128->64 (root)",      Kind::Conv,          128,  64,  1, 1, 0, 1,  false, true,  152, 272},
    {"1x1 256->128 (id hd)",    Kind::Conv,          256,  128, 1, 1, 0, 1,  true,  true,  152, 272},
    {"1x1 1280->512 (root5)",   Kind::Conv,          1280, 512, 1, 1, 0, 1,  false, true,  19,  34},
    {"convT 64 k4 s2 g64",      Kind::ConvTranspose, 64,   64,  4, 2, 1, 64, false, true,  76,  136},
    {"convT 64 k8 s4 g64",      Kind::ConvTranspose, 64,   64,  8, 4, 2, 64, false, true,  38,  68},
    {"R18 conv1 6->64 7x7 s2",  Kind::Conv,         6,    64,  7, 2, 3, 1,  false, false, 192, 640},
    {"R18 64->64 3x3",          Kind::Conv,          64,   64,  3, 1, 1, 1,  false, true,  48,  160},
    {"dcn 64->64 3x3",          Kind::Dcn,           64,   64,  3, 1, 1, 1,  true,  true,  152, 272},
};
// clang-format on

int64_t out_size(const Layer& l, int64_t in) {
  if (l.kind == Kind::ConvTranspose) return (in - 1) * l.stride - 2 * l.pad + l.k;
  return (in + 2 * l.pad - l.k) / l.stride + 1;
}

// Multiply-accumulates of the layer's main conv: per output element Cin/groups x k x k for a conv (and the
// DCN's deformable conv, whose 64->27 offset/mask conv is not counted), per input element Cout/groups x k x k
// for a transposed conv.
double layer_macs(const Layer& l) {
  if (l.kind == Kind::ConvTranspose)
    return double(l.cin) * double(l.h * l.w) * double(l.cout / l.groups) * double(l.k * l.k);
  return double(l.cout) * double(out_size(l, l.h) * out_size(l, l.w)) * double(l.cin / l.groups) *
         double(l.k * l.k);
}

struct Result {
  const Layer* layer = nullptr;
  double fwd_ms = NAN, fwdbwd_ms = NAN;
  std::string error;
};

// Kaiming-uniform-like weights (what PyTorch's init gives), so activations stay O(1).
Tensor weight_like(const Shape& sizes, int64_t fan_in, Generator& gen) {
  Tensor w = rand(sizes, DType::Float32, &gen);
  NoGradGuard no_grad;
  double bound = 1.0 / std::sqrt(double(fan_in));
  w.mul_(2.0 * bound).add_(scalar_tensor(-bound, DType::Float32));
  return w;
}

Result run_layer(const Layer& l, int runs) {
  Result r;
  r.layer = &l;
  Generator gen(1234);
  Tensor x = randn({1, l.cin, l.h, l.w}, DType::Float32, &gen);
  std::vector<Tensor> params;  // every tensor whose gradient the backward computes
  std::function<Tensor(const Tensor&)> f;

  if (l.kind == Kind::Conv) {
    Tensor w = weight_like({l.cout, l.cin / l.groups, l.k, l.k}, l.cin / l.groups * l.k * l.k, gen);
    Tensor b = l.bias ? weight_like({l.cout}, l.cin / l.groups * l.k * l.k, gen) : Tensor();
    Conv2dOptions o{.stride = {l.stride, l.stride}, .padding = {l.pad, l.pad}, .groups = l.groups};
    params = {w, b};
    f = [w, b, o](const Tensor& in) { return conv2d(in, w, b, o); };
  } else if (l.kind == Kind::ConvTranspose) {
    Tensor w = weight_like({l.cin, l.cout / l.groups, l.k, l.k}, l.cout / l.groups * l.k * l.k, gen);
    Tensor b = l.bias ? weight_like({l.cout}, l.cout / l.groups * l.k * l.k, gen) : Tensor();
    ConvTranspose2dOptions o{.stride = {l.stride, l.stride}, .padding = {l.pad, l.pad}, .groups = l.groups};
    params = {w, b};
    f = [w, b, o](const Tensor& in) { return conv_transpose2d(in, w, b, o); };
  } else {
    // FairMOT's DCN: a 3x3 conv to 27 channels (dy/dx offsets of 9 taps, then 9 mask logits) feeds the
    // modulated deformable conv.
    const int64_t taps = l.k * l.k;
    Tensor w_om = weight_like({3 * taps, l.cin, l.k, l.k}, l.cin * taps, gen);
    Tensor b_om = weight_like({3 * taps}, l.cin * taps, gen);
    Tensor w = weight_like({l.cout, l.cin, l.k, l.k}, l.cin * taps, gen);
    Tensor b = weight_like({l.cout}, l.cin * taps, gen);
    Conv2dOptions o{.stride = {l.stride, l.stride}, .padding = {l.pad, l.pad}};
    params = {w_om, b_om, w, b};
    f = [w_om, b_om, w, b, o](const Tensor& in) {
      Tensor om = conv2d(in, w_om, b_om, o);
      std::vector<Tensor> parts = chunk(om, 3, 1);
      Tensor offset = cat({parts[0], parts[1]}, 1);
      Tensor mask = sigmoid(parts[2]);
      return deform_conv2d(in, offset, mask, w, b, o);
    };
  }
  std::erase_if(params, [](const Tensor& t) { return !t.defined(); });

  std::vector<double> ms;
  Tensor g;
  {
    NoGradGuard no_grad;
    for (int i = 0; i < kWarmup + runs; ++i) {
      double t0 = now_ms();
      Tensor y = f(x);
      double t1 = now_ms();
      if (i >= kWarmup) ms.push_back(t1 - t0);
      if (!g.defined()) g = randn(y.sizes(), DType::Float32, &gen);  // the backward seed
    }
  }
  r.fwd_ms = median(ms);

  for (Tensor& p : params) p.set_requires_grad();
  if (l.input_grad) x.set_requires_grad();
  ms.clear();
  for (int i = 0; i < kWarmup + runs; ++i) {
    for (const Tensor& p : params) p.reset_grad();
    x.reset_grad();
    double t0 = now_ms();
    Tensor y = f(x);
    y.backward(g);
    double t1 = now_ms();
    if (i >= kWarmup) ms.push_back(t1 - t0);
  }
  r.fwdbwd_ms = median(ms);
  // Guards against a backward that silently computed nothing.
  for (const Tensor& p : params)
    if (!p.grad().defined()) throw std::runtime_error("a parameter received no gradient");
  if (l.input_grad && !x.grad().defined()) throw std::runtime_error("the input received no gradient");
  return r;
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4f", v);
  return buf;
}

std::string results_json(int threads, int runs, const std::vector<Result>& results) {
  std::string s = "{\"framework\": \"depthmot\", \"threads\": " + std::to_string(threads) +
                  ", \"runs\": " + std::to_string(runs) + ", \"rows\": [";
  for (size_t i = 0; i < results.size(); ++i) {
    const Result& r = results[i];
    s += i ? ",\n  " : "\n  ";
    s += "{\"name\": \"" + json_escape(r.layer->name) +
         "\", \"gmac\": " + json_number(layer_macs(*r.layer) / 1e9) +
         ", \"fwd_ms\": " + json_number(r.fwd_ms) + ", \"fwdbwd_ms\": " + json_number(r.fwdbwd_ms);
    if (!r.error.empty()) s += ", \"error\": \"" + json_escape(r.error) + "\"";
    s += "}";
  }
  s += "\n]}\n";
  return s;
}

constexpr int kWidths[] = {25, 6, 8, 11, 10, 15};

// One Markdown table row: the name left-aligned, the numbers right-aligned.
void print_row(const std::vector<std::string>& cells) {
  std::string line = "|";
  for (size_t c = 0; c < cells.size(); ++c) {
    const size_t width = size_t(kWidths[c]);
    const size_t pad = cells[c].size() < width ? width - cells[c].size() : 0;
    line += ' ';
    if (c) line.append(pad, ' ');
    line += cells[c];
    if (!c) line.append(pad, ' ');
    line += " |";
  }
  std::printf("%s\n", line.c_str());
}

std::string fmt(const char* format, double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

}  // namespace

CommandHelp layers_help() {
  return {"[options]",
          "Times the forward (no graph) and forward+backward of the conv, transposed-conv and DCN layers of "
          "DepthMOT at batch 1 in float32, as the median of R runs after " +
              std::to_string(kWarmup) + " warm-up runs."};
}

void declare_layers_options(cli::Parser& p, LayersOptions& o) {
  p.option("--threads", o.threads, "N", "OpenMP threads")
      .range(1, 1024)
      .default_text("all " + std::to_string(omp_get_num_procs()) + " cores");
  p.option("--json", o.json, "FILE",
           "also write {\"framework\", \"threads\", \"runs\", \"rows\": [{\"name\", \"gmac\", \"fwd_ms\", "
           "\"fwdbwd_ms\"}, ...]} atomically to FILE")
      .writes();
  p.option("--runs", o.runs, "R", "timed runs per measurement, at least " + std::to_string(kLayersMinRuns))
      .range(kLayersMinRuns, 100000);
  p.option("--filter", o.filter, "SUBSTR", "only the rows whose name contains SUBSTR");
  p.flag("--list", o.list, "print the row names and their GMAC, and exit");
}

int run_layers(const LayersOptions& o) {
  std::vector<const Layer*> selected;
  for (const Layer& l : kLayers)
    if (std::string(l.name).find(o.filter) != std::string::npos) selected.push_back(&l);
  if (selected.empty()) throw cli::UsageError("no row matches --filter '" + o.filter + "'");
  if (o.list) {
    for (const Layer* l : selected)
      std::printf("%-26s %8.3f GMAC%s\n", l->name, layer_macs(*l) / 1e9,
                  l->input_grad ? "" : "  (no input gradient)");
    return cli::kExitOk;
  }
  const int threads = o.threads > 0 ? o.threads : omp_get_num_procs();
  omp_set_num_threads(threads);

  std::printf(
      "depthmot-bench layers: %d threads, float32, batch 1, median of %d runs after %d warm-up runs\n",
      threads, o.runs, kWarmup);
  std::printf(
      "GFLOP/s = 2 x MACs / median time; fwd+bwd counts 3x the forward FLOPs (2x for the rows marked *, "
      "which "
      "compute no input gradient).\nThe dcn row counts the MACs of its 64->64 3x3 deformable conv only (not "
      "the 64->27 offset/mask conv nor the bilinear sampling).\n\n");
  print_row({"layer", "GMAC", "fwd ms", "fwd GFLOP/s", "fwd+bwd ms", "fwd+bwd GFLOP/s"});
  std::string rule = "|";
  for (size_t c = 0; c < std::size(kWidths); ++c)
    rule += std::string(kWidths[c] + 1, '-') + (c ? ":|" : "-|");  // numbers right-aligned
  std::printf("%s\n", rule.c_str());
  std::fflush(stdout);

  std::vector<Result> results;
  bool failed = false;
  double start = now_ms();
  for (size_t i = 0; i < selected.size(); ++i) {
    const Layer& l = *selected[i];
    std::fprintf(stderr, "[%zu/%zu] %s ...\n", i + 1, selected.size(), l.name);
    Result r;
    r.layer = &l;
    try {
      r = run_layer(l, o.runs);
    } catch (const std::exception& e) {
      r.error = e.what();
      failed = true;
      std::fprintf(stderr, "[%zu/%zu] %s failed: %s\n", i + 1, selected.size(), l.name, e.what());
    }
    const double flops = 2.0 * layer_macs(l);
    const double bwd_factor = l.input_grad ? 3.0 : 2.0;
    const std::string name = std::string(l.name) + (l.input_grad ? "" : " *");
    if (r.error.empty()) {
      print_row({name, fmt("%.3f", layer_macs(l) / 1e9), fmt("%.2f", r.fwd_ms),
                 fmt("%.1f", flops / (r.fwd_ms * 1e6)), fmt("%.2f", r.fwdbwd_ms),
                 fmt("%.1f", bwd_factor * flops / (r.fwdbwd_ms * 1e6))});
    } else {
      print_row({name, fmt("%.3f", layer_macs(l) / 1e9), "error", "-", "error", "-"});
    }
    std::fflush(stdout);
    results.push_back(std::move(r));
  }
  std::fprintf(stderr, "done in %.1f s\n", (now_ms() - start) / 1e3);

  if (!o.json.empty()) {
    write_file_atomic(o.json, results_json(threads, o.runs, results));
    std::fprintf(stderr, "wrote %s\n", o.json.c_str());
  }
  return failed ? cli::kExitData : cli::kExitOk;
}

}  // namespace depthmot::bench
