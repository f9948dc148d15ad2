#include "core/kernels/conv_transpose2d.h"

#include <omp.h>

#include <algorithm>
#include <vector>

#include "core/kernels/gemm.h"
#include "core/kernels/loops.h"

namespace depthmot::core::kernels {
namespace {

int64_t floor_div(int64_t a, int64_t b) {
  int64_t q = a / b;
  return (a % b != 0 && (a < 0) != (b < 0)) ? q - 1 : q;
}

// Below about this many multiply-adds a call runs on one thread (waking the others costs more).
constexpr int64_t kParallelWork = 1 << 15;
int64_t grain_for(int64_t work_per_task) {
  return kParallelWork / std::max<int64_t>(work_per_task, 1);
}

// A per-thread scratch buffer, grown on demand and reused across calls.
template <class T>
T* scratch(size_t n, int slot = 0) {
  thread_local std::vector<T> buf[4];
  if (buf[slot].size() < n) buf[slot].resize(n);
  return buf[slot].data();
}

// ---------------------------------------------------------------------------------------------------------
// Direct algorithm.
//
// Forward along x: output ox = q stride + r (phase r) receives input ix = q + m from every tap kx with
// r + pad - kx dil = m stride. So each phase is a sum of shifted input rows (contiguous, vectorisable),
// and the phases are interleaved into the output row at the end. Input rows are zero-padded so that every
// shift reads inside the buffer.
struct ForwardTapsX {
  struct Tap {
    int64_t kx, m;
  };
  std::vector<std::vector<Tap>> phase;  // taps of each phase r in [0, stride)
  std::vector<int64_t> count;           // output pixels of each phase
  int64_t q_max = 0;                    // pixels of phase 0 (the most)
  int64_t margin = 0;                   // zeros left of the input row
  int64_t length = 0;                   // padded row length
};

ForwardTapsX forward_taps_x(int64_t w, int64_t w_out, int64_t k, int64_t stride, int64_t pad, int64_t dil) {
  ForwardTapsX t;
  t.phase.resize(size_t(stride));
  t.count.resize(size_t(stride));
  t.q_max = (w_out + stride - 1) / stride;
  int64_t min_m = 0, max_m = 0;
  for (int64_t r = 0; r < stride; ++r) {
    t.count[size_t(r)] = w_out > r ? (w_out - r + stride - 1) / stride : 0;
    for (int64_t kx = 0; kx < k; ++kx) {
      int64_t v = r + pad - kx * dil;
      if (((v % stride) + stride) % stride != 0) continue;
      int64_t m = floor_div(v, stride);
      t.phase[size_t(r)].push_back({kx, m});
      min_m = std::min(min_m, m);
      max_m = std::max(max_m, m);
    }
  }
  t.margin = -min_m;
  t.length = t.margin + std::max(w, max_m + t.q_max);
  return t;
}

// Forward along y: the (ky, iy) pairs of every output row oy, as a CSR list.
struct ForwardTapsY {
  std::vector<int64_t> first, ky, iy;  // taps of row oy are [first[oy], first[oy + 1])
};

ForwardTapsY forward_taps_y(int64_t h, int64_t h_out, int64_t k, int64_t stride, int64_t pad, int64_t dil) {
  ForwardTapsY t;
  t.first.push_back(0);
  for (int64_t oy = 0; oy < h_out; ++oy) {
    for (int64_t ky = 0; ky < k; ++ky) {
      const int64_t v = oy + pad - ky * dil;
      if (v < 0 || v % stride != 0 || v / stride >= h) continue;
      t.ky.push_back(ky);
      t.iy.push_back(v / stride);
    }
    t.first.push_back(int64_t(t.ky.size()));
  }
  return t;
}

// Backward along x (a strided correlation): input ix reads output x = ix stride - pad + kx dil. With the
// output row shifted right by P (a multiple of stride, >= pad) and split into its stride phases, tap kx
// reads phase r_k at ix + c_k. Every phase row has `length` entries, zero outside the output row.
struct BackwardTapsX {
  std::vector<int64_t> r, c;  // per kx
  int64_t shift = 0;          // P
  int64_t length = 0;
};

BackwardTapsX backward_taps_x(int64_t w, int64_t k, int64_t stride, int64_t pad, int64_t dil) {
  BackwardTapsX t;
  t.shift = (pad + stride - 1) / stride * stride;
  int64_t c_max = 0;
  for (int64_t kx = 0; kx < k; ++kx) {
    int64_t o = t.shift - pad + kx * dil;
    t.r.push_back(o % stride);
    t.c.push_back(o / stride);
    c_max = std::max(c_max, o / stride);
  }
  t.length = w + c_max;
  return t;
}

// out[q S + r] = tmp[r ld + q] + bias for ox in [0, w_out); S fixed so that the compiler vectorises it.
template <class T, int S>
void interleave(const T* __restrict tmp, int64_t ld, int64_t w_out, T bias, T* __restrict out) {
  const int64_t full = w_out / S;
  for (int64_t q = 0; q < full; ++q)
    for (int r = 0; r < S; ++r) out[q * S + r] = tmp[r * ld + q] + bias;
  for (int64_t x = full * S; x < w_out; ++x) out[x] = tmp[(x % S) * ld + x / S] + bias;
}

template <class T>
void interleave_any(const T* tmp, int64_t ld, int64_t stride, int64_t w_out, T bias, T* out) {
  switch (stride) {
    case 1:
      return interleave<T, 1>(tmp, ld, w_out, bias, out);
    case 2:
      return interleave<T, 2>(tmp, ld, w_out, bias, out);
    case 4:
      return interleave<T, 4>(tmp, ld, w_out, bias, out);
    default:
      for (int64_t x = 0; x < w_out; ++x) out[x] = tmp[(x % stride) * ld + x / stride] + bias;
  }
}

// phase[r ld + q] = padded[q S + r] for q in [0, ld): splits a padded row into its S phases.
template <class T, int S>
void deinterleave(const T* __restrict padded, int64_t ld, T* __restrict phase) {
  for (int64_t q = 0; q < ld; ++q)
    for (int r = 0; r < S; ++r) phase[r * ld + q] = padded[q * S + r];
}

// Splits one output-gradient row (w_out values) into `stride` zero-padded phase rows (see BackwardTapsX).
template <class T>
void split_row(const T* row, int64_t w_out, const BackwardTapsX& t, int64_t stride, T* pad_buf, T* phase) {
  const int64_t total = t.length * stride;
  const int64_t copy = std::max<int64_t>(0, std::min(w_out, total - t.shift));
  std::fill(pad_buf, pad_buf + std::min(t.shift, total), T(0));
  std::copy(row, row + copy, pad_buf + t.shift);
  if (t.shift + copy < total) std::fill(pad_buf + t.shift + copy, pad_buf + total, T(0));
  switch (stride) {
    case 1:
      return deinterleave<T, 1>(pad_buf, t.length, phase);
    case 2:
      return deinterleave<T, 2>(pad_buf, t.length, phase);
    case 4:
      return deinterleave<T, 4>(pad_buf, t.length, phase);
    default:
      for (int64_t q = 0; q < t.length; ++q)
        for (int64_t r = 0; r < stride; ++r) phase[r * t.length + q] = pad_buf[q * stride + r];
  }
}

// out[i] (+)= sum_t w[t] src[t][i] for NT taps at once: one pass over out instead of NT.
template <class T, int NT, bool Add>
void taps_chunk(int64_t n, const T* const* src, const T* w, T* __restrict out) {
  const T* s[NT];
  T c[NT];
  for (int t = 0; t < NT; ++t) {
    s[t] = src[t];
    c[t] = w[t];
  }
#pragma GCC ivdep
  for (int64_t i = 0; i < n; ++i) {
    T acc = Add ? out[i] : T(0);
    for (int t = 0; t < NT; ++t) acc += c[t] * s[t][i];
    out[i] = acc;
  }
}

// out[i] = sum over `taps` of w[t] src[t][i] (added to out when `add`), in chunks of 8, 4, 2 and 1 taps.
template <class T>
void sum_taps(int64_t n, int64_t taps, const T* const* src, const T* w, T* out, bool add) {
  if (taps == 0 && !add) std::fill(out, out + n, T(0));
  for (int64_t t = 0; t < taps;) {
    const int64_t left = taps - t;
    const bool a = add || t > 0;
    if (left >= 8) {
      a ? taps_chunk<T, 8, true>(n, src + t, w + t, out) : taps_chunk<T, 8, false>(n, src + t, w + t, out);
      t += 8;
    } else if (left >= 4) {
      a ? taps_chunk<T, 4, true>(n, src + t, w + t, out) : taps_chunk<T, 4, false>(n, src + t, w + t, out);
      t += 4;
    } else if (left >= 2) {
      a ? taps_chunk<T, 2, true>(n, src + t, w + t, out) : taps_chunk<T, 2, false>(n, src + t, w + t, out);
      t += 2;
    } else {
      a ? taps_chunk<T, 1, true>(n, src + t, w + t, out) : taps_chunk<T, 1, false>(n, src + t, w + t, out);
      t += 1;
    }
  }
}

// The (source row, weight) pairs of one output row, in per-thread storage reused across calls.
template <class T>
struct TapList {
  const T** src;
  T* w;
  int64_t size = 0;
  explicit TapList(int64_t capacity) {
    thread_local std::vector<const T*> src_buf;
    thread_local std::vector<T> w_buf;
    if (src_buf.size() < size_t(capacity)) src_buf.resize(size_t(capacity));
    if (w_buf.size() < size_t(capacity)) w_buf.resize(size_t(capacity));
    src = src_buf.data();
    w = w_buf.data();
  }
  void push(const T* s, T weight) {
    src[size] = s;
    w[size] = weight;
    ++size;
  }
};

// Calls fn(i, i + 1) for every task i in [0, n), handed out to the threads one at a time (the tasks write
// disjoint outputs and reduce nothing across each other, so the assignment does not change the results);
// serial below `grain` tasks or inside a parallel region.
template <class Fn>
void for_tasks(int64_t n, int64_t grain, Fn&& fn) {
  if (n <= grain || omp_in_parallel() || omp_get_max_threads() == 1) {
    if (n > 0) fn(int64_t(0), n);
    return;
  }
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t i = 0; i < n; ++i) fn(i, i + 1);
}

template <class T>
void direct_forward(const ConvGeometry& p, const T* input, const T* weight, const T* bias, T* output) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), ho = p.out_h, wo = p.out_w;
  const int64_t hw = p.in_h * p.in_w, sw = p.stride_w;
  const ForwardTapsX tx = forward_taps_x(p.in_w, wo, p.kernel_w, sw, p.pad_w, p.dil_w);
  const ForwardTapsY ty = forward_taps_y(p.in_h, ho, p.kernel_h, p.stride_h, p.pad_h, p.dil_h);
  const int64_t work = cig * cog * ho * wo * p.kernel_h * p.kernel_w / (p.stride_h * p.stride_w) + cig * hw;
  for_tasks(p.batch * p.groups, grain_for(work), [&](int64_t begin, int64_t end) {
    T* planes = scratch<T>(size_t(cig * p.in_h * tx.length), 0);
    T* tmp = scratch<T>(size_t(sw * tx.q_max), 1);
    TapList<T> taps(cig * p.kernel_h * p.kernel_w);
    for (int64_t task = begin; task < end; ++task) {
      const int64_t n = task / p.groups, g = task % p.groups;
      for (int64_t cl = 0; cl < cig; ++cl) {
        const T* src = input + (n * p.in_channels + g * cig + cl) * hw;
        for (int64_t iy = 0; iy < p.in_h; ++iy) {
          T* row = planes + (cl * p.in_h + iy) * tx.length;
          std::fill(row, row + tx.margin, T(0));
          std::copy(src + iy * p.in_w, src + (iy + 1) * p.in_w, row + tx.margin);
          std::fill(row + tx.margin + p.in_w, row + tx.length, T(0));
        }
      }
      for (int64_t ol = 0; ol < cog; ++ol) {
        const int64_t co = g * cog + ol;
        const T b = bias ? bias[co] : T(0);
        T* out_plane = output + (n * p.out_channels + co) * ho * wo;
        for (int64_t oy = 0; oy < ho; ++oy) {
          for (int64_t r = 0; r < sw; ++r) {
            taps.size = 0;
            for (int64_t cl = 0; cl < cig; ++cl)
              for (int64_t j = ty.first[size_t(oy)]; j < ty.first[size_t(oy) + 1]; ++j) {
                const int64_t ky = ty.ky[size_t(j)];
                const T* row = planes + (cl * p.in_h + ty.iy[size_t(j)]) * tx.length + tx.margin;
                const T* wk = weight + (((g * cig + cl) * cog + ol) * p.kernel_h + ky) * p.kernel_w;
                for (const auto& tap : tx.phase[size_t(r)]) taps.push(row + tap.m, wk[tap.kx]);
              }
            if (sw == 1) {  // a single phase: straight into the output row
              T* orow = out_plane + oy * wo;
              std::fill(orow, orow + wo, b);
              sum_taps(wo, taps.size, taps.src, taps.w, orow, true);
            } else {
              sum_taps(tx.count[size_t(r)], taps.size, taps.src, taps.w, tmp + r * tx.q_max, false);
            }
          }
          if (sw > 1) interleave_any(tmp, tx.q_max, sw, wo, b, out_plane + oy * wo);
        }
      }
    }
  });
}

