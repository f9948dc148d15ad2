// depthmot-bench's command line (apps/bench/bench.h): each subcommand's options through its declare
// function (defaults, values, ranges, unknown options) without running a benchmark, and the binary's
// commands, help, version and exit codes.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "apps/cli/cli.h"
#include "tests/fixtures.h"

using namespace depthmot;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;
using Args = std::vector<std::string>;

namespace {

// Parses `args` into a fresh Options of a subcommand; returns the UsageError message, or "" on success.
template <class Options>
std::string parse(void (*declare)(cli::Parser&, Options&), const Args& args, Options* o) {
  cli::Parser p("depthmot-bench test", "[options]");
  declare(p, *o);
  cli::Action action;
  try {
    action = p.parse(args);
  } catch (const cli::UsageError& e) {
    return e.what();
  }
  REQUIRE(action == cli::Action::kRun);
  return "";
}

template <class Options>
std::string error_of(void (*declare)(cli::Parser&, Options&), const Args& args) {
  Options o;
  return parse(declare, args, &o);
}

}  // namespace

TEST_CASE("depthmot-bench layers: options", "[bench][cli]") {
  bench::LayersOptions o;
  REQUIRE(parse(bench::declare_layers_options, {}, &o).empty());
  CHECK(o.threads == 0);
  CHECK(o.runs == 7);
  CHECK(o.json.empty());
  CHECK(o.filter.empty());
  CHECK_FALSE(o.list);

  o = {};
  REQUIRE(parse(bench::declare_layers_options,
                {"--threads", "2", "--runs", "9", "--filter", "dcn", "--list", "--json=out.json"}, &o)
              .empty());
  CHECK(o.threads == 2);
  CHECK(o.runs == 9);
  CHECK(o.filter == "dcn");
  CHECK(o.list);
  CHECK(o.json == "out.json");

  CHECK(error_of(bench::declare_layers_options, {"--runs", "6"}) ==
        "--runs: expected an integer in [7, 100000], got '6'");
  CHECK(error_of(bench::declare_layers_options, {"--threads", "0"}) ==
        "--threads: expected an integer in [1, 1024], got '0'");
  CHECK(error_of(bench::declare_layers_options, {"--threads", "2x"}) ==
        "--threads: expected an integer in [1, 1024], got '2x'");
  CHECK(error_of(bench::declare_layers_options, {"--run", "9"}) ==
        "unknown option '--run' (did you mean '--runs'?)");
  CHECK(error_of(bench::declare_layers_options, {"--json"}) == "--json: expected a value");

  o = {};
  o.filter = "no such row";
  CHECK_THROWS_WITH(bench::run_layers(o), "no row matches --filter 'no such row'");
}

TEST_CASE("depthmot-bench model: options", "[bench][cli]") {
  bench::ModelOptions o;
  REQUIRE(parse(bench::declare_model_options, {}, &o).empty());
  CHECK(o.arch == "fairmot-dla34");
  CHECK(o.width == 1088);
  CHECK(o.height == 608);
  CHECK(o.batch == 1);
  CHECK(o.threads == 0);
  CHECK(o.runs == 7);
  CHECK_FALSE(o.backward);

  o = {};
  REQUIRE(parse(bench::declare_model_options,
                {"--arch", "depthmot-dla34", "--input-size", "576x320", "--batch", "2", "--backward",
                 "--runs", "1", "--threads", "2", "--json", "m.json"},
                &o)
              .empty());
  CHECK(o.arch == "depthmot-dla34");
  CHECK(o.width == 576);
  CHECK(o.height == 320);
  CHECK(o.batch == 2);
  CHECK(o.backward);
  CHECK(o.runs == 1);
  CHECK(o.threads == 2);
  CHECK(o.json == "m.json");

  CHECK(error_of(bench::declare_model_options, {"--input-size", "1000x600"}) ==
        "--input-size: expected WxH with multiples of 32 in [32, 8192], got '1000x600'");
  CHECK(error_of(bench::declare_model_options, {"--batch", "65"}) ==
        "--batch: expected an integer in [1, 64], got '65'");
  CHECK(error_of(bench::declare_model_options, {"--runs", "0"}) ==
        "--runs: expected an integer in [1, 100000], got '0'");
  CHECK(error_of(bench::declare_model_options, {"--arch", "resnet18"}) ==
        "--arch: expected one of fairmot-dla34, depthmot-dla34, got 'resnet18'");
  CHECK(error_of(bench::declare_model_options, {"--backwards"}) ==
        "unknown option '--backwards' (did you mean '--backward'?)");
}

