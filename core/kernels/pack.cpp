#include "core/kernels/pack.h"

#include <algorithm>

namespace depthmot::core::kernels {

constexpr int64_t MR = kSgemmMR;

void pack_a(int64_t m, int64_t k, int64_t kc, const float* a, int64_t rs, int64_t cs, float alpha, float* dst,
            int64_t i_begin, int64_t i_end) {
  if (i_end < 0) i_end = m;
#if defined(__AVX512F__)
  if (cs == 1 && rs != 1) {
    static_assert(MR == 8, "one 256-bit store per packed column");
    const int64_t mp = (m + MR - 1) / MR * MR;
    for (int64_t k0 = 0; k0 < k; k0 += kc) {
      const int64_t kb = std::min(kc, k - k0);
      for (int64_t i0 = i_begin; i0 < i_end; i0 += MR) {
        float* panel = dst + k0 * mp + i0 * kb;
        pack_a_columns<MR>(a + i0 * rs + k0, rs, std::min(MR, m - i0), kb, alpha,
                           [panel](int64_t q) { return panel + q * MR; });
      }
    }
    return;
  }
#endif
  pack_a_gather(
      m, k, kc, [&](int64_t i, int64_t p) { return alpha * a[i * rs + p * cs]; }, dst, i_begin, i_end);
}

void pack_a_ref(int64_t m, int64_t k, int64_t kc, const float* a, int64_t rs, int64_t cs, float alpha,
                float* dst, int64_t i_begin, int64_t i_end) {
  if (i_end < 0) i_end = m;
  const int64_t mp = (m + MR - 1) / MR * MR;
  const int64_t row_end = i_begin + (i_end - i_begin + MR - 1) / MR * MR;  // whole panels
  for (int64_t p = 0; p < k; ++p) {
    const int64_t k0 = p / kc * kc, kb = std::min(kc, k - k0);
    for (int64_t i = i_begin; i < row_end; ++i) {
      const int64_t i0 = i / MR * MR;
      dst[k0 * mp + i0 * kb + (p - k0) * MR + (i - i0)] = i < m ? alpha * a[i * rs + p * cs] : 0.0f;
    }
  }
}

}  // namespace depthmot::core::kernels
