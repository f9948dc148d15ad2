// Crash-safe training through the depthmot-train binary: SIGKILL at random moments followed by resumes ends
// in the weights of an uninterrupted run, and a checkpoint write that hits a file-size limit fails clearly
// with the previous checkpoint intact.
#include <catch2/catch.hpp>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "core/io/safetensors.h"
#include "tests/fixtures.h"
#include "tests/train_fixtures.h"
#include "train/checkpoint.h"

using namespace depthmot;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {

// FairMOT (the smaller network: 81 MB of weights, 157 MB of training state) on the tiny dataset, a checkpoint
// after every step, 4 epochs of 2 steps; fixed seed and threads.
std::vector<std::string> train_args(const std::string& data, const std::string& out) {
  return {"--data",     data,
          "--out",      out,
          "--arch",     "fairmot-dla34",
          "--no-depth", "--input-size",
          "128x96",     "--batch-size",
          "1",          "--workers",
          "1",          "--epochs",
          "4",          "--seed",
          "9",          "--lr",
          "1e-3",       "--threads",
          "2",          "--checkpoint-every",
          "1",          "--quiet"};
}

using TensorMap = std::map<std::string, core::Tensor>;

TensorMap load(const std::string& path, std::map<std::string, std::string>* meta = nullptr) {
  return core::io::load_safetensors(path, meta);
}

// Bitwise equality of two files' tensors (names, shapes and every element).
bool same_tensors(const TensorMap& a, const TensorMap& b) {
  if (a.size() != b.size()) return false;
  for (const auto& [k, t] : a) {
    const auto it = b.find(k);
    if (it == b.end() || it->second.sizes() != t.sizes() || it->second.dtype() != t.dtype()) return false;
    const size_t bytes = size_t(t.numel()) * core::dtype_size(t.dtype());
    if (std::memcmp(t.raw_data(), it->second.raw_data(), bytes) != 0) return false;
  }
  return true;
}

std::string token(const std::string& path) {
  if (!fs::exists(path)) return "";
  const auto m = core::io::load_safetensors_metadata(path);
  return m.count("run_token") ? m.at("run_token") : "";
}

// The step of the complete pair in `dir` (the training state whose token the weights carry), or -1.
int64_t complete_step(const std::string& dir) {
  const std::string w = token(train::weights_path(dir, "last"));
  for (const std::string& s :
       {train::train_state_path(dir, "last"), train::previous_train_state_path(dir, "last")})
    if (!w.empty() && token(s) == w) return std::stoll(core::io::load_safetensors_metadata(s).at("step"));
  return -1;
}

// Whether a save was under way when the process died: a kept previous state, a state of another save than
// the weights, or a temporary.
bool interrupted_save(const std::string& dir) {
  if (fs::exists(train::previous_train_state_path(dir, "last"))) return true;
  if (token(train::train_state_path(dir, "last")) != token(train::weights_path(dir, "last"))) return true;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp.") != std::string::npos) return true;
  return false;
}

}  // namespace

