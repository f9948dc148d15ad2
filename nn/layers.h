#pragma once
// Layers with PyTorch's names, shapes and default initialisations. Activations are NCHW float tensors;
// weights OIHW. Parameters and buffers are public handles to the registered tensors (update values in
// place). Initialisation draws from the generator passed in (core::default_generator() when null):
//   Conv2d / ConvTranspose2d / Linear: weight kaiming_uniform(a = sqrt(5)), i.e. U(-b, b) with
//   b = 1 / sqrt(fan_in); bias U(-1 / sqrt(fan_in), 1 / sqrt(fan_in)). fan_in = in / groups * kH * kW for
//   Conv2d, out / groups * kH * kW for ConvTranspose2d (PyTorch computes it from weight dim 1), in for
//   Linear. Weights are drawn first, then biases, each in row-major order. BatchNorm2d: weight 1, bias 0,
//   running_mean 0, running_var 1, num_batches_tracked 0 (Int64, shape []). DCN (CharlesShang/DCNv2's
//   reset_parameters): weight U(-b, b) with b = 1 / sqrt(in * k * k), bias 0; its conv_offset_mask: weight
//   and bias 0 (init_offset).

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/ops/conv.h"
#include "core/ops/norm.h"
#include "core/ops/resize.h"
#include "core/random.h"
#include "nn/module.h"

namespace depthmot::nn {

// The option structs are taken by const reference: GCC 12.2 with -march=native (AVX-512) miscompiles
// building them as by-value arguments (SLP vectorisation writes stride[0] into padding[0]).
/// Square-geometry convolution options (what PyTorch's int arguments mean): stride, padding, dilation,
/// groups.
core::Conv2dOptions conv_options(int64_t stride, int64_t padding, int64_t dilation = 1, int64_t groups = 1);

/// An eval-mode convolution with its BatchNorm folded in (core::fold_batch_norm), kept while the versions
/// of the tensors it was folded from do not change (see fused.h).
struct FoldCache {
  std::vector<std::array<uint64_t, 3>> key;  // (storage id, version, offset) of each source tensor
  Tensor weight, bias;
};

class Conv2d : public Module {
 public:
  Conv2d(int64_t in_channels, int64_t out_channels, std::array<int64_t, 2> kernel,
         const core::Conv2dOptions& options = {}, bool bias = true, core::Generator* gen = nullptr);
  Conv2d(int64_t in_channels, int64_t out_channels, int64_t kernel, const core::Conv2dOptions& options = {},
         bool bias = true, core::Generator* gen = nullptr)
      : Conv2d(in_channels, out_channels, {kernel, kernel}, options, bias, gen) {}
  Tensor forward(const Tensor& x) override;
  /// relu(forward(x)) with the ReLU fused into the convolution.
  Tensor forward_relu(const Tensor& x);

  Tensor weight, bias;  // [out, in / groups, kH, kW], [out] or undefined
  core::Conv2dOptions options;
  FoldCache fold_cache;  // with a following BatchNorm2d in eval mode
};

struct ConvTranspose2dOptions {
  std::array<int64_t, 2> stride{1, 1}, padding{0, 0}, output_padding{0, 0}, dilation{1, 1};
  int64_t groups = 1;
};

class ConvTranspose2d : public Module {
 public:
  ConvTranspose2d(int64_t in_channels, int64_t out_channels, int64_t kernel,
                  const ConvTranspose2dOptions& options = {}, bool bias = true,
                  core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;

  Tensor weight, bias;  // [in, out / groups, kH, kW], [out] or undefined
  ConvTranspose2dOptions options;
};

/// FairMOT's IDA up-sampling init (`fill_up_weights`): a bilinear kernel in channel 0, copied to every
/// channel of a [C, 1, k, k] weight.
void fill_up_weights(const Tensor& weight);

class BatchNorm2d : public Module {
 public:
  explicit BatchNorm2d(int64_t channels, double eps = 1e-5, double momentum = 0.1);
  /// Training mode: batch statistics, running statistics updated (unbiased variance), num_batches_tracked
  /// incremented; eval mode: running statistics.
  Tensor forward(const Tensor& x) override;
  /// relu(forward(x) + residual) when relu, else forward(x) + residual (residual may be undefined), fused
  /// into one pass (core::batch_norm2d_act).
  Tensor forward_act(const Tensor& x, const Tensor& residual, bool relu);

