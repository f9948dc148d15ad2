#include "core/kernels/sgemm.h"

#include <omp.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>
#include <vector>

// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics (GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif
#pragma GCC diagnostic pop

#include "core/kernels/loops.h"
#include "core/kernels/pack.h"
#include "core/kernels/simd.h"

namespace depthmot::core::kernels {

constexpr int64_t MR = kSgemmMR, NR = kSgemmNR;

const char* sgemm_isa() {
#if defined(__AVX512F__)
  return "avx512 8x48";
#elif defined(__AVX2__) && defined(__FMA__)
  return "avx2 4x24";
#else
  return "portable 4x16";
#endif
}

Scratch::~Scratch() {
  std::free(data_);
}

float* Scratch::get(size_t n) {
  if (n <= size_) return data_;
  size_t grown = std::max(n, size_ + size_ / 2);
  grown = (grown + 15) / 16 * 16;
  std::free(data_);
  data_ = static_cast<float*>(std::aligned_alloc(64, grown * sizeof(float)));
  if (!data_) {
    size_ = 0;
    throw std::bad_alloc();
  }
  size_ = grown;
  return data_;
}

// ---------------------------------------------------------------------------------------------------------
// Micro-kernels.

void sgemm_ukernel_ref(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t m,
                       int64_t n, TileMode mode, const float* bias) {
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      float acc = 0.0f;
      for (int64_t p = 0; p < kc; ++p) acc += a[p * MR + i] * b[p * NR + j];
      float& out = c[i * ldc + j];
      out = mode == TileMode::Accumulate ? out + acc : mode == TileMode::Bias ? acc + bias[i] : acc;
    }
}

#if defined(__AVX512F__)

namespace {
using simd::lanes;

// B row p of the tile is at b + p * NR (packed) or rows[p] + offset (read in place).
template <bool kRows>
inline void ukernel_avx512(int64_t kc, const float* a, const float* b, const float* const* rows,
                           int64_t offset, float* c, int64_t ldc, int64_t m, int64_t n, TileMode mode,
                           const float* bias, int64_t prefetch) {
  __m512 c00 = _mm512_setzero_ps(), c01 = c00, c02 = c00, c10 = c00, c11 = c00, c12 = c00;
  __m512 c20 = c00, c21 = c00, c22 = c00, c30 = c00, c31 = c00, c32 = c00;
  __m512 c40 = c00, c41 = c00, c42 = c00, c50 = c00, c51 = c00, c52 = c00;
  __m512 c60 = c00, c61 = c00, c62 = c00, c70 = c00, c71 = c00, c72 = c00;
#define DM_ROW(r)                               \
  {                                             \
    const __m512 ar = _mm512_set1_ps(a[r]);     \
    c##r##0 = _mm512_fmadd_ps(ar, b0, c##r##0); \
    c##r##1 = _mm512_fmadd_ps(ar, b1, c##r##1); \
    c##r##2 = _mm512_fmadd_ps(ar, b2, c##r##2); \
  }
#define DM_STEP                                                                             \
  {                                                                                         \
    const float* bp = kRows ? *rows++ + offset : b;                                         \
    if (kRows && prefetch) {                                                                \
      _mm_prefetch(reinterpret_cast<const char*>(bp + prefetch), _MM_HINT_T0);              \
      _mm_prefetch(reinterpret_cast<const char*>(bp + prefetch + 16), _MM_HINT_T0);         \
      _mm_prefetch(reinterpret_cast<const char*>(bp + prefetch + 32), _MM_HINT_T0);         \
    }                                                                                       \
    const __m512 b0 = _mm512_loadu_ps(bp);                                                  \
    const __m512 b1 = _mm512_loadu_ps(bp + 16);                                             \
    const __m512 b2 = _mm512_loadu_ps(bp + 32);                                             \
    DM_ROW(0) DM_ROW(1) DM_ROW(2) DM_ROW(3) DM_ROW(4) DM_ROW(5) DM_ROW(6) DM_ROW(7) a += 8; \
    if (!kRows) b += 48;                                                                    \
  }
  int64_t p = 0;
  for (; p + 4 <= kc; p += 4) {
    _mm_prefetch(reinterpret_cast<const char*>(a + 64), _MM_HINT_T0);
    DM_STEP DM_STEP DM_STEP DM_STEP
  }
  for (; p < kc; ++p) DM_STEP
#undef DM_STEP
#undef DM_ROW

  const __m512 acc[8][3] = {{c00, c01, c02}, {c10, c11, c12}, {c20, c21, c22}, {c30, c31, c32},
                            {c40, c41, c42}, {c50, c51, c52}, {c60, c61, c62}, {c70, c71, c72}};
  const __mmask16 k0 = lanes(n), k1 = lanes(n - 16), k2 = lanes(n - 32);
  const bool full = n >= 48;
  for (int64_t i = 0; i < m && i < 8; ++i) {
    float* row = c + i * ldc;
    __m512 v0 = acc[i][0], v1 = acc[i][1], v2 = acc[i][2];
    if (mode == TileMode::Accumulate) {
      if (full) {
        v0 = _mm512_add_ps(v0, _mm512_loadu_ps(row));
        v1 = _mm512_add_ps(v1, _mm512_loadu_ps(row + 16));
        v2 = _mm512_add_ps(v2, _mm512_loadu_ps(row + 32));
      } else {
        v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(k0, row));
        v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(k1, row + 16));
        v2 = _mm512_add_ps(v2, _mm512_maskz_loadu_ps(k2, row + 32));
      }
    } else if (mode == TileMode::Bias) {
      const __m512 bi = _mm512_set1_ps(bias[i]);
      v0 = _mm512_add_ps(v0, bi);
      v1 = _mm512_add_ps(v1, bi);
      v2 = _mm512_add_ps(v2, bi);
    }
    if (full) {
      _mm512_storeu_ps(row, v0);
      _mm512_storeu_ps(row + 16, v1);
      _mm512_storeu_ps(row + 32, v2);
    } else {
      _mm512_mask_storeu_ps(row, k0, v0);
      _mm512_mask_storeu_ps(row + 16, k1, v1);
      _mm512_mask_storeu_ps(row + 32, k2, v2);
    }
  }
}

