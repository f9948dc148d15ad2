#include "nn/fused.h"

#include "core/autograd/grad_mode.h"
#include "core/ops/activation.h"
#include "core/ops/conv.h"
#include "core/ops/elementwise.h"
#include "core/ops/norm.h"

namespace depthmot::nn {

namespace {

std::array<uint64_t, 3> identity(const Tensor& t) {
  if (!t.defined()) return {0, 0, 0};
  return {t.storage()->id(), t.storage()->version(), uint64_t(t.offset())};
}

// The folded weight and bias of (weight, bias) followed by `bn`, from `cache` when still current.
const FoldCache& folded(FoldCache& cache, const Tensor& weight, const Tensor& bias, const BatchNorm2d& bn) {
  std::vector<std::array<uint64_t, 3>> key;
  for (const Tensor* t : {&weight, &bias, &bn.weight, &bn.bias, &bn.running_mean, &bn.running_var})
    key.push_back(identity(*t));
  if (cache.key != key || !cache.weight.defined()) {
    const core::FoldedConv f =
        core::fold_batch_norm(weight, bias, bn.weight, bn.bias, bn.running_mean, bn.running_var, bn.eps);
    cache.weight = f.weight.contiguous();
    cache.bias = f.bias.contiguous();
    cache.key = std::move(key);
  }
  return cache;
}

}  // namespace

bool folds(const BatchNorm2d& bn) {
  return !bn.is_training() && !core::grad_mode_enabled();
}

Tensor conv_bn_act(Conv2d& conv, BatchNorm2d& bn, const Tensor& x, const Tensor& residual, bool relu) {
  if (!folds(bn)) return bn.forward_act(conv.forward(x), residual, relu);
  const FoldCache& f = folded(conv.fold_cache, conv.weight, conv.bias, bn);
  if (residual.defined()) {
    const Tensor y = core::conv2d(x, f.weight, f.bias, conv.options);
    return relu ? core::add_relu(y, residual) : y + residual;
  }
  return relu ? core::conv2d_relu(x, f.weight, f.bias, conv.options)
              : core::conv2d(x, f.weight, f.bias, conv.options);
}

Tensor dcn_bn_relu(DCN& dcn, BatchNorm2d& bn, const Tensor& x) {
  if (!folds(bn)) return bn.forward_act(dcn.forward(x), Tensor(), true);
  const FoldCache& f = folded(dcn.fold_cache, dcn.weight, dcn.bias, bn);
  return dcn.forward_with(x, f.weight, f.bias, true);
}

}  // namespace depthmot::nn
