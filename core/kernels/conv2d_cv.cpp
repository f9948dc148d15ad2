// Channel-vector convolution, forward and stride-1 backward-input.
//
// Register tile: 32 output channels (two zmm) x 8 output pixels of one row = 16 accumulators. The
// reduction runs tap by tap, input channel by input channel: per step two vector loads of packed weights
// (layout [block][tap][input channel][32]) and eight broadcasts of source pixels, 16 FMAs. A tile whose taps
// all stay inside the source rows reads the NCHW source in place; a tile at a border first copies its
// window (zero outside the image) into a small patch. Rows of taps outside the image are skipped. The
// epilogue transposes the 16 accumulators in registers and stores eight pixels per channel row.
// Threads own contiguous runs of (image, group, channel block, output row): each keeps one block's
// weights (at most 590 KB for 512 input channels x 3x3) in its L2.

#include <omp.h>

#include <algorithm>
#include <vector>

#include "core/kernels/conv2d_cv.h"
#include "core/kernels/loops.h"
#include "core/kernels/sgemm.h"
#include "core/kernels/simd.h"

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#if defined(__AVX512F__)
#include <immintrin.h>
#endif
#pragma GCC diagnostic pop

namespace depthmot::core::kernels {

#if defined(__AVX512F__)
namespace {

constexpr int64_t kPix = 8;  // pixels per tile

// One correlation: out[o][y][x] = bias[o] + sum_{c, i, j} w[o][c][i][j] src[c][y * sy + oy[i]][x * sx +
// ox[j]] for o < m (a multiple of 32), zero outside the src_h x src_w planes. `packed` holds m / 32 blocks of
// [taps][channels][32].
struct CvConv {
  const float* src;
  int64_t channels, src_h, src_w;
  const float* packed;
  const float* bias;
  float* out;
  int64_t m, out_h, out_w;
  int64_t sy, sx;
  std::vector<int64_t> oy, ox;
};

// acc[j][v] += sum over taps t and channels c of a_t[c][16 v + lane] * src_t[c * cs + j * SX] (SX == 0:
// runtime stride sx), then out[(16 v + lane) * os + j] = acc (+ bias) for j < np.
// Not inlined: inside the big driver GCC spills the accumulators on every step.
template <int SX, int P>
__attribute__((noinline)) void tile(int64_t ntaps, const float* const* srcs, const float* const* as,
                                    int64_t channels, int64_t cs, int64_t sx_rt, float* out, int64_t os,
                                    int64_t np, const float* bias) {
  const int64_t sx = SX ? SX : sx_rt;
  __m512 acc[kPix][2];
  for (auto& a : acc) a[0] = a[1] = _mm512_setzero_ps();
  for (int64_t t = 0; t < ntaps; ++t) {
    const float* s = srcs[t];
    const float* a = as[t];
    for (int64_t c = 0; c < channels; ++c, s += cs, a += 32) {
      const __m512 w0 = _mm512_load_ps(a), w1 = _mm512_load_ps(a + 16);
#pragma GCC unroll 8
      for (int j = 0; j < P; ++j) {
        const __m512 b = _mm512_set1_ps(s[j * sx]);
        acc[j][0] = _mm512_fmadd_ps(w0, b, acc[j][0]);
        acc[j][1] = _mm512_fmadd_ps(w1, b, acc[j][1]);
      }
    }
  }
  const __mmask8 keep = __mmask8((1u << np) - 1);
  const __m512i lo = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 4, 5, 6, 7, 20, 21, 22, 23);
  const __m512i hi = _mm512_setr_epi32(8, 9, 10, 11, 24, 25, 26, 27, 12, 13, 14, 15, 28, 29, 30, 31);
  for (int v = 0; v < 2; ++v) {
    if (bias) {
      const __m512 bv = _mm512_loadu_ps(bias + 16 * v);
      for (int j = 0; j < P; ++j) acc[j][v] = _mm512_add_ps(acc[j][v], bv);
    }
    // 8 pixel vectors of 16 channels -> per channel, 8 pixels: u[q] / u[4 + q] hold channels q, q + 4,
    // q + 8, q + 12 (one per 128-bit lane) of pixels 0-3 / 4-7.
    __m512 t[8], u[8];
    for (int i = 0; i < 4; ++i) {
      t[2 * i] = _mm512_unpacklo_ps(acc[2 * i][v], acc[2 * i + 1][v]);
      t[2 * i + 1] = _mm512_unpackhi_ps(acc[2 * i][v], acc[2 * i + 1][v]);
    }
    for (int h = 0; h < 2; ++h) {
      const __m512d a0 = _mm512_castps_pd(t[4 * h]), a1 = _mm512_castps_pd(t[4 * h + 1]);
      const __m512d a2 = _mm512_castps_pd(t[4 * h + 2]), a3 = _mm512_castps_pd(t[4 * h + 3]);
      u[4 * h] = _mm512_castpd_ps(_mm512_unpacklo_pd(a0, a2));
      u[4 * h + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(a0, a2));
      u[4 * h + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(a1, a3));
      u[4 * h + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(a1, a3));
    }
    float* o = out + 16 * v * os;
    for (int q = 0; q < 4; ++q) {
      const __m512 w01 = _mm512_permutex2var_ps(u[q], lo, u[4 + q]);  // channels q, q + 4
      const __m512 w23 = _mm512_permutex2var_ps(u[q], hi, u[4 + q]);  // channels q + 8, q + 12
      _mm256_mask_storeu_ps(o + q * os, keep, _mm512_castps512_ps256(w01));
      _mm256_mask_storeu_ps(o + (q + 4) * os, keep, _mm512_extractf32x8_ps(w01, 1));
      _mm256_mask_storeu_ps(o + (q + 8) * os, keep, _mm512_castps512_ps256(w23));
      _mm256_mask_storeu_ps(o + (q + 12) * os, keep, _mm512_extractf32x8_ps(w23, 1));
    }
  }
}

template <int P>
void run_tile_p(int64_t ntaps, const float* const* srcs, const float* const* as, int64_t channels, int64_t cs,
                int64_t sx, float* out, int64_t os, int64_t np, const float* bias) {
  if (sx == 1) return tile<1, P>(ntaps, srcs, as, channels, cs, 1, out, os, np, bias);
  if (sx == 2) return tile<2, P>(ntaps, srcs, as, channels, cs, 2, out, os, np, bias);
  tile<0, P>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
}

// A tile of np pixels runs the P = max(np, 4) kernel: below 8 accumulators the FMA latency shows.
void run_tile(int64_t ntaps, const float* const* srcs, const float* const* as, int64_t channels, int64_t cs,
              int64_t sx, float* out, int64_t os, int64_t np, const float* bias) {
  switch (np) {
    case 8:
      return run_tile_p<8>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    case 7:
      return run_tile_p<7>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    case 6:
      return run_tile_p<6>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    case 5:
      return run_tile_p<5>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    default:
      return run_tile_p<4>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
  }
}

// dst[q] = src[q] for q in [q0, q1), 0 for the other q < n (src[q] is only read for q in [q0, q1)).
inline void copy_window(const float* src, int64_t q0, int64_t q1, int64_t n, float* dst) {
  for (int64_t q = 0; q < n; q += 16) {
    const int64_t a = std::clamp<int64_t>(q0 - q, 0, 16), b = std::clamp<int64_t>(q1 - q, 0, 16);
    const __mmask16 keep = __mmask16(((1u << b) - 1) & ~((1u << a) - 1));
    const __m512 v = _mm512_maskz_loadu_ps(keep, src + q);
    _mm512_mask_storeu_ps(dst + q, __mmask16((1u << std::min<int64_t>(16, n - q)) - 1), v);
  }
}

// The tiles of every output row of a correlation: x0, pixels, and for a tile whose window leaves the
// source row, its place in the row's patches (-1: read in place).
struct RowPlan {
  struct Tile {
    int64_t x0, np, span, patch;
  };
  std::vector<Tile> tiles;
  int64_t patch_floats = 0;  // per output row
  int64_t min_ox = 0;
};

RowPlan plan_row(const CvConv& cv) {
  RowPlan plan;
  const auto [mn, mx] = std::minmax_element(cv.ox.begin(), cv.ox.end());
  plan.min_ox = *mn;
  // ceil(out_w / 8) tiles of nearly equal width (34 = 7 + 7 + 7 + 7 + 6, not 8 + 8 + 8 + 8 + 2).
  const int64_t count = (cv.out_w + kPix - 1) / kPix, base = cv.out_w / count, wider = cv.out_w % count;
  for (int64_t x0 = 0, n = 0; n < count; x0 += base + (n < wider), ++n) {
    const int64_t np = base + (n < wider), pix = std::max<int64_t>(np, 4);
    const int64_t span = (pix - 1) * cv.sx + *mx - *mn + 1, ix_lo = x0 * cv.sx + *mn;
    const bool inside = ix_lo >= 0 && ix_lo + span <= cv.src_w;
    plan.tiles.push_back({x0, np, span, inside ? -1 : plan.patch_floats});
    if (!inside) plan.patch_floats += cv.channels * int64_t(cv.oy.size()) * span;
  }
  return plan;
}

// Source rows of the taps of output row y that lie inside the image (tap row indices into cv.oy).
int64_t valid_rows(const CvConv& cv, int64_t y, int64_t* rows) {
  int64_t n = 0;
  for (int64_t i = 0; i < int64_t(cv.oy.size()); ++i) {
    const int64_t iy = y * cv.sy + cv.oy[size_t(i)];
    if (iy >= 0 && iy < cv.src_h) rows[n++] = i;
  }
  return n;
}

// Runs a list of correlations: first the border patches of every row (patch[c][r][q] =
// src[c][row r][ix_lo + q], zero outside the image; shared by all channel blocks), then the tiles, split
// over the threads by (conv, channel block, output row).
void run_convs(const std::vector<CvConv>& convs) {
  const size_t nc = convs.size();
  std::vector<RowPlan> plans;
  std::vector<int64_t> first(nc + 1, 0), patch_at(nc + 1, 0);
  int64_t max_taps = 1;
  for (size_t i = 0; i < nc; ++i) {
    const CvConv& cv = convs[i];
    plans.push_back(plan_row(cv));
    first[i + 1] = first[i] + cv.m / kCvBlock * cv.out_h;
    patch_at[i + 1] = patch_at[i] + plans[i].patch_floats * cv.out_h;
    max_taps = std::max(max_taps, int64_t(cv.oy.size() * cv.ox.size()));
  }
  static thread_local Scratch patch_buf;
  float* patches = patch_buf.get(size_t(std::max<int64_t>(patch_at[nc], 1)));
  std::vector<int64_t> conv_rows(nc + 1, 0);
  for (size_t i = 0; i < nc; ++i) conv_rows[i + 1] = conv_rows[i] + convs[i].out_h;
  parallel_for(conv_rows[nc], 16, [&](int64_t begin, int64_t end) {
    for (int64_t item = begin; item < end; ++item) {
      const size_t i =
          size_t(std::upper_bound(conv_rows.begin(), conv_rows.end(), item) - conv_rows.begin()) - 1;
      const CvConv& cv = convs[i];
      const RowPlan& plan = plans[i];
      const int64_t y = item - conv_rows[i], plane = cv.src_h * cv.src_w;
      int64_t rows[64];
      const int64_t nrows = valid_rows(cv, y, rows);
      for (const RowPlan::Tile& t : plan.tiles) {
        if (t.patch < 0) continue;
        float* patch = patches + patch_at[i] + y * plan.patch_floats + t.patch;
        const int64_t ix_lo = t.x0 * cv.sx + plan.min_ox;
        const int64_t q0 = std::clamp<int64_t>(-ix_lo, 0, t.span),
                      q1 = std::clamp(cv.src_w - ix_lo, q0, t.span);
        for (int64_t c = 0; c < cv.channels; ++c)
          for (int64_t r = 0; r < nrows; ++r) {
            const float* src = cv.src + c * plane + (y * cv.sy + cv.oy[size_t(rows[r])]) * cv.src_w + ix_lo;
            copy_window(src, q0, q1, t.span, patch + (c * nrows + r) * t.span);
          }
      }
    }
  });
  const CvConv& c0 = convs.front();
  const int64_t row_work =
      std::max<int64_t>(1, c0.channels * int64_t(c0.oy.size() * c0.ox.size()) * c0.out_w);
  parallel_for(
      first[nc], std::max<int64_t>(1, (int64_t(1) << 12) / row_work), [&](int64_t begin, int64_t end) {
        std::vector<const float*> srcs(static_cast<size_t>(max_taps)), as(static_cast<size_t>(max_taps));
        for (int64_t item = begin; item < end; ++item) {
          const size_t i = size_t(std::upper_bound(first.begin(), first.end(), item) - first.begin()) - 1;
          const CvConv& cv = convs[i];
          const RowPlan& plan = plans[i];
          const int64_t b = (item - first[i]) / cv.out_h, y = (item - first[i]) % cv.out_h;
          const int64_t kw = int64_t(cv.ox.size()), plane = cv.src_h * cv.src_w,
                        out_plane = cv.out_h * cv.out_w;
          const float* a_block = cv.packed + b * int64_t(cv.oy.size()) * kw * cv.channels * kCvBlock;
          const float* bias = cv.bias ? cv.bias + b * kCvBlock : nullptr;
          float* out_row = cv.out + b * kCvBlock * out_plane + y * cv.out_w;
          int64_t rows[64];
          const int64_t nrows = valid_rows(cv, y, rows);
          for (const RowPlan::Tile& t : plan.tiles) {
            int64_t ntaps = 0;
            const float* patch = patches + patch_at[i] + y * plan.patch_floats + t.patch;
            for (int64_t r = 0; r < nrows; ++r) {
              const int64_t iy = y * cv.sy + cv.oy[size_t(rows[r])];
              for (int64_t j = 0; j < kw; ++j) {
                srcs[size_t(ntaps)] = t.patch < 0 ? cv.src + iy * cv.src_w + t.x0 * cv.sx + cv.ox[size_t(j)]
                                                  : patch + r * t.span + cv.ox[size_t(j)] - plan.min_ox;
                as[size_t(ntaps++)] = a_block + (rows[r] * kw + j) * cv.channels * kCvBlock;
              }
            }
            const int64_t cs = t.patch < 0 ? plane : nrows * t.span;
            run_tile(ntaps, srcs.data(), as.data(), cv.channels, cs, cv.sx, out_row + t.x0, out_plane, t.np,
                     bias);
          }
        }
      });
}

// Transposes a 32 x ncols block (element (l, q) at src[l * rs + q]) into 32-float columns: column q goes
// to dst(q)[0, 32).
template <class Dst>
void pack_block(const float* src, int64_t rs, int64_t ncols, Dst&& dst) {
  for (int64_t h = 0; h < 2; ++h)
    for (int64_t q0 = 0; q0 < ncols; q0 += 16) {
      const __mmask16 keep = simd::lanes(ncols - q0);
      __m512 r[16];
      for (int64_t l = 0; l < 16; ++l) r[l] = _mm512_maskz_loadu_ps(keep, src + (16 * h + l) * rs + q0);
      simd::transpose16(r);
      for (int64_t k = 0; k < 16 && q0 + k < ncols; ++k) _mm512_store_ps(dst(q0 + k) + 16 * h, r[k]);
    }
}

}  // namespace

