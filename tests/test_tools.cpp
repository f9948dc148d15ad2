// Every binary, run as a process: --help, --version, a usage error and a data error give the documented
// output and exit status (0 success, 1 bad data or a failed run, 2 usage error).
#include <catch2/catch.hpp>
#include <filesystem>
#include <string>
#include <vector>

#include "tests/fixtures.h"

using Catch::Matchers::Contains;
using Catch::Matchers::EndsWith;
using Catch::Matchers::StartsWith;
using depthmot::testing::run_tool;
using depthmot::testing::TempDir;
using depthmot::testing::ToolRun;

namespace {

const std::vector<std::string> kTools = {"depthmot-selfcheck", "depthmot-inspect", "depthmot-infer",
                                         "depthmot-track",     "depthmot-eval",    "depthmot-bench",
                                         "depthmot-synth",     "depthmot-train"};

void require_usage_error(const ToolRun& r, const std::string& tool, const std::string& message) {
  INFO(tool << " stdout: " << r.out << "\nstderr: " << r.err);
  CHECK(r.exit_code == 2);
  CHECK(r.out.empty());
  CHECK(r.err == tool + ": " + message + "\nTry '" + tool + " --help'.\n");
}

void require_data_error(const ToolRun& r, const std::string& tool, const std::string& fragment) {
  INFO(tool << " stdout: " << r.out << "\nstderr: " << r.err);
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.err, Contains(fragment));
  CHECK_THAT(r.err, !Contains(tool + ": " + tool));  // one prefix, never two
}

}  // namespace

TEST_CASE("every tool: --help, --version and an unknown option", "[tools]") {
  for (const std::string& tool : kTools) {
    INFO(tool);
    const ToolRun help = run_tool(tool, {"--help"});
    CHECK(help.exit_code == 0);
    CHECK_THAT(help.out, StartsWith("usage: " + tool + " "));
    CHECK_THAT(
        help.out,
        EndsWith(
            "Exit status: 0 success, 1 bad data or a failed run, 2 usage error (bad option or value).\n"));
    CHECK(help.err.empty());
    const ToolRun version = run_tool(tool, {"--version"});
    CHECK(version.exit_code == 0);
    CHECK_THAT(version.out, StartsWith(tool + " 0.1.0 (git "));
    CHECK_THAT(version.out, Contains("Release") || Contains("RelWithDebInfo") || Contains("Debug"));
  }
  for (const std::string& tool : kTools)
    if (tool != "depthmot-bench")
      require_usage_error(run_tool(tool, {"--no-such-option"}), tool, "unknown option '--no-such-option'");
  const ToolRun bench = run_tool("depthmot-bench", {"--no-such-option"});
  CHECK(bench.exit_code == 2);
  CHECK_THAT(bench.err, StartsWith("depthmot-bench: unknown command '--no-such-option'"));
  require_usage_error(run_tool("depthmot-bench", {"tracker", "--no-such-option"}), "depthmot-bench tracker",
                      "unknown option '--no-such-option'");
}

TEST_CASE("every tool: a bad value is a usage error naming the option, the value and what was expected",
          "[tools]") {
  require_usage_error(run_tool("depthmot-selfcheck", {"--hidden", "0x10"}), "depthmot-selfcheck",
                      "--hidden: expected an integer in [1, 4096], got '0x10'");
  require_usage_error(run_tool("depthmot-inspect", {}), "depthmot-inspect", "missing CKPT");
  require_usage_error(run_tool("depthmot-track", {"--detections"}), "depthmot-track",
                      "--detections: expected a value");
  require_usage_error(run_tool("depthmot-eval", {"--protocol", "kitti"}), "depthmot-eval",
                      "--protocol: expected one of mot, visdrone, uavdt, got 'kitti'");
  require_usage_error(run_tool("depthmot-synth", {"--out", "x", "--size", "96"}), "depthmot-synth",
                      "--size: expected WxH with sides in [8, 16384], got '96'");
  require_usage_error(run_tool("depthmot-synth", {"--out", "x", "--frames", "0"}), "depthmot-synth",
                      "--frames: expected an integer in [1, 100000], got '0'");
  require_usage_error(run_tool("depthmot-synth", {"--out", "x", "--jerk", "-1"}), "depthmot-synth",
                      "--jerk: expected a number in [0, 45], got '-1'");
  require_usage_error(run_tool("depthmot-synth", {"--seed", "1"}), "depthmot-synth", "missing --out DIR");
  require_usage_error(run_tool("depthmot-synth", {"--out", "x", "--frames", "100000", "--objects", "1000"}),
                      "depthmot-synth",
                      "--frames times --objects: expected at most 20000000, got 100000 x 1000");
  require_usage_error(run_tool("depthmot-train", {"--out", "x"}), "depthmot-train", "missing --data PATH");
  TempDir d("tools_usage"), data("tools_usage_data");
  require_usage_error(
      run_tool("depthmot-train",
               {"--data", data.path.string(), "--out", d.file("x"), "--arch", "fairmot-dla34"}),
      "depthmot-train", "[run_training] expected --no-depth with fairmot-dla34 (it has no depth decoder)");
  // An output folder inside an input folder, and an output that is an input, are refused before any work.
  require_usage_error(
      run_tool("depthmot-train", {"--data", ".", "--out", "x"}), "depthmot-train",
      "--out 'x' lies inside the input folder --data '.': filling it would change an input of "
      "this run; choose a folder outside it");
  const std::string img = d.write("img.jpg", "not an image");
  require_usage_error(
      run_tool("depthmot-infer", {"--arch", "fairmot-dla34", "--weights", img, "--image", img, "--input-size",
                                  "100x60", "--dump", d.file("o.safetensors")}),
      "depthmot-infer", "--input-size: expected WxH with multiples of 32 in [32, 8192], got '100x60'");
}