  Tensor weight, bias, running_mean, running_var, num_batches_tracked;
  double eps, momentum;
  /// Set: SyncBatchNorm in training (core::batch_norm2d's sync; train/distributed.h sets it).
  std::shared_ptr<const core::StatsAllReduce> sync;
};

/// CharlesShang/DCNv2's `DCN` (modulated deformable conv v2) as FairMOT uses it: conv_offset_mask
/// (Conv2d in -> deformable_groups * 3 * kH * kW, same geometry, bias) -> chunk into o1, o2, m ->
/// offset = cat(o1, o2), mask = sigmoid(m) -> deform_conv2d with weight and bias.
class DCN : public Module {
 public:
  DCN(int64_t in_channels, int64_t out_channels, int64_t kernel = 3, int64_t stride = 1, int64_t padding = 1,
      int64_t dilation = 1, int64_t deformable_groups = 1, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;
  /// forward(x) with another weight and bias (the offsets and mask still from conv_offset_mask), then
  /// ReLU when relu: the eval-mode DCN with a BatchNorm folded in.
  Tensor forward_with(const Tensor& x, const Tensor& weight, const Tensor& bias, bool relu);

  Tensor weight, bias;  // [out, in, k, k], [out]
  std::shared_ptr<Conv2d> conv_offset_mask;
  int64_t stride, padding, dilation, deformable_groups;
  FoldCache fold_cache;  // with a following BatchNorm2d in eval mode
};

class Linear : public Module {
 public:
  Linear(int64_t in_features, int64_t out_features, bool bias = true, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;  // [..., in] -> [..., out]

  Tensor weight, bias;  // [out, in], [out]
};

class ReLU : public Module {
 public:
  ReLU() : Module("ReLU") {}
  Tensor forward(const Tensor& x) override;
};

class ELU : public Module {
 public:
  explicit ELU(double alpha = 1.0) : Module("ELU"), alpha(alpha) {}
  Tensor forward(const Tensor& x) override;
  double alpha;
};

class Sigmoid : public Module {
 public:
  Sigmoid() : Module("Sigmoid") {}
  Tensor forward(const Tensor& x) override;
};

class MaxPool2d : public Module {
 public:
  MaxPool2d(int64_t kernel, int64_t stride, int64_t padding = 0, bool ceil_mode = false);
  Tensor forward(const Tensor& x) override;
  int64_t kernel, stride, padding;
  bool ceil_mode;
};

class AvgPool2d : public Module {
 public:
  AvgPool2d(int64_t kernel, int64_t stride, int64_t padding = 0, bool ceil_mode = false,
            bool count_include_pad = true);
  Tensor forward(const Tensor& x) override;
  int64_t kernel, stride, padding;
  bool ceil_mode, count_include_pad;
};

class Upsample : public Module {
 public:
  enum class Mode { Nearest, Bilinear };
  Upsample(double scale_factor, Mode mode = Mode::Nearest, bool align_corners = false);
  Tensor forward(const Tensor& x) override;
  double scale_factor;
  Mode mode;
  bool align_corners;
};

class ReflectionPad2d : public Module {
 public:
  explicit ReflectionPad2d(int64_t padding) : Module("ReflectionPad2d"), padding(padding) {}
  Tensor forward(const Tensor& x) override;
  int64_t padding;
};

/// Children named "0", "1", ...; forward runs them in order.
class Sequential : public Module {
 public:
  Sequential() : Module("Sequential") {}
  explicit Sequential(std::vector<std::shared_ptr<Module>> modules);
  /// Appends a child named after its index.
  template <class M>
  std::shared_ptr<M> push_back(std::shared_ptr<M> m) {
    add_child(std::to_string(size_), m);
    items_.push_back(m);
    ++size_;
    return m;
  }
  Tensor forward(const Tensor& x) override;
  int64_t size() const { return size_; }
  const std::shared_ptr<Module>& operator[](int64_t i) const { return items_.at(size_t(i)); }

 private:
  std::vector<std::shared_ptr<Module>> items_;
  int64_t size_ = 0;
};

}  // namespace depthmot::nn
