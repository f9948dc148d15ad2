#pragma once
// 2-D convolution (PyTorch's F.conv2d), NCHW input, OIHW weight.

#include <array>

#include "core/tensor.h"

namespace depthmot::core {

struct Conv2dOptions {
  std::array<int64_t, 2> stride{1, 1};
  std::array<int64_t, 2> padding{0, 0};  // zero padding, symmetric
  std::array<int64_t, 2> dilation{1, 1};
  int64_t groups = 1;
};

/// input [N, C_in, H, W], weight [C_out, C_in / groups, kH, kW], optional bias [C_out]
/// -> [N, C_out, H_out, W_out] with H_out = (H + 2 pad - dil (kH - 1) - 1) / stride + 1 (likewise W).
/// Differentiable in input, weight and bias; only the gradients that are needed are computed (the input is
/// saved only for the weight gradient, the weight only for the input gradient). float32 runs the packed
/// AVX-512 implicit-GEMM kernels (core/kernels/conv2d.h), float64 the reference loops. Not differentiable
/// twice (the backward is not itself recorded).
Tensor conv2d(const Tensor& input, const Tensor& weight, const Tensor& bias = Tensor(),
              const Conv2dOptions& options = {});
/// relu(conv2d(input, weight, bias, options)) in one pass: the ReLU is the convolution's epilogue (one
/// output written once; NaN stays NaN as in torch.relu). Same gradients as the two ops.
Tensor conv2d_relu(const Tensor& input, const Tensor& weight, const Tensor& bias = Tensor(),
                   const Conv2dOptions& options = {});

}  // namespace depthmot::core
