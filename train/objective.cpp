#include "train/objective.h"

#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/core.h"

namespace depthmot::train {

using core::Tensor;

namespace {

const Tensor& head(const nn::HeadOutputs& heads, const std::string& name, const char* who) {
  const auto it = heads.find(name);
  if (it == heads.end())
    throw std::invalid_argument(std::string("[") + who + "] expected a '" + name + "' head, got none");
  return it->second;
}

void check_batch(const Batch& batch, bool need_neighbours, const char* who) {
  const Tensor& cur = batch.images[1];
  if (!cur.defined() || cur.dim() != 4 || cur.size(1) != 3)
    throw std::invalid_argument(std::string("[") + who + "] expected images[1] [B, 3, H, W], got " +
                                (cur.defined() ? core::shape_str(cur.sizes()) : std::string("undefined")));
  if (!need_neighbours) return;
  for (int f : {0, 2}) {
    const Tensor& x = batch.images[size_t(f)];
    if (!x.defined() || x.sizes() != cur.sizes())
      throw std::invalid_argument(std::string("[") + who + "] expected images[" + std::to_string(f) + "] " +
                                  core::shape_str(cur.sizes()) + ", got " +
                                  (x.defined() ? core::shape_str(x.sizes()) : std::string("undefined")));
  }
  const Tensor& K = batch.K;
  if (!K.defined() || K.dim() != 3 || K.size(0) != cur.size(0) || K.size(1) != 3 || K.size(2) != 3)
    throw std::invalid_argument(std::string("[") + who + "] expected K [" + std::to_string(cur.size(0)) +
                                ", 3, 3], got " +
                                (K.defined() ? core::shape_str(K.sizes()) : std::string("undefined")));
}

double scalar_value(const Tensor& s) {
  return s.defined() ? s.detach().reshape({}).item() : 0.0;
}

Tensor scalar(const Tensor& t) {
  return t.numel() == 1 && t.dim() > 0 ? t.reshape({}) : t;
}

/// MotLoss's weighting of det (+ id) as described in the header.
Tensor fairmot_total(const Tensor& det, const Tensor& id, const Tensor& s_det, const Tensor& s_id,
                     const ObjectiveOptions& options) {
  if (options.multi_loss == MultiLoss::Fix) return id.defined() ? det + options.fix_id_weight * id : det;
  if (!s_det.defined())
    throw std::invalid_argument("[objective] expected s_det for --multi_loss uncertainty");
  if (!id.defined()) return 0.5 * (core::exp(-s_det) * det + s_det);
  if (!s_id.defined()) throw std::invalid_argument("[objective] expected s_id for the ID loss");
  return 0.5 * (core::exp(-s_det) * det + core::exp(-s_id) * id + s_det + s_id);
}

void fill_det(ObjectiveTerms& t, const DetLossParts& parts) {
  t.det = parts.det.detach();
  t.hm = parts.hm.detach();
  t.wh = parts.wh.detach();
  t.reg = parts.off.detach();
  if (parts.id.defined()) t.id = parts.id.detach();
}

}  // namespace

depth::Intrinsics intrinsics_from_batch(const Tensor& K, core::DType dtype) {
  if (!K.defined() || K.dim() != 3 || K.size(1) != 3 || K.size(2) != 3)
    throw std::invalid_argument("[intrinsics_from_batch] expected K [B, 3, 3], got " +
                                (K.defined() ? core::shape_str(K.sizes()) : std::string("undefined")));
  const int64_t b = K.size(0);
  const std::vector<double> k = K.detach().contiguous().to_vector<double>();
  std::vector<double> k4(size_t(b) * 16, 0.0), inv4(size_t(b) * 16, 0.0);
  for (int64_t n = 0; n < b; ++n) {
    const double* m = &k[size_t(n) * 9];
    auto a = [&](int i, int j) { return m[i * 3 + j]; };
    const double det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1)) -
                       a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0)) +
                       a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    if (!(std::abs(det) > 0.0))
      throw std::invalid_argument("[intrinsics_from_batch] K of image " + std::to_string(n) + " is singular");
    // Adjugate / det (cofactor C_ji at (i, j)).
    std::array<double, 9> inv{};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        const int r0 = (j + 1) % 3, r1 = (j + 2) % 3, c0 = (i + 1) % 3, c1 = (i + 2) % 3;
        inv[size_t(i * 3 + j)] = (a(r0, c0) * a(r1, c1) - a(r0, c1) * a(r1, c0)) / det;
      }
    double* o = &k4[size_t(n) * 16];
    double* q = &inv4[size_t(n) * 16];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        o[i * 4 + j] = a(i, j);
        q[i * 4 + j] = inv[size_t(i * 3 + j)];
      }
    o[15] = q[15] = 1.0;
  }
  depth::Intrinsics r;
  r.K = core::from_vector(k4).reshape({b, 4, 4}).to(dtype);
  r.inv_K = core::from_vector(inv4).reshape({b, 4, 4}).to(dtype);
  return r;
}

