#pragma once
// Pieces of the Winograd F(4x4, 3x3) path shared by conv2d_winograd.cpp (forward, backward-input) and
// conv2d_winograd_bwdw.cpp (backward-weight): the tiling of an output into quads and groups of 16 tiles,
// and the input transform V = B^T d B. Internal to those files; see conv2d_winograd.h for the layouts.

#include <cstdint>

#if defined(__AVX512F__)
#include <immintrin.h>

#include "core/kernels/conv_geometry.h"
#include "core/kernels/simd.h"

namespace depthmot::core::kernels::winograd {

constexpr int64_t kLanes = 16;    // tiles per group (4 quads of 4)
constexpr int64_t kPad = 16;      // floats added to the transform strides: 36 rows 16 KB apart share L1 sets
constexpr int64_t kPrefetch = 2;  // channels ahead that the transforms prefetch

// One correlation on the Winograd path: out[n][o][y][x] = bias[o] + sum_{c, i, j} w[o][c][i][j]
// src[n][c][y - pad_h + i][x - pad_w + j] (zero outside the image), then max(., 0) when relu, with the
// transformed weights u of w.
struct WinoConv {
  const float* src = nullptr;
  int64_t batch = 1, channels = 1, src_h = 1, src_w = 1, pad_h = 1, pad_w = 1;
  const float* u = nullptr;
  const float* bias = nullptr;
  bool relu = false;
  float* out = nullptr;
  int64_t m = 1, out_h = 1, out_w = 1;
  // Derived (set_tiling): tile rows per image, quads per tile row, quads in all.
  int64_t tiles_h = 0, quads_w = 0, quads = 0;
};

// 3x3 kernel, stride 1, dilation 1, no groups, pads <= 2 (so that every tile's window starts at most 2
// pixels before the image), non-empty output.
inline bool geometry_ok(const ConvGeometry& p) {
  return p.kernel_h == 3 && p.kernel_w == 3 && p.stride_h == 1 && p.stride_w == 1 && p.dil_h == 1 &&
         p.dil_w == 1 && p.groups == 1 && p.pad_h >= 0 && p.pad_h <= 2 && p.pad_w >= 0 && p.pad_w <= 2 &&
         p.out_h > 0 && p.out_w > 0 && p.batch > 0;
}

// The forward pass of p as a correlation of `input` (its tiling not yet set).
inline WinoConv forward_correlation(const ConvGeometry& p, const float* input) {
  WinoConv w;
  w.src = input;
  w.batch = p.batch;
  w.channels = p.in_channels;
  w.src_h = p.in_h;
  w.src_w = p.in_w;
  w.pad_h = p.pad_h;
  w.pad_w = p.pad_w;
  w.m = p.out_channels;
  w.out_h = p.out_h;
  w.out_w = p.out_w;
  return w;
}

// The input gradient of p as a correlation of grad_out with the flipped weights, padded by 2 - pad.
inline WinoConv backward_input_correlation(const ConvGeometry& p, const float* grad_out) {
  WinoConv w;
  w.src = grad_out;
  w.batch = p.batch;
  w.channels = p.out_channels;
  w.src_h = p.out_h;
  w.src_w = p.out_w;
  w.pad_h = 2 - p.pad_h;
  w.pad_w = 2 - p.pad_w;
  w.m = p.in_channels;
  w.out_h = p.in_h;
  w.out_w = p.in_w;
  return w;
}

// Fills the derived fields of w from out_h, out_w and batch.
inline void set_tiling(WinoConv& w) {
  const int64_t tiles_w = (w.out_w + 3) / 4;
  w.tiles_h = (w.out_h + 3) / 4;
  w.quads_w = (tiles_w + 3) / 4;
  w.quads = w.batch * w.tiles_h * w.quads_w;
}

inline __m512 pd_lo(__m512 a, __m512 b) {
  return _mm512_castpd_ps(_mm512_unpacklo_pd(_mm512_castps_pd(a), _mm512_castps_pd(b)));
}
inline __m512 pd_hi(__m512 a, __m512 b) {
  return _mm512_castpd_ps(_mm512_unpackhi_pd(_mm512_castps_pd(a), _mm512_castps_pd(b)));
}

// r[c] lane 4 j + i = z[i] lane 4 j + c: 4x4 transposes inside each 128-bit lane (an involution).
inline void transpose4(const __m512 z[4], __m512 r[4]) {
  const __m512 t0 = _mm512_unpacklo_ps(z[0], z[1]), t1 = _mm512_unpackhi_ps(z[0], z[1]);
  const __m512 t2 = _mm512_unpacklo_ps(z[2], z[3]), t3 = _mm512_unpackhi_ps(z[2], z[3]);
  r[0] = pd_lo(t0, t2);
  r[1] = pd_hi(t0, t2);
  r[2] = pd_lo(t1, t3);
  r[3] = pd_hi(t1, t3);
}

// Lanes [lo, hi) of 16 (clipped).
inline __mmask16 lane_range(int64_t lo, int64_t hi) {
  return __mmask16(simd::lanes(hi) & ~simd::lanes(lo));
}

// Where quad q lies: image n, tile row ty, quad column qx.
struct Quad {
  int64_t n, ty, qx;
};
inline Quad quad_at(const WinoConv& w, int64_t q) {
  const int64_t per_image = w.tiles_h * w.quads_w, r = q % per_image;
  return {q / per_image, r / w.quads_w, r % w.quads_w};
}

// V of channels [c_begin, c_end) of the group whose first quad is q0: v[xi * ldx + (c - c_begin) * ldv +
// lane] for the 36 positions xi (6 row + column of the 6x6 transformed tile). Lane 4 j + i is tile j of
// quad q0 + i; quads past the end give zeros.
void input_transform_group(const WinoConv& w, int64_t q0, int64_t c_begin, int64_t c_end, float* v,
                           int64_t ldv, int64_t ldx);

// The register tile of the 36 GEMMs (forward, backward-input and backward-weight):
// c[r * ldc + 16 j + lane] (+)= sum_{t < k} a[r * lda + t] b[t * ldb + 16 j + lane], r < R, j < NV.
template <int R, int NV>
__attribute__((noinline)) void gemm_tile(int64_t k, const float* a, int64_t lda, const float* b, int64_t ldb,
                                         float* c, int64_t ldc, bool accumulate) {
  __m512 acc[R][NV];
  for (auto& row : acc)
    for (auto& x : row) x = _mm512_setzero_ps();
  for (int64_t t = 0; t < k; ++t, b += ldb) {
    __m512 v[NV];
    for (int j = 0; j < NV; ++j) v[j] = _mm512_load_ps(b + 16 * j);
    for (int r = 0; r < R; ++r) {
      const __m512 s = _mm512_set1_ps(a[r * lda + t]);
      for (int j = 0; j < NV; ++j) acc[r][j] = _mm512_fmadd_ps(s, v[j], acc[r][j]);
    }
  }
  for (int r = 0; r < R; ++r)
    for (int j = 0; j < NV; ++j) {
      float* dst = c + r * ldc + 16 * j;
      _mm512_store_ps(dst, accumulate ? _mm512_add_ps(_mm512_load_ps(dst), acc[r][j]) : acc[r][j]);
    }
}

}  // namespace depthmot::core::kernels::winograd

#endif
