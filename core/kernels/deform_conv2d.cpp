#include "core/kernels/deform_conv2d.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <vector>

#include "core/kernels/loops.h"
#include "core/kernels/pooled.h"
#include "core/kernels/simd.h"

namespace depthmot::core::kernels {
namespace {

// The AVX-512 paths are float only; float64 (and float without AVX-512) runs the same loops in plain C++.
template <class T>
constexpr bool kVec =
#if defined(__AVX512F__)
    std::is_same_v<T, float>;
#else
    false;
#endif

// Output pixels per tile at most: a multiple of the micro-kernel's 6 rows and of the transposes' 16.
constexpr int64_t kTileForward = 144;
constexpr int64_t kTileBackward = 120;  // col, gcol and the tile's grad_output stay in L2
constexpr int64_t kBlock = 128;         // reduction block: a 128 x 64 weight panel fills 2/3 of L1
constexpr int64_t kChunk = 576;         // reduction columns sampled at once
constexpr int64_t kSlices = 4;          // backward partial sums (fixed, so results ignore the thread count)
constexpr int64_t kParallelWork = 1 << 16;
constexpr int64_t kLargeWeight = 1 << 18;  // elements

// The fast kernels sample a zero-bordered channels-last copy of the input: pixel (y, x) sits at (y + 2, x +
// 2) of an (H + 3) x (W + 3) x C image. Every neighbour of a point with -1 < y < H, -1 < x < W then lies
// inside it and those outside the image read 0, so the inner loops need no bounds checks; a point outside
// that range gets weights 0 and pixel index 0, whose 2 x 2 neighbourhood is all border. The four neighbours
// of a point are contiguous vectors over the channels.
struct Padded {
  int64_t wp, hp, c;  // padded width and height, channels (the pixel stride)
  explicit Padded(const ConvGeometry& p) : wp(p.in_w + 3), hp(p.in_h + 3), c(p.in_channels) {}
  int64_t row() const { return wp * c; }
  int64_t size() const { return hp * wp * c; }
};

// Per-thread buffers reused across calls, 64-byte aligned (vectors that straddle two cache lines halve the
// load bandwidth). Slots: 0 columns, 1 column gradient / output tile, 3 row sums, 4 tile data, 5 tile
// accumulators, 6 packed weights, 7 permuted weights, 8 grad_weight partials. The image-sized buffers (the
// padded input, the backward's grad_input slices) come from the caching allocator instead (pooled.h).
constexpr int kSlots = 9;
template <class T>
T* scratch(size_t n, int slot) {
  thread_local std::vector<T> buf[kSlots];
  const size_t extra = 64 / sizeof(T);
  if (buf[slot].size() < n + extra) buf[slot].resize(n + extra);
  const auto at = reinterpret_cast<uintptr_t>(buf[slot].data());
  return reinterpret_cast<T*>((at + 63) / 64 * 64);
}

// dst[j ds + i] = src[i ss + j] (+ bias[j], then max(0, .) with relu) for i < rows, j < cols.
template <class T>
void transpose(int64_t rows, int64_t cols, const T* src, int64_t ss, T* dst, int64_t ds,
               const T* bias = nullptr, bool relu = false) {
#if defined(__AVX512F__)
  if constexpr (kVec<T>) {
    for (int64_t i0 = 0; i0 < rows; i0 += 16) {
      const int64_t ni = std::min<int64_t>(16, rows - i0);
      const __mmask16 mi = simd::lanes(ni);
      for (int64_t j0 = 0; j0 < cols; j0 += 16) {
        const int64_t nj = std::min<int64_t>(16, cols - j0);
        const __mmask16 mj = simd::lanes(nj);
        __m512 r[16];
        for (int64_t i = 0; i < 16; ++i)
          r[i] = i < ni ? _mm512_maskz_loadu_ps(mj, src + (i0 + i) * ss + j0) : _mm512_setzero_ps();
        simd::transpose16(r);
        for (int64_t j = 0; j < nj; ++j) {
          __m512 v = r[j];
          if (bias) v = _mm512_add_ps(v, _mm512_set1_ps(bias[j0 + j]));
          if (relu) v = _mm512_max_ps(_mm512_setzero_ps(), v);  // NaN stays NaN, as torch.relu
          _mm512_mask_storeu_ps(dst + (j0 + j) * ds + i0, mi, v);
        }
      }
    }
    return;
  }
#endif
  for (int64_t j0 = 0; j0 < cols; j0 += 16)
    for (int64_t i = 0; i < rows; ++i)
      for (int64_t j = j0; j < std::min(cols, j0 + 16); ++j) {
        T v = src[i * ss + j] + (bias ? bias[j] : T(0));
        dst[j * ds + i] = relu && v <= T(0) ? T(0) : v;
      }
}

// NCHW image -> the padded channels-last layout above.
template <class T>
void pad_image(const ConvGeometry& p, const Padded& g, const T* src, T* dst) {
  parallel_for(g.hp, std::max<int64_t>(1, kParallelWork / g.row()), [&](int64_t begin, int64_t end) {
    for (int64_t yp = begin; yp < end; ++yp) {
      T* d = dst + yp * g.row();
      const int64_t y = yp - 2;
      if (y < 0 || y >= p.in_h) {
        std::fill(d, d + g.row(), T(0));
        continue;
      }
      std::fill(d, d + 2 * g.c, T(0));
      std::fill(d + (p.in_w + 2) * g.c, d + g.row(), T(0));
      transpose(g.c, p.in_w, src + y * p.in_w, p.in_h * p.in_w, d + 2 * g.c, g.c);
    }
  });
}

// ---------------------------------------------------------------------------------------------------------
// Small GEMM: the three products of the kernels, on a 6 x 64 register-blocked micro-kernel.

#if defined(__AVX512F__)
// C[r ldc + j] (+)= sum_q A(r, q) B(q, j) for r < rows <= 6, j < 16 NV (the last vector masked by `last`),
// with A(r, q) = a[r ars + q acs] (broadcast, any strides) and B(q, j) = b[q ldb + j].
template <int NV>
void ukernel(int64_t kc, const float* a, int64_t ars, int64_t acs, const float* b, int64_t ldb, float* c,
             int64_t ldc, int64_t rows, __mmask16 last, bool accumulate) {
  constexpr int MR = 6;
  __m512 acc[MR][NV];
#pragma GCC unroll 6
  for (int r = 0; r < MR; ++r)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
  const float* ar[MR];
  for (int r = 0; r < MR; ++r) ar[r] = a + (r < rows ? r : 0) * ars;
  int64_t off = 0;
  for (int64_t q = 0; q < kc; ++q, off += acs, b += ldb) {
    __m512 bv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v)
      bv[v] = v + 1 < NV ? _mm512_loadu_ps(b + 16 * v) : _mm512_maskz_loadu_ps(last, b + 16 * v);
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) {
      const __m512 av = _mm512_set1_ps(ar[r][off]);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_fmadd_ps(av, bv[v], acc[r][v]);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < MR; ++r) {
    if (r >= rows) break;
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      const __mmask16 m = v + 1 < NV ? __mmask16(0xFFFF) : last;
      float* d = c + r * ldc + 16 * v;
      __m512 x = acc[r][v];
      if (accumulate) x = _mm512_add_ps(x, _mm512_maskz_loadu_ps(m, d));
      _mm512_mask_storeu_ps(d, m, x);
    }
  }
}
#endif