template <class T>
void direct_backward_input(const ConvGeometry& p, const T* grad_output, const T* weight, T* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), ho = p.out_h, wo = p.out_w;
  const int64_t sw = p.stride_w;
  const BackwardTapsX tx = backward_taps_x(p.in_w, p.kernel_w, sw, p.pad_w, p.dil_w);
  const int64_t row_len = sw * tx.length;  // one split output row: all its phases
  const int64_t work = cig * cog * p.in_h * p.in_w * p.kernel_h * p.kernel_w + cog * ho * row_len;
  for_tasks(p.batch * p.groups, grain_for(work), [&](int64_t begin, int64_t end) {
    T* split = scratch<T>(size_t(cog * ho * row_len), 0);
    T* pad_buf = scratch<T>(size_t(row_len), 1);
    TapList<T> taps(cog * p.kernel_h * p.kernel_w);
    for (int64_t task = begin; task < end; ++task) {
      const int64_t n = task / p.groups, g = task % p.groups;
      for (int64_t ol = 0; ol < cog; ++ol) {
        const T* src = grad_output + (n * p.out_channels + g * cog + ol) * ho * wo;
        for (int64_t oy = 0; oy < ho; ++oy)
          split_row(src + oy * wo, wo, tx, sw, pad_buf, split + (ol * ho + oy) * row_len);
      }
      for (int64_t cl = 0; cl < cig; ++cl) {
        const int64_t ci = g * cig + cl;
        T* dst = grad_input + (n * p.in_channels + ci) * p.in_h * p.in_w;
        for (int64_t iy = 0; iy < p.in_h; ++iy) {
          taps.size = 0;
          for (int64_t ol = 0; ol < cog; ++ol)
            for (int64_t ky = 0; ky < p.kernel_h; ++ky) {
              const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
              if (oy < 0 || oy >= ho) continue;
              const T* base = split + (ol * ho + oy) * row_len;
              const T* wk = weight + ((ci * cog + ol) * p.kernel_h + ky) * p.kernel_w;
              for (int64_t kx = 0; kx < p.kernel_w; ++kx)
                taps.push(base + tx.r[size_t(kx)] * tx.length + tx.c[size_t(kx)], wk[kx]);
            }
          sum_taps(p.in_w, taps.size, taps.src, taps.w, dst + iy * p.in_w, false);
        }
      }
    }
  });
}

