#pragma once
// monodepth2's photometric reprojection error in one pass each way (raw pointers, no autograd):
//   out[n, 0, i, j] = w / C sum_c dssim(pred, target)[n, c, i, j] + (1 - w) / C sum_c |target - pred|
// with dssim = clamp((1 - SSIM_n / SSIM_d) / 2, 0, 1), SSIM over reflection-padded (1 pixel) 3x3 windows:
//   mu_x, mu_y, E[x^2], E[y^2], E[x y] = window means, sigma_x = E[x^2] - mu_x^2 (likewise y, xy),
//   SSIM_n = (2 mu_x mu_y + C1) (2 sigma_xy + C2), SSIM_d = (mu_x^2 + mu_y^2 + C1) (sigma_x + sigma_y + C2),
//   C1 = 0.01^2, C2 = 0.03^2.
// Layouts (contiguous): pred, target [N, C, H, W] with H, W >= 2; out and grad_out [N, 1, H, W].
// Gradients follow the unfused chain's conventions: clamp passes the gradient where 0 <= dssim <= 1, abs has
// gradient 0 at 0. Threads split the image rows of both passes; each source row of the backward pass is
// written by one thread (the window sums are gathered, not scattered), so results do not depend on the
// thread count. The `*_ref` twins loop over output pixels and scatter, used as test oracles.

#include <cstdint>

namespace depthmot::core::kernels {

struct PhotometricParams {
  int64_t n = 0, c = 0, h = 0, w = 0;
  double ssim_weight = 0.85;  // w above
};

template <class T>
void photometric_forward(const PhotometricParams& p, const T* pred, const T* target, T* out);
template <class T>
void photometric_forward_ref(const PhotometricParams& p, const T* pred, const T* target, T* out);

/// grad_pred, grad_target [N, C, H, W] (fully overwritten); either may be null (not computed).
template <class T>
void photometric_backward(const PhotometricParams& p, const T* grad_out, const T* pred, const T* target,
                          T* grad_pred, T* grad_target);
template <class T>
void photometric_backward_ref(const PhotometricParams& p, const T* grad_out, const T* pred, const T* target,
                              T* grad_pred, T* grad_target);

}  // namespace depthmot::core::kernels