TEST_CASE(
    "depthmot-train killed at 20 random moments resumes each time from the last complete checkpoint "
    "and ends in the uninterrupted run's weights",
    "[trainer][crash]") {
  testing::TempDir d("train_crash");
  const std::string data = testing::tiny_synth_dataset(d);

  const testing::ToolRun ref = testing::run_tool("depthmot-train", train_args(data, d.file("ref")));
  INFO(ref.err);
  REQUIRE(ref.exit_code == 0);
  const std::string ref_dir = d.file("ref/checkpoints"), dir = d.file("run/checkpoints");
  const std::vector<std::string> ref_log = testing::lines_of(d.file("ref/log.csv"));

  // A run that ends is compared with the uninterrupted one: weights, training state and step log.
  auto check_against_reference = [&] {
    std::map<std::string, std::string> ref_meta, run_meta;
    CHECK(same_tensors(load(train::weights_path(dir, "last"), &run_meta),
                       load(train::weights_path(ref_dir, "last"), &ref_meta)));
    CHECK(run_meta.at("step") == ref_meta.at("step"));
    CHECK(same_tensors(load(train::train_state_path(dir, "last")),
                       load(train::train_state_path(ref_dir, "last"))));
    // Nothing is left behind: no kept state, no temporaries of the killed processes.
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string f = e.path().filename().string();
      CHECK((f == "last.safetensors" || f == "last.train.safetensors"));
    }
    // Each step logged once, in order, with the uninterrupted run's values: step, epoch, total, hm, wh,
    // reg (the columns before the timing ones).
    const std::vector<std::string> run_log = testing::lines_of(d.file("run/log.csv"));
    REQUIRE(run_log.size() == ref_log.size());
    auto head = [](const std::string& l) {
      size_t at = 0;
      for (int c = 0; c < 6; ++c) at = l.find(',', at) + 1;
      return l.substr(0, at);
    };
    for (size_t i = 0; i < ref_log.size(); ++i) CHECK(head(run_log[i]) == head(ref_log[i]));
  };

  // Half the kills fall at a moment uniform over the first half of an uninterrupted run's time (start-up,
  // steps, saves), the other half a few milliseconds into one of the process's first saves, the moment
  // that matters most. A run that ends before its kill is compared, and the next kills go to a fresh run.
  std::mt19937_64 rng(20261224);
  std::uniform_real_distribution<double> moment(0, 0.5 * ref.ms), into_save(0, 40);
  int kills = 0, mid_save = 0, resumes = 0, finished = 0;
  for (int run = 0; run < 200; ++run) {
    std::vector<std::string> args = train_args(data, d.file("run"));
    const bool resume = fs::exists(train::weights_path(dir, "last"));
    const int64_t expected = resume ? complete_step(dir) : -1;
    if (resume) {
      REQUIRE(expected >= 0);  // the weights on disk always have their training state
      args.insert(args.end(), {"--resume", d.file("run")});
    }
    testing::ToolRunOptions opt;
    if (kills < 20 && kills % 2 == 0) {
      opt.kill_after_ms = moment(rng);
    } else if (kills < 20) {
      // Into this process's first, second, third or fourth save (the starts of saves counted).
      const int nth = std::uniform_int_distribution<int>(1, 4)(rng);
      opt.kill_when = [&, nth, saves = 0, saving = false]() mutable {
        const bool now = fs::exists(dir) && interrupted_save(dir);
        saves += now && !saving;
        saving = now;
        return saves >= nth;
      };
      opt.kill_delay_ms = into_save(rng);
    }
    const testing::ToolRun r = testing::run_tool("depthmot-train", args, opt);
    INFO("run " << run << ": " << r.err);
    // A resume names the step it continues from, which is the last complete checkpoint's.
    if (r.err.find("resuming") != std::string::npos) {
      ++resumes;
      CHECK_THAT(r.err, Contains("at step " + std::to_string(expected) + " "));
    }
    if (r.killed) {
      ++kills;
      if (fs::exists(dir) && interrupted_save(dir)) ++mid_save;
      continue;
    }
    REQUIRE(r.exit_code == 0);
    ++finished;
    check_against_reference();
    if (kills >= 20) break;
    fs::remove_all(d.file("run"));
  }
  INFO(kills << " kills, " << mid_save << " of them during a save, " << resumes << " resumes, " << finished
             << " runs to the end");
  REQUIRE(kills == 20);
  CHECK(mid_save >= 5);  // the hard moments were hit
  CHECK(resumes >= 5);
}

TEST_CASE(
    "depthmot-train: a checkpoint write past the file-size limit fails clearly, the previous one intact",
    "[trainer][crash]") {
  testing::TempDir d("train_full");
  const std::string data = testing::tiny_synth_dataset(d);
  std::vector<std::string> args = train_args(data, d.file("run"));
  args.insert(args.end(), {"--max-steps", "1"});
  REQUIRE(testing::run_tool("depthmot-train", args).exit_code == 0);
  const std::string dir = d.file("run/checkpoints");
  const TensorMap weights = load(train::weights_path(dir, "last"));
  const TensorMap state = load(train::train_state_path(dir, "last"));

  // The training state (157 MB) no longer fits; the weights (81 MB) and the logs would.
  args = train_args(data, d.file("run"));
  args.insert(args.end(), {"--resume", d.file("run"), "--max-steps", "3"});
  testing::ToolRunOptions limit;
  limit.file_size_limit = 100u << 20;
  const testing::ToolRun full = testing::run_tool("depthmot-train", args, limit);
  INFO(full.err);
  CHECK(full.exit_code == 1);
  CHECK_THAT(full.err,
             Contains("cannot write the checkpoint") && Contains("last.train.safetensors") &&
                 Contains("File too large") &&
                 Contains("the previous checkpoint " + train::weights_path(dir, "last") + " is intact"));
  CHECK(same_tensors(load(train::weights_path(dir, "last")), weights));
  CHECK(same_tensors(load(train::train_state_path(dir, "last")), state));
  CHECK(complete_step(dir) == 1);
  for (const auto& e : fs::directory_iterator(dir))
    CHECK(e.path().filename().string().find(".tmp.") == std::string::npos);

  // With room again the run continues from that checkpoint.
  const testing::ToolRun again = testing::run_tool("depthmot-train", args);
  INFO(again.err);
  CHECK(again.exit_code == 0);
  CHECK_THAT(again.err, Contains("at step 1 "));
  CHECK(complete_step(dir) == 3);
}
