// Validation during training: the trainer's schedule, val.csv and the best checkpoint (with a scripted
// validator), and the real validator of depthmot-train (apps/pipeline/validate.h) on a tiny synthetic
// dataset: tracking, scores, depth and pose errors, depth pictures, and the saved detections it can reuse.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "apps/pipeline/track_io.h"
#include "apps/pipeline/track_options.h"
#include "apps/pipeline/tracking.h"
#include "apps/pipeline/validate.h"
#include "core/io/safetensors.h"
#include "tests/fixtures.h"
#include "tests/train_fixtures.h"
#include "tracker/eval/protocols.h"
#include "train/checkpoint.h"
#include "train/trainer.h"

using namespace depthmot;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {

// Two sequences: training on synth_0000, validation on synth_0001.
std::string tiny_dataset(const testing::TempDir& d) {
  return testing::tiny_synth_dataset(d, 2);
}

train::TrainOptions tiny_run(const std::string& data, const std::string& out) {
  train::TrainOptions o = testing::tiny_train_options(data, out);
  o.sequences = {"synth_0000"};
  return o;
}

using testing::lines_of;

int64_t checkpoint_step(const std::string& weights) {
  std::map<std::string, std::string> meta;
  core::io::load_safetensors(weights, &meta);
  return std::stoll(meta.at("step"));
}

}  // namespace

TEST_CASE("depthmot-train validates on schedule and keeps the best checkpoint, also across a resume",
          "[trainer][validation]") {
  testing::TempDir d("validation_loop");
  const std::string data = tiny_dataset(d);
  const std::vector<double> scores = {0.2, 0.5, 0.3, 0.4};
  size_t calls = 0;
  std::vector<bool> weights_existed;
  train::Validator validator = [&](const std::string& weights) {
    weights_existed.push_back(fs::exists(weights));
    const double s = scores.at(calls++);
    return std::vector<std::pair<std::string, double>>{{"HOTA", s}, {"depth_abs_rel", 1 - s}};
  };

  // Every step, stopped after two: validations at steps 1 and 2; step 2 is the best.
  train::TrainOptions o = tiny_run(data, d.file("run"));
  o.val_every_steps = 1;
  o.max_steps = 2;
  const train::TrainResult r1 = train::run_training(o, nullptr, validator);
  CHECK(calls == 2);  // the end of the run (step 2) was validated already
  CHECK(r1.best_score == 0.5);
  REQUIRE(r1.best == train::weights_path(d.file("run/checkpoints"), "best"));
  CHECK(checkpoint_step(r1.best) == 2);
  CHECK(r1.last_validation.at(1).second == Approx(0.5));

  // Resumed to the end: 0.3 and 0.4 do not beat 0.5 (known from the checkpoint), best stays at step 2.
  o.resume = d.file("run");
  o.max_steps = 0;
  const train::TrainResult r2 = train::run_training(o, nullptr, validator);
  CHECK(calls == 4);
  CHECK(r2.best_score == 0.5);
  CHECK(checkpoint_step(r2.best) == 2);
  for (bool e : weights_existed) CHECK(e);
  const std::vector<std::string> csv = lines_of(d.file("run/val.csv"));
  REQUIRE(csv.size() == 5);
  CHECK(csv[0] == "step,epoch,train_minutes,HOTA,depth_abs_rel");
  CHECK(csv[2].rfind("2,0,", 0) == 0);  // the last step of epoch 0
  CHECK(csv[4].rfind("4,1,", 0) == 0);
  CHECK(fs::exists(d.file("run/val_curves.png")));

  // By epoch: the ends of epochs 1 and 2 (the last one is also the end of the run).
  calls = 0;
  train::TrainOptions e = tiny_run(data, d.file("epochs"));
  e.val_every = 1;
  train::run_training(e, nullptr, validator);
  CHECK(calls == 2);
  CHECK(lines_of(d.file("epochs/val.csv")).size() == 3);

  e.val_every = -1;
  CHECK_THROWS_WITH(train::check_train_options(e), Contains("--val-every"));
}