// C (+)= A B for C m x n (row stride ldc), A(i, q) = a[i ars + q acs] and B(q, j) = b[(j / 64) bps + q ldb +
// j % 64] (panels of 64 columns). Each element is summed in q order by one fixed code path.
template <class T>
void mm(int64_t m, int64_t n, int64_t k, const T* a, int64_t ars, int64_t acs, const T* b, int64_t ldb,
        int64_t bps, T* c, int64_t ldc, bool accumulate) {
#if defined(__AVX512F__)
  if constexpr (kVec<T>) {
    for (int64_t j0 = 0; j0 < n; j0 += 64) {
      const int64_t nb = std::min<int64_t>(64, n - j0), nv = (nb + 15) / 16;
      const __mmask16 last = simd::lanes(nb - 16 * (nv - 1));
      const float* bp = b + (j0 / 64) * bps;
      for (int64_t i0 = 0; i0 < m; i0 += 6) {
        const int64_t rows = std::min<int64_t>(6, m - i0);
        const float* ap = a + i0 * ars;
        float* cp = c + i0 * ldc + j0;
        switch (nv) {
          case 4:
            ukernel<4>(k, ap, ars, acs, bp, ldb, cp, ldc, rows, last, accumulate);
            break;
          case 3:
            ukernel<3>(k, ap, ars, acs, bp, ldb, cp, ldc, rows, last, accumulate);
            break;
          case 2:
            ukernel<2>(k, ap, ars, acs, bp, ldb, cp, ldc, rows, last, accumulate);
            break;
          default:
            ukernel<1>(k, ap, ars, acs, bp, ldb, cp, ldc, rows, last, accumulate);
            break;
        }
      }
    }
    return;
  }
#endif
  for (int64_t i = 0; i < m; ++i) {
    T* ci = c + i * ldc;
    if (!accumulate) std::fill(ci, ci + n, T(0));
    for (int64_t q = 0; q < k; ++q) {
      const T av = a[i * ars + q * acs];
      for (int64_t j0 = 0; j0 < n; j0 += 64) {
        const T* bq = b + (j0 / 64) * bps + q * ldb;
        for (int64_t j = 0; j < std::min<int64_t>(64, n - j0); ++j) ci[j0 + j] += av * bq[j];
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------------------
// Reduction blocks and weights.

// The reduction index of one group is q = tap * cig + channel (the column order of the column buffers).
// It is cut into blocks of at most kBlock columns (whole taps, or 16-aligned channel chunks of one tap), each
// multiplied on its own (its weight panel stays in L1), and runs of blocks of at most kChunk columns are
// sampled at once (each pixel's taps in one go, so the neighbourhoods stay in L1), so that the column buffer
// of a tile stays in L2 whatever C_in.
struct Blocks {
  std::vector<int64_t> start;  // block b is [start[b], start[b + 1])
  std::vector<int64_t> panel;  // panels of 64 columns before block b
  std::vector<int64_t> chunk;  // chunk i is blocks [chunk[i], chunk[i + 1])
  int64_t ld = 0;              // row stride of a chunk's column buffer
  int64_t chunks() const { return int64_t(chunk.size()) - 1; }
  int64_t count() const { return int64_t(start.size()) - 1; }
  int64_t len(int64_t b) const { return start[size_t(b + 1)] - start[size_t(b)]; }

  Blocks(int64_t cig, int64_t kk) {
    if (cig >= kBlock) {
      const int64_t parts = (cig + kBlock - 1) / kBlock;
      const int64_t chunk = ((cig + parts - 1) / parts + 15) / 16 * 16;
      for (int64_t k = 0; k < kk; ++k)
        for (int64_t c = 0; c < cig; c += chunk) start.push_back(k * cig + c);
    } else if (cig > 0) {
      const int64_t taps = kBlock / cig;
      for (int64_t k = 0; k < kk; k += taps) start.push_back(k * cig);
    }
    start.push_back(cig * kk);
    int64_t width = 0, panels = 0;
    for (int64_t b = 0; b < count(); ++b) {
      panel.push_back(panels);
      panels += (len(b) + 63) / 64;
      width = std::max(width, len(b));
    }
    panel.push_back(panels);
    // Chunks: runs of blocks of at most kChunk columns (at least one block), sampled in one pass.
    for (int64_t b = 0; b < count();) {
      int64_t e = b + 1;
      while (e < count() && start[size_t(e + 1)] - start[size_t(b)] <= kChunk) ++e;
      chunk.push_back(b);
      width = std::max(width, start[size_t(e)] - start[size_t(b)]);
      b = e;
    }
    chunk.push_back(count());
    // An odd number of 64-byte lines per row, so that a panel's rows spread over the L1 sets.
    ld = (width + 15) / 16 * 16;
    if ((ld / 16) % 2 == 0) ld += 16;
  }
};

// Calls fn(k, c0, c1, j) for the taps k of block [q0, q1): channels [c0, c1) of the group, at column j of
// the block.
template <class Fn>
void for_block_taps(int64_t cig, int64_t q0, int64_t q1, Fn&& fn) {
  for (int64_t k = q0 / cig; k * cig < q1; ++k) {
    const int64_t c0 = std::max<int64_t>(q0 - k * cig, 0), c1 = std::min<int64_t>(q1 - k * cig, cig);
    fn(k, c0, c1, k * cig + c0 - q0);
  }
}

// Weight packing is split across threads only when the weight is large (a parallel region costs ~3 us).
int64_t pack_grain(const ConvGeometry& p, const Blocks& bl) {
  const int64_t items = p.groups * bl.count(), size = p.out_channels * p.in_per_group() * p.taps();
  return size < 4 * kParallelWork ? items : 1;
}

// Forward weight panels: block b of group gr holds B(q, j) = weight[gr cog + j][ci][k] for its columns q =
// k cig + ci, as panels of 64 output channels (zero past cog) of len(b) rows each.
template <class T>
const T* pack_forward_weight(const ConvGeometry& p, const Blocks& bl, const T* weight) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kk = p.taps(), kg = cig * kk;
  const int64_t np64 = (cog + 63) / 64;
  T* out = scratch<T>(size_t(p.groups * kg * np64 * 64), 6);
  // First the weight with its columns in q order ([C_out][kk][cig], row by row), then 64 x len transposes
  // into the panels (writing a panel a column at a time would miss the cache on every element).
  T* perm = scratch<T>(size_t(p.out_channels * kg), 7);
  const int64_t grain = p.out_channels * kg < 4 * kParallelWork ? p.out_channels : 1;
  parallel_for(p.out_channels, grain, [&](int64_t begin, int64_t end) {
    for (int64_t co = begin; co < end; ++co)
      for (int64_t c = 0; c < cig; ++c)
        for (int64_t k = 0; k < kk; ++k) perm[co * kg + k * cig + c] = weight[(co * cig + c) * kk + k];
  });
  parallel_for(p.groups * bl.count(), pack_grain(p, bl), [&](int64_t begin, int64_t end) {
    for (int64_t gb = begin; gb < end; ++gb) {
      const int64_t gr = gb / bl.count(), b = gb % bl.count(), q0 = bl.start[size_t(b)], len = bl.len(b);
      T* base = out + (gr * kg + q0) * np64 * 64;
      for (int64_t j0 = 0; j0 < cog; j0 += 64) {
        const int64_t nj = std::min<int64_t>(64, cog - j0);
        T* panel = base + (j0 / 64) * len * 64;
        transpose(nj, len, perm + (gr * cog + j0) * kg + q0, kg, panel, 64);
        if (nj < 64)
          for (int64_t q = 0; q < len; ++q) std::fill(panel + q * 64 + nj, panel + q * 64 + 64, T(0));
      }
    }
  });
  return out;
}

// Backward weight panels (the column gradient's B): block b of group gr holds B(co, j) = weight[gr cog +
// co][ci][k] for its columns j = k cig + ci - start, as panels of 64 columns and cog rows.
template <class T>
const T* pack_backward_weight(const ConvGeometry& p, const Blocks& bl, const T* weight) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kk = p.taps(), kg = cig * kk;
  const int64_t panels = bl.panel.back();
  // Columns past a block's length are never read (the micro-kernel masks them): no zero fill. Row by row of
  // the weight, which then stays in L1.
  T* out = scratch<T>(size_t(p.groups * panels * cog * 64), 6);
  const int64_t grain = p.out_channels * kg < 4 * kParallelWork ? p.out_channels : 1;
  parallel_for(p.out_channels, grain, [&](int64_t begin, int64_t end) {
    for (int64_t o = begin; o < end; ++o) {
      const int64_t gr = o / cog, co = o % cog;
      const T* w = weight + o * kg;
      for (int64_t b = 0; b < bl.count(); ++b) {
        T* base = out + (gr * panels + bl.panel[size_t(b)]) * cog * 64 + co * 64;
        const int64_t q0 = bl.start[size_t(b)];
        for_block_taps(cig, q0, q0 + bl.len(b), [&](int64_t k, int64_t c0, int64_t c1, int64_t at) {
          for (int64_t j = at; j < at + c1 - c0; ++j)
            base[(j / 64) * cog * 64 + j % 64] = w[(c0 + j - at) * kk + k];
        });
      }
    }
  });
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Sampling.

// Sampling data of one tile of output pixels, for every tap, shared by all input channels; arrays are
// [kk][cap] (w: [kk][4][cap]).
template <class T>
struct Tile {
  int64_t p0 = 0, size = 0, cap = 0;
  int32_t* idx = nullptr;  // padded pixel index of the (y0, x0) neighbour, 0 outside
  T* w = nullptr;          // bilinear weights (times the mask when `masked`), 0 outside
  T* lh = nullptr;         // fractional parts and mask (backward only)
  T* lw = nullptr;
  T* m = nullptr;
  T* by = nullptr;  // pixel row and column times the stride: [cap]
  T* bx = nullptr;
};

template <class T>
Tile<T> tile_buffers(int64_t kk, int64_t cap, bool backward) {
  Tile<T> t;
  t.cap = cap;
  t.idx = scratch<int32_t>(size_t(kk * cap), 4);
  T* f = scratch<T>(size_t(kk * cap * (backward ? 7 : 4) + 2 * cap), 4);
  t.w = f;
  t.by = f + kk * cap * (backward ? 7 : 4);
  t.bx = t.by + cap;
  if (backward) {
    t.lh = f + 4 * kk * cap;
    t.lw = f + 5 * kk * cap;
    t.m = f + 6 * kk * cap;
  }
  return t;
}

// Fills the tile's sampling data for pixels [p0, p0 + size) of image n. With `masked` the mask is folded
// into the weights (forward); otherwise lh, lw and m are kept too (backward).
template <class T>
void make_tile(const ConvGeometry& p, const Padded& g, int64_t n, const T* offset, const T* mask, bool masked,
               Tile<T>& t) {
  const int64_t wo = p.out_w, np = p.out_h * wo, kk = p.taps(), cap = t.cap;
  for (int64_t l = 0, py = t.p0 / wo, px = t.p0 % wo; l < t.size; ++l) {
    t.by[l] = T(py * p.stride_h);
    t.bx[l] = T(px * p.stride_w);
    if (++px == wo) {
      px = 0;
      ++py;
    }
  }
  for (int64_t k = 0; k < kk; ++k) {
    const int64_t dy = (k / p.kernel_w) * p.dil_h - p.pad_h, dx = (k % p.kernel_w) * p.dil_w - p.pad_w;
    const T* oy = offset + (n * 2 * kk + 2 * k) * np + t.p0;
    const T* ox = oy + np;
    const T* mk = mask ? mask + (n * kk + k) * np + t.p0 : nullptr;
    int32_t* idx = t.idx + k * cap;
    T* w = t.w + k * 4 * cap;
#if defined(__AVX512F__)
    if constexpr (kVec<T>) {
      const __m512 one = _mm512_set1_ps(1), neg = _mm512_set1_ps(-1), zero = _mm512_setzero_ps(),
                   fh = _mm512_set1_ps(float(p.in_h)), fw = _mm512_set1_ps(float(p.in_w)),
                   fdy = _mm512_set1_ps(float(dy)), fdx = _mm512_set1_ps(float(dx));
      const __m512i two = _mm512_set1_epi32(2), wp = _mm512_set1_epi32(int32_t(g.wp));
      for (int64_t l = 0; l < t.size; l += 16) {
        const __mmask16 lm = simd::lanes(t.size - l);
        const __m512 vy = _mm512_maskz_loadu_ps(lm, oy + l), vx = _mm512_maskz_loadu_ps(lm, ox + l);
        const __m512 fy = _mm512_roundscale_ps(vy, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC),
                     fx = _mm512_roundscale_ps(vx, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
        const __m512 yf = _mm512_add_ps(_mm512_add_ps(_mm512_maskz_loadu_ps(lm, t.by + l), fdy), fy),
                     xf = _mm512_add_ps(_mm512_add_ps(_mm512_maskz_loadu_ps(lm, t.bx + l), fdx), fx);
        const __m512 ly = _mm512_sub_ps(vy, fy), lx = _mm512_sub_ps(vx, fx);
        const __m512 m = mk ? _mm512_maskz_loadu_ps(lm, mk + l) : one;
        // -1 < yf + ly < H, with yf an integer and 0 <= ly <= 1.
        const __mmask16 in =
            lm &
            (_mm512_cmp_ps_mask(yf, neg, _CMP_GT_OQ) |
             (_mm512_cmp_ps_mask(yf, neg, _CMP_EQ_OQ) & _mm512_cmp_ps_mask(ly, zero, _CMP_GT_OQ))) &
            (_mm512_cmp_ps_mask(xf, neg, _CMP_GT_OQ) |
             (_mm512_cmp_ps_mask(xf, neg, _CMP_EQ_OQ) & _mm512_cmp_ps_mask(lx, zero, _CMP_GT_OQ))) &
            _mm512_cmp_ps_mask(yf, fh, _CMP_LT_OQ) & _mm512_cmp_ps_mask(xf, fw, _CMP_LT_OQ);
        const __m512 lh = _mm512_maskz_mov_ps(in, ly), lw = _mm512_maskz_mov_ps(in, lx);
        const __m512 s = _mm512_maskz_mov_ps(in, masked ? m : one);
        const __m512i row = _mm512_add_epi32(_mm512_cvttps_epi32(yf), two);
        const __m512i at =
            _mm512_add_epi32(_mm512_mullo_epi32(row, wp), _mm512_add_epi32(_mm512_cvttps_epi32(xf), two));
        _mm512_mask_storeu_epi32(idx + l, lm, _mm512_maskz_mov_epi32(in, at));
        const __m512 hh = _mm512_maskz_sub_ps(in, _mm512_add_ps(fy, one), vy),
                     hw = _mm512_maskz_sub_ps(in, _mm512_add_ps(fx, one), vx);
        _mm512_mask_storeu_ps(w + l, lm, _mm512_mul_ps(_mm512_mul_ps(hh, hw), s));
        _mm512_mask_storeu_ps(w + cap + l, lm, _mm512_mul_ps(_mm512_mul_ps(hh, lw), s));
        _mm512_mask_storeu_ps(w + 2 * cap + l, lm, _mm512_mul_ps(_mm512_mul_ps(lh, hw), s));
        _mm512_mask_storeu_ps(w + 3 * cap + l, lm, _mm512_mul_ps(_mm512_mul_ps(lh, lw), s));
        if (!masked) {
          _mm512_mask_storeu_ps(t.lh + k * cap + l, lm, lh);
          _mm512_mask_storeu_ps(t.lw + k * cap + l, lm, lw);
          _mm512_mask_storeu_ps(t.m + k * cap + l, lm, m);
        }
      }
      continue;
    }
#endif
    for (int64_t l = 0; l < t.size; ++l) {
      const T m = mk ? mk[l] : T(1);
      // The integer part and the fraction apart, so that the fraction is exact and a small negative
      // offset stays below its integer (a rounded (base + offset) could land on it).
      const T fy = std::floor(oy[l]), fx = std::floor(ox[l]);
      const T yf = (t.by[l] + T(dy)) + fy, xf = (t.bx[l] + T(dx)) + fx, ly = oy[l] - fy, lx = ox[l] - fx;
      // Each entry is stored once: a zero-fill followed by conditional overwrites is miscompiled by GCC 12's
      // loop distribution at -O3 -march=native.
      T lh = 0, lw = 0, hh = 0, hw = 0, s = 0;
      int32_t at = 0;
      if ((yf > T(-1) || (yf == T(-1) && ly > 0)) && (xf > T(-1) || (xf == T(-1) && lx > 0)) &&
          yf < T(p.in_h) && xf < T(p.in_w)) {
        lh = ly;
        lw = lx;
        hh = (fy + 1) - oy[l];
        hw = (fx + 1) - ox[l];
        at = int32_t((int64_t(yf) + 2) * g.wp + int64_t(xf) + 2);
        s = masked ? m : T(1);
      }
      idx[l] = at;
      w[l] = hh * hw * s;
      w[cap + l] = hh * lw * s;
      w[2 * cap + l] = lh * hw * s;
      w[3 * cap + l] = lh * lw * s;
      if (!masked) {
        t.lh[k * cap + l] = lh;
        t.lw[k * cap + l] = lw;
        t.m[k * cap + l] = m;
      }
    }
  }
}

// col[l ld + q - q0] = mask * sample of column q in [q0, q1) (tap q / cig, channel gr cig + q % cig) for the
// tile's pixels l: four contiguous neighbour vectors times four broadcast weights.
template <class T>
void sample_forward(const Padded& g, const T* xp, const Tile<T>& t, int64_t cig, int64_t gr, int64_t q0,
                    int64_t q1, T* col, int64_t ld) {
  const int64_t cap = t.cap, c = g.c, down = g.row();
  for (int64_t l = 0; l < t.size; ++l)
    for_block_taps(cig, q0, q1, [&](int64_t k, int64_t c0, int64_t c1, int64_t j) {
      const int64_t at = k * cap + l, nc = c1 - c0;
      const T* a = xp + int64_t(t.idx[at]) * c + gr * cig + c0;
      T* d = col + l * ld + j;
      const T* w = t.w + k * 4 * cap + l;
      const T w0 = w[0], w1 = w[cap], w2 = w[2 * cap], w3 = w[3 * cap];
#if defined(__AVX512F__)
      if constexpr (kVec<T>) {
        const __m512 v0 = _mm512_set1_ps(w0), v1 = _mm512_set1_ps(w1), v2 = _mm512_set1_ps(w2),
                     v3 = _mm512_set1_ps(w3);
        int64_t i = 0;
        for (; i + 16 <= nc; i += 16) {
          __m512 s = _mm512_mul_ps(v0, _mm512_loadu_ps(a + i));
          s = _mm512_fmadd_ps(v1, _mm512_loadu_ps(a + c + i), s);
          s = _mm512_fmadd_ps(v2, _mm512_loadu_ps(a + down + i), s);
          _mm512_storeu_ps(d + i, _mm512_fmadd_ps(v3, _mm512_loadu_ps(a + down + c + i), s));
        }
        if (i < nc) {
          const __mmask16 mk = simd::lanes(nc - i);
          __m512 s = _mm512_mul_ps(v0, _mm512_maskz_loadu_ps(mk, a + i));
          s = _mm512_fmadd_ps(v1, _mm512_maskz_loadu_ps(mk, a + c + i), s);
          s = _mm512_fmadd_ps(v2, _mm512_maskz_loadu_ps(mk, a + down + i), s);
          _mm512_mask_storeu_ps(d + i, mk,
                                _mm512_fmadd_ps(v3, _mm512_maskz_loadu_ps(mk, a + down + c + i), s));
        }
        return;
      }
#endif
      for (int64_t i = 0; i < nc; ++i)
        d[i] = (w0 * a[i] + w1 * a[c + i]) + (w2 * a[down + i] + w3 * a[down + c + i]);
    });
}

#if defined(__AVX512F__)
// out[q] = the sum of the lanes of s_q, the four at once (a fixed order of adds).
inline void reduce4(__m512 s0, __m512 s1, __m512 s2, __m512 s3, float out[4]) {
  const __m512 a = _mm512_add_ps(_mm512_shuffle_f32x4(s0, s1, 0x44), _mm512_shuffle_f32x4(s0, s1, 0xEE));
  const __m512 b = _mm512_add_ps(_mm512_shuffle_f32x4(s2, s3, 0x44), _mm512_shuffle_f32x4(s2, s3, 0xEE));
  // 128-bit lane i of c holds four partial sums of s_i.
  const __m512 c = _mm512_add_ps(_mm512_shuffle_f32x4(a, b, 0x88), _mm512_shuffle_f32x4(a, b, 0xDD));
  const __m512 d = _mm512_add_ps(c, _mm512_permute_ps(c, 0x4E));
  const __m512 e = _mm512_add_ps(d, _mm512_permute_ps(d, 0xB1));
  // Lane 4 i of e is the sum of s_i.
  const __m128 r = _mm512_castps512_ps128(
      _mm512_permutexvar_ps(_mm512_setr_epi32(0, 4, 8, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), e));
  _mm_storeu_ps(out, r);
}
#endif

// The backward sampling of columns [q0, q1) of group gr over a tile (row l of gcol and col is pixel l, column
// q - q0). From gcol (column gradient, when kGrad) it adds S_q = sum over the channels of gcol * (neighbour
// q) into acc ([4][kk][cap]) and, when kGin, mask * weight_q * gcol into the four neighbours in gin (a padded
// image); when kCol it writes mask * sample into col. The mask and offset gradients follow from the S_q.
template <class T, bool kGrad, bool kCol, bool kGin>
void sample_backward(const Padded& g, const T* xp, const Tile<T>& t, int64_t kk, int64_t cig, int64_t gr,
                     int64_t q0, int64_t q1, const T* gcol, T* col, int64_t ld, T* gin, T* acc) {
  const int64_t cap = t.cap, c = g.c, down = g.row();
  for (int64_t l = 0; l < t.size; ++l)
    for_block_taps(cig, q0, q1, [&](int64_t k, int64_t c0, int64_t c1, int64_t j) {
      const int64_t at = k * cap + l, nc = c1 - c0;
      T* d = kCol ? col + l * ld + j : nullptr;
      if (t.idx[at] == 0) {  // outside: the sample and all its gradients are 0
        if (kCol) std::fill(d, d + nc, T(0));
        return;
      }
      const int64_t base = int64_t(t.idx[at]) * c + gr * cig + c0;
      const T* a = xp + base;
      T* b = kGin ? gin + base : nullptr;
      const T* gv = kGrad ? gcol + l * ld + j : nullptr;
      const T* w = t.w + k * 4 * cap + l;
      const T m = t.m[at];
      const T m0 = m * w[0], m1 = m * w[cap], m2 = m * w[2 * cap], m3 = m * w[3 * cap];
      T s[4] = {0, 0, 0, 0};
#if defined(__AVX512F__)
      if constexpr (kVec<T>) {
        const __m512 u0 = _mm512_set1_ps(m0), u1 = _mm512_set1_ps(m1), u2 = _mm512_set1_ps(m2),
                     u3 = _mm512_set1_ps(m3);
        __m512 s0 = _mm512_setzero_ps(), s1 = s0, s2 = s0, s3 = s0;
        // Full vectors use plain loads and stores: AVX-512 masked stores do not forward to the loads of the
        // next taps, which often read the same neighbours of gin.
        auto step = [&](int64_t i, auto load, auto store) {
          const __m512 v0 = load(a + i), v1 = load(a + c + i), v2 = load(a + down + i),
                       v3 = load(a + down + c + i);
          if (kCol) {
            __m512 v = _mm512_mul_ps(u0, v0);
            v = _mm512_fmadd_ps(u1, v1, v);
            v = _mm512_fmadd_ps(u2, v2, v);
            store(d + i, _mm512_fmadd_ps(u3, v3, v));
          }
          if (kGrad) {
            const __m512 gi = load(gv + i);
            s0 = _mm512_fmadd_ps(gi, v0, s0);
            s1 = _mm512_fmadd_ps(gi, v1, s1);
            s2 = _mm512_fmadd_ps(gi, v2, s2);
            s3 = _mm512_fmadd_ps(gi, v3, s3);
            if (kGin) {
              float* e = b + i;
              store(e, _mm512_fmadd_ps(gi, u0, load(e)));
              store(e + c, _mm512_fmadd_ps(gi, u1, load(e + c)));
              store(e + down, _mm512_fmadd_ps(gi, u2, load(e + down)));
              store(e + down + c, _mm512_fmadd_ps(gi, u3, load(e + down + c)));
            }
          }
        };
        int64_t i = 0;
        for (; i + 16 <= nc; i += 16)
          step(
              i, [](const float* x) { return _mm512_loadu_ps(x); },
              [](float* x, __m512 v) { _mm512_storeu_ps(x, v); });
        if (i < nc) {
          const __mmask16 mk = simd::lanes(nc - i);
          step(
              i, [mk](const float* x) { return _mm512_maskz_loadu_ps(mk, x); },
              [mk](float* x, __m512 v) { _mm512_mask_storeu_ps(x, mk, v); });
        }
        if (kGrad) reduce4(s0, s1, s2, s3, s);
      } else
#endif
      {
        for (int64_t i = 0; i < nc; ++i) {
          const T v0 = a[i], v1 = a[c + i], v2 = a[down + i], v3 = a[down + c + i];
          if (kCol) d[i] = (m0 * v0 + m1 * v1) + (m2 * v2 + m3 * v3);
          if (kGrad) {
            const T gi = gv[i];
            s[0] += gi * v0;
            s[1] += gi * v1;
            s[2] += gi * v2;
            s[3] += gi * v3;
            if (kGin) {
              b[i] += gi * m0;
              b[c + i] += gi * m1;
              b[down + i] += gi * m2;
              b[down + c + i] += gi * m3;
            }
          }
        }
      }
      if (kGrad)
        for (int q = 0; q < 4; ++q) acc[q * kk * cap + at] += s[q];
    });
}

template <class T>
void sample_backward(const Padded& g, const T* xp, const Tile<T>& t, int64_t kk, int64_t cig, int64_t gr,
                     int64_t q0, int64_t q1, const T* gcol, T* col, int64_t ld, T* gin, T* acc) {
  auto run = [&](auto grad, auto with_col, auto with_gin) {
    sample_backward<T, decltype(grad)::value, decltype(with_col)::value, decltype(with_gin)::value>(
        g, xp, t, kk, cig, gr, q0, q1, gcol, col, ld, gin, acc);
  };
  using Y = std::true_type;
  using N = std::false_type;
  if (!gcol) {
    if (col) run(N(), Y(), N());
  } else if (col) {
    gin ? run(Y(), Y(), Y()) : run(Y(), Y(), N());
  } else {
    gin ? run(Y(), N(), Y()) : run(Y(), N(), N());
  }
}

// grad_offset (gy, gx) and grad_mask (gm) of one tap over a tile from the channel sums s0..s3 (w: the four
// bilinear weights at stride cap). Separate restrict pointers, so that the loops vectorize.
template <class T>
void offset_mask_gradients(int64_t size, int64_t cap, const T* __restrict s0, const T* __restrict s1,
                           const T* __restrict s2, const T* __restrict s3, const T* __restrict w,
                           const T* __restrict lh, const T* __restrict lw, const T* __restrict m,
                           T* __restrict gy, T* __restrict gx, T* __restrict gm) {
  if (gy)
    for (int64_t l = 0; l < size; ++l) {
      gy[l] = m[l] * ((1 - lw[l]) * (s2[l] - s0[l]) + lw[l] * (s3[l] - s1[l]));
      gx[l] = m[l] * ((1 - lh[l]) * (s1[l] - s0[l]) + lh[l] * (s3[l] - s2[l]));
    }
  if (gm)
    for (int64_t l = 0; l < size; ++l)
      gm[l] = (w[l] * s0[l] + w[cap + l] * s1[l]) + (w[2 * cap + l] * s2[l] + w[3 * cap + l] * s3[l]);
}

// Threads for `tasks` tasks of `work` multiply-adds each: 1 when small or already inside a parallel region.
int team_size(int64_t tasks, int64_t work) {
  if (omp_in_parallel() || tasks * work < kParallelWork) return 1;
  return int(std::min<int64_t>(omp_get_max_threads(), tasks));
}

}  // namespace

template <class T>
void deform_conv2d_forward(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                           const T* weight, const T* bias, T* output, bool relu) {
  const int64_t np = p.out_h * p.out_w, kk = p.taps(), plane = p.in_h * p.in_w;
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kg = cig * kk, np64 = (cog + 63) / 64;
  if (p.batch == 0 || np == 0 || p.out_channels == 0) return;
  const Padded g(p);
  const Blocks bl(cig, kk);
  const T* wt = pack_forward_weight(p, bl, weight);
  const Pooled<T> xp_buf(size_t(g.size()));
  T* xp = xp_buf.data();
  // Small images get smaller tiles (at least 16 of them, to balance the threads) unless the weight is larger
  // than L2 (it is streamed once per tile; then 2 per thread). The tiling does not change the sums.
  const int64_t want = p.out_channels * kg > kLargeWeight ? 2 * omp_get_max_threads() : 16;
  const int64_t cap = std::clamp<int64_t>((np + want * 48 - 1) / (want * 48) * 48, 48, kTileForward);
  const int64_t tiles = (np + cap - 1) / cap;
  const int nt = team_size(tiles, p.out_channels * kg * cap);
  for (int64_t n = 0; n < p.batch; ++n) {
    pad_image(p, g, input + n * p.in_channels * plane, xp);
#pragma omp parallel num_threads(nt) if (nt > 1)
    {
      T* col = scratch<T>(size_t(cap * bl.ld), 0);
      T* ct = scratch<T>(size_t(cap * p.out_channels), 1);  // the output tile, pixel-major
      Tile<T> tile = tile_buffers<T>(kk, cap, false);
      // Tiles write disjoint outputs and nothing is reduced across them, so any assignment to threads gives
      // the same result: balance dynamically.
#pragma omp for schedule(dynamic, 1)
      for (int64_t ti = 0; ti < tiles; ++ti) {
        tile.p0 = ti * cap;
        tile.size = std::min(cap, np - tile.p0);
        make_tile(p, g, n, offset, mask, true, tile);
        if (bl.count() == 0) std::fill_n(ct, tile.size * p.out_channels, T(0));
        for (int64_t gr = 0; gr < p.groups; ++gr)
          for (int64_t ch = 0; ch < bl.chunks(); ++ch) {
            const int64_t b0 = bl.chunk[size_t(ch)], b1 = bl.chunk[size_t(ch + 1)];
            const int64_t qc = bl.start[size_t(b0)];
            sample_forward(g, xp, tile, cig, gr, qc, bl.start[size_t(b1)], col, bl.ld);
            for (int64_t b = b0; b < b1; ++b) {
              const int64_t q0 = bl.start[size_t(b)], len = bl.len(b);
              // ct[:, group] (+)= col [tile, len] x weight panels [len, cog]
              mm<T>(tile.size, cog, len, col + (q0 - qc), bl.ld, 1, wt + (gr * kg + q0) * np64 * 64, 64,
                    len * 64, ct + gr * cog, p.out_channels, b > 0);
            }
          }
        transpose(tile.size, p.out_channels, ct, p.out_channels, output + n * p.out_channels * np + tile.p0,
                  np, bias, relu);
      }
    }
  }
}

template <class T>
void deform_conv2d_backward(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                            const T* weight, const T* grad_output, T* grad_input, T* grad_offset,
                            T* grad_mask, T* grad_weight, T* grad_bias) {
  const int64_t np = p.out_h * p.out_w, kk = p.taps(), plane = p.in_h * p.in_w;
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kg = cig * kk;
  const int64_t wsize = p.out_channels * kg;
  if (grad_bias)
    parallel_for(p.out_channels, kParallelWork / std::max<int64_t>(1, p.batch * np),
                 [&](int64_t begin, int64_t end) {
                   for (int64_t co = begin; co < end; ++co) {
                     double acc[8] = {};  // independent chains, summed in a fixed order
                     for (int64_t n = 0; n < p.batch; ++n) {
                       const T* src = grad_output + (n * p.out_channels + co) * np;
                       int64_t i = 0;
                       for (; i + 8 <= np; i += 8)
                         for (int j = 0; j < 8; ++j) acc[j] += double(src[i + j]);
                       for (; i < np; ++i) acc[0] += double(src[i]);
                     }
                     grad_bias[co] =
                         T(((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])));
                   }
                 });
  const bool need_gcol = grad_input || grad_offset || grad_mask;
  if (!need_gcol && !grad_weight) return;
  if (p.batch == 0 || np == 0) {
    if (grad_weight) std::fill_n(grad_weight, wsize, T(0));
    if (grad_input) std::fill_n(grad_input, p.batch * p.in_channels * plane, T(0));
    if (grad_offset) std::fill_n(grad_offset, p.batch * 2 * kk * np, T(0));
    if (grad_mask) std::fill_n(grad_mask, p.batch * kk * np, T(0));
    return;
  }
  const Padded g(p);
  const Blocks bl(cig, kk);
  const int64_t panels = bl.panel.back();
  const T* wb = need_gcol ? pack_backward_weight(p, bl, weight) : nullptr;
  const Pooled<T> xp_buf(size_t(g.size()));
  T* xp = xp_buf.data();
  // Tiles are cut into kSlices fixed runs, each summed in order into its own grad_input image and
  // grad_weight partial by one thread: the partial sums, and so the results, do not depend on the threads.
  // Small images get smaller tiles, so that every slice has two. A weight larger than L2 makes each slice's
  // grad_weight partial (and each tile's update of it) expensive: then 2 slices of one tile.
  const bool large = wsize > kLargeWeight;
  const int64_t per = large ? 2 : 2 * kSlices, want = (np + per - 1) / per;
  const int64_t cap = std::clamp<int64_t>((want + 5) / 6 * 6, 24, kTileBackward);
  const int64_t tiles = (np + cap - 1) / cap, slices = std::min(large ? 2 : kSlices, tiles);
  const int nt = team_size(slices, p.out_channels * kg * cap * (need_gcol && grad_weight ? 2 : 1));
  // Each slice's first tile overwrites its partial, so that it needs no zeroing.
  T* gw_part = grad_weight ? scratch<T>(size_t(slices * wsize), 8) : nullptr;
  std::vector<std::unique_ptr<Pooled<T>>> gin_buf;
  T* gin[kSlices] = {};
  if (grad_input)
    for (int64_t s = 0; s < slices; ++s) {
      gin_buf.push_back(std::make_unique<Pooled<T>>(size_t(g.size())));
      gin[s] = gin_buf.back()->data();
    }
  for (int64_t n = 0; n < p.batch; ++n) {
    pad_image(p, g, input + n * p.in_channels * plane, xp);
    // Rows [lo, hi) of each grad_input slice are zeroed when a tile first reaches them.
    int64_t lo[kSlices], hi[kSlices];
    std::fill_n(lo, kSlices, 0);
    std::fill_n(hi, kSlices, 0);
#pragma omp parallel num_threads(nt) if (nt > 1)
    {
      T* col = grad_weight ? scratch<T>(size_t(cap * bl.ld), 0) : nullptr;
      T* gcol = need_gcol ? scratch<T>(size_t(cap * bl.ld), 1) : nullptr;
      Tile<T> tile = tile_buffers<T>(kk, cap, true);
      T* acc = scratch<T>(size_t(4 * kk * cap), 5);
#pragma omp for schedule(dynamic, 1)
      for (int64_t s = 0; s < slices; ++s)
        for (int64_t ti = tiles * s / slices; ti < tiles * (s + 1) / slices; ++ti) {
          tile.p0 = ti * cap;
          tile.size = std::min(cap, np - tile.p0);
          const T* gout = grad_output + n * p.out_channels * np + tile.p0;
          make_tile(p, g, n, offset, mask, false, tile);
          if (grad_input) {
            int64_t r0 = g.hp, r1 = 0;
            for (int64_t k = 0; k < kk; ++k)
              for (int64_t l = 0; l < tile.size; ++l)
                if (const int64_t at = tile.idx[k * cap + l]; at != 0) {
                  r0 = std::min(r0, at / g.wp);
                  r1 = std::max(r1, at / g.wp + 2);
                }
            if (r0 < r1) {
              if (lo[s] == hi[s]) lo[s] = hi[s] = r0;
              if (r0 < lo[s]) std::fill(gin[s] + r0 * g.row(), gin[s] + lo[s] * g.row(), T(0));
              if (r1 > hi[s]) std::fill(gin[s] + hi[s] * g.row(), gin[s] + r1 * g.row(), T(0));
              lo[s] = std::min(lo[s], r0);
              hi[s] = std::max(hi[s], r1);
            }
          }
          if (need_gcol) std::fill_n(acc, 4 * kk * cap, T(0));
          for (int64_t gr = 0; gr < p.groups; ++gr)
            for (int64_t ch = 0; ch < bl.chunks(); ++ch) {
              const int64_t b0 = bl.chunk[size_t(ch)], b1 = bl.chunk[size_t(ch + 1)];
              const int64_t qc = bl.start[size_t(b0)];
              // gcol [tile, len] = dY_g^T [tile, cog] x weight panels [cog, len], block by block
              if (need_gcol)
                for (int64_t b = b0; b < b1; ++b)
                  mm<T>(tile.size, bl.len(b), cog, gout + gr * cog * np, 1, np,
                        wb + (gr * panels + bl.panel[size_t(b)]) * cog * 64, 64, cog * 64,
                        gcol + (bl.start[size_t(b)] - qc), bl.ld, false);
              sample_backward(g, xp, tile, kk, cig, gr, qc, bl.start[size_t(b1)], gcol, col, bl.ld,
                              grad_input ? gin[s] : nullptr, acc);
              // gw_g [cog, len] += dY_g [cog, tile] x col [tile, len]
              if (grad_weight)
                for (int64_t b = b0; b < b1; ++b) {
                  const int64_t q0 = bl.start[size_t(b)];
                  mm<T>(cog, bl.len(b), tile.size, gout + gr * cog * np, np, 1, col + (q0 - qc), bl.ld, 64,
                        gw_part + s * wsize + gr * cog * kg + q0, kg, n > 0 || ti > tiles * s / slices);
                }
            }
          if (need_gcol)
            for (int64_t k = 0; k < kk; ++k) {
              const int64_t at = k * cap, pix = tile.p0;
              offset_mask_gradients(tile.size, cap, acc + at, acc + kk * cap + at, acc + 2 * kk * cap + at,
                                    acc + 3 * kk * cap + at, tile.w + 4 * at, tile.lh + at, tile.lw + at,
                                    tile.m + at,
                                    grad_offset ? grad_offset + (n * 2 * kk + 2 * k) * np + pix : nullptr,
                                    grad_offset ? grad_offset + (n * 2 * kk + 2 * k + 1) * np + pix : nullptr,
                                    grad_mask ? grad_mask + (n * kk + k) * np + pix : nullptr);
            }
        }
      if (grad_input) {  // sum the slices covering each row in slice order, crop, back to NCHW
        T* sum = scratch<T>(size_t(g.row()), 3);
        T* gin_n = grad_input + n * p.in_channels * plane;
#pragma omp for schedule(static)
        for (int64_t y = 0; y < p.in_h; ++y) {
          const int64_t yp = y + 2;
          const T* src = nullptr;
          for (int64_t s = 0; s < slices; ++s) {
            if (yp < lo[s] || yp >= hi[s]) continue;
            const T* row = gin[s] + yp * g.row();
            if (!src) {
              src = row;
            } else {
              if (src != sum) std::copy(src, src + g.row(), sum);
              for (int64_t i = 0; i < g.row(); ++i) sum[i] += row[i];
              src = sum;
            }
          }
          if (!src) {
            for (int64_t c = 0; c < p.in_channels; ++c)
              std::fill_n(gin_n + c * plane + y * p.in_w, p.in_w, T(0));
          } else {
            transpose(p.in_w, p.in_channels, src + 2 * g.c, g.c, gin_n + y * p.in_w, plane);
          }
        }
      }
    }
  }
  if (grad_weight)  // the slices' sum in slice order, back to the weight's layout
    parallel_for(p.out_channels, std::max<int64_t>(1, kParallelWork / std::max<int64_t>(1, kg)),
                 [&](int64_t begin, int64_t end) {
                   for (int64_t co = begin; co < end; ++co)
                     for (int64_t k = 0; k < kk; ++k)
                       for (int64_t c = 0; c < cig; ++c) {
                         T v = gw_part[co * kg + k * cig + c];
                         for (int64_t s = 1; s < slices; ++s) v += gw_part[s * wsize + co * kg + k * cig + c];
                         grad_weight[(co * cig + c) * kk + k] = v;
                       }
                 });
}

#define DM_INSTANTIATE(T)                                                                              \
  template void deform_conv2d_forward<T>(const ConvGeometry&, const T*, const T*, const T*, const T*,  \
                                         const T*, T*, bool);                                          \
  template void deform_conv2d_backward<T>(const ConvGeometry&, const T*, const T*, const T*, const T*, \
                                          const T*, T*, T*, T*, T*, T*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
