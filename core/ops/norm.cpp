#include "core/ops/norm.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/batch_norm.h"
#include "core/ops/activation.h"
#include "core/ops/elementwise.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

// A per-channel parameter [channels] of x's dtype, if defined; `x_name` names x in the message.
void check_channel_param(const char* op, const char* what, const Tensor& t, int64_t channels,
                         const char* x_name, const Tensor& x) {
  if (!t.defined()) return;
  DM_CHECK(t.dim() == 1 && t.size(0) == channels, op, "expected ", what, " of shape ", Shape{channels},
           " for ", x_name, " ", x.sizes(), ", got ", t.sizes());
  DM_CHECK(t.dtype() == x.dtype(), op, "expected ", what, " of dtype ", dtype_name(x.dtype()), ", got ",
           dtype_name(t.dtype()));
}

// A contiguous float64 copy (never a view of t, so later in-place updates of t cannot reach it).
Tensor owned_f64(const Tensor& t) {
  return t.detach().to(DType::Float64).clone();
}

}  // namespace

namespace {

Tensor batch_norm_impl(const char* op, const Tensor& x, const Tensor& weight, const Tensor& bias,
                       const Tensor& running_mean, const Tensor& running_var, bool training, double momentum,
                       double eps, const Tensor& residual, bool relu, const StatsAllReduce* sync) {
  DM_PROFILE_OP(op);
  DM_CHECK(x.defined(), op, "expected a defined input, got an undefined one");
  DM_CHECK(x.dim() == 4, op, "expected a 4-D input [N, C, H, W], got ", x.sizes());
  DM_CHECK(is_floating(x.dtype()), op, "expected a float32 or float64 tensor, got ", dtype_name(x.dtype()));
  const int64_t c = x.size(1);
  int64_t m = x.size(0) * x.size(2) * x.size(3);
  check_channel_param(op, "weight", weight, c, "input", x);
  check_channel_param(op, "bias", bias, c, "input", x);
  check_channel_param(op, "running_mean", running_mean, c, "input", x);
  check_channel_param(op, "running_var", running_var, c, "input", x);
  DM_CHECK(running_mean.defined() == running_var.defined(), op,
           "expected both running_mean and running_var or neither, got only ",
           running_mean.defined() ? "running_mean" : "running_var");
  DM_CHECK(training || running_mean.defined(), op,
           "expected running_mean and running_var in eval mode, got neither");
  if (!training) sync = nullptr;
  DM_CHECK(!training || sync || m > 1, op, "expected more than 1 value per channel when training, got input ",
           x.sizes());
  if (residual.defined()) {
    DM_CHECK(residual.sizes() == x.sizes() && residual.dtype() == x.dtype(), op,
             "expected a residual of the input's shape ", x.sizes(), " and dtype ", dtype_name(x.dtype()),
             ", got ", residual.sizes(), " ", dtype_name(residual.dtype()));
  }

  const Tensor xc = x.contiguous();
  const kernels::BatchNormParams p{x.size(0), c, x.size(2) * x.size(3)};
  Tensor mean = empty({c}, DType::Float64), invstd = empty({c}, DType::Float64);
  double* mp = mean.data<double>();
  double* ip = invstd.data<double>();
  if (training) {
    std::vector<double> var(static_cast<size_t>(c));
    dispatch_floating(x.dtype(), op, [&](auto tag) {
      using T = decltype(tag);
      kernels::batch_norm_stats<T>(p, xc.data<T>(), mp, var.data());
    });
    if (sync) {
      // [sum x, sum x^2, M] over the processes (in double, from each one's exact two-pass statistics).
      std::vector<double> sums(size_t(2 * c + 1));
      for (int64_t i = 0; i < c; ++i) {
        sums[size_t(i)] = double(m) * mp[i];
        sums[size_t(c + i)] = double(m) * (var[size_t(i)] + mp[i] * mp[i]);
      }
      sums[size_t(2 * c)] = double(m);
      (*sync)(sums.data(), int64_t(sums.size()));
      m = int64_t(sums[size_t(2 * c)]);
      DM_CHECK(m > 1, op, "expected more than 1 value per channel over all processes, got ", m);
      for (int64_t i = 0; i < c; ++i) {
        mp[i] = sums[size_t(i)] / double(m);
        var[size_t(i)] = std::max(0.0, sums[size_t(c + i)] / double(m) - mp[i] * mp[i]);
      }
    }
    for (int64_t i = 0; i < c; ++i) ip[i] = 1.0 / std::sqrt(var[size_t(i)] + eps);
    if (running_mean.defined()) {
      Tensor rm = owned_f64(running_mean), rv = owned_f64(running_var);
      double *rmp = rm.data<double>(), *rvp = rv.data<double>();
      const double unbias = double(m) / double(m - 1);
      for (int64_t i = 0; i < c; ++i) {
        rmp[i] = (1 - momentum) * rmp[i] + momentum * mp[i];
        rvp[i] = (1 - momentum) * rvp[i] + momentum * var[size_t(i)] * unbias;
      }
      NoGradGuard guard;
      running_mean.copy_(rm);
      running_var.copy_(rv);
    }
  } else {
    Tensor rm = owned_f64(running_mean), rv = owned_f64(running_var);
    for (int64_t i = 0; i < c; ++i) {
      mp[i] = rm.data<double>()[i];
      ip[i] = 1.0 / std::sqrt(rv.data<double>()[i] + eps);
    }
  }

  const Tensor wc = weight.defined() ? weight.contiguous() : Tensor();
  const Tensor bc = bias.defined() ? bias.contiguous() : Tensor();
  const Tensor rc = residual.defined() ? residual.contiguous() : Tensor();
  Tensor y = empty(x.sizes(), x.dtype());
  dispatch_floating(x.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    kernels::batch_norm_forward<T>(p, xc.data<T>(), mp, ip, wc.defined() ? wc.data<T>() : nullptr,
                                   bc.defined() ? bc.data<T>() : nullptr, y.data<T>(),
                                   rc.defined() ? rc.data<T>() : nullptr, relu);
  });

