#pragma once
// Float GEMM building blocks: a register-blocked micro-kernel over packed panels (BLIS style) and its
// variant that reads B rows in place through row pointers, B panel packing (with in-register 16 x 16
// transposes for operands stored the other way round; A panels are packed by pack.h), a strided SGEMM
// driver, and "dot" micro-kernels for products whose reduction runs along contiguous rows of both operands.
// Raw pointers only, no autograd.
//
// The micro-kernel computes an MR x NR tile of C from a packed A micro-panel (kc x MR, element (i, p) at
// a[p * MR + i]) and a packed B micro-panel (kc x NR, element (p, j) at b[p * NR + j]). MR and NR depend on
// the instruction set the library is compiled for: 8 x 48 with AVX-512 (24 zmm accumulators, about 99% of
// the FMA peak from L1), 4 x 24 with AVX2 + FMA (12 ymm), 4 x 16 in portable C++ otherwise. Panels are
// 64-byte aligned when they come from a Scratch buffer; the kernels do not require it.

#include <cstddef>
#include <cstdint>

namespace depthmot::core::kernels {

#if defined(__AVX512F__)
inline constexpr int64_t kSgemmMR = 8, kSgemmNR = 48;
#elif defined(__AVX2__) && defined(__FMA__)
inline constexpr int64_t kSgemmMR = 4, kSgemmNR = 24;
#else
inline constexpr int64_t kSgemmMR = 4, kSgemmNR = 16;
#endif
/// Tile of the dot micro-kernel (rows of A x rows of B).
inline constexpr int64_t kSdotMR = 4, kSdotNR = 6;
/// Name of the micro-kernel variant compiled in ("avx512 8x48", "avx2 4x24" or "portable 4x16").
const char* sgemm_isa();

/// A growable 64-byte-aligned float buffer, reused across calls (make it thread_local): the caching
/// allocator's role for kernel-private scratch, without touching fresh pages on every call.
class Scratch {
 public:
  Scratch() = default;
  ~Scratch();
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;
  /// At least n floats (contents unspecified); invalidates earlier pointers when it grows.
  float* get(size_t n);

 private:
  float* data_ = nullptr;
  size_t size_ = 0;
};

/// Tile epilogue of the micro-kernel: C = acc (Overwrite), C += acc (Accumulate), or C = acc + bias[i]
/// (Bias, bias indexed by tile row).
enum class TileMode { Overwrite, Accumulate, Bias };

/// C[i * ldc + j] for i < m, j < n (m <= MR, n <= NR) gets sum_p a[p * MR + i] * b[p * NR + j] over
/// p < kc, combined as `mode` says. Rows i >= m and columns j >= n of the panels are computed but not
/// stored, so padding them with zeros (or anything finite) is fine. kc == 0 stores 0 / C / bias. Narrow
/// tiles (n <= NR / 3 or 2 NR / 3) skip the columns past n (and do not read those B columns).
void sgemm_ukernel(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t m, int64_t n,
                   TileMode mode, const float* bias = nullptr);

/// As sgemm_ukernel, with B row p read in place from rows[p] + offset (NR contiguous floats, any alignment):
/// the implicit-GEMM convolution points the rows straight into the NCHW input. A non-zero `prefetch` also
/// prefetches rows[p] + offset + prefetch (the next tile along the rows) into L1.
void sgemm_ukernel_rows(int64_t kc, const float* a, const float* const* rows, int64_t offset, float* c,
                        int64_t ldc, int64_t m, int64_t n, TileMode mode, const float* bias = nullptr,
                        int64_t prefetch = 0);

/// Reference twin of sgemm_ukernel (plain loops, same contract, sums in the same p order).
void sgemm_ukernel_ref(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t m,
                       int64_t n, TileMode mode, const float* bias = nullptr);

/// Dot micro-kernel: C[i * ldc + j] (+)= sum_{p < k} a[i * lda + p] * b[j * ldb + p] for i < m <= kSdotMR,
/// j < n <= kSdotNR (accumulate adds to C, else overwrites). Rows i >= m / j >= n are not read. Any k.
void sdot_ukernel(int64_t k, const float* a, int64_t lda, const float* b, int64_t ldb, float* c, int64_t ldc,
                  int64_t m, int64_t n, bool accumulate);
/// Reference twin of sdot_ukernel.
void sdot_ukernel_ref(int64_t k, const float* a, int64_t lda, const float* b, int64_t ldb, float* c,
                      int64_t ldc, int64_t m, int64_t n, bool accumulate);

/// Operands of sdot_ukernel_rows: A rows a[i] + r * a_step and B rows b[j] + r * b_step for image rows
/// r = 0, 1, ...; element x of B row j counts as 0 unless lo[j] <= x < hi[j] and rlo[j] <= r < rhi[j]
/// (convolution taps that land in the padding). Rows past m / n may alias valid ones.
struct SdotRows {
  const float* a[kSdotMR];
  const float* b[kSdotNR];
  int64_t a_step = 0, b_step = 0;
  int64_t lo[kSdotNR], hi[kSdotNR], rlo[kSdotNR], rhi[kSdotNR];
};
/// Where sdot_ukernel_rows leaves its sums: kept unreduced in `acc`, or reduced into C (= or +=).
enum class DotStore { Keep, Overwrite, Accumulate };
/// C[i * ldc + j] (i < m, j < n) gets sum_{r < rows} sum_{x < len} A_i(r)[x] B_j(r)[x], plus the unreduced
/// partial sums in acc (kSdotMR * kSdotNR * 16 floats, 64-byte aligned) when load_acc; with DotStore::Keep
/// the partial sums go back to acc instead (so long reductions are reduced once, at the end).
void sdot_ukernel_rows(const SdotRows& s, int64_t rows, int64_t len, float* acc, bool load_acc,
                       DotStore store, float* c, int64_t ldc, int64_t m, int64_t n);
/// Reference twin of sdot_ukernel_rows (acc holds the 24 partial sums in its first 24 floats).
void sdot_ukernel_rows_ref(const SdotRows& s, int64_t rows, int64_t len, float* acc, bool load_acc,
                           DotStore store, float* c, int64_t ldc, int64_t m, int64_t n);

/// K blocking: the block length the drivers use for a reduction of length k (at most `max_kc`, blocks of
/// nearly equal length). Returns at least 1.
int64_t sgemm_block_k(int64_t k, int64_t max_kc);

/// Packs the kb x n block of B (element (p, j) at b[p * rs + j * cs]) into one kb x NR micro-panel,
/// zero-filling columns n..NR-1 (n <= NR).
void sgemm_pack_b(int64_t kb, int64_t n, const float* b, int64_t rs, int64_t cs, float* dst);

/// C = alpha * A * B + beta * C for float matrices with arbitrary element strides (as kernels::GemmParams:
/// element (i, j) of C at c[i * c_rs + j * c_cs]); beta == 0 ignores C's contents. Split over the OpenMP
/// threads by columns (or rows when C is narrow); every element is summed in one fixed order, whatever the
/// thread count. C must not overlap A or B.
void sgemm(int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t a_rs, int64_t a_cs,
           const float* b, int64_t b_rs, int64_t b_cs, float beta, float* c, int64_t c_rs, int64_t c_cs);
/// Naive triple loop with the same contract (accumulates in double): the test oracle.
void sgemm_ref(int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t a_rs, int64_t a_cs,
               const float* b, int64_t b_rs, int64_t b_cs, float beta, float* c, int64_t c_rs, int64_t c_cs);

}  // namespace depthmot::core::kernels
