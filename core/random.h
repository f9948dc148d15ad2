#pragma once
// Seedable random number generation (mt19937_64 with our own, portable distributions).

#include <cstdint>
#include <random>
#include <string>

namespace depthmot::core {

class Generator {
 public:
  explicit Generator(uint64_t seed = 0) : engine_(seed) {}
  void manual_seed(uint64_t seed) { engine_.seed(seed); }
  uint64_t next_u64() { return engine_(); }
  /// Uniform in [0, 1) with 53 random bits.
  double uniform() { return double(engine_() >> 11) * 0x1.0p-53; }
  /// Standard normal (Box-Muller).
  double normal();
  /// Uniform integer in [low, high).
  int64_t integer(int64_t low, int64_t high);
  /// The whole state as text (engine and the cached normal), for checkpoints; set_state() restores it so
  /// that the same numbers follow. set_state throws std::invalid_argument on text state() did not write.
  std::string state() const;
  void set_state(const std::string& text);

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

/// splitmix64's finaliser: a well-mixed 64-bit value of x, to derive independent seeds (per epoch, sample,
/// frame) from one user seed.
inline uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

/// The process-wide generator used when none is given (not thread-safe: seed and draw from one thread).
Generator& default_generator();
void manual_seed(uint64_t seed);

}  // namespace depthmot::core
