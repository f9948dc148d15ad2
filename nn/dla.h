#pragma once
// FairMOT's DLA-34 network (`pose_dla_dcn.py`, class DLASeg): the DLA backbone (`base`), the DCNv2 neck
// (`dla_up`, `ida_up`) and the CenterNet heads, with PyTorch's module names and registration order so that
// state_dict keys and order equal FairMOT's (404 entries with the default heads and base.fc).
//
// Activations are NCHW float tensors. For an input [N, 3, H, W] (H, W multiples of 32, raw RGB in [0, 1]):
//   DLA levels 0..5: 16@H, 32@H/2, 64@H/4, 128@H/8, 256@H/16, 512@H/32;
//   dla_up output: [64@H/4, 128@H/8, 256@H/16, 512@H/32]; ida_up result 64@H/4;
//   head <name> with C channels: [N, C, H/4, W/4] (hm holds logits; sigmoid is the caller's business).
// Every forward records the autograd graph when grad mode is on: wrap inference in core::NoGradGuard.

#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/random.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace depthmot::nn {

struct DLASegOptions {
  /// Heads in registration order: name and output channels.
  std::vector<std::pair<std::string, int64_t>> heads = {{"hm", 1}, {"wh", 4}, {"id", 128}, {"reg", 2}};
  int64_t head_conv = 256;
  /// base.fc = Conv2d(512 -> 1000, 1x1, bias), attached by DLA's ImageNet loader; unused by the forward.
  bool with_base_fc = true;
  /// Initialisation draws from this generator (core::default_generator() when null).
  core::Generator* gen = nullptr;
};

/// DLA's BasicBlock: conv1 (3x3, stride) -> bn1 -> relu -> conv2 (3x3) -> bn2 -> + residual -> relu.
/// Keys conv1, bn1, conv2, bn2 (no downsample inside the block; the residual is an argument).
class BasicBlock : public Module {
 public:
  BasicBlock(int64_t in_channels, int64_t out_channels, int64_t stride = 1, core::Generator* gen = nullptr);
  /// Residual = x (in == out, stride 1 required).
  Tensor forward(const Tensor& x) override;
  /// residual has the output's shape [N, out, H / stride, W / stride].
  Tensor forward(const Tensor& x, const Tensor& residual);

  std::shared_ptr<Conv2d> conv1, conv2;
  std::shared_ptr<BatchNorm2d> bn1, bn2;
};

/// Root: cat(children, dim 1) -> conv (1x1, no bias) -> bn -> relu (no residual in DLA-34).
class Root : public Module {
 public:
  Root(int64_t in_channels, int64_t out_channels, core::Generator* gen = nullptr);
  /// The children's channels must sum to in_channels.
  Tensor forward(const std::vector<Tensor>& children);

  std::shared_ptr<Conv2d> conv;
  std::shared_ptr<BatchNorm2d> bn;
};

/// DLA's hierarchical aggregation Tree. levels == 1: tree1 / tree2 are BasicBlocks and `root` a Root;
/// levels > 1: tree1 / tree2 are Trees and there is no root here. `downsample` (MaxPool2d 2/2, no state)
/// exists when stride > 1, `project` (Sequential(Conv2d 1x1 no bias, BatchNorm2d)) when in != out.
/// Registration order tree1, tree2, root, project as in PyTorch.
class Tree : public Module {
 public:
  /// root_dim 0 means 2 * out; level_root adds `in` to it (the down-sampled input joins the root).
  Tree(int64_t levels, int64_t in_channels, int64_t out_channels, int64_t stride = 1, bool level_root = false,
       int64_t root_dim = 0, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override { return forward(x, {}); }
  /// `children` are extra root inputs appended after (x2, x1), as in PyTorch's Tree.forward. The project of
  /// a levels > 1 Tree is never used by PyTorch's forward (its child recomputes its own) and is skipped.
  Tensor forward(const Tensor& x, std::vector<Tensor> children);

  int64_t levels;
  bool level_root;
  std::shared_ptr<BasicBlock> block1, block2;  // levels == 1 (registered as tree1 / tree2)
  std::shared_ptr<Tree> subtree1, subtree2;    // levels > 1 (registered as tree1 / tree2)
  std::shared_ptr<Root> root;                  // levels == 1 only
  std::shared_ptr<MaxPool2d> downsample;       // stride > 1 only
  std::shared_ptr<Sequential> project;         // in != out only
};

/// DLA-34 backbone: base_layer (Conv 7x7 3->16, BN, ReLU), level0 (3x3 16->16), level1 (3x3 s2 16->32),
/// level2..level5 Trees, optional fc (see DLASegOptions::with_base_fc).
class DLA : public Module {
 public:
  explicit DLA(bool with_fc = false, core::Generator* gen = nullptr);
  /// The six level outputs, level0 .. level5 (shapes in the file comment).
  std::vector<Tensor> forward_levels(const Tensor& x);

