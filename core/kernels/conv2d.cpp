#include "core/kernels/conv2d.h"

#include <omp.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <string_view>
#include <vector>

// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics (GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#if defined(__AVX512F__)
#include <immintrin.h>
#endif
#pragma GCC diagnostic pop

#include "core/kernels/conv2d_cv.h"
#include "core/kernels/conv2d_winograd.h"
#include "core/kernels/loops.h"
#include "core/kernels/pack.h"
#include "core/kernels/sgemm.h"

namespace depthmot::core::kernels {
namespace {

constexpr int64_t MR = kSgemmMR, NR = kSgemmNR;
constexpr int64_t kMaxKc = 256;        // K block of the forward / backward-input GEMMs
constexpr int64_t kDotPixels = 1024;   // pixel block of backward-weight
constexpr int64_t kDotChunk = 131072;  // floats of im2col kept per thread (L2) in backward-weight
constexpr int64_t kGemmPixels = 512;   // pixel block (K block) of the GEMM form of backward-weight

int64_t ceil_div(int64_t a, int64_t b) {
  return (a + b - 1) / b;
}

// ---------------------------------------------------------------------------------------------------------
// Implicit im2col. Row k = c * taps + t, column p = y * grid_w + x of an output grid:
// B[k][p] = src[c][y * sy + oy[t]][x * sx + ox[t]], zero outside the h x w source plane.
struct Im2col {
  const float* src = nullptr;
  int64_t h = 0, w = 0, plane = 0;  // plane: channel stride of src
  int64_t sy = 1, sx = 1;
  std::vector<int64_t> oy, ox;  // per tap
  int64_t grid_w = 1;
  int64_t taps() const { return int64_t(oy.size()); }
};

// The im2col of the forward pass over the output grid (src is set per image and group).
Im2col forward_im2col(const ConvGeometry& p) {
  Im2col g;
  g.h = p.in_h;
  g.w = p.in_w;
  g.plane = p.in_h * p.in_w;
  g.sy = p.stride_h;
  g.sx = p.stride_w;
  for (int64_t i = 0; i < p.kernel_h; ++i)
    for (int64_t j = 0; j < p.kernel_w; ++j) {
      g.oy.push_back(i * p.dil_h - p.pad_h);
      g.ox.push_back(j * p.dil_w - p.pad_w);
    }
  g.grid_w = p.out_w;
  return g;
}

#if defined(__AVX512F__)
inline __mmask16 lane_range(int64_t lo, int64_t hi) {  // lanes [lo, hi) of 16, 0 <= lo <= hi <= 16
  return __mmask16(((1u << hi) - 1) & ~((1u << lo) - 1));
}
#endif

// dst[j] = src[sx * j] for j in [lo, hi), 0 for the other j < len (src may be null when lo == hi).
inline void copy_row(const float* src, int64_t lo, int64_t hi, int64_t len, int64_t sx, float* dst) {
#if defined(__AVX512F__)
  if (sx <= 2) {
    const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    for (int64_t j = 0; j < len; j += 16) {
      const int64_t a = std::clamp<int64_t>(lo - j, 0, 16), b = std::clamp<int64_t>(hi - j, 0, 16);
      // The next tile of a row reads on from here: too many rows at once for the hardware prefetchers.
      if (src) {
        _mm_prefetch(reinterpret_cast<const char*>(src + sx * (j + len)), _MM_HINT_T0);
        if (sx == 2) _mm_prefetch(reinterpret_cast<const char*>(src + sx * (j + len) + 16), _MM_HINT_T0);
      }
      __m512 v = _mm512_setzero_ps();
      // Masked-off lanes are not accessed, so a vector may start before the row or end after it.
      if (sx == 1) {
        if (b - a == 16) {
          v = _mm512_loadu_ps(src + j);
        } else if (a < b) {
          v = _mm512_maskz_loadu_ps(lane_range(a, b), src + j);
        }
      } else if (b - a == 16) {
        v = _mm512_permutex2var_ps(_mm512_loadu_ps(src + 2 * j), even, _mm512_loadu_ps(src + 2 * j + 16));
      } else if (a < b) {
        const uint64_t m32 = ((uint64_t(1) << (2 * b - 1)) - 1) & ~((uint64_t(1) << (2 * a)) - 1);
        const float* s = src + 2 * j;
        const __m512 v0 = _mm512_maskz_loadu_ps(__mmask16(m32 & 0xFFFF), s);
        const __m512 v1 = _mm512_maskz_loadu_ps(__mmask16(m32 >> 16), s + 16);
        v = _mm512_permutex2var_ps(v0, even, v1);
      }
      if (len - j >= 16) {
        _mm512_storeu_ps(dst + j, v);
      } else {
        _mm512_mask_storeu_ps(dst + j, lane_range(0, len - j), v);
      }
    }
    return;
  }
#endif
  std::fill(dst, dst + lo, 0.0f);
  if (sx == 1) {
    if (hi > lo) std::memcpy(dst + lo, src + lo, size_t(hi - lo) * sizeof(float));
  } else {
    for (int64_t j = lo; j < hi; ++j) dst[j] = src[sx * j];
  }
  std::fill(dst + hi, dst + len, 0.0f);
}

// Pixels (y, x .. x + len) of the grid, going to columns off .. off + len, read for one tap: source offset
// of x (row y * sy + oy, column x * sx + ox; `valid` false when that row is outside the plane) and the
// range [lo, hi) of the len pixels whose column is inside it.
struct TapSegment {
  int64_t src_off, lo, hi, len, off;
  bool valid;
};

// dst[(k - k0) * ld + j] = B[k][p0 + j] for k in [k0, k1), j < len.
void pack_im2col(const Im2col& g, int64_t k0, int64_t k1, int64_t p0, int64_t len, float* dst, int64_t ld) {
  static thread_local std::vector<TapSegment> table;
  table.clear();
  const int64_t taps = g.taps();
  int64_t nseg = 0;
  for (int64_t t = 0; t < taps; ++t) {
    nseg = 0;
    for (int64_t off = 0, y = p0 / g.grid_w, x = p0 % g.grid_w; off < len; ++y, x = 0, ++nseg) {
      const int64_t n = std::min(len - off, g.grid_w - x);
      const int64_t iy = y * g.sy + g.oy[size_t(t)], ix0 = x * g.sx + g.ox[size_t(t)];
      TapSegment s{iy * g.w + ix0, 0, 0, n, off, iy >= 0 && iy < g.h};
      if (s.valid) {
        s.lo = std::min(n, ix0 >= 0 ? 0 : ceil_div(-ix0, g.sx));
        s.hi = std::clamp(ix0 >= g.w ? 0 : ceil_div(g.w - ix0, g.sx), s.lo, n);
        s.valid = s.hi > s.lo;
      }
      table.push_back(s);
      off += n;
    }
  }
  int64_t c = k0 / taps, t = k0 % taps;
#if defined(__AVX512F__)
  // Fast path: one full-width segment inside the plane for every tap (the bulk of the tiles).
  bool simple = nseg == 1 && len == NR && g.sx <= 2;
  for (const TapSegment& e : table) simple = simple && e.valid && e.lo == 0 && e.hi == len;
  if (simple) {
    const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    for (int64_t k = k0; k < k1; ++k) {
      const float* src = g.src + c * g.plane + table[size_t(t)].src_off;
      float* out = dst + (k - k0) * ld;
      if (g.sx == 1) {
        _mm_prefetch(reinterpret_cast<const char*>(src + 2 * NR), _MM_HINT_T0);
        _mm_prefetch(reinterpret_cast<const char*>(src + 2 * NR + 32), _MM_HINT_T0);
        _mm512_storeu_ps(out, _mm512_loadu_ps(src));
        _mm512_storeu_ps(out + 16, _mm512_loadu_ps(src + 16));
        _mm512_storeu_ps(out + 32, _mm512_loadu_ps(src + 32));
      } else {
        for (int q = 0; q < 6; ++q)
          _mm_prefetch(reinterpret_cast<const char*>(src + 2 * NR + 16 * q), _MM_HINT_T0);
        for (int q = 0; q < 3; ++q)
          _mm512_storeu_ps(out + 16 * q, _mm512_permutex2var_ps(_mm512_loadu_ps(src + 32 * q), even,
                                                                _mm512_loadu_ps(src + 32 * q + 16)));
      }
      if (++t == taps) {
        t = 0;
        ++c;
      }
    }
    return;
  }
#endif
  for (int64_t k = k0; k < k1; ++k) {
    const float* base = g.src + c * g.plane;
    float* out = dst + (k - k0) * ld;
    for (const TapSegment *s = table.data() + t * nseg, *e = s + nseg; s < e; ++s) {
      if (s->valid) {
        copy_row(base + s->src_off, s->lo, s->hi, s->len, g.sx, out + s->off);
      } else {
        copy_row(nullptr, 0, 0, s->len, g.sx, out + s->off);
      }
    }
    if (++t == taps) {
      t = 0;
      ++c;
    }
  }
}

// ---------------------------------------------------------------------------------------------------------
// One implicit GEMM: C[i][(y, x)] = sum_k A[i][k] B[k][(y, x)] (+ bias[i]) with C element (i, y, x) at
// out + i * out_cs + y * out_ys + x * out_xs. Columns are tiled NR at a time, either along the flattened
// grid (C dense in (y, x); every tile packed) or row by row. Row-by-row tiles may be "direct": with sx == 1
// a tile whose taps all stay inside the source row reads its B rows in place (sgemm_ukernel_rows), which
// saves the packing; the other tiles are packed. plan() picks the cheaper layout. Tiles of a strided C go
// through a buffer.
struct ConvGemm {
  Im2col b;
  int64_t m = 0, k = 0;
  const float* a = nullptr;  // packed with blocks of kc
  int64_t kc = 1;
  const float* bias = nullptr;
  float* out = nullptr;
  int64_t out_cs = 0, out_ys = 0, out_xs = 1;
  int64_t grid_h = 0, grid_w = 0;
  // Adjacent GEMMs with the same set (>= 0) write interleaved pixels of one output (the phases of a
  // backward-input): their tiles run interleaved, row by row, so they share the cache lines they write.
  int64_t set = -1;
  // Set by plan(): flat tiles, or per-row tiles described by `row_tiles`.
  struct RowTile {
    int64_t x0, len;
    bool direct;
  };
  bool by_rows = false;
  std::vector<RowTile> row_tiles;

