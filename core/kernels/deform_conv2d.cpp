#include "core/kernels/deform_conv2d.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/kernels/gemm.h"
#include "core/kernels/loops.h"

namespace depthmot::core::kernels {
namespace {

constexpr int64_t kTileForward = 256;   // output pixels per tile
constexpr int64_t kTileBackward = 128;  // two column buffers live at once: keep them in L2
constexpr int64_t kParallelWork = 1 << 16;

// The fast kernels sample zero-bordered copies of the input planes: pixel (y, x) sits at (y + 2, x + 2) of an
// (H + 3) x (W + 3) plane. Every neighbour of a point with -1 < y < H, -1 < x < W then lies inside the plane,
// and those outside the image read 0, so the inner loops need no bounds checks; a point outside that range
// gets weights 0 and index 0, whose 2 x 2 neighbourhood is all border.
struct Padded {
  int64_t wp, plane;
  explicit Padded(const ConvGeometry& p) : wp(p.in_w + 3), plane((p.in_h + 3) * (p.in_w + 3)) {}
};

template <class T>
void pad_image(const ConvGeometry& p, const Padded& g, const T* src, T* dst) {
  parallel_for(p.in_channels, kParallelWork / std::max<int64_t>(1, g.plane), [&](int64_t begin, int64_t end) {
    for (int64_t c = begin; c < end; ++c) {
      T* d = dst + c * g.plane;
      std::fill(d, d + 2 * g.wp, T(0));
      for (int64_t y = 0; y < p.in_h; ++y) {
        T* row = d + (y + 2) * g.wp;
        row[0] = row[1] = T(0);
        std::copy(src + (c * p.in_h + y) * p.in_w, src + (c * p.in_h + y + 1) * p.in_w, row + 2);
        row[g.wp - 1] = T(0);
      }
      std::fill(d + (p.in_h + 2) * g.wp, d + g.plane, T(0));
    }
  });
}

// Per-thread buffers reused across calls. Slots: 0 columns, 1 column gradient, 2 padded input, 3 padded
// grad_input, 4 tile data, 5 tile accumulators.
template <class T>
T* scratch(size_t n, int slot) {
  thread_local std::vector<T> buf[6];
  if (buf[slot].size() < n) buf[slot].resize(n);
  return buf[slot].data();
}

// The column buffers are pixel-major: row l of a tile holds its kk C_in samples ordered (group, tap, channel
// of the group), so that the channel loop of the sampling writes contiguously. The weights are permuted to
// match: wp[co][k][ci] = weight[co][ci][k].
template <class T>
std::vector<T> permute_weight(const ConvGeometry& p, const T* weight) {
  const int64_t cig = p.in_per_group(), kk = p.kernel_h * p.kernel_w;
  std::vector<T> out(size_t(p.out_channels * cig * kk));
  for (int64_t co = 0; co < p.out_channels; ++co)
    for (int64_t c = 0; c < cig; ++c)
      for (int64_t k = 0; k < kk; ++k) out[size_t((co * kk + k) * cig + c)] = weight[(co * cig + c) * kk + k];
  return out;
}

// Sampling data of one tile of output pixels, for every tap, shared by all input channels; arrays are
// [kk][cap] (w: [kk][4][cap]).
template <class T>
struct Tile {
  int64_t p0 = 0, size = 0, cap = 0;
  int32_t* idx = nullptr;  // padded-plane index of the (y0, x0) neighbour
  T* w = nullptr;          // bilinear weights (times the mask when `masked`), 0 outside
  T* lh = nullptr;         // fractional parts and mask (backward only)
  T* lw = nullptr;
  T* m = nullptr;
};

template <class T>
Tile<T> tile_buffers(int64_t kk, int64_t cap, bool backward) {
  Tile<T> t;
  t.cap = cap;
  t.idx = scratch<int32_t>(size_t(kk * cap), 4);
  T* f = scratch<T>(size_t(kk * cap * (backward ? 7 : 4)), 4);
  t.w = f;
  if (backward) {
    t.lh = f + 4 * kk * cap;
    t.lw = f + 5 * kk * cap;
    t.m = f + 6 * kk * cap;
  }
  return t;
}

// Fills the tile's sampling data for pixels [p0, p0 + size) of image n. With `masked` the mask is folded
// into the weights (forward); otherwise lh, lw and m are kept too (backward).
template <class T>
void make_tile(const ConvGeometry& p, const Padded& g, int64_t n, const T* offset, const T* mask, bool masked,
               Tile<T>& t) {
  const int64_t wo = p.out_w, np = p.out_h * wo, kk = p.kernel_h * p.kernel_w, cap = t.cap;
  for (int64_t k = 0; k < kk; ++k) {
    const int64_t dy = (k / p.kernel_w) * p.dil_h - p.pad_h, dx = (k % p.kernel_w) * p.dil_w - p.pad_w;
    const T* oy = offset + (n * 2 * kk + 2 * k) * np + t.p0;
    const T* ox = oy + np;
    const T* mk = mask ? mask + (n * kk + k) * np + t.p0 : nullptr;
    int32_t* idx = t.idx + k * cap;
    T* w = t.w + k * 4 * cap;
    int64_t py = t.p0 / wo, px = t.p0 % wo;
    for (int64_t l = 0; l < t.size; ++l) {
      const T m = mk ? mk[l] : T(1);
      const T y = T(py * p.stride_h + dy) + oy[l], x = T(px * p.stride_w + dx) + ox[l];
      if (++px == wo) {
        px = 0;
        ++py;
      }
      // Each entry is stored once: a zero-fill followed by conditional overwrites is miscompiled by GCC 12's
      // loop distribution at -O3 -march=native.
      T lh = 0, lw = 0, s = 0;
      int32_t at = 0;
      if (y > T(-1) && x > T(-1) && y < T(p.in_h) && x < T(p.in_w)) {
        const T yf = std::floor(y), xf = std::floor(x);
        lh = y - yf;
        lw = x - xf;
        at = int32_t((int64_t(yf) + 2) * g.wp + int64_t(xf) + 2);
        s = masked ? m : T(1);
      }
      idx[l] = at;
      w[l] = (1 - lh) * (1 - lw) * s;
      w[cap + l] = (1 - lh) * lw * s;
      w[2 * cap + l] = lh * (1 - lw) * s;
      w[3 * cap + l] = lh * lw * s;
      if (!masked) {
        t.lh[k * cap + l] = lh;
        t.lw[k * cap + l] = lw;
        t.m[k * cap + l] = m;
      }
    }
  }
}

// col[l ldc + (g kk + k) cig + c] = mask * sample of channel g cig + c at tap k for pixel l. The pixel's
// weights and index stay in registers while the channels are walked (scalar loads beat AVX-512 gathers on
// this machine).
template <class T>
void sample_tile(const ConvGeometry& p, const Padded& g, const T* xp, const Tile<T>& t, T* col) {
  const int64_t kk = p.kernel_h * p.kernel_w, cig = p.in_per_group(), ldc = p.in_channels * kk, cap = t.cap,
                wp = g.wp;
  for (int64_t k = 0; k < kk; ++k)
    for (int64_t l = 0; l < t.size; ++l) {
      const T* w = t.w + k * 4 * cap + l;
      const T w0 = w[0], w1 = w[cap], w2 = w[2 * cap], w3 = w[3 * cap];
      const T* a = xp + t.idx[k * cap + l];
      for (int64_t gr = 0; gr < p.groups; ++gr) {
        T* dst = col + l * ldc + (gr * kk + k) * cig;
        for (int64_t c = 0; c < cig; ++c, a += g.plane)
          dst[c] = (w0 * a[0] + w1 * a[1]) + (w2 * a[wp] + w3 * a[wp + 1]);
      }
    }
}

// The backward sampling pass over a tile. Refills col (mask * samples, when not null); from gcol (same
// layout, when not null) it sums the mask and offset gradients over the channels into acc ([3][kk][cap]:
// mask, y, x) and adds mask * gcol * weight into the four neighbours in gin (a padded image, when not null).
// With S_q = sum over channels of gcol * (neighbour q), the mask gradient is sum_q w_q S_q and the offset
// gradients are m ((1 - lw)(S_2 - S_0) + lw (S_3 - S_1)) and m ((1 - lh)(S_1 - S_0) + lh (S_3 - S_2)).
template <class T>
void sample_tile_backward(const ConvGeometry& p, const Padded& g, const T* xp, const Tile<T>& t,
                          const T* gcol, T* col, T* gin, T* acc) {
  const int64_t kk = p.kernel_h * p.kernel_w, cig = p.in_per_group(), ldc = p.in_channels * kk, cap = t.cap,
                wp = g.wp;
  for (int64_t l = 0; l < t.size; ++l)
    for (int64_t k = 0; k < kk; ++k) {
      const int64_t at = k * cap + l;
      const T* w = t.w + k * 4 * cap + l;
      const T m = t.m[at];
      const T w0 = w[0], w1 = w[cap], w2 = w[2 * cap], w3 = w[3 * cap];
      const T m0 = m * w0, m1 = m * w1, m2 = m * w2, m3 = m * w3;
      const T* a = xp + t.idx[at];
      T* b = gin ? gin + t.idx[at] : nullptr;
      // Two sets of partial sums, so that the channel loop is not bound by the latency of one add chain.
      T s0[2] = {0, 0}, s1[2] = {0, 0}, s2[2] = {0, 0}, s3[2] = {0, 0};
      for (int64_t gr = 0; gr < p.groups; ++gr) {
        const int64_t row = l * ldc + (gr * kk + k) * cig;
        if (!gcol) {
          for (int64_t c = 0; c < cig; ++c, a += g.plane)
            col[row + c] = (m0 * a[0] + m1 * a[1]) + (m2 * a[wp] + m3 * a[wp + 1]);
          continue;
        }
        auto step = [&](int64_t c, int j) {
          const T v0 = a[0], v1 = a[1], v2 = a[wp], v3 = a[wp + 1];
          const T gv = gcol[row + c];
          s0[j] += gv * v0;
          s1[j] += gv * v1;
          s2[j] += gv * v2;
          s3[j] += gv * v3;
          if (col) col[row + c] = (m0 * v0 + m1 * v1) + (m2 * v2 + m3 * v3);
          if (b) {
            b[0] += gv * m0;
            b[1] += gv * m1;
            b[wp] += gv * m2;
            b[wp + 1] += gv * m3;
            b += g.plane;
          }
          a += g.plane;
        };
        int64_t c = 0;
        for (; c + 2 <= cig; c += 2) {
          step(c, 0);
          step(c + 1, 1);
        }
        if (c < cig) step(c, 0);
      }
      const T S0 = s0[0] + s0[1], S1 = s1[0] + s1[1], S2 = s2[0] + s2[1], S3 = s3[0] + s3[1];
      const T lh = t.lh[at], lw = t.lw[at];
      acc[at] = (w0 * S0 + w1 * S1) + (w2 * S2 + w3 * S3);
      acc[kk * cap + at] = (1 - lw) * (S2 - S0) + lw * (S3 - S1);
      acc[2 * kk * cap + at] = (1 - lh) * (S1 - S0) + lh * (S3 - S2);
    }
}

// Threads for `tasks` tiles of `work` multiply-adds each: 1 when small or already inside a parallel region.
int team_size(int64_t tasks, int64_t work) {
  if (omp_in_parallel() || tasks * work < kParallelWork) return 1;
  return int(std::min<int64_t>(omp_get_max_threads(), tasks));
}

}  // namespace

template <class T>
void deform_conv2d_forward(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                           const T* weight, const T* bias, T* output) {
  const int64_t np = p.out_h * p.out_w, kk = p.kernel_h * p.kernel_w, plane = p.in_h * p.in_w;
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kg = cig * kk, ldc = p.in_channels * kk;
  if (p.batch == 0 || np == 0 || p.out_channels == 0) return;
  const Padded g(p);
  const std::vector<T> wperm = permute_weight(p, weight);
  T* xp = scratch<T>(size_t(p.in_channels * g.plane), 2);
  const int64_t tiles = (np + kTileForward - 1) / kTileForward;
  const int nt = team_size(tiles, p.out_channels * kg * kTileForward);
  for (int64_t n = 0; n < p.batch; ++n) {
    pad_image(p, g, input + n * p.in_channels * plane, xp);
#pragma omp parallel num_threads(nt) if (nt > 1)
    {
      T* col = scratch<T>(size_t(ldc * kTileForward), 0);
      Tile<T> tile = tile_buffers<T>(kk, kTileForward, false);
      // Tiles write disjoint outputs and nothing is reduced across them, so any assignment to threads gives
      // the same result: balance dynamically.
#pragma omp for schedule(dynamic, 1)
      for (int64_t ti = 0; ti < tiles; ++ti) {
        tile.p0 = ti * kTileForward;
        tile.size = std::min(kTileForward, np - tile.p0);
        make_tile(p, g, n, offset, mask, true, tile);
        sample_tile(p, g, xp, tile, col);
        GemmParams gp;  // out_g [cog, tile] = wperm_g [cog, kg] x col_g^T
        gp.m = cog;
        gp.n = tile.size;
        gp.k = kg;
        gp.a_row_stride = kg;
        gp.a_col_stride = 1;
        gp.b_row_stride = 1;
        gp.b_col_stride = ldc;
        gp.c_row_stride = np;
        gp.c_col_stride = 1;
        for (int64_t gr = 0; gr < p.groups; ++gr)
          gemm<T>(gp, wperm.data() + gr * cog * kg, col + gr * kg,
                  output + (n * p.out_channels + gr * cog) * np + tile.p0);
        if (bias)
          for (int64_t co = 0; co < p.out_channels; ++co) {
            T* o = output + (n * p.out_channels + co) * np + tile.p0;
            for (int64_t l = 0; l < tile.size; ++l) o[l] += bias[co];
          }
      }
    }
  }
}

template <class T>
void deform_conv2d_backward(const ConvGeometry& p, const T* input, const T* offset, const T* mask,
                            const T* weight, const T* grad_output, T* grad_input, T* grad_offset,
                            T* grad_mask, T* grad_weight, T* grad_bias) {
  const int64_t np = p.out_h * p.out_w, kk = p.kernel_h * p.kernel_w, plane = p.in_h * p.in_w;
  const int64_t cig = p.in_per_group(), cog = p.out_per_group(), kg = cig * kk, ldc = p.in_channels * kk;
  const int64_t wsize = p.out_channels * kg;
  if (grad_bias)
    parallel_for(p.out_channels, kParallelWork / std::max<int64_t>(1, p.batch * np),
                 [&](int64_t begin, int64_t end) {
                   for (int64_t co = begin; co < end; ++co) {
                     double acc = 0;
                     for (int64_t n = 0; n < p.batch; ++n)
                       for (int64_t i = 0; i < np; ++i)
                         acc += grad_output[(n * p.out_channels + co) * np + i];
                     grad_bias[co] = T(acc);
                   }
                 });
  const bool need_gcol = grad_input || grad_offset || grad_mask;
  if (grad_weight) std::fill_n(grad_weight, wsize, T(0));
  if (!need_gcol && !grad_weight) return;
  if (p.batch == 0 || np == 0) {
    if (grad_input) std::fill_n(grad_input, p.batch * p.in_channels * plane, T(0));
    if (grad_offset) std::fill_n(grad_offset, p.batch * 2 * kk * np, T(0));
    if (grad_mask) std::fill_n(grad_mask, p.batch * kk * np, T(0));
    return;
  }
  const Padded g(p);
  const std::vector<T> wperm = permute_weight(p, weight);
  T* xp = scratch<T>(size_t(p.in_channels * g.plane), 2);
  const int64_t cap = kTileBackward, tiles = (np + cap - 1) / cap;
  const int nt = team_size(tiles, p.out_channels * kg * cap * (need_gcol && grad_weight ? 2 : 1));
  // Per-thread partial sums, reduced in thread order: grad_weight (permuted like wperm), and grad_input as
  // padded images.
  std::vector<std::vector<T>> gw_part(grad_weight ? size_t(nt) : 0, std::vector<T>(size_t(wsize)));
  std::vector<T*> gin_part(size_t(nt), nullptr);
  for (int64_t n = 0; n < p.batch; ++n) {
    pad_image(p, g, input + n * p.in_channels * plane, xp);
#pragma omp parallel num_threads(nt) if (nt > 1)
    {
      const int t = omp_get_thread_num(), team = omp_get_num_threads();
      T* col = grad_weight ? scratch<T>(size_t(ldc * cap), 0) : nullptr;
      T* gcol = need_gcol ? scratch<T>(size_t(ldc * cap), 1) : nullptr;
      T* gin = nullptr;
      if (grad_input) {
        gin = scratch<T>(size_t(p.in_channels * g.plane), 3);
        std::fill_n(gin, p.in_channels * g.plane, T(0));
        gin_part[size_t(t)] = gin;
      }
      Tile<T> tile = tile_buffers<T>(kk, cap, true);
      T* acc = scratch<T>(size_t(3 * kk * cap), 5);
      for (int64_t ti = tiles * t / team; ti < tiles * (t + 1) / team; ++ti) {
        tile.p0 = ti * cap;
        tile.size = std::min(cap, np - tile.p0);
        const T* gout = grad_output + n * p.out_channels * np + tile.p0;
        if (need_gcol) {
          GemmParams gp;  // gcol_g [tile, kg] = dY_g^T x wperm_g
          gp.m = tile.size;
          gp.n = kg;
          gp.k = cog;
          gp.a_row_stride = 1;
          gp.a_col_stride = np;
          gp.b_row_stride = kg;
          gp.b_col_stride = 1;
          gp.c_row_stride = ldc;
          gp.c_col_stride = 1;
          for (int64_t gr = 0; gr < p.groups; ++gr)
            gemm<T>(gp, gout + gr * cog * np, wperm.data() + gr * cog * kg, gcol + gr * kg);
        }
        make_tile(p, g, n, offset, mask, false, tile);
        sample_tile_backward(p, g, xp, tile, gcol, col, gin, acc);
        if (need_gcol)
          for (int64_t k = 0; k < kk; ++k)
            for (int64_t l = 0; l < tile.size; ++l) {
              const int64_t at = k * cap + l, pix = tile.p0 + l;
              if (grad_offset) {
                grad_offset[(n * 2 * kk + 2 * k) * np + pix] = acc[kk * cap + at] * tile.m[at];
                grad_offset[(n * 2 * kk + 2 * k + 1) * np + pix] = acc[2 * kk * cap + at] * tile.m[at];
              }
              if (grad_mask) grad_mask[(n * kk + k) * np + pix] = acc[at];
            }
        if (grad_weight) {
          GemmParams gp;  // gw_g [cog, kg] += dY_g [cog, tile] x col_g [tile, kg]
          gp.m = cog;
          gp.n = kg;
          gp.k = tile.size;
          gp.a_row_stride = np;
          gp.a_col_stride = 1;
          gp.b_row_stride = ldc;
          gp.b_col_stride = 1;
          gp.c_row_stride = kg;
          gp.c_col_stride = 1;
          gp.beta = 1.0;
          for (int64_t gr = 0; gr < p.groups; ++gr)
            gemm<T>(gp, gout + gr * cog * np, col + gr * kg, gw_part[size_t(t)].data() + gr * cog * kg);
        }
      }
#pragma omp barrier
      if (grad_input) {  // crop the padded partial images and sum them in thread order
        T* gin_n = grad_input + n * p.in_channels * plane;
        const int64_t rows = p.in_channels * p.in_h;
        for (int64_t r = rows * t / team; r < rows * (t + 1) / team; ++r) {
          const int64_t at = (r / p.in_h) * g.plane + (r % p.in_h + 2) * g.wp + 2;
          T* dst = gin_n + r * p.in_w;
          std::copy(gin_part[0] + at, gin_part[0] + at + p.in_w, dst);
          for (int u = 1; u < team; ++u)
            for (int64_t x = 0; x < p.in_w; ++x) dst[x] += gin_part[size_t(u)][at + x];
        }
      }
    }
  }
  if (grad_weight)
    for (const auto& part : gw_part)
      for (int64_t co = 0; co < p.out_channels; ++co)
        for (int64_t k = 0; k < kk; ++k)
          for (int64_t c = 0; c < cig; ++c)
            grad_weight[(co * cig + c) * kk + k] += part[size_t((co * kk + k) * cig + c)];
}

#define DM_INSTANTIATE(T)                                                                              \
  template void deform_conv2d_forward<T>(const ConvGeometry&, const T*, const T*, const T*, const T*,  \
                                         const T*, T*);                                                \
  template void deform_conv2d_backward<T>(const ConvGeometry&, const T*, const T*, const T*, const T*, \
                                          const T*, T*, T*, T*, T*, T*);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
#undef DM_INSTANTIATE

}  // namespace depthmot::core::kernels
