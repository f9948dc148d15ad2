// Channel-vector backward-weight of float conv2d (AVX-512): grad_weight[o][c][i][j] = sum over images n and
// output pixels (y, x) of grad_out[n][o][y][x] * input[n][g * cig + c][y sh - ph + i dh][x sw - pw + j dw].
//
// Layouts (contiguous): input [N, C_in, H, W], grad_out [N, C_out, H_out, W_out], grad_weight
// [C_out, cig, kH, kW] (OIHW, overwritten). A GEMM whose reduction runs over output pixels: vector lanes
// along 32 output channels (2 zmm), times 8 weight columns = 8 input channels c..c+7 at one tap (i, j),
// which share one valid pixel range, so borders, strides and dilations only trim the loop bounds (taps in
// the padding do no work). Per pixel: 2 loads of grad_out transposed (gT[pixel][32 channels]),
// 8 broadcasts straight from the NCHW input, 16 FMAs.
//
// Loop order. Work items = (group, block of 32 output channels, chunk of column tiles), split over the
// threads. Per item: for each image, for each block of whole output rows: transpose
// grad_out[32][rows x W_out] into gT (per-thread scratch in L2), then for each column tile (8 channels x one
// tap, the taps of a channel octet adjacent so they reuse the same input rows) run the register tile over the
// block, accumulating into the item's partial sums [tile][8][32]; at the end transpose those into
// grad_weight. Each weight is summed over (image, row block, row, x) in that order whatever the thread count,
// so 1 and 2 threads give the same bits.

#include "core/kernels/conv2d_cv.h"

#include <omp.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "core/kernels/loops.h"
#include "core/kernels/sgemm.h"
#include "core/kernels/simd.h"

