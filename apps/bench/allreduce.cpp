// `depthmot-bench allreduce`: latency and bandwidth of the gradient sum (train/distributed.h) over message
// sizes, run under `mpirun -np K`. Every size: 3 warm-ups, then R timed sums, each started together (a
// barrier) and timed as the slowest rank saw it; the median is reported with the algorithm bandwidth
// (bytes / time) and the bus bandwidth (NCCL's convention, 2 (K - 1) / K times that: what each rank's link
// carries in a ring).

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "apps/bench/train_step.h"
#include "core/core.h"
#include "depth/models.h"
#include "train/distributed.h"

namespace depthmot::bench {

CommandHelp allreduce_help() {
  return {"[options]   (under mpirun -np K, K >= 2)",
          "Times the float32 sum over the ranks that averages the gradient buckets of data-parallel "
          "training (MPI_Iallreduce, as depthmot-train starts it), over message sizes: the median of R runs "
          "after 3 warm-ups, each timed on the slowest rank, with the algorithm bandwidth (bytes / time) and "
          "the bus bandwidth (2 (K - 1) / K x that, NCCL's convention). Run it under mpirun or srun."};
}

void declare_allreduce_options(cli::Parser& p, AllreduceOptions& o) {
  p.option("--sizes", o.sizes, "LIST", "message sizes in bytes (multiples of 4)");
  p.option("--runs", o.runs, "R", "timed runs per size").range(3, 100000);
  p.option("--json", o.json, "FILE",
           "also write {\"ranks\", \"runs\", \"sizes\": [{\"bytes\", \"median_us\", \"algbw_gbps\", "
           "\"busbw_gbps\"}, ...]} atomically to FILE (rank 0)")
      .writes();
  p.choice("--model", o.model, depth::arch_names(),
           "also profile training steps of this network under the gradient reducer: per bucket its size and "
           "when its gradients are ready in backward, then backward's end and the wait for the sums")
      .no_default();
  p.size("--input-size", o.width, o.height, "WxH", "the profiled network's input")
      .range(32, 8192)
      .multiple_of(32);
  p.option("--batch", o.batch, "B", "the profiled step's batch per rank").range(1, 256);
  p.option("--steps", o.steps, "N", "profiled steps after one warm-up (the medians are reported)")
      .range(1, 1000);
}

namespace {

// Training steps of o.model with a GradientReducer on g: the per-bucket profile (rank 0 prints).
void profile_model(const AllreduceOptions& o, train::ProcessGroup& g) {
  core::manual_seed(0);
  depth::Model model = depth::make_model(o.model, 1);
  model.module->train();
  std::shared_ptr<train::GradientReducer> reducer;
  const std::function<void()> step = make_train_step(model, o.batch, o.width, o.height, 1, &g, &reducer);
  step();
  std::vector<std::vector<double>> ready(size_t(reducer->num_buckets()));
  std::vector<double> backward_end, wait, total;
  for (int s = 0; s < o.steps; ++s) {
    g.barrier("the start of a profiled step");
    const double t0 = core::now_ms();
    step();
    total.push_back(core::now_ms() - t0);
    for (size_t b = 0; b < ready.size(); ++b) ready[b].push_back(reducer->ready_ms()[b]);
    backward_end.push_back(reducer->finish_called_ms());
    wait.push_back(reducer->wait_ms());
  }
  if (g.rank() != 0) return;
  std::printf(
      "\n%s at %dx%d, batch %d per rank, %d ranks: %lld buckets (median of %d steps; ms after backward's "
      "start)\n%8s %10s %12s\n",
      o.model.c_str(), o.width, o.height, o.batch, g.size(), static_cast<long long>(reducer->num_buckets()),
      o.steps, "bucket", "MB", "ready ms");
  double mb = 0;
  std::vector<std::string> names;
  for (const auto& [name, p] : model.module->named_parameters()) names.push_back(name);
  names.push_back("s_det");  // make_train_step's parameter order: the model's, then the loss scalars
  if (model.depthmot) names.push_back("s_depth");
  for (size_t b = 0; b < ready.size(); ++b) {
    const std::vector<int64_t>& in = reducer->bucket(int64_t(b));
    std::printf("         bucket %zu: %s .. %s\n", b, names.at(size_t(in.front())).c_str(),
                names.at(size_t(in.back())).c_str());
  }
  for (size_t b = 0; b < ready.size(); ++b) {
    mb += double(reducer->bucket_bytes(int64_t(b))) / 1e6;
    std::printf("%8zu %10.2f %12.1f\n", b, double(reducer->bucket_bytes(int64_t(b))) / 1e6,
                core::median(ready[b]));
  }
  std::printf(
      "gradients %.1f MB; backward ends at %.1f ms; then %.1f ms waiting for the sums; step %.1f ms\n", mb,
      core::median(backward_end), core::median(wait), core::median(total));
}

}  // namespace

int run_allreduce(const AllreduceOptions& o) {
  for (int64_t s : o.sizes)
    if (s < 4 || s % 4 != 0 || s > (int64_t(1) << 33))
      throw cli::UsageError("--sizes: expected multiples of 4 bytes in [4, 8 GiB], got " + std::to_string(s));
  train::DistributedRuntime runtime(nullptr, nullptr);
  train::ProcessGroup& g = runtime.world();
  if (g.size() < 2)
    throw cli::UsageError(std::string("expected at least 2 ranks (mpirun -np 2 depthmot-bench allreduce)") +
                          (train::mpi_available() ? "" : "; this binary was built without MPI") +
                          ", got a world of one");
  const bool lead = g.rank() == 0;
  if (lead)
    std::printf("allreduce (float32 sum), %d ranks, median of %d runs\n%12s %12s %12s %12s\n", g.size(),
                o.runs, "bytes", "median us", "algbw GB/s", "busbw GB/s");
  std::ostringstream json;
  json << "{\"ranks\": " << g.size() << ", \"runs\": " << o.runs << ", \"sizes\": [";
  for (size_t si = 0; si < o.sizes.size(); ++si) {
    const int64_t n = o.sizes[si] / 4;
    core::Tensor buf = core::ones({n}, core::DType::Float32);
    std::vector<double> us;
    for (int run = 0; run < o.runs + 3; ++run) {
      g.barrier("the start of a timed sum");
      const double t0 = core::now_ms();
      g.wait(g.start_allreduce_sum(buf.raw_data(), n, core::DType::Float32), "a timed sum");
      // Each rank's time; the slowest one counts.
      std::vector<double> mine(size_t(g.size()), 0.0);
      mine[size_t(g.rank())] = (core::now_ms() - t0) * 1000;
      g.allreduce_sum(mine.data(), int64_t(mine.size()), "the timings");
      if (run >= 3) us.push_back(*std::max_element(mine.begin(), mine.end()));
    }
    const double med = core::median(us);
    const double algbw = double(o.sizes[si]) / (med * 1e-6) / 1e9;
    const double busbw = algbw * 2.0 * (g.size() - 1) / g.size();
    if (lead)
      std::printf("%12lld %12.1f %12.2f %12.2f\n", static_cast<long long>(o.sizes[si]), med, algbw, busbw);
    json << (si ? ", " : "") << "{\"bytes\": " << o.sizes[si] << ", \"median_us\": " << med
         << ", \"algbw_gbps\": " << algbw << ", \"busbw_gbps\": " << busbw << "}";
  }
  json << "]}\n";
  if (lead && !o.json.empty()) core::io::write_file_atomic(o.json, json.str());
  if (!o.model.empty()) profile_model(o, g);
  return cli::kExitOk;
}

}  // namespace depthmot::bench
