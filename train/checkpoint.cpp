#include "train/checkpoint.h"

#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "core/io/safetensors.h"
#include "core/random.h"

namespace depthmot::train {

namespace {

const std::string kOptimizer = "optimizer.", kExtra = "extra.";

std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

const std::string& meta(const std::map<std::string, std::string>& m, const std::string& key,
                        const std::string& path) {
  const auto it = m.find(key);
  if (it == m.end())
    throw std::runtime_error(path + ": not a depthmot training checkpoint (no '" + key + "')");
  return it->second;
}

int64_t meta_int(const std::map<std::string, std::string>& m, const std::string& key,
                 const std::string& path) {
  const std::string& s = meta(m, key, path);
  size_t used = 0;
  int64_t v = 0;
  try {
    v = std::stoll(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size())
    throw std::runtime_error(path + ": metadata '" + key + "' is not an integer");
  return v;
}

}  // namespace

std::string weights_path(const std::string& dir, const std::string& name) {
  return (std::filesystem::path(dir) / (name + ".safetensors")).string();
}

std::string train_state_path(const std::string& dir, const std::string& name) {
  return (std::filesystem::path(dir) / (name + ".train.safetensors")).string();
}

void save_train_checkpoint(const std::string& dir, const std::string& name, const nn::Module& model,
                           const std::string& arch, const TrainState& state) {
  std::filesystem::create_directories(dir);
  // Ties the pair together: a new token per save.
  const std::string token =
      std::to_string(core::splitmix64(uint64_t(state.step) ^ core::default_generator().next_u64()));
  std::map<std::string, core::Tensor> train_tensors;
  for (const auto& [k, t] : state.optimizer) train_tensors[kOptimizer + k] = t;
  for (const auto& [k, t] : state.extra) train_tensors[kExtra + k] = t;
  core::io::save_safetensors(train_state_path(dir, name), train_tensors,
                             {{"epoch", std::to_string(state.epoch)},
                              {"step", std::to_string(state.step)},
                              {"batch_in_epoch", std::to_string(state.batch_in_epoch)},
                              {"best_metric", number_text(state.best_metric)},
                              {"train_minutes", number_text(state.train_minutes)},
                              {"rng", state.rng},
                              {"config", state.config},
                              {"run_token", token}});
  std::map<std::string, core::Tensor> weights;
  for (const auto& [k, t] : model.state_dict()) weights[k] = t;
  core::io::save_safetensors(weights_path(dir, name), weights,
                             {{"format", "pt"},
                              {"arch", arch},
                              {"epoch", std::to_string(state.epoch)},
                              {"step", std::to_string(state.step)},
                              {"run_token", token}});
}

TrainState load_train_checkpoint(const std::string& dir, const std::string& name, nn::Module& model) {
  const std::string wpath = weights_path(dir, name), spath = train_state_path(dir, name);
  std::map<std::string, std::string> wmeta, smeta;
  const auto weights = core::io::load_safetensors(wpath, &wmeta);
  const auto tensors = core::io::load_safetensors(spath, &smeta);
  if (meta(wmeta, "run_token", wpath) != meta(smeta, "run_token", spath))
    throw std::runtime_error(spath + ": written by another save than " + wpath +
                             " (an interrupted checkpoint); resume from an earlier one");
  try {
    model.load_state_dict(weights, true);  // strict: changes nothing on a mismatch
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(wpath + ": " + e.what());
  }
  TrainState s;
  s.epoch = meta_int(smeta, "epoch", spath);
  s.step = meta_int(smeta, "step", spath);
  s.batch_in_epoch = meta_int(smeta, "batch_in_epoch", spath);
  s.best_metric = std::strtod(meta(smeta, "best_metric", spath).c_str(), nullptr);
  s.train_minutes = std::strtod(meta(smeta, "train_minutes", spath).c_str(), nullptr);
  s.rng = meta(smeta, "rng", spath);
  s.config = meta(smeta, "config", spath);
  for (const auto& [k, t] : tensors) {
    if (k.rfind(kOptimizer, 0) == 0)
      s.optimizer[k.substr(kOptimizer.size())] = t;
    else if (k.rfind(kExtra, 0) == 0)
      s.extra[k.substr(kExtra.size())] = t;
    else
      throw std::runtime_error(spath + ": unexpected tensor '" + k + "'");
  }
  return s;
}

}  // namespace depthmot::train
