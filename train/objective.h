#pragma once
// The whole training objective of one batch as one call: DepthMOT's released MotDepthLoss
// (src/lib/trains/mot_depth.py, MotDepthLoss.forward, wired by MotDepthTrainer) and FairMOT's MotLoss
// (src/lib/trains/mot.py) for the --no-depth baseline. The caller owns the mode: model.train() for a
// training step (BatchNorm on batch statistics, running statistics updated), and the grad mode.
//
// DepthMOT step (depthmot_objective), frames of Batch::images = {t-1, t, t+1}, each [B, 3, H, W]:
//   1. DLA-34 on frame t only: the detection heads (hm logits, wh ltrb, reg) and disp_0..3
//      (DLADepth::forward_all, one backbone pass).
//   2. det = hm_weight focal(hm) + wh_weight RegL1(wh) + off_weight RegL1(reg) (train/losses.h det_loss).
//      MotDepthLoss never computes an ID loss, even with --reid. Our extension: with ObjectiveOptions::reid,
//      an "id" head and a classifier, FairMOT's ID cross-entropy joins with its own uncertainty weight s_id
//      (uncertainty: + 0.5 (exp(-s_id) id + s_id); fix: + 0.1 id), as MotLoss adds it to det.
//   3. Poses as the released code (monodepth2's convention): T_prev = pose(cat[t-1, t], invert=True) and
//      T_next = pose(cat[t, t+1], invert=False), both from the first of the two predicted frames; they map
//      points of camera t to camera t-1 / t+1.
//   4. depth = depth::depth_loss over the 4 scales (auto-masking: per-pixel min over the 2 identity and the
//      2 reprojection errors; smoothness weight 1e-3 / 2^s; mean over the scales), with K = Batch::K in
//      homogeneous 4x4 form and its exact inverse.
//   5. total, --multi_loss uncertainty (default): 0.5 (exp(-s_det) det + exp(-s_depth) gamma depth + s_det +
//      s_depth) with gamma = 50 (MotDepthLoss's `depth_loss *= 50`); --multi_loss fix: det + gamma depth.
//
// Released code vs paper, and what this follows (the released code throughout):
//   - scales: the paper sums S = 5 scales; the code averages 4 (disp_0..3).
//   - auto-masking: the paper's Eq. 9 takes the min over t +- 1 only; the code adds monodepth2's identity
//     errors (min over 4 maps). The identity tie-break noise (1e-5 N(0, 1)) is kept, switchable through
//     depth_loss.identity_noise (off for deterministic tests).
//   - pose: the paper speaks of one 6-DoF pose; the code predicts 2 x 6 and uses the first, scaled by 0.01.
//   - the x50 on the depth loss and the uncertainty scalars (s_det -1.85, s_depth -1.05) appear only in the
//     code; the paper gives no ID term ("consistent with FairMOT" for detection) and neither does the code.
//   - K: KITTI-average intrinsics in the code (the loader's Batch::K), not mentioned in the paper.
//
// FairMOT's MotLoss (fairmot_objective, and depthmot_objective with depth = false): det as above, plus the
// ID cross-entropy when reid is on and a classifier is given; total, uncertainty:
// 0.5 (exp(-s_det) det + exp(-s_id) id + s_det + s_id); fix: det + 0.1 id. Without an ID term the released
// formula would still add s_id, whose gradient (a constant 0.5) drives it down for nothing: here it is left
// out, giving 0.5 (exp(-s_det) det + s_det) (uncertainty) or det (fix).

#include <vector>

#include "core/tensor.h"
#include "depth/camera.h"
#include "depth/dla_depth.h"
#include "depth/losses.h"
#include "nn/dla.h"
#include "nn/layers.h"
#include "train/loader.h"
#include "train/losses.h"

