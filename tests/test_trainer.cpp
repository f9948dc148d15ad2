// depthmot-train's loop on a tiny synthetic dataset: losses go through the whole DepthMOT objective, the run
// folder holds what the header promises, and a resumed run continues exactly.
#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/autograd/anomaly.h"
#include "core/autograd/grad_mode.h"
#include "core/io/safetensors.h"
#include "core/random.h"
#include "depth/models.h"
#include "nn/layers.h"
#include "tests/fixtures.h"
#include "tests/train_fixtures.h"
#include "train/checkpoint.h"
#include "train/ema.h"
#include "train/trainer.h"

using namespace depthmot;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {

std::string tiny_dataset(const testing::TempDir& d) {
  return testing::tiny_synth_dataset(d);
}

train::TrainOptions tiny_run(const std::string& data, const std::string& out) {
  return testing::tiny_train_options(data, out);
}

int lines_of(const std::string& path) {
  return int(testing::lines_of(path).size());
}

}  // namespace

TEST_CASE("depthmot-train's loop: DepthMOT steps, run folder, exact resume", "[trainer]") {
  testing::TempDir d("trainer");
  const std::string data = tiny_dataset(d);

  train::TrainOptions a = tiny_run(data, d.file("a"));
  a.max_steps = 3;  // into the second epoch
  const train::TrainResult ra = train::run_training(a);
  REQUIRE(ra.end == train::TrainEnd::kStepBudget);
  REQUIRE(ra.losses.size() == 3);
  for (double l : ra.losses) CHECK(std::isfinite(l));
  CHECK(lines_of(d.file("a/log.csv")) == 4);  // header + 3 steps
  CHECK(fs::exists(d.file("a/config.json")));
  CHECK(fs::exists(d.file("a/loss_curves.png")));
  bool events = false;
  for (const auto& e : fs::directory_iterator(d.file("a/tensorboard")))
    events |= e.path().filename().string().rfind("events.out.tfevents.", 0) == 0;
  CHECK(events);
  // The weights load strictly where users load them.
  depth::Model m = depth::make_model("depthmot-dla34", 2);
  CHECK_THAT(depth::load_weights(m, train::weights_path(d.file("a/checkpoints"), "last")),
             Contains("loaded"));

  // One step, stop mid-epoch, resume to three: the same losses step for step.
  train::TrainOptions b = tiny_run(data, d.file("b"));
  b.max_steps = 1;
  const train::TrainResult rb1 = train::run_training(b);
  REQUIRE(rb1.losses.size() == 1);
  b.resume = d.file("b");
  b.max_steps = 3;
  const train::TrainResult rb2 = train::run_training(b);
  REQUIRE(rb2.losses.size() == 2);
  CHECK(rb2.steps == 3);
  CHECK(rb1.losses[0] == ra.losses[0]);
  for (size_t i = 0; i < 2; ++i) CHECK(rb2.losses[i] == ra.losses[i + 1]);
  CHECK(lines_of(d.file("b/log.csv")) == 4);  // appended on resume, one header

  // A stop request writes a checkpoint and says why.
  std::atomic<int> stop{15};
  train::TrainOptions c = tiny_run(data, d.file("c"));
  const train::TrainResult rc = train::run_training(c, &stop);
  CHECK(rc.end == train::TrainEnd::kSignal);
  CHECK(rc.signal == 15);
  CHECK(fs::exists(train::weights_path(d.file("c/checkpoints"), "last")));

  c.lr_step = "x";
  CHECK_THROWS_AS(train::check_train_options(c), std::invalid_argument);
  c.lr_step = "20";
  c.frame_gap = 0;
  CHECK_THROWS_WITH(train::check_train_options(c), Contains("--frame-gap"));
}

