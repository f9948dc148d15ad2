// Data parallelism (train/distributed.h): the loss normalisers, the gradient reducer and synchronised
// BatchNorm in one process; with MPI, 20 float64 training steps of DLA-34 on 2 ranks against 1,
// depthmot-train under `mpirun -np 2` against one rank at twice the batch, resumes across world sizes, and
// the faults (a killed rank, a hung rank, a NaN on one rank).
#include <array>
#include <barrier>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <sys/types.h>
#include <unistd.h>

#include "core/autograd/engine.h"
#include "core/core.h"
#include "core/io/safetensors.h"
#include "depth/models.h"
#include "nn/dla.h"
#include "tests/fixtures.h"
#include "tests/gradcheck.h"
#include "tests/train_fixtures.h"
#include "train/datasets.h"
#include "train/distributed.h"
#include "train/loader.h"
#include "train/losses.h"
#include "train/objective.h"
#include "train/optim.h"

using namespace depthmot;
using Catch::Matchers::Contains;
using core::DType;
using core::Tensor;
namespace fs = std::filesystem;

namespace {

Tensor leaf_from(const Tensor& t) {
  Tensor out = t.to(DType::Float64).clone().detach();
  out.set_requires_grad(true);
  return out;
}

// A float64 batch of 4 images: heatmap targets with exact peaks, 5 object slots each, some ids -1.
train::DetBatch random_batch() {
  train::DetBatch b;
  Tensor hm = core::rand({4, 1, 8, 8}, DType::Float64) * 0.9;
  std::vector<double> v = hm.contiguous().to_vector<double>();
  for (int64_t i : {3, 70, 71, 200, 201, 202}) v[size_t(i)] = 1.0;  // image 0: 1 peak, 1: 2, 3: 3, 2: none
  b.hm = core::from_vector(v, {4, 1, 8, 8});
  b.reg_mask =
      core::from_vector<double>({1, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0}, {4, 5});
  std::vector<int64_t> ind, ids;
  for (int64_t i = 0; i < 20; ++i) ind.push_back((i * 37) % 64), ids.push_back(i % 3 == 0 ? -1 : i % 7);
  ids[0] = -1;  // image 0 has no labelled object: its rank's ID term is 0
  b.ind = core::from_vector(ind, {4, 5});
  b.ids = core::from_vector(ids, {4, 5});
  b.wh = core::rand({4, 5, 4}, DType::Float64) * 4.0;
  b.reg = core::rand({4, 5, 2}, DType::Float64);
  return b;
}

train::DetBatch images(const train::DetBatch& b, int64_t start, int64_t n) {
  train::DetBatch s;
  s.hm = b.hm.narrow(0, start, n).contiguous();
  s.reg_mask = b.reg_mask.narrow(0, start, n).contiguous();
  s.ind = b.ind.narrow(0, start, n).contiguous();
  s.ids = b.ids.narrow(0, start, n).contiguous();
  s.wh = b.wh.narrow(0, start, n).contiguous();
  s.reg = b.reg.narrow(0, start, n).contiguous();
  return s;
}

}  // namespace

