#include <unistd.h>
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include "core/core.h"
#include "core/io/safetensors.h"
#include "nn/layers.h"
#include "tests/fixtures.h"
#include "train/checkpoint.h"

using namespace depthmot;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

// A small model with a parameter and a BatchNorm buffer.
struct Tiny : nn::Module {
  std::shared_ptr<nn::Conv2d> conv;
  std::shared_ptr<nn::BatchNorm2d> bn;
  Tiny() {
    conv = register_module("conv", std::make_shared<nn::Conv2d>(3, 4, 3));
    bn = register_module("bn", std::make_shared<nn::BatchNorm2d>(4));
  }
};

}  // namespace

TEST_CASE("training checkpoints: weights under PyTorch names, the state beside them, round trip",
          "[train-ckpt]") {
  testing::TempDir d("ckpt");
  Tiny a;
  core::Generator gen(3);
  {
    core::NoGradGuard g;
    a.conv->weight.copy_(core::randn(a.conv->weight.sizes(), core::DType::Float32, &gen));
  }
  gen.normal();  // leaves a cached normal in the state
  train::TrainState s;
  s.epoch = 2;
  s.step = 1234;
  s.batch_in_epoch = 17;
  s.best_metric = 0.4375;
  s.rng = gen.state();
  s.config = "{\"lr\": 0.0001}";
  s.optimizer["state.0.exp_avg"] = core::ones({4, 3, 3, 3});
  s.extra["s_det"] = core::full({1}, -1.85);
  const std::string dir = d.file("run/checkpoints");
  train::save_train_checkpoint(dir, "last", a, "tiny", s);

  // The weights file alone is a plain PyTorch-named state_dict.
  std::map<std::string, std::string> meta;
  const auto w = core::io::load_safetensors(train::weights_path(dir, "last"), &meta);
  CHECK(w.count("conv.weight") == 1);
  CHECK(w.count("bn.running_mean") == 1);
  CHECK(w.count("bn.num_batches_tracked") == 1);
  CHECK(w.size() == a.state_dict().size());
  CHECK(meta.at("arch") == "tiny");
  CHECK(meta.at("step") == "1234");

  Tiny b;
  const train::TrainState r = train::load_train_checkpoint(dir, "last", b);
  CHECK(b.conv->weight.to_vector<float>() == a.conv->weight.to_vector<float>());
  CHECK(r.epoch == 2);
  CHECK(r.step == 1234);
  CHECK(r.batch_in_epoch == 17);
  CHECK(r.best_metric == 0.4375);
  CHECK(r.config == s.config);
  CHECK(r.optimizer.at("state.0.exp_avg").sizes() == core::Shape{4, 3, 3, 3});
  CHECK(r.extra.at("s_det").item() == Approx(-1.85));
  // The generator continues with the same numbers, the cached normal included.
  core::Generator resumed;
  resumed.set_state(r.rng);
  CHECK(resumed.normal() == gen.normal());
  CHECK(resumed.next_u64() == gen.next_u64());
  CHECK_THROWS_WITH(resumed.set_state("garbage"), Contains("[Generator::set_state]"));
}

TEST_CASE("training checkpoints: a mismatched pair and a wrong model are refused", "[train-ckpt]") {
  testing::TempDir d("ckpt_bad");
  Tiny a;
  train::TrainState s;
  s.rng = core::Generator(1).state();
  train::save_train_checkpoint(d.path.string(), "last", a, "tiny", s);
  const std::string first_state = d.file("first.train.safetensors");
  fs::copy_file(train::train_state_path(d.path.string(), "last"), first_state);
  s.step = 10;
  train::save_train_checkpoint(d.path.string(), "last", a, "tiny", s);
  // An interrupted save: a training state of one save beside the weights of another.
  fs::copy_file(first_state, train::train_state_path(d.path.string(), "last"),
                fs::copy_options::overwrite_existing);
  Tiny b;
  CHECK_THROWS_WITH(train::load_train_checkpoint(d.path.string(), "last", b),
                    Contains("written by another save"));
  struct Other : nn::Module {
    std::shared_ptr<nn::Conv2d> conv;
    Other() { conv = register_module("conv", std::make_shared<nn::Conv2d>(3, 5, 3)); }
  } other;
  train::save_train_checkpoint(d.path.string(), "last", a, "tiny", s);
  CHECK_THROWS_WITH(train::load_train_checkpoint(d.path.string(), "last", other),
                    Contains("last.safetensors") && Contains("conv.weight"));
  CHECK_THROWS_WITH(train::load_train_checkpoint(d.path.string(), "missing", b),
                    Contains("missing.safetensors"));
}

TEST_CASE("training checkpoints: a save interrupted at any point leaves a pair that loads", "[train-ckpt]") {
  testing::TempDir d("ckpt_crash");
  const std::string dir = d.file("run"), other = d.file("other");
  Tiny a;
  auto save_at = [&](const std::string& where, int64_t step) {
    train::TrainState s;
    s.step = step;
    s.rng = core::Generator(1).state();
    train::save_train_checkpoint(where, "last", a, "tiny", s);
  };
  auto loaded_step = [&] {
    Tiny b;
    return train::load_train_checkpoint(dir, "last", b).step;
  };
  const std::string state = train::train_state_path(dir, "last"),
                    prev = train::previous_train_state_path(dir, "last"),
                    weights = train::weights_path(dir, "last");
  const auto over = fs::copy_options::overwrite_existing;
  save_at(dir, 1);
  save_at(other, 2);  // the files a save of step 2 writes
  CHECK_FALSE(fs::exists(prev));
  // The save of step 2 keeps the state of step 1 first...
  fs::rename(state, prev);
  CHECK(loaded_step() == 1);
  // ... then writes its state ...
  fs::copy_file(train::train_state_path(other, "last"), state, over);
  CHECK(loaded_step() == 1);
  // ... and a later save from here completes, dropping the kept state.
  save_at(dir, 3);
  CHECK(loaded_step() == 3);
  CHECK_FALSE(fs::exists(prev));
  // Killed after its weights but before dropping the kept state: the new pair.
  fs::copy_file(state, prev, over);
  save_at(other, 4);
  fs::copy_file(train::train_state_path(other, "last"), state, over);
  fs::copy_file(train::weights_path(other, "last"), weights, over);
  CHECK(loaded_step() == 4);
  save_at(dir, 5);
  CHECK(loaded_step() == 5);

  // The temporaries of a process that is gone are removed by the next save; a live one's stay.
  const std::string dead = d.file("run/.last.tmp.999999999.0.safetensors");
  const std::string live = d.file("run/.last.train.tmp." + std::to_string(::getpid()) + ".7.safetensors");
  for (const std::string& f : {dead, live}) std::ofstream(f) << "partial";
  save_at(dir, 6);
  CHECK_FALSE(fs::exists(dead));
  CHECK(fs::exists(live));
  fs::remove(live);
}
