#include "depth/depth_decoder.h"

#include <stdexcept>
#include <string>

#include "core/ops/activation.h"
#include "core/ops/resize.h"
#include "core/ops/shape_ops.h"
#include "core/shape.h"

namespace depthmot::depth {

Conv3x3::Conv3x3(int64_t in, int64_t out, core::Generator* gen) : nn::Module("Conv3x3") {
  register_module("pad", std::make_shared<nn::ReflectionPad2d>(1));
  conv = register_module("conv", std::make_shared<nn::Conv2d>(in, out, 3, core::Conv2dOptions{}, true, gen));
}

Tensor Conv3x3::forward(const Tensor& x) {
  return conv->forward(core::pad(x, {1, 1, 1, 1}, core::PadMode::Reflect));
}

ConvBlock::ConvBlock(int64_t in, int64_t out, core::Generator* gen) : nn::Module("ConvBlock") {
  conv = register_module("conv", std::make_shared<Conv3x3>(in, out, gen));
  register_module("nonlin", std::make_shared<nn::ELU>(1.0));
}

Tensor ConvBlock::forward(const Tensor& x) {
  return core::elu(conv->forward(x), 1.0);
}

DepthDecoder::DepthDecoder(std::vector<int64_t> enc, int64_t scales, int64_t num_output_channels,
                           core::Generator* gen)
    : nn::Module("DepthDecoder"), num_ch_enc(std::move(enc)), num_scales(scales) {
  if (num_ch_enc.size() != 5 || num_scales < 1 || num_scales > 5)
    throw std::invalid_argument("[DepthDecoder] expected 5 encoder channels and 1..5 scales, got " +
                                std::to_string(num_ch_enc.size()) + " and " + std::to_string(num_scales));
  upconv0.resize(5);
  upconv1.resize(5);
  for (int64_t i = 4; i >= 0; --i) {
    const std::string k = std::to_string(i);
    const int64_t in0 = i == 4 ? num_ch_enc[4] : num_ch_dec[size_t(i + 1)];
    upconv0[size_t(i)] =
        register_module("upconv_" + k + "_0", std::make_shared<ConvBlock>(in0, num_ch_dec[size_t(i)], gen));
    const int64_t in1 = num_ch_dec[size_t(i)] + (i > 0 ? num_ch_enc[size_t(i - 1)] : 0);
    upconv1[size_t(i)] =
        register_module("upconv_" + k + "_1", std::make_shared<ConvBlock>(in1, num_ch_dec[size_t(i)], gen));
  }
  for (int64_t s = 0; s < num_scales; ++s)
    dispconv.push_back(
        register_module("dispconv_" + std::to_string(s),
                        std::make_shared<Conv3x3>(num_ch_dec[size_t(s)], num_output_channels, gen)));
}

std::vector<Tensor> DepthDecoder::forward_features(const std::vector<Tensor>& f) {
  if (f.size() != 5)
    throw std::invalid_argument("[DepthDecoder] expected 5 features, got " + std::to_string(f.size()));
  for (size_t k = 0; k < 5; ++k)
    if (f[k].dim() != 4 || f[k].size(1) != num_ch_enc[k])
      throw std::invalid_argument("[DepthDecoder] expected feature " + std::to_string(k) + " with " +
                                  std::to_string(num_ch_enc[k]) + " channels, got " +
                                  core::shape_str(f[k].sizes()));
  std::vector<Tensor> disps(static_cast<size_t>(num_scales));
  Tensor x = f[4];
  for (int64_t i = 4; i >= 0; --i) {
    x = upconv0[size_t(i)]->forward(x);
    x = core::upsample_nearest2d(x, {2 * x.size(2), 2 * x.size(3)});
    if (i > 0) {
      const Tensor& skip = f[size_t(i - 1)];
      if (skip.size(2) != x.size(2) || skip.size(3) != x.size(3))
        throw std::invalid_argument("[DepthDecoder] expected feature " + std::to_string(i - 1) + " at " +
                                    core::shape_str({x.size(2), x.size(3)}) + ", got " +
                                    core::shape_str(skip.sizes()) + " (input sizes must be multiples of 32)");
      x = core::cat({x, skip}, 1);
    }
    x = upconv1[size_t(i)]->forward(x);
    if (i < num_scales) disps[size_t(i)] = core::sigmoid(dispconv[size_t(i)]->forward(x));
  }
  return disps;
}

}  // namespace depthmot::depth