ObjectiveTerms depthmot_objective(depth::DLADepth& model, const Tensor& s_det, const Tensor& s_depth,
                                  const Batch& batch, const ObjectiveOptions& options, const Tensor& s_id,
                                  nn::Linear* classifier) {
  const char* who = "depthmot_objective";
  check_batch(batch, options.depth, who);
  if (options.multi_loss == MultiLoss::Uncertainty &&
      (!s_det.defined() || (options.depth && !s_depth.defined())))
    throw std::invalid_argument("[depthmot_objective] expected s_det" +
                                std::string(options.depth ? " and s_depth" : "") +
                                " for --multi_loss uncertainty");
  const Tensor& prev = batch.images[0];
  const Tensor& cur = batch.images[1];
  const Tensor& next = batch.images[2];

  depth::DLADepthOutputs out;
  if (options.depth)
    out = model.forward_all(cur);
  else
    out.heads = model.forward_heads(cur);
  DetOutputs det_out;
  det_out.hm = head(out.heads, "hm", who);
  det_out.wh = head(out.heads, "wh", who);
  det_out.reg = head(out.heads, "reg", who);
  // MotDepthLoss has no ID term; with reid (our extension) FairMOT's joins with its own weight.
  const bool with_id = options.reid && classifier != nullptr && out.heads.count("id") > 0;
  if (with_id) det_out.id = out.heads.at("id");
  const DetLossParts parts =
      det_loss(det_out, batch.det, options.det, with_id ? classifier : nullptr, options.det_norm);

  ObjectiveTerms t;
  fill_det(t, parts);
  const bool uncertainty = options.multi_loss == MultiLoss::Uncertainty;
  t.s_det = uncertainty ? scalar_value(s_det) : 0.0;
  if (parts.id.defined() && uncertainty) t.s_id = scalar_value(s_id);
  if (!options.depth) {
    t.total = scalar(fairmot_total(parts.det, parts.id, s_det, s_id, options));
    return t;
  }

  const Tensor T_prev = model.forward_pose(prev, cur, /*invert=*/true).transform;
  const Tensor T_next = model.forward_pose(cur, next, /*invert=*/false).transform;
  const depth::Intrinsics cam = intrinsics_from_batch(batch.K, cur.dtype());
  const depth::DepthLossResult d =
      depth::depth_loss(out.disps, cur, prev, next, T_prev, T_next, cam.K, cam.inv_K, options.depth_loss);

  if (uncertainty) {
    Tensor total = depth::uncertainty_loss(parts.det, d.loss, s_det, s_depth, options.gamma);
    if (parts.id.defined()) {
      if (!s_id.defined()) throw std::invalid_argument("[depthmot_objective] expected s_id for the ID loss");
      total = total + 0.5 * (core::exp(-s_id) * parts.id + s_id);
    }
    t.total = scalar(total);
    t.s_depth = scalar_value(s_depth);
  } else {
    Tensor total = parts.det + options.gamma * d.loss;
    if (parts.id.defined()) total = total + options.fix_id_weight * parts.id;
    t.total = scalar(total);
  }

  t.depth = d.loss.detach();
  for (const Tensor& s : d.scale_losses) t.depth_scales.push_back(s.detach());
  {
    // The smoothness part for logging (depth_loss reports only the per-scale sums).
    core::NoGradGuard no_grad;
    Tensor smooth;
    for (size_t s = 0; s < out.disps.size(); ++s) {
      const Tensor& disp = out.disps[s].detach();
      const Tensor img = core::upsample_bilinear2d(cur, {disp.size(2), disp.size(3)}, false);
      const Tensor term =
          (options.depth_loss.smooth_weight / double(int64_t(1) << s)) * depth::smoothness_loss(disp, img);
      smooth = smooth.defined() ? smooth + term : term;
    }
    t.smoothness = smooth / double(out.disps.size());
    t.photometric = t.depth - t.smoothness;
  }
  return t;
}

ObjectiveTerms fairmot_objective(nn::DLASeg& model, const Tensor& s_det, const Tensor& s_id,
                                 const Batch& batch, const ObjectiveOptions& options,
                                 nn::Linear* classifier) {
  const char* who = "fairmot_objective";
  check_batch(batch, false, who);
  if (options.multi_loss == MultiLoss::Uncertainty && !s_det.defined())
    throw std::invalid_argument("[fairmot_objective] expected s_det for --multi_loss uncertainty");
  const nn::HeadOutputs heads = model.forward_heads(batch.images[1]);
  DetOutputs det_out;
  det_out.hm = head(heads, "hm", who);
  det_out.wh = head(heads, "wh", who);
  det_out.reg = head(heads, "reg", who);
  const bool with_id = options.reid && classifier != nullptr && heads.count("id") > 0;
  if (with_id) det_out.id = heads.at("id");
  const DetLossParts parts =
      det_loss(det_out, batch.det, options.det, with_id ? classifier : nullptr, options.det_norm);

  ObjectiveTerms t;
  fill_det(t, parts);
  // MotLoss uses --id_weight only as an on/off switch: the raw cross-entropy enters its own weighting.
  const Tensor& id = parts.id;
  t.total = scalar(fairmot_total(parts.det, id, s_det, s_id, options));
  if (options.multi_loss == MultiLoss::Uncertainty) {
    t.s_det = scalar_value(s_det);
    if (id.defined()) t.s_id = scalar_value(s_id);
  }
  return t;
}

}  // namespace depthmot::train
