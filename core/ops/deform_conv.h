#pragma once
// Modulated deformable convolution v2 (DCNv2 as built by FairMOT; torchvision.ops.deform_conv2d with a mask),
// one deformable group.

#include "core/ops/conv.h"

namespace depthmot::core {

/// input [N, C_in, H, W]; offset [N, 2 kH kW, H_out, W_out] with channel 2k = dy and 2k + 1 = dx of tap k
/// (taps in row-major order over the kernel); mask [N, kH kW, H_out, W_out] (already passed through sigmoid;
/// undefined means all ones, i.e. DCNv1); weight [C_out, C_in / groups, kH, kW]; optional bias [C_out].
/// Tap k of output (y, x) samples the input at (y stride - pad + dil i + dy, x stride - pad + dil j + dx),
/// bilinearly with corners outside the image taken as 0, and 0 altogether unless -1 < y' < H and
/// -1 < x' < W. Differentiable in input, offset, mask, weight and bias. options.groups groups the weight as
/// in conv2d (there is a single deformable group). This is torchvision.ops.deform_conv2d(input, offset,
/// weight, bias, stride, padding, dilation, mask) with offset_groups = 1, whose offset / mask layout is
/// DCNv2's; FairMOT's DCN builds offset = cat(o1, o2) and mask = sigmoid(m) from
/// o1, o2, m = chunk(conv_offset_mask(x), 3, dim=1).
Tensor deform_conv2d(const Tensor& input, const Tensor& offset, const Tensor& mask, const Tensor& weight,
                     const Tensor& bias = Tensor(), const Conv2dOptions& options = {});
/// relu(deform_conv2d(...)) with the ReLU fused into the kernel's output pass; same gradients as the two ops.
Tensor deform_conv2d_relu(const Tensor& input, const Tensor& offset, const Tensor& mask, const Tensor& weight,
                          const Tensor& bias, const Conv2dOptions& options);

}  // namespace depthmot::core