TEST_CASE("a trained checkpoint runs in depthmot-track, -infer and -inspect with only --arch",
          "[trainer][tools]") {
  testing::TempDir d("trainer_tools");
  const std::string data = tiny_dataset(d);
  train::TrainOptions o = tiny_run(data, d.file("run"));
  o.max_steps = 1;
  train::run_training(o);
  const std::string ckpt = train::weights_path(d.file("run/checkpoints"), "last");
  const testing::ToolRun inspect = testing::run_tool("depthmot-inspect", {ckpt, "--arch", "depthmot-dla34"});
  CHECK(inspect.exit_code == 0);
  CHECK_THAT(inspect.out, Contains("a strict load succeeds"));
  const std::string seq = data + "/sequences/synth_0000";
  const testing::ToolRun track =
      testing::run_tool("depthmot-track", {seq, "--weights", ckpt, "--arch", "depthmot-dla34", "--input-size",
                                           "128x96", "--out", d.file("res.txt"), "--quiet"});
  INFO(track.err);
  CHECK(track.exit_code == 0);
  CHECK(fs::exists(d.file("res.txt")));
  const testing::ToolRun infer = testing::run_tool(
      "depthmot-infer", {"--arch", "depthmot-dla34", "--weights", ckpt, "--image", seq + "/0000001.jpg",
                         "--input-size", "128x96", "--dump", d.file("out.safetensors")});
  INFO(infer.err);
  CHECK(infer.exit_code == 0);
  CHECK(core::io::load_safetensors(d.file("out.safetensors")).at("hm").size(1) == 2);
}

TEST_CASE("depthmot-train stops on a non-finite loss, naming the step, the terms and the checkpoint",
          "[trainer]") {
  testing::TempDir d("trainer_nan");
  const std::string data = tiny_dataset(d);
  train::TrainOptions o = tiny_run(data, d.file("run"));
  o.max_steps = 1;
  train::run_training(o);  // a good checkpoint first
  // The uncertainty weight s_det of the saved training state turns NaN: the resumed run's next loss is NaN.
  const std::string dir = d.file("run/checkpoints");
  const std::string state_path = train::train_state_path(dir, "last");
  std::map<std::string, std::string> meta;
  auto state = core::io::load_safetensors(state_path, &meta);
  state.at("extra.s_det") = core::full({1}, NAN);
  core::io::save_safetensors(state_path, state, meta);
  const auto weights_before = core::io::load_safetensors(train::weights_path(dir, "last"));
  o.resume = d.file("run");
  o.max_steps = 3;
  CHECK_THROWS_WITH(train::run_training(o),
                    Contains("non-finite loss at step 2 (total nan") &&
                        Contains("the last checkpoint, " + train::weights_path(dir, "last") + ", is intact"));
  const auto weights_after = core::io::load_safetensors(train::weights_path(dir, "last"));
  CHECK(weights_after.at("hm.2.bias").to_vector<float>() ==
        weights_before.at("hm.2.bias").to_vector<float>());
  // --detect-anomaly names the first op that met the NaN (the uncertainty weight, a leaf, already NaN).
  o.detect_anomaly = true;
  CHECK_THROWS_WITH(train::run_training(o), Contains("[detect_anomaly] forward: ") &&
                                                Contains("but its input 0 was already non-finite"));
  CHECK_FALSE(core::anomaly_detection_enabled());
  o.detect_anomaly = false;

  // A fresh run into a folder that holds a run is refused: its logs and checkpoints stay.
  train::TrainOptions fresh = tiny_run(data, d.file("run"));
  CHECK_THROWS_WITH(train::run_training(fresh), Contains("already holds a run") && Contains("--resume"));
}