TEST_CASE("data parallel loss normalisers: the ranks' average is the global batch's loss and gradient",
          "[distributed]") {
  core::manual_seed(5);
  const train::DetBatch batch = random_batch();
  train::DetOutputs out;
  out.hm = leaf_from(core::randn({4, 1, 8, 8}, DType::Float64));
  out.wh = leaf_from(core::rand({4, 4, 8, 8}, DType::Float64) * 4.0);
  out.reg = leaf_from(core::rand({4, 2, 8, 8}, DType::Float64));
  out.id = leaf_from(core::randn({4, 16, 8, 8}, DType::Float64));
  nn::Linear classifier(16, 10);
  classifier.weight = leaf_from(classifier.weight);  // float64 (det_loss reads the members)
  classifier.bias = leaf_from(classifier.bias);
  const std::vector<Tensor> leaves = {out.hm, out.wh, out.reg, out.id, classifier.weight, classifier.bias};

  const train::LossNormalizers whole = train::batch_normalizers(batch);
  CHECK(whole.num_pos == 6);
  CHECK(whole.num_mask == 6);
  CHECK(whole.num_ids == 3);  // slots 5, 16, 17 (0, 6 and 15 are -1)
  const train::DetLossParts full = train::det_loss(out, batch, {}, &classifier);
  full.total.backward();
  std::vector<Tensor> want;
  for (const Tensor& l : leaves) want.push_back(l.grad().clone()), l.reset_grad();

  for (const int ranks : {2, 4}) {
    INFO("ranks " << ranks);
    const int64_t per = 4 / ranks;
    train::LossNormalizers norm{0, 0, 0, double(ranks)};
    for (int r = 0; r < ranks; ++r) {
      const train::LossNormalizers n = train::batch_normalizers(images(batch, r * per, per));
      norm.num_pos += n.num_pos, norm.num_mask += n.num_mask, norm.num_ids += n.num_ids;
    }
    Tensor mean_total, mean_hm;
    for (int r = 0; r < ranks; ++r) {
      train::DetOutputs o{out.hm.narrow(0, r * per, per), out.wh.narrow(0, r * per, per),
                          out.reg.narrow(0, r * per, per), out.id.narrow(0, r * per, per)};
      const train::DetLossParts part =
          train::det_loss(o, images(batch, r * per, per), {}, &classifier, &norm);
      const Tensor t = part.total / double(ranks);  // the reducer's average
      mean_total = mean_total.defined() ? mean_total + t : t;
      const Tensor h = part.hm / double(ranks);
      mean_hm = mean_hm.defined() ? mean_hm + h : h;
    }
    CHECK(mean_total.item() == Approx(full.total.item()).epsilon(1e-12));
    CHECK(mean_hm.item() == Approx(full.hm.item()).epsilon(1e-12));
    mean_total.backward();
    for (size_t k = 0; k < leaves.size(); ++k) {
      testing::require_close(leaves[k].grad(), want[k], 1e-10, 1e-12);
      leaves[k].reset_grad();
    }
  }
  // Without positives anywhere, the focal loss is the (scaled) negative sum, as in one process.
  Tensor flat = core::rand({2, 1, 8, 8}, DType::Float64) * 0.5;
  const Tensor logits = core::randn({2, 1, 8, 8}, DType::Float64);
  const train::LossNormalizers none{0, 0, 0, 2};
  const double halves = train::focal_loss(logits.narrow(0, 0, 1), flat.narrow(0, 0, 1), &none).item() +
                        train::focal_loss(logits.narrow(0, 1, 1), flat.narrow(0, 1, 1), &none).item();
  CHECK(halves / 2 == Approx(train::focal_loss(logits, flat).item()).epsilon(1e-12));
}

TEST_CASE("GradientReducer in a world of one: reverse-order buckets, grads kept, unused parameters keep none",
          "[distributed]") {
  train::ProcessGroup one;
  REQUIRE(one.size() == 1);
  std::vector<Tensor> params;
  for (int64_t n : {300, 10, 200, 50, 7}) params.push_back(testing::rand_leaf({n}, -1, 1, uint64_t(n)));
  train::GradientReducer reducer(one, params, /*bucket_bytes=*/2000);
  REQUIRE(reducer.num_buckets() == 1);  // 4.5 kB: all in the first bucket (at most 1 MiB)
  std::vector<int64_t> order;
  for (int64_t b = 0; b < reducer.num_buckets(); ++b)
    for (int64_t i : reducer.bucket(b)) order.push_back(i);
  CHECK(order == std::vector<int64_t>{4, 3, 2, 1, 0});

  // Parameter 1 takes no part in the loss.
  auto loss = [&] {
    return core::sum(params[0] * params[0]) + core::sum(core::exp(params[2])) + core::sum(params[3] * 3.0) +
           core::sum(params[4] * params[4] * params[4]);
  };
  for (int step = 0; step < 2; ++step) {
    for (const Tensor& p : params) p.reset_grad();
    reducer.begin();
    loss().backward();
    std::vector<Tensor> before;
    for (const Tensor& p : params) before.push_back(p.grad().defined() ? p.grad().clone() : Tensor());
    reducer.finish();
    for (size_t i = 0; i < params.size(); ++i) {
      INFO("parameter " << i);
      if (i == 1) {
        CHECK_FALSE(params[i].grad().defined());
        continue;
      }
      testing::require_close(params[i].grad(), before[i], 0, 0);
    }
  }
  REQUIRE_THROWS_WITH(train::GradientReducer(one, {core::zeros({3}, DType::Float64)}),
                      Contains("expected leaves that require grad"));
}

TEST_CASE(
    "GradientReducer buckets: the first holds at most 1 MiB, then bucket_bytes, and a full one starts at "
    "once",
    "[distributed]") {
  train::ProcessGroup one;
  std::vector<Tensor> params;
  for (int i = 0; i < 6; ++i) params.push_back(testing::rand_leaf({100000}, -1, 1, uint64_t(i)));  // 800 kB
  {
    train::GradientReducer reducer(one, params, 2000000);
    REQUIRE(reducer.num_buckets() == 4);  // {5} (1 MiB cap), {4, 3}, {2, 1} (2 MB cap), {0}
    CHECK(reducer.bucket(0) == std::vector<int64_t>{5});
    CHECK(reducer.bucket(1) == std::vector<int64_t>{4, 3});
    CHECK(reducer.bucket(2) == std::vector<int64_t>{2, 1});
    CHECK(reducer.bucket(3) == std::vector<int64_t>{0});
    reducer.begin();
    core::Tensor l = core::sum(params[0]);
    for (size_t i = 1; i < params.size(); ++i) l = l + core::sum(params[i] * double(i));
    l.backward();
    CHECK(reducer.started_in_backward() == 4);  // every bucket filled during backward
    reducer.finish();
    CHECK(params[5].grad().to_vector<double>()[0] == 5.0);
  }
  // The destructor took its hooks away: a later backward starts nothing.
  for (const Tensor& p : params) p.reset_grad();
  core::sum(params[0]).backward();
  CHECK(params[0].grad().to_vector<double>()[0] == 1.0);
}

