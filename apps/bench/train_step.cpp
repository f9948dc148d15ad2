#include "apps/bench/train_step.h"

#include <vector>

#include "core/core.h"
#include "depth/camera.h"
#include "depth/losses.h"
#include "train/objective.h"
#include "train/optim.h"
#include "train/targets.h"

namespace depthmot::bench {

namespace {

train::Batch random_batch(int n, int width, int height, int64_t classes, core::Generator& gen) {
  train::Batch b;
  for (auto& img : b.images) img = core::rand({n, 3, height, width}, core::DType::Float32, &gen);
  // monodepth2's KITTI-average intrinsics at the input size (the loader's default K).
  const core::Tensor k = depth::kitti_intrinsics(width, height).K.narrow(0, 0, 3).narrow(1, 0, 3);
  b.K = k.unsqueeze(0).expand({n, 3, 3}).contiguous();
  std::vector<train::DetTargets> targets;
  const int64_t out_w = width / 4, out_h = height / 4;
  for (int i = 0; i < n; ++i) {
    std::vector<train::TargetBox> boxes;
    for (int j = 0; j < 16; ++j) {
      train::TargetBox t;
      t.cls = j % classes;
      t.id = j;
      t.w = float(2 + gen.uniform() * 20), t.h = float(4 + gen.uniform() * 30);
      t.cx = float(gen.uniform() * double(out_w - 1)), t.cy = float(gen.uniform() * double(out_h - 1));
      boxes.push_back(t);
    }
    targets.push_back(train::build_targets(boxes, classes, out_h, out_w, 500));
  }
  b.det = train::collate_targets(targets);
  return b;
}

}  // namespace

std::function<void()> make_train_step(depth::Model& model, int batch, int width, int height, uint64_t seed,
                                      train::ProcessGroup* group,
                                      std::shared_ptr<train::GradientReducer>* reducer_out) {
  core::Generator gen(seed);
  int64_t classes = 1;
  for (const auto& [name, t] : model.module->named_parameters())
    if (name == "hm.2.weight") classes = t.size(0);
  auto data = std::make_shared<train::Batch>(random_batch(batch, width, height, classes, gen));
  auto s_det =
      std::make_shared<core::Tensor>(core::full({1}, depth::kUncertaintyInitDet).set_requires_grad());
  auto s_depth =
      std::make_shared<core::Tensor>(core::full({1}, depth::kUncertaintyInitDepth).set_requires_grad());
  std::vector<core::Tensor> params = model.module->parameters();
  params.push_back(*s_det);
  if (model.depthmot) params.push_back(*s_depth);
  auto opt = std::make_shared<train::Adam>(std::vector<train::ParamGroup>{{"all", params, 2e-4}});
  train::ObjectiveOptions objective;
  objective.depth = model.depthmot != nullptr;
  objective.depth_loss.identity_noise = false;
  std::shared_ptr<train::GradientReducer> reducer;
  if (group) reducer = std::make_shared<train::GradientReducer>(*group, params);
  if (reducer_out) *reducer_out = reducer;
  return [&model, data, s_det, s_depth, opt, params, objective, reducer] {
    const train::ObjectiveTerms t =
        model.depthmot ? train::depthmot_objective(*model.depthmot, *s_det, *s_depth, *data, objective)
                       : train::fairmot_objective(*model.fairmot, *s_det, core::Tensor(), *data, objective);
    opt->zero_grad();
    if (reducer) reducer->begin();
    t.total.backward();
    if (reducer) reducer->finish();
    train::clip_grad_norm(params, INFINITY);
    opt->step();
  };
}

}  // namespace depthmot::bench