TEST_CASE("depthmot-train --reid trains the ID head and classifier, resumes exactly and tracks",
          "[trainer]") {
  testing::TempDir d("trainer_reid");
  const std::string data = tiny_dataset(d);
  train::TrainOptions a = tiny_run(data, d.file("a"));
  a.objective.reid = true;
  a.reid_dim = 16;
  a.max_steps = 3;
  const train::TrainResult ra = train::run_training(a);
  REQUIRE(ra.losses.size() == 3);
  // The ID loss is logged; the head is in the weights, the classifier (nID x 16) in the training state.
  std::ifstream log(d.file("a/log.csv"));
  std::string header, row;
  std::getline(log, header);
  std::getline(log, row);
  CHECK(header.find(",id,") != std::string::npos);
  CHECK(row.find(",nan,") == std::string::npos);
  const auto weights = core::io::load_safetensors(ra.checkpoint);
  CHECK(weights.at("id.2.weight").size(0) == 16);
  const auto state = core::io::load_safetensors(train::train_state_path(d.file("a/checkpoints"), "last"));
  CHECK(state.at("extra.classifier.weight").size(1) == 16);
  CHECK(state.at("extra.classifier.weight").size(0) >= 3);
  CHECK(state.count("extra.s_id") == 1);

  train::TrainOptions b = tiny_run(data, d.file("b"));
  b.objective.reid = true;
  b.reid_dim = 16;
  b.max_steps = 1;
  const train::TrainResult rb1 = train::run_training(b);
  b.resume = d.file("b");
  b.max_steps = 3;
  const train::TrainResult rb2 = train::run_training(b);
  REQUIRE(rb2.losses.size() == 2);
  CHECK(rb1.losses[0] == ra.losses[0]);
  for (size_t i = 0; i < 2; ++i) CHECK(rb2.losses[i] == ra.losses[i + 1]);
  // A run trained without --reid is not continued as a --reid run: its weights lack the ID head.
  train::TrainOptions plain = tiny_run(data, d.file("c"));
  plain.max_steps = 1;
  train::run_training(plain);
  plain.resume = d.file("c");
  plain.objective.reid = true;
  plain.max_steps = 2;
  CHECK_THROWS_WITH(train::run_training(plain), Contains("id.2.weight"));

  // The checkpoint with its ID head loads with only --arch.
  const testing::ToolRun track = testing::run_tool(
      "depthmot-track", {data + "/sequences/synth_0000", "--weights", ra.checkpoint, "--arch",
                         "depthmot-dla34", "--input-size", "128x96", "--out", d.file("res.txt"), "--quiet"});
  INFO(track.err);
  CHECK(track.exit_code == 0);
}

TEST_CASE("depthmot-train reads FairMOT's JDE layout (data config, lists, labels_with_ids)", "[trainer]") {
  testing::TempDir d("trainer_jde");
  const std::string data = tiny_dataset(d);
  // The synthetic sequence as FairMOT's gen_labels would write it: images/, labels_with_ids/ (class id cx
  // cy w h, normalised), a list file and the data config.
  const int W = 256, H = 192;
  std::map<int, std::string> labels;
  std::ifstream ann(data + "/annotations/synth_0000.txt");
  for (std::string line; std::getline(ann, line);) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) v.push_back(std::stod(c));
    if (v[6] == 0) continue;
    char buf[128];
    std::snprintf(buf, sizeof buf, "0 %d %.6f %.6f %.6f %.6f\n", int(v[1]), (v[2] + v[4] / 2) / W,
                  (v[3] + v[5] / 2) / H, v[4] / W, v[5] / H);
    labels[int(v[0])] += buf;
  }
  std::string list;
  for (int f = 1; f <= 4; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "%07d", f);
    const std::string rel = std::string("synth/images/seq/") + name + ".jpg";
    fs::create_directories(d.file("jde/synth/images/seq"));
    fs::copy_file(data + "/sequences/synth_0000/" + name + ".jpg", d.file("jde/" + rel));
    d.write(std::string("jde/synth/labels_with_ids/seq/") + name + ".txt", labels[f]);
    list += rel + "\n";
  }
  d.write("jde/synth.train", list);
  const std::string cfg =
      d.write("jde/data.json", "{\"root\": \".\", \"train\": {\"synth\": \"synth.train\"}}");

  train::TrainOptions o = tiny_run(cfg, d.file("run"));
  o.layout = "jde";
  o.max_steps = 2;
  const train::TrainResult r = train::run_training(o);
  REQUIRE(r.losses.size() == 2);
  for (double l : r.losses) CHECK(std::isfinite(l));

  o.out = d.file("run2");
  o.split = "val";  // not in the config
  CHECK_THROWS_WITH(train::run_training(o), Contains("val"));
  o.layout = "visdrone";
  CHECK_THROWS_WITH(train::check_train_options(o), Contains("--split only with"));
}