TEST_CASE("depthmot-bench ops: options", "[bench][cli]") {
  bench::OpsOptions o;
  REQUIRE(parse(bench::declare_ops_options, {}, &o).empty());
  CHECK(o.threads == 0);
  CHECK(o.repeats == 11);
  CHECK(o.json.empty());

  o = {};
  REQUIRE(parse(bench::declare_ops_options, {"--threads", "1", "--repeats", "7", "--json", "ops.json"}, &o)
              .empty());
  CHECK(o.threads == 1);
  CHECK(o.repeats == 7);
  CHECK(o.json == "ops.json");

  CHECK(error_of(bench::declare_ops_options, {"--repeats", "6"}) ==
        "--repeats: expected an integer in [7, 100000], got '6'");
  CHECK(error_of(bench::declare_ops_options, {"ops"}) == "unexpected argument 'ops'");
}

TEST_CASE("depthmot-bench tracker: options", "[bench][cli]") {
  bench::TrackerOptions o;
  REQUIRE(parse(bench::declare_tracker_options, {}, &o).empty());
  CHECK(o.objects == std::vector<int>{10, 100, 500});
  CHECK(o.frames == 300);
  CHECK(o.runs == 3);
  CHECK(o.json.empty());
  CHECK(o.write_detections.empty());

  o = {};
  REQUIRE(parse(bench::declare_tracker_options,
                {"--objects", "10,20", "--frames", "30", "--runs", "1", "--write-detections", "dets"}, &o)
              .empty());
  CHECK(o.objects == std::vector<int>{10, 20});
  CHECK(o.frames == 30);
  CHECK(o.runs == 1);
  CHECK(o.write_detections == "dets");

  CHECK(error_of(bench::declare_tracker_options, {"--objects", "10,0"}) ==
        "--objects: expected a comma-separated list of integers in [1, 100000], got '10,0'");
  CHECK(error_of(bench::declare_tracker_options, {"--objects", ""}) ==
        "--objects: expected a comma-separated list of integers in [1, 100000], got ''");
  CHECK(error_of(bench::declare_tracker_options, {"--frames", "0"}) ==
        "--frames: expected an integer in [1, 100000], got '0'");
  CHECK(error_of(bench::declare_tracker_options, {"--object", "10"}) ==
        "unknown option '--object' (did you mean '--objects'?)");
}

