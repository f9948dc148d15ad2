#include "core/kernels/batch_norm.h"

#include <algorithm>
#include <cmath>
#include <type_traits>
#include <vector>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "core/kernels/loops.h"

namespace depthmot::core::kernels {
namespace {

// Rows are the N * C planes of HW elements; a plane's channel is row % C.
int64_t plane_grain(const BatchNormParams& p) {
  return std::max<int64_t>(1, (int64_t(1) << 15) / std::max<int64_t>(p.hw, 1));
}

// sum(a) and sum(a * b) over one plane, each in double (vectorised, fixed order); a counts only where
// mask > 0 when mask is given.
template <class T>
void plane_sums(const T* a, const T* b, const T* mask, double shift, int64_t n, double& s1, double& s2) {
  double x1 = 0, x2 = 0;
  if (mask) {
    int64_t j = 0;
#if defined(__AVX512F__)
    // GCC leaves the masked loop scalar and branchy (the mask is ~50 % random after a ReLU): by hand.
    if constexpr (std::is_same_v<T, float>) {
      __m512d v1 = _mm512_setzero_pd(), v2 = _mm512_setzero_pd();
      const __m512d sh = _mm512_set1_pd(shift);
      for (; j + 8 <= n; j += 8) {
        const __mmask8 k = _mm256_cmp_ps_mask(_mm256_loadu_ps(mask + j), _mm256_setzero_ps(), _CMP_GT_OQ);
        const __m512d g = _mm512_maskz_cvtps_pd(k, _mm256_loadu_ps(a + j));
        v1 = _mm512_add_pd(v1, g);
        v2 = _mm512_fmadd_pd(g, _mm512_sub_pd(_mm512_cvtps_pd(_mm256_loadu_ps(b + j)), sh), v2);
      }
      x1 = _mm512_reduce_add_pd(v1);
      x2 = _mm512_reduce_add_pd(v2);
    }
#endif
    for (; j < n; ++j) {
      const double g = mask[j] > 0 ? double(a[j]) : 0.0;
      x1 += g;
      x2 += g * (double(b[j]) - shift);
    }
  } else {
#pragma omp simd reduction(+ : x1, x2)
    for (int64_t j = 0; j < n; ++j) {
      double g = double(a[j]);
      x1 += g;
      x2 += g * (double(b[j]) - shift);
    }
  }
  s1 = x1;
  s2 = x2;
}

}  // namespace

template <class T>
void batch_norm_stats(const BatchNormParams& p, const T* x, double* mean, double* var) {
  const int64_t rows = p.n * p.c, m = p.n * p.hw;
  // Shifting by one sample per channel keeps sum(d^2) - sum(d)^2 / M accurate when |mean| >> std.
  std::vector<double> shift(size_t(p.c)), s1(static_cast<size_t>(rows)), s2(static_cast<size_t>(rows));
  for (int64_t c = 0; c < p.c; ++c) shift[size_t(c)] = double(x[c * p.hw]);
  parallel_for(rows, plane_grain(p), [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const T* row = x + r * p.hw;
      const double sh = shift[size_t(r % p.c)];
      double a = 0, b = 0;
#pragma omp simd reduction(+ : a, b)
      for (int64_t j = 0; j < p.hw; ++j) {
        double d = double(row[j]) - sh;
        a += d;
        b += d * d;
      }
      s1[size_t(r)] = a;
      s2[size_t(r)] = b;
    }
  });
  for (int64_t c = 0; c < p.c; ++c) {
    double a = 0, b = 0;
    for (int64_t i = 0; i < p.n; ++i) {
      a += s1[size_t(i * p.c + c)];
      b += s2[size_t(i * p.c + c)];
    }
    double dm = a / double(m);
    mean[c] = shift[size_t(c)] + dm;
    var[c] = std::max(0.0, b / double(m) - dm * dm);
  }
}

template <class T>
void batch_norm_forward(const BatchNormParams& p, const T* x, const double* mean, const double* invstd,
                        const T* weight, const T* bias, T* y, const T* residual, bool relu) {
  parallel_for(p.n * p.c, plane_grain(p), [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const int64_t c = r % p.c;
      const T m = T(mean[c]);
      const T s = T(invstd[c] * (weight ? double(weight[c]) : 1.0));
      const T b = bias ? bias[c] : T(0);
      const T* in = x + r * p.hw;
      T* out = y + r * p.hw;
      const T* res = residual ? residual + r * p.hw : nullptr;
      if (res && relu) {
#pragma omp simd
        for (int64_t j = 0; j < p.hw; ++j) {
          const T v = (in[j] - m) * s + b + res[j];
          out[j] = v <= T(0) ? T(0) : v;
        }
      } else if (res) {
#pragma omp simd
        for (int64_t j = 0; j < p.hw; ++j) out[j] = (in[j] - m) * s + b + res[j];
      } else if (relu) {
#pragma omp simd
        for (int64_t j = 0; j < p.hw; ++j) {
          const T v = (in[j] - m) * s + b;
          out[j] = v <= T(0) ? T(0) : v;
        }
      } else {
#pragma omp simd
        for (int64_t j = 0; j < p.hw; ++j) out[j] = (in[j] - m) * s + b;
      }
    }
  });
}

