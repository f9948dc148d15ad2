#include "nn/layers.h"

#include <cmath>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/check.h"
#include "core/ops/activation.h"
#include "core/ops/conv_transpose.h"
#include "core/ops/deform_conv.h"
#include "core/ops/linalg.h"
#include "core/ops/norm.h"
#include "core/ops/pool.h"
#include "core/ops/shape_ops.h"
#include "nn/fused.h"

namespace depthmot::nn {

using core::DType;

namespace {

/// U(-bound, bound) in float32, drawn element by element in row-major order.
Tensor uniform(const core::Shape& sizes, double bound, core::Generator* gen) {
  core::Generator& g = gen ? *gen : core::default_generator();
  std::vector<float> v(size_t(core::shape_numel(sizes)));
  for (float& x : v) x = float((2.0 * g.uniform() - 1.0) * bound);
  return core::from_vector(v, sizes);
}

void check_positive(const char* op, const char* what, int64_t v) {
  DM_CHECK(v > 0, op, "expected ", what, " > 0, got ", v);
}

void check_groups(const char* op, int64_t in, int64_t out, int64_t groups) {
  DM_CHECK(groups > 0 && in % groups == 0 && out % groups == 0, op,
           "expected groups dividing in_channels and out_channels, got in ", in, ", out ", out, ", groups ",
           groups);
}

core::Pool2dOptions pool_options(int64_t kernel, int64_t stride, int64_t padding, bool ceil_mode) {
  core::Pool2dOptions o;
  o.kernel = {kernel, kernel};
  o.stride = {stride, stride};
  o.padding = {padding, padding};
  o.ceil_mode = ceil_mode;
  return o;
}

}  // namespace

core::Conv2dOptions conv_options(int64_t stride, int64_t padding, int64_t dilation, int64_t groups) {
  core::Conv2dOptions o;
  o.stride = {stride, stride};
  o.padding = {padding, padding};
  o.dilation = {dilation, dilation};
  o.groups = groups;
  return o;
}

// ---- Conv2d --------------------------------------------------------------------------------------------

Conv2d::Conv2d(int64_t in_channels, int64_t out_channels, std::array<int64_t, 2> kernel,
               const core::Conv2dOptions& options, bool bias, core::Generator* gen)
    : Module("Conv2d"), options(options) {
  check_positive("Conv2d", "in_channels", in_channels);
  check_positive("Conv2d", "out_channels", out_channels);
  check_positive("Conv2d", "kernel height", kernel[0]);
  check_positive("Conv2d", "kernel width", kernel[1]);
  check_groups("Conv2d", in_channels, out_channels, options.groups);
  const int64_t fan_in = in_channels / options.groups * kernel[0] * kernel[1];
  const double bound = 1.0 / std::sqrt(double(fan_in));
  weight = register_parameter(
      "weight", uniform({out_channels, in_channels / options.groups, kernel[0], kernel[1]}, bound, gen));
  this->bias = register_parameter("bias", bias ? uniform({out_channels}, bound, gen) : Tensor());
}

Tensor Conv2d::forward(const Tensor& x) {
  return core::conv2d(x, weight, bias, options);
}

Tensor Conv2d::forward_relu(const Tensor& x) {
  return core::conv2d_relu(x, weight, bias, options);
}

// ---- ConvTranspose2d -----------------------------------------------------------------------------------

ConvTranspose2d::ConvTranspose2d(int64_t in_channels, int64_t out_channels, int64_t kernel,
                                 const ConvTranspose2dOptions& options, bool bias, core::Generator* gen)
    : Module("ConvTranspose2d"), options(options) {
  check_positive("ConvTranspose2d", "in_channels", in_channels);
  check_positive("ConvTranspose2d", "out_channels", out_channels);
  check_positive("ConvTranspose2d", "kernel", kernel);
  check_groups("ConvTranspose2d", in_channels, out_channels, options.groups);
  // PyTorch takes fan_in from weight dim 1, which is out / groups for a transposed conv.
  const int64_t fan_in = out_channels / options.groups * kernel * kernel;
  const double bound = 1.0 / std::sqrt(double(fan_in));
  weight = register_parameter(
      "weight", uniform({in_channels, out_channels / options.groups, kernel, kernel}, bound, gen));
  this->bias = register_parameter("bias", bias ? uniform({out_channels}, bound, gen) : Tensor());
}

Tensor ConvTranspose2d::forward(const Tensor& x) {
  core::ConvTranspose2dOptions o;
  o.stride = options.stride;
  o.padding = options.padding;
  o.output_padding = options.output_padding;
  o.dilation = options.dilation;
  o.groups = options.groups;
  return core::conv_transpose2d(x, weight, bias, o);
}

void fill_up_weights(const Tensor& weight) {
  DM_CHECK(weight.defined() && weight.dim() == 4 && weight.size(0) > 0 && weight.size(1) > 0 &&
               weight.size(2) > 0 && weight.size(3) > 0,
           "fill_up_weights", "expected a non-empty 4-D weight [C, C_in / groups, kH, kW], got ",
           weight.defined() ? weight.sizes() : core::Shape{});
  core::NoGradGuard no_grad;
  const int64_t kh = weight.size(2), kw = weight.size(3);
  // FairMOT takes f and c from the kernel height and uses them for both axes.
  const int64_t f = (kh + 1) / 2;
  const double c = double(2 * f - 1 - f % 2) / (2.0 * double(f));
  std::vector<double> k(size_t(kh * kw));
  for (int64_t i = 0; i < kh; ++i)
    for (int64_t j = 0; j < kw; ++j)
      k[size_t(i * kw + j)] =
          (1.0 - std::fabs(double(i) / double(f) - c)) * (1.0 - std::fabs(double(j) / double(f) - c));
  const Tensor kernel = core::from_vector(k, {kh, kw});
  for (int64_t ch = 0; ch < weight.size(0); ++ch) weight.select(0, ch).select(0, 0).copy_(kernel);
}

// ---- BatchNorm2d ---------------------------------------------------------------------------------------

BatchNorm2d::BatchNorm2d(int64_t channels, double eps, double momentum)
    : Module("BatchNorm2d"), eps(eps), momentum(momentum) {
  check_positive("BatchNorm2d", "channels", channels);
  DM_CHECK(eps > 0.0, "BatchNorm2d", "expected eps > 0, got ", eps);
  weight = register_parameter("weight", core::ones({channels}));
  bias = register_parameter("bias", core::zeros({channels}));
  running_mean = register_buffer("running_mean", core::zeros({channels}));
  running_var = register_buffer("running_var", core::ones({channels}));
  num_batches_tracked = register_buffer("num_batches_tracked", core::scalar_tensor(0.0, DType::Int64));
}

Tensor BatchNorm2d::forward(const Tensor& x) {
  return forward_act(x, Tensor(), false);
}

Tensor BatchNorm2d::forward_act(const Tensor& x, const Tensor& residual, bool relu) {
  const bool training = is_training();
  Tensor y = core::batch_norm2d_act(x, weight, bias, running_mean, running_var, training, momentum, eps,
                                    residual, relu, sync.get());
  if (training) {
    core::NoGradGuard no_grad;
    num_batches_tracked.add_(core::scalar_tensor(1.0, DType::Int64));
  }
  return y;
}

// ---- DCN -----------------------------------------------------------------------------------------------

DCN::DCN(int64_t in_channels, int64_t out_channels, int64_t kernel, int64_t stride, int64_t padding,
         int64_t dilation, int64_t deformable_groups, core::Generator* gen)
    : Module("DCN"),
      stride(stride),
      padding(padding),
      dilation(dilation),
      deformable_groups(deformable_groups) {
  check_positive("DCN", "in_channels", in_channels);
  check_positive("DCN", "out_channels", out_channels);
  check_positive("DCN", "kernel", kernel);
  check_positive("DCN", "stride", stride);
  check_positive("DCN", "dilation", dilation);
  DM_CHECK(padding >= 0, "DCN", "expected padding >= 0, got ", padding);
  DM_CHECK(deformable_groups == 1, "DCN", "expected deformable_groups 1 (the only one core supports), got ",
           deformable_groups);
  // DCNv2's reset_parameters: weight U(-1/sqrt(in k k), 1/sqrt(in k k)), bias 0.
  const double bound = 1.0 / std::sqrt(double(in_channels * kernel * kernel));
  weight = register_parameter("weight", uniform({out_channels, in_channels, kernel, kernel}, bound, gen));
  bias = register_parameter("bias", core::zeros({out_channels}));
  // DCNv2 gives the offset conv the stride and padding but not the dilation.
  conv_offset_mask = register_module(
      "conv_offset_mask", std::make_shared<Conv2d>(in_channels, deformable_groups * 3 * kernel * kernel,
                                                   kernel, conv_options(stride, padding), true, gen));
  core::NoGradGuard no_grad;  // init_offset
  conv_offset_mask->weight.zero_();
  conv_offset_mask->bias.zero_();
}

Tensor DCN::forward(const Tensor& x) {
  return forward_with(x, weight, bias, false);
}

Tensor DCN::forward_with(const Tensor& x, const Tensor& w, const Tensor& b, bool relu) {
  const Tensor out = conv_offset_mask->forward(x);
  const std::vector<Tensor> parts = core::chunk(out, 3, 1);
  const Tensor offset = core::cat({parts[0], parts[1]}, 1);
  const Tensor mask = core::sigmoid(parts[2]);
  const core::Conv2dOptions o = conv_options(stride, padding, dilation);
  return relu ? core::deform_conv2d_relu(x, offset, mask, w, b, o)
              : core::deform_conv2d(x, offset, mask, w, b, o);
}

// ---- Linear --------------------------------------------------------------------------------------------

Linear::Linear(int64_t in_features, int64_t out_features, bool bias, core::Generator* gen)
    : Module("Linear") {
  check_positive("Linear", "in_features", in_features);
  check_positive("Linear", "out_features", out_features);
  const double bound = 1.0 / std::sqrt(double(in_features));
  weight = register_parameter("weight", uniform({out_features, in_features}, bound, gen));
  this->bias = register_parameter("bias", bias ? uniform({out_features}, bound, gen) : Tensor());
}

Tensor Linear::forward(const Tensor& x) {
  return core::linear(x, weight, bias);
}

// ---- Activations, pooling, resampling, padding ---------------------------------------------------------

Tensor ReLU::forward(const Tensor& x) {
  return core::relu(x);
}

Tensor ELU::forward(const Tensor& x) {
  return core::elu(x, alpha);
}

Tensor Sigmoid::forward(const Tensor& x) {
  return core::sigmoid(x);
}

MaxPool2d::MaxPool2d(int64_t kernel, int64_t stride, int64_t padding, bool ceil_mode)
    : Module("MaxPool2d"), kernel(kernel), stride(stride), padding(padding), ceil_mode(ceil_mode) {
  check_positive("MaxPool2d", "kernel", kernel);
  DM_CHECK(stride >= 0, "MaxPool2d", "expected stride >= 0 (0 = kernel), got ", stride);
}

Tensor MaxPool2d::forward(const Tensor& x) {
  return core::max_pool2d(x, pool_options(kernel, stride, padding, ceil_mode));
}

AvgPool2d::AvgPool2d(int64_t kernel, int64_t stride, int64_t padding, bool ceil_mode, bool count_include_pad)
    : Module("AvgPool2d"),
      kernel(kernel),
      stride(stride),
      padding(padding),
      ceil_mode(ceil_mode),
      count_include_pad(count_include_pad) {
  check_positive("AvgPool2d", "kernel", kernel);
  DM_CHECK(stride >= 0, "AvgPool2d", "expected stride >= 0 (0 = kernel), got ", stride);
}

Tensor AvgPool2d::forward(const Tensor& x) {
  return core::avg_pool2d(x, pool_options(kernel, stride, padding, ceil_mode), count_include_pad);
}

Upsample::Upsample(double scale_factor, Mode mode, bool align_corners)
    : Module("Upsample"), scale_factor(scale_factor), mode(mode), align_corners(align_corners) {
  DM_CHECK(scale_factor > 0.0, "Upsample", "expected scale_factor > 0, got ", scale_factor);
  DM_CHECK(!(align_corners && mode == Mode::Nearest), "Upsample",
           "expected align_corners only with bilinear mode, got it with nearest");
}

Tensor Upsample::forward(const Tensor& x) {
  if (mode == Mode::Nearest) return core::upsample_nearest2d(x, scale_factor, scale_factor);
  return core::upsample_bilinear2d(x, scale_factor, scale_factor, align_corners);
}

Tensor ReflectionPad2d::forward(const Tensor& x) {
  return core::pad(x, {padding, padding, padding, padding}, core::PadMode::Reflect);
}

// ---- Sequential ----------------------------------------------------------------------------------------

Sequential::Sequential(std::vector<std::shared_ptr<Module>> modules) : Module("Sequential") {
  for (auto& m : modules) push_back(std::move(m));
}

Tensor Sequential::forward(const Tensor& x) {
  // Conv2d -> BatchNorm2d [-> ReLU], Conv2d -> ReLU and BatchNorm2d -> ReLU run fused (fused.h).
  Tensor y = x;
  const size_t n = items_.size();
  auto is_relu = [&](size_t i) { return i < n && dynamic_cast<ReLU*>(items_[i].get()) != nullptr; };
  for (size_t i = 0; i < n;) {
    auto* conv = dynamic_cast<Conv2d*>(items_[i].get());
    auto* bn = dynamic_cast<BatchNorm2d*>(items_[i].get());
    auto* next_bn = conv && i + 1 < n ? dynamic_cast<BatchNorm2d*>(items_[i + 1].get()) : nullptr;
    if (conv && next_bn) {
      const bool relu = is_relu(i + 2);
      y = conv_bn_act(*conv, *next_bn, y, Tensor(), relu);
      i += relu ? 3 : 2;
    } else if (conv && is_relu(i + 1)) {
      y = conv->forward_relu(y);
      i += 2;
    } else if (bn && is_relu(i + 1)) {
      y = bn->forward_act(y, Tensor(), true);
      i += 2;
    } else {
      y = items_[i++]->forward(y);
    }
  }
  return y;
}

}  // namespace depthmot::nn
