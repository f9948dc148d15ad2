// Every binary, run as a process: --help, --version, a usage error and a data error give the documented
// output and exit status (0 success, 1 bad data or a failed run, 2 usage error).
#include <catch2/catch.hpp>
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
  require_usage_error(run_tool("depthmot-train", {"--data", ".", "--out", "x", "--arch", "fairmot-dla34"}),
                      "depthmot-train",
                      "[run_training] expected --no-depth with fairmot-dla34 (it has no depth decoder)");
  TempDir d("tools_usage");
  const std::string img = d.write("img.jpg", "not an image");
  require_usage_error(
      run_tool("depthmot-infer", {"--arch", "fairmot-dla34", "--weights", img, "--image", img, "--input-size",
                                  "100x60", "--dump", d.file("o.safetensors")}),
      "depthmot-infer", "--input-size: expected WxH with multiples of 32 in [32, 8192], got '100x60'");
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