// Per-lane partial dot products: part[l] += x[i] y[i] over blocks of kLanes (vectorisable without
// reassociating a scalar sum); the tail goes to `tail`.
constexpr int kLanes = 16;
template <class T>
void dot_lanes(int64_t n, const T* __restrict x, const T* __restrict y, T* __restrict part, double& tail) {
  int64_t i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int l = 0; l < kLanes; ++l) part[l] += x[i + l] * y[i + l];
  for (; i < n; ++i) tail += double(x[i]) * double(y[i]);
}

template <class T>
void direct_backward_weight(const ConvGeometry& p, const T* input, const T* grad_output, T* grad_weight) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), ho = p.out_h, wo = p.out_w;
  const int64_t sw = p.stride_w, kk = p.kernel_h * p.kernel_w;
  const BackwardTapsX tx = backward_taps_x(p.in_w, p.kernel_w, sw, p.pad_w, p.dil_w);
  const int64_t row_len = sw * tx.length;
  // One task per output channel: it owns grad_weight[:, co % cog] of its group, summed over images in order.
  const int64_t work = p.batch * (cig * p.in_h * p.in_w * kk + ho * row_len);
  for_tasks(p.out_channels, grain_for(work), [&](int64_t begin, int64_t end) {
    T* split = scratch<T>(size_t(ho * row_len), 0);
    T* pad_buf = scratch<T>(size_t(row_len), 1);
    double* acc = scratch<double>(size_t(cig * kk), 3);  // slot 3: T may be double too
    T* part = scratch<T>(size_t(cig * kk * kLanes), 2);
    for (int64_t co = begin; co < end; ++co) {
      const int64_t g = co / cog, ol = co % cog;
      std::fill(acc, acc + cig * kk, 0.0);
      for (int64_t n = 0; n < p.batch; ++n) {
        const T* src = grad_output + (n * p.out_channels + co) * ho * wo;
        for (int64_t oy = 0; oy < ho; ++oy)
          split_row(src + oy * wo, wo, tx, sw, pad_buf, split + oy * row_len);
        std::fill(part, part + cig * kk * kLanes, T(0));
        for (int64_t cl = 0; cl < cig; ++cl) {
          const T* in_plane = input + (n * p.in_channels + g * cig + cl) * p.in_h * p.in_w;
          for (int64_t iy = 0; iy < p.in_h; ++iy) {
            for (int64_t ky = 0; ky < p.kernel_h; ++ky) {
              const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
              if (oy < 0 || oy >= ho) continue;
              const T* base = split + oy * row_len;
              const int64_t t0 = (cl * p.kernel_h + ky) * p.kernel_w;
              for (int64_t kx = 0; kx < p.kernel_w; ++kx)
                dot_lanes(p.in_w, in_plane + iy * p.in_w,
                          base + tx.r[size_t(kx)] * tx.length + tx.c[size_t(kx)], part + (t0 + kx) * kLanes,
                          acc[t0 + kx]);
            }
          }
        }
        for (int64_t t = 0; t < cig * kk; ++t)
          for (int l = 0; l < kLanes; ++l) acc[t] += double(part[t * kLanes + l]);
      }
      for (int64_t cl = 0; cl < cig; ++cl)
        for (int64_t k = 0; k < kk; ++k)
          grad_weight[((g * cig + cl) * cog + ol) * kk + k] = T(acc[cl * kk + k]);
    }
  });
}