// Narrow tiles (n <= 16 NV): NV vectors per row, 8 NV accumulators. Used for the ends of image rows.
template <bool kRows, int NV>
void ukernel_narrow(int64_t kc, const float* a, const float* b, const float* const* rows, int64_t offset,
                    float* c, int64_t ldc, int64_t m, int64_t n, TileMode mode, const float* bias) {
  __m512 acc[8][NV];
  for (auto& r : acc)
    for (auto& v : r) v = _mm512_setzero_ps();
  for (int64_t p = 0; p < kc; ++p) {
    const float* bp = kRows ? rows[p] + offset : b + p * 48;
    __m512 bv[NV];
    for (int v = 0; v < NV; ++v) bv[v] = _mm512_loadu_ps(bp + 16 * v);
    for (int r = 0; r < 8; ++r) {
      const __m512 ar = _mm512_set1_ps(a[p * 8 + r]);
      for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_fmadd_ps(ar, bv[v], acc[r][v]);
    }
  }
  for (int64_t i = 0; i < m && i < 8; ++i) {
    float* row = c + i * ldc;
    for (int v = 0; v < NV; ++v) {
      const __mmask16 k = lanes(n - 16 * v);
      __m512 x = acc[i][v];
      if (mode == TileMode::Accumulate) x = _mm512_add_ps(x, _mm512_maskz_loadu_ps(k, row + 16 * v));
      if (mode == TileMode::Bias) x = _mm512_add_ps(x, _mm512_set1_ps(bias[i]));
      _mm512_mask_storeu_ps(row + 16 * v, k, x);
    }
  }
}

}  // namespace

void sgemm_ukernel(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t m, int64_t n,
                   TileMode mode, const float* bias) {
  if (n <= 16) return ukernel_narrow<false, 1>(kc, a, b, nullptr, 0, c, ldc, m, n, mode, bias);
  if (n <= 32) return ukernel_narrow<false, 2>(kc, a, b, nullptr, 0, c, ldc, m, n, mode, bias);
  ukernel_avx512<false>(kc, a, b, nullptr, 0, c, ldc, m, n, mode, bias, 0);
}

