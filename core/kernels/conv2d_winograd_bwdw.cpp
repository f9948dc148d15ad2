// Winograd F(4x4, 3x3) weight gradient: see conv2d_winograd.h. With V = B^T d B (the forward's input
// transform) and dM = A dY A^T per 4x4 tile of grad_out (zero outside the output),
//   dU[xi][o][c] = sum over tiles of dM[xi][o][t] V[xi][c][t],   grad_weight[o][c] = G^T dU[.][o][c] G,
// where A, B and G are those of conv2d_winograd.cpp.
//
// Tiles are taken in "superblocks" of whole groups (16 tile slots), sized so that their transforms stay
// cached. Per superblock, in one parallel region:
//   1. transforms: V^T[xi][t][c] (the forward's V, transposed 16 x 16 so that channels are contiguous) and
//      dM[xi][o][t], keeping only the slots that hold a tile (quads pad each tile row to 16 columns);
//   2. 36 GEMMs dU[xi] += dM[xi] V^T[xi], each (position, row block, column chunk) of dU owned by one work
//      item, whose tiles are summed in a register tile before being added to dU (two-level sums: the error
//      grows with the superblock and the superblock count, not with all the tiles).
// The split of tiles into superblocks and of dU into items depends on the geometry only, so every output
// element is computed by one fixed sequence of operations whatever the thread count.

#include <omp.h>

#include <algorithm>
#include <vector>

#include "core/kernels/conv2d_winograd.h"
#include "core/kernels/conv2d_winograd_internal.h"
#include "core/kernels/pooled.h"
#include "core/kernels/sgemm.h"
#include "core/kernels/simd.h"

// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics (GCC bug 105593).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"