// ---------------------------------------------------------------------------------------------------------
// GEMM algorithm. col rows are (co_local, ky, kx), columns the input pixels (iy, ix).

// output plane(s) of one group += col2im(col): parallel over output channels, so no two threads add into
// the same element.
template <class T>
void col2im_add(const ConvGeometry& p, const T* col, T* out_group) {
  const int64_t cog = p.out_per_group(), ho = p.out_h, wo = p.out_w, hw = p.in_h * p.in_w;
  parallel_for(cog, grain_for(p.kernel_h * p.kernel_w * hw), [&](int64_t begin, int64_t end) {
    for (int64_t ol = begin; ol < end; ++ol) {
      T* plane = out_group + ol * ho * wo;
      for (int64_t ky = 0; ky < p.kernel_h; ++ky)
        for (int64_t kx = 0; kx < p.kernel_w; ++kx) {
          const T* c = col + ((ol * p.kernel_h + ky) * p.kernel_w + kx) * hw;
          const int64_t x0 = kx * p.dil_w - p.pad_w;
          // Valid ix: 0 <= ix stride + x0 < wo.
          const int64_t ix_lo = std::max<int64_t>(0, (-x0 + p.stride_w - 1) / p.stride_w);
          const int64_t ix_hi = std::min<int64_t>(p.in_w, floor_div(wo - 1 - x0, p.stride_w) + 1);
          for (int64_t iy = 0; iy < p.in_h; ++iy) {
            const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
            if (oy < 0 || oy >= ho) continue;
            T* orow = plane + oy * wo;
            const T* crow = c + iy * p.in_w;
            for (int64_t ix = ix_lo; ix < ix_hi; ++ix) orow[ix * p.stride_w + x0] += crow[ix];
          }
        }
    }
  });
}