  int64_t tiles_per_row() const { return int64_t(row_tiles.size()); }
  int64_t tiles() const { return by_rows ? grid_h * tiles_per_row() : ceil_div(grid_h * grid_w, NR); }

  void plan() {
    const bool dense = out_xs == 1 && out_ys == grid_w;
    // Packing a B row costs about as much as 20 / m of the multiply-adds it feeds (measured).
    const double pack = 20.0 / double(m);
    auto packed_from = [&](int64_t from, std::vector<RowTile>& out) {
      for (int64_t x = from; x < grid_w; x += NR) out.push_back({x, std::min(NR, grid_w - x), false});
    };
    // Cost of a row of tiles in vector-FMA units: narrow tiles only compute their vectors, but a 16-wide
    // one is bound by its A broadcasts (measured: 1.35 times the cost per vector).
    auto cost = [&](const std::vector<RowTile>& v) {
      double c = 0.0;
      for (const RowTile& t : v) {
        const int64_t nv = ceil_div(t.len, 16);
        c += double(nv) * (nv == 1 ? 1.35 : 1.0) * (t.direct ? 1.0 : 1.0 + pack);
      }
      return c;
    };
    row_tiles.clear();
    packed_from(0, row_tiles);
    by_rows = !dense;
    const double best = dense ? double(grid_w) / 16.0 * (1.0 + pack) : cost(row_tiles);
    if (b.sx != 1 || grid_w < NR || k == 0) return;
    // Direct tiles read every tap inside the source row: columns [x_lo, x_end). They start at a multiple
    // of 16 and are 48 wide but for one 16 or 32 wide; the columns before and after them are packed.
    const auto [mn, mx] = std::minmax_element(b.ox.begin(), b.ox.end());
    const int64_t x_lo = std::max<int64_t>(0, -*mn), x_end = std::min(grid_w, b.w - *mx);
    const int64_t head = ceil_div(x_lo, 16) * 16;
    if (x_end - head < 16) return;
    std::vector<RowTile> tiles;
    for (int64_t x = 0; x < head; x += NR) tiles.push_back({x, std::min(NR, head - x), false});
    int64_t x = head;
    for (; x_end - x >= NR; x += NR) tiles.push_back({x, NR, true});
    if (x_end - x >= 16) {
      const int64_t w = (x_end - x) / 16 * 16;
      tiles.push_back({x, w, true});
      x += w;
    }
    packed_from(x, tiles);
    if (cost(tiles) < best) {
      by_rows = true;
      row_tiles = std::move(tiles);
    }
  }
};

// Writes the len columns of an m-row tile (row stride NR) to out with column stride xs.
void scatter_tile(const float* tile, int64_t m, int64_t len, float* out, int64_t out_cs, int64_t xs) {
  for (int64_t i = 0; i < m; ++i) {
    const float* src = tile + i * NR;
    float* dst = out + i * out_cs;
#if defined(__AVX512F__)
    if (xs == 2) {
      // Value l goes to lane 2 l of two vectors; the masked stores leave the other phase's pixels alone.
      const __m512i lo = _mm512_setr_epi32(0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7);
      const __m512i hi = _mm512_setr_epi32(8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13, 14, 14, 15, 15);
      for (int64_t j = 0; j < len; j += 16) {
        const int64_t n = std::min<int64_t>(16, len - j);
        const __m512 v = _mm512_loadu_ps(src + j);
        const uint32_t m32 = uint32_t(((uint64_t(1) << (2 * n - 1)) - 1) & 0x55555555u);
        _mm512_mask_storeu_ps(dst + 2 * j, __mmask16(m32 & 0xFFFF), _mm512_permutexvar_ps(lo, v));
        if (m32 >> 16)
          _mm512_mask_storeu_ps(dst + 2 * j + 16, __mmask16(m32 >> 16), _mm512_permutexvar_ps(hi, v));
      }
      continue;
    }
#endif
    for (int64_t j = 0; j < len; ++j) dst[j * xs] = src[j];
  }
}

// Per-thread buffers of run_gemms.
struct TileScratch {
  float* bpanel;                      // kc x NR packed B
  float* ctmp;                        // m x NR tile of a strided C
  std::vector<const float*>* rows;    // B row pointers of a direct row
  const float* zeros;                 // a zero source row
  const ConvGemm* rows_of = nullptr;  // (gemm, y) the row pointers are for
  int64_t rows_y = -1;
};

// B row pointers of grid row y for direct tiles: row k = (c, t) starts at source column ox[t] (or in the
// zero row when its source row is outside the plane), so that tile x0 reads rows[k] + x0.
void direct_rows(const ConvGemm& g, int64_t y, TileScratch& ts) {
  if (ts.rows_of == &g && ts.rows_y == y) return;
  ts.rows->resize(size_t(std::max<int64_t>(g.k, 1)));
  const float** r = ts.rows->data();
  const int64_t taps = g.b.taps();
  for (int64_t c = 0; c < g.k / taps; ++c)
    for (int64_t t = 0; t < taps; ++t) {
      const int64_t iy = y * g.b.sy + g.b.oy[size_t(t)];
      *r++ = iy >= 0 && iy < g.b.h ? g.b.src + c * g.b.plane + iy * g.b.w + g.b.ox[size_t(t)] : ts.zeros;
    }
  ts.rows_of = &g;
  ts.rows_y = y;
}

void run_tile(const ConvGemm& g, int64_t tile, TileScratch& ts) {
  int64_t p0, len, y = 0, x0 = 0;
  bool direct = false;
  float* c;
  int64_t ldc = g.out_cs;
  if (!g.by_rows) {
    p0 = tile * NR;
    len = std::min(NR, g.grid_h * g.grid_w - p0);
    c = g.out + p0;
  } else {
    const ConvGemm::RowTile& rt = g.row_tiles[size_t(tile % g.tiles_per_row())];
    y = tile / g.tiles_per_row();
    x0 = rt.x0;
    len = rt.len;
    direct = rt.direct;
    p0 = y * g.grid_w + x0;
    if (g.out_xs == 1) {
      c = g.out + y * g.out_ys + x0;
    } else {
      c = ts.ctmp;
      ldc = NR;
    }
  }
  if (g.k == 0) {
    for (int64_t i = 0; i < g.m; ++i) std::fill(c + i * ldc, c + i * ldc + len, g.bias ? g.bias[i] : 0.0f);
  }
  if (direct) direct_rows(g, y, ts);
  for (int64_t k0 = 0; k0 < g.k; k0 += g.kc) {
    const int64_t kb = std::min(g.kc, g.k - k0);
    if (!direct) {
      pack_im2col(g.b, k0, k0 + kb, p0, len, ts.bpanel, NR);
      if (len < NR)
        for (int64_t p = 0; p < kb; ++p) std::fill(ts.bpanel + p * NR + len, ts.bpanel + (p + 1) * NR, 0.0f);
    }
    const TileMode mode = k0 > 0 ? TileMode::Accumulate : g.bias ? TileMode::Bias : TileMode::Overwrite;
    for (int64_t i0 = 0; i0 < g.m; i0 += MR) {
      const float* a = packed_a_panel(g.a, g.m, g.k, g.kc, k0, i0);
      const int64_t rows = std::min(MR, g.m - i0);
      const float* bias = g.bias ? g.bias + i0 : nullptr;
      if (direct) {
        // The first row panel prefetches the next tile's B rows.
        sgemm_ukernel_rows(kb, a, ts.rows->data() + k0, x0, c + i0 * ldc, ldc, rows, len, mode, bias,
                           i0 == 0 ? NR : 0);
      } else {
        sgemm_ukernel(kb, a, ts.bpanel, c + i0 * ldc, ldc, rows, len, mode, bias);
      }
    }
  }
  if (g.by_rows && g.out_xs != 1)
    scatter_tile(ts.ctmp, g.m, len, g.out + y * g.out_ys + x0 * g.out_xs, g.out_cs, g.out_xs);
}

// Plans and runs every tile of every GEMM, split over the threads in contiguous runs of tiles.
void run_gemms(std::vector<ConvGemm>& gemms) {
  int64_t max_kc = 1, max_m = 1, max_w = 1, work = 0;
  for (ConvGemm& g : gemms) {
    g.plan();
    max_kc = std::max(max_kc, g.kc);
    max_m = std::max(max_m, g.m);
    max_w = std::max(max_w, g.grid_w);
    work = std::max(work, g.m * std::max<int64_t>(g.k, 1) * NR);
  }
  // Work items (gemm, tile) in execution order, in a buffer reused across calls (one item per tile). The
  // workers must see this thread's buffer, hence the reference.
  static thread_local std::vector<std::pair<uint32_t, int64_t>> item_buffer;
  std::vector<std::pair<uint32_t, int64_t>>& items = item_buffer;
  items.clear();
  for (size_t i = 0; i < gemms.size();) {
    size_t j = i + 1;
    while (j < gemms.size() && gemms[i].set >= 0 && gemms[j].set == gemms[i].set) ++j;
    if (j == i + 1) {
      for (int64_t t = 0; t < gemms[i].tiles(); ++t) items.emplace_back(uint32_t(i), t);
    } else {
      int64_t rows = 0, per_row = 0;
      for (size_t f = i; f < j; ++f) {
        rows = std::max(rows, gemms[f].grid_h);
        per_row = std::max(per_row, gemms[f].tiles_per_row());
      }
      for (int64_t y = 0; y < rows; ++y)
        for (int64_t x = 0; x < per_row; ++x)
          for (size_t f = i; f < j; ++f)
            if (gemms[f].by_rows && y < gemms[f].grid_h && x < gemms[f].tiles_per_row())
              items.emplace_back(uint32_t(f), y * gemms[f].tiles_per_row() + x);
      for (size_t f = i; f < j; ++f)  // a flat member (cannot happen for phases; kept for safety)
        if (!gemms[f].by_rows)
          for (int64_t t = 0; t < gemms[f].tiles(); ++t) items.emplace_back(uint32_t(f), t);
    }
    i = j;
  }
  const int64_t grain = std::max<int64_t>(1, (int64_t(1) << 18) / std::max<int64_t>(work, 1));
  parallel_for(int64_t(items.size()), grain, [&](int64_t begin, int64_t end) {
    static thread_local Scratch bbuf, cbuf, zbuf;
    static thread_local std::vector<const float*> rows;
    const size_t nz = size_t(max_w + NR);
    float* zeros = zbuf.get(nz);
    std::fill(zeros, zeros + nz, 0.0f);
    TileScratch ts{bbuf.get(size_t(max_kc * NR)), cbuf.get(size_t(ceil_div(max_m, MR) * MR * NR)), &rows,
                   zeros};
    for (int64_t t = begin; t < end; ++t)
      run_tile(gemms[items[size_t(t)].first], items[size_t(t)].second, ts);
  });
}

// Packs several A matrices (one per group or phase) in parallel: pack(i, dst_i, kc_i, i_begin, i_end) packs
// rows [i_begin, i_end) of entry i into dst_i (the pack.h layout); entry i occupies offsets[i]... of
// dst. With a null dst only offsets and K blocks are computed.
template <class Pack>
void pack_many(const std::vector<int64_t>& ms, const std::vector<int64_t>& ks, int64_t kc_max, Pack&& pack,
               float* dst, std::vector<size_t>& offsets, std::vector<int64_t>& kcs) {
  const size_t count = ms.size();
  offsets.assign(count + 1, 0);
  kcs.assign(count, 1);
  std::vector<int64_t> first_panel(count + 1, 0);
  for (size_t i = 0; i < count; ++i) {
    kcs[i] = sgemm_block_k(ks[i], kc_max);
    offsets[i + 1] = offsets[i] + packed_a_size(ms[i], ks[i]);
    first_panel[i + 1] = first_panel[i] + ceil_div(ms[i], MR);
  }
  if (!dst) return;
  int64_t total_k = 0;
  for (int64_t k : ks) total_k = std::max(total_k, k);
  parallel_for(first_panel.back(), std::max<int64_t>(1, 4096 / std::max<int64_t>(total_k * MR, 1)),
               [&](int64_t begin, int64_t end) {
                 for (size_t i = 0; i < count; ++i) {
                   const int64_t lo = std::max(begin, first_panel[i]), hi = std::min(end, first_panel[i + 1]);
                   if (lo < hi)
                     pack(i, dst + offsets[i], kcs[i], (lo - first_panel[i]) * MR,
                          std::min(ms[i], (hi - first_panel[i]) * MR));
                 }
               });
}

// ---------------------------------------------------------------------------------------------------------
// The three passes in float.

void forward_f32(const ConvGeometry& p, const float* input, const float* weight, const float* bias,
                 float* out) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const int64_t k = cig * taps, in_plane = p.in_h * p.in_w, out_plane = p.out_h * p.out_w;
  std::vector<int64_t> ms(size_t(p.groups), cog), ks(size_t(p.groups), k), kcs;
  // A of group g: the weight rows [g * cog, (g + 1) * cog), row-major (transposing fast path).
  auto pack = [&](size_t g, float* dst, int64_t kc, int64_t i_begin, int64_t i_end) {
    pack_a(cog, k, kc, weight + int64_t(g) * cog * k, k, 1, 1.0f, dst, i_begin, i_end);
  };
  std::vector<size_t> offsets;
  pack_many(ms, ks, kMaxKc, pack, nullptr, offsets, kcs);
  static thread_local Scratch abuf;
  float* packed = abuf.get(offsets.back());
  pack_many(ms, ks, kMaxKc, pack, packed, offsets, kcs);

