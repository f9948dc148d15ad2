// The naive references of the deformable convolution kernels (deform_conv2d.h): direct loops in double.

#include <cmath>
#include <cstdint>
#include <vector>

#include "core/kernels/deform_conv2d.h"

namespace depthmot::core::kernels {
namespace {

// The four neighbours of a sampling point, in the order (y0, x0), (y0, x0 + 1), (y0 + 1, x0), (y0 + 1, x0 +
// 1). Neighbours outside the image have weight 0, valid 0 and index 0 (used by the reference).
template <class T>
struct Corners {
  int64_t idx[4] = {0, 0, 0, 0};
  T w[4] = {0, 0, 0, 0};
  T valid[4] = {0, 0, 0, 0};
  T lh = 0, lw = 0;  // fractional parts of y and x
};

template <class T>
Corners<T> corners(T y, T x, int64_t h, int64_t w) {
  Corners<T> c;
  if (!(y > T(-1) && x > T(-1) && y < T(h) && x < T(w))) return c;
  const T yf = std::floor(y), xf = std::floor(x);
  const int64_t y0 = int64_t(yf), x0 = int64_t(xf);
  c.lh = y - yf;
  c.lw = x - xf;
  const T hh = 1 - c.lh, hw = 1 - c.lw;
  const bool ok[4] = {y0 >= 0 && x0 >= 0, y0 >= 0 && x0 + 1 < w, y0 + 1 < h && x0 >= 0,
                      y0 + 1 < h && x0 + 1 < w};
  const T wt[4] = {hh * hw, hh * c.lw, c.lh * hw, c.lh * c.lw};
  const int64_t at[4] = {y0 * w + x0, y0 * w + x0 + 1, (y0 + 1) * w + x0, (y0 + 1) * w + x0 + 1};
  for (int q = 0; q < 4; ++q)
    if (ok[q]) {
      c.idx[q] = at[q];
      c.w[q] = wt[q];
      c.valid[q] = 1;
    }
  return c;
}

// Sample of one channel (unmasked) and its derivatives along y and x, all in double.
struct RefSample {
  Corners<double> c;
  double val = 0, dy = 0, dx = 0;
};

template <class T>
RefSample ref_sample(const T* plane, double y, double x, int64_t h, int64_t w) {
  RefSample s;
  s.c = corners<double>(y, x, h, w);
  double v[4];
  for (int q = 0; q < 4; ++q) v[q] = s.c.valid[q] != 0 ? double(plane[s.c.idx[q]]) : 0.0;
  for (int q = 0; q < 4; ++q) s.val += s.c.w[q] * v[q];
  s.dy = (1 - s.c.lw) * (v[2] - v[0]) + s.c.lw * (v[3] - v[1]);
  s.dx = (1 - s.c.lh) * (v[1] - v[0]) + s.c.lh * (v[3] - v[2]);
  return s;
}

}  // namespace

template <class T>
void deform_conv2d_forward_ref(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                               const T* weight, const T* bias, T* output) {
  const int64_t ho = p.out_h, wo = p.out_w, np = ho * wo, kk = p.kernel_h * p.kernel_w;
  const int64_t cig = p.in_per_group(), cog = p.out_per_group();
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t co = 0; co < p.out_channels; ++co)
      for (int64_t oy = 0; oy < ho; ++oy)
        for (int64_t ox = 0; ox < wo; ++ox) {
          const int64_t pix = oy * wo + ox, g = co / cog;
          double acc = bias ? double(bias[co]) : 0.0;
          for (int64_t cl = 0; cl < cig; ++cl)
            for (int64_t k = 0; k < kk; ++k) {
              const double y = double(oy * p.stride_h - p.pad_h + (k / p.kernel_w) * p.dil_h) +
                               double(offset[(n * 2 * kk + 2 * k) * np + pix]);
              const double x = double(ox * p.stride_w - p.pad_w + (k % p.kernel_w) * p.dil_w) +
                               double(offset[(n * 2 * kk + 2 * k + 1) * np + pix]);
              const double m = mask ? double(mask[(n * kk + k) * np + pix]) : 1.0;
              const T* plane = input + (n * p.in_channels + g * cig + cl) * p.in_h * p.in_w;
              acc +=
                  double(weight[(co * cig + cl) * kk + k]) * m * ref_sample(plane, y, x, p.in_h, p.in_w).val;
            }
          output[(n * p.out_channels + co) * np + pix] = T(acc);
        }
}

template <class T>
void deform_conv2d_backward_ref(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                                const T* weight, const T* grad_output, T* grad_input, T* grad_offset,
                                T* grad_mask, T* grad_weight, T* grad_bias) {
  const int64_t ho = p.out_h, wo = p.out_w, np = ho * wo, kk = p.kernel_h * p.kernel_w,
                plane = p.in_h * p.in_w;
  const int64_t cig = p.in_per_group(), cog = p.out_per_group();
  std::vector<double> gi(size_t(p.batch * p.in_channels * plane)), go(size_t(p.batch * 2 * kk * np)),
      gm(size_t(p.batch * kk * np));
  std::vector<double> gw(size_t(p.out_channels * cig * kk)), gb(size_t(p.out_channels));
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t co = 0; co < p.out_channels; ++co)
      for (int64_t pix = 0; pix < np; ++pix) {
        const int64_t oy = pix / wo, ox = pix % wo, g = co / cog;
        const double gy = grad_output[(n * p.out_channels + co) * np + pix];
        gb[size_t(co)] += gy;
        for (int64_t cl = 0; cl < cig; ++cl)
          for (int64_t k = 0; k < kk; ++k) {
            const int64_t oyc = (n * 2 * kk + 2 * k) * np + pix, oxc = oyc + np, mc = (n * kk + k) * np + pix;
            const double y =
                double(oy * p.stride_h - p.pad_h + (k / p.kernel_w) * p.dil_h) + double(offset[oyc]);
            const double x =
                double(ox * p.stride_w - p.pad_w + (k % p.kernel_w) * p.dil_w) + double(offset[oxc]);
            const double m = mask ? double(mask[mc]) : 1.0;
            const int64_t ci = g * cig + cl;
            const RefSample s = ref_sample(input + (n * p.in_channels + ci) * plane, y, x, p.in_h, p.in_w);
            const double wv = weight[(co * cig + cl) * kk + k];
            gw[size_t((co * cig + cl) * kk + k)] += gy * m * s.val;
            gm[size_t(mc)] += gy * wv * s.val;
            go[size_t(oyc)] += gy * wv * m * s.dy;
            go[size_t(oxc)] += gy * wv * m * s.dx;
            for (int q = 0; q < 4; ++q)
              if (s.c.valid[q] != 0)
                gi[size_t((n * p.in_channels + ci) * plane + s.c.idx[q])] += gy * wv * m * s.c.w[q];
          }
      }
  auto store = [](const std::vector<double>& src, T* dst) {
    if (dst)
      for (size_t i = 0; i < src.size(); ++i) dst[i] = T(src[i]);
  };
  store(gi, grad_input);
  store(go, grad_offset);
  store(gm, grad_mask);
  store(gw, grad_weight);
  store(gb, grad_bias);
}

#define DM_INSTANTIATE(T)                                                                                  \
  template void deform_conv2d_forward_ref<T>(const ConvGeometry&, const T*, const T*, const T*, const T*,  \
                                             const T*, T*);                                                \
  template void deform_conv2d_backward_ref<T>(const ConvGeometry&, const T*, const T*, const T*, const T*, \
                                              const T*, T*, T*, T*, T*, T*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