// col[(ol, ky, kx), (iy, ix)] = grad_output of the group at the tap position, 0 outside.
template <class T>
void im2col(const ConvGeometry& p, const T* gout_group, T* col) {
  const int64_t cog = p.out_per_group(), ho = p.out_h, wo = p.out_w, hw = p.in_h * p.in_w;
  const int64_t kk = p.kernel_h * p.kernel_w;
  parallel_for(cog * kk, grain_for(hw), [&](int64_t begin, int64_t end) {
    for (int64_t row = begin; row < end; ++row) {
      const int64_t ol = row / kk, ky = (row % kk) / p.kernel_w, kx = row % p.kernel_w;
      const T* plane = gout_group + ol * ho * wo;
      T* c = col + row * hw;
      const int64_t x0 = kx * p.dil_w - p.pad_w;
      for (int64_t iy = 0; iy < p.in_h; ++iy) {
        const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
        T* crow = c + iy * p.in_w;
        if (oy < 0 || oy >= ho) {
          std::fill(crow, crow + p.in_w, T(0));
          continue;
        }
        const T* orow = plane + oy * wo;
        for (int64_t ix = 0; ix < p.in_w; ++ix) {
          const int64_t ox = ix * p.stride_w + x0;
          crow[ix] = (ox >= 0 && ox < wo) ? orow[ox] : T(0);
        }
      }
    }
  });
}