namespace {

// Two threads as two "processes": each reduce() call sums the threads' vectors.
class TwoThreadSum {
 public:
  void reduce(int t, double* d, int64_t n) {
    slot_[t].assign(d, d + n);
    bar_.arrive_and_wait();
    for (int64_t i = 0; i < n; ++i) d[i] = slot_[0][size_t(i)] + slot_[1][size_t(i)];
    bar_.arrive_and_wait();
    ++calls_[t];
  }
  int calls(int t) const { return calls_[t]; }

 private:
  std::barrier<> bar_{2};
  std::vector<double> slot_[2];
  int calls_[2] = {0, 0};
};

}  // namespace

TEST_CASE("synchronised BatchNorm over two processes equals BatchNorm over the whole batch",
          "[distributed]") {
  for (const bool fused : {false, true}) {
    INFO((fused ? "with residual + ReLU" : "plain"));
    const Tensor x = testing::rand_leaf({4, 3, 5, 6}, -2, 3, 1);
    const Tensor residual = testing::rand_leaf({4, 3, 5, 6}, -1, 1, 2);
    const Tensor cot = testing::rand_leaf({4, 3, 5, 6}, -1, 1, 3).detach();
    const Tensor w = testing::rand_leaf({3}, 0.5, 1.5, 4), bias = testing::rand_leaf({3}, -1, 1, 5);
    Tensor rm = core::zeros({3}, DType::Float64), rv = core::ones({3}, DType::Float64);
    auto bn = [&](const Tensor& in, const Tensor& res, const Tensor& m, const Tensor& v,
                  const core::StatsAllReduce* sync) {
      return core::batch_norm2d_act(in, w, bias, m, v, true, 0.1, 1e-5, fused ? res : Tensor(), fused, sync);
    };
    core::sum(bn(x, residual, rm, rv, nullptr) * cot).backward();
    const Tensor gx = x.grad().clone(), gw = w.grad().clone(), gb = bias.grad().clone(),
                 gr = fused ? residual.grad().clone() : Tensor();
    w.reset_grad(), bias.reset_grad();

    // Two halves, each its own leaf, in two threads; the parameters are shared (their grads add up).
    TwoThreadSum sum;
    Tensor xs[2], rs[2], rms[2], rvs[2];
    for (int t = 0; t < 2; ++t) {
      xs[t] = x.detach().narrow(0, 2 * t, 2).clone().set_requires_grad();
      rs[t] = residual.detach().narrow(0, 2 * t, 2).clone().set_requires_grad();
      rms[t] = core::zeros({3}, DType::Float64), rvs[t] = core::ones({3}, DType::Float64);
    }
    Tensor outs[2], wgrads[2], bgrads[2];
    auto run = [&](int t) {
      const core::StatsAllReduce reduce = [&sum, t](double* d, int64_t n) { sum.reduce(t, d, n); };
      // Each thread differentiates its own loss with respect to its own tensors and the parameters.
      Tensor wl = w.detach().clone().set_requires_grad(), bl = bias.detach().clone().set_requires_grad();
      const Tensor y = core::batch_norm2d_act(xs[t], wl, bl, rms[t], rvs[t], true, 0.1, 1e-5,
                                              fused ? rs[t] : Tensor(), fused, &reduce);
      outs[t] = y.detach();
      core::sum(y * cot.narrow(0, 2 * t, 2)).backward();
      wgrads[t] = wl.grad(), bgrads[t] = bl.grad();
    };
    std::thread t1(run, 1);
    run(0);
    t1.join();
    CHECK(sum.calls(0) == 2);  // the statistics forward; sum(g) and sum(g xhat) together backward
    const Tensor y_full = bn(x.detach(), residual.detach(), core::zeros({3}, DType::Float64),
                             core::ones({3}, DType::Float64), nullptr);
    for (int t = 0; t < 2; ++t) {
      testing::require_close(outs[t], y_full.narrow(0, 2 * t, 2), 1e-12, 1e-12);
      testing::require_close(xs[t].grad(), gx.narrow(0, 2 * t, 2), 1e-10, 1e-12);
      if (fused) testing::require_close(rs[t].grad(), gr.narrow(0, 2 * t, 2), 1e-10, 1e-12);
      // Running statistics: the global mean and the unbiased variance over all 4 x 30 values.
      testing::require_close(rms[t], rm, 1e-12, 1e-14);
      testing::require_close(rvs[t], rv, 1e-12, 1e-14);
    }
    // Parameter gradients are per-process sums (the reducer averages them, the loss scale makes that a sum).
    testing::require_close(wgrads[0] + wgrads[1], gw, 1e-10, 1e-12);
    testing::require_close(bgrads[0] + bgrads[1], gb, 1e-10, 1e-12);
    x.reset_grad(), residual.reset_grad(), w.reset_grad(), bias.reset_grad();
  }
}