TEST_CASE("depthmot-bench loader: options", "[bench][cli]") {
  testing::TempDir dir("bench_cli_loader");
  bench::LoaderOptions o;
  REQUIRE(parse(bench::declare_loader_options, {}, &o).empty());
  CHECK(o.data.empty());
  CHECK(o.layout == "visdrone");
  CHECK(o.batch == 4);
  CHECK(o.width == 1088);
  CHECK(o.height == 608);
  CHECK(o.workers == 2);
  CHECK(o.prefetch == 2);
  CHECK(o.batches == 20);
  CHECK(o.consume_ms == 300);
  CHECK_FALSE(o.spin);
  CHECK_FALSE(o.augment);
  CHECK_FALSE(o.letterbox);

  o = {};
  REQUIRE(parse(bench::declare_loader_options,
                {"--data", dir.path.string(), "--layout", "mot", "--batch", "2", "--size", "576x320",
                 "--workers", "0", "--prefetch", "3", "--batches", "5", "--consume-ms", "12.5", "--spin",
                 "--augment", "--letterbox"},
                &o)
              .empty());
  CHECK(o.data == dir.path.string());
  CHECK(o.layout == "mot");
  CHECK(o.batch == 2);
  CHECK(o.width == 576);
  CHECK(o.height == 320);
  CHECK(o.workers == 0);
  CHECK(o.prefetch == 3);
  CHECK(o.batches == 5);
  CHECK(o.consume_ms == 12.5);
  CHECK(o.spin);
  CHECK(o.augment);
  CHECK(o.letterbox);

  CHECK(error_of(bench::declare_loader_options, {"--consume-ms", "-1"}) ==
        "--consume-ms: expected a number in [0, 60000], got '-1'");
  CHECK(error_of(bench::declare_loader_options, {"--batch", "0"}) ==
        "--batch: expected an integer in [1, 64], got '0'");
  CHECK(error_of(bench::declare_loader_options, {"--layout", "kitti"}) ==
        "--layout: expected one of visdrone, uavdt, mot, got 'kitti'");
  CHECK(error_of(bench::declare_loader_options, {"--data", dir.file("missing")}) ==
        "--data: no such directory '" + dir.file("missing") + "'");

  o = {};
  o.layout = "uavdt";
  CHECK_THROWS_WITH(bench::run_loader(o),
                    "--layout uavdt needs --data DIR (the look-alike folder is VisDrone)");
}

TEST_CASE("depthmot-bench: commands, help, version and exit codes", "[bench][cli][apps]") {
  using testing::run_tool;
  testing::ToolRun r = run_tool("depthmot-bench", {"--help"});
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.out, StartsWith("usage: depthmot-bench <command> [options]\n"));
  for (const char* c : {"layers", "model", "tracker", "ops", "loader"})
    CHECK_THAT(r.out, Contains(std::string("\n  ") + c + " "));

  r = run_tool("depthmot-bench", {"ops", "--help"});
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.out, StartsWith("usage: depthmot-bench ops [options]\n"));
  CHECK_THAT(r.out, Contains("--repeats R"));
  CHECK_THAT(r.out, Contains("(default: 11)"));

  r = run_tool("depthmot-bench", {"--version"});
  CHECK(r.exit_code == 0);
  CHECK(r.out == "depthmot-bench " + cli::version_string() + "\n");

  r = run_tool("depthmot-bench", {"layer"});
  CHECK(r.exit_code == 2);
  CHECK(r.err ==
        "depthmot-bench: unknown command 'layer' (did you mean 'layers'?)\nTry 'depthmot-bench --help'.\n");

  r = run_tool("depthmot-bench", {"layers", "--runs", "3"});
  CHECK(r.exit_code == 2);
  CHECK(r.err ==
        "depthmot-bench layers: --runs: expected an integer in [7, 100000], got '3'\n"
        "Try 'depthmot-bench layers --help'.\n");

  r = run_tool("depthmot-bench", {"layers", "--filter", "dcn", "--list"});
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.out, StartsWith("dcn 64->64 3x3"));
}

TEST_CASE("depthmot-bench tracker: a small run writes its table and JSON", "[bench][apps]") {
  testing::TempDir dir("bench_cli_tracker");
  const testing::ToolRun r = testing::run_tool(
      "depthmot-bench", {"tracker", "--objects", "10", "--frames", "30", "--runs", "1", "--json",
                         dir.file("t.json"), "--write-detections", dir.file("dets")});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.out, StartsWith("ByteTracker::update (depthmot), 30 frames, per-frame minimum of 1 runs\n"));
  CHECK_THAT(r.out, Contains("| objects | dets/frame | tracks/frame | median us/frame |"));
  CHECK(std::filesystem::is_regular_file(dir.file("dets/objects_10.det.txt")));
  std::ifstream f(dir.file("t.json"));
  const std::string json((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  CHECK_THAT(json, StartsWith("{\"framework\": \"depthmot\", \"tracker\": \"bytetrack\", \"frames\": 30, "
                              "\"runs\": 1, \"rows\": [\n  {\"objects\": 10, \"dets_per_frame\": "));
}
