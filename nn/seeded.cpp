#include "nn/seeded.h"

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "core/autograd/grad_mode.h"

namespace depthmot::nn {

uint64_t splitmix64(uint64_t x) {
  uint64_t z = x + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

namespace {
bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}
std::string parent(const std::string& name) {
  const size_t dot = name.rfind('.');
  return dot == std::string::npos ? "" : name.substr(0, dot + 1);
}
}  // namespace

void fill_seeded(Module& m, uint64_t seed) {
  core::NoGradGuard no_grad;
  const NamedTensors entries = m.state_dict();
  std::set<std::string> bn_modules;  // prefixes "a.b." of modules with a running_mean
  for (const auto& [name, t] : entries)
    if (ends_with(name, "running_mean")) bn_modules.insert(parent(name));
  for (size_t k = 0; k < entries.size(); ++k) {
    const auto& [name, t] = entries[k];
    const int64_t n = t.numel();
    const std::string leaf = name.substr(parent(name).size());
    const double fan_in = t.dim() >= 1 && t.size(0) > 0 ? double(n) / double(t.size(0)) : 1.0;
    std::vector<double> v(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      const uint64_t x = (seed * 1000003ull + uint64_t(k)) * (uint64_t(1) << 32) + uint64_t(i);
      const double u = double(splitmix64(x) >> 40) * 0x1.0p-24;
      double value;
      if (leaf == "num_batches_tracked") {
        value = 0.0;
      } else if (leaf == "running_var") {
        value = 0.5 + u;
      } else if (leaf == "running_mean") {
        value = 0.2 * (u - 0.5);
      } else if (leaf == "weight" && t.dim() == 1 && bn_modules.count(parent(name))) {
        value = 0.5 + u;
      } else if (leaf == "bias") {
        value = 0.2 * (u - 0.5);
      } else {
        value = (2.0 * u - 1.0) * std::sqrt(6.0 / fan_in);
      }
      v[size_t(i)] = value;
    }
    // from_vector makes [1] from an empty shape: 0-dim entries (num_batches_tracked) need a scalar.
    t.copy_(t.dim() == 0 ? core::scalar_tensor(v[0], t.dtype()) : core::from_vector(v, t.sizes()));
  }
}

}  // namespace depthmot::nn