template <class T>
void batch_norm_backward(const BatchNormParams& p, bool training, const T* grad_out, const T* x,
                         const double* mean, const double* invstd, const T* weight, T* grad_x, T* grad_weight,
                         T* grad_bias, const T* relu_out, const BatchNormSync* sync) {
  const int64_t rows = p.n * p.c;
  if (!training) sync = nullptr;
  const double m = sync ? sync->count : double(p.n * p.hw);
  const bool need_sums = training ? grad_x || grad_weight || grad_bias : grad_weight || grad_bias;
  std::vector<double> sum_g(size_t(p.c), 0.0), sum_gx(size_t(p.c), 0.0);  // sum(g), sum(g (x - mean))
  if (need_sums) {
    std::vector<double> s1(static_cast<size_t>(rows)), s2(static_cast<size_t>(rows));
    parallel_for(rows, plane_grain(p), [&](int64_t begin, int64_t end) {
      for (int64_t r = begin; r < end; ++r)
        plane_sums(grad_out + r * p.hw, x + r * p.hw, relu_out ? relu_out + r * p.hw : nullptr, mean[r % p.c],
                   p.hw, s1[size_t(r)], s2[size_t(r)]);
    });
    for (int64_t r = 0; r < rows; ++r) {  // fixed order: deterministic whatever the thread count
      sum_g[size_t(r % p.c)] += s1[size_t(r)];
      sum_gx[size_t(r % p.c)] += s2[size_t(r)];
    }
  }
  for (int64_t c = 0; c < p.c; ++c) {
    if (grad_weight) grad_weight[c] = T(sum_gx[size_t(c)] * invstd[c]);
    if (grad_bias) grad_bias[c] = T(sum_g[size_t(c)]);
  }
  if (sync && (grad_x || grad_weight || grad_bias)) {  // every process takes part, whatever it needs
    std::vector<double> both(sum_g);
    both.insert(both.end(), sum_gx.begin(), sum_gx.end());
    sync->reduce(both.data(), int64_t(both.size()));
    std::copy(both.begin(), both.begin() + p.c, sum_g.begin());
    std::copy(both.begin() + p.c, both.end(), sum_gx.begin());
  }
  if (!grad_x) return;
  parallel_for(rows, plane_grain(p), [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const int64_t c = r % p.c;
      const double w = weight ? double(weight[c]) : 1.0;
      const T* g = grad_out + r * p.hw;
      const T* mask = relu_out ? relu_out + r * p.hw : nullptr;
      T* gx = grad_x + r * p.hw;
      if (training) {
        // In double: the three terms cancel almost exactly when a channel has few values.
        const double mg = sum_g[size_t(c)] / m, k = invstd[c] * invstd[c] * sum_gx[size_t(c)] / m;
        const double mu = mean[c], sd = w * invstd[c];
        const T* in = x + r * p.hw;
        if (mask) {
          int64_t j = 0;
#if defined(__AVX512F__)
          if constexpr (std::is_same_v<T, float>) {
            const __m512d vmg = _mm512_set1_pd(mg), vk = _mm512_set1_pd(k), vmu = _mm512_set1_pd(mu),
                          vsd = _mm512_set1_pd(sd);
            for (; j + 8 <= p.hw; j += 8) {
              const __mmask8 km =
                  _mm256_cmp_ps_mask(_mm256_loadu_ps(mask + j), _mm256_setzero_ps(), _CMP_GT_OQ);
              const __m512d gm = _mm512_maskz_cvtps_pd(km, _mm256_loadu_ps(g + j));
              const __m512d xc = _mm512_sub_pd(_mm512_cvtps_pd(_mm256_loadu_ps(in + j)), vmu);
              const __m512d r =
                  _mm512_mul_pd(_mm512_sub_pd(_mm512_sub_pd(gm, vmg), _mm512_mul_pd(xc, vk)), vsd);
              _mm256_storeu_ps(gx + j, _mm512_cvtpd_ps(r));
            }
          }
#endif
          for (; j < p.hw; ++j) {
            const double gj = mask[j] > 0 ? double(g[j]) : 0.0;
            gx[j] = T((gj - mg - (double(in[j]) - mu) * k) * sd);
          }
        } else {
#pragma omp simd
          for (int64_t j = 0; j < p.hw; ++j) gx[j] = T((double(g[j]) - mg - (double(in[j]) - mu) * k) * sd);
        }
      } else {
        const T s = T(w * invstd[c]);
        if (mask) {
#pragma omp simd
          for (int64_t j = 0; j < p.hw; ++j) {
            const T gj = g[j] * s;
            gx[j] = mask[j] > T(0) ? gj : T(0);
          }
        } else {
#pragma omp simd
          for (int64_t j = 0; j < p.hw; ++j) gx[j] = g[j] * s;
        }
      }
    }
  });
}

