// The op profiler (core/profiler.h): rows per op and phase, FLOPs, nesting, allocations, the Chrome trace,
// several recording threads, DEPTHMOT_PROFILE from a binary, and nothing recorded when off.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/core.h"
#include "core/io/json.h"
#include "core/profiler.h"
#include "tests/fixtures.h"
#include "train/optim.h"

using namespace depthmot::core;
namespace prof = depthmot::core::profiler;

namespace {

const prof::OpStat* find_row(const prof::Report& r, const std::string& name, prof::Phase phase) {
  for (const prof::OpStat& o : r.ops)
    if (o.name == name && o.phase == phase) return &o;
  return nullptr;
}

const io::JsonValue* member(const io::JsonValue& v, const std::string& key) {
  for (const auto& [k, m] : v.members)
    if (k == key) return &m;
  return nullptr;
}

}  // namespace

TEST_CASE("profiler: one row per op and phase, conv FLOPs exact, nested ops folded into their caller",
          "[profiler]") {
  Generator gen(3);
  Tensor x = randn({2, 3, 9, 7}, DType::Float32, &gen).set_requires_grad();
  Tensor w = randn({5, 3, 3, 3}, DType::Float32, &gen).set_requires_grad();
  Conv2dOptions o;
  o.padding = {1, 1};
  prof::start();
  Tensor y = conv2d(x, w, Tensor(), o);
  Tensor loss = sum(relu(y));
  loss.backward();
  const Tensor rv = ones({5}), rm = zeros({5});
  fold_batch_norm(w.detach(), Tensor(), Tensor(), Tensor(), rm, rv, 1e-5);  // calls rsqrt, mul, ... inside
  prof::stop();
  const prof::Report r = prof::report();

  const double macs = 2.0 * 5 * 9 * 7 * 3 * 9;  // batch x C_out x H x W x C_in x taps
  const prof::OpStat* fwd = find_row(r, "conv2d", prof::Phase::Forward);
  const prof::OpStat* bwd = find_row(r, "conv2d", prof::Phase::Backward);
  REQUIRE(fwd);
  REQUIRE(bwd);
  CHECK(fwd->calls == 1);
  CHECK(fwd->flops == 2 * macs);
  CHECK(bwd->calls == 1);
  CHECK(bwd->flops == 2 * 2 * macs);       // input and weight gradients
  CHECK(fwd->bytes >= 2 * 5 * 9 * 7 * 4);  // at least its output
  CHECK(find_row(r, "relu", prof::Phase::Forward));
  CHECK(find_row(r, "relu", prof::Phase::Backward));
  CHECK(find_row(r, "sum", prof::Phase::Forward));
  const prof::OpStat* fold = find_row(r, "fold_batch_norm", prof::Phase::Forward);
  REQUIRE(fold);
  CHECK(fold->calls == 1);
  CHECK_FALSE(find_row(r, "rsqrt", prof::Phase::Forward));  // inside fold_batch_norm: not a row of its own
  double sum_ms = 0;
  for (const prof::OpStat& s : r.ops) sum_ms += s.ms;
  CHECK(sum_ms == Approx(r.op_ms));
  CHECK(r.op_ms <= r.wall_ms);
  CHECK(r.alloc_hits + r.alloc_misses > 0);

  const std::string table = prof::format_table(r);
  CHECK(table.find("| conv2d | forward | 1 |") != std::string::npos);
  CHECK(table.find("| conv2d | backward | 1 |") != std::string::npos);

  // The trace: valid JSON with one complete slice per scope, nested ones included.
  const io::JsonValue trace = io::parse_json(prof::chrome_trace());
  const io::JsonValue* events = member(trace, "traceEvents");
  REQUIRE(events);
  int conv_slices = 0, rsqrt_slices = 0;
  for (const io::JsonValue& e : events->items) {
    const io::JsonValue* ph = member(e, "ph");
    REQUIRE(ph);
    if (ph->text != "X") continue;
    const std::string name = member(e, "name")->text;
    CHECK(member(e, "dur"));
    CHECK(member(e, "tid"));
    conv_slices += name == "conv2d";
    rsqrt_slices += name == "rsqrt";
  }
  CHECK(conv_slices == 2);
  CHECK(rsqrt_slices == 1);
}

