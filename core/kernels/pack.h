#pragma once
// Packing of GEMM A operands into micro-panels: the one A packer of the sgemm driver (sgemm.cpp), the
// implicit-GEMM convolution (conv2d.cpp: weights, per-phase weight gathers, grad_out blocks) and the
// channel-vector convolution (conv2d_cv.cpp: weight blocks of 32 output channels). Raw pointers only.
//
// Layout of an m x k matrix A packed in panels of MR rows with K blocks of kc: for each K block
// [k0, k0 + kb) (kb = min(kc, k - k0)) in order, for each panel of rows [i0, i0 + MR), a kb x MR micro-panel:
// element (i, p) of A sits at dst[k0 * mp + i0 * kb + (p - k0) * MR + (i - i0)], mp = m rounded up to a
// multiple of MR; rows past m are zero. MR is kSgemmMR (sgemm.h), the rows of the broadcast micro-kernels.
// The channel-vector kernels use panels of kCvBlock rows and one K block, with the columns permuted
// (pack_a_columns).

#include <cstddef>
#include <cstdint>

#include "core/kernels/sgemm.h"
#include "core/kernels/simd.h"

namespace depthmot::core::kernels {

/// Size in floats of an m x k matrix packed by pack_a (any kc).
inline size_t packed_a_size(int64_t m, int64_t k) {
  const int64_t mp = (m + kSgemmMR - 1) / kSgemmMR * kSgemmMR;
  return size_t(mp * (k > 1 ? k : 1));
}

/// The micro-panel of rows [i0, i0 + MR) (i0 a multiple of MR) in the K block starting at k0.
inline const float* packed_a_panel(const float* packed, int64_t m, int64_t k, int64_t kc, int64_t k0,
                                   int64_t i0) {
  const int64_t mp = (m + kSgemmMR - 1) / kSgemmMR * kSgemmMR;
  const int64_t kb = k - k0 < kc ? k - k0 : kc;
  return packed + k0 * mp + i0 * kb;
}

/// Packs alpha * A (element (i, p) at a[i * rs + p * cs]) in the layout above. Rows [i_begin, i_end) only
/// when given (i_begin a multiple of MR; the last panel is completed with zeros past m), so that threads can
/// pack disjoint parts. Rows contiguous along k (cs == 1) are transposed 16 x 16 in registers (AVX-512).
void pack_a(int64_t m, int64_t k, int64_t kc, const float* a, int64_t rs, int64_t cs, float alpha, float* dst,
            int64_t i_begin = 0, int64_t i_end = -1);

/// Naive twin of pack_a: every element written from the index formula of the layout (the test oracle).
void pack_a_ref(int64_t m, int64_t k, int64_t kc, const float* a, int64_t rs, int64_t cs, float alpha,
                float* dst, int64_t i_begin = 0, int64_t i_end = -1);

/// As pack_a (without alpha) with element (i, p) = at(i, p): any gather, e.g. the transposed weights of
/// the taps of one backward-input phase. Plain loops.
template <class At>
void pack_a_gather(int64_t m, int64_t k, int64_t kc, At&& at, float* dst, int64_t i_begin = 0,
                   int64_t i_end = -1) {
  constexpr int64_t MR = kSgemmMR;
  if (i_end < 0) i_end = m;
  const int64_t mp = (m + MR - 1) / MR * MR;
  for (int64_t k0 = 0; k0 < k; k0 += kc) {
    const int64_t kb = kc < k - k0 ? kc : k - k0;
    for (int64_t i0 = i_begin; i0 < i_end; i0 += MR) {
      float* panel = dst + k0 * mp + i0 * kb;
      const int64_t rows = MR < m - i0 ? MR : m - i0;
      for (int64_t p = 0; p < kb; ++p) {
        float* out = panel + p * MR;
        int64_t i = 0;
        for (; i < rows; ++i) out[i] = at(i0 + i, k0 + p);
        for (; i < MR; ++i) out[i] = 0.0f;
      }
    }
  }
}

/// Naive twin of pack_a_columns.
template <int64_t R, class Dst>
void pack_a_columns_ref(const float* src, int64_t rs, int64_t rows, int64_t ncols, float alpha, Dst&& dst) {
  for (int64_t q = 0; q < ncols; ++q) {
    float* out = dst(q);
    for (int64_t i = 0; i < R; ++i) out[i] = i < rows ? alpha * src[i * rs + q] : 0.0f;
  }
}

/// One panel of R rows from a row-major block (element (i, q) at src[i * rs + q], rows <= R): column
/// q < ncols goes, times alpha (skipped when 1), to the R floats at dst(q); rows past `rows` are 0. With
/// AVX-512 and R == 8 or a multiple of 16, through in-register 16 x 16 transposes.
template <int64_t R, class Dst>
void pack_a_columns(const float* src, int64_t rs, int64_t rows, int64_t ncols, float alpha, Dst&& dst) {
#if defined(__AVX512F__)
  if constexpr (R == 8 || R % 16 == 0) {
    const __m512 scale = _mm512_set1_ps(alpha);
    const bool scaled = alpha != 1.0f;
    for (int64_t q0 = 0; q0 < ncols; q0 += 16) {
      const __mmask16 keep = simd::lanes(ncols - q0);
      for (int64_t h = 0; h < (R + 15) / 16; ++h) {
        __m512 r[16];
        for (int64_t l = 0; l < 16; ++l) {
          const int64_t i = 16 * h + l;
          if (i >= rows) {
            r[l] = _mm512_setzero_ps();
            continue;
          }
          r[l] = _mm512_maskz_loadu_ps(keep, src + i * rs + q0);
          if (scaled) r[l] = _mm512_mul_ps(scale, r[l]);
        }
        simd::transpose16(r);
        for (int64_t q = 0; q < 16 && q0 + q < ncols; ++q) {
          if constexpr (R == 8) {
            _mm256_storeu_ps(dst(q0 + q), _mm512_castps512_ps256(r[q]));
          } else {
            _mm512_storeu_ps(dst(q0 + q) + 16 * h, r[q]);
          }
        }
      }
    }
    return;
  }
#endif
  pack_a_columns_ref<R>(src, rs, rows, ncols, alpha, dst);
}

}  // namespace depthmot::core::kernels
