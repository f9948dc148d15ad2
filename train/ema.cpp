#include "train/ema.h"

#include <algorithm>
#include <stdexcept>

#include "core/autograd/grad_mode.h"

namespace depthmot::train {

WeightAverage::WeightAverage(const nn::Module& model, double decay) : decay_(decay) {
  if (!(decay > 0 && decay < 1))
    throw std::invalid_argument("[ema] expected a decay in (0, 1), got " + std::to_string(decay));
  core::NoGradGuard g;
  for (auto& [name, t] : model.state_dict()) {
    weights_.emplace_back(name, t);
    held_.push_back(t.detach().clone());
  }
}

double WeightAverage::decay_at(int64_t n) const {
  return std::min(decay_, (1.0 + double(n)) / (10.0 + double(n)));
}

void WeightAverage::update(int64_t n) {
  const double d = decay_at(n);
  core::NoGradGuard g;
  for (size_t k = 0; k < held_.size(); ++k) {
    const core::Tensor w = weights_[k].second.detach();
    if (core::is_floating(w.dtype())) {
      held_[k].mul_(d);
      held_[k].add_(w, 1 - d);
    } else {
      held_[k].copy_(w);
    }
  }
}

void WeightAverage::swap() {
  core::NoGradGuard g;
  for (size_t k = 0; k < held_.size(); ++k) {
    const core::Tensor w = weights_[k].second.detach();
    const core::Tensor tmp = w.clone();
    w.copy_(held_[k]);
    held_[k].copy_(tmp);
  }
}

std::map<std::string, core::Tensor> WeightAverage::held() const {
  std::map<std::string, core::Tensor> out;
  for (size_t k = 0; k < held_.size(); ++k) out.emplace(weights_[k].first, held_[k]);
  return out;
}

}  // namespace depthmot::train