  std::vector<int64_t> channels{16, 32, 64, 128, 256, 512};
  std::shared_ptr<Sequential> base_layer, level0, level1;
  std::shared_ptr<Tree> level2, level3, level4, level5;
  std::shared_ptr<Conv2d> fc;  // null unless with_fc
};

/// FairMOT's DeformConv: keys actf.0 (BatchNorm2d) and conv (DCN 3x3, pad 1); forward DCN -> BN -> ReLU.
class DeformConv : public Module {
 public:
  DeformConv(int64_t in_channels, int64_t out_channels, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;

  std::shared_ptr<Sequential> actf;
  std::shared_ptr<DCN> conv;
};

/// IDAUp(o, channels, up_f): for i = 1 .. channels.size() - 1, proj_i = DeformConv(channels[i] -> o),
/// up_i = ConvTranspose2d(o -> o, kernel 2 f, stride f, padding f / 2, groups o, no bias) with f = up_f[i]
/// (bilinear fill_up_weights init), node_i = DeformConv(o -> o).
class IDAUp : public Module {
 public:
  IDAUp(int64_t out_channels, const std::vector<int64_t>& channels, const std::vector<int64_t>& up_f,
        core::Generator* gen = nullptr);
  /// In place over layers[startp, endp): for i = startp + 1 .. endp - 1,
  /// layers[i] = node(up(proj(layers[i])) + layers[i - 1]) with the modules of index i - startp.
  void forward(std::vector<Tensor>& layers, int64_t startp, int64_t endp);

  std::vector<std::shared_ptr<DeformConv>> proj, node;  // index 0 holds proj_1 / node_1
  std::vector<std::shared_ptr<ConvTranspose2d>> up;
};

/// DLAUp(startp, channels, scales): ida_0 .. ida_{n-2} built as PyTorch does (channels and scales are
/// updated in place while building). FairMOT: DLAUp(2, {64, 128, 256, 512}, {1, 2, 4, 8}).
class DLAUp : public Module {
 public:
  DLAUp(int64_t startp, std::vector<int64_t> channels, std::vector<int64_t> scales,
        core::Generator* gen = nullptr);
  /// layers = all DLA level outputs (taken by value: PyTorch mutates its list, ours is a copy) ->
  /// [64@1/4, 128@1/8, 256@1/16, 512@1/32] for FairMOT.
  std::vector<Tensor> forward(std::vector<Tensor> layers);

  int64_t startp;
  std::vector<std::shared_ptr<IDAUp>> ida;
};

/// A CenterNet head: Sequential(Conv2d 3x3 in -> head_conv (bias), ReLU, Conv2d 1x1 head_conv -> classes).
/// hm (any name containing "hm"): last bias filled with -2.19; other heads: both biases 0 (fill_fc_weights).
std::shared_ptr<Sequential> make_head(const std::string& name, int64_t in_channels, int64_t head_conv,
                                      int64_t classes, core::Generator* gen = nullptr);

/// The neck on the DLA levels: dla_up, then ida_up(64, {64, 128, 256}, {1, 2, 4}) over its first 3 outputs;
/// returns the 64@1/4 feature the heads read.
Tensor dla_neck(DLAUp& dla_up, IDAUp& ida_up, const std::vector<Tensor>& levels);

/// Output of every head, by name.
using HeadOutputs = std::map<std::string, Tensor>;

class DLASeg : public Module {
 public:
  explicit DLASeg(const DLASegOptions& options = {});
  /// x [N, 3, H, W] -> the heads' outputs [N, C, H / 4, W / 4].
  HeadOutputs forward_heads(const Tensor& x);
  /// The six DLA level outputs (base only).
  std::vector<Tensor> forward_levels(const Tensor& x) { return base->forward_levels(x); }
  /// The heads on given level outputs (neck + heads).
  HeadOutputs heads_from_levels(const std::vector<Tensor>& levels);

  DLASegOptions options;
  std::shared_ptr<DLA> base;
  std::shared_ptr<DLAUp> dla_up;
  std::shared_ptr<IDAUp> ida_up;
  std::vector<std::pair<std::string, std::shared_ptr<Sequential>>> heads;
};

}  // namespace depthmot::nn
