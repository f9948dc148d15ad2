#pragma once
// torchvision's ResNet with BasicBlocks (ResNet-18 by default) under torchvision's module names, and
// monodepth2's ResnetEncoder around it (DepthMOT's `pose_encoder`, fed a pair of RGB frames).
//
// Keys: conv1, bn1, (relu, maxpool), layer1..layer4 (each a Sequential of blocks "0", "1", ... with conv1,
// bn1, conv2, bn2 and, where the shape changes, downsample.0 (1x1 conv) / downsample.1 (BN)), (avgpool),
// fc (Linear 512 -> num_classes). Initialisation as torchvision / monodepth2: conv weights
// kaiming_normal(fan_out, relu), BN 1 / 0, fc PyTorch's Linear default.

#include <array>
#include <memory>
#include <vector>

#include "core/random.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace depthmot::depth {

using core::Tensor;

struct ResNetOptions {
  /// 3 per stacked RGB image (monodepth2's ResNetMultiImageInput uses 3 * num_input_images).
  int64_t num_input_channels = 3;
  int64_t num_classes = 1000;
  /// Blocks per stage; {2, 2, 2, 2} is ResNet-18, {3, 4, 6, 3} ResNet-34.
  std::array<int64_t, 4> layers{2, 2, 2, 2};
  core::Generator* gen = nullptr;
};

/// torchvision's BasicBlock: conv1 (3x3, stride) -> bn1 -> relu -> conv2 -> bn2, + identity or
/// downsample(x), -> relu.
class ResNetBasicBlock : public nn::Module {
 public:
  ResNetBasicBlock(int64_t in_channels, int64_t out_channels, int64_t stride, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;

  std::shared_ptr<nn::Conv2d> conv1, conv2;
  std::shared_ptr<nn::BatchNorm2d> bn1, bn2;
  std::shared_ptr<nn::Sequential> downsample;  // null when the shape is kept
};

class ResNet : public nn::Module {
 public:
  explicit ResNet(const ResNetOptions& options = {});
  /// x [N, C_in, H, W] -> logits [N, num_classes] (average pool over the 1/32 map, then fc).
  Tensor forward(const Tensor& x) override;
  /// The five feature maps monodepth2 uses: relu(bn1(conv1 x)) 64@1/2, layer1 64@1/4, layer2 128@1/8,
  /// layer3 256@1/16, layer4 512@1/32 (for ResNet-18/34).
  std::vector<Tensor> forward_features(const Tensor& x);

  std::shared_ptr<nn::Conv2d> conv1;
  std::shared_ptr<nn::BatchNorm2d> bn1;
  std::shared_ptr<nn::MaxPool2d> maxpool;
  std::shared_ptr<nn::Sequential> layer1, layer2, layer3, layer4;
  std::shared_ptr<nn::Linear> fc;
};

/// monodepth2's ResnetEncoder(18, num_input_images): member `encoder` (a ResNet-18 with 3 *
/// num_input_images input channels, its fc kept although unused).
class ResnetEncoder : public nn::Module {
 public:
  explicit ResnetEncoder(int64_t num_input_images = 1, core::Generator* gen = nullptr);
  /// x [N, 3 num_input_images, H, W] in [0, 1] -> the five features of ResNet::forward_features, computed
  /// on (x - 0.45) / 0.225.
  std::vector<Tensor> forward_features(const Tensor& x);

  std::vector<int64_t> num_ch_enc{64, 64, 128, 256, 512};
  std::shared_ptr<ResNet> encoder;
};

}  // namespace depthmot::depth