void sgemm_ukernel_rows(int64_t kc, const float* a, const float* const* rows, int64_t offset, float* c,
                        int64_t ldc, int64_t m, int64_t n, TileMode mode, const float* bias,
                        int64_t prefetch) {
  if (n <= 16) return ukernel_narrow<true, 1>(kc, a, nullptr, rows, offset, c, ldc, m, n, mode, bias);
  if (n <= 32) return ukernel_narrow<true, 2>(kc, a, nullptr, rows, offset, c, ldc, m, n, mode, bias);
  ukernel_avx512<true>(kc, a, nullptr, rows, offset, c, ldc, m, n, mode, bias, prefetch);
}

#elif defined(__AVX2__) && defined(__FMA__)

void sgemm_ukernel(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t m, int64_t n,
                   TileMode mode, const float* bias) {
  __m256 acc[4][3];
  for (auto& r : acc)
    for (auto& v : r) v = _mm256_setzero_ps();
  for (int64_t p = 0; p < kc; ++p) {
    const __m256 b0 = _mm256_loadu_ps(b), b1 = _mm256_loadu_ps(b + 8), b2 = _mm256_loadu_ps(b + 16);
    for (int r = 0; r < 4; ++r) {
      const __m256 ar = _mm256_broadcast_ss(a + r);
      acc[r][0] = _mm256_fmadd_ps(ar, b0, acc[r][0]);
      acc[r][1] = _mm256_fmadd_ps(ar, b1, acc[r][1]);
      acc[r][2] = _mm256_fmadd_ps(ar, b2, acc[r][2]);
    }
    a += 4;
    b += 24;
  }
  alignas(32) float tile[4][24];
  for (int r = 0; r < 4; ++r)
    for (int j = 0; j < 3; ++j) _mm256_store_ps(&tile[r][8 * j], acc[r][j]);
  for (int64_t i = 0; i < m && i < 4; ++i) {
    float* row = c + i * ldc;
    for (int64_t j = 0; j < n && j < 24; ++j)
      row[j] = mode == TileMode::Accumulate ? row[j] + tile[i][j]
               : mode == TileMode::Bias ? tile[i][j] + bias[i]
                                        : tile[i][j];
  }
}

#else

void sgemm_ukernel(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t m, int64_t n,
                   TileMode mode, const float* bias) {
  float acc[MR][NR] = {};
  for (int64_t p = 0; p < kc; ++p) {
    for (int64_t i = 0; i < MR; ++i)
      for (int64_t j = 0; j < NR; ++j) acc[i][j] += a[i] * b[j];
    a += MR;
    b += NR;
  }
  for (int64_t i = 0; i < m && i < MR; ++i) {
    float* row = c + i * ldc;
    for (int64_t j = 0; j < n && j < NR; ++j)
      row[j] = mode == TileMode::Accumulate ? row[j] + acc[i][j]
               : mode == TileMode::Bias ? acc[i][j] + bias[i]
                                        : acc[i][j];
  }
}

#endif

#if !defined(__AVX512F__)
void sgemm_ukernel_rows(int64_t kc, const float* a, const float* const* rows, int64_t offset, float* c,
                        int64_t ldc, int64_t m, int64_t n, TileMode mode, const float* bias, int64_t) {
  // Gather the rows into a packed panel, a few K steps at a time (the panel stays in L1).
  constexpr int64_t kStep = 64;
  alignas(64) float panel[kStep * NR];
  for (int64_t p0 = 0; p0 < kc; p0 += kStep) {
    const int64_t kb = std::min(kStep, kc - p0);
    for (int64_t p = 0; p < kb; ++p) std::memcpy(panel + p * NR, rows[p0 + p] + offset, sizeof(float) * NR);
    sgemm_ukernel(kb, a + p0 * MR, panel, c, ldc, m, n, p0 > 0 ? TileMode::Accumulate : mode, bias);
  }
  if (kc == 0) sgemm_ukernel(0, a, nullptr, c, ldc, m, n, mode, bias);  // reads no B
}
#endif

void sdot_ukernel_ref(int64_t k, const float* a, int64_t lda, const float* b, int64_t ldb, float* c,
                      int64_t ldc, int64_t m, int64_t n, bool accumulate) {
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      float acc = 0.0f;
      for (int64_t p = 0; p < k; ++p) acc += a[i * lda + p] * b[j * ldb + p];
      c[i * ldc + j] = accumulate ? c[i * ldc + j] + acc : acc;
    }
}

