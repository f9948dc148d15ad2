#include "train/losses.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/core.h"

namespace depthmot::train {

namespace {

using core::DType;
using core::shape_str;

[[noreturn]] void fail(const std::string& op, const std::string& expected, const std::string& got) {
  throw std::invalid_argument("[" + op + "] expected " + expected + ", got " + got);
}

void check_floating(const std::string& op, const std::string& name, const Tensor& t) {
  if (!t.defined()) fail(op, name + " to be defined", "an undefined tensor");
  if (!core::is_floating(t.dtype()))
    fail(op, name + " to be float32 or float64", std::string(core::dtype_name(t.dtype())));
}

void check_same_dtype(const std::string& op, const std::string& name, const Tensor& t, const Tensor& like) {
  if (t.dtype() != like.dtype())
    fail(op, name + " of dtype " + core::dtype_name(like.dtype()), std::string(core::dtype_name(t.dtype())));
}

// Checks output [B, C, H, W], mask [B, K], ind Int64 [B, K]; returns K.
int64_t check_gather_args(const std::string& op, const Tensor& output, const Tensor& mask,
                          const Tensor& ind) {
  check_floating(op, "output", output);
  if (output.dim() != 4) fail(op, "output [B, C, H, W]", shape_str(output.sizes()));
  if (!ind.defined() || ind.dim() != 2 || ind.size(0) != output.size(0) || ind.dtype() != DType::Int64)
    fail(op, "ind Int64 [B, K] with B = " + std::to_string(output.size(0)),
         ind.defined() ? std::string(core::dtype_name(ind.dtype())) + " " + shape_str(ind.sizes()) : "none");
  if (!mask.defined() || mask.sizes() != ind.sizes())
    fail(op, "mask " + shape_str(ind.sizes()) + " like ind",
         mask.defined() ? shape_str(mask.sizes()) : "none");
  return ind.size(1);
}

}  // namespace

Tensor fairmot_sigmoid(const Tensor& logits) {
  return core::clamp(core::sigmoid(logits), 1e-4, 1.0 - 1e-4);
}

Tensor focal_loss(const Tensor& hm_logits, const Tensor& target, const LossNormalizers* norm) {
  const std::string op = "focal_loss";
  check_floating(op, "hm_logits", hm_logits);
  check_floating(op, "target", target);
  if (hm_logits.dim() != 4) fail(op, "hm_logits [B, C, H, W]", shape_str(hm_logits.sizes()));
  if (target.sizes() != hm_logits.sizes())
    fail(op, "target " + shape_str(hm_logits.sizes()) + " like hm_logits", shape_str(target.sizes()));
  check_same_dtype(op, "target", target, hm_logits);
  const DType dt = hm_logits.dtype();
  const Tensor pred = fairmot_sigmoid(hm_logits);
  const Tensor gt = target.detach();
  const Tensor pos = core::eq(gt, core::scalar_like(1.0, gt)).to(dt);
  const Tensor neg = (gt < 1.0).to(dt);
  const Tensor neg_weights = core::pow(1.0 - gt, 4.0);
  const Tensor pos_loss = core::sum(core::log(pred) * core::pow(1.0 - pred, 2.0) * pos);
  const Tensor neg_loss = core::sum(core::log(1.0 - pred) * core::pow(pred, 2.0) * neg_weights * neg);
  if (norm) {
    if (norm->num_pos == 0.0) return -norm->ranks * neg_loss;
    return -(pos_loss + neg_loss) / (norm->num_pos / norm->ranks);
  }
  const double num_pos = core::sum(pos).item();
  if (num_pos == 0.0) return -neg_loss;
  return -(pos_loss + neg_loss) / num_pos;
}

Tensor gather_feat(const Tensor& output, const Tensor& ind) {
  const std::string op = "gather_feat";
  check_floating(op, "output", output);
  if (output.dim() != 4) fail(op, "output [B, C, H, W]", shape_str(output.sizes()));
  const int64_t b = output.size(0), c = output.size(1), hw = output.size(2) * output.size(3);
  if (!ind.defined() || ind.dim() != 2 || ind.size(0) != b || ind.dtype() != DType::Int64)
    fail(op, "ind Int64 [B, K] with B = " + std::to_string(b),
         ind.defined() ? std::string(core::dtype_name(ind.dtype())) + " " + shape_str(ind.sizes()) : "none");
  const Tensor feat = output.permute({0, 2, 3, 1}).reshape({b, hw, c});
  const Tensor index = ind.unsqueeze(2).expand({b, ind.size(1), c}).contiguous();
  return core::gather(feat, 1, index);
}

Tensor reg_l1_loss(const Tensor& output, const Tensor& mask, const Tensor& ind, const Tensor& target,
                   const LossNormalizers* norm) {
  const std::string op = "reg_l1_loss";
  const int64_t k = check_gather_args(op, output, mask, ind);
  const core::Shape want{output.size(0), k, output.size(1)};
  check_floating(op, "target", target);
  if (target.sizes() != want) fail(op, "target [B, K, C] = " + shape_str(want), shape_str(target.sizes()));
  check_same_dtype(op, "target", target, output);
  const Tensor pred = gather_feat(output, ind);
  const Tensor m = mask.detach().to(output.dtype()).unsqueeze(2).expand(want);
  const Tensor loss = core::sum(core::abs(pred * m - target * m));
  if (norm) return loss / ((double(output.size(1)) * norm->num_mask + 1e-4) / norm->ranks);
  return loss / (core::sum(m) + 1e-4);
}

double id_emb_scale(int64_t num_ids) {
  if (num_ids < 3) fail("id_emb_scale", "nID >= 3", std::to_string(num_ids));
  return std::sqrt(2.0) * std::log(double(num_ids - 1));
}

Tensor id_loss(const Tensor& id_head, const Tensor& mask, const Tensor& ind, const Tensor& ids,
               const Tensor& cls_weight, const Tensor& cls_bias, const LossNormalizers* norm) {
  const std::string op = "id_loss";
  const int64_t k = check_gather_args(op, id_head, mask, ind);
  const int64_t b = id_head.size(0), d = id_head.size(1);
  if (!ids.defined() || ids.sizes() != ind.sizes() || ids.dtype() != DType::Int64)
    fail(op, "ids Int64 " + shape_str(ind.sizes()) + " like ind",
         ids.defined() ? std::string(core::dtype_name(ids.dtype())) + " " + shape_str(ids.sizes()) : "none");
  check_floating(op, "cls_weight", cls_weight);
  if (cls_weight.dim() != 2 || cls_weight.size(1) != d)
    fail(op, "cls_weight [nID, D] with D = " + std::to_string(d), shape_str(cls_weight.sizes()));
  check_same_dtype(op, "cls_weight", cls_weight, id_head);
  const int64_t n_id = cls_weight.size(0);
  if (cls_bias.defined()) {
    check_same_dtype(op, "cls_bias", cls_bias, id_head);
    if (cls_bias.sizes() != core::Shape{n_id})
      fail(op, "cls_bias [nID] = [" + std::to_string(n_id) + "]", shape_str(cls_bias.sizes()));
  }
  const double emb_scale = id_emb_scale(n_id);

  // head[reg_mask > 0] and ids[reg_mask > 0]: the selection is data, so it is done on the host.
  const std::vector<double> m = mask.to(DType::Float64).contiguous().to_vector<double>();
  const std::vector<int64_t> id_values = ids.contiguous().to_vector<int64_t>();
  std::vector<int64_t> rows, targets;
  int64_t labelled = 0;
  for (int64_t i = 0; i < b * k; ++i) {
    if (!(m[i] > 0)) continue;
    const int64_t id = id_values[i];
    if (id < -1 || id >= n_id)
      fail(op, "ids in [-1, " + std::to_string(n_id) + ")", std::to_string(id) + " at " + std::to_string(i));
    rows.push_back(i);
    targets.push_back(id);
    labelled += id != -1;
  }
  if (labelled == 0) {  // PyTorch: NaN; see the header
    Tensor zero = core::sum(id_head) * 0.0 + core::sum(cls_weight) * 0.0;
    if (cls_bias.defined()) zero = zero + core::sum(cls_bias) * 0.0;
    return zero;
  }
  const int64_t n = int64_t(rows.size());
  const Tensor feat = gather_feat(id_head, ind).reshape({b * k, d});
  const Tensor head = core::index_select(feat, 0, core::from_vector(rows, {n}));
  const Tensor length = core::sqrt(core::sum(head * head, {1}, true));
  const Tensor emb = emb_scale * (head / core::clamp(length, 1e-12, std::nullopt));
  const Tensor logits = core::linear(emb, cls_weight, cls_bias);
  const Tensor target_ids = core::from_vector(targets, {n});
  if (norm)
    return core::cross_entropy(logits, target_ids, -1, core::Reduction::Sum) / (norm->num_ids / norm->ranks);
  return core::cross_entropy(logits, target_ids, -1, core::Reduction::Mean);
}

Tensor id_loss(const Tensor& id_head, const Tensor& mask, const Tensor& ind, const Tensor& ids,
               nn::Linear& classifier, const LossNormalizers* norm) {
  return id_loss(id_head, mask, ind, ids, classifier.weight, classifier.bias, norm);
}

LossNormalizers batch_normalizers(const DetBatch& batch) {
  LossNormalizers n;
  n.num_pos = 0, n.num_mask = 0, n.num_ids = 0;
  for (double v : batch.hm.to(core::DType::Float64).contiguous().to_vector<double>()) n.num_pos += v == 1.0;
  const std::vector<double> m = batch.reg_mask.to(core::DType::Float64).contiguous().to_vector<double>();
  std::vector<int64_t> ids;
  if (batch.ids.defined()) ids = batch.ids.contiguous().to_vector<int64_t>();
  for (size_t i = 0; i < m.size(); ++i) {
    if (!(m[i] > 0)) continue;
    n.num_mask += 1;
    n.num_ids += i < ids.size() && ids[i] != -1;
  }
  return n;
}

DetLossParts det_loss(const DetOutputs& outputs, const DetBatch& batch, const DetLossWeights& weights,
                      nn::Linear* classifier, const LossNormalizers* norm) {
  DetLossParts parts;
  check_floating("det_loss", "outputs.hm", outputs.hm);
  const Tensor zero = core::scalar_tensor(0.0, outputs.hm.dtype());
  parts.hm = weights.hm > 0 ? focal_loss(outputs.hm, batch.hm, norm) : zero;
  parts.wh = weights.wh > 0 ? reg_l1_loss(outputs.wh, batch.reg_mask, batch.ind, batch.wh, norm) : zero;
  parts.off = weights.off > 0 ? reg_l1_loss(outputs.reg, batch.reg_mask, batch.ind, batch.reg, norm) : zero;
  parts.det = weights.hm * parts.hm + weights.wh * parts.wh + weights.off * parts.off;
  parts.total = parts.det;
  if (outputs.id.defined() && weights.id > 0 && classifier != nullptr) {
    parts.id = id_loss(outputs.id, batch.reg_mask, batch.ind, batch.ids, *classifier, norm);
    parts.total = parts.det + weights.id * parts.id;
  }
  return parts;
}

}  // namespace depthmot::train