template <class T>
void gemm_forward(const ConvGeometry& p, const T* input, const T* weight, const T* bias, T* output) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), hw = p.in_h * p.in_w;
  const int64_t ho = p.out_h, wo = p.out_w, kk = p.kernel_h * p.kernel_w;
  std::vector<T> col(size_t(cog * kk * hw));
  parallel_for(p.batch * p.out_channels, grain_for(ho * wo), [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i)
      std::fill_n(output + i * ho * wo, ho * wo, bias ? bias[i % p.out_channels] : T(0));
  });
  GemmParams gp;
  gp.m = cog * kk;
  gp.n = hw;
  gp.k = cig;
  gp.a_row_stride = 1;  // W_g^T
  gp.a_col_stride = cog * kk;
  gp.b_row_stride = hw;
  gp.b_col_stride = 1;
  gp.c_row_stride = hw;
  gp.c_col_stride = 1;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      gemm<T>(gp, weight + g * cig * cog * kk, input + (n * p.in_channels + g * cig) * hw, col.data());
      col2im_add(p, col.data(), output + (n * p.out_channels + g * cog) * ho * wo);
    }
}

template <class T>
void gemm_backward_input(const ConvGeometry& p, const T* grad_output, const T* weight, T* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), hw = p.in_h * p.in_w;
  const int64_t ho = p.out_h, wo = p.out_w, kk = p.kernel_h * p.kernel_w;
  std::vector<T> col(size_t(cog * kk * hw));
  GemmParams gp;
  gp.m = cig;
  gp.n = hw;
  gp.k = cog * kk;
  gp.a_row_stride = cog * kk;
  gp.a_col_stride = 1;
  gp.b_row_stride = hw;
  gp.b_col_stride = 1;
  gp.c_row_stride = hw;
  gp.c_col_stride = 1;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      im2col(p, grad_output + (n * p.out_channels + g * cog) * ho * wo, col.data());
      gemm<T>(gp, weight + g * cig * cog * kk, col.data(), grad_input + (n * p.in_channels + g * cig) * hw);
    }
}

template <class T>
void gemm_backward_weight(const ConvGeometry& p, const T* input, const T* grad_output, T* grad_weight) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), hw = p.in_h * p.in_w;
  const int64_t ho = p.out_h, wo = p.out_w, kk = p.kernel_h * p.kernel_w;
  std::vector<T> col(size_t(cog * kk * hw));
  GemmParams gp;
  gp.m = cig;
  gp.n = cog * kk;
  gp.k = hw;
  gp.a_row_stride = hw;
  gp.a_col_stride = 1;
  gp.b_row_stride = 1;  // col^T
  gp.b_col_stride = hw;
  gp.c_row_stride = cog * kk;
  gp.c_col_stride = 1;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      im2col(p, grad_output + (n * p.out_channels + g * cog) * ho * wo, col.data());
      gp.beta = n == 0 ? 0.0 : 1.0;
      gemm<T>(gp, input + (n * p.in_channels + g * cig) * hw, col.data(), grad_weight + g * cig * cog * kk);
    }
}

