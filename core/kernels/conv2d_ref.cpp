// Naive reference convolution: the oracle of the fast float kernels and the float64 path.

#include <algorithm>
#include <vector>

#include "core/kernels/conv2d.h"
#include "core/kernels/loops.h"

namespace depthmot::core::kernels {

namespace {
// Work per parallel item large enough to be worth a thread.
int64_t grain(int64_t work_per_item) {
  return std::max<int64_t>(1, (int64_t(1) << 16) / std::max<int64_t>(work_per_item, 1));
}
}  // namespace

template <class T>
void conv2d_forward_ref(const ConvGeometry& p, const T* input, const T* weight, const T* bias, T* out) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group();
  const int64_t kh = p.kernel_h, kw = p.kernel_w;
  const int64_t work = p.out_h * p.out_w * cig * kh * kw;
  // One item per (image, output channel).
  parallel_for(p.batch * p.out_channels, grain(work), [&](int64_t begin, int64_t end) {
    for (int64_t item = begin; item < end; ++item) {
      const int64_t n = item / p.out_channels, o = item % p.out_channels, g = o / cog;
      const T* w = weight + o * cig * kh * kw;
      T* y = out + item * p.out_h * p.out_w;
      for (int64_t oy = 0; oy < p.out_h; ++oy)
        for (int64_t ox = 0; ox < p.out_w; ++ox) {
          double acc = bias ? double(bias[o]) : 0.0;
          for (int64_t c = 0; c < cig; ++c) {
            const T* x = input + ((n * p.in_channels) + g * cig + c) * p.in_h * p.in_w;
            for (int64_t i = 0; i < kh; ++i) {
              const int64_t iy = oy * p.stride_h - p.pad_h + i * p.dil_h;
              if (iy < 0 || iy >= p.in_h) continue;
              for (int64_t j = 0; j < kw; ++j) {
                const int64_t ix = ox * p.stride_w - p.pad_w + j * p.dil_w;
                if (ix < 0 || ix >= p.in_w) continue;
                acc += double(x[iy * p.in_w + ix]) * double(w[(c * kh + i) * kw + j]);
              }
            }
          }
          y[oy * p.out_w + ox] = T(acc);
        }
    }
  });
}

template <class T>
void conv2d_backward_input_ref(const ConvGeometry& p, const T* grad_out, const T* weight, T* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group();
  const int64_t kh = p.kernel_h, kw = p.kernel_w;
  const int64_t work = p.out_h * p.out_w * cog * kh * kw;
  // One item per (image, input channel): it owns its plane of grad_input.
  parallel_for(p.batch * p.in_channels, grain(work), [&](int64_t begin, int64_t end) {
    std::vector<double> acc(size_t(p.in_h * p.in_w));
    for (int64_t item = begin; item < end; ++item) {
      const int64_t n = item / p.in_channels, ci = item % p.in_channels, g = ci / cig, c = ci % cig;
      std::fill(acc.begin(), acc.end(), 0.0);
      for (int64_t oo = 0; oo < cog; ++oo) {
        const int64_t o = g * cog + oo;
        const T* gy = grad_out + (n * p.out_channels + o) * p.out_h * p.out_w;
        const T* w = weight + (o * cig + c) * kh * kw;
        for (int64_t oy = 0; oy < p.out_h; ++oy)
          for (int64_t ox = 0; ox < p.out_w; ++ox) {
            const double gv = double(gy[oy * p.out_w + ox]);
            for (int64_t i = 0; i < kh; ++i) {
              const int64_t iy = oy * p.stride_h - p.pad_h + i * p.dil_h;
              if (iy < 0 || iy >= p.in_h) continue;
              for (int64_t j = 0; j < kw; ++j) {
                const int64_t ix = ox * p.stride_w - p.pad_w + j * p.dil_w;
                if (ix < 0 || ix >= p.in_w) continue;
                acc[size_t(iy * p.in_w + ix)] += gv * double(w[i * kw + j]);
              }
            }
          }
      }
      T* gx = grad_input + item * p.in_h * p.in_w;
      for (int64_t i = 0; i < p.in_h * p.in_w; ++i) gx[i] = T(acc[size_t(i)]);
    }
  });
}

template <class T>
void conv2d_backward_weight_ref(const ConvGeometry& p, const T* input, const T* grad_out, T* grad_weight,
                                T* grad_bias) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group();
  const int64_t kh = p.kernel_h, kw = p.kernel_w;
  const int64_t work = p.batch * p.out_h * p.out_w * cig * kh * kw;
  // One item per output channel: it owns its weight rows and its bias entry.
  parallel_for(p.out_channels, grain(work), [&](int64_t begin, int64_t end) {
    for (int64_t o = begin; o < end; ++o) {
      const int64_t g = o / cog;
      double bsum = 0.0;
      std::vector<double> acc(size_t(cig * kh * kw), 0.0);
      for (int64_t n = 0; n < p.batch; ++n) {
        const T* gy = grad_out + (n * p.out_channels + o) * p.out_h * p.out_w;
        for (int64_t oy = 0; oy < p.out_h; ++oy)
          for (int64_t ox = 0; ox < p.out_w; ++ox) {
            const double gv = double(gy[oy * p.out_w + ox]);
            bsum += gv;
            if (!grad_weight) continue;
            for (int64_t c = 0; c < cig; ++c) {
              const T* x = input + (n * p.in_channels + g * cig + c) * p.in_h * p.in_w;
              for (int64_t i = 0; i < kh; ++i) {
                const int64_t iy = oy * p.stride_h - p.pad_h + i * p.dil_h;
                if (iy < 0 || iy >= p.in_h) continue;
                for (int64_t j = 0; j < kw; ++j) {
                  const int64_t ix = ox * p.stride_w - p.pad_w + j * p.dil_w;
                  if (ix < 0 || ix >= p.in_w) continue;
                  acc[size_t((c * kh + i) * kw + j)] += gv * double(x[iy * p.in_w + ix]);
                }
              }
            }
          }
      }
      if (grad_weight)
        for (int64_t e = 0; e < cig * kh * kw; ++e) grad_weight[o * cig * kh * kw + e] = T(acc[size_t(e)]);
      if (grad_bias) grad_bias[o] = T(bsum);
    }
  });
}

#define DM_INSTANTIATE(T)                                                                     \
  template void conv2d_forward_ref<T>(const ConvGeometry&, const T*, const T*, const T*, T*); \
  template void conv2d_backward_input_ref<T>(const ConvGeometry&, const T*, const T*, T*);    \
  template void conv2d_backward_weight_ref<T>(const ConvGeometry&, const T*, const T*, T*, T*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
