#pragma once
// monodepth2's PoseDecoder as DepthMOT names it: squeeze (Conv2d 1x1 512 -> 256) -> ReLU -> pose_0
// (3x3 256 -> 256, pad 1) -> ReLU -> pose_1 (3x3, pad 1) -> ReLU -> pose_2 (1x1 256 -> 6 F), mean over W then
// H, x 0.01, view [B, F, 1, 6] -> axisangle [..., :3], translation [..., 3:]. PyTorch default init.

#include <memory>

#include "core/random.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace depthmot::depth {

using core::Tensor;

struct PoseParameters {
  Tensor axisangle, translation;  // [B, F, 1, 3] each (views of one [B, F, 1, 6] tensor)
};

class PoseDecoder : public nn::Module {
 public:
  /// num_input_features encoder maps of enc_channels each are squeezed and concatenated (DepthMOT: 1);
  /// num_frames_to_predict_for = F (DepthMOT: 2, of which only frame 0 is used).
  explicit PoseDecoder(int64_t enc_channels = 512, int64_t num_input_features = 1,
                       int64_t num_frames_to_predict_for = 2, core::Generator* gen = nullptr);
  /// feature [B, enc_channels, h, w] (the encoder's last map) -> axis-angle and translation.
  PoseParameters forward_pose(const Tensor& feature);

  int64_t num_frames;
  std::shared_ptr<nn::Conv2d> squeeze, pose_0, pose_1, pose_2;
};

}  // namespace depthmot::depth