namespace depthmot::train {

/// MotLoss's initial s_id.
inline constexpr double kUncertaintyInitId = -1.05;

/// --multi_loss: the learned uncertainty weighting (default) or the fixed sum.
enum class MultiLoss { Uncertainty, Fix };

struct ObjectiveOptions {
  DetLossWeights det;  // --hm_weight 1, --wh_weight 0.1, --off_weight 1, --id_weight 1
  bool depth = true;   // false: --no-depth (detection loss only, FairMOT's weighting)
  bool reid = false;   // the ID loss (MotDepthLoss has none: depthmot_objective's is our extension)
  MultiLoss multi_loss = MultiLoss::Uncertainty;
  depth::DepthLossOptions depth_loss;         // min/max depth 0.1 / 500, smoothness 1e-3, identity noise
  double gamma = 50.0;                        // MotDepthLoss's depth_loss *= 50
  double fix_id_weight = 0.1;                 // FairMOT's '--multi_loss fix': det + 0.1 id
  const LossNormalizers* det_norm = nullptr;  // data parallel: the global batch's denominators
};

/// The terms of one batch. Every tensor is 0-dim; only `total` carries the autograd graph (the others are
/// detached copies for logging). Undefined: id without an ID loss; depth, photometric, smoothness and
/// depth_scales without the depth loss.
struct ObjectiveTerms {
  core::Tensor total;
  core::Tensor det;          // weighted detection loss (MotLoss's det_loss)
  core::Tensor hm, wh, reg;  // unweighted focal / RegL1 terms
  core::Tensor id;           // ID cross-entropy
  /// The scale mean of depth_loss before the x gamma (what MotDepthLoss logs as depth_loss).
  core::Tensor depth;
  core::Tensor photometric, smoothness;           // depth = photometric + smoothness (both scale means;
                                                  // smoothness already weighted by smooth_weight / 2^s)
  std::vector<core::Tensor> depth_scales;         // per scale: reprojection mean + weighted smoothness
  double s_det = 0.0, s_depth = 0.0, s_id = 0.0;  // the uncertainty scalars' values (0 when not used)
};

/// Batch::K [B, 3, 3] (pixels of the network input) -> K and inv_K [B, 4, 4] in `dtype`, homogeneous last
/// row and column; inv_K is the exact inverse, computed in double (torch.pinverse(K) of MotDepthLoss).
/// No gradient flows to K (it is data).
depth::Intrinsics intrinsics_from_batch(const core::Tensor& K, core::DType dtype);

/// DepthMOT's training objective of `batch` (see the file comment). s_det, s_depth: learned scalars
/// ([1] or 0-dim, the images' dtype), initialised to depth::kUncertaintyInitDet / kUncertaintyInitDepth;
/// unused (may be undefined) with MultiLoss::Fix. The model must have hm, wh and reg heads; with
/// options.depth = false only the heads run (no decoder, no pose) and s_depth is unused. The ID loss runs
/// when options.reid, the model has an "id" head and `classifier` is given (s_id then as in
/// fairmot_objective). Throws std::invalid_argument for missing heads or inconsistent batch shapes.
ObjectiveTerms depthmot_objective(depth::DLADepth& model, const core::Tensor& s_det,
                                  const core::Tensor& s_depth, const Batch& batch,
                                  const ObjectiveOptions& options = {}, const core::Tensor& s_id = {},
                                  nn::Linear* classifier = nullptr);

/// FairMOT's MotLoss on nn::DLASeg (the --no-depth baseline): heads of frame t (Batch::images[1]) only.
/// The ID loss runs when options.reid, the model has an "id" head and `classifier` is given (ids from
/// batch.det.ids); s_id is then used by the uncertainty weighting (otherwise it may be undefined).
ObjectiveTerms fairmot_objective(nn::DLASeg& model, const core::Tensor& s_det, const core::Tensor& s_id,
                                 const Batch& batch, const ObjectiveOptions& options = {},
                                 nn::Linear* classifier = nullptr);

}  // namespace depthmot::train
