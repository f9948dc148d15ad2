#include "core/kernels/photometric.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include "core/kernels/pooled.h"

namespace depthmot::core::kernels {
namespace {

constexpr double kC1 = 0.01 * 0.01, kC2 = 0.03 * 0.03;
constexpr int64_t kParallelWork = 1 << 15;  // elements (N C H W) below which one thread does all
constexpr int64_t kBlockRows = 32;          // backward: source rows per block (halo of 2 recomputed rows)

inline int64_t reflect(int64_t i, int64_t n) {
  return i < 0 ? -i : (i >= n ? 2 * (n - 1) - i : i);
}

// Per-pixel SSIM terms from the five window means.
template <class T>
struct Ssim {
  T a1, a2, b1, b2, num, den, dssim;  // dssim unclamped
  Ssim(T mx, T my, T exx, T eyy, T exy) {
    const T sx = exx - mx * mx, sy = eyy - my * my, sxy = exy - mx * my;
    a1 = T(2) * mx * my + T(kC1);
    a2 = T(2) * sxy + T(kC2);
    b1 = mx * mx + my * my + T(kC1);
    b2 = sx + sy + T(kC2);
    num = a1 * a2;
    den = b1 * b2;
    dssim = (T(1) - num / den) / T(2);
  }
};

// Gradients of the loss w.r.t. the five window means, given d loss / d dssim (= gs, already 0 where the
// clamp is active): mu_x, mu_y, E[x^2] (= E[y^2]'s), E[x y].
template <class T>
struct SsimGrad {
  T mx, my, sq, xy;
  SsimGrad(const Ssim<T>& s, T mux, T muy, T gs) {
    const T gn = -gs / (T(2) * s.den), gd = -gn * s.num / s.den;
    const T da = T(2) * (s.a2 - s.a1), db = T(2) * (s.b2 - s.b1);
    mx = gn * muy * da + gd * mux * db;
    my = gn * mux * da + gd * muy * db;
    sq = gd * s.b1;
    xy = gn * T(2) * s.a1;
  }
};

inline bool passes_clamp(double v) {
  return v >= 0 && v <= 1;
}

// Scratch of one thread for the fast passes.
template <class T>
struct RowScratch {
  T* col[5];   // vertical window sums, w + 2 each (index -1 and w hold the reflected columns)
  T* mean[5];  // window means of one output row, w each
  static int64_t size(int64_t w) { return 5 * (w + 2) + 5 * w; }
  RowScratch(T* base, int64_t w) {
    for (int q = 0; q < 5; ++q) col[q] = base + q * (w + 2) + 1;
    for (int q = 0; q < 5; ++q) mean[q] = base + 5 * (w + 2) + q * w;
  }
};

// Window means of output row i of one plane into s.mean: mu_x, mu_y, E[x^2], E[y^2], E[x y].
template <class T>
void window_means(const T* x, const T* y, int64_t h, int64_t w, int64_t i, RowScratch<T>& s) {
  const T* x0 = x + reflect(i - 1, h) * w;
  const T* x1 = x + i * w;
  const T* x2 = x + reflect(i + 1, h) * w;
  const T* y0 = y + reflect(i - 1, h) * w;
  const T* y1 = y + i * w;
  const T* y2 = y + reflect(i + 1, h) * w;
  T *sx = s.col[0], *sy = s.col[1], *sxx = s.col[2], *syy = s.col[3], *sxy = s.col[4];
#pragma omp simd
  for (int64_t j = 0; j < w; ++j) {
    const T a0 = x0[j], a1 = x1[j], a2 = x2[j], b0 = y0[j], b1 = y1[j], b2 = y2[j];
    sx[j] = a0 + a1 + a2;
    sy[j] = b0 + b1 + b2;
    sxx[j] = a0 * a0 + a1 * a1 + a2 * a2;
    syy[j] = b0 * b0 + b1 * b1 + b2 * b2;
    sxy[j] = a0 * b0 + a1 * b1 + a2 * b2;
  }
  const T ninth = T(1) / T(9);
  for (int q = 0; q < 5; ++q) {
    T* c = s.col[q];
    c[-1] = c[1];
    c[w] = c[w - 2];
    T* m = s.mean[q];
#pragma omp simd
    for (int64_t j = 0; j < w; ++j) m[j] = (c[j - 1] + c[j] + c[j + 1]) * ninth;
  }
}

// Gradients w.r.t. the window means of one output row (gs = go * scale where the clamp passes).
template <class T>
void ssim_grad_row(const RowScratch<T>& s, const T* go, T scale, int64_t w, T* __restrict g_mx,
                   T* __restrict g_my, T* __restrict g_sq, T* __restrict g_xy) {
  const T *m_x = s.mean[0], *m_y = s.mean[1], *m_xx = s.mean[2], *m_yy = s.mean[3], *m_xy = s.mean[4];
  for (int64_t j = 0; j < w; ++j) {
    const T mx = m_x[j], my = m_y[j];
    const Ssim<T> q(mx, my, m_xx[j], m_yy[j], m_xy[j]);
    const T gs = (q.dssim >= T(0) && q.dssim <= T(1)) ? go[j] * scale : T(0);
    const SsimGrad<T> gr(q, mx, my, gs);
    g_mx[j] = gr.mx;
    g_my[j] = gr.my;
    g_sq[j] = gr.sq;
    g_xy[j] = gr.xy;
  }
}

// One row of an input's gradient: the gathered window-mean gradients (a_mu of this input, a_sq, a_xy)
// through mu, E[u^2], E[u v], plus sign * wl * go * sign(v - u) from the L1 term.
template <class T>
void input_grad_row(const T* a_mu, const T* a_sq, const T* a_xy, const T* u, const T* v, const T* go, T wl,
                    int64_t w, T* __restrict out) {
  for (int64_t j = 0; j < w; ++j) {
    const T diff = v[j] - u[j];
    const T l1 = diff > 0 ? wl * go[j] : (diff < 0 ? -wl * go[j] : T(0));
    out[j] = a_mu[j] + T(2) * u[j] * a_sq[j] + v[j] * a_xy[j] - l1;
  }
}

// Rows [begin, end) of the flattened [N, H] row index, split among the threads of a parallel region.
template <class Fn>
void split_rows(int64_t rows, int64_t work, Fn&& fn) {
  if (work < kParallelWork || omp_in_parallel() || omp_get_max_threads() == 1) {
    fn(0, int64_t(0), rows);
    return;
  }
#pragma omp parallel
  {
    const int nt = omp_get_num_threads(), t = omp_get_thread_num();
    const int64_t begin = rows * t / nt, end = rows * (t + 1) / nt;
    if (begin < end) fn(t, begin, end);
  }
}

}  // namespace

template <class T>
void photometric_forward(const PhotometricParams& p, const T* pred, const T* target, T* out) {
  const int64_t h = p.h, w = p.w, plane = h * w;
  const T ws = T(p.ssim_weight / double(p.c)), wl = T((1 - p.ssim_weight) / double(p.c));
  const int64_t per_thread = RowScratch<T>::size(w);
  const Pooled<T> scratch(size_t(per_thread * omp_get_max_threads()));
  split_rows(p.n * h, p.n * p.c * plane, [&](int t, int64_t begin, int64_t end) {
    RowScratch<T> s(scratch.data() + t * per_thread, w);
    for (int64_t row = begin; row < end; ++row) {
      const int64_t b = row / h, i = row % h;
      T* o = out + b * plane + i * w;
      std::fill(o, o + w, T(0));
      for (int64_t c = 0; c < p.c; ++c) {
        const T* x = pred + (b * p.c + c) * plane;
        const T* y = target + (b * p.c + c) * plane;
        window_means(x, y, h, w, i, s);
        const T *xi = x + i * w, *yi = y + i * w;
#pragma omp simd
        for (int64_t j = 0; j < w; ++j) {
          const Ssim<T> q(s.mean[0][j], s.mean[1][j], s.mean[2][j], s.mean[3][j], s.mean[4][j]);
          const T d = std::min(std::max(q.dssim, T(0)), T(1));
          o[j] += ws * d + wl * std::abs(yi[j] - xi[j]);
        }
      }
    }
  });
}

template <class T>
void photometric_backward(const PhotometricParams& p, const T* grad_out, const T* pred, const T* target,
                          T* grad_pred, T* grad_target) {
  if (!grad_pred && !grad_target) return;
  const int64_t h = p.h, w = p.w, plane = h * w;
  const T ws = T(p.ssim_weight / double(p.c)), wl = T((1 - p.ssim_weight) / double(p.c));
  // Per thread: the row scratch, 4 window-mean gradients for kBlockRows + 2 output rows, their row sums
  // (padded) and column taps.
  const int64_t g_stride = 4 * w;
  const int64_t per_thread = RowScratch<T>::size(w) + (kBlockRows + 2) * g_stride + 4 * (w + 2) + 4 * w;
  const Pooled<T> scratch(size_t(per_thread * omp_get_max_threads()));
  split_rows(p.n * h, p.n * p.c * plane, [&](int t, int64_t begin, int64_t end) {
    T* base = scratch.data() + t * per_thread;
    RowScratch<T> s(base, w);
    T* gbuf = base + RowScratch<T>::size(w);
    T* vbuf = gbuf + (kBlockRows + 2) * g_stride;
    T* tbuf = vbuf + 4 * (w + 2);
    for (int64_t r0 = begin; r0 < end;) {
      const int64_t b = r0 / h, i0 = r0 % h;
      const int64_t i1 = std::min({i0 + kBlockRows, h, i0 + (end - r0)});
      const int64_t g_lo = std::max<int64_t>(i0 - 1, 0), g_hi = std::min(i1 + 1, h);
      const T* go = grad_out + b * plane;
      for (int64_t c = 0; c < p.c; ++c) {
        const int64_t off = (b * p.c + c) * plane;
        const T *x = pred + off, *y = target + off;
        // Gradients w.r.t. the window means of each output row that reads a source row of the block.
        for (int64_t i = g_lo; i < g_hi; ++i) {
          window_means(x, y, h, w, i, s);
          T* g = gbuf + (i - g_lo) * g_stride;
          ssim_grad_row(s, go + i * w, ws / T(9), w, g, g + w, g + 2 * w, g + 3 * w);
        }
        // Each source row gathers the rows whose windows read it (reflection reads rows 1 and h - 2 twice),
        // then the same along its columns.
        for (int64_t i = i0; i < i1; ++i) {
          auto grow = [&](int64_t k) { return gbuf + (k - g_lo) * g_stride; };
          const T* gm = i > 0 ? grow(i - 1) : nullptr;
          const T* gc = grow(i);
          const T* gp = i + 1 < h ? grow(i + 1) : nullptr;
          const T* ge0 = i == 1 ? grow(0) : nullptr;
          const T* ge1 = i == h - 2 ? grow(h - 1) : nullptr;
          T* a[4];
          for (int q = 0; q < 4; ++q) {
            T* v = vbuf + q * (w + 2) + 1;
            const int64_t o = q * w;
            std::copy(gc + o, gc + o + w, v);
            for (const T* extra : {gm, gp, ge0, ge1})
              if (extra) {
#pragma omp simd
                for (int64_t j = 0; j < w; ++j) v[j] += extra[o + j];
              }
            v[-1] = 0;
            v[w] = 0;
            // Column taps: j - 1, j, j + 1, plus the reflected reads of columns 1 and w - 2.
            a[q] = tbuf + q * w;
#pragma omp simd
            for (int64_t j = 0; j < w; ++j) a[q][j] = v[j - 1] + v[j] + v[j + 1];
            a[q][1] += v[0];
            a[q][w - 2] += v[w - 1];
          }
          const int64_t ro = off + i * w;
          const T *xi = pred + ro, *yi = target + ro, *goi = go + i * w;
          // d|y - x| / dx = -d|y - x| / dy: the target's row is the same formula with x and y swapped.
          if (grad_pred) input_grad_row(a[0], a[2], a[3], xi, yi, goi, wl, w, grad_pred + ro);
          if (grad_target) input_grad_row(a[1], a[2], a[3], yi, xi, goi, wl, w, grad_target + ro);
        }
      }
      r0 += i1 - i0;
    }
  });
}

// The scalar twins' window at output (i, j): its 9 source offsets and the 5 window means.
template <class T>
void window_ref(const T* x, const T* y, int64_t h, int64_t w, int64_t i, int64_t j, int64_t src[9], T m[5]) {
  int64_t n = 0;
  for (int64_t di = -1; di <= 1; ++di)
    for (int64_t dj = -1; dj <= 1; ++dj) src[n++] = reflect(i + di, h) * w + reflect(j + dj, w);
  for (int q = 0; q < 5; ++q) m[q] = 0;
  for (int k = 0; k < 9; ++k) {
    const T a = x[src[k]], b = y[src[k]];
    m[0] += a;
    m[1] += b;
    m[2] += a * a;
    m[3] += b * b;
    m[4] += a * b;
  }
  for (int q = 0; q < 5; ++q) m[q] /= T(9);
}

template <class T>
void photometric_forward_ref(const PhotometricParams& p, const T* pred, const T* target, T* out) {
  const int64_t h = p.h, w = p.w;
  for (int64_t b = 0; b < p.n; ++b)
    for (int64_t i = 0; i < h; ++i)
      for (int64_t j = 0; j < w; ++j) {
        double acc = 0;
        for (int64_t c = 0; c < p.c; ++c) {
          const T* x = pred + (b * p.c + c) * h * w;
          const T* y = target + (b * p.c + c) * h * w;
          int64_t src[9];
          T m[5];
          window_ref(x, y, h, w, i, j, src, m);
          const Ssim<T> q(m[0], m[1], m[2], m[3], m[4]);
          acc += p.ssim_weight / double(p.c) * std::min(std::max(double(q.dssim), 0.0), 1.0) +
                 (1 - p.ssim_weight) / double(p.c) * std::abs(double(y[i * w + j]) - double(x[i * w + j]));
        }
        out[(b * h + i) * w + j] = T(acc);
      }
}

template <class T>
void photometric_backward_ref(const PhotometricParams& p, const T* grad_out, const T* pred, const T* target,
                              T* grad_pred, T* grad_target) {
  const int64_t h = p.h, w = p.w, total = p.n * p.c * h * w;
  if (grad_pred) std::fill(grad_pred, grad_pred + total, T(0));
  if (grad_target) std::fill(grad_target, grad_target + total, T(0));
  const T ws = T(p.ssim_weight / double(p.c)), wl = T((1 - p.ssim_weight) / double(p.c));
  for (int64_t b = 0; b < p.n; ++b)
    for (int64_t c = 0; c < p.c; ++c) {
      const int64_t off = (b * p.c + c) * h * w;
      const T *x = pred + off, *y = target + off;
      for (int64_t i = 0; i < h; ++i)
        for (int64_t j = 0; j < w; ++j) {
          const T go = grad_out[(b * h + i) * w + j];
          int64_t src[9];
          T m[5];
          window_ref(x, y, h, w, i, j, src, m);
          const Ssim<T> q(m[0], m[1], m[2], m[3], m[4]);
          const SsimGrad<T> g(q, m[0], m[1], passes_clamp(double(q.dssim)) ? go * ws : T(0));
          for (int64_t k : src) {
            if (grad_pred) grad_pred[off + k] += (g.mx + T(2) * x[k] * g.sq + y[k] * g.xy) / T(9);
            if (grad_target) grad_target[off + k] += (g.my + T(2) * y[k] * g.sq + x[k] * g.xy) / T(9);
          }
          const int64_t k = i * w + j;
          const T diff = y[k] - x[k];
          const T l1 = diff > 0 ? wl * go : (diff < 0 ? -wl * go : T(0));
          if (grad_pred) grad_pred[off + k] -= l1;
          if (grad_target) grad_target[off + k] += l1;
        }
    }
}

#define DM_PHOTOMETRIC(T)                                                                                \
  template void photometric_forward<T>(const PhotometricParams&, const T*, const T*, T*);                \
  template void photometric_forward_ref<T>(const PhotometricParams&, const T*, const T*, T*);            \
  template void photometric_backward<T>(const PhotometricParams&, const T*, const T*, const T*, T*, T*); \
  template void photometric_backward_ref<T>(const PhotometricParams&, const T*, const T*, const T*, T*, T*);
DM_PHOTOMETRIC(float)
DM_PHOTOMETRIC(double)
#undef DM_PHOTOMETRIC

}  // namespace depthmot::core::kernels
