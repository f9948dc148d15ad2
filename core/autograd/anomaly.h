#pragma once
// Anomaly detection (PyTorch's torch.autograd.set_detect_anomaly): while on, every op that records a graph
// node checks its output, and the engine every gradient a node returns, for NaN / inf; the first one found
// throws std::runtime_error naming the op, the pass, the element and whether its inputs were finite. Costs
// a pass over every tensor while on, nothing while off. Process-wide.

#include <string>

#include "core/tensor.h"

namespace depthmot::core {

bool anomaly_detection_enabled();
void set_anomaly_detection(bool enabled);

/// RAII scope with anomaly detection on.
class AnomalyGuard {
 public:
  AnomalyGuard() : previous_(anomaly_detection_enabled()) { set_anomaly_detection(true); }
  ~AnomalyGuard() { set_anomaly_detection(previous_); }
  AnomalyGuard(const AnomalyGuard&) = delete;
  AnomalyGuard& operator=(const AnomalyGuard&) = delete;

 private:
  bool previous_;
};

/// Empty when every element of a floating `t` is finite (or `t` is undefined or not floating), else a
/// description of the first non-finite one: "nan at element 3 of [2, 4]".
std::string first_non_finite(const Tensor& t);

/// The checks behind the switch: `pass` is "forward" or "backward", `what` the value's role ("the output",
/// "the gradient for input 1"), `inputs` the tensors it was computed from (to say whether they were finite).
void check_anomaly(const char* pass, const std::string& op, const std::string& what, const Tensor& value,
                   const std::vector<Tensor>& inputs);

}  // namespace depthmot::core
