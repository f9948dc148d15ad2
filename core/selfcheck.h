#pragma once
// The engine proving itself on built-in data (depthmot-selfcheck, the first step of the main job).
#include <cstdint>

namespace depthmot::core {

struct SelfcheckOptions {
  int steps = 400;            // training steps
  int hidden = 64;            // hidden width H of the 2-H-H-3 tanh MLP
  double lr = 0.1;            // SGD learning rate (momentum 0.9)
  uint64_t seed = 1;          // data and initialisation seed
  double target_loss = 0.15;  // the final loss must be below it
};

/// A float64 finite-difference gradient check of a composite function (linear, tanh, cross-entropy), then
/// the MLP trained on a synthetic three-arm spiral, printing its loss going down on stdout. True when the
/// gradient check passes and the final loss is below target_loss and below the first.
bool run_selfcheck(const SelfcheckOptions& options);

}  // namespace depthmot::core