  const Im2col base = forward_im2col(p);
  std::vector<ConvGemm> gemms;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      ConvGemm cg;
      cg.b = base;
      cg.b.src = input + (n * p.in_channels + g * cig) * in_plane;
      cg.m = cog;
      cg.k = k;
      cg.a = packed + offsets[size_t(g)];
      cg.kc = kcs[size_t(g)];
      cg.bias = bias ? bias + g * cog : nullptr;
      cg.out = out + (n * p.out_channels + g * cog) * out_plane;
      cg.out_cs = out_plane;
      cg.out_ys = p.out_w;
      cg.grid_h = p.out_h;
      cg.grid_w = p.out_w;
      gemms.push_back(std::move(cg));
    }
  run_gemms(gemms);
}

// Input pixel (r + s * u) of a stride-s conv is reached from output pixel u + (r + pad - i * dil) / s by the
// taps i with (r + pad - i * dil) divisible by s: one stride-1 correlation per residue r.
struct Phase {
  int64_t r = 0, c = 0;
  std::vector<int64_t> tap;  // tap index i * kernel_w + j
  std::vector<int64_t> oy, ox;
  int64_t grid_h = 0, grid_w = 0;
};

std::vector<Phase> make_phases(const ConvGeometry& p) {
  std::vector<Phase> phases;
  for (int64_t r = 0; r < std::min(p.stride_h, p.in_h); ++r)
    for (int64_t c = 0; c < std::min(p.stride_w, p.in_w); ++c) {
      Phase ph;
      ph.r = r;
      ph.c = c;
      ph.grid_h = ceil_div(p.in_h - r, p.stride_h);
      ph.grid_w = ceil_div(p.in_w - c, p.stride_w);
      // Taps in reverse order: source offsets then ascend, as in the forward pass (prefetch-friendly).
      for (int64_t i = p.kernel_h - 1; i >= 0; --i) {
        const int64_t dy = r + p.pad_h - i * p.dil_h;
        if (((dy % p.stride_h) + p.stride_h) % p.stride_h) continue;
        for (int64_t j = p.kernel_w - 1; j >= 0; --j) {
          const int64_t dx = c + p.pad_w - j * p.dil_w;
          if (((dx % p.stride_w) + p.stride_w) % p.stride_w) continue;
          ph.tap.push_back(i * p.kernel_w + j);
          // Exact divisions (possibly negative).
          ph.oy.push_back(dy / p.stride_h);
          ph.ox.push_back(dx / p.stride_w);
        }
      }
      phases.push_back(std::move(ph));
    }
  return phases;
}