TEST_CASE("convert_sync_batchnorm reaches every BatchNorm2d of a network", "[distributed]") {
  train::ProcessGroup one;
  nn::Sequential net;
  net.push_back(std::make_shared<nn::BatchNorm2d>(3));
  auto inner = std::make_shared<nn::Sequential>();
  inner->push_back(std::make_shared<nn::BatchNorm2d>(4));
  inner->push_back(std::make_shared<nn::BatchNorm2d>(4));
  net.push_back(inner);
  CHECK(train::convert_sync_batchnorm(net, one) == 3);
  // A world of one: the synchronised layer gives what a plain one gives.
  const Tensor x = core::randn({2, 3, 4, 4}, DType::Float32);
  auto& bn = dynamic_cast<nn::BatchNorm2d&>(*net.named_children()[0].second);
  REQUIRE(bn.sync);
  nn::BatchNorm2d plain(3);
  testing::require_close(bn.forward(x), plain.forward(x), 1e-6, 1e-6);
}

TEST_CASE("a launcher's world size comes from the environment", "[distributed]") {
  // The test binary runs without a launcher (a world of one) unless ctest is run under mpirun.
  if (std::getenv("OMPI_COMM_WORLD_SIZE") == nullptr && std::getenv("PMIX_RANK") == nullptr &&
      std::getenv("PMI_RANK") == nullptr)
    CHECK(train::launcher_world_size() == 1);
  ::setenv("OMPI_COMM_WORLD_SIZE", "3", 1);
  CHECK(train::launcher_world_size() == 3);
  ::unsetenv("OMPI_COMM_WORLD_SIZE");
}

#ifdef DEPTHMOT_HAVE_MPI
// ---- depthmot-train under mpirun -np 2 (loopback, one thread per rank) --------------------------------

namespace {

std::vector<std::string> mpirun(int ranks, const std::vector<std::string>& env = {}) {
  std::vector<std::string> l = {
      DEPTHMOT_MPIEXEC, "-np", std::to_string(ranks), "--oversubscribe", "--bind-to",
      "none",           "-x",  "OMP_NUM_THREADS=1"};
  for (const std::string& e : env) l.push_back("-x"), l.push_back(e);
  if (::geteuid() == 0) l.push_back("--allow-run-as-root");
  return l;
}

// 2 sequences of 6 frames (8 triplets: 4 global batches of 2 an epoch).
std::string mpi_dataset(const testing::TempDir& d) {
  return testing::tiny_synth_dataset(d, 2, 6);
}

// FairMOT with an ID head at 128x96: 5 epochs are 20 steps at a global batch of 2.
std::vector<std::string> train_args(const std::string& data, const std::string& out, int batch,
                                    const std::vector<std::string>& more = {}) {
  std::vector<std::string> a = {"--data",
                                data,
                                "--out",
                                out,
                                "--arch",
                                "fairmot-dla34",
                                "--no-depth",
                                "--reid",
                                "--input-size",
                                "128x96",
                                "--batch-size",
                                std::to_string(batch),
                                "--workers",
                                "0",
                                "--epochs",
                                "5",
                                "--lr",
                                "5e-4",
                                "--seed",
                                "9",
                                "--quiet",
                                "--threads",
                                "1",
                                "--checkpoint-every",
                                "1000"};
  a.insert(a.end(), more.begin(), more.end());
  return a;
}

testing::ToolRun train_run(int ranks, const std::vector<std::string>& args, testing::ToolRunOptions o = {}) {
  if (ranks > 1) o.launcher = mpirun(ranks);
  testing::ToolRun r = testing::run_tool("depthmot-train", args, o);
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  return r;
}

// log.csv as rows of (column -> value).
std::vector<std::map<std::string, double>> log_rows(const std::string& run) {
  const std::vector<std::string> lines = testing::lines_of(run + "/log.csv");
  std::vector<std::string> cols;
  std::vector<std::map<std::string, double>> rows;
  for (size_t i = 0; i < lines.size(); ++i) {
    std::stringstream ss(lines[i]);
    std::vector<std::string> cells;
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (i == 0) {
      cols = cells;
      continue;
    }
    std::map<std::string, double> row;
    for (size_t k = 0; k < cells.size() && k < cols.size(); ++k) row[cols[k]] = std::stod(cells[k]);
    rows.push_back(row);
  }
  return rows;
}

// The relative differences of the step losses of two runs (total, hm, wh, reg, id; the largest per step),
// by step, over the steps both logged.
std::map<int64_t, double> loss_differences(const std::string& a, const std::string& b) {
  std::map<int64_t, std::map<std::string, double>> by_step;
  for (const auto& r : log_rows(a)) by_step[int64_t(r.at("step"))] = r;
  std::map<int64_t, double> out;
  for (const auto& r : log_rows(b)) {
    const int64_t step = int64_t(r.at("step"));
    if (!by_step.count(step)) continue;
    double d = 0;
    for (const char* col : {"total", "hm", "wh", "reg", "id"}) {
      const double x = by_step[step].at(col), y = r.at(col);
      d = std::max(d, std::abs(x - y) / std::max(std::abs(x), 1e-3));
    }
    out[step] = d;
  }
  return out;
}

// MPI starts once per process: the [.mpi-inner] cases share one runtime, finalised at exit.
train::ProcessGroup& mpi_world() {
  static train::DistributedRuntime runtime(nullptr, nullptr);
  return runtime.world();
}

}  // namespace