namespace depthmot::core::kernels {

#if defined(__AVX512F__)
namespace {

constexpr int64_t kCols = 8;                 // weight columns (input channels) per register tile
constexpr int64_t kTile = kCols * kCvBlock;  // floats of one tile's partial sums
// Output pixels per transposed block: gT (256 KB) lives in L2; large blocks amortize the per-tile overheads
// (measured better than L1-sized blocks of 256 pixels).
constexpr int64_t kBlockPixels = 2048;

int64_t ceil_div(int64_t a, int64_t b) {
  return (a + b - 1) / b;
}

using simd::transpose16;

// gt[q][o] = gy[o * plane + q] for o < 32, q < len.
void transpose_block(const float* gy, int64_t plane, int64_t len, float* gt) {
  for (int64_t q0 = 0; q0 < len; q0 += 16) {
    const int64_t nq = std::min<int64_t>(16, len - q0);
    const __mmask16 m = __mmask16((1u << nq) - 1);
    for (int64_t h = 0; h < 2; ++h) {
      __m512 r[16];
      for (int64_t o = 0; o < 16; ++o) r[o] = _mm512_maskz_loadu_ps(m, gy + (h * 16 + o) * plane + q0);
      transpose16(r);
      for (int64_t q = 0; q < nq; ++q) _mm512_store_ps(gt + (q0 + q) * kCvBlock + h * 16, r[q]);
    }
  }
}

// part[k * 32 + o] += sum_{r < rows} sum_{x < len} gt[r * gt_row + x * 32 + o] * src[k * plane + r * src_row
// + x * sw] for k < NC: one register tile of NC columns.
template <int NC>
void tile_kernel(const float* gt, int64_t gt_row, const float* src, int64_t plane, int64_t src_row,
                 int64_t sw, int64_t rows, int64_t len, float* part) {
  __m512 acc[NC][2];
  for (int k = 0; k < NC; ++k) {
    acc[k][0] = _mm512_load_ps(part + k * kCvBlock);
    acc[k][1] = _mm512_load_ps(part + k * kCvBlock + 16);
  }
  for (int64_t r = 0; r < rows; ++r) {
    const float* g = gt + r * gt_row;
    const float* s[NC];
    for (int k = 0; k < NC; ++k) s[k] = src + k * plane + r * src_row;
    if (sw == 1) {
      for (int64_t x = 0; x < len; ++x) {
        const __m512 a0 = _mm512_load_ps(g + x * kCvBlock), a1 = _mm512_load_ps(g + x * kCvBlock + 16);
        for (int k = 0; k < NC; ++k) {
          const __m512 b = _mm512_set1_ps(s[k][x]);
          acc[k][0] = _mm512_fmadd_ps(a0, b, acc[k][0]);
          acc[k][1] = _mm512_fmadd_ps(a1, b, acc[k][1]);
        }
      }
    } else {
      for (int64_t x = 0; x < len; ++x) {
        const __m512 a0 = _mm512_load_ps(g + x * kCvBlock), a1 = _mm512_load_ps(g + x * kCvBlock + 16);
        for (int k = 0; k < NC; ++k) {
          const __m512 b = _mm512_set1_ps(s[k][x * sw]);
          acc[k][0] = _mm512_fmadd_ps(a0, b, acc[k][0]);
          acc[k][1] = _mm512_fmadd_ps(a1, b, acc[k][1]);
        }
      }
    }
  }
  for (int k = 0; k < NC; ++k) {
    _mm512_store_ps(part + k * kCvBlock, acc[k][0]);
    _mm512_store_ps(part + k * kCvBlock + 16, acc[k][1]);
  }
}

// Taps [ta, ta + count) of one channel octet (nc channels), partial sums part[t - ta][k][o], into
// grad_weight rows gw[o * row + k * taps + t]. Whole octets go through 16 x 16 transposes (contiguous row
// stores instead of a scalar scatter that cost 6% on 512 -> 512 3x3).
void store_tiles(const float* part, int64_t ta, int64_t count, int64_t nc, int64_t taps, float* gw,
                 int64_t row) {
  if (ta != 0 || count != taps) {
    for (int64_t o = 0; o < kCvBlock; ++o)
      for (int64_t k = 0; k < nc; ++k)
        for (int64_t t = ta; t < ta + count; ++t)
          gw[o * row + k * taps + t] = part[(t - ta) * kTile + k * kCvBlock + o];
    return;
  }
  const int64_t ne = nc * taps;
  for (int64_t e0 = 0; e0 < ne; e0 += 16) {
    const int64_t n = std::min<int64_t>(16, ne - e0);
    const __mmask16 m = __mmask16((1u << n) - 1);
    for (int64_t h = 0; h < 2; ++h) {
      __m512 r[16];
      for (int64_t l = 0; l < 16; ++l) {
        const int64_t e = e0 + std::min(l, n - 1), k = e / taps, t = e % taps;
        r[l] = _mm512_load_ps(part + t * kTile + k * kCvBlock + h * 16);
      }
      transpose16(r);
      for (int64_t o = 0; o < 16; ++o) _mm512_mask_storeu_ps(gw + (h * 16 + o) * row + e0, m, r[o]);
    }
  }
}

using TileFn = void (*)(const float*, int64_t, const float*, int64_t, int64_t, int64_t, int64_t, int64_t,
                        float*);
constexpr TileFn kTileFns[kCols] = {tile_kernel<1>, tile_kernel<2>, tile_kernel<3>, tile_kernel<4>,
                                    tile_kernel<5>, tile_kernel<6>, tile_kernel<7>, tile_kernel<8>};

// Valid output range [lo, hi) along one axis for the tap offset `off` (= tap * dil - pad): the outputs whose
// input coordinate v * stride + off lies in [0, size).
void valid_range(int64_t out, int64_t size, int64_t stride, int64_t off, int64_t& lo, int64_t& hi) {
  lo = off >= 0 ? 0 : ceil_div(-off, stride);
  hi = size - off <= 0 ? 0 : std::min(out, ceil_div(size - off, stride));
  if (hi < lo) hi = lo;
}

}  // namespace
#endif

bool conv2d_cv_backward_weight_applicable(const ConvGeometry& p) {
#if defined(__AVX512F__)
  if (p.groups < 1 || p.out_per_group() < kCvBlock || p.out_per_group() % kCvBlock != 0 ||
      p.in_per_group() < 1)
    return false;
  if (p.batch < 1 || p.out_h < 1 || p.out_w < 1 || p.stride_h < 1 || p.stride_w < 1 || p.dil_h < 1 ||
      p.dil_w < 1)
    return false;
  // 1x1 on small images: each channel block re-reads the whole input with little reuse, and the packed GEMM
  // is faster there (measured 4.05 vs 3.9 ms for 1280->512 at 19x34; 14.5 vs 18 ms for 256->128 at 152x272).
  return p.kernel_h * p.kernel_w > 1 || p.out_h * p.out_w >= 4096;
#else
  (void)p;
  return false;
#endif
}

void conv2d_cv_backward_weight(const ConvGeometry& p, const float* input, const float* grad_out,
                               float* grad_weight) {
#if defined(__AVX512F__)
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const int64_t in_plane = p.in_h * p.in_w, out_plane = p.out_h * p.out_w;
  const int64_t octets = ceil_div(cig, kCols), tiles = octets * taps;
  const int64_t co_items = p.groups * (cog / kCvBlock);
  const int64_t rows_per_block = std::clamp<int64_t>(kBlockPixels / p.out_w, 1, p.out_h);
  const int64_t blocks = ceil_div(p.out_h, rows_per_block);
  // Valid output ranges per tap row i / column j.
  std::vector<int64_t> vy_lo(size_t(p.kernel_h)), vy_hi(vy_lo.size()), vx_lo(size_t(p.kernel_w)),
      vx_hi(vx_lo.size());
  for (int64_t i = 0; i < p.kernel_h; ++i)
    valid_range(p.out_h, p.in_h, p.stride_h, i * p.dil_h - p.pad_h, vy_lo[size_t(i)], vy_hi[size_t(i)]);
  for (int64_t j = 0; j < p.kernel_w; ++j)
    valid_range(p.out_w, p.in_w, p.stride_w, j * p.dil_w - p.pad_w, vx_lo[size_t(j)], vx_hi[size_t(j)]);

  const int64_t nt = omp_in_parallel() ? 1 : omp_get_max_threads();
  // Split the column tiles too when the channel blocks alone do not spread evenly over the threads.
  // Chunks of whole channel octets when there are enough (grad_weight rows are then written contiguously).
  const int64_t chunks = co_items % nt == 0 ? 1 : std::min(tiles, nt);
  auto tile_begin = [&](int64_t chunk) {
    return octets >= chunks ? octets * chunk / chunks * taps : tiles * chunk / chunks;
  };
  const int64_t items = co_items * chunks;
  const int64_t macs = p.batch * p.out_channels * p.out_h * p.out_w * cig * taps;
  const int64_t work = macs / std::max<int64_t>(items, 1);
  parallel_for(
      items, std::max<int64_t>(1, (int64_t(1) << 22) / std::max<int64_t>(work, 1)),
      [&](int64_t begin, int64_t end) {
        static thread_local Scratch gbuf, pbuf;
        float* gt = gbuf.get(size_t(rows_per_block * p.out_w * kCvBlock));
        float* part = pbuf.get(size_t(ceil_div(octets, chunks) * taps * kTile));
        for (int64_t item = begin; item < end; ++item) {
          const int64_t co = item / chunks, chunk = item % chunks;
          const int64_t g = co / (cog / kCvBlock), o0 = g * cog + (co % (cog / kCvBlock)) * kCvBlock;
          const int64_t t0 = tile_begin(chunk), t1 = tile_begin(chunk + 1);
          std::memset(part, 0, size_t((t1 - t0) * kTile) * sizeof(float));
          for (int64_t n = 0; n < p.batch; ++n) {
            const float* src = input + (n * p.in_channels + g * cig) * in_plane;
            const float* gy = grad_out + (n * p.out_channels + o0) * out_plane;
            for (int64_t b = 0; b < blocks; ++b) {
              const int64_t y0 = b * rows_per_block, y1 = std::min(p.out_h, y0 + rows_per_block);
              transpose_block(gy + y0 * p.out_w, out_plane, (y1 - y0) * p.out_w, gt);
              for (int64_t q = t0; q < t1; ++q) {
                const int64_t c0 = (q / taps) * kCols, t = q % taps, i = t / p.kernel_w, j = t % p.kernel_w;
                const int64_t ya = std::max(y0, vy_lo[i]), yb = std::min(y1, vy_hi[i]);
                const int64_t xa = vx_lo[j], xb = vx_hi[j];
                if (ya >= yb || xa >= xb) continue;
                const int64_t nc = std::min(kCols, cig - c0);
                const int64_t iy = ya * p.stride_h + i * p.dil_h - p.pad_h,
                              ix = xa * p.stride_w + j * p.dil_w - p.pad_w;
                // Unclipped rows that continue one another in the input too run as one long row.
                const bool merge = xa == 0 && xb == p.out_w && p.stride_h * p.in_w == p.out_w * p.stride_w;
                const int64_t rows = merge ? 1 : yb - ya, len = merge ? (yb - ya) * p.out_w : xb - xa;
                kTileFns[nc - 1](gt + ((ya - y0) * p.out_w + xa) * kCvBlock, p.out_w * kCvBlock,
                                 src + c0 * in_plane + iy * p.in_w + ix, in_plane, p.stride_h * p.in_w,
                                 p.stride_w, rows, len, part + (q - t0) * kTile);
              }
            }
          }
          for (int64_t q = t0; q < t1;) {
            const int64_t c0 = (q / taps) * kCols, nc = std::min(kCols, cig - c0);
            const int64_t qe = std::min(t1, (q / taps + 1) * taps);
            store_tiles(part + (q - t0) * kTile, q % taps, qe - q, nc, taps,
                        grad_weight + o0 * cig * taps + c0 * taps, cig * taps);
            q = qe;
          }
        }
      });
#else
  (void)p;
  (void)input;
  (void)grad_out;
  (void)grad_weight;
#endif
}

}  // namespace depthmot::core::kernels
