#pragma once
// Fused forms of the layer chains the networks are made of, with the results of the unfused chains
// (tests/test_fused.cpp checks each against its chain of single ops):
//   conv -> BatchNorm [-> + residual] [-> ReLU]   conv_bn_act
//   DCN -> BatchNorm -> ReLU                      dcn_bn_relu (FairMOT's DeformConv)
// Inference (eval mode and grad mode off): the BatchNorm is folded into the convolution's weight and bias
// (core::fold_batch_norm), kept in the conv module's FoldCache until a source tensor changes (storage or
// version), so the kernels' packed-weight caches also stay valid across frames; the ReLU runs as the
// convolution's epilogue. Otherwise (training, or gradients wanted): the convolution, then one fused
// BatchNorm + residual + ReLU pass forward and backward (core::batch_norm2d_act).

#include "nn/layers.h"

namespace depthmot::nn {

/// relu(bn(conv(x)) + residual) when relu, else bn(conv(x)) + residual; residual may be undefined.
Tensor conv_bn_act(Conv2d& conv, BatchNorm2d& bn, const Tensor& x, const Tensor& residual, bool relu);

/// relu(bn(dcn(x))).
Tensor dcn_bn_relu(DCN& dcn, BatchNorm2d& bn, const Tensor& x);

/// True when conv_bn_act / dcn_bn_relu fold: `bn` in eval mode and grad mode off.
bool folds(const BatchNorm2d& bn);

}  // namespace depthmot::nn