namespace depthmot::core::kernels {

#if defined(__AVX512F__)
namespace {

using namespace winograd;

// Bytes of V^T + dM per superblock: about dU's own size (each superblock reads and writes dU once) within
// [3 MB, 12 MB] (measured: small channel counts lose ~5% at 8 MB, 256-512 channels gain 10-40%).
constexpr int64_t kMinSuperblockBytes = int64_t(3) << 20, kMaxSuperblockBytes = int64_t(12) << 20;

// m = A y (4 values along a tile's row or column to their 6 transformed ones), A = (A^T)^T.
inline void a4(const __m512 y[4], __m512 m[6]) {
  const __m512 p = _mm512_add_ps(y[0], y[2]), q = _mm512_add_ps(y[1], y[3]);
  const __m512 r = _mm512_fmadd_ps(_mm512_set1_ps(4.0f), y[2], y[0]);
  const __m512 s = _mm512_fmadd_ps(_mm512_set1_ps(8.0f), y[3], _mm512_add_ps(y[1], y[1]));
  m[0] = y[0];
  m[1] = _mm512_add_ps(p, q);
  m[2] = _mm512_sub_ps(p, q);
  m[3] = _mm512_add_ps(r, s);
  m[4] = _mm512_sub_ps(r, s);
  m[5] = y[3];
}

// y = G^T x (6 transformed values back to 3 taps).
inline void gt6(const __m512 x[6], __m512 y[3]) {
  const __m512 s12 = _mm512_add_ps(x[1], x[2]), d12 = _mm512_sub_ps(x[2], x[1]);
  const __m512 s34 = _mm512_add_ps(x[3], x[4]), d34 = _mm512_sub_ps(x[3], x[4]);
  const __m512 sixth = _mm512_set1_ps(1.0f / 6);
  y[0] = _mm512_fmadd_ps(x[0], _mm512_set1_ps(0.25f),
                         _mm512_fmsub_ps(s34, _mm512_set1_ps(1.0f / 24), _mm512_mul_ps(s12, sixth)));
  y[1] = _mm512_fmadd_ps(d12, sixth, _mm512_mul_ps(d34, _mm512_set1_ps(1.0f / 12)));
  y[2] = _mm512_fmadd_ps(_mm512_sub_ps(s34, s12), sixth, x[5]);
}

// r[l] lane c = r[c] lane l (in place).
inline void transpose16(__m512 r[16]) {
  __m512 t[16], u[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {
    u[4 * i] = pd_lo(t[4 * i], t[4 * i + 2]);
    u[4 * i + 1] = pd_hi(t[4 * i], t[4 * i + 2]);
    u[4 * i + 2] = pd_lo(t[4 * i + 1], t[4 * i + 3]);
    u[4 * i + 3] = pd_hi(t[4 * i + 1], t[4 * i + 3]);
  }
  // u[4 i + c] holds rows 4 i.. 4 i + 3 at columns 4 j + c in its 128-bit lane j: transpose the lanes.
  for (int c = 0; c < 4; ++c) {
    const __m512 a = _mm512_shuffle_f32x4(u[c], u[4 + c], 0x44),
                 b = _mm512_shuffle_f32x4(u[c], u[4 + c], 0xEE);
    const __m512 e = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0x44);
    const __m512 f = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0xEE);
    r[c] = _mm512_shuffle_f32x4(a, e, 0x88);
    r[4 + c] = _mm512_shuffle_f32x4(a, e, 0xDD);
    r[8 + c] = _mm512_shuffle_f32x4(b, f, 0x88);
    r[12 + c] = _mm512_shuffle_f32x4(b, f, 0xDD);
  }
}

// The problem, its tiling and the scratch layouts of one superblock.
struct Plan {
  WinoConv w;  // the forward correlation (src = input, out_* = grad_out's sizes)
  const float* grad_out = nullptr;
  int64_t groups = 0;                          // groups of 4 quads
  std::vector<__mmask16> valid;                // per group: the lanes that hold a tile
  std::vector<int64_t> first;                  // per group (and one past the end): index of its first tile
  int64_t rows = 6, row_pad = 0;               // GEMM row block (output channels), C_out rounded up to it
  int64_t ldc = 16;                            // C_in rounded up to 16: row stride of V^T and dU
  int64_t gps = 1, superblocks = 1, kmax = 0;  // groups per superblock, their count, most tiles in one
  int64_t vt_xi = 0, dm_xi = 0, du_xi = 0;     // strides between positions xi
};

Plan make_plan(const ConvGeometry& p, const float* input, const float* grad_out) {
  Plan pl;
  WinoConv& w = pl.w;
  w = forward_correlation(p, input);
  set_tiling(w);
  pl.grad_out = grad_out;
  pl.groups = (w.quads + 3) / 4;
  const int64_t tiles_w = (w.out_w + 3) / 4;
  pl.valid.resize(size_t(pl.groups));
  pl.first.resize(size_t(pl.groups + 1));
  for (int64_t g = 0; g < pl.groups; ++g) {
    unsigned mask = 0;
    for (int64_t i = 0; i < 4 && 4 * g + i < w.quads; ++i) {
      const int64_t tiles = std::min<int64_t>(4, tiles_w - 4 * quad_at(w, 4 * g + i).qx);
      for (int64_t j = 0; j < tiles; ++j) mask |= 1u << (4 * j + i);
    }
    pl.valid[size_t(g)] = __mmask16(mask);
    pl.first[size_t(g + 1)] = pl.first[size_t(g)] + __builtin_popcount(mask);
  }
  pl.ldc = (p.in_channels + 15) / 16 * 16;
  // Register tiles of 16-24 accumulators: 6 rows x 4 vectors, 8 x 2, or 16 x 1 for narrow inputs.
  pl.rows = pl.ldc >= 48 ? 6 : pl.ldc == 32 ? 8 : 16;
  pl.row_pad = (p.out_channels + pl.rows - 1) / pl.rows * pl.rows;
  const int64_t tile_bytes = 36 * 4 * (pl.ldc + pl.row_pad);
  const int64_t du_bytes = 36 * 4 * pl.row_pad * pl.ldc;
  const int64_t budget = std::clamp(du_bytes, kMinSuperblockBytes, kMaxSuperblockBytes);
  pl.gps = std::clamp<int64_t>(budget / (kLanes * tile_bytes), 1, pl.groups);
  pl.superblocks = (pl.groups + pl.gps - 1) / pl.gps;
  pl.gps = (pl.groups + pl.superblocks - 1) / pl.superblocks;  // even superblocks
  pl.superblocks = (pl.groups + pl.gps - 1) / pl.gps;
  for (int64_t g0 = 0; g0 < pl.groups; g0 += pl.gps)
    pl.kmax = std::max(pl.kmax, pl.first[size_t(std::min(pl.groups, g0 + pl.gps))] - pl.first[size_t(g0)]);
  pl.vt_xi = pl.kmax * pl.ldc + kPad;
  pl.dm_xi = pl.row_pad * pl.kmax + kPad;
  pl.du_xi = pl.row_pad * pl.ldc + kPad;
  return pl;
}

// V^T[xi * vt_xi + t * ldc + c] for channels [c0, c0 + 16) of group g, t counted from the superblock's
// first tile; channels past C_in are zeros. buf: 36 x 16 x 16 floats of scratch.
void input_item(const Plan& pl, int64_t g, int64_t t0, int64_t c0, float* buf, float* vt) {
  const int64_t c1 = std::min(pl.w.channels, c0 + 16);
  input_transform_group(pl.w, 4 * g, c0, c1, buf, kLanes, 16 * kLanes);
  if (c1 - c0 < 16)
    for (int64_t xi = 0; xi < 36; ++xi)
      std::fill(buf + (xi * 16 + c1 - c0) * kLanes, buf + (xi + 1) * 256, 0.0f);
  const unsigned valid = pl.valid[size_t(g)];
  float* dst = vt + (pl.first[size_t(g)] - t0) * pl.ldc + c0;
  for (int64_t xi = 0; xi < 36; ++xi) {
    __m512 r[16];
    for (int c = 0; c < 16; ++c) r[c] = _mm512_load_ps(buf + (xi * 16 + c) * kLanes);
    transpose16(r);
    float* d = dst + xi * pl.vt_xi;
    if (valid == 0xFFFF) {
      for (int l = 0; l < 16; ++l) _mm512_store_ps(d + l * pl.ldc, r[l]);
    } else {
      for (int l = 0; l < 16; ++l)
        if (valid >> l & 1) {
          _mm512_store_ps(d, r[l]);
          d += pl.ldc;
        }
    }
  }
}

// dM[xi * dm_xi + o * kmax + t] for output channels [o0, o1) of group g, t counted from the superblock's
// first tile (the group's tiles only, in lane order, as input_item).
void grad_item(const Plan& pl, int64_t g, int64_t t0, int64_t o0, int64_t o1, float* dm) {
  const WinoConv& w = pl.w;
  const int64_t plane = w.out_h * w.out_w;
  int64_t off[4], rows[4];
  __mmask16 cols[4];
  for (int i = 0; i < 4; ++i) {
    off[i] = rows[i] = 0;
    cols[i] = 0;
    if (4 * g + i >= w.quads) continue;
    const Quad qd = quad_at(w, 4 * g + i);
    off[i] = qd.n * w.m * plane + 4 * qd.ty * w.out_w + 16 * qd.qx;
    rows[i] = std::min<int64_t>(4, w.out_h - 4 * qd.ty);
    cols[i] = simd::lanes(w.out_w - 16 * qd.qx);
  }
  const __mmask16 valid = pl.valid[size_t(g)];
  const __mmask16 store = simd::lanes(__builtin_popcount(valid));
  float* const base = dm + pl.first[size_t(g)] - t0;
  for (int64_t o = o0; o < o1; ++o) {
    const float* s = pl.grad_out + o * plane;
    if (o + kPrefetch < o1)  // the loads jump a plane per channel, which the hardware does not follow
      for (int i = 0; i < 4; ++i)
        for (int64_t a = 0; a < rows[i]; ++a)
          _mm_prefetch(reinterpret_cast<const char*>(s + kPrefetch * plane + off[i] + a * w.out_w),
                       _MM_HINT_T0);
    __m512 h[4][6];  // h[a][l]: row a of the tiles after the horizontal transform
    for (int a = 0; a < 4; ++a) {
      __m512 z[4], d[4];
      for (int i = 0; i < 4; ++i)
        z[i] = a < rows[i] ? _mm512_maskz_loadu_ps(cols[i], s + off[i] + a * w.out_w) : _mm512_setzero_ps();
      transpose4(z, d);
      a4(d, h[a]);
    }
    float* const out = base + o * pl.kmax;
    for (int l = 0; l < 6; ++l) {
      const __m512 col[4] = {h[0][l], h[1][l], h[2][l], h[3][l]};
      __m512 m[6];
      a4(col, m);
      for (int k = 0; k < 6; ++k)
        if (valid == 0xFFFF)  // the common case, where compressing costs a third of the transform
          _mm512_storeu_ps(out + (6 * k + l) * pl.dm_xi, m[k]);
        else
          _mm512_mask_storeu_ps(out + (6 * k + l) * pl.dm_xi, store, _mm512_maskz_compress_ps(valid, m[k]));
    }
  }
}

void gemm_tile_n(int64_t rows, int64_t nv, int64_t k, const float* a, int64_t lda, const float* b,
                 int64_t ldb, float* c, int64_t ldc, bool accumulate) {
  if (rows == 16) return gemm_tile<16, 1>(k, a, lda, b, ldb, c, ldc, accumulate);
  if (rows == 8) return gemm_tile<8, 2>(k, a, lda, b, ldb, c, ldc, accumulate);
  switch (nv) {
    case 1:
      return gemm_tile<6, 1>(k, a, lda, b, ldb, c, ldc, accumulate);
    case 2:
      return gemm_tile<6, 2>(k, a, lda, b, ldb, c, ldc, accumulate);
    case 3:
      return gemm_tile<6, 3>(k, a, lda, b, ldb, c, ldc, accumulate);
    default:
      return gemm_tile<6, 4>(k, a, lda, b, ldb, c, ldc, accumulate);
  }
}

// grad_weight[o][c][3 i + j] = (G^T dU[.][o][c] G)[i][j] for channels [c0, c0 + 16) of o, where dU is the
// sum of `parts` partial sums `part` floats apart (added in order).
void weight_item(const Plan& pl, const float* du, int64_t parts, int64_t part, int64_t o, int64_t c0,
                 float* grad_weight) {
  __m512 t[3][6];  // t[i][l] = (G^T dU)[i][l]
  for (int l = 0; l < 6; ++l) {
    __m512 x[6], y[3];
    for (int k = 0; k < 6; ++k) {
      const float* src = du + (6 * k + l) * pl.du_xi + o * pl.ldc + c0;
      x[k] = _mm512_load_ps(src);
      for (int64_t q = 1; q < parts; ++q) x[k] = _mm512_add_ps(x[k], _mm512_load_ps(src + q * part));
    }
    gt6(x, y);
    for (int i = 0; i < 3; ++i) t[i][l] = y[i];
  }
  alignas(64) float res[9][16];
  for (int i = 0; i < 3; ++i) {
    __m512 y[3];
    gt6(t[i], y);
    for (int j = 0; j < 3; ++j) _mm512_store_ps(res[3 * i + j], y[j]);
  }
  const int64_t cin = pl.w.channels, n = std::min<int64_t>(16, cin - c0);
  float* dst = grad_weight + (o * cin + c0) * 9;
  for (int64_t c = 0; c < n; ++c)
    for (int q = 0; q < 9; ++q) dst[c * 9 + q] = res[q][c];
}

// Items [n t / nt, n (t + 1) / nt) of thread t.
inline void split(int64_t n, int t, int nt, int64_t& begin, int64_t& end) {
  begin = n * t / nt;
  end = n * (t + 1) / nt;
}

// Superblock sb: transforms (items [begin, end) of its groups x channel chunks), then GEMMs (items
// [begin, end) of 36 positions x row blocks x column chunks) into du, added to it when accumulate.
struct Superblock {
  const Plan& pl;
  int64_t sb, g0, ng, t0, k;
  int64_t in_chunks, out_chunks, row_blocks, col_chunks, col_width;

