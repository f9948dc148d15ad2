#pragma once
// FairMOT's detection and ID training objective (src/lib/models/losses.py, src/lib/trains/mot.py MotLoss),
// without the uncertainty weighting (that lives with the depth loss).
//
// Every loss is composed of core ops, so it is differentiable in its floating inputs (float32 or float64;
// all floating inputs of one call share a dtype). Head maps are NCHW: [B, C, H, W]. Per-object tensors
// have K slots: mask [B, K] (any dtype, > 0 marks a real object), ind [B, K] Int64 flat index y * W + x
// into the H*W grid, per-object targets [B, K, C]. Each function returns a 0-dim tensor.

#include <cstdint>

#include "core/tensor.h"
#include "nn/layers.h"

namespace depthmot::train {

using core::Tensor;

/// The denominators of the detection losses, for data parallelism: with K ranks each computing its share
/// of a global batch, a rank divides its sums by (global denominator / K), so that the average of the K
/// losses, and of their gradients, is the loss of the whole global batch (FairMOT normalises per batch:
/// by the batch's peaks, masked objects and identities). Negative: the batch's own count.
struct LossNormalizers {
  double num_pos = -1;   // heatmap entries equal to 1 (focal_loss's num_pos)
  double num_mask = -1;  // reg_mask entries > 0 (reg_l1_loss's normaliser is C times this)
  double num_ids = -1;   // entries with mask > 0 and an id other than -1 (id_loss's mean)
  double ranks = 1;      // K
};
/// This batch's counts (ranks 1): the values to sum over the ranks.
struct DetBatch;
LossNormalizers batch_normalizers(const DetBatch& batch);

/// FairMOT's _sigmoid: clamp(sigmoid(x), 1e-4, 1 - 1e-4) (the gradient is 0 where the clamp is active).
Tensor fairmot_sigmoid(const Tensor& logits);

/// CenterNet's _neg_loss on pred = fairmot_sigmoid(hm_logits), alpha 2, beta 4. With pos = (target == 1):
///   pos_loss = sum log(p) (1 - p)^2 [pos],  neg_loss = sum log(1 - p) p^2 (1 - target)^4 [target < 1],
///   loss = -(pos_loss + neg_loss) / num_pos, or -neg_loss when there is no positive.
/// hm_logits and target: [B, C, H, W] of one floating dtype.
/// With `norm`: / (norm->num_pos / ranks), and -ranks * neg_loss when norm->num_pos is 0.
Tensor focal_loss(const Tensor& hm_logits, const Tensor& target, const LossNormalizers* norm = nullptr);

/// FairMOT's _tranpose_and_gather_feat: output [B, C, H, W], ind [B, K] -> [B, K, C] with
/// out[b, k, c] = output[b, c, ind[b, k] / W, ind[b, k] % W]. Index values must lie in [0, H*W).
Tensor gather_feat(const Tensor& output, const Tensor& ind);

/// FairMOT's RegL1Loss: pred = gather_feat(output, ind); m = mask broadcast to [B, K, C] (as a float);
///   loss = sum |pred * m - target * m| / (sum m + 1e-4)
/// so the normaliser counts the masked objects times C. output [B, C, H, W], mask [B, K], ind [B, K],
/// target [B, K, C]. With `norm`: / ((C norm->num_mask + 1e-4) / ranks).
Tensor reg_l1_loss(const Tensor& output, const Tensor& mask, const Tensor& ind, const Tensor& target,
                   const LossNormalizers* norm = nullptr);

/// FairMOT's embedding scale sqrt(2) * ln(nID - 1) (nID >= 3).
double id_emb_scale(int64_t num_ids);

/// MotLoss's ID branch (id_loss 'ce'): the features gathered at ind for the entries with mask > 0 (in
/// row-major [B, K] order), L2-normalised per row (F.normalize, eps 1e-12), times id_emb_scale(nID),
/// through the classifier (weight [nID, D], bias [nID] or undefined), then cross-entropy with
/// ignore_index -1 averaged over the non-ignored entries. id_head [B, D, H, W]; ids Int64 [B, K].
/// Deviation from PyTorch: when no masked entry has an id (every one is -1, or there is none) PyTorch gives
/// NaN (0 / 0); this returns 0 (still connected to the graph, with zero gradients) so one image without
/// identities does not poison a training step. With `norm`: the sum over this batch's entries divided by
/// (norm->num_ids / ranks), and 0 (connected) when this batch has none.
Tensor id_loss(const Tensor& id_head, const Tensor& mask, const Tensor& ind, const Tensor& ids,
               const Tensor& cls_weight, const Tensor& cls_bias, const LossNormalizers* norm = nullptr);
/// The same with an nn::Linear(D, nID) classifier (its weight and bias).
Tensor id_loss(const Tensor& id_head, const Tensor& mask, const Tensor& ind, const Tensor& ids,
               nn::Linear& classifier, const LossNormalizers* norm = nullptr);

/// FairMOT's --hm_weight, --wh_weight, --off_weight, --id_weight defaults.
struct DetLossWeights {
  double hm = 1.0;
  double wh = 0.1;
  double off = 1.0;
  double id = 1.0;
};

/// The head outputs det_loss reads (num_stacks 1). id may be undefined (no ID head / no ID loss).
struct DetOutputs {
  Tensor hm;   // [B, C, H, W] logits (before _sigmoid)
  Tensor wh;   // [B, 4, H, W] ltrb distances (or [B, 2, H, W] w, h)
  Tensor reg;  // [B, 2, H, W] sub-pixel center offsets
  Tensor id;   // [B, D, H, W] embeddings, optional
};

/// The batch targets, stacked from build_targets (train/targets.h) over B images.
struct DetBatch {
  Tensor hm;        // [B, C, H, W] floating
  Tensor reg_mask;  // [B, K]
  Tensor ind;       // [B, K] Int64
  Tensor wh;        // [B, K, 4] (or [B, K, 2])
  Tensor reg;       // [B, K, 2]
  Tensor ids;       // [B, K] Int64, -1 = no identity (needed only with an ID loss)
};

struct DetLossParts {
  Tensor total;  // det + weights.id * id (id term only when computed)
  Tensor det;    // weights.hm * hm + weights.wh * wh + weights.off * off (MotLoss's det_loss)
  Tensor hm, wh, off;
  Tensor id;  // undefined when not computed
};

/// MotLoss without the uncertainty part. The ID term is computed when outputs.id is defined, weights.id > 0
/// and a classifier is given (as MotLoss, a term whose weight is 0 is skipped and stays 0 except id, which
/// stays undefined). FairMOT's own combinations are built from the parts: '--multi_loss fix' is
/// det + 0.1 * id; 'uncertainty' is 0.5 (exp(-s_det) det + exp(-s_id) id + s_det + s_id).
/// `norm` (may be null) as in the terms above.
DetLossParts det_loss(const DetOutputs& outputs, const DetBatch& batch, const DetLossWeights& weights = {},
                      nn::Linear* classifier = nullptr, const LossNormalizers* norm = nullptr);

}  // namespace depthmot::train