#if defined(__AVX512F__)

namespace {
// Sums of the 16 lanes of each of 4 vectors, as the 4 low lanes of a __m128.
inline __m128 sum4(__m512 v0, __m512 v1, __m512 v2, __m512 v3) {
  // 512 -> 256: add the halves, two vectors per register.
  const __m512 s01 = _mm512_add_ps(_mm512_shuffle_f32x4(v0, v1, 0x44), _mm512_shuffle_f32x4(v0, v1, 0xEE));
  const __m512 s23 = _mm512_add_ps(_mm512_shuffle_f32x4(v2, v3, 0x44), _mm512_shuffle_f32x4(v2, v3, 0xEE));
  // [v0 lo+hi (8) | v1 lo+hi (8)] and the same for v2, v3; now 128-bit lanes: v0a v0b v1a v1b.
  const __m512 t = _mm512_add_ps(_mm512_shuffle_f32x4(s01, s23, 0x88), _mm512_shuffle_f32x4(s01, s23, 0xDD));
  // t lanes (128-bit): v0, v1, v2, v3 (4 floats each); reduce within each 128-bit lane.
  const __m512 u = _mm512_add_ps(t, _mm512_permute_ps(t, 0x4E));
  const __m512 w = _mm512_add_ps(u, _mm512_permute_ps(u, 0xB1));
  // Lane 0 of each 128-bit block holds a sum; gather them.
  const __m512i idx = _mm512_setr_epi32(0, 4, 8, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
  return _mm512_castps512_ps128(_mm512_permutexvar_ps(idx, w));
}

// The 24 sums of a 4 x 6 dot tile, as sum4 returns them (row-major, four per vector), into s[row][col].
// Rows 1 and 3 start two floats into a vector, so the stores are unaligned.
inline void spread_sums(__m128 q0, __m128 q1, __m128 q2, __m128 q3, __m128 q4, __m128 q5, float s[4][8]) {
  _mm_storeu_ps(s[0], q0);
  _mm_storeu_ps(s[0] + 4, q1);
  _mm_storeu_ps(s[1] + 2, q2);
  _mm_storeu_ps(s[2], q3);
  _mm_storeu_ps(s[2] + 4, q4);
  _mm_storeu_ps(s[3] + 2, q5);
  s[1][0] = s[0][6];
  s[1][1] = s[0][7];
  s[3][0] = s[2][6];
  s[3][1] = s[2][7];
}
}  // namespace

void sdot_ukernel(int64_t k, const float* a, int64_t lda, const float* b, int64_t ldb, float* c, int64_t ldc,
                  int64_t m, int64_t n, bool accumulate) {
  // Rows past m / n alias the last valid row: computed, never stored, never out of bounds.
  const float* a0 = a;
  const float* a1 = a + std::min<int64_t>(1, m - 1) * lda;
  const float* a2 = a + std::min<int64_t>(2, m - 1) * lda;
  const float* a3 = a + std::min<int64_t>(3, m - 1) * lda;
  const float* b0 = b;
  const float* b1 = b + std::min<int64_t>(1, n - 1) * ldb;
  const float* b2 = b + std::min<int64_t>(2, n - 1) * ldb;
  const float* b3 = b + std::min<int64_t>(3, n - 1) * ldb;
  const float* b4 = b + std::min<int64_t>(4, n - 1) * ldb;
  const float* b5 = b + std::min<int64_t>(5, n - 1) * ldb;
  __m512 c00 = _mm512_setzero_ps(), c01 = c00, c02 = c00, c03 = c00, c04 = c00, c05 = c00;
  __m512 c10 = c00, c11 = c00, c12 = c00, c13 = c00, c14 = c00, c15 = c00;
  __m512 c20 = c00, c21 = c00, c22 = c00, c23 = c00, c24 = c00, c25 = c00;
  __m512 c30 = c00, c31 = c00, c32 = c00, c33 = c00, c34 = c00, c35 = c00;
#define DM_COL(j, LOAD)                                     \
  {                                                         \
    __m512 bv = LOAD(b##j + p);                             \
    __asm__("" : "+v"(bv)); /* one load, not one per FMA */ \
    c0##j = _mm512_fmadd_ps(av0, bv, c0##j);                \
    c1##j = _mm512_fmadd_ps(av1, bv, c1##j);                \
    c2##j = _mm512_fmadd_ps(av2, bv, c2##j);                \
    c3##j = _mm512_fmadd_ps(av3, bv, c3##j);                \
  }
#define DM_STEP(LOAD)                                                                               \
  {                                                                                                 \
    const __m512 av0 = LOAD(a0 + p), av1 = LOAD(a1 + p), av2 = LOAD(a2 + p), av3 = LOAD(a3 + p);    \
    DM_COL(0, LOAD) DM_COL(1, LOAD) DM_COL(2, LOAD) DM_COL(3, LOAD) DM_COL(4, LOAD) DM_COL(5, LOAD) \
  }
  int64_t p = 0;
  for (; p + 16 <= k; p += 16) DM_STEP(_mm512_loadu_ps)
  if (p < k) {
    const __mmask16 mask = __mmask16((1u << (k - p)) - 1);
    auto load = [mask](const float* x) { return _mm512_maskz_loadu_ps(mask, x); };
    DM_STEP(load)
  }
#undef DM_STEP
#undef DM_COL
  float s[4][8];
  spread_sums(sum4(c00, c01, c02, c03), sum4(c04, c05, c10, c11), sum4(c12, c13, c14, c15),
              sum4(c20, c21, c22, c23), sum4(c24, c25, c30, c31), sum4(c32, c33, c34, c35), s);
  for (int64_t i = 0; i < m && i < 4; ++i) {
    float* row = c + i * ldc;
    for (int64_t j = 0; j < n && j < 6; ++j) row[j] = accumulate ? row[j] + s[i][j] : s[i][j];
  }
}

#else

void sdot_ukernel(int64_t k, const float* a, int64_t lda, const float* b, int64_t ldb, float* c, int64_t ldc,
                  int64_t m, int64_t n, bool accumulate) {
  // Eight interleaved partial sums per element let the compiler vectorise along p.
  constexpr int L = 8;
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      const float* x = a + i * lda;
      const float* y = b + j * ldb;
      float part[L] = {};
      int64_t p = 0;
      for (; p + L <= k; p += L)
        for (int l = 0; l < L; ++l) part[l] += x[p + l] * y[p + l];
      for (int l = 0; p + l < k; ++l) part[l] += x[p + l] * y[p + l];
      float s = 0.0f;
      for (float v : part) s += v;
      c[i * ldc + j] = accumulate ? c[i * ldc + j] + s : s;
    }
}

#endif

void sdot_ukernel_rows_ref(const SdotRows& s, int64_t rows, int64_t len, float* acc, bool load_acc,
                           DotStore store, float* c, int64_t ldc, int64_t m, int64_t n) {
  for (int64_t i = 0; i < kSdotMR; ++i)
    for (int64_t j = 0; j < kSdotNR; ++j) {
      float sum = load_acc ? acc[i * kSdotNR + j] : 0.0f;
      for (int64_t r = s.rlo[j]; r < std::min(rows, s.rhi[j]); ++r) {
        if (r < 0) continue;
        const float* x = s.a[i] + r * s.a_step;
        const float* y = s.b[j] + r * s.b_step;
        for (int64_t p = std::max<int64_t>(s.lo[j], 0); p < std::min(s.hi[j], len); ++p) sum += x[p] * y[p];
      }
      if (store == DotStore::Keep) {
        acc[i * kSdotNR + j] = sum;
      } else if (i < m && j < n) {
        float& out = c[i * ldc + j];
        out = store == DotStore::Accumulate ? out + sum : sum;
      }
    }
}

#if defined(__AVX512F__)

void sdot_ukernel_rows(const SdotRows& s, int64_t rows, int64_t len, float* acc, bool load_acc,
                       DotStore store, float* c, int64_t ldc, int64_t m, int64_t n) {
  __m512 c00, c01, c02, c03, c04, c05, c10, c11, c12, c13, c14, c15;
  __m512 c20, c21, c22, c23, c24, c25, c30, c31, c32, c33, c34, c35;
#define DM_ACC(F)                                                                                         \
  F(0, 0)                                                                                                 \
  F(0, 1)                                                                                                 \
  F(0, 2)                                                                                                 \
  F(0, 3)                                                                                                 \
  F(0, 4) F(0, 5) F(1, 0) F(1, 1) F(1, 2) F(1, 3) F(1, 4) F(1, 5) F(2, 0) F(2, 1) F(2, 2) F(2, 3) F(2, 4) \
      F(2, 5) F(3, 0) F(3, 1) F(3, 2) F(3, 3) F(3, 4) F(3, 5)
#define DM_LOAD(i, j) c##i##j = load_acc ? _mm512_load_ps(acc + 16 * (6 * i + j)) : _mm512_setzero_ps();
  DM_ACC(DM_LOAD)
#undef DM_LOAD
  // Column range of each B row and the chunks of 16 where every row is inside it (unmasked loads).
  int64_t lo[6], hi[6], max_lo = 0, min_hi = len;
  for (int j = 0; j < 6; ++j) {
    lo[j] = std::clamp<int64_t>(s.lo[j], 0, len);
    hi[j] = std::clamp<int64_t>(s.hi[j], lo[j], len);
    max_lo = std::max(max_lo, lo[j]);
    min_hi = std::min(min_hi, hi[j]);
  }
  const int64_t p_start = (max_lo + 15) / 16 * 16;
  const int64_t p_stop = min_hi > p_start ? p_start + (min_hi - p_start) / 16 * 16 : p_start;
  for (int64_t r = 0; r < rows; ++r) {
    const float* a0 = s.a[0] + r * s.a_step;
    const float* a1 = s.a[1] + r * s.a_step;
    const float* a2 = s.a[2] + r * s.a_step;
    const float* a3 = s.a[3] + r * s.a_step;
    bool live[6];
    const float* b[6];
    for (int j = 0; j < 6; ++j) {
      live[j] = r >= s.rlo[j] && r < s.rhi[j];
      b[j] = live[j] ? s.b[j] + r * s.b_step : s.b[j];
    }
    const bool all_live = live[0] && live[1] && live[2] && live[3] && live[4] && live[5];
#define DM_COL(j, LOADB)                     \
  {                                          \
    __m512 bv = LOADB(j);                    \
    __asm__("" : "+v"(bv));                  \
    c0##j = _mm512_fmadd_ps(av0, bv, c0##j); \
    c1##j = _mm512_fmadd_ps(av1, bv, c1##j); \
    c2##j = _mm512_fmadd_ps(av2, bv, c2##j); \
    c3##j = _mm512_fmadd_ps(av3, bv, c3##j); \
  }
#define DM_STEP(LOADA, LOADB)                                                                             \
  {                                                                                                       \
    const __m512 av0 = LOADA(a0), av1 = LOADA(a1), av2 = LOADA(a2), av3 = LOADA(a3);                      \
    DM_COL(0, LOADB) DM_COL(1, LOADB) DM_COL(2, LOADB) DM_COL(3, LOADB) DM_COL(4, LOADB) DM_COL(5, LOADB) \
  }
    // Masked chunk at p: A lanes below len, B lanes inside each row's range (rows out of the image: none).
    // A macro, not a lambda: captured accumulators would live in memory.
#define DM_LA(x) _mm512_maskz_loadu_ps(ma, x + p)
#define DM_LB(j) _mm512_maskz_loadu_ps(mb[j], b[j] + p)
#define DM_MASKED(P)                                                                                        \
  {                                                                                                         \
    const int64_t p = (P);                                                                                  \
    const __mmask16 ma = lanes(len - p);                                                                    \
    __mmask16 mb[6];                                                                                        \
    for (int j = 0; j < 6; ++j) {                                                                           \
      const int64_t x0 = std::clamp<int64_t>(lo[j] - p, 0, 16), x1 = std::clamp<int64_t>(hi[j] - p, 0, 16); \
      mb[j] = live[j] && x1 > x0 ? __mmask16(lanes(x1) & ~lanes(x0)) : __mmask16(0);                        \
    }                                                                                                       \
    DM_STEP(DM_LA, DM_LB)                                                                                   \
  }
    if (!all_live) {
      for (int64_t q = 0; q < len; q += 16) DM_MASKED(q)
      continue;
    }
    for (int64_t q = 0; q < p_start && q < len; q += 16) DM_MASKED(q)
    for (int64_t q = std::max(p_stop, p_start); q < len; q += 16) DM_MASKED(q)
#undef DM_LA
#undef DM_LB
#undef DM_MASKED
#define DM_LA(x) _mm512_loadu_ps(x + p)
#define DM_LB(j) _mm512_loadu_ps(b[j] + p)
    for (int64_t p = p_start; p < p_stop; p += 16) DM_STEP(DM_LA, DM_LB)
#undef DM_LA
#undef DM_LB
#undef DM_STEP
#undef DM_COL
  }
  if (store == DotStore::Keep) {
#define DM_SAVE(i, j) _mm512_store_ps(acc + 16 * (6 * i + j), c##i##j);
    DM_ACC(DM_SAVE)
#undef DM_SAVE
    return;
  }
#undef DM_ACC
  float sums[4][8];
  spread_sums(sum4(c00, c01, c02, c03), sum4(c04, c05, c10, c11), sum4(c12, c13, c14, c15),
              sum4(c20, c21, c22, c23), sum4(c24, c25, c30, c31), sum4(c32, c33, c34, c35), sums);
  for (int64_t i = 0; i < m && i < 4; ++i) {
    float* row = c + i * ldc;
    for (int64_t j = 0; j < n && j < 6; ++j)
      row[j] = store == DotStore::Accumulate ? row[j] + sums[i][j] : sums[i][j];
  }
}

#else

void sdot_ukernel_rows(const SdotRows& s, int64_t rows, int64_t len, float* acc, bool load_acc,
                       DotStore store, float* c, int64_t ldc, int64_t m, int64_t n) {
  sdot_ukernel_rows_ref(s, rows, len, acc, load_acc, store, c, ldc, m, n);
}

#endif

// ---------------------------------------------------------------------------------------------------------
// B packing and the strided driver.

int64_t sgemm_block_k(int64_t k, int64_t max_kc) {
  if (k <= 0) return 1;
  const int64_t blocks = (k + max_kc - 1) / max_kc;
  return (k + blocks - 1) / blocks;
}

#if defined(__AVX512F__)
using simd::transpose16;
#endif

void sgemm_pack_b(int64_t kb, int64_t n, const float* b, int64_t rs, int64_t cs, float* dst) {
#if defined(__AVX512F__)
  if (rs == 1 && cs != 1 && NR % 16 == 0) {
    // B stored transposed (columns contiguous): 16 x 16 blocks through registers.
    for (int64_t j0 = 0; j0 < NR; j0 += 16)
      for (int64_t p0 = 0; p0 < kb; p0 += 16) {
        const __mmask16 mp = lanes(kb - p0);
        __m512 r[16];
        for (int64_t j = 0; j < 16; ++j)
          r[j] = j0 + j < n ? _mm512_maskz_loadu_ps(mp, b + (j0 + j) * cs + p0) : _mm512_setzero_ps();
        transpose16(r);
        for (int64_t q = 0; q < 16 && p0 + q < kb; ++q) _mm512_storeu_ps(dst + (p0 + q) * NR + j0, r[q]);
      }
    return;
  }
#endif
  for (int64_t p = 0; p < kb; ++p) {
    const float* src = b + p * rs;
    float* out = dst + p * NR;
    int64_t j = 0;
    if (cs == 1) {
      std::memcpy(out, src, size_t(n) * sizeof(float));
      j = n;
    } else {
      for (; j < n; ++j) out[j] = src[j * cs];
    }
    for (; j < NR; ++j) out[j] = 0.0f;
  }
}

namespace {

constexpr int64_t kMaxKc = 256;

// C row-major (unit column stride, row stride ldc), beta in {0, 1}.
void sgemm_rowmajor(int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t a_rs, int64_t a_cs,
                    const float* b, int64_t b_rs, int64_t b_cs, bool accumulate, float* c, int64_t ldc) {
  const int64_t kc = sgemm_block_k(k, kMaxKc);
  static thread_local Scratch packed_a_buf;
  float* packed_a = packed_a_buf.get(packed_a_size(m, k));
  const int64_t m_panels = (m + MR - 1) / MR, n_tiles = (n + NR - 1) / NR;
  const int64_t work = m * n * k;
  const int nt = omp_in_parallel() || work < (int64_t(1) << 21) ? 1 : omp_get_max_threads();
  // Few column tiles: split the rows instead (each thread then packs the B panels it uses).
  const bool split_rows = n_tiles < 2 * nt && m_panels >= 2 * nt;
  auto body = [&](int t, int nth, bool barrier) {
    {
      const int64_t p0 = m_panels * t / nth, p1 = m_panels * (t + 1) / nth;
      pack_a(m, k, kc, a, a_rs, a_cs, alpha, packed_a, p0 * MR, std::min(m, p1 * MR));
    }
    if (barrier) {
#pragma omp barrier
    }
    static thread_local Scratch bbuf;
    float* bp = bbuf.get(size_t(kc * NR));
    int64_t t0 = 0, t1 = n_tiles, q0 = 0, q1 = m_panels;
    if (split_rows) {
      q0 = m_panels * t / nth;
      q1 = m_panels * (t + 1) / nth;
    } else {
      t0 = n_tiles * t / nth;
      t1 = n_tiles * (t + 1) / nth;
    }
    for (int64_t jt = t0; jt < t1; ++jt) {
      const int64_t j0 = jt * NR, nb = std::min(NR, n - j0);
      for (int64_t k0 = 0; k0 < k; k0 += kc) {
        const int64_t kb = std::min(kc, k - k0);
        sgemm_pack_b(kb, nb, b + k0 * b_rs + j0 * b_cs, b_rs, b_cs, bp);
        const TileMode mode = accumulate || k0 > 0 ? TileMode::Accumulate : TileMode::Overwrite;
        for (int64_t q = q0; q < q1; ++q) {
          const int64_t i0 = q * MR;
          sgemm_ukernel(kb, packed_a_panel(packed_a, m, k, kc, k0, i0), bp, c + i0 * ldc + j0, ldc,
                        std::min(MR, m - i0), nb, mode);
        }
      }
    }
  };
  if (nt == 1) {
    body(0, 1, false);
    return;
  }
#pragma omp parallel num_threads(nt)
  body(omp_get_thread_num(), omp_get_num_threads(), true);
}

}  // namespace

void sgemm(int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t a_rs, int64_t a_cs,
           const float* b, int64_t b_rs, int64_t b_cs, float beta, float* c, int64_t c_rs, int64_t c_cs) {
  if (m <= 0 || n <= 0) return;
  auto scale_c = [&](float* cc, int64_t rs, int64_t cs) {
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) {
        float& v = cc[i * rs + j * cs];
        v = beta == 0.0f ? 0.0f : v * beta;
      }
  };
  if (k <= 0 || alpha == 0.0f) {
    scale_c(c, c_rs, c_cs);
    return;
  }
  if (beta != 0.0f && beta != 1.0f) scale_c(c, c_rs, c_cs);
  const bool accumulate = beta != 0.0f;
  if (c_cs == 1 || n == 1) {
    sgemm_rowmajor(m, n, k, alpha, a, a_rs, a_cs, b, b_rs, b_cs, accumulate, c, c_rs);
  } else if (c_rs == 1 || m == 1) {
    // C^T = B^T A^T is row-major.
    sgemm_rowmajor(n, m, k, alpha, b, b_cs, b_rs, a, a_cs, a_rs, accumulate, c, c_cs);
  } else {
    std::vector<float> tmp(size_t(m * n));
    if (accumulate)
      for (int64_t i = 0; i < m; ++i)
        for (int64_t j = 0; j < n; ++j) tmp[size_t(i * n + j)] = c[i * c_rs + j * c_cs];
    sgemm_rowmajor(m, n, k, alpha, a, a_rs, a_cs, b, b_rs, b_cs, accumulate, tmp.data(), n);
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) c[i * c_rs + j * c_cs] = tmp[size_t(i * n + j)];
  }
}

void sgemm_ref(int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t a_rs, int64_t a_cs,
               const float* b, int64_t b_rs, int64_t b_cs, float beta, float* c, int64_t c_rs, int64_t c_cs) {
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      double acc = 0.0;
      for (int64_t p = 0; p < k; ++p) acc += double(a[i * a_rs + p * a_cs]) * double(b[p * b_rs + j * b_cs]);
      float& out = c[i * c_rs + j * c_cs];
      out = float(alpha * acc + (beta == 0.0f ? 0.0 : double(beta) * double(out)));
    }
}

}  // namespace depthmot::core::kernels
