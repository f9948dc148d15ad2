// Channel-vector convolution, forward and stride-1 backward-input.
//
// Register tile: 32 output channels (two zmm) x 8 output pixels of one row = 16 accumulators (rows whose
// width is not a multiple of 8 are cut into tiles of nearly equal width, 4 to 8 pixels). The
// reduction runs tap by tap, input channel by input channel: per step two vector loads of packed weights
// (layout [block][tap][input channel][32]) and eight broadcasts of source pixels, 16 FMAs. A tile whose taps
// all stay inside the source rows reads the NCHW source in place; a tile at a border first copies its
// window (zero outside the image) into a small patch. Rows of taps outside the image are skipped. The
// epilogue transposes the 16 accumulators in registers and stores eight pixels per channel row.
// Threads own contiguous runs of (image, group, channel block, output row): each keeps one block's
// weights (at most 590 KB for 512 input channels x 3x3) in its L2.

#include <algorithm>
#include <array>
#include <cstdlib>
#include <list>
#include <memory>
#include <mutex>
#include <new>
#include <vector>

#include "core/kernels/conv2d_cv.h"
#include "core/kernels/loops.h"
#include "core/kernels/pack.h"
#include "core/kernels/sgemm.h"
#include "core/kernels/simd.h"

namespace depthmot::core::kernels {

#if defined(__AVX512F__)
namespace {

constexpr int64_t kPix = 8;  // pixels per tile

// One correlation: out[o][y][x] = bias[o] + sum_{c, i, j} w[o][c][i][j] src[c][y * sy + oy[i]][x * sx +
// ox[j]] for o < m (a multiple of 32), zero outside the src_h x src_w planes. w is read from `weight`, one
// group's OIHW weight: w[o][c][t] = weight[o][c][t] (forward), or with flip w[o][c][t] =
// weight[c][o][taps - 1 - t] (backward-input: o runs over the conv's input channels).
struct CvConv {
  const float* src;
  int64_t channels, src_h, src_w;
  const float* weight;
  bool flip;
  const float* packed = nullptr;  // all blocks already packed ([block][tap][c][32]), or null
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
  constexpr int kGroups = (P + 7) / 8;  // the epilogue transposes 8 pixels at a time
  __m512 acc[8 * kGroups][2];
  for (auto& a : acc) a[0] = a[1] = _mm512_setzero_ps();
  for (int64_t t = 0; t < ntaps; ++t) {
    const float* s = srcs[t];
    const float* a = as[t];
    for (int64_t c = 0; c < channels; ++c, s += cs, a += 32) {
      const __m512 w0 = _mm512_load_ps(a), w1 = _mm512_load_ps(a + 16);
#pragma GCC unroll 16
      for (int j = 0; j < P; ++j) {
        const __m512 b = _mm512_set1_ps(s[j * sx]);
        acc[j][0] = _mm512_fmadd_ps(w0, b, acc[j][0]);
        acc[j][1] = _mm512_fmadd_ps(w1, b, acc[j][1]);
      }
    }
  }
  const __m512i lo = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 4, 5, 6, 7, 20, 21, 22, 23);
  const __m512i hi = _mm512_setr_epi32(8, 9, 10, 11, 24, 25, 26, 27, 12, 13, 14, 15, 28, 29, 30, 31);
  for (int v = 0; v < 2; ++v) {
    if (bias) {
      const __m512 bv = _mm512_loadu_ps(bias + 16 * v);
      for (int j = 0; j < P; ++j) acc[j][v] = _mm512_add_ps(acc[j][v], bv);
    }
    for (int g = 0; g < kGroups; ++g) {
      const __m512* r = &acc[0][v] + 2 * 8 * g;  // r[2 j] = acc[8 g + j][v]
      const __mmask8 keep = __mmask8((1u << std::clamp<int64_t>(np - 8 * g, 0, 8)) - 1);
      // 8 pixel vectors of 16 channels -> per channel, 8 pixels: u[q] / u[4 + q] hold channels q, q + 4,
      // q + 8, q + 12 (one per 128-bit lane) of pixels 0-3 / 4-7.
      __m512 t[8], u[8];
      for (int i = 0; i < 4; ++i) {
        t[2 * i] = _mm512_unpacklo_ps(r[4 * i], r[4 * i + 2]);
        t[2 * i + 1] = _mm512_unpackhi_ps(r[4 * i], r[4 * i + 2]);
      }
      for (int h = 0; h < 2; ++h) {
        const __m512d a0 = _mm512_castps_pd(t[4 * h]), a1 = _mm512_castps_pd(t[4 * h + 1]);
        const __m512d a2 = _mm512_castps_pd(t[4 * h + 2]), a3 = _mm512_castps_pd(t[4 * h + 3]);
        u[4 * h] = _mm512_castpd_ps(_mm512_unpacklo_pd(a0, a2));
        u[4 * h + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(a0, a2));
        u[4 * h + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(a1, a3));
        u[4 * h + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(a1, a3));
      }
      float* o = out + 16 * v * os + 8 * g;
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
    case 12:
      return run_tile_p<12>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    case 11:
      return run_tile_p<11>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    case 10:
      return run_tile_p<10>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
    case 9:
      return run_tile_p<9>(ntaps, srcs, as, channels, cs, sx, out, os, np, bias);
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

// Block b of w (rows o in [32 b, 32 b + 32)) as [tap][c][32]: one kCvBlock-row A panel (pack.h) whose
// columns run over (tap, c) rather than the weight's (c, tap).
void pack_weight_block(const CvConv& cv, int64_t b, float* dst) {
  const int64_t taps = int64_t(cv.oy.size() * cv.ox.size()), c = cv.channels, m = cv.m;
  if (!cv.flip) {
    pack_a_columns<kCvBlock>(cv.weight + b * kCvBlock * c * taps, c * taps, kCvBlock, c * taps, 1.0f,
                             [&](int64_t q) { return dst + ((q % taps) * c + q / taps) * kCvBlock; });
  } else if (taps == 1) {  // 1x1: rows of the weight are the columns
    for (int64_t o = 0; o < c; ++o)
      std::copy_n(cv.weight + o * m + b * kCvBlock, kCvBlock, dst + o * kCvBlock);
  } else {
    for (int64_t o = 0; o < c; ++o)
      pack_a_columns<kCvBlock>(cv.weight + (o * m + b * kCvBlock) * taps, taps, kCvBlock, taps, 1.0f,
                               [&](int64_t q) { return dst + ((taps - 1 - q) * c + o) * kCvBlock; });
  }
}

// dst[0, n) = src[0, n): rows of a few dozen floats, where a memmove call costs more than the copy.
inline void copy_floats(const float* src, int64_t n, float* dst) {
  int64_t q = 0;
  for (; q + 16 <= n; q += 16) _mm512_storeu_ps(dst + q, _mm512_loadu_ps(src + q));
  if (q < n)
    _mm512_mask_storeu_ps(dst + q, simd::lanes(n - q), _mm512_maskz_loadu_ps(simd::lanes(n - q), src + q));
}

// Tiles of an output row: ceil(out_w / 8) of nearly equal width (34 = 7 + 7 + 7 + 7 + 6, not
// 8 + 8 + 8 + 8 + 2), and the source columns [lo, hi) their taps read (including the unused pixels of
// tiles narrower than 4, which run the 4-pixel kernel).
struct RowTiles {
  std::vector<std::pair<int64_t, int64_t>> tiles;  // (x0, pixels)
  int64_t lo = 0, hi = 0;
};

RowTiles row_tiles(const CvConv& cv) {
  RowTiles r;
  const auto [mn, mx] = std::minmax_element(cv.ox.begin(), cv.ox.end());
  // Deep reductions stream their weight block from L2 once per tile: 12-pixel tiles read it less often
  // (measured faster for 3x3 from 256 channels on, slower below and for 1x1).
  const int64_t width = cv.channels >= 256 && cv.oy.size() * cv.ox.size() > 1 ? 12 : 8;
  const int64_t count = (cv.out_w + width - 1) / width, base = cv.out_w / count, wider = cv.out_w % count;
  r.lo = *mn;
  for (int64_t x0 = 0, n = 0; n < count; x0 += base + (n < wider), ++n) {
    const int64_t np = base + (n < wider);
    r.tiles.emplace_back(x0, np);
    r.hi = std::max(r.hi, (x0 + std::max<int64_t>(np, 4) - 1) * cv.sx + *mx + 1);
  }
  return r;
}

// Runs a list of correlations, split over the threads in contiguous runs of (conv, channel block,
// output row). When some tap leaves the source rows, a thread copies each source row it needs once
// into a ring of zero-padded rows (ring[slot][c][lo .. hi)), so that every tile reads in place.
void run_convs(const std::vector<CvConv>& convs) {
  const size_t nc = convs.size();
  std::vector<RowTiles> plans;
  std::vector<int64_t> first(nc + 1, 0);
  int64_t max_taps = 1, max_ring = 1, max_channels = 1;
  for (size_t i = 0; i < nc; ++i) {
    const CvConv& cv = convs[i];
    plans.push_back(row_tiles(cv));
    first[i + 1] = first[i] + cv.m / kCvBlock * cv.out_h;
    const int64_t kh = int64_t(cv.oy.size());
    max_taps = std::max(max_taps, kh * int64_t(cv.ox.size()));
    max_ring = std::max(max_ring, kh * cv.channels * (plans[i].hi - plans[i].lo));
    max_channels = std::max(max_channels, cv.channels);
  }
  const CvConv& c0 = convs.front();
  const int64_t row_work =
      std::max<int64_t>(1, c0.channels * int64_t(c0.oy.size() * c0.ox.size()) * c0.out_w);
  parallel_for(
      first[nc], std::max<int64_t>(1, (int64_t(1) << 12) / row_work), [&](int64_t begin, int64_t end) {
        static thread_local Scratch ring_buf, weight_buf;
        float* ring = ring_buf.get(size_t(max_ring));
        float* a_block = weight_buf.get(size_t(max_taps * max_channels * kCvBlock));
        std::pair<const CvConv*, int64_t> packed_block{nullptr, -1};
        std::vector<int64_t> slot_row;  // source row held by each ring slot (-1: none)
        const CvConv* ring_of = nullptr;
        std::vector<const float*> srcs(static_cast<size_t>(max_taps)), as(static_cast<size_t>(max_taps));
        for (int64_t item = begin; item < end; ++item) {
          const size_t i = size_t(std::upper_bound(first.begin(), first.end(), item) - first.begin()) - 1;
          const CvConv& cv = convs[i];
          const RowTiles& plan = plans[i];
          const int64_t b = (item - first[i]) / cv.out_h, y = (item - first[i]) % cv.out_h;
          const int64_t kh = int64_t(cv.oy.size()), kw = int64_t(cv.ox.size());
          const int64_t plane = cv.src_h * cv.src_w, out_plane = cv.out_h * cv.out_w;
          const bool padded = plan.lo < 0 || plan.hi > cv.src_w;
          const int64_t pw = plan.hi - plan.lo;
          if (padded && (ring_of != &cv || y == 0)) {  // a new conv or block: start the ring afresh
            ring_of = &cv;
            slot_row.assign(size_t(kh), -1);
            std::fill(ring, ring + kh * cv.channels * pw, 0.0f);
          }
          const int64_t block_floats = kh * kw * cv.channels * kCvBlock;
          const float* a = cv.packed ? cv.packed + b * block_floats : a_block;
          if (!cv.packed && packed_block != std::make_pair(&cv, b)) {  // pack into this thread's L2
            pack_weight_block(cv, b, a_block);
            packed_block = {&cv, b};
          }
          const float* bias = cv.bias ? cv.bias + b * kCvBlock : nullptr;
          float* out_row = cv.out + b * kCvBlock * out_plane + y * cv.out_w;
          // Source row of each tap row inside the image, at column 0.
          int64_t taps_i[64], nrows = 0;
          const float* row_at[64];
          for (int64_t r = 0; r < kh; ++r) {
            const int64_t iy = y * cv.sy + cv.oy[size_t(r)];
            if (iy < 0 || iy >= cv.src_h) continue;
            taps_i[nrows] = r;
            if (!padded) {
              row_at[nrows++] = cv.src + iy * cv.src_w;
              continue;
            }
            const size_t slot = size_t(iy % kh);
            float* dst = ring + int64_t(slot) * cv.channels * pw - plan.lo;
            if (slot_row[slot] != iy) {
              slot_row[slot] = iy;
              const int64_t c0 = std::max<int64_t>(0, plan.lo), c1 = std::min(cv.src_w, plan.hi);
              for (int64_t c = 0; c < cv.channels; ++c)
                copy_floats(cv.src + c * plane + iy * cv.src_w + c0, c1 - c0, dst + c * pw + c0);
            }
            row_at[nrows++] = dst;
          }
          const int64_t cs = padded ? pw : plane;
          // The source rows that the next output row adds to the ring, prefetched into L2 a part per
          // tile: copying rows that are in no cache would stall on memory.
          const int64_t next_lo = std::max<int64_t>(0, y * cv.sy + cv.oy.back() + 1);
          const int64_t next_hi = std::min(cv.src_h, (y + 1) * cv.sy + cv.oy.back() + 1);
          const int64_t pf_total =
              padded && y + 1 < cv.out_h ? std::max<int64_t>(0, next_hi - next_lo) * cv.channels : 0;
          const int64_t ntiles = int64_t(plan.tiles.size());
          int64_t pf_done = 0, tile_index = 0;
          for (const auto& [x0, np] : plan.tiles) {
            for (const int64_t pf_end = pf_total * ++tile_index / ntiles; pf_done < pf_end; ++pf_done) {
              const int64_t iy = next_lo + pf_done / cv.channels, c = pf_done % cv.channels;
              const char* line = reinterpret_cast<const char*>(cv.src + c * plane + iy * cv.src_w);
              for (int64_t off = 0; off < cv.src_w * 4; off += 64) _mm_prefetch(line + off, _MM_HINT_T1);
            }
            int64_t ntaps = 0;
            for (int64_t r = 0; r < nrows; ++r)
              for (int64_t j = 0; j < kw; ++j) {
                srcs[size_t(ntaps)] = row_at[r] + x0 * cv.sx + cv.ox[size_t(j)];
                as[size_t(ntaps++)] = a + (taps_i[r] * kw + j) * cv.channels * kCvBlock;
              }
            run_tile(ntaps, srcs.data(), as.data(), cv.channels, cs, cv.sx, out_row + x0, out_plane, np,
                     bias);
          }
        }
      });
}

// Packed forward weights kept across calls for weights that do not change (inference), keyed by the
// caller's contents identity (WeightIdentity) and the geometry. Least recently used entries go once the
// total passes kCacheBytes.
class PackedWeightCache {
 public:
  static constexpr size_t kCacheBytes = size_t(512) << 20;

  // The packed weights of p (all groups, [group][block][tap][c][32]), packing them on a miss.
  const float* get(const ConvGeometry& p, const WeightIdentity& id, const float* weight) {
    const std::array<int64_t, 8> key{int64_t(id.id),   int64_t(id.version), id.offset,  p.out_channels,
                                     p.in_per_group(), p.kernel_h,          p.kernel_w, p.groups};
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto it = entries_.begin(); it != entries_.end(); ++it)
      if (it->key == key) {
        entries_.splice(entries_.begin(), entries_, it);
        return entries_.front().data.get();
      }
    const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
    const int64_t block = kCvBlock * cig * taps, blocks = p.groups * cog / kCvBlock;
    Entry e{key, std::unique_ptr<float[], void (*)(void*)>(nullptr, std::free), size_t(blocks * block) * 4};
    e.data.reset(static_cast<float*>(std::aligned_alloc(64, (e.bytes + 63) / 64 * 64)));
    if (!e.data) throw std::bad_alloc();
    CvConv cv;
    cv.channels = cig;
    cv.m = cog;
    cv.flip = false;
    cv.oy.resize(size_t(p.kernel_h));
    cv.ox.resize(size_t(p.kernel_w));
    float* dst = e.data.get();
    parallel_for(blocks, 1, [&](int64_t begin, int64_t end) {
      CvConv c = cv;
      for (int64_t i = begin; i < end; ++i) {
        c.weight = weight + (i / (cog / kCvBlock)) * cog * cig * taps;
        pack_weight_block(c, i % (cog / kCvBlock), dst + i * block);
      }
    });
    bytes_ += e.bytes;
    entries_.push_front(std::move(e));
    while (bytes_ > kCacheBytes && entries_.size() > 1) {
      bytes_ -= entries_.back().bytes;
      entries_.pop_back();
    }
    return entries_.front().data.get();
  }

 private:
  struct Entry {
    std::array<int64_t, 8> key;
    std::unique_ptr<float[], void (*)(void*)> data;
    size_t bytes;
  };
  std::mutex mutex_;
  std::list<Entry> entries_;
  size_t bytes_ = 0;
};

PackedWeightCache& packed_weight_cache() {
  static PackedWeightCache* cache = new PackedWeightCache();  // never destroyed (used until exit)
  return *cache;
}

}  // namespace

bool conv2d_cv_forward_applicable(const ConvGeometry& p) {
  // A deep 1x1 conv over a large image is a plain GEMM streaming whole input rows, which the implicit-GEMM
  // kernel does faster (measured: 256 -> 128 at 152 x 272); small images and shallow 1x1 convs stay here.
  const bool deep_1x1 = p.kernel_h * p.kernel_w == 1 && p.stride_h == 1 && p.stride_w == 1 &&
                        p.in_per_group() >= 256 && p.out_h * p.out_w >= 4096;
  return !deep_1x1 && p.out_per_group() % kCvBlock == 0 && p.kernel_h <= 64 && p.out_h > 0 && p.out_w > 0;
}

void conv2d_cv_forward(const ConvGeometry& p, const float* input, const float* weight, const float* bias,
                       float* out, const WeightIdentity& weight_id) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), taps = p.kernel_h * p.kernel_w;
  const float* packed = weight_id.id ? packed_weight_cache().get(p, weight_id, weight) : nullptr;
  std::vector<CvConv> convs;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      CvConv cv;
      cv.packed = packed ? packed + g * cog * cig * taps : nullptr;
      cv.src = input + (n * p.in_channels + g * cig) * p.in_h * p.in_w;
      cv.channels = cig;
      cv.src_h = p.in_h;
      cv.src_w = p.in_w;
      cv.weight = weight + g * cog * cig * taps;
      cv.flip = false;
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

bool conv2d_cv_backward_input_applicable(const ConvGeometry& p) {
  return p.stride_h == 1 && p.stride_w == 1 && p.in_per_group() % kCvBlock == 0 && p.kernel_h <= 64 &&
         p.out_h > 0 && p.out_w > 0;
}

void conv2d_cv_backward_input(const ConvGeometry& p, const float* grad_out, const float* weight,
                              float* grad_input) {
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kh = p.kernel_h, kw = p.kernel_w;
  const int64_t taps = kh * kw;
  std::vector<CvConv> convs;
  for (int64_t n = 0; n < p.batch; ++n)
    for (int64_t g = 0; g < p.groups; ++g) {
      CvConv cv;
      cv.src = grad_out + (n * p.out_channels + g * cog) * p.out_h * p.out_w;
      cv.channels = cog;
      cv.src_h = p.out_h;
      cv.src_w = p.out_w;
      cv.weight = weight + g * cog * cig * taps;
      cv.flip = true;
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

bool conv2d_cv_forward_applicable(const ConvGeometry&) {
  return false;
}
void conv2d_cv_forward(const ConvGeometry&, const float*, const float*, const float*, float*,
                       const WeightIdentity&) {}
bool conv2d_cv_backward_input_applicable(const ConvGeometry&) {
  return false;
}
void conv2d_cv_backward_input(const ConvGeometry&, const float*, const float*, float*) {}

#endif

}  // namespace depthmot::core::kernels