  Superblock(const Plan& plan, int64_t index) : pl(plan), sb(index) {
    g0 = sb * pl.gps;
    ng = std::min(pl.gps, pl.groups - g0);
    t0 = pl.first[size_t(g0)];
    k = pl.first[size_t(g0 + ng)] - t0;
    const int64_t nv = pl.ldc / 16;
    in_chunks = nv;
    out_chunks = (pl.w.m + 15) / 16;
    row_blocks = pl.row_pad / pl.rows;
    col_width = pl.rows == 6 ? 4 : nv;  // vectors per column chunk (the last may be narrower)
    col_chunks = (nv + col_width - 1) / col_width;
  }
  int64_t transform_items() const { return ng * (in_chunks + out_chunks); }
  int64_t gemm_items() const { return 36 * row_blocks * col_chunks; }

  void transform(int64_t begin, int64_t end, float* buf, float* vt, float* dm) const {
    for (int64_t item = begin; item < end; ++item) {
      if (item < ng * in_chunks) {
        input_item(pl, g0 + item / in_chunks, t0, item % in_chunks * 16, buf, vt);
      } else {
        const int64_t r = item - ng * in_chunks, o0 = r % out_chunks * 16;
        grad_item(pl, g0 + r / out_chunks, t0, o0, std::min(pl.w.m, o0 + 16), dm);
      }
    }
  }
  void gemm(int64_t begin, int64_t end, const float* vt, const float* dm, float* du, bool accumulate) const {
    for (int64_t item = begin; item < end; ++item) {
      const int64_t xi = item / (row_blocks * col_chunks), rb = item / col_chunks % row_blocks;
      const int64_t j0 = item % col_chunks * col_width, nj = std::min(col_width, pl.ldc / 16 - j0);
      gemm_tile_n(pl.rows, nj, k, dm + xi * pl.dm_xi + rb * pl.rows * pl.kmax, pl.kmax,
                  vt + xi * pl.vt_xi + 16 * j0, pl.ldc, du + xi * pl.du_xi + rb * pl.rows * pl.ldc + 16 * j0,
                  pl.ldc, accumulate);
    }
  }
};

// The GEMMs read row blocks past C_out, which no transform writes.
void zero_padding_rows(const Plan& pl, int64_t xi_begin, int64_t xi_end, float* dm) {
  for (int64_t xi = xi_begin; xi < xi_end; ++xi)
    std::fill(dm + xi * pl.dm_xi + pl.w.m * pl.kmax, dm + xi * pl.dm_xi + pl.row_pad * pl.kmax, 0.0f);
}

// Several superblocks: they form `parts` fixed runs (at most 4), each reduced by one thread into its own
// partial dU, then summed in order. One barrier: threads that share the cores with other processes lose
// a time slice (~4 ms) at every barrier where one of them is descheduled, which per-superblock barriers
// turned into 10-20x slowdowns at 2 threads. A single superblock is split between the threads instead.
void run_backward_weight(const Plan& pl, float* grad_weight) {
  const int64_t cout = pl.w.m, nv = pl.ldc / 16, sbs = pl.superblocks;
  const int64_t parts = std::min<int64_t>(sbs, 4), part = 36 * pl.du_xi;
  const int nt = omp_in_parallel() ? 1 : omp_get_max_threads();
  // dU and the transforms from the caching allocator (pooled.h): one set of transforms shared by the
  // threads with one superblock, else one per thread.
  const Pooled<float> du_buf(size_t(parts * part));
  float* const du = du_buf.data();
  auto aligned = [](int64_t n) { return size_t(n + 15) / 16 * 16; };  // aligned stores: 64-byte starts
  const size_t vt_n = aligned(36 * pl.vt_xi), set_n = vt_n + aligned(36 * pl.dm_xi);
  const Pooled<float> sets(set_n * size_t(sbs == 1 ? 1 : nt));
  float* const shared_vt = sbs == 1 ? sets.data() : nullptr;
  float* const shared_dm = sbs == 1 ? sets.data() + vt_n : nullptr;
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num(), nth = omp_get_num_threads();
    static thread_local Scratch item_buf;
    float* const buf = item_buf.get(36 * 16 * kLanes);
    int64_t begin, end;
    if (sbs == 1) {
      const Superblock s(pl, 0);
      split(36, t, nth, begin, end);
      zero_padding_rows(pl, begin, end, shared_dm);
      split(s.transform_items(), t, nth, begin, end);
      s.transform(begin, end, buf, shared_vt, shared_dm);
#pragma omp barrier
      split(s.gemm_items(), t, nth, begin, end);
      s.gemm(begin, end, shared_vt, shared_dm, du, false);
    } else {
      split(parts, t, nth, begin, end);
      if (begin < end) {
        float* const vt = sets.data() + size_t(t) * set_n;
        float* const dm = vt + vt_n;
        zero_padding_rows(pl, 0, 36, dm);
        for (int64_t q = begin; q < end; ++q)
          for (int64_t sb = sbs * q / parts; sb < sbs * (q + 1) / parts; ++sb) {
            const Superblock s(pl, sb);
            s.transform(0, s.transform_items(), buf, vt, dm);
            s.gemm(0, s.gemm_items(), vt, dm, du + q * part, sb > sbs * q / parts);
          }
      }
    }
#pragma omp barrier
    split(cout * nv, t, nth, begin, end);
    for (int64_t item = begin; item < end; ++item)
      weight_item(pl, du, parts, part, item / nv, item % nv * 16, grad_weight);
  }
}

}  // namespace