// Run by the next test inside `mpirun -np 2 depthmot_tests "[.mpi-inner]"`: each rank is a process of the
// job.
TEST_CASE(
    "inside mpirun: the reducer averages the ranks' gradients, synchronised BatchNorm sums their batches",
    "[.mpi-inner]") {
  train::ProcessGroup& g = mpi_world();
  REQUIRE(g.size() == 2);
  const int r = g.rank();
  // Parameters over several buckets (1 MiB first, then 64 kB), one unused by rank 1 only, one by both.
  std::vector<Tensor> params;
  for (int i = 0; i < 8; ++i)
    params.push_back(testing::rand_leaf({int64_t(20000 + 997 * i)}, -1, 1, uint64_t(i)));
  train::GradientReducer reducer(g, params, 65536);
  CHECK(reducer.num_buckets() > 3);
  for (int step = 0; step < 3; ++step) {
    for (const Tensor& p : params) p.reset_grad();
    reducer.begin();
    Tensor loss = core::sum(params[0] * params[0]) * double(r + 1);
    for (int i = 1; i < 6; ++i)
      loss = loss + core::sum(core::exp(params[size_t(i)] * 0.5)) * double(r + 1 + i);
    if (r == 0) loss = loss + core::sum(params[6] * 4.0);  // rank 1 has no gradient for it
    loss.backward();
    reducer.finish();
    testing::require_close(params[0].grad(), params[0].detach() * 2.0 * 1.5, 1e-12, 1e-12);  // mean of 1, 2
    for (int i = 1; i < 6; ++i)
      testing::require_close(params[size_t(i)].grad(),
                             core::exp(params[size_t(i)].detach() * 0.5) * 0.5 * (double(1 + i) + 0.5), 1e-12,
                             1e-12);
    testing::require_close(params[6].grad(), core::full({params[6].numel()}, 2.0, DType::Float64), 0, 0);
    CHECK_FALSE(params[7].grad().defined());
  }
  // Two stacked BatchNorms with a convolution between them, each rank half of a batch of 4.
  const Tensor x = testing::rand_leaf({4, 3, 5, 5}, -2, 3, 1).detach();
  const Tensor cot = testing::rand_leaf({4, 4, 5, 5}, -1, 1, 3).detach();
  const Tensor w1 = testing::rand_leaf({3}, 0.5, 1.5, 4), w2 = testing::rand_leaf({4}, 0.5, 1.5, 5);
  const Tensor k = testing::rand_leaf({4, 3, 3, 3}, -0.5, 0.5, 6);
  auto net = [&](const Tensor& in, const core::StatsAllReduce* sync) {
    Tensor y =
        core::batch_norm2d_act(in, w1, Tensor(), Tensor(), Tensor(), true, 0.1, 1e-5, Tensor(), true, sync);
    y = core::conv2d(y, k, Tensor(), {.padding = {1, 1}});
    return core::batch_norm2d(y, w2, Tensor(), Tensor(), Tensor(), true, 0.1, 1e-5, sync);
  };
  core::sum(net(x, nullptr) * cot).backward();
  const Tensor gk = k.grad().clone(), gw1 = w1.grad().clone();
  k.reset_grad(), w1.reset_grad(), w2.reset_grad();
  train::ProcessGroup bn = g.duplicate();
  const core::StatsAllReduce reduce = [&bn](double* d, int64_t n) { bn.allreduce_sum(d, n, "test"); };
  train::GradientReducer params_reducer(g, {w1, w2, k});
  params_reducer.begin();
  const Tensor y = net(x.narrow(0, 2 * r, 2).contiguous(), &reduce);
  testing::require_close(y, net(x, nullptr).narrow(0, 2 * r, 2), 1e-10, 1e-12);
  // This rank's share of the loss, scaled by K as the trainer's normalisers do.
  (core::sum(y * cot.narrow(0, 2 * r, 2)) * 2.0).backward();
  params_reducer.finish();
  testing::require_close(k.grad(), gk, 1e-10, 1e-12);
  testing::require_close(w1.grad(), gw1, 1e-10, 1e-12);
}

