#pragma once
// monodepth2's DepthDecoder as DepthMOT copies it (`dla_depth.py`): named modules upconv_{i}_{0,1}
// (ConvBlock) for i = 4 .. 0, then dispconv_{s} (Conv3x3) for s in the scales; PyTorch default init.
//
// Keys: depth_decoder.upconv_4_0.conv.conv.weight / bias, ..., depth_decoder.dispconv_0.conv.weight / bias.

#include <memory>
#include <vector>

#include "core/random.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace depthmot::depth {

using core::Tensor;

/// ReflectionPad2d(1) (key `pad`, no state) then Conv2d 3x3, pad 0, bias (key `conv`).
class Conv3x3 : public nn::Module {
 public:
  Conv3x3(int64_t in_channels, int64_t out_channels, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;  // [N, in, H, W] (H, W >= 2) -> [N, out, H, W]

  std::shared_ptr<nn::Conv2d> conv;
};

/// Conv3x3 (key `conv`) then ELU(alpha = 1) (key `nonlin`).
class ConvBlock : public nn::Module {
 public:
  ConvBlock(int64_t in_channels, int64_t out_channels, core::Generator* gen = nullptr);
  Tensor forward(const Tensor& x) override;

  std::shared_ptr<Conv3x3> conv;
};

class DepthDecoder : public nn::Module {
 public:
  /// num_ch_enc: channels of the five encoder features (DepthMOT with fit_mono_input: {64, 64, 128, 256,
  /// 512}); decoder channels are {16, 32, 64, 128, 256}; scales 0 .. num_scales - 1 get a disparity.
  explicit DepthDecoder(std::vector<int64_t> num_ch_enc = {64, 64, 128, 256, 512}, int64_t num_scales = 4,
                        int64_t num_output_channels = 1, core::Generator* gen = nullptr);
  /// features: five maps, feature k at 1/2^(k+1) of the input (k = 0 .. 4, the last one at 1/32) ->
  /// disparities disp_s = sigmoid(dispconv_s(.)) [N, num_output_channels, 2 H_0 / 2^s, 2 W_0 / 2^s] for
  /// s = 0 .. num_scales - 1, where H_0 x W_0 is feature 0's size (disp_0 is at the network input size).
  /// Decoder step i: upconv_i_0, nearest x2, concat feature i - 1 (i > 0), upconv_i_1.
  std::vector<Tensor> forward_features(const std::vector<Tensor>& features);

  std::vector<int64_t> num_ch_enc, num_ch_dec{16, 32, 64, 128, 256};
  int64_t num_scales;
  std::vector<std::shared_ptr<ConvBlock>> upconv0, upconv1;  // index i = upconv_i_0 / upconv_i_1
  std::vector<std::shared_ptr<Conv3x3>> dispconv;            // index s
};

}  // namespace depthmot::depth
