#include "core/ops/photometric.h"

#include <cmath>

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/photometric.h"
#include "core/profiler.h"

namespace depthmot::core {

Tensor photometric_error(const Tensor& pred, const Tensor& target, double ssim_weight) {
  DM_PROFILE_OP("photometric_error");
  const char* op = "photometric_error";
  DM_CHECK(pred.defined() && target.defined(), op, "expected defined pred and target");
  DM_CHECK(pred.dim() == 4 && pred.sizes() == target.sizes(), op,
           "expected pred and target [N, C, H, W] of one shape, got ", pred.sizes(), " and ", target.sizes());
  DM_CHECK(pred.size(2) >= 2 && pred.size(3) >= 2, op,
           "expected H, W >= 2 (reflection padding of 1), got input ", pred.sizes());
  DM_CHECK(pred.size(1) >= 1, op, "expected at least one channel, got input ", pred.sizes());
  DM_CHECK(is_floating(pred.dtype()) && pred.dtype() == target.dtype(), op,
           "expected float32 or float64 inputs of one dtype, got ", dtype_name(pred.dtype()), " and ",
           dtype_name(target.dtype()));
  DM_CHECK(std::isfinite(ssim_weight) && ssim_weight >= 0 && ssim_weight <= 1, op,
           "expected ssim_weight in [0, 1], got ", ssim_weight);
  kernels::PhotometricParams p;
  p.n = pred.size(0);
  p.c = pred.size(1);
  p.h = pred.size(2);
  p.w = pred.size(3);
  p.ssim_weight = ssim_weight;
  const Tensor pc = pred.contiguous(), tc = target.contiguous();
  Tensor out = empty({p.n, 1, p.h, p.w}, pred.dtype());
  dispatch_floating(pred.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    kernels::photometric_forward<T>(p, pc.data<T>(), tc.data<T>(), out.data<T>());
  });
  const bool need_pred = pred.requires_grad(), need_target = target.requires_grad();
  return record(op, out, {pred, target},
                [p, pd = save(pc), td = save(tc), need_pred, need_target](const Tensor& g) {
                  const Tensor go = g.contiguous();
                  const Tensor &x = pd.get(), &y = td.get();
                  Tensor gp = need_pred ? empty(x.sizes(), x.dtype()) : Tensor();
                  Tensor gt = need_target ? empty(y.sizes(), y.dtype()) : Tensor();
                  dispatch_floating(x.dtype(), "photometric_error_backward", [&](auto tag) {
                    using T = decltype(tag);
                    kernels::photometric_backward<T>(p, go.data<T>(), x.data<T>(), y.data<T>(),
                                                     need_pred ? gp.data<T>() : nullptr,
                                                     need_target ? gt.data<T>() : nullptr);
                  });
                  return std::vector<Tensor>{gp, gt};
                });
}

}  // namespace depthmot::core