TEST_CASE("the validator tracks held-out sequences, scores them and draws the depth",
          "[validation][pipeline]") {
  testing::TempDir d("validation_pipeline");
  const std::string data = tiny_dataset(d);
  train::TrainOptions o = tiny_run(data, d.file("run"));
  o.max_steps = 1;
  const train::TrainResult r = train::run_training(o);

  pipeline::ValidationSetup s;
  s.root = data;
  s.sequences = {"synth_0001"};
  s.arch = "depthmot-dla34";
  s.input_w = 128;
  s.input_h = 96;
  s.depth_stride = 1;
  s.results_dir = d.file("val/results");
  s.depth_images_dir = d.file("val/depth");
  const pipeline::ValidationScores v = pipeline::validate_checkpoint(r.checkpoint, s);
  CHECK(v.hota >= 0);
  CHECK(v.hota <= 1);
  CHECK(v.idf1 >= 0);
  CHECK(v.idf1 <= 1);
  CHECK(std::isfinite(v.depth_abs_rel));
  CHECK(v.depth_a1 >= 0);
  CHECK(v.depth_a1 <= 1);
  CHECK(std::isfinite(v.depth_abs_rel_flat));
  CHECK(std::isfinite(v.pose_ate));
  CHECK(v.named().front().first == "HOTA");
  CHECK(fs::exists(d.file("val/depth/synth_0001_1.png")));

  // The scores are those depthmot-eval gives for the result file it wrote.
  const std::string res = d.file("val/results/synth_0001.txt");
  const tracker::eval::EvalReport rep = tracker::eval::evaluate_sequences(
      {tracker::eval::sequence_files(data + "/annotations/synth_0001.txt", res,
                                     tracker::eval::EvalProtocol::kVisDrone, "synth_0001")},
      {.protocol = tracker::eval::EvalProtocol::kVisDrone});
  CHECK(tracker::eval::summary_fields(rep.blocks.at(0).rows.back().second).at("HOTA") == v.hota);

  // Each sequence is tracked with the setup's tracker (at its defaults) on the setup's frames.
  CHECK(pipeline::validation_track_options(r.checkpoint, s, "synth_0001").tracker ==
        pipeline::TrackerKind::kByteTrack);
  s.tracker = pipeline::TrackerKind::kDepthMot;
  s.frames = core::parse_sequence_frame_ranges("synth_0001:2-5");
  const pipeline::TrackOptions t = pipeline::validation_track_options(r.checkpoint, s, "synth_0001");
  CHECK(t.tracker == pipeline::TrackerKind::kDepthMot);
  CHECK(t.frames == "2-5");
  CHECK(pipeline::validation_track_options(r.checkpoint, s, "synth_0000").frames.empty());
  CHECK(t.weights == r.checkpoint);
  CHECK(fs::path(t.input) == fs::path(data) / "sequences" / "synth_0001");
  CHECK(fs::path(t.out) == fs::path(d.file("val/results")) / "synth_0001.txt");
  CHECK(t.arch == "depthmot-dla34");
  CHECK((t.input_w == 128 && t.input_h == 96));

  // Every sequence of the root when none is named; a missing one is named.
  s.sequences = {};
  CHECK(pipeline::validation_sequences(s) == std::vector<std::string>{"synth_0000", "synth_0001"});
  s.sequences = {"synth_0009"};
  CHECK_THROWS_WITH(pipeline::validation_sequences(s), Contains("synth_0009") && Contains("no such"));
  s.layout = "uavdt";
  CHECK_THROWS_AS(pipeline::validation_sequences(s), std::invalid_argument);
}

TEST_CASE("depthmot-track --save-detections writes what tracks the same again from --detections",
          "[pipeline][track]") {
  testing::TempDir d("save_detections");
  const std::string data = tiny_dataset(d);
  train::TrainOptions o = tiny_run(data, d.file("run"));
  o.max_steps = 1;
  const std::string ckpt = train::run_training(o).checkpoint;
  {  // an untrained network scores about sigmoid(-2.19) = 0.1, the detection floor, with boxes near 0
     // wide: lift the scores to about 0.5 and the ltrb sides to 2 cells
    std::map<std::string, std::string> meta;
    auto w = core::io::load_safetensors(ckpt, &meta);
    w.at("hm.2.bias") = core::zeros_like(w.at("hm.2.bias"));
    w.at("wh.2.bias") = core::full(w.at("wh.2.bias").sizes(), 2.0);
    core::io::save_safetensors(ckpt, w, meta);
  }

  pipeline::TrackOptions net;
  net.input = data + "/sequences/synth_0001";
  net.weights = ckpt;
  net.arch = "depthmot-dla34";
  net.input_w = 128;
  net.input_h = 96;
  net.track_thresh = 0.0;  // an untrained network scores low: track whatever it finds
  net.out = d.file("net.txt");
  net.save_detections = d.file("dets.txt");
  net.quiet = true;
  pipeline::run_tracking(net);
  const auto dets = pipeline::read_detections(d.file("dets.txt"), true);
  REQUIRE(!dets.empty());

  pipeline::TrackOptions file = net;
  file.weights.clear();
  file.save_detections.clear();
  file.detections = d.file("dets.txt");
  file.out = d.file("file.txt");
  pipeline::run_tracking(file);
  // Same frames, ids and scores; boxes equal to the results' 2 decimals (the file keeps 4).
  const std::vector<std::string> a = lines_of(d.file("net.txt")), b = lines_of(d.file("file.txt"));
  REQUIRE(a.size() == b.size());
  REQUIRE(!a.empty());
  for (size_t i = 0; i < a.size(); ++i) {
    std::vector<double> x, y;
    std::stringstream sa(a[i]), sb(b[i]);
    for (std::string c; std::getline(sa, c, ',');) x.push_back(std::stod(c));
    for (std::string c; std::getline(sb, c, ',');) y.push_back(std::stod(c));
    REQUIRE(x.size() == y.size());
    CHECK(x[0] == y[0]);
    CHECK(x[1] == y[1]);
    for (size_t k = 2; k < 7; ++k) CHECK(std::abs(x[k] - y[k]) <= 0.0101);
  }

  pipeline::TrackOptions bad = file;
  bad.save_detections = d.file("x.txt");
  CHECK_THROWS_WITH(pipeline::check_track_options(bad), Contains("--save-detections needs the network"));
}

