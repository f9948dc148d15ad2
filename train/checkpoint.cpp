#include "train/checkpoint.h"

#include <signal.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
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

// The run_token of a checkpoint file; "" when it is missing, unreadable or has none.
std::string token_of(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return "";
  try {
    const auto m = core::io::load_safetensors_metadata(path);
    const auto it = m.find("run_token");
    return it == m.end() ? "" : it->second;
  } catch (const std::runtime_error&) {
    return "";
  }
}

// Removes the temporaries of this checkpoint's files (".<name>[.train].tmp.<pid>.<n>.safetensors") that a
// killed process left: those whose process is gone.
void remove_stale_temporaries(const std::string& dir, const std::string& name) {
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string f = e.path().filename().string();
    for (const std::string& stem : {name, name + ".train"}) {
      const std::string prefix = "." + stem + ".tmp.";
      if (f.rfind(prefix, 0) != 0) continue;
      const long pid = std::strtol(f.c_str() + prefix.size(), nullptr, 10);
      if (pid > 0 && ::kill(pid_t(pid), 0) != 0 && errno == ESRCH) std::filesystem::remove(e.path(), ec);
    }
  }
}

}  // namespace

std::string weights_path(const std::string& dir, const std::string& name) {
  return (std::filesystem::path(dir) / (name + ".safetensors")).string();
}

std::string train_state_path(const std::string& dir, const std::string& name) {
  return (std::filesystem::path(dir) / (name + ".train.safetensors")).string();
}

std::string previous_train_state_path(const std::string& dir, const std::string& name) {
  return (std::filesystem::path(dir) / (name + ".prev.train.safetensors")).string();
}

void save_train_checkpoint(const std::string& dir, const std::string& name, const nn::Module& model,
                           const std::string& arch, const TrainState& state) {
  std::filesystem::create_directories(dir);
  remove_stale_temporaries(dir, name);
  // Ties the pair together: a new token per save, unique across processes and not drawn from the run's
  // generators (saving never changes a trajectory).
  const uint64_t entropy = (uint64_t(std::random_device{}()) << 32) ^
                           uint64_t(std::chrono::steady_clock::now().time_since_epoch().count());
  const std::string token = std::to_string(core::splitmix64(uint64_t(state.step) ^ entropy));
  std::map<std::string, core::Tensor> train_tensors;
  for (const auto& [k, t] : state.optimizer) train_tensors[kOptimizer + k] = t;
  for (const auto& [k, t] : state.extra) train_tensors[kExtra + k] = t;
  std::map<std::string, core::Tensor> weights;
  for (const auto& [k, t] : model.state_dict()) weights[k] = t;

  // The training state of the weights on disk stays as `prev` until the new pair is complete.
  namespace fs = std::filesystem;
  const std::string wpath = weights_path(dir, name), spath = train_state_path(dir, name),
                    ppath = previous_train_state_path(dir, name);
  const std::string current = token_of(wpath);
  std::error_code ec;
  bool kept = false;
  if (!current.empty() && token_of(spath) == current) {
    fs::rename(spath, ppath, ec);
    if (ec)
      throw std::runtime_error(spath + ": cannot keep the previous training state (" + ec.message() + ")");
    kept = true;
  } else if (!current.empty() && token_of(ppath) == current) {
    kept = true;  // an interrupted save left it there
  } else {
    fs::remove(ppath, ec);
  }
  try {
    core::io::save_safetensors(spath, train_tensors,
                               {{"epoch", std::to_string(state.epoch)},
                                {"step", std::to_string(state.step)},
                                {"batch_in_epoch", std::to_string(state.batch_in_epoch)},
                                {"best_metric", number_text(state.best_metric)},
                                {"train_minutes", number_text(state.train_minutes)},
                                {"rng", state.rng},
                                {"config", state.config},
                                {"run_token", token}});
    core::io::save_safetensors(wpath, weights,
                               {{"format", "pt"},
                                {"arch", arch},
                                {"epoch", std::to_string(state.epoch)},
                                {"step", std::to_string(state.step)},
                                {"run_token", token}});
  } catch (const std::runtime_error& e) {
    std::string what = std::string("cannot write the checkpoint: ") + e.what();
    if (kept) {
      fs::rename(ppath, spath, ec);
      what += ec ? "; the previous training state is " + ppath + ", beside the previous weights " + wpath
                 : "; the previous checkpoint " + wpath + " is intact";
    }
    throw std::runtime_error(what);
  }
  fs::remove(ppath, ec);
}

TrainState load_train_checkpoint(const std::string& dir, const std::string& name, nn::Module& model) {
  const std::string wpath = weights_path(dir, name);
  std::map<std::string, std::string> wmeta, smeta;
  const auto weights = core::io::load_safetensors(wpath, &wmeta);
  const std::string& token = meta(wmeta, "run_token", wpath);
  // The state of the same save: the current one, or the one an interrupted save kept.
  std::string spath = train_state_path(dir, name);
  if (token_of(spath) != token && token_of(previous_train_state_path(dir, name)) == token)
    spath = previous_train_state_path(dir, name);
  const auto tensors = core::io::load_safetensors(spath, &smeta);
  if (meta(smeta, "run_token", spath) != token)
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