bool conv2d_cv_forward_applicable(const Conv2dParams& p) {
  return p.out_per_group() % kCvBlock == 0 && p.kernel_h <= 64 && p.out_h > 0 && p.out_w > 0;
}

void conv2d_cv_forward(const Conv2dParams& p, const float* input, const float* weight, const float* bias,
                       float* out) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const int64_t per_group = cog * taps * cig;
  static thread_local Scratch wbuf;
  float* packed = wbuf.get(size_t(p.groups * per_group));
  // packed[g][block][t][c][32] = weight[g * cog + 32 block + l][c][t].
  const int64_t blocks = cog / kCvBlock, per_block = per_group / blocks;
  parallel_for(p.groups * blocks, std::max<int64_t>(1, 16384 / per_block), [&](int64_t begin, int64_t end) {
    for (int64_t item = begin; item < end; ++item) {
      float* dst = packed + item * per_block;
      pack_block(weight + item * per_block, cig * taps, cig * taps,
                 [&](int64_t q) { return dst + ((q % taps) * cig + q / taps) * kCvBlock; });
    }
  });
  std::vector<CvConv> convs;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      CvConv cv;
      cv.src = input + (n * p.in_channels + g * cig) * p.in_h * p.in_w;
      cv.channels = cig;
      cv.src_h = p.in_h;
      cv.src_w = p.in_w;
      cv.packed = packed + g * per_group;
      cv.bias = bias ? bias + g * cog : nullptr;
      cv.out = out + (n * p.out_channels + g * cog) * p.out_h * p.out_w;
      cv.m = cog;
      cv.out_h = p.out_h;
      cv.out_w = p.out_w;
      cv.sy = p.stride_h;
      cv.sx = p.stride_w;
      for (int64_t i = 0; i < p.kernel_h; ++i) cv.oy.push_back(i * p.dil_h - p.pad_h);
      for (int64_t j = 0; j < p.kernel_w; ++j) cv.ox.push_back(j * p.dil_w - p.pad_w);
      convs.push_back(std::move(cv));
    }
  run_convs(convs);
}

