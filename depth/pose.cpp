#include "depth/pose.h"

#include <stdexcept>
#include <string>

#include "core/ops/activation.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/shape.h"

namespace depthmot::depth {

PoseDecoder::PoseDecoder(int64_t enc_channels, int64_t num_input_features, int64_t frames,
                         core::Generator* gen)
    : nn::Module("PoseDecoder"), num_frames(frames) {
  if (num_input_features != 1)
    throw std::invalid_argument("[PoseDecoder] expected num_input_features 1 (DepthMOT's forward), got " +
                                std::to_string(num_input_features));
  squeeze = register_module(
      "squeeze", std::make_shared<nn::Conv2d>(enc_channels, 256, 1, nn::conv_options(1, 0), true, gen));
  pose_0 = register_module("pose_0", std::make_shared<nn::Conv2d>(256 * num_input_features, 256, 3,
                                                                  nn::conv_options(1, 1), true, gen));
  pose_1 =
      register_module("pose_1", std::make_shared<nn::Conv2d>(256, 256, 3, nn::conv_options(1, 1), true, gen));
  pose_2 = register_module(
      "pose_2", std::make_shared<nn::Conv2d>(256, 6 * frames, 1, nn::conv_options(1, 0), true, gen));
  register_module("relu", std::make_shared<nn::ReLU>());
}

PoseParameters PoseDecoder::forward_pose(const Tensor& feature) {
  if (feature.dim() != 4 || feature.size(1) != squeeze->weight.size(1))
    throw std::invalid_argument("[PoseDecoder] expected feature [B, " +
                                std::to_string(squeeze->weight.size(1)) + ", h, w], got " +
                                core::shape_str(feature.sizes()));
  Tensor out = squeeze->forward_relu(feature);
  out = pose_0->forward_relu(out);
  out = pose_1->forward_relu(out);
  out = pose_2->forward(out);
  out = core::mean(core::mean(out, {3}), {2});  // PyTorch: out.mean(3).mean(2)
  out = 0.01 * out.view({-1, num_frames, 1, 6});
  return {out.narrow(3, 0, 3), out.narrow(3, 3, 3)};
}

}  // namespace depthmot::depth
