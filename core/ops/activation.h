#pragma once
// Pointwise activations (floating tensors, any shape).

#include "core/tensor.h"

namespace depthmot::core {

Tensor sigmoid(const Tensor& x);
Tensor tanh(const Tensor& x);
Tensor relu(const Tensor& x);
/// relu(a + b) in one pass (broadcasting as add; floating types).
Tensor add_relu(const Tensor& a, const Tensor& b);
/// ReLU's backward from its output: grad where output > 0, else 0. Records nothing.
Tensor relu_backward(const Tensor& grad, const Tensor& output);
/// x if x > 0 else alpha * (exp(x) - 1).
Tensor elu(const Tensor& x, double alpha = 1.0);
/// log(sigmoid(x)), computed stably.
Tensor log_sigmoid(const Tensor& x);
/// log(1 + exp(beta * x)) / beta, linear where beta * x > threshold (PyTorch's Softplus).
Tensor softplus(const Tensor& x, double beta = 1.0, double threshold = 20.0);

}  // namespace depthmot::core