  const bool need_x = x.requires_grad(), need_w = weight.defined() && weight.requires_grad(),
             need_b = bias.defined() && bias.requires_grad(),
             need_r = residual.defined() && residual.requires_grad();
  // The residual's gradient is the (ReLU-masked) output gradient itself; without one the mask is applied
  // inside the kernel, so no masked copy is made.
  const bool track = needs_grad({x, weight, bias, residual});
  std::optional<kernels::BatchNormSync> bsync;
  if (sync) bsync = kernels::BatchNormSync{*sync, double(m)};
  return record(op, y, {x, weight, bias, residual},
                [xd = save(xc), wd = save(wc), yd = relu && track ? save(y) : SavedTensor(), mean, invstd, p,
                 training, need_x, need_w, need_b, need_r, bsync](const Tensor& grad) {
                  Tensor g = grad.contiguous();
                  Tensor gr;
                  if (need_r) g = gr = yd.defined() ? relu_backward(g, yd.get()) : g;
                  const Tensor mask = yd.defined() && !need_r ? yd.get() : Tensor();
                  const Tensor& xs = xd.get();
                  const Tensor& ws = wd.get();
                  Tensor gx = need_x ? empty(xs.sizes(), xs.dtype()) : Tensor();
                  Tensor gw = need_w ? empty({p.c}, xs.dtype()) : Tensor();
                  Tensor gb = need_b ? empty({p.c}, xs.dtype()) : Tensor();
                  dispatch_floating(xs.dtype(), "batch_norm2d_backward", [&](auto tag) {
                    using T = decltype(tag);
                    kernels::batch_norm_backward<T>(
                        p, training, g.data<T>(), xs.data<T>(), mean.data<double>(), invstd.data<double>(),
                        ws.defined() ? ws.data<T>() : nullptr, need_x ? gx.data<T>() : nullptr,
                        need_w ? gw.data<T>() : nullptr, need_b ? gb.data<T>() : nullptr,
                        mask.defined() ? mask.data<T>() : nullptr, bsync ? &*bsync : nullptr);
                  });
                  return std::vector<Tensor>{gx, gw, gb, gr};
                });
}

}  // namespace

Tensor batch_norm2d(const Tensor& x, const Tensor& weight, const Tensor& bias, const Tensor& running_mean,
                    const Tensor& running_var, bool training, double momentum, double eps,
                    const StatsAllReduce* sync) {
  return batch_norm_impl("batch_norm2d", x, weight, bias, running_mean, running_var, training, momentum, eps,
                         Tensor(), false, sync);
}

Tensor batch_norm2d_act(const Tensor& x, const Tensor& weight, const Tensor& bias, const Tensor& running_mean,
                        const Tensor& running_var, bool training, double momentum, double eps,
                        const Tensor& residual, bool relu, const StatsAllReduce* sync) {
  return batch_norm_impl(relu ? (residual.defined() ? "batch_norm2d_add_relu" : "batch_norm2d_relu")
                              : (residual.defined() ? "batch_norm2d_add" : "batch_norm2d"),
                         x, weight, bias, running_mean, running_var, training, momentum, eps, residual, relu,
                         sync);
}

FoldedConv fold_batch_norm(const Tensor& conv_weight, const Tensor& conv_bias, const Tensor& bn_weight,
                           const Tensor& bn_bias, const Tensor& running_mean, const Tensor& running_var,
                           double eps) {
  DM_PROFILE_OP("fold_batch_norm");
  const char* op = "fold_batch_norm";
  DM_CHECK(conv_weight.defined() && running_mean.defined() && running_var.defined(), op,
           "expected a defined conv weight, running_mean and running_var, got an undefined one");
  DM_CHECK(conv_weight.dim() == 4, op, "expected a 4-D conv weight [C_out, C_in / groups, kH, kW], got ",
           conv_weight.sizes());
  DM_CHECK(is_floating(conv_weight.dtype()), op, "expected a float32 or float64 tensor, got ",
           dtype_name(conv_weight.dtype()));
  const int64_t c = conv_weight.size(0);
  check_channel_param(op, "conv bias", conv_bias, c, "conv weight", conv_weight);
  check_channel_param(op, "bn weight", bn_weight, c, "conv weight", conv_weight);
  check_channel_param(op, "bn bias", bn_bias, c, "conv weight", conv_weight);
  check_channel_param(op, "running_mean", running_mean, c, "conv weight", conv_weight);
  check_channel_param(op, "running_var", running_var, c, "conv weight", conv_weight);
  Tensor scale = rsqrt(running_var + eps);
  if (bn_weight.defined()) scale = scale * bn_weight;
  FoldedConv f;
  f.weight = conv_weight * scale.view({c, 1, 1, 1});
  Tensor shifted = conv_bias.defined() ? conv_bias - running_mean : neg(running_mean);
  f.bias = shifted * scale;
  if (bn_bias.defined()) f.bias = f.bias + bn_bias;
  return f;
}

}  // namespace depthmot::core