// Measured against conv2d_backward_weight (1 thread, Zen 5): below 16 tiles the transform of dU
// (36 C_out C_in floats through memory) is not amortised (512 channels at 8 x 16: 1.09x, 5 x 9: 0.55x);
// below 8 pixels per tile (narrow images) little is saved; below 12 input or 8 output channels the
// transforms cost more than the products saved (8 -> 16: 1.04x, 16 -> 4: 0.5x, 16 -> 8: 1.16x).
bool conv2d_winograd_backward_weight_applicable(const ConvGeometry& p) {
  if (!winograd::geometry_ok(p) || p.in_channels < 12 || p.out_channels < 8) return false;
  const int64_t tiles = p.batch * ((p.out_h + 3) / 4) * ((p.out_w + 3) / 4);
  return tiles >= 16 && p.batch * p.out_h * p.out_w >= 8 * tiles;
}

void conv2d_winograd_backward_weight(const ConvGeometry& p, const float* input, const float* grad_out,
                                     float* grad_weight) {
  run_backward_weight(make_plan(p, input, grad_out), grad_weight);
}

#else  // no AVX-512: never applicable

bool conv2d_winograd_backward_weight_applicable(const ConvGeometry&) {
  return false;
}
void conv2d_winograd_backward_weight(const ConvGeometry&, const float*, const float*, float*) {}

#endif

}  // namespace depthmot::core::kernels