void backward_input_f32(const ConvGeometry& p, const float* grad_out, const float* weight,
                        float* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const int64_t in_plane = p.in_h * p.in_w, out_plane = p.out_h * p.out_w;
  const std::vector<Phase> phases = make_phases(p);
  const size_t np = phases.size();
  // A of (group g, phase f): rows = input channels, columns (o, t) = output channel x phase tap.
  std::vector<int64_t> ms, ks, kcs;
  for (int64_t g = 0; g < p.groups; ++g)
    for (const Phase& ph : phases) {
      ms.push_back(cig);
      ks.push_back(cog * int64_t(ph.tap.size()));
    }
  // Weight offset of column (o, t) of each phase's A, so that packing does no divisions.
  std::vector<std::vector<int64_t>> col_off(np);
  for (size_t f = 0; f < np; ++f)
    for (int64_t o = 0; o < cog; ++o)
      for (int64_t t : phases[f].tap) col_off[f].push_back(o * cig * taps + t);
  auto pack = [&](size_t e, float* dst, int64_t kc, int64_t i_begin, int64_t i_end) {
    const float* w = weight + int64_t(e / np) * cog * cig * taps;
    const std::vector<int64_t>& off = col_off[e % np];
    pack_a_gather(
        cig, ks[e], kc, [&](int64_t ci, int64_t q) { return w[off[size_t(q)] + ci * taps]; }, dst, i_begin,
        i_end);
  };
  std::vector<size_t> offsets;
  pack_many(ms, ks, kMaxKc, pack, nullptr, offsets, kcs);
  static thread_local Scratch abuf;
  float* packed = abuf.get(std::max<size_t>(offsets.back(), 1));
  pack_many(ms, ks, kMaxKc, pack, packed, offsets, kcs);

  std::vector<ConvGemm> gemms;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g)
      for (size_t f = 0; f < np; ++f) {
        const Phase& ph = phases[f];
        const size_t e = size_t(g) * np + f;
        ConvGemm cg;
        cg.b.src = grad_out + (n * p.out_channels + g * cog) * out_plane;
        cg.b.h = p.out_h;
        cg.b.w = p.out_w;
        cg.b.plane = out_plane;
        cg.b.oy = ph.oy;
        cg.b.ox = ph.ox;
        cg.b.grid_w = ph.grid_w;
        cg.m = cig;
        cg.k = ks[e];
        cg.a = packed + offsets[e];
        cg.kc = kcs[e];
        cg.out = grad_input + (n * p.in_channels + g * cig) * in_plane + ph.r * p.in_w + ph.c;
        cg.out_cs = in_plane;
        cg.out_ys = p.stride_h * p.in_w;
        cg.out_xs = p.stride_w;
        cg.grid_h = ph.grid_h;
        cg.grid_w = ph.grid_w;
        cg.set = n * p.groups + g;
        gemms.push_back(std::move(cg));
      }
  run_gemms(gemms);
}

