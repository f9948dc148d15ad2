// depthmot-selfcheck: proves the engine works end to end on built-in data (core/selfcheck.h).
#include "apps/cli/cli.h"
#include "core/selfcheck.h"

int main(int argc, char** argv) {
  depthmot::core::SelfcheckOptions o;
  depthmot::cli::Parser p(
      "depthmot-selfcheck", "[--steps N] [--hidden H] [--lr LR] [--seed S] [--target-loss L]",
      "Checks the tensor/autograd engine: a float64 finite-difference gradient check of a "
      "composite function, then a 2-H-H-3 tanh MLP trained with SGD (momentum 0.9) on a "
      "synthetic 3-arm spiral. Fails (exit 1) if the gradient check fails or the final loss "
      "is above --target-loss.");
  p.option("--steps", o.steps, "N", "training steps").range(1, 1000000);
  p.option("--hidden", o.hidden, "H", "hidden width").range(1, 4096);
  p.option("--lr", o.lr, "LR", "learning rate").greater_than(0).max(100);
  p.option("--seed", o.seed, "S", "data and initialisation seed");
  p.option("--target-loss", o.target_loss, "L", "loss the run must reach").greater_than(0);
  return depthmot::cli::run(argc, argv, p, [&] {
    return depthmot::core::run_selfcheck(o) ? depthmot::cli::kExitOk : depthmot::cli::kExitData;
  });
}