namespace {

// FairMOT's DLA-34 with an ID head and its loss in float64: the model, the uncertainty weights and the ID
// classifier, all trained by one Adam, as run_training builds them.
struct Fairmot64 {
  core::Generator gen{11};
  std::shared_ptr<nn::DLASeg> model;
  nn::Linear classifier{128, 5, true, &gen};
  Tensor s_det = core::full({1}, depth::kUncertaintyInitDet, DType::Float64).set_requires_grad();
  Tensor s_id = core::full({1}, train::kUncertaintyInitId, DType::Float64).set_requires_grad();
  std::vector<Tensor> params;
  std::unique_ptr<train::Adam> adam;

  Fairmot64() {
    nn::DLASegOptions mo;
    mo.gen = &gen;
    model = std::make_shared<nn::DLASeg>(mo);
    testing::module_to_float64(*model);
    testing::module_to_float64(classifier);
    params = model->parameters();
    params.insert(params.end(), {s_det, s_id, classifier.weight, classifier.bias});
    adam = std::make_unique<train::Adam>(std::vector<train::ParamGroup>{{"all", params, 2e-5}});
  }
  train::ObjectiveTerms loss(const Tensor& images, const train::DetBatch& det,
                             const train::LossNormalizers* n) {
    train::Batch b;
    b.images[1] = images;
    b.det = det;
    train::ObjectiveOptions o;
    o.depth = false;
    o.reid = true;
    o.det_norm = n;
    return train::fairmot_objective(*model, s_det, s_id, b, o, &classifier);
  }
};

// Step `step`'s global batch: 2 images 32x64 and their targets at 8x16 (exact peaks, 3 object slots each).
std::pair<Tensor, train::DetBatch> dla_batch(int step) {
  core::Generator gen(uint64_t(100 + step));
  const Tensor images = core::rand({2, 3, 32, 64}, DType::Float64, &gen);
  train::DetBatch b;
  std::vector<double> hm = (core::rand({2, 1, 8, 16}, DType::Float64, &gen) * 0.9).to_vector<double>();
  std::vector<int64_t> ind, ids;
  for (int64_t i = 0; i < 6; ++i) {
    const int64_t at = (i * 37 + step * 11) % 128;
    hm[size_t((i / 3) * 128 + at)] = 1.0;
    ind.push_back(at), ids.push_back((i + step) % 5);
  }
  b.hm = core::from_vector(hm, {2, 1, 8, 16});
  b.reg_mask = core::from_vector<double>({1, 1, 0, 1, 1, 1}, {2, 3});
  b.ind = core::from_vector(ind, {2, 3});
  b.ids = core::from_vector(ids, {2, 3});
  b.wh = core::rand({2, 3, 4}, DType::Float64, &gen) * 8.0;
  b.reg = core::rand({2, 3, 2}, DType::Float64, &gen);
  return {images, b};
}

}  // namespace