bool conv2d_cv_backward_input_applicable(const Conv2dParams& p) {
  return p.stride_h == 1 && p.stride_w == 1 && p.in_per_group() % kCvBlock == 0 && p.kernel_h <= 64 &&
         p.out_h > 0 && p.out_w > 0;
}

void conv2d_cv_backward_input(const Conv2dParams& p, const float* grad_out, const float* weight,
                              float* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kh = p.kernel_h, kw = p.kernel_w;
  const int64_t taps = kh * kw, per_group = cog * taps * cig;
  static thread_local Scratch wbuf;
  float* packed = wbuf.get(size_t(p.groups * per_group));
  // grad_input = correlation of grad_out with w'[c][o][i'][j'] = w[o][c][kh - 1 - i'][kw - 1 - j'].
  // packed[g][block][t'][o][32] = weight[g * cog + o][32 block + l][taps - 1 - t'].
  const int64_t blocks = cig / kCvBlock, per_block = per_group / blocks;
  parallel_for(p.groups * blocks, std::max<int64_t>(1, 16384 / per_block), [&](int64_t begin, int64_t end) {
    for (int64_t item = begin; item < end; ++item) {
      const int64_t g = item / blocks, b = item % blocks;
      float* dst = packed + item * per_block;
      if (taps == 1) {  // 1x1: rows of the weight are the columns
        for (int64_t o = 0; o < cog; ++o)
          std::copy_n(weight + (g * cog + o) * cig + b * kCvBlock, kCvBlock, dst + o * kCvBlock);
        continue;
      }
      for (int64_t o = 0; o < cog; ++o)
        pack_block(weight + ((g * cog + o) * cig + b * kCvBlock) * taps, taps, taps,
                   [&](int64_t q) { return dst + ((taps - 1 - q) * cog + o) * kCvBlock; });
    }
  });
  std::vector<CvConv> convs;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      CvConv cv;
      cv.src = grad_out + (n * p.out_channels + g * cog) * p.out_h * p.out_w;
      cv.channels = cog;
      cv.src_h = p.out_h;
      cv.src_w = p.out_w;
      cv.packed = packed + g * per_group;
      cv.bias = nullptr;
      cv.out = grad_input + (n * p.in_channels + g * cig) * p.in_h * p.in_w;
      cv.m = cig;
      cv.out_h = p.in_h;
      cv.out_w = p.in_w;
      cv.sy = cv.sx = 1;
      for (int64_t i = 0; i < kh; ++i) cv.oy.push_back(i * p.dil_h + p.pad_h - (kh - 1) * p.dil_h);
      for (int64_t j = 0; j < kw; ++j) cv.ox.push_back(j * p.dil_w + p.pad_w - (kw - 1) * p.dil_w);
      convs.push_back(std::move(cv));
    }
  run_convs(convs);
}

#else  // no AVX-512: never applicable

bool conv2d_cv_forward_applicable(const Conv2dParams&) {
  return false;
}
void conv2d_cv_forward(const Conv2dParams&, const float*, const float*, const float*, float*) {}
bool conv2d_cv_backward_input_applicable(const Conv2dParams&) {
  return false;
}
void conv2d_cv_backward_input(const Conv2dParams&, const float*, const float*, float*) {}

#endif

}  // namespace depthmot::core::kernels