TEST_CASE("depthmot-train refuses validation options that cannot work before any work",
          "[tools][validation]") {
  testing::TempDir d("validation_cli");
  const std::string data = tiny_dataset(d);
  const testing::ToolRun none =
      testing::run_tool("depthmot-train", {"--data", data, "--out", d.file("a"), "--val-every", "1"});
  CHECK(none.exit_code == 2);
  CHECK_THAT(none.err, Contains("--val-every needs validation sequences"));
  const testing::ToolRun overlap = testing::run_tool(
      "depthmot-train", {"--data", data, "--out", d.file("b"), "--val-sequences", "synth_0001"});
  CHECK(overlap.exit_code == 2);
  CHECK_THAT(overlap.err, Contains("need --sequences"));
  const testing::ToolRun same = testing::run_tool(
      "depthmot-train",
      {"--data", data, "--out", d.file("c"), "--sequences", "synth_0001", "--val-sequences", "synth_0001"});
  CHECK(same.exit_code == 2);
  CHECK_THAT(same.err, Contains("'synth_0001' is also a training sequence"));
  // Frames apart on one sequence: 1-3 for training (one triplet), 4 for validation; meeting ranges are
  // refused.
  const testing::ToolRun meet = testing::run_tool(
      "depthmot-train", {"--data", data, "--out", d.file("f"), "--sequences", "synth_0000", "--frames",
                         "synth_0000:1-3", "--val-sequences", "synth_0000", "--val-frames", "3-"});
  CHECK(meet.exit_code == 2);
  CHECK_THAT(meet.err, Contains("'synth_0000' is also a training sequence") &&
                           Contains("training frames 1-3, validation frames 3-"));
  const testing::ToolRun apart = testing::run_tool("depthmot-train", {"--data",
                                                                      data,
                                                                      "--out",
                                                                      d.file("g"),
                                                                      "--sequences",
                                                                      "synth_0000,synth_0001",
                                                                      "--frames",
                                                                      "1-3",
                                                                      "--val-sequences",
                                                                      "synth_0000,synth_0001",
                                                                      "--val-frames",
                                                                      "synth_0000:4-,synth_0001:4-4",
                                                                      "--val-input-size",
                                                                      "160x128",
                                                                      "--input-size",
                                                                      "128x96",
                                                                      "--batch-size",
                                                                      "1",
                                                                      "--max-steps",
                                                                      "1",
                                                                      "--threads",
                                                                      "2",
                                                                      "--quiet"});
  INFO(apart.err);
  CHECK(apart.exit_code == 0);
  const std::vector<std::string> val = lines_of(d.file("g/val.csv"));
  REQUIRE(val.size() == 2);
  CHECK_THAT(val[0], Contains(",HOTA:synth_0000,HOTA:synth_0001"));
  std::string config;
  for (const std::string& line : lines_of(d.file("g/config.json"))) config += line + "\n";
  CHECK_THAT(config, Contains("\"val-input-size\": \"160x128\""));
  // Each sequence was tracked on its validation frames (an untrained network may leave the rows empty:
  // the ranges given to the tracker are checked in "the validator tracks held-out sequences").
  CHECK(fs::exists(d.file("g/val/results/synth_0000.txt")));
  CHECK(fs::exists(d.file("g/val/results/synth_0001.txt")));
  const testing::ToolRun missing = testing::run_tool(
      "depthmot-train", {"--data", data, "--out", d.file("e"), "--val-data", data + "/sequences"});
  CHECK(missing.exit_code == 1);
  CHECK_THAT(missing.err, Contains("no such folder"));
  CHECK(!fs::exists(d.file("e")));
  CHECK(!fs::exists(d.file("a")));
  CHECK(!fs::exists(d.file("b")));
  CHECK(!fs::exists(d.file("c")));
  CHECK(!fs::exists(d.file("f")));
}