// The equivalence, in float64: rank r trains on image r of each global batch with synchronised
// BatchNorm, the global loss normalisers and the reducer, and keeps step with a 1-rank twin on the whole
// batch for 20 Adam steps at FairMOT's lr for a batch of 2 (1e-4 x 2 / 12). Float64, because training
// DLA-34 at this batch amplifies any difference 2-10x a step: in float32 rounding alone (2 ranks sum
// otherwise than 1) parts the runs after one update, here and in PyTorch, and at Adam 5e-4 so does a
// 1e-12 perturbation of the start in float64 (docs/distributed.md).
TEST_CASE("inside mpirun: in float64, 2 ranks x 1 image train FairMOT's DLA-34 as 1 rank x 2 for 20 steps",
          "[.mpi-inner]") {
  train::ProcessGroup& g = mpi_world();
  REQUIRE(g.size() == 2);
  const int r = g.rank();
  Fairmot64 start, one, two;
  train::ProcessGroup bn = g.duplicate();
  REQUIRE(train::convert_sync_batchnorm(*two.model, bn) > 0);
  train::GradientReducer reducer(g, two.params);
  // The DCN biases in front of a training-mode BatchNorm have no gradient but rounding (BatchNorm removes
  // any constant): left out of the parameter checks.
  const nn::NamedTensors named = one.model->named_parameters();
  auto checked = [&](size_t i) {
    if (i >= named.size()) return true;  // the loss's own parameters
    const std::string& name = named[i].first;
    return !(name.find("_up.") != std::string::npos && name.size() > 10 &&
             name.compare(name.size() - 10, 10, ".conv.bias") == 0);
  };
  auto name_of = [&](size_t i) {
    return i < named.size() ? named[i].first : "loss parameter " + std::to_string(i);
  };
  for (int step = 1; step <= 20; ++step) {
    INFO("step " << step);
    const auto [pics, det] = dla_batch(step);
    one.adam->zero_grad();
    const train::ObjectiveTerms a = one.loss(pics, det, nullptr);
    a.total.backward();
    one.adam->step();

    const train::DetBatch mine = images(det, r, 1);
    const train::LossNormalizers n = train::global_normalizers(mine, g, "test");
    two.adam->zero_grad();
    reducer.begin();
    const train::ObjectiveTerms b = two.loss(pics.narrow(0, r, 1).contiguous(), mine, &n);
    b.total.backward();
    reducer.finish();
    // While the weights are still equal, the averaged gradient is the whole batch's (Adam would hide a
    // wrong scale).
    for (size_t i = 0; step <= 2 && i < one.params.size(); ++i) {
      if (!checked(i)) continue;
      INFO(name_of(i));
      REQUIRE(two.params[i].grad().defined() ==
              one.params[i].grad().defined());  // unused: base.level3.project
      if (one.params[i].grad().defined())
        testing::require_rel_close(two.params[i].grad(), one.params[i].grad(), 1e-8, 0.0);
    }
    two.adam->step();
    // The logged loss is the ranks' average (run_training).
    std::array<double, 4> terms = {b.total.item(), b.hm.item(), b.wh.item(), b.id.item()};
    g.allreduce_sum(terms.data(), 4, "test");
    CHECK(terms[0] / 2 == Approx(a.total.item()).epsilon(1e-5));
    CHECK(terms[1] / 2 == Approx(a.hm.item()).epsilon(1e-5));
    CHECK(terms[2] / 2 == Approx(a.wh.item()).epsilon(1e-5));
    CHECK(terms[3] / 2 == Approx(a.id.item()).epsilon(1e-5));
  }
  // Every parameter after 20 steps, relative to the distance it moved.
  for (size_t i = 0; i < one.params.size(); ++i) {
    if (!checked(i)) continue;
    INFO(name_of(i));
    const Tensor apart = two.params[i] - one.params[i], moved = one.params[i] - start.params[i];
    CHECK(std::sqrt(core::sum(apart * apart).item()) <= 1e-5 * std::sqrt(core::sum(moved * moved).item()));
  }
}

TEST_CASE(
    "data parallel over mpirun: the reducer and synchronised BatchNorm across 2 processes, and 20 float64 "
    "training steps of DLA-34 on 2 ranks as on 1",
    "[distributed][mpi]") {
  testing::ToolRunOptions o;
  o.launcher = mpirun(2);
  o.kill_after_ms = 400000;
  const testing::ToolRun r = testing::run_tool("../tests/depthmot_tests", {"[.mpi-inner]"}, o);
  INFO(r.out << r.err);
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.out, Contains("All tests passed"));
}

TEST_CASE(
    "data parallel over mpirun: 2 ranks x batch 1 start as 1 rank x batch 2, with --sync-bn, and resumes "
    "across world sizes continue where the run stopped",
    "[distributed][mpi]") {
  testing::TempDir d("mpi_equiv");
  const std::string data = mpi_dataset(d);
  const std::vector<std::string> steps = {"--max-steps", "11"};
  train_run(1, train_args(data, d.file("one"), 2, steps));
  train_run(2, train_args(data, d.file("two_sync"), 1, {"--sync-bn", "--max-steps", "11"}));
  train_run(2, train_args(data, d.file("two"), 1, {"--max-steps", "1"}));
  // Rank 0 alone wrote the run folder; the ranks' average loss was logged once per step.
  CHECK(testing::lines_of(d.file("two_sync/log.csv")).size() == 12);
  const auto sync = loss_differences(d.file("one"), d.file("two_sync"));
  const auto plain = loss_differences(d.file("one"), d.file("two"));
  REQUIRE(sync.size() == 11);
  REQUIRE(plain.size() == 1);
  // The first step, from the same weights: the global batch's loss, with the batch statistics of both images.
  CHECK(sync.at(1) < 1e-5);
  CHECK(plain.at(1) > 1e-4);  // each rank's BatchNorm sees its own image only
  // Later float32 steps part by rounding, amplified by the training itself (docs/distributed.md); the
  // 20-step equivalence is the float64 test inside mpirun above.

  // A 2-rank run resumed on 1 rank, and a 1-rank run resumed on 2: the first step after the resume has the
  // loss the uninterrupted run had at that step (same weights, optimiser state and batch).
  train_run(2, train_args(data, d.file("r21"), 1, {"--sync-bn", "--max-steps", "10"}));
  train_run(1, train_args(data, d.file("r21"), 2, {"--resume", d.file("r21"), "--max-steps", "11"}));
  train_run(1, train_args(data, d.file("r12"), 2, {"--max-steps", "10"}));
  train_run(
      2, train_args(data, d.file("r12"), 1, {"--sync-bn", "--resume", d.file("r12"), "--max-steps", "11"}));
  const auto r21 = loss_differences(d.file("two_sync"), d.file("r21"));
  const auto r12 = loss_differences(d.file("one"), d.file("r12"));
  REQUIRE(r21.size() == 11);
  REQUIRE(r12.size() == 11);
  for (int64_t step = 1; step <= 10; ++step) {
    INFO("step " << step);
    CHECK(r21.at(step) == 0);  // the same 2-rank run up to the stop
    CHECK(r12.at(step) == 0);
  }
  CHECK(r21.at(11) < 1e-5);
  CHECK(r12.at(11) < 1e-5);
}