void bias_grad_f32(const ConvGeometry& p, const float* grad_out, float* grad_bias) {
  const int64_t plane = p.out_h * p.out_w;
  parallel_for(p.out_channels, std::max<int64_t>(1, 65536 / std::max<int64_t>(plane * p.batch, 1)),
               [&](int64_t begin, int64_t end) {
                 for (int64_t o = begin; o < end; ++o) {
                   float part[16] = {};
                   for (int64_t n = 0; n < p.batch; ++n) {
                     const float* g = grad_out + (n * p.out_channels + o) * plane;
                     int64_t j = 0;
                     for (; j + 16 <= plane; j += 16)
                       for (int l = 0; l < 16; ++l) part[l] += g[j + l];
                     for (int l = 0; j + l < plane; ++l) part[l] += g[j + l];
                   }
                   float s = 0.0f;
                   for (float v : part) s += v;
                   grad_bias[o] = s;
                 }
               });
}

// Many output channels: grad_weight = grad_out x im2col(input)^T as a packed GEMM on the broadcast
// micro-kernel, reducing over pixel blocks of kGemmPixels: A = the grad_out block (channels x pixels, packed
// by pack_a), B = im2col^T (pixels x weight columns; im2col rows packed, then transposed by
// sgemm_pack_b); weight tiles accumulate over the blocks. Threads own disjoint panels of weight columns.
void backward_weight_gemm_f32(const ConvGeometry& p, const float* input, const float* grad_out,
                              float* grad_weight) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const int64_t k = cig * taps, in_plane = p.in_h * p.in_w, out_plane = p.out_h * p.out_w;
  const int64_t block = std::min(kGemmPixels, out_plane), ld = ceil_div(block, 16) * 16;
  const bool identity = taps == 1 && p.stride_h == 1 && p.stride_w == 1 && p.pad_h == 0 && p.pad_w == 0;
  // Each group's weight columns split into `parts` runs on 16-column boundaries, so that few columns still
  // spread over the threads; a run is done as panels of NR (the last one narrower).
  const int64_t nt = omp_in_parallel() ? 1 : omp_get_max_threads();
  const int64_t parts = std::clamp<int64_t>(ceil_div(nt, p.groups), 1, ceil_div(k, 16));
  auto column = [&](int64_t part) { return part == parts ? k : k * part / parts / 16 * 16; };
  const Im2col base = forward_im2col(p);
  const int64_t work = k / parts * cog * p.batch * out_plane;
  parallel_for(p.groups * parts, std::max<int64_t>(1, (int64_t(1) << 20) / std::max<int64_t>(work, 1)),
               [&](int64_t begin, int64_t end) {
                 static thread_local Scratch abuf, tbuf, bbuf;
                 float* apack = abuf.get(packed_a_size(cog, block));
                 float* tmp = tbuf.get(size_t(NR * ld));
                 float* bpanel = bbuf.get(size_t(block * NR));
                 Im2col b = base;
                 for (int64_t item = begin; item < end; ++item) {
                   const int64_t g = item / parts, qa = column(item % parts), qb = column(item % parts + 1);
                   float* gw = grad_weight + g * cog * k;
                   for (int64_t n = 0; n < p.batch; ++n) {
                     b.src = input + (n * p.in_channels + g * cig) * in_plane;
                     const float* gy = grad_out + (n * p.out_channels + g * cog) * out_plane;
                     for (int64_t p0 = 0; p0 < out_plane; p0 += block) {
                       const int64_t len = std::min(block, out_plane - p0);
                       const TileMode mode = n == 0 && p0 == 0 ? TileMode::Overwrite : TileMode::Accumulate;
                       pack_a(cog, len, len, gy + p0, out_plane, 1, 1.0f, apack);
                       for (int64_t q0 = qa; q0 < qb; q0 += NR) {
                         const int64_t nq = std::min(NR, qb - q0);
                         if (identity) {  // 1x1, stride 1, no padding: im2col is the input itself
                           sgemm_pack_b(len, nq, b.src + q0 * in_plane + p0, 1, in_plane, bpanel);
                         } else {
                           pack_im2col(b, q0, q0 + nq, p0, len, tmp, ld);
                           sgemm_pack_b(len, nq, tmp, 1, ld, bpanel);
                         }
                         for (int64_t o = 0; o < cog; o += MR)
                           sgemm_ukernel(len, packed_a_panel(apack, cog, len, len, 0, o), bpanel,
                                         gw + o * k + q0, k, std::min(MR, cog - o), nq, mode);
                       }
                     }
                   }
                 }
               });
}

