#pragma once
// An exponential moving average of a model's weights, the model ByteTrack (YOLOX's ModelEMA) evaluates
// and saves, with TensorFlow's warm-up on the number of updates. After update n (n = 1, 2, ...):
//
//   average = d * average + (1 - d) * weights,   d = min(decay, (1 + n) / (10 + n)),
//
// for every floating parameter and buffer (BatchNorm's running statistics included); integer buffers
// (num_batches_tracked) are copied. The average starts as a copy of the weights. The warm-up lets a short
// run average over a span that grows with it: about n / 9 steps early on, 1 / (1 - decay) at the end.
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"
#include "nn/module.h"

namespace depthmot::train {

class WeightAverage {
 public:
  /// Averages the state_dict entries of `model`, which must outlive this object. Throws
  /// std::invalid_argument unless 0 < decay < 1.
  WeightAverage(const nn::Module& model, double decay);

  /// The decay of update n (n >= 1).
  double decay_at(int64_t n) const;
  /// Folds the model's current weights into the average (update n).
  void update(int64_t n);
  /// Exchanges the model's weights and the average in place; a second call restores both. Checkpoints
  /// are written between two calls, so that they hold the average as the model's weights.
  void swap();
  /// What the model does not hold, under the model's state_dict names: the average, or the weights
  /// between two swap() calls. The tensors are the object's own (not copies).
  std::map<std::string, core::Tensor> held() const;

 private:
  double decay_;
  std::vector<std::pair<std::string, core::Tensor>> weights_;  // the model's tensors (shared handles)
  std::vector<core::Tensor> held_;                             // same order
};

}  // namespace depthmot::train
