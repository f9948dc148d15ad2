// `depthmot-bench ops`: times the elementwise, activation and reduction kernels on a 1x64x152x272 float32
// tensor (a DLA-34 stride-4 feature map, 2.6 M elements), forward and forward+backward, and reports ms
// (median of R >= 7 runs after 3 warm-ups) and GB/s.
//
// GB/s counts the bytes an eager framework must move at least: every input read once and every output
// written once (forward: inputs + output; backward: the incoming gradient, the saved tensors it reads and
// one gradient per input). tools/bench_ops_torch.py runs the same list under PyTorch.

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "core/core.h"

namespace depthmot::bench {

using core::median;
using core::now_ms;
using core::io::write_file_atomic;
namespace {

using namespace core;

struct Case {
  std::string name;
  double fwd_bytes;               // in units of N * 4 bytes
  double fwdbwd_bytes;            // same, forward plus backward
  std::function<void()> forward;  // grad mode off
  std::function<void()> fwd_bwd;  // builds the graph and backpropagates a fixed cotangent
};

struct Timing {
  double fwd_ms, fwdbwd_ms;
};

double median_ms(const std::function<void()>& fn, int repeats) {
  for (int i = 0; i < 3; ++i) fn();
  std::vector<double> ms;
  for (int i = 0; i < repeats; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    fn();
    auto t1 = std::chrono::steady_clock::now();
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

}  // namespace

CommandHelp ops_help() {
  return {
      "[options]",
      "Times the elementwise, activation and reduction kernels on a 1x64x152x272 float32 tensor (a DLA-34 "
      "stride-4 feature map, 2.6 M elements), forward and forward+backward, and reports ms (the median of R "
      "runs after 3 warm-up runs) and GB/s. GB/s counts the bytes an eager framework must move at least: "
      "every input read once and every output written once (forward: inputs + output; backward: the "
      "incoming gradient, the saved tensors it reads and one gradient per input)."};
}

void declare_ops_options(cli::Parser& p, OpsOptions& o) {
  p.option("--threads", o.threads, "N", "OpenMP threads")
      .range(1, 1024)
      .default_text("OMP_NUM_THREADS, else all cores");
  p.option("--json", o.json, "FILE",
           "also write {\"shape\", \"threads\", \"repeats\", \"ops\": [{\"op\", \"fwd_ms\", \"fwd_gbps\", "
           "\"fwdbwd_ms\", \"fwdbwd_gbps\"}, ...]} atomically to FILE")
      .writes();
  p.option("--repeats", o.repeats, "R",
           "timed runs per measurement, at least " + std::to_string(kOpsMinRepeats))
      .range(kOpsMinRepeats, 100000);
}

int run_ops(const OpsOptions& o) {
  const int threads = o.threads > 0 ? o.threads : omp_get_max_threads();
  const int repeats = o.repeats;
  omp_set_num_threads(threads);

  const Shape shape{1, 64, 152, 272};
  Generator gen(42);
  Tensor x = randn(shape, DType::Float32, &gen);
  Tensor y = randn(shape, DType::Float32, &gen);
  Tensor bias = randn({1, 64, 1, 1}, DType::Float32, &gen);
  Tensor cot = randn(shape, DType::Float32, &gen);  // cotangent for the backward passes
  Tensor cot_c = randn({64}, DType::Float32, &gen);
  Tensor cot_s = scalar_tensor(1.0, DType::Float32);
  const double n = double(x.numel());

  Tensor xl = x.clone().set_requires_grad();
  Tensor yl = y.clone().set_requires_grad();
  Tensor bl = bias.clone().set_requires_grad();
  auto reset = [&] {
    xl.reset_grad();
    yl.reset_grad();
    bl.reset_grad();
  };
  auto unary = [&](const char* name, Tensor (*op)(const Tensor&)) {
    return Case{name, 2, 2 + 3, [&, op] { op(x); },
                [&, op] {
                  reset();
                  op(xl).backward(cot);
                }};
  };

  std::vector<Case> cases;
  cases.push_back(unary("exp", [](const Tensor& t) { return core::exp(t); }));
  cases.push_back(unary("sigmoid", [](const Tensor& t) { return core::sigmoid(t); }));
  cases.push_back(unary("tanh", [](const Tensor& t) { return core::tanh(t); }));
  cases.push_back(unary("relu", [](const Tensor& t) { return core::relu(t); }));
  cases.push_back({"add", 3, 3 + 3, [&] { add(x, y); },
                   [&] {
                     reset();
                     add(xl, yl).backward(cot);
                   }});
  cases.push_back({"add [1,C,1,1]", 2, 2 + 3, [&] { add(x, bias); },
                   [&] {
                     reset();
                     add(xl, bl).backward(cot);
                   }});
  cases.push_back({"mul", 3, 3 + 5, [&] { mul(x, y); },
                   [&] {
                     reset();
                     mul(xl, yl).backward(cot);
                   }});
  cases.push_back({"sum", 1, 1 + 1, [&] { sum(x); },
                   [&] {
                     reset();
                     sum(xl).backward(cot_s);
                   }});
  cases.push_back({"sum {0,2,3}", 1, 1 + 1,
                   [&] {
                     sum(x, {0, 2, 3});
                   },
                   [&] {
                     reset();
                     sum(xl, {0, 2, 3}).backward(cot_c);
                   }});
  cases.push_back({"softmax dim 1", 2, 2 + 3, [&] { softmax(x, 1); },
                   [&] {
                     reset();
                     softmax(xl, 1).backward(cot);
                   }});

  std::printf("depthmot ops, float32 [1, 64, 152, 272] (%.2f M elements), %d thread(s), median of %d\n",
              n / 1e6, threads, repeats);
  std::printf("%-16s %10s %9s %12s %9s\n", "op", "fwd ms", "fwd GB/s", "fwd+bwd ms", "GB/s");
  std::vector<Timing> timings;
  for (const Case& c : cases) {
    Timing t;
    {
      NoGradGuard guard;
      t.fwd_ms = median_ms(c.forward, repeats);
    }
    t.fwdbwd_ms = median_ms(c.fwd_bwd, repeats);
    timings.push_back(t);
    std::printf("%-16s %10.3f %9.1f %12.3f %9.1f\n", c.name.c_str(), t.fwd_ms,
                c.fwd_bytes * 4 * n / (t.fwd_ms * 1e6), t.fwdbwd_ms,
                c.fwdbwd_bytes * 4 * n / (t.fwdbwd_ms * 1e6));
  }
  if (!o.json.empty()) {
    std::ostringstream f;
    f << "{\"framework\": \"depthmot\", \"shape\": [1, 64, 152, 272], \"threads\": " << threads
      << ", \"repeats\": " << repeats << ", \"ops\": [\n";
    for (size_t i = 0; i < cases.size(); ++i) {
      const Case& c = cases[i];
      const Timing& t = timings[i];
      f << "  {\"op\": \"" << c.name << "\", \"fwd_ms\": " << t.fwd_ms
        << ", \"fwd_gbps\": " << c.fwd_bytes * 4 * n / (t.fwd_ms * 1e6) << ", \"fwdbwd_ms\": " << t.fwdbwd_ms
        << ", \"fwdbwd_gbps\": " << c.fwdbwd_bytes * 4 * n / (t.fwdbwd_ms * 1e6) << "}"
        << (i + 1 < cases.size() ? ",\n" : "\n");
    }
    f << "]}\n";
    write_file_atomic(o.json, f.str());
  }
  return cli::kExitOk;
}

}  // namespace depthmot::bench
