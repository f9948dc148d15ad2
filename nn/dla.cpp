#include "nn/dla.h"

#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/activation.h"
#include "core/ops/elementwise.h"
#include "core/ops/pool.h"
#include "core/ops/shape_ops.h"
#include "core/shape.h"
#include "nn/fused.h"

namespace depthmot::nn {

namespace {

// Conv (no bias) -> BN -> ReLU, keys 0 and 1 (DLA's base_layer and _make_conv_level with one conv).
std::shared_ptr<Sequential> conv_bn_relu(int64_t in, int64_t out, int64_t kernel, int64_t stride,
                                         core::Generator* gen) {
  auto seq = std::make_shared<Sequential>();
  seq->push_back(std::make_shared<Conv2d>(in, out, kernel, conv_options(stride, kernel / 2), false, gen));
  seq->push_back(std::make_shared<BatchNorm2d>(out));
  seq->push_back(std::make_shared<ReLU>());
  return seq;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
// Backbone

BasicBlock::BasicBlock(int64_t in, int64_t out, int64_t stride, core::Generator* gen) : Module("BasicBlock") {
  conv1 = register_module("conv1", std::make_shared<Conv2d>(in, out, 3, conv_options(stride, 1), false, gen));
  bn1 = register_module("bn1", std::make_shared<BatchNorm2d>(out));
  conv2 = register_module("conv2", std::make_shared<Conv2d>(out, out, 3, conv_options(1, 1), false, gen));
  bn2 = register_module("bn2", std::make_shared<BatchNorm2d>(out));
}

Tensor BasicBlock::forward(const Tensor& x) {
  return forward(x, x);
}

Tensor BasicBlock::forward(const Tensor& x, const Tensor& residual) {
  const Tensor out = conv_bn_act(*conv1, *bn1, x, Tensor(), true);
  return conv_bn_act(*conv2, *bn2, out, residual, true);
}

Root::Root(int64_t in, int64_t out, core::Generator* gen) : Module("Root") {
  conv = register_module("conv", std::make_shared<Conv2d>(in, out, 1, conv_options(1, 0), false, gen));
  bn = register_module("bn", std::make_shared<BatchNorm2d>(out));
}

Tensor Root::forward(const std::vector<Tensor>& children) {
  int64_t channels = 0;
  for (const Tensor& c : children) channels += c.size(1);
  if (channels != conv->weight.size(1))
    throw std::invalid_argument("[Root] expected children with " + std::to_string(conv->weight.size(1)) +
                                " channels in total, got " + std::to_string(channels));
  return conv_bn_act(*conv, *bn, core::cat(children, 1), Tensor(), true);
}

Tree::Tree(int64_t levels_, int64_t in, int64_t out, int64_t stride, bool level_root_, int64_t root_dim,
           core::Generator* gen)
    : Module("Tree"), levels(levels_), level_root(level_root_) {
  if (levels < 1) throw std::invalid_argument("[Tree] expected levels >= 1, got " + std::to_string(levels));
  if (root_dim == 0) root_dim = 2 * out;
  if (level_root) root_dim += in;
  if (levels == 1) {
    block1 = register_module("tree1", std::make_shared<BasicBlock>(in, out, stride, gen));
    block2 = register_module("tree2", std::make_shared<BasicBlock>(out, out, 1, gen));
    root = register_module("root", std::make_shared<Root>(root_dim, out, gen));
  } else {
    subtree1 = register_module("tree1", std::make_shared<Tree>(levels - 1, in, out, stride, false, 0, gen));
    subtree2 =
        register_module("tree2", std::make_shared<Tree>(levels - 1, out, out, 1, false, root_dim + out, gen));
  }
  if (stride > 1) downsample = register_module("downsample", std::make_shared<MaxPool2d>(stride, stride));
  if (in != out) {
    project = register_module("project", std::make_shared<Sequential>());
    project->push_back(std::make_shared<Conv2d>(in, out, 1, conv_options(1, 0), false, gen));
    project->push_back(std::make_shared<BatchNorm2d>(out));
  }
}

Tensor Tree::forward(const Tensor& x, std::vector<Tensor> children) {
  // The down-sampled input feeds the residual (levels == 1) and, with level_root, the root.
  Tensor bottom;
  if (levels == 1 || level_root) bottom = downsample ? downsample->forward(x) : x;
  if (level_root) children.push_back(bottom);
  if (levels == 1) {
    const Tensor residual = project ? project->forward(bottom) : bottom;
    const Tensor x1 = block1->forward(x, residual);
    const Tensor x2 = block2->forward(x1);
    std::vector<Tensor> parts{x2, x1};
    parts.insert(parts.end(), children.begin(), children.end());
    return root->forward(parts);
  }
  const Tensor x1 = subtree1->forward(x, {});
  children.push_back(x1);
  return subtree2->forward(x1, std::move(children));
}

DLA::DLA(bool with_fc, core::Generator* gen) : Module("DLA") {
  const auto& c = channels;
  base_layer = register_module("base_layer", conv_bn_relu(3, c[0], 7, 1, gen));
  level0 = register_module("level0", conv_bn_relu(c[0], c[0], 3, 1, gen));
  level1 = register_module("level1", conv_bn_relu(c[0], c[1], 3, 2, gen));
  level2 = register_module("level2", std::make_shared<Tree>(1, c[1], c[2], 2, false, 0, gen));
  level3 = register_module("level3", std::make_shared<Tree>(2, c[2], c[3], 2, true, 0, gen));
  level4 = register_module("level4", std::make_shared<Tree>(2, c[3], c[4], 2, true, 0, gen));
  level5 = register_module("level5", std::make_shared<Tree>(1, c[4], c[5], 2, true, 0, gen));
  if (with_fc)
    fc = register_module("fc", std::make_shared<Conv2d>(c[5], 1000, 1, conv_options(1, 0), true, gen));
}

std::vector<Tensor> DLA::forward_levels(const Tensor& x) {
  if (x.dim() != 4 || x.size(1) != 3)
    throw std::invalid_argument("[DLA] expected input [N, 3, H, W], got " + core::shape_str(x.sizes()));
  std::vector<Tensor> y;
  y.reserve(6);
  Tensor h = base_layer->forward(x);
  y.push_back(h = level0->forward(h));
  y.push_back(h = level1->forward(h));
  y.push_back(h = level2->forward(h));
  y.push_back(h = level3->forward(h));
  y.push_back(h = level4->forward(h));
  y.push_back(level5->forward(h));
  return y;
}

// ---------------------------------------------------------------------------------------------------------
// Neck

DeformConv::DeformConv(int64_t in, int64_t out, core::Generator* gen) : Module("DeformConv") {
  // actf is registered first (as in FairMOT), although the DCN runs first.
  actf = register_module("actf", std::make_shared<Sequential>());
  actf->push_back(std::make_shared<BatchNorm2d>(out));
  actf->push_back(std::make_shared<ReLU>());
  conv = register_module("conv", std::make_shared<DCN>(in, out, 3, 1, 1, 1, 1, gen));
}

Tensor DeformConv::forward(const Tensor& x) {
  return dcn_bn_relu(*conv, static_cast<BatchNorm2d&>(*(*actf)[0]), x);
}

IDAUp::IDAUp(int64_t o, const std::vector<int64_t>& channels, const std::vector<int64_t>& up_f,
             core::Generator* gen)
    : Module("IDAUp") {
  if (channels.size() != up_f.size() || channels.size() < 2)
    throw std::invalid_argument("[IDAUp] expected channels and up_f of one length >= 2, got " +
                                std::to_string(channels.size()) + " and " + std::to_string(up_f.size()));
  for (size_t i = 1; i < channels.size(); ++i) {
    const int64_t f = up_f[i];
    const std::string k = std::to_string(i);
    proj.push_back(register_module("proj_" + k, std::make_shared<DeformConv>(channels[i], o, gen)));
    ConvTranspose2dOptions uo;
    uo.stride = {f, f};
    uo.padding = {f / 2, f / 2};
    uo.groups = o;
    auto u = register_module("up_" + k, std::make_shared<ConvTranspose2d>(o, o, 2 * f, uo, false, gen));
    {
      core::NoGradGuard no_grad;
      fill_up_weights(u->weight);
    }
    up.push_back(u);
    node.push_back(register_module("node_" + k, std::make_shared<DeformConv>(o, o, gen)));
  }
}

void IDAUp::forward(std::vector<Tensor>& layers, int64_t startp, int64_t endp) {
  if (startp < 0 || endp > int64_t(layers.size()) || endp - startp != int64_t(proj.size()) + 1)
    throw std::invalid_argument("[IDAUp] expected a range of " + std::to_string(proj.size() + 1) +
                                " layers, got [" + std::to_string(startp) + ", " + std::to_string(endp) +
                                ") of " + std::to_string(layers.size()));
  for (int64_t i = startp + 1; i < endp; ++i) {
    const size_t m = size_t(i - startp - 1);
    Tensor& l = layers[size_t(i)];
    l = up[m]->forward(proj[m]->forward(l));
    l = node[m]->forward(l + layers[size_t(i - 1)]);
  }
}

DLAUp::DLAUp(int64_t startp_, std::vector<int64_t> channels, std::vector<int64_t> scales,
             core::Generator* gen)
    : Module("DLAUp"), startp(startp_) {
  const int64_t n = int64_t(channels.size());
  if (int64_t(scales.size()) != n || n < 2)
    throw std::invalid_argument("[DLAUp] expected channels and scales of one length >= 2");
  // PyTorch's in_channels aliases channels, so both are updated together.
  for (int64_t i = 0; i < n - 1; ++i) {
    const int64_t j = n - i - 2;
    std::vector<int64_t> in(channels.begin() + j, channels.end()), f;
    for (int64_t k = j; k < n; ++k) f.push_back(scales[size_t(k)] / scales[size_t(j)]);
    ida.push_back(register_module("ida_" + std::to_string(i),
                                  std::make_shared<IDAUp>(channels[size_t(j)], in, f, gen)));
    for (int64_t k = j + 1; k < n; ++k) {
      scales[size_t(k)] = scales[size_t(j)];
      channels[size_t(k)] = channels[size_t(j)];
    }
  }
}

std::vector<Tensor> DLAUp::forward(std::vector<Tensor> layers) {
  const int64_t n = int64_t(layers.size());
  if (n - startp - 1 != int64_t(ida.size()))
    throw std::invalid_argument("[DLAUp] expected " + std::to_string(ida.size() + startp + 1) +
                                " layers, got " + std::to_string(n));
  std::vector<Tensor> out{layers.back()};
  for (int64_t i = 0; i < int64_t(ida.size()); ++i) {
    ida[size_t(i)]->forward(layers, n - i - 2, n);
    out.insert(out.begin(), layers.back());
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Heads and the whole network

std::shared_ptr<Sequential> make_head(const std::string& name, int64_t in, int64_t head_conv, int64_t classes,
                                      core::Generator* gen) {
  auto seq = std::make_shared<Sequential>();
  auto c0 = seq->push_back(std::make_shared<Conv2d>(in, head_conv, 3, conv_options(1, 1), true, gen));
  seq->push_back(std::make_shared<ReLU>());
  auto c2 = seq->push_back(std::make_shared<Conv2d>(head_conv, classes, 1, conv_options(1, 0), true, gen));
  core::NoGradGuard no_grad;
  if (name.find("hm") != std::string::npos) {
    c2->bias.fill_(-2.19);
  } else {
    c0->bias.zero_();
    c2->bias.zero_();
  }
  return seq;
}

Tensor dla_neck(DLAUp& dla_up, IDAUp& ida_up, const std::vector<Tensor>& levels) {
  std::vector<Tensor> x = dla_up.forward(levels);
  const int64_t n = int64_t(ida_up.proj.size()) + 1;
  std::vector<Tensor> y(x.begin(), x.begin() + n);
  ida_up.forward(y, 0, n);
  return y.back();
}

DLASeg::DLASeg(const DLASegOptions& opts) : Module("DLASeg"), options(opts) {
  base = register_module("base", std::make_shared<DLA>(opts.with_base_fc, opts.gen));
  dla_up = register_module("dla_up", std::make_shared<DLAUp>(2, std::vector<int64_t>{64, 128, 256, 512},
                                                             std::vector<int64_t>{1, 2, 4, 8}, opts.gen));
  ida_up = register_module("ida_up", std::make_shared<IDAUp>(64, std::vector<int64_t>{64, 128, 256},
                                                             std::vector<int64_t>{1, 2, 4}, opts.gen));
  for (const auto& [name, classes] : opts.heads)
    heads.emplace_back(name, register_module(name, make_head(name, 64, opts.head_conv, classes, opts.gen)));
}

HeadOutputs DLASeg::heads_from_levels(const std::vector<Tensor>& levels) {
  const Tensor feat = dla_neck(*dla_up, *ida_up, levels);
  HeadOutputs out;
  for (const auto& [name, head] : heads) out[name] = head->forward(feat);
  return out;
}

HeadOutputs DLASeg::forward_heads(const Tensor& x) {
  return heads_from_levels(base->forward_levels(x));
}

}  // namespace depthmot::nn
