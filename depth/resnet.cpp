#include "depth/resnet.h"

#include <cmath>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/activation.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/shape.h"
#include "nn/fused.h"

namespace depthmot::depth {

namespace {

// torchvision: kaiming_normal_(weight, mode="fan_out", nonlinearity="relu"), std = sqrt(2 / fan_out).
void kaiming_normal_fan_out(const Tensor& w, core::Generator* gen) {
  const double fan_out = double(w.numel()) / double(w.size(1));
  core::NoGradGuard no_grad;
  w.copy_(core::randn(w.sizes(), w.dtype(), gen) * std::sqrt(2.0 / fan_out));
}

std::shared_ptr<nn::Conv2d> make_conv(int64_t in, int64_t out, int64_t k, int64_t stride, int64_t pad,
                                      core::Generator* gen) {
  auto c = std::make_shared<nn::Conv2d>(in, out, k, nn::conv_options(stride, pad), false, gen);
  kaiming_normal_fan_out(c->weight, gen);
  return c;
}

}  // namespace

ResNetBasicBlock::ResNetBasicBlock(int64_t in, int64_t out, int64_t stride, core::Generator* gen)
    : nn::Module("BasicBlock") {
  conv1 = register_module("conv1", make_conv(in, out, 3, stride, 1, gen));
  bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d>(out));
  register_module("relu", std::make_shared<nn::ReLU>());
  conv2 = register_module("conv2", make_conv(out, out, 3, 1, 1, gen));
  bn2 = register_module("bn2", std::make_shared<nn::BatchNorm2d>(out));
  if (stride != 1 || in != out) {
    downsample = register_module("downsample", std::make_shared<nn::Sequential>());
    downsample->push_back(make_conv(in, out, 1, stride, 0, gen));
    downsample->push_back(std::make_shared<nn::BatchNorm2d>(out));
  }
}

Tensor ResNetBasicBlock::forward(const Tensor& x) {
  const Tensor out = nn::conv_bn_act(*conv1, *bn1, x, Tensor(), true);
  return nn::conv_bn_act(*conv2, *bn2, out, downsample ? downsample->forward(x) : x, true);
}

ResNet::ResNet(const ResNetOptions& o) : nn::Module("ResNet") {
  conv1 = register_module("conv1", make_conv(o.num_input_channels, 64, 7, 2, 3, o.gen));
  bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d>(64));
  register_module("relu", std::make_shared<nn::ReLU>());
  maxpool = register_module("maxpool", std::make_shared<nn::MaxPool2d>(3, 2, 1));
  int64_t in = 64;
  auto make_layer = [&](int64_t planes, int64_t blocks, int64_t stride) {
    auto seq = std::make_shared<nn::Sequential>();
    for (int64_t b = 0; b < blocks; ++b) {
      seq->push_back(std::make_shared<ResNetBasicBlock>(in, planes, b == 0 ? stride : 1, o.gen));
      in = planes;
    }
    return seq;
  };
  layer1 = register_module("layer1", make_layer(64, o.layers[0], 1));
  layer2 = register_module("layer2", make_layer(128, o.layers[1], 2));
  layer3 = register_module("layer3", make_layer(256, o.layers[2], 2));
  layer4 = register_module("layer4", make_layer(512, o.layers[3], 2));
  fc = register_module("fc", std::make_shared<nn::Linear>(512, o.num_classes, true, o.gen));
}

std::vector<Tensor> ResNet::forward_features(const Tensor& x) {
  if (x.dim() != 4 || x.size(1) != conv1->weight.size(1))
    throw std::invalid_argument("[ResNet] expected input [N, " + std::to_string(conv1->weight.size(1)) +
                                ", H, W], got " + core::shape_str(x.sizes()));
  std::vector<Tensor> f;
  f.reserve(5);
  f.push_back(nn::conv_bn_act(*conv1, *bn1, x, Tensor(), true));
  f.push_back(layer1->forward(maxpool->forward(f.back())));
  f.push_back(layer2->forward(f.back()));
  f.push_back(layer3->forward(f.back()));
  f.push_back(layer4->forward(f.back()));
  return f;
}

Tensor ResNet::forward(const Tensor& x) {
  const Tensor last = forward_features(x).back();
  return fc->forward(core::mean(last, {2, 3}));
}

ResnetEncoder::ResnetEncoder(int64_t num_input_images, core::Generator* gen) : nn::Module("ResnetEncoder") {
  if (num_input_images < 1)
    throw std::invalid_argument("[ResnetEncoder] expected num_input_images >= 1, got " +
                                std::to_string(num_input_images));
  ResNetOptions o;
  o.num_input_channels = 3 * num_input_images;
  o.gen = gen;
  encoder = register_module("encoder", std::make_shared<ResNet>(o));
}

std::vector<Tensor> ResnetEncoder::forward_features(const Tensor& x) {
  return encoder->forward_features((x - 0.45) / 0.225);
}

}  // namespace depthmot::depth