TEST_CASE("profiler: optimizer steps are their own phase, and nothing is recorded when off", "[profiler]") {
  Tensor p = ones({4}).set_requires_grad();
  depthmot::train::Adam adam({{"all", {p}, 0.1}});
  prof::start();
  sum(mul(p, p)).backward();
  adam.step();
  prof::stop();
  const prof::Report r = prof::report();
  const prof::OpStat* step = find_row(r, "Adam.step", prof::Phase::Optimizer);
  REQUIRE(step);
  CHECK(step->calls == 1);
  CHECK(find_row(r, "mul", prof::Phase::Forward));
  CHECK(find_row(r, "mul", prof::Phase::Backward));

  const size_t rows = r.ops.size();
  const int64_t calls = find_row(r, "mul", prof::Phase::Forward)->calls;
  {
    NoGradGuard g;
    for (int i = 0; i < 5; ++i) mul(p, p);  // off: not counted
  }
  const prof::Report again = prof::report();
  CHECK(again.ops.size() == rows);
  CHECK(find_row(again, "mul", prof::Phase::Forward)->calls == calls);
  CHECK_FALSE(prof::enabled());
}

TEST_CASE("profiler: ops recorded on several threads at once are all counted", "[profiler]") {
  // Like data-loader workers running ops while the training thread reads the profile.
  constexpr int kThreads = 4, kOps = 50;
  prof::start();
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([] {
      const Tensor a = ones({8});
      for (int i = 0; i < kOps; ++i) add(a, a);
    });
  for (int i = 0; i < 5; ++i) {
    CHECK(prof::report().wall_ms >= 0);
    CHECK_FALSE(prof::chrome_trace().empty());
  }
  for (std::thread& t : threads) t.join();
  prof::stop();
  const prof::Report r = prof::report();
  const prof::OpStat* row = find_row(r, "add", prof::Phase::Forward);
  REQUIRE(row);
  CHECK(row->calls == kThreads * kOps);
  const io::JsonValue trace = io::parse_json(prof::chrome_trace());
  const io::JsonValue* events = member(trace, "traceEvents");
  REQUIRE(events);
  int slices = 0;
  std::set<std::string> tids;
  for (const io::JsonValue& e : events->items) {
    const io::JsonValue* name = member(e, "name");
    if (!name || name->text != "add" || member(e, "ph")->text != "X") continue;
    ++slices;
    tids.insert(member(e, "tid")->text);
  }
  CHECK(slices == kThreads * kOps);
  CHECK(tids.size() == size_t(kThreads));
}

TEST_CASE("profiler: DEPTHMOT_PROFILE=FILE makes a binary write the table and a Chrome trace", "[profiler]") {
  const depthmot::testing::TempDir dir("profile");
  const std::string file = dir.file("prof.md");
  ::setenv("DEPTHMOT_PROFILE", file.c_str(), 1);
  const depthmot::testing::ToolRun run =
      depthmot::testing::run_tool("depthmot-bench", {"model", "--input-size", "64x64", "--runs", "1"});
  ::unsetenv("DEPTHMOT_PROFILE");
  REQUIRE(run.exit_code == 0);
  std::ifstream t(file), j(file + ".trace.json");
  REQUIRE(t);
  REQUIRE(j);
  std::stringstream ts, js;
  ts << t.rdbuf();
  js << j.rdbuf();
  CHECK(ts.str().find("| conv2d | forward |") != std::string::npos);
  CHECK(ts.str().find("| deform_conv2d_relu | forward |") != std::string::npos);  // folded BN, fused ReLU
  const io::JsonValue trace = io::parse_json(js.str());
  const io::JsonValue* events = member(trace, "traceEvents");
  REQUIRE(events);
  CHECK(events->items.size() > 100);
}
