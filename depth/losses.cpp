#include "depth/losses.h"

#include <stdexcept>
#include <string>

#include "core/autograd/grad_mode.h"
#include "core/ops/elementwise.h"
#include "core/ops/photometric.h"
#include "core/ops/pool.h"
#include "core/ops/reduce.h"
#include "core/ops/resize.h"
#include "core/ops/shape_ops.h"
#include "core/shape.h"
#include "depth/camera.h"
#include "depth/geometry.h"

namespace depthmot::depth {

namespace {

void check_images(const Tensor& a, const Tensor& b, const char* op) {
  if (a.dim() != 4 || a.sizes() != b.sizes())
    throw std::invalid_argument(std::string("[") + op +
                                "] expected two [B, C, H, W] tensors of one shape, got " +
                                core::shape_str(a.sizes()) + " and " + core::shape_str(b.sizes()));
}

Tensor pool3(const Tensor& x) {
  return core::avg_pool2d(x, core::Pool2dOptions{{3, 3}, {1, 1}, {0, 0}});
}

}  // namespace

Tensor ssim(const Tensor& x, const Tensor& y) {
  check_images(x, y, "ssim");
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  const Tensor xp = core::pad(x, {1, 1, 1, 1}, core::PadMode::Reflect);
  const Tensor yp = core::pad(y, {1, 1, 1, 1}, core::PadMode::Reflect);
  const Tensor mu_x = pool3(xp), mu_y = pool3(yp);
  const Tensor sigma_x = pool3(xp * xp) - mu_x * mu_x;
  const Tensor sigma_y = pool3(yp * yp) - mu_y * mu_y;
  const Tensor sigma_xy = pool3(xp * yp) - mu_x * mu_y;
  const Tensor n = (2.0 * mu_x * mu_y + c1) * (2.0 * sigma_xy + c2);
  const Tensor d = (mu_x * mu_x + mu_y * mu_y + c1) * (sigma_x + sigma_y + c2);
  return core::clamp((1.0 - n / d) / 2.0, 0.0, 1.0);
}

Tensor photometric_error(const Tensor& pred, const Tensor& target) {
  check_images(pred, target, "photometric_error");
  return core::photometric_error(pred, target, 0.85);
}

Tensor smoothness_loss(const Tensor& disp, const Tensor& img) {
  if (disp.dim() != 4 || img.dim() != 4 || disp.size(1) != 1 || disp.size(0) != img.size(0) ||
      disp.size(2) != img.size(2) || disp.size(3) != img.size(3) || disp.size(2) < 2 || disp.size(3) < 2)
    throw std::invalid_argument(
        "[smoothness_loss] expected disp [B, 1, h, w] and img [B, C, h, w] with h, w >= 2, got " +
        core::shape_str(disp.sizes()) + " and " + core::shape_str(img.sizes()));
  const int64_t h = disp.size(2), w = disp.size(3);
  const Tensor d = disp / (core::mean(disp, {2, 3}, true) + 1e-7);
  const Tensor dx = core::abs(d.narrow(3, 0, w - 1) - d.narrow(3, 1, w - 1));
  const Tensor dy = core::abs(d.narrow(2, 0, h - 1) - d.narrow(2, 1, h - 1));
  const Tensor ix = core::mean(core::abs(img.narrow(3, 0, w - 1) - img.narrow(3, 1, w - 1)), {1}, true);
  const Tensor iy = core::mean(core::abs(img.narrow(2, 0, h - 1) - img.narrow(2, 1, h - 1)), {1}, true);
  return core::mean(dx * core::exp(-ix)) + core::mean(dy * core::exp(-iy));
}

DepthLossResult depth_loss(const std::vector<Tensor>& disps, const Tensor& target, const Tensor& prev,
                           const Tensor& next, const Tensor& T_prev, const Tensor& T_next, const Tensor& K,
                           const Tensor& inv_K, const DepthLossOptions& options) {
  check_images(target, prev, "depth_loss");
  check_images(target, next, "depth_loss");
  if (disps.empty()) throw std::invalid_argument("[depth_loss] expected at least one disparity scale, got 0");
  const int64_t b = target.size(0), h = target.size(2), w = target.size(3);
  for (const Tensor& T : {T_prev, T_next})
    if (T.dim() != 3 || T.size(0) != b || T.size(1) != 4 || T.size(2) != 4)
      throw std::invalid_argument("[depth_loss] expected poses [" + std::to_string(b) + ", 4, 4], got " +
                                  core::shape_str(T.sizes()));
  for (const Tensor& d : disps)
    if (d.dim() != 4 || d.size(0) != b || d.size(1) != 1)
      throw std::invalid_argument("[depth_loss] expected disparities [" + std::to_string(b) +
                                  ", 1, h, w], got " + core::shape_str(d.sizes()));

  // The identity errors do not depend on the network outputs; computed once (the noise is per scale).
  Tensor identity;
  {
    core::NoGradGuard no_grad;
    identity = core::cat({depth::photometric_error(prev, target), depth::photometric_error(next, target)}, 1);
  }
  core::Generator& gen = options.gen ? *options.gen : core::default_generator();

  DepthLossResult r;
  Tensor total;
  for (size_t s = 0; s < disps.size(); ++s) {
    const Tensor disp_full = core::upsample_bilinear2d(disps[s], {h, w}, false);
    const Tensor depth = disp_to_depth(disp_full, options.min_depth, options.max_depth).depth;
    const Tensor warp_prev =
        core::grid_sample(prev, reproject(depth, inv_K, K, T_prev), core::GridPadding::Border, false);
    const Tensor warp_next =
        core::grid_sample(next, reproject(depth, inv_K, K, T_next), core::GridPadding::Border, false);
    Tensor id = identity;
    if (options.identity_noise) id = id + core::randn(id.sizes(), id.dtype(), &gen) * 1e-5;
    const Tensor combined = core::cat(
        {id, depth::photometric_error(warp_prev, target), depth::photometric_error(warp_next, target)}, 1);
    Tensor loss = core::mean(core::min(combined, 1).values);

    const Tensor& disp = disps[s];
    const Tensor img = core::upsample_bilinear2d(target, {disp.size(2), disp.size(3)}, false);
    const double weight = options.smooth_weight / double(int64_t(1) << s);
    loss = loss + weight * smoothness_loss(disp, img);

    r.scale_losses.push_back(loss);
    r.warped_prev.push_back(warp_prev);
    r.warped_next.push_back(warp_next);
    total = total.defined() ? total + loss : loss;
  }
  r.loss = total / double(disps.size());
  return r;
}

Tensor uncertainty_loss(const Tensor& det, const Tensor& depth, const Tensor& s_det, const Tensor& s_depth,
                        double gamma) {
  return 0.5 * (core::exp(-s_det) * det + core::exp(-s_depth) * (gamma * depth) + s_det + s_depth);
}

}  // namespace depthmot::depth