// grad_weight[o][(c, t)] = sum_{n, pixels} grad_out[n][o][pixel] * im2col(input[n])[(c, t)][pixel] on the
// dot micro-kernel, threads owning disjoint weight columns (c, t). With unit stride along x an im2col row is
// a shifted input row, read in place (blocks of whole output rows); otherwise blocks of pixels are packed.
// The 4 x 6 tiles carry unreduced partial sums across blocks when there are several.
void backward_weight_f32(const ConvGeometry& p, const float* input, const float* grad_out,
                         float* grad_weight) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const int64_t k = cig * taps, in_plane = p.in_h * p.in_w, out_plane = p.out_h * p.out_w;
  // In place pays when packing dominates (few output channels reuse each im2col element) and rows are
  // long (the ragged ends of a row cost masked loads).
  const bool direct = p.stride_w == 1 && cog <= 32 && p.out_w >= 128;
  // Pixel blocks: `rows_per_block` output rows (direct) or `block` flat pixels (packed).
  const int64_t rows_per_block = std::clamp<int64_t>(kDotPixels / p.out_w, 1, p.out_h);
  const int64_t block = std::min(kDotPixels, out_plane), ld = ceil_div(block, 16) * 16;
  const int64_t blocks = direct ? ceil_div(p.out_h, rows_per_block) : ceil_div(out_plane, block);
  const bool carry = direct && blocks * p.batch > 1;
  const int64_t nt = omp_in_parallel() ? 1 : omp_get_max_threads();
  int64_t rows = ceil_div(k, std::max<int64_t>(1, ceil_div(nt, p.groups)));
  if (!direct) rows = std::min(rows, kDotChunk / ld);
  if (carry) rows = std::min(rows, (int64_t(1) << 13) / cog);  // partial sums: cog * rows * 64 bytes
  rows = std::max<int64_t>(1, ceil_div(rows, kSdotNR)) * kSdotNR;
  int64_t chunks = ceil_div(k, rows);
  const int64_t o_tiles = ceil_div(cog, kSdotMR);
  // Few items for the threads (e.g. 3 -> 16 7x7: 147 columns in 2 chunks of 78 and 69): split the output
  // channels instead, which balances exactly and reads each grad_out plane once.
  int64_t o_chunks = 1;
  if (direct && p.groups * chunks <= nt && o_tiles % nt == 0 && k <= (int64_t(1) << 13) / cog) {
    rows = ceil_div(k, kSdotNR) * kSdotNR;
    chunks = 1;
    o_chunks = nt;
  }
  const int64_t r_tiles = rows / kSdotNR;

  const Im2col base = forward_im2col(p);
  const std::vector<int64_t>&oy = base.oy, &ox = base.ox;
  const int64_t work = rows * cog * p.batch * out_plane;
  parallel_for(
      p.groups * chunks * o_chunks, std::max<int64_t>(1, (int64_t(1) << 20) / std::max<int64_t>(work, 1)),
      [&](int64_t begin, int64_t end) {
        static thread_local Scratch cbuf, abuf;
        float* col = direct ? nullptr : cbuf.get(size_t(rows * ld));
        float* acc = carry ? abuf.get(size_t(o_tiles * r_tiles * kSdotMR * kSdotNR * 16)) : nullptr;
        static thread_local float tile_acc alignas(64)[kSdotMR * kSdotNR * 16];
        Im2col b = base;
        for (int64_t item = begin; item < end; ++item) {
          const int64_t oc = item % o_chunks, gc = item / o_chunks;
          const int64_t g = gc / chunks, r0 = (gc % chunks) * rows, r1 = std::min(k, r0 + rows);
          const int64_t ot0 = o_tiles * oc / o_chunks, ot1 = o_tiles * (oc + 1) / o_chunks;
          float* gw = grad_weight + g * cog * k;
          int64_t step = 0;
          for (int64_t n = 0; n < p.batch; ++n) {
            b.src = input + (n * p.in_channels + g * cig) * in_plane;
            const float* gy = grad_out + (n * p.out_channels + g * cog) * out_plane;
            for (int64_t blk = 0; blk < blocks; ++blk, ++step) {
              const bool first = step == 0, last = step == blocks * p.batch - 1;
              const DotStore store = !carry || last ? DotStore::Overwrite : DotStore::Keep;
              SdotRows sr;
              int64_t nrows = 1, len = 0, y0 = 0;
              if (direct) {
                y0 = blk * rows_per_block;
                nrows = std::min(rows_per_block, p.out_h - y0);
                len = p.out_w;
                sr.a_step = p.out_w;
                sr.b_step = p.stride_h * p.in_w;
              } else {
                const int64_t p0 = blk * block;
                len = std::min(block, out_plane - p0);
                y0 = p0;  // flat offset into grad_out
                pack_im2col(b, r0, r1, p0, len, col, ld);
              }
              for (int64_t ot = ot0; ot < ot1; ++ot) {
                const int64_t o = ot * kSdotMR, m = std::min(kSdotMR, cog - o);
                for (int64_t i = 0; i < kSdotMR; ++i)
                  sr.a[i] = gy + (o + std::min(i, m - 1)) * out_plane + (direct ? y0 * p.out_w : y0);
                for (int64_t rt = 0; rt * kSdotNR < r1 - r0; ++rt) {
                  const int64_t r = r0 + rt * kSdotNR, nn = std::min(kSdotNR, r1 - r);
                  if (!direct) {  // packed rows: the plain dot kernel, sums added block by block
                    sdot_ukernel(len, sr.a[0], out_plane, col + (r - r0) * ld, ld, gw + o * k + r, k, m, nn,
                                 !first);
                    continue;
                  }
                  for (int64_t j = 0; j < kSdotNR; ++j) {
                    const int64_t q = r + std::min(j, nn - 1), c = q / taps, t = q % taps;
                    // Output rows y0 + rr read input row (y0 + rr) * sy + oy[t].
                    const int64_t iy0 = y0 * p.stride_h + oy[size_t(t)];
                    sr.rlo[j] = ceil_div(std::max<int64_t>(-iy0, 0), p.stride_h);
                    sr.rhi[j] = std::min(nrows, iy0 >= p.in_h ? 0 : ceil_div(p.in_h - iy0, p.stride_h));
                    sr.lo[j] = std::max<int64_t>(0, -ox[size_t(t)]);
                    sr.hi[j] = std::min(p.out_w, p.in_w - ox[size_t(t)]);
                    // Row pointer of image row 0 of the block (only rows in [rlo, rhi) are read).
                    sr.b[j] = b.src + c * in_plane + iy0 * p.in_w + ox[size_t(t)];
                  }
                  float* tacc = carry ? acc + (ot * r_tiles + rt) * (kSdotMR * kSdotNR * 16) : tile_acc;
                  sdot_ukernel_rows(sr, nrows, len, tacc, carry && !first, store, gw + o * k + r, k, m, nn);
                }
              }
            }
          }
        }
      });
}

}  // namespace