template <class T>
void bias_grad(const ConvGeometry& p, const T* grad_output, T* grad_bias) {
  const int64_t plane = p.out_h * p.out_w;
  parallel_for(p.out_channels, grain_for(p.batch * plane), [&](int64_t begin, int64_t end) {
    for (int64_t co = begin; co < end; ++co) {
      double acc = 0;
      for (int64_t n = 0; n < p.batch; ++n) {
        const T* src = grad_output + (n * p.out_channels + co) * plane;
        T s = 0;
#pragma omp simd reduction(+ : s)
        for (int64_t i = 0; i < plane; ++i) s += src[i];
        acc += double(s);
      }
      grad_bias[co] = T(acc);
    }
  });
}

}  // namespace

ConvTransposeAlgo resolve_algo(const ConvGeometry& p, ConvTransposeAlgo algo) {
  if (algo != ConvTransposeAlgo::Auto) return algo;
  return p.in_per_group() * p.out_per_group() <= 16 ? ConvTransposeAlgo::Direct : ConvTransposeAlgo::Gemm;
}

template <class T>
void conv_transpose2d_forward(const ConvGeometry& p, const T* input, const T* weight, const T* bias,
                              T* output, ConvTransposeAlgo algo) {
  if (p.batch == 0 || p.out_channels == 0) return;
  if (resolve_algo(p, algo) == ConvTransposeAlgo::Direct) {
    direct_forward(p, input, weight, bias, output);
  } else {
    gemm_forward(p, input, weight, bias, output);
  }
}

template <class T>
void conv_transpose2d_backward_input(const ConvGeometry& p, const T* grad_output, const T* weight,
                                     T* grad_input, ConvTransposeAlgo algo) {
  if (p.batch == 0 || p.in_channels == 0) return;
  if (resolve_algo(p, algo) == ConvTransposeAlgo::Direct) {
    direct_backward_input(p, grad_output, weight, grad_input);
  } else {
    gemm_backward_input(p, grad_output, weight, grad_input);
  }
}

template <class T>
void conv_transpose2d_backward_weight(const ConvGeometry& p, const T* input, const T* grad_output,
                                      T* grad_weight, T* grad_bias, ConvTransposeAlgo algo) {
  if (grad_bias) bias_grad(p, grad_output, grad_bias);
  if (!grad_weight || p.in_channels == 0 || p.out_channels == 0) return;
  if (p.batch == 0) {
    std::fill_n(grad_weight, p.in_channels * p.out_per_group() * p.kernel_h * p.kernel_w, T(0));
  } else if (resolve_algo(p, algo) == ConvTransposeAlgo::Direct) {
    direct_backward_weight(p, input, grad_output, grad_weight);
  } else {
    gemm_backward_weight(p, input, grad_output, grad_weight);
  }
}

// ---------------------------------------------------------------------------------------------------------
// References.

template <class T>
void conv_transpose2d_forward_ref(const ConvGeometry& p, const T* input, const T* weight, const T* bias,
                                  T* output) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), ho = p.out_h, wo = p.out_w;
  std::vector<double> acc(size_t(p.batch * p.out_channels * ho * wo));
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t co = 0; co < p.out_channels; ++co)
      for (int64_t i = 0; i < ho * wo; ++i)
        acc[size_t((n * p.out_channels + co) * ho * wo + i)] = bias ? bias[co] : 0.0;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t ci = 0; ci < p.in_channels; ++ci) {
      const int64_t g = ci / cig;
      for (int64_t iy = 0; iy < p.in_h; ++iy)
        for (int64_t ix = 0; ix < p.in_w; ++ix) {
          const double v = input[((n * p.in_channels + ci) * p.in_h + iy) * p.in_w + ix];
          for (int64_t ol = 0; ol < cog; ++ol)
            for (int64_t ky = 0; ky < p.kernel_h; ++ky)
              for (int64_t kx = 0; kx < p.kernel_w; ++kx) {
                const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
                const int64_t ox = ix * p.stride_w - p.pad_w + kx * p.dil_w;
                if (oy < 0 || oy >= ho || ox < 0 || ox >= wo) continue;
                acc[size_t(((n * p.out_channels + g * cog + ol) * ho + oy) * wo + ox)] +=
                    v * weight[((ci * cog + ol) * p.kernel_h + ky) * p.kernel_w + kx];
              }
        }
    }
  for (size_t i = 0; i < acc.size(); ++i) output[i] = T(acc[i]);
}

