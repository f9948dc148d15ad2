#include "depth/dla_depth.h"

#include <stdexcept>

#include "core/ops/shape_ops.h"
#include "core/shape.h"
#include "depth/geometry.h"

namespace depthmot::depth {

DLADepth::DLADepth(const DLADepthOptions& o) : nn::Module("DLADepth"), options(o) {
  base = register_module("base", std::make_shared<nn::DLA>(false, o.gen));
  dla_up = register_module("dla_up", std::make_shared<nn::DLAUp>(2, std::vector<int64_t>{64, 128, 256, 512},
                                                                 std::vector<int64_t>{1, 2, 4, 8}, o.gen));
  ida_up = register_module("ida_up", std::make_shared<nn::IDAUp>(64, std::vector<int64_t>{64, 128, 256},
                                                                 std::vector<int64_t>{1, 2, 4}, o.gen));
  for (const auto& [name, classes] : o.heads)
    heads.emplace_back(name, register_module(name, nn::make_head(name, 64, o.head_conv, classes, o.gen)));
  const std::vector<int64_t> enc = o.fit_mono_input ? std::vector<int64_t>{64, 64, 128, 256, 512}
                                                    : std::vector<int64_t>{32, 64, 128, 256, 512};
  depth_decoder =
      register_module("depth_decoder", std::make_shared<DepthDecoder>(enc, o.disp_scales, 1, o.gen));
  pose_encoder = register_module("pose_encoder", std::make_shared<ResnetEncoder>(2, o.gen));
  pose_decoder = register_module("pose_decoder", std::make_shared<PoseDecoder>(512, 1, 2, o.gen));
}

nn::HeadOutputs DLADepth::heads_from_levels(const std::vector<Tensor>& levels) {
  const Tensor feat = nn::dla_neck(*dla_up, *ida_up, levels);
  nn::HeadOutputs out;
  for (const auto& [name, head] : heads) out[name] = head->forward(feat);
  return out;
}

std::vector<Tensor> DLADepth::depth_from_levels(const std::vector<Tensor>& levels) {
  if (levels.size() != 6)
    throw std::invalid_argument("[DLADepth] expected 6 DLA levels, got " + std::to_string(levels.size()));
  const Tensor l1 = options.fit_mono_input ? core::cat({levels[1], levels[1]}, 1) : levels[1];
  return depth_decoder->forward_features({l1, levels[2], levels[3], levels[4], levels[5]});
}

nn::HeadOutputs DLADepth::forward_heads(const Tensor& x) {
  return heads_from_levels(base->forward_levels(x));
}

std::vector<Tensor> DLADepth::forward_depth(const Tensor& x) {
  return depth_from_levels(base->forward_levels(x));
}

DLADepthOutputs DLADepth::forward_all(const Tensor& x) {
  const std::vector<Tensor> levels = base->forward_levels(x);
  DLADepthOutputs out;
  out.disps = depth_from_levels(levels);
  out.heads = heads_from_levels(levels);
  return out;
}

DLADepthPose DLADepth::forward_pose(const Tensor& prev, const Tensor& cur, bool invert) {
  if (prev.dim() != 4 || prev.sizes() != cur.sizes() || prev.size(1) != 3)
    throw std::invalid_argument("[DLADepth] expected prev and cur [N, 3, H, W] of one shape, got " +
                                core::shape_str(prev.sizes()) + " and " + core::shape_str(cur.sizes()));
  const std::vector<Tensor> feats = pose_encoder->forward_features(core::cat({prev, cur}, 1));
  const PoseParameters p = pose_decoder->forward_pose(feats.back());
  DLADepthPose r;
  r.axisangle = p.axisangle;
  r.translation = p.translation;
  r.transform = transformation_from_parameters(p.axisangle.select(1, 0), p.translation.select(1, 0), invert);
  return r;
}

}  // namespace depthmot::depth