TEST_CASE("an average of the weights: TensorFlow's warm-up, swapped in place, integer buffers copied",
          "[trainer][ema]") {
  nn::Sequential m;
  nn::Linear& lin = *m.push_back(std::make_shared<nn::Linear>(3, 2));
  nn::BatchNorm2d& bn = *m.push_back(std::make_shared<nn::BatchNorm2d>(2));
  train::WeightAverage avg(m, 0.9);
  CHECK(avg.decay_at(1) == Approx(2.0 / 11.0));
  CHECK(avg.decay_at(80) == Approx(81.0 / 90.0));
  CHECK(avg.decay_at(1000) == 0.9);  // the decay once the warm-up is past it
  std::vector<double> ref = lin.weight.to_vector<double>();
  core::Generator gen(5);
  for (int64_t n = 1; n <= 4; ++n) {
    {
      core::NoGradGuard g;
      lin.weight.copy_(core::randn(lin.weight.sizes(), core::DType::Float32, &gen));
      bn.num_batches_tracked.add_(core::scalar_tensor(1.0, core::DType::Int64));
    }
    avg.update(n);
    const std::vector<double> w = lin.weight.to_vector<double>();
    const double d = avg.decay_at(n);
    for (size_t i = 0; i < ref.size(); ++i) ref[i] = d * ref[i] + (1 - d) * w[i];
  }
  const std::map<std::string, core::Tensor> held = avg.held();
  const std::vector<double> got = held.at("0.weight").to_vector<double>();
  for (size_t i = 0; i < ref.size(); ++i) CHECK(got[i] == Approx(ref[i]).epsilon(1e-5));
  CHECK(held.at("1.num_batches_tracked").item() == 4);
  for (double v : held.at("1.running_var").to_vector<double>()) CHECK(v == Approx(1.0));  // average of ones

  // swap() puts the average in the model and the weights in held(); twice restores both bitwise.
  const std::vector<float> weights = lin.weight.to_vector<float>();
  const std::vector<float> average = held.at("0.weight").to_vector<float>();
  avg.swap();
  CHECK(lin.weight.to_vector<float>() == average);
  CHECK(avg.held().at("0.weight").to_vector<float>() == weights);
  avg.swap();
  CHECK(lin.weight.to_vector<float>() == weights);
  CHECK(avg.held().at("0.weight").to_vector<float>() == average);
  CHECK_THROWS_WITH(train::WeightAverage(m, 1.0), Contains("[ema] expected a decay in (0, 1)"));
}

TEST_CASE("depthmot-train --ema: checkpoints hold the average, and a resume continues exactly",
          "[trainer][ema]") {
  testing::TempDir d("trainer_ema");
  const std::string data = tiny_dataset(d);
  train::TrainOptions a = tiny_run(data, d.file("a"));
  a.ema = 0.99;
  a.max_steps = 3;
  const train::TrainResult ra = train::run_training(a);
  REQUIRE(ra.losses.size() == 3);
  const std::string ckpt = d.file("a/checkpoints");
  const auto weights = core::io::load_safetensors(train::weights_path(ckpt, "last"));
  const auto state = core::io::load_safetensors(train::train_state_path(ckpt, "last"));
  // The weights file holds the average, the training state the trained weights: after 3 steps they differ.
  const std::string key = "base.base_layer.0.weight";
  REQUIRE(weights.count(key));
  REQUIRE(state.count("extra.ema_live." + key));
  CHECK(weights.at(key).to_vector<float>() != state.at("extra.ema_live." + key).to_vector<float>());

  // One step, stop, resume to three: the same losses, average and trained weights.
  train::TrainOptions b = tiny_run(data, d.file("b"));
  b.ema = 0.99;
  b.max_steps = 1;
  REQUIRE(train::run_training(b).losses.size() == 1);
  b.resume = d.file("b");
  b.max_steps = 3;
  const train::TrainResult rb = train::run_training(b);
  REQUIRE(rb.losses.size() == 2);
  for (size_t i = 0; i < 2; ++i) CHECK(rb.losses[i] == ra.losses[i + 1]);
  const auto weights_b = core::io::load_safetensors(train::weights_path(d.file("b/checkpoints"), "last"));
  const auto state_b = core::io::load_safetensors(train::train_state_path(d.file("b/checkpoints"), "last"));
  for (const auto& [name, t] : weights) {
    CHECK(weights_b.at(name).to_vector<double>() == t.to_vector<double>());
    CHECK(state_b.at("extra.ema_live." + name).to_vector<double>() ==
          state.at("extra.ema_live." + name).to_vector<double>());
  }
  a.ema = 1;
  CHECK_THROWS_WITH(train::check_train_options(a), Contains("--ema in [0, 1)"));
}