template <class T>
void conv_transpose2d_backward_input_ref(const ConvGeometry& p, const T* grad_output, const T* weight,
                                         T* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), ho = p.out_h, wo = p.out_w;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t ci = 0; ci < p.in_channels; ++ci) {
      const int64_t g = ci / cig;
      for (int64_t iy = 0; iy < p.in_h; ++iy)
        for (int64_t ix = 0; ix < p.in_w; ++ix) {
          double acc = 0;
          for (int64_t ol = 0; ol < cog; ++ol)
            for (int64_t ky = 0; ky < p.kernel_h; ++ky)
              for (int64_t kx = 0; kx < p.kernel_w; ++kx) {
                const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
                const int64_t ox = ix * p.stride_w - p.pad_w + kx * p.dil_w;
                if (oy < 0 || oy >= ho || ox < 0 || ox >= wo) continue;
                acc += double(grad_output[((n * p.out_channels + g * cog + ol) * ho + oy) * wo + ox]) *
                       weight[((ci * cog + ol) * p.kernel_h + ky) * p.kernel_w + kx];
              }
          grad_input[((n * p.in_channels + ci) * p.in_h + iy) * p.in_w + ix] = T(acc);
        }
    }
}

template <class T>
void conv_transpose2d_backward_weight_ref(const ConvGeometry& p, const T* input, const T* grad_output,
                                          T* grad_weight, T* grad_bias) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), ho = p.out_h, wo = p.out_w;
  if (grad_weight)
    for (int64_t ci = 0; ci < p.in_channels; ++ci) {
      const int64_t g = ci / cig;
      for (int64_t ol = 0; ol < cog; ++ol)
        for (int64_t ky = 0; ky < p.kernel_h; ++ky)
          for (int64_t kx = 0; kx < p.kernel_w; ++kx) {
            double acc = 0;
            for (int64_t n = 0; n < p.batch; ++n)
              for (int64_t iy = 0; iy < p.in_h; ++iy)
                for (int64_t ix = 0; ix < p.in_w; ++ix) {
                  const int64_t oy = iy * p.stride_h - p.pad_h + ky * p.dil_h;
                  const int64_t ox = ix * p.stride_w - p.pad_w + kx * p.dil_w;
                  if (oy < 0 || oy >= ho || ox < 0 || ox >= wo) continue;
                  acc += double(input[((n * p.in_channels + ci) * p.in_h + iy) * p.in_w + ix]) *
                         grad_output[((n * p.out_channels + g * cog + ol) * ho + oy) * wo + ox];
                }
            grad_weight[((ci * cog + ol) * p.kernel_h + ky) * p.kernel_w + kx] = T(acc);
          }
    }
  if (grad_bias)
    for (int64_t co = 0; co < p.out_channels; ++co) {
      double acc = 0;
      for (int64_t n = 0; n < p.batch; ++n)
        for (int64_t i = 0; i < ho * wo; ++i) acc += grad_output[(n * p.out_channels + co) * ho * wo + i];
      grad_bias[co] = T(acc);
    }
}

#define DM_INSTANTIATE(T)                                                                               \
  template void conv_transpose2d_forward<T>(const ConvGeometry&, const T*, const T*, const T*, T*,      \
                                            ConvTransposeAlgo);                                         \
  template void conv_transpose2d_backward_input<T>(const ConvGeometry&, const T*, const T*, T*,         \
                                                   ConvTransposeAlgo);                                  \
  template void conv_transpose2d_backward_weight<T>(const ConvGeometry&, const T*, const T*, T*, T*,    \
                                                    ConvTransposeAlgo);                                 \
  template void conv_transpose2d_forward_ref<T>(const ConvGeometry&, const T*, const T*, const T*, T*); \
  template void conv_transpose2d_backward_input_ref<T>(const ConvGeometry&, const T*, const T*, T*);    \
  template void conv_transpose2d_backward_weight_ref<T>(const ConvGeometry&, const T*, const T*, T*, T*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