template <class T>
void batch_norm_stats_ref(const BatchNormParams& p, const T* x, double* mean, double* var) {
  const double m = double(p.n * p.hw);
  for (int64_t c = 0; c < p.c; ++c) {
    double s = 0;
    for (int64_t i = 0; i < p.n; ++i)
      for (int64_t j = 0; j < p.hw; ++j) s += double(x[(i * p.c + c) * p.hw + j]);
    double mu = s / m, v = 0;
    for (int64_t i = 0; i < p.n; ++i)
      for (int64_t j = 0; j < p.hw; ++j) {
        double d = double(x[(i * p.c + c) * p.hw + j]) - mu;
        v += d * d;
      }
    mean[c] = mu;
    var[c] = v / m;
  }
}

template <class T>
void batch_norm_forward_ref(const BatchNormParams& p, const T* x, const double* mean, const double* invstd,
                            const T* weight, const T* bias, T* y) {
  for (int64_t i = 0; i < p.n; ++i)
    for (int64_t c = 0; c < p.c; ++c)
      for (int64_t j = 0; j < p.hw; ++j) {
        int64_t at = (i * p.c + c) * p.hw + j;
        double xhat = (double(x[at]) - mean[c]) * invstd[c];
        y[at] = T(xhat * (weight ? double(weight[c]) : 1.0) + (bias ? double(bias[c]) : 0.0));
      }
}

template <class T>
void batch_norm_backward_ref(const BatchNormParams& p, bool training, const T* grad_out, const T* x,
                             const double* mean, const double* invstd, const T* weight, T* grad_x,
                             T* grad_weight, T* grad_bias) {
  const double m = double(p.n * p.hw);
  for (int64_t c = 0; c < p.c; ++c) {
    double sg = 0, sgxhat = 0;
    for (int64_t i = 0; i < p.n; ++i)
      for (int64_t j = 0; j < p.hw; ++j) {
        int64_t at = (i * p.c + c) * p.hw + j;
        sg += double(grad_out[at]);
        sgxhat += double(grad_out[at]) * (double(x[at]) - mean[c]) * invstd[c];
      }
    if (grad_weight) grad_weight[c] = T(sgxhat);
    if (grad_bias) grad_bias[c] = T(sg);
    if (!grad_x) continue;
    const double w = weight ? double(weight[c]) : 1.0;
    for (int64_t i = 0; i < p.n; ++i)
      for (int64_t j = 0; j < p.hw; ++j) {
        int64_t at = (i * p.c + c) * p.hw + j;
        double g = double(grad_out[at]);
        if (training) {
          double xhat = (double(x[at]) - mean[c]) * invstd[c];
          g = g - sg / m - xhat * sgxhat / m;
        }
        grad_x[at] = T(w * invstd[c] * g);
      }
  }
}

#define DM_INSTANTIATE(T)                                                                                    \
  template void batch_norm_stats<T>(const BatchNormParams&, const T*, double*, double*);                     \
  template void batch_norm_stats_ref<T>(const BatchNormParams&, const T*, double*, double*);                 \
  template void batch_norm_forward<T>(const BatchNormParams&, const T*, const double*, const double*,        \
                                      const T*, const T*, T*, const T*, bool);                               \
  template void batch_norm_forward_ref<T>(const BatchNormParams&, const T*, const double*, const double*,    \
                                          const T*, const T*, T*);                                           \
  template void batch_norm_backward<T>(const BatchNormParams&, bool, const T*, const T*, const double*,      \
                                       const double*, const T*, T*, T*, T*, const T*, const BatchNormSync*); \
  template void batch_norm_backward_ref<T>(const BatchNormParams&, bool, const T*, const T*, const double*,  \
                                           const double*, const T*, T*, T*, T*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