namespace {

// The pid of `rank` of the depthmot-train job writing into `out`, or -1.
pid_t rank_pid(const std::string& out, int rank) {
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream cmd(e.path() / "cmdline", std::ios::binary), env(e.path() / "environ", std::ios::binary);
    const std::string c((std::istreambuf_iterator<char>(cmd)), {}),
        v((std::istreambuf_iterator<char>(env)), {});
    if (c.find("depthmot-train") == std::string::npos || c.find(out) == std::string::npos) continue;
    if (c.find("mpirun") != std::string::npos || c.rfind(DEPTHMOT_MPIEXEC, 0) == 0) continue;
    if (v.find(std::string("OMPI_COMM_WORLD_RANK=") + std::to_string(rank) + '\0') != std::string::npos)
      return pid_t(std::stol(name));
  }
  return -1;
}

}  // namespace

TEST_CASE("data parallel over mpirun: a killed rank, a hung rank and a NaN on one rank stop the job",
          "[distributed][mpi]") {
  testing::TempDir d("mpi_faults");
  const std::string data = mpi_dataset(d);
  const std::vector<std::string> long_run = {"--epochs", "1000", "--checkpoint-every", "2"};
  for (const int sig : {SIGKILL, SIGSTOP}) {
    INFO("signal " << sig);
    const std::string out = d.file(sig == SIGKILL ? "killed" : "hung");
    testing::ToolRunOptions o;
    o.launcher = mpirun(2);
    pid_t victim = -1;
    const auto start = std::chrono::steady_clock::now();
    auto next_poll = start;
    // Signals rank 1 once 4 steps are logged; kills mpirun itself only after 120 s (a hang fails the test).
    o.kill_when = [&] {
      if (std::chrono::steady_clock::now() - start > std::chrono::seconds(120)) return true;
      if (victim > 0 || std::chrono::steady_clock::now() < next_poll) return false;
      next_poll += std::chrono::milliseconds(100);
      if (testing::lines_of(out + "/log.csv").size() < 5) return false;
      victim = rank_pid(out, 1);
      if (victim > 0) ::kill(victim, sig);
      return false;
    };
    std::vector<std::string> args = train_args(data, out, 1, long_run);
    args.insert(args.end(), {"--comm-timeout", "5"});
    const testing::ToolRun r = testing::run_tool("depthmot-train", args, o);
    if (sig == SIGSTOP && victim > 0) ::kill(victim, SIGKILL);  // mpirun leaves a stopped process behind
    INFO(r.err);
    REQUIRE(victim > 0);
    CHECK_FALSE(r.killed);
    CHECK(r.exit_code != 0);
    if (sig == SIGKILL)
      CHECK_THAT(r.err, Contains("rank 1") && Contains("signal 9"));
    else
      CHECK_THAT(r.err, Contains("rank 0 of 2: no reply within 5 s while waiting for"));
    // The last checkpoint is whole and loads.
    const auto w = core::io::load_safetensors(out + "/checkpoints/last.safetensors");
    CHECK(w.size() > 100);
  }
  // A NaN loss on rank 1 at step 3: every rank stops, naming it; step 2's checkpoint stays.
  testing::ToolRunOptions o;
  o.launcher = mpirun(2, {"DEPTHMOT_FAULT_NAN=1:3"});
  o.kill_after_ms = 120000;
  const testing::ToolRun r =
      testing::run_tool("depthmot-train", train_args(data, d.file("nan"), 1, long_run), o);
  INFO(r.err);
  CHECK(r.exit_code != 0);
  CHECK_THAT(r.err, Contains("non-finite loss at step 3 on rank 1 of 2 (every rank stops)"));
  CHECK_THAT(r.err, Contains("checkpoints/last.safetensors, is intact"));
  CHECK(testing::lines_of(d.file("nan/log.csv")).size() == 3);  // header + steps 1, 2
  CHECK(core::io::load_safetensors(d.file("nan/checkpoints/last.safetensors")).size() > 100);
}
#endif