namespace {

bool g_winograd = [] {
  const char* v = std::getenv("DEPTHMOT_WINOGRAD");
  return !(v && std::string_view(v) == "0");
}();

// out = max(out, 0) in place, keeping NaN (the epilogue of the paths without a fused one).
void relu_inplace(float* out, int64_t n) {
  parallel_for(n, 1 << 15, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) out[i] = out[i] <= 0.0f ? 0.0f : out[i];
  });
}

}  // namespace

bool winograd_enabled() {
  return g_winograd;
}
void set_winograd_enabled(bool enabled) {
  g_winograd = enabled;
}

template <>
void conv2d_forward<float>(const ConvGeometry& p, const float* input, const float* weight, const float* bias,
                           float* out, const WeightIdentity& weight_id, bool relu) {
  if (g_winograd && conv2d_winograd_forward_applicable(p))
    return conv2d_winograd_forward(p, input, weight, bias, out, relu);
  if (conv2d_cv_forward_applicable(p)) {
    conv2d_cv_forward(p, input, weight, bias, out, weight_id);
  } else {
    forward_f32(p, input, weight, bias, out);
  }
  if (relu) relu_inplace(out, p.batch * p.out_channels * p.out_h * p.out_w);
}
template <>
void conv2d_forward<double>(const ConvGeometry& p, const double* input, const double* weight,
                            const double* bias, double* out, const WeightIdentity&, bool relu) {
  conv2d_forward_ref(p, input, weight, bias, out);
  if (relu)
    for (int64_t i = 0, n = p.batch * p.out_channels * p.out_h * p.out_w; i < n; ++i)
      out[i] = out[i] <= 0.0 ? 0.0 : out[i];
}
template <>
void conv2d_backward_input<float>(const ConvGeometry& p, const float* grad_out, const float* weight,
                                  float* grad_input) {
  if (g_winograd && conv2d_winograd_backward_input_applicable(p))
    return conv2d_winograd_backward_input(p, grad_out, weight, grad_input);
  if (conv2d_cv_backward_input_applicable(p))
    return conv2d_cv_backward_input(p, grad_out, weight, grad_input);
  backward_input_f32(p, grad_out, weight, grad_input);
}
template <>
void conv2d_backward_input<double>(const ConvGeometry& p, const double* grad_out, const double* weight,
                                   double* grad_input) {
  conv2d_backward_input_ref(p, grad_out, weight, grad_input);
}
template <>
void conv2d_backward_weight<float>(const ConvGeometry& p, const float* input, const float* grad_out,
                                   float* grad_weight, float* grad_bias) {
  if (grad_weight) {
    // The GEMM form wins from 32 output channels per group on (measured); below, the in-place dot form.
    if (g_winograd && conv2d_winograd_backward_weight_applicable(p)) {
      conv2d_winograd_backward_weight(p, input, grad_out, grad_weight);
    } else if (conv2d_cv_backward_weight_applicable(p)) {
      conv2d_cv_backward_weight(p, input, grad_out, grad_weight);
    } else if (p.out_per_group() >= 32) {
      backward_weight_gemm_f32(p, input, grad_out, grad_weight);
    } else {
      backward_weight_f32(p, input, grad_out, grad_weight);
    }
  }
  if (grad_bias) bias_grad_f32(p, grad_out, grad_bias);
}
template <>
void conv2d_backward_weight<double>(const ConvGeometry& p, const double* input, const double* grad_out,
                                    double* grad_weight, double* grad_bias) {
  conv2d_backward_weight_ref(p, input, grad_out, grad_weight, grad_bias);
}

}  // namespace depthmot::core::kernels
