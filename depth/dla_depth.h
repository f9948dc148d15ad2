#pragma once
// DepthMOT's DLADepth (`dla_depth.py`): FairMOT's DLA-34 detector (base, dla_up, ida_up, heads; no base.fc)
// plus monodepth2's depth decoder on the DLA levels and the separate ResNet-18 pose network. Registration
// order base, dla_up, ida_up, heads, depth_decoder, pose_encoder, pose_decoder gives the state_dict of the
// released checkpoints (556 entries with the VisDrone heads hm 5 / wh 4 / reg 2).
//
// Inputs are raw RGB in [0, 1], [N, 3, H, W] with H, W multiples of 32. Forwards record the autograd graph
// when grad mode is on; inference should run under core::NoGradGuard.

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/random.h"
#include "depth/depth_decoder.h"
#include "depth/pose.h"
#include "depth/resnet.h"
#include "nn/dla.h"

namespace depthmot::depth {

struct DLADepthOptions {
  std::vector<std::pair<std::string, int64_t>> heads = {{"hm", 5}, {"wh", 4}, {"reg", 2}};
  int64_t head_conv = 256;
  /// Disparity scales 0 .. disp_scales - 1.
  int64_t disp_scales = 4;
  /// Level 1 (32 channels) is concatenated with itself so the encoder channels are monodepth2's ResNet-18
  /// list {64, 64, 128, 256, 512}; without it the decoder expects {32, 64, 128, 256, 512}.
  bool fit_mono_input = true;
  core::Generator* gen = nullptr;
};

struct DLADepthPose {
  Tensor axisangle, translation;  // [B, 2, 1, 3] (both predicted frames)
  Tensor transform;               // [B, 4, 4] from frame 0's parameters
};

struct DLADepthOutputs {
  nn::HeadOutputs heads;      // [N, C, H / 4, W / 4] each
  std::vector<Tensor> disps;  // disp_s [N, 1, H / 2^s, W / 2^s]
};

class DLADepth : public nn::Module {
 public:
  explicit DLADepth(const DLADepthOptions& options = {});

  /// The detection heads (hm logits, wh, reg, ...).
  nn::HeadOutputs forward_heads(const Tensor& x);
  /// The disparities disp_0 .. disp_{disp_scales - 1}.
  std::vector<Tensor> forward_depth(const Tensor& x);
  /// Heads and disparities from one pass of the backbone.
  DLADepthOutputs forward_all(const Tensor& x);
  /// Pose of the pair cat(prev, cur) (both [N, 3, H, W]); transform = transformation_from_parameters(
  /// axisangle[:, 0], translation[:, 0], invert).
  DLADepthPose forward_pose(const Tensor& prev, const Tensor& cur, bool invert);

  /// The parts on given DLA level outputs (base->forward_levels(x)).
  nn::HeadOutputs heads_from_levels(const std::vector<Tensor>& levels);
  std::vector<Tensor> depth_from_levels(const std::vector<Tensor>& levels);

  DLADepthOptions options;
  std::shared_ptr<nn::DLA> base;
  std::shared_ptr<nn::DLAUp> dla_up;
  std::shared_ptr<nn::IDAUp> ida_up;
  std::vector<std::pair<std::string, std::shared_ptr<nn::Sequential>>> heads;
  std::shared_ptr<DepthDecoder> depth_decoder;
  std::shared_ptr<ResnetEncoder> pose_encoder;
  std::shared_ptr<PoseDecoder> pose_decoder;
};

}  // namespace depthmot::depth