TEST_CASE("every tool: outputs never overwrite an input, generators write their folder fresh", "[tools]") {
  namespace fs = std::filesystem;
  TempDir d("tools_outputs");
  const std::string det = d.write("det.txt", "1,-1,10,10,20,20,0.9\n");
  const std::string gt = d.write("gt.txt", "1,1,10,10,20,20,1,1,1\n");
  const std::string res = d.write("res.txt", "1,1,10,10,20,20,1,-1,-1,-1\n");
  require_usage_error(run_tool("depthmot-track", {"--detections", det, "--out", det}), "depthmot-track",
                      "--out '" + det + "' is also --detections '" + det +
                          "': writing it would destroy an input of this run");
  require_usage_error(
      run_tool("depthmot-track", {"--detections", det, "--out", d.file("o"), "--json-lines", det}),
      "depthmot-track",
      "--json-lines '" + det + "' is also --detections '" + det +
          "': writing it would destroy an input of this run");
  require_usage_error(
      run_tool("depthmot-eval", {"--gt", gt, "--res", res, "--json", gt}), "depthmot-eval",
      "--json '" + gt + "' is also --gt '" + gt + "': writing it would destroy an input of this run");
  require_usage_error(
      run_tool("depthmot-eval", {"--gt", gt, "--res", res, "--csv", res}), "depthmot-eval",
      "--csv '" + res + "' is also --res '" + res + "': writing it would destroy an input of this run");
  require_usage_error(
      run_tool("depthmot-infer", {"--arch", "fairmot-dla34", "--weights", det, "--image", gt, "--input-size",
                                  "64x64", "--dump", det}),
      "depthmot-infer",
      "--dump '" + det + "' is also --weights '" + det + "': writing it would destroy an input of this run");
  CHECK(fs::file_size(det) == 21);
  CHECK(fs::file_size(gt) == 22);
  CHECK(fs::file_size(res) == 27);

  // depthmot-synth: a non-empty folder only with --overwrite, and only over an earlier synth output.
  const std::vector<std::string> tiny = {"--sequences", "1",     "--frames",  "2",
                                         "--size",      "32x24", "--objects", "2"};
  auto synth = [&](const std::vector<std::string>& args) {
    std::vector<std::string> all = tiny;  // before args: the last value of an option wins
    all.insert(all.end(), args.begin(), args.end());
    return run_tool("depthmot-synth", all);
  };
  const std::string out = d.file("synth");
  REQUIRE(synth({"--out", out}).exit_code == 0);
  require_usage_error(
      synth({"--out", out}), "depthmot-synth",
      "--out " + out + ": folder is not empty; --overwrite replaces the earlier depthmot-synth output in it");
  REQUIRE(synth({"--out", out, "--overwrite", "--frames", "1"}).exit_code == 0);
  int frames = 0;
  for (const auto& e : fs::directory_iterator(fs::path(out) / "sequences" / "synth_0000"))
    frames += e.is_regular_file();
  CHECK(frames == 1);  // the earlier output's second frame is gone, not left beside the new one
  require_usage_error(synth({"--out", d.path.string(), "--overwrite"}), "depthmot-synth",
                      "--out " + d.path.string() +
                          ": holds no depthmot-synth output (no manifest.json); refusing to "
                          "replace it");
  CHECK(fs::exists(det));
}

TEST_CASE("every tool: bad data is exit status 1 with the cause named once", "[tools]") {
  TempDir d("tools_data");
  const std::string junk = d.write("junk.pth", "this is not a checkpoint");
  require_data_error(run_tool("depthmot-inspect", {junk}), "depthmot-inspect", "junk.pth");
  const std::string img = d.write("img.jpg", "not an image");
  require_data_error(run_tool("depthmot-infer", {"--arch", "fairmot-dla34", "--weights", junk, "--image", img,
                                                 "--input-size", "64x64", "--dump", d.file("o.safetensors")}),
                     "depthmot-infer", "junk.pth");
  const std::string det = d.write("det.txt", "1,-1,10,10,20,20,0.9\n2,-1,10,10,x,20,0.9\n");
  require_data_error(run_tool("depthmot-track", {"--detections", det, "--out", d.file("res.txt"), "--quiet"}),
                     "depthmot-track", "det.txt:2");
  const std::string gt = d.write("gt.txt", "1,1,10,10,20,20,1,1,1\n");
  const std::string res = d.write("res.txt", "5,1,10,10,20,20,1,-1,-1,-1\n");
  require_data_error(run_tool("depthmot-eval", {"--gt", gt, "--res", res, "--seq-length", "3"}),
                     "depthmot-eval", "res.txt:1: frame 5 is outside 1..3");
  require_data_error(run_tool("depthmot-synth", {"--out", d.file("synth"), "--ground", img, "--frames", "1"}),
                     "depthmot-synth", "img.jpg");
  const ToolRun failed = run_tool("depthmot-selfcheck", {"--steps", "2", "--target-loss", "1e-9"});
  CHECK(failed.exit_code == 1);
  CHECK_THAT(failed.out, Contains("FAILED"));
}
