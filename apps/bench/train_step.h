#pragma once
// One training step of depthmot-train, built from random data, for `depthmot-bench model --train-step`.

#include <functional>
#include <memory>

#include "depth/models.h"
#include "train/distributed.h"

namespace depthmot::bench {

/// A callable that runs one whole training step of `model` (already in training mode) on a fixed random
/// batch of `batch` (t-1, t, t+1) frames at width x height with 16 boxes per image: the objective (DepthMOT's
/// MotDepthLoss with uncertainty weighting, or FairMOT's MotLoss for fairmot-dla34), zero_grad, backward,
/// gradient-norm clipping (no limit) and an Adam step, as train/trainer.cpp does per batch.
/// With `group`, backward runs under a train::GradientReducer over it (data parallel, as depthmot-train under
/// mpirun), stored in *reducer for its profile.
std::function<void()> make_train_step(depth::Model& model, int batch, int width, int height, uint64_t seed,
                                      train::ProcessGroup* group = nullptr,
                                      std::shared_ptr<train::GradientReducer>* reducer = nullptr);

}  // namespace depthmot::bench