TEST_CASE("depthmot-train --affine: FairMOT's random affine in detection-only runs, refused with depth",
          "[trainer]") {
  testing::TempDir d("trainer_affine");
  const std::string data = tiny_dataset(d);
  auto detection_run = [&](const std::string& out, bool affine) {
    train::TrainOptions o = tiny_run(data, d.file(out));
    o.arch = "fairmot-dla34";
    o.objective.depth = false;
    o.affine = affine;
    o.max_steps = 2;
    return train::run_training(o);
  };
  const train::TrainResult plain = detection_run("plain", false);
  const train::TrainResult warped = detection_run("warped", true);
  REQUIRE(plain.losses.size() == 2);
  REQUIRE(warped.losses.size() == 2);
  for (size_t i = 0; i < 2; ++i) {
    CHECK(std::isfinite(warped.losses[i]));
    CHECK(warped.losses[i] != plain.losses[i]);  // same weights and frames, other pixels and boxes
  }
  train::TrainOptions depth = tiny_run(data, d.file("depth"));
  depth.affine = true;
  CHECK_THROWS_WITH(train::check_train_options(depth), Contains("--affine with --no-depth"));
}

TEST_CASE("depthmot-train --appearance: contrast, grayscale and blur reach the samples, also with depth",
          "[trainer]") {
  testing::TempDir d("trainer_appearance");
  const std::string data = tiny_dataset(d);
  auto run = [&](const std::string& out, double appearance) {
    train::TrainOptions o = tiny_run(data, d.file(out));
    o.appearance = appearance;
    o.max_steps = 2;
    return train::run_training(o);
  };
  const train::TrainResult plain = run("plain", 0);
  const train::TrainResult changed = run("changed", 1);
  REQUIRE(plain.losses.size() == 2);
  REQUIRE(changed.losses.size() == 2);
  for (size_t i = 0; i < 2; ++i) {
    CHECK(std::isfinite(changed.losses[i]));
    CHECK(changed.losses[i] != plain.losses[i]);
  }
  train::TrainOptions bad = tiny_run(data, d.file("bad"));
  bad.appearance = 1.5;
  CHECK_THROWS_WITH(train::check_train_options(bad), Contains("--appearance in [0, 1]"));
}

TEST_CASE("depthmot-train --extra-data: a second dataset's sequences join every epoch", "[trainer]") {
  testing::TempDir d("trainer_extra");
  const std::string data = testing::tiny_synth_dataset(d, 2);  // synth_0000, synth_0001
  train::synth::SynthOptions s;                                // another root with its own synth_0000
  s.out = d.file("extra"), s.seed = 5, s.sequences = 1, s.frames = 4, s.width = 256, s.height = 192;
  s.objects = 12;
  train::synth::write_synth_dataset(s);
  auto run = [&](const std::string& out, const std::string& extra) {
    train::TrainOptions o = tiny_run(data, d.file(out));
    o.sequences = {"synth_0001"};
    o.extra_data = extra;
    o.epochs = 1;
    o.arch = "fairmot-dla34", o.objective.depth = false;  // detection only: what mixing is for, and faster
    return train::run_training(o);
  };
  const train::TrainResult alone = run("alone", "");
  const train::TrainResult mixed = run("mixed", s.out);
  CHECK(alone.losses.size() == 2);  // 4 frames: centres 2 and 3; batch 1
  REQUIRE(mixed.losses.size() == 4);
  for (double l : mixed.losses) CHECK(std::isfinite(l));
  // --frames applies to the extra sequences too: frames 1-3 leave one centre in each.
  train::TrainOptions f = tiny_run(data, d.file("frames"));
  f.sequences = {"synth_0001"}, f.extra_data = s.out, f.epochs = 1, f.frames = "1-3";
  f.arch = "fairmot-dla34", f.objective.depth = false;
  CHECK(train::run_training(f).losses.size() == 2);

  train::TrainOptions clash = tiny_run(data, d.file("clash"));
  clash.extra_data = s.out;  // synth_0000 in both roots
  CHECK_THROWS_WITH(train::run_training(clash),
                    Contains("named apart from --data's, got 'synth_0000' in both"));
  train::TrainOptions bad = tiny_run(data, d.file("bad"));
  bad.extra_data = s.out, bad.extra_layout = "jde";
  CHECK_THROWS_WITH(train::check_train_options(bad), Contains("--extra-layout of visdrone, uavdt or mot"));
}
