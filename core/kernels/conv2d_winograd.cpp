// Winograd F(4x4, 3x3): see conv2d_winograd.h for the layouts. The transforms are those of Lavin & Gray
// (interpolation points 0, 1, -1, 2, -2, infinity):
//   B^T = [4 0 -5 0 1 0; 0 -4 -4 1 1 0; 0 4 -4 -1 1 0; 0 -2 -1 2 1 0; 0 2 -1 -2 1 0; 0 4 0 -5 0 1]
//   G   = [1/4 0 0; -1/6 -1/6 -1/6; -1/6 1/6 -1/6; 1/24 1/12 1/6; 1/24 -1/12 1/6; 0 0 1]
//   A^T = [1 1 1 1 1 0; 0 1 -1 2 -2 0; 0 1 1 4 4 0; 0 1 -1 8 -8 1]

#include "core/kernels/conv2d_winograd.h"

#include <algorithm>
#include <array>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include "core/kernels/conv2d_winograd_internal.h"
#include "core/kernels/loops.h"
#include "core/kernels/pooled.h"
#include "core/kernels/sgemm.h"
#include "core/kernels/simd.h"

// GCC 12 reports a false -Wmaybe-uninitialized inside its own AVX-512 intrinsics as inlined from
// conv2d_winograd_internal.h (GCC bug 105593).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

namespace depthmot::core::kernels {

#if defined(__AVX512F__)
namespace {

using namespace winograd;

constexpr int64_t kRows = 6;       // output channels of a GEMM micro-tile (6 x 64 tiles: 24 accumulators)
constexpr int64_t kMaxGroups = 4;  // groups per block
// Output-channel blocks of kRows in the packed weights (the last one zero-padded).
inline int64_t row_blocks(int64_t m) {
  return (m + kRows - 1) / kRows;
}

// o = B^T d.
inline void bt6(const __m512 d[6], __m512 o[6]) {
  const __m512 four = _mm512_set1_ps(4.0f), five = _mm512_set1_ps(5.0f), two = _mm512_set1_ps(2.0f);
  const __m512 a = _mm512_fnmadd_ps(four, d[2], d[4]), b = _mm512_fnmadd_ps(four, d[1], d[3]);
  const __m512 c = _mm512_sub_ps(d[4], d[2]), e = _mm512_mul_ps(two, _mm512_sub_ps(d[3], d[1]));
  o[0] = _mm512_fmadd_ps(four, d[0], _mm512_fnmadd_ps(five, d[2], d[4]));
  o[1] = _mm512_add_ps(a, b);
  o[2] = _mm512_sub_ps(a, b);
  o[3] = _mm512_add_ps(c, e);
  o[4] = _mm512_sub_ps(c, e);
  o[5] = _mm512_fmadd_ps(four, d[1], _mm512_fnmadd_ps(five, d[3], d[5]));
}

// y = A^T m.
inline void at6(const __m512 m[6], __m512 y[4]) {
  const __m512 p = _mm512_add_ps(m[1], m[2]), q = _mm512_sub_ps(m[1], m[2]);
  const __m512 s = _mm512_add_ps(m[3], m[4]), t = _mm512_sub_ps(m[3], m[4]);
  y[0] = _mm512_add_ps(_mm512_add_ps(m[0], p), s);
  y[1] = _mm512_fmadd_ps(_mm512_set1_ps(2.0f), t, q);
  y[2] = _mm512_fmadd_ps(_mm512_set1_ps(4.0f), s, p);
  y[3] = _mm512_add_ps(_mm512_fmadd_ps(_mm512_set1_ps(8.0f), t, q), m[5]);
}

void gemm_tile_n(int nv, int64_t k, const float* u, const float* v, int64_t ldv, float* m, int64_t ldm) {
  switch (nv) {
    case 1:
      return gemm_tile<kRows, 1>(k, u, k, v, ldv, m, ldm, false);
    case 2:
      return gemm_tile<kRows, 2>(k, u, k, v, ldv, m, ldm, false);
    case 3:
      return gemm_tile<kRows, 3>(k, u, k, v, ldv, m, ldm, false);
    default:
      return gemm_tile<kRows, 4>(k, u, k, v, ldv, m, ldm, false);
  }
}

// Where a quad's output goes: offset of its top-left pixel in channel 0, rows and columns inside the image
// (none for quads past the end).
struct QuadOut {
  int64_t off = 0, rows = 0;
  __mmask16 cols = 0;
};

QuadOut quad_out(const WinoConv& w, int64_t q) {
  if (q >= w.quads) return {};
  const Quad qd = quad_at(w, q);
  return {qd.n * w.m * w.out_h * w.out_w + 4 * qd.ty * w.out_w + 16 * qd.qx,
          std::min<int64_t>(4, w.out_h - 4 * qd.ty), simd::lanes(w.out_w - 16 * qd.qx)};
}

// Output channel o of a group with quads qo[0..3], from mm[xi * ldx + lane] (its 36 GEMM results).
void output_transform_group(const WinoConv& w, const QuadOut* qo, const float* mm, int64_t ldx, int64_t o) {
  __m512 t[4][6];  // t[a][l] = (A^T m)[a][l]
  for (int l = 0; l < 6; ++l) {
    __m512 col[6], y[4];
    for (int k = 0; k < 6; ++k) col[k] = _mm512_load_ps(mm + (6 * k + l) * ldx);
    at6(col, y);
    for (int a = 0; a < 4; ++a) t[a][l] = y[a];
  }
  const __m512 bias = _mm512_set1_ps(w.bias ? w.bias[o] : 0.0f), zero = _mm512_setzero_ps();
  float* const out = w.out + o * w.out_h * w.out_w;
  for (int a = 0; a < 4; ++a) {
    __m512 y[4], z[4];
    at6(t[a], y);
    for (int b = 0; b < 4; ++b) {
      y[b] = _mm512_add_ps(y[b], bias);
      if (w.relu) y[b] = _mm512_max_ps(zero, y[b]);  // NaN stays NaN, as torch.relu
    }
    transpose4(y, z);
    for (int i = 0; i < 4; ++i)
      if (a < qo[i].rows) _mm512_mask_storeu_ps(out + qo[i].off + a * w.out_w, qo[i].cols, z[i]);
  }
}

// y = G x (a 3-tap column to its 6 interpolated values).
inline void g3(const __m512 x[3], __m512 y[6]) {
  const __m512 sixth = _mm512_set1_ps(1.0f / 6), s = _mm512_add_ps(x[0], x[2]);
  const __m512 p = _mm512_fmadd_ps(x[0], _mm512_set1_ps(1.0f / 24), _mm512_mul_ps(x[2], sixth));
  const __m512 q = _mm512_mul_ps(x[1], _mm512_set1_ps(1.0f / 12));
  y[0] = _mm512_mul_ps(x[0], _mm512_set1_ps(0.25f));
  y[1] = _mm512_mul_ps(_mm512_add_ps(s, x[1]), _mm512_set1_ps(-1.0f / 6));
  y[2] = _mm512_mul_ps(_mm512_sub_ps(s, x[1]), _mm512_set1_ps(-1.0f / 6));
  y[3] = _mm512_add_ps(p, q);
  y[4] = _mm512_sub_ps(p, q);
  y[5] = x[2];
}

// u[((xi * row_blocks(m) + o / kRows) * kRows + o % kRows) * k + c] = (G w[o][c] G^T)[xi], with
// w[o][c][t] = weight[o][c][t], or, with flip, weight[c][o][8 - t] (the weight of a k -> m conv seen from
// its output side). Rows o >= m are zero. Vectors run along c (16 gathers of the 9 taps).
void transform_weights(const float* weight, int64_t m, int64_t k, bool flip, float* u) {
  const int64_t nb = row_blocks(m), xs = nb * kRows * k;  // xs: stride between positions xi
  const int64_t os = flip ? 9 : 9 * k, cs = flip ? 9 * m : 9;
  parallel_for(nb * kRows, std::max<int64_t>(1, 2048 / k), [&](int64_t begin, int64_t end) {
    const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    for (int64_t o = begin; o < end; ++o) {
      float* dst = u + o * k;
      if (o >= m) {
        for (int64_t xi = 0; xi < 36; ++xi) std::fill_n(dst + xi * xs, k, 0.0f);
        continue;
      }
      for (int64_t c0 = 0; c0 < k; c0 += 16) {
        const __mmask16 mask = simd::lanes(k - c0);
        const __m512i idx = _mm512_mullo_epi32(lane, _mm512_set1_epi32(int(cs)));
        const float* base = weight + o * os + c0 * cs;
        __m512 g[9], tmp[6][3];
        for (int t = 0; t < 9; ++t)
          g[t] = _mm512_mask_i32gather_ps(
              _mm512_setzero_ps(), mask, _mm512_add_epi32(idx, _mm512_set1_epi32(flip ? 8 - t : t)), base, 4);
        for (int j = 0; j < 3; ++j) {  // columns of the kernel
          const __m512 x[3] = {g[j], g[3 + j], g[6 + j]};
          __m512 y[6];
          g3(x, y);
          for (int a = 0; a < 6; ++a) tmp[a][j] = y[a];
        }
        for (int a = 0; a < 6; ++a) {
          __m512 y[6];
          g3(tmp[a], y);
          for (int b = 0; b < 6; ++b) _mm512_mask_storeu_ps(dst + (6 * a + b) * xs + c0, mask, y[b]);
        }
      }
    }
  });
}

size_t transformed_weight_floats(int64_t m, int64_t k) {
  return size_t(36 * row_blocks(m) * kRows * k);
}

// Runs one correlation: work items (block of groups, chunk of output-channel row blocks), split over the
// threads in contiguous runs; a thread transforms a block's input once for its consecutive items.
void run(WinoConv w) {
  set_tiling(w);
  const int64_t groups = (w.quads + 3) / 4, k = w.channels;
  const int64_t gpb = std::min(kMaxGroups, groups), slots = gpb * kLanes;
  const int64_t blocks = (groups + gpb - 1) / gpb, nb = row_blocks(w.m);
  const int64_t chunk = std::min<int64_t>(nb, 4);  // row blocks per chunk
  const int64_t chunks = (nb + chunk - 1) / chunk;
  const int64_t ldv = slots, v_xi = k * slots + kPad;
  const int64_t ldm = slots, m_xi = chunk * kRows * slots + kPad;
  parallel_for(blocks * chunks, 1, [&](int64_t begin, int64_t end) {
    static thread_local Scratch v_buf, m_buf;
    float* v = v_buf.get(size_t(36 * v_xi));
    float* mb = m_buf.get(size_t(36 * m_xi));
    int64_t have = -1;
    QuadOut qo[4 * kMaxGroups];
    for (int64_t item = begin; item < end; ++item) {
      const int64_t blk = item / chunks, ch = item % chunks;
      const int64_t g0 = blk * gpb, ng = std::min(gpb, groups - g0);
      if (have != blk) {
        for (int64_t g = 0; g < ng; ++g)
          input_transform_group(w, 4 * (g0 + g), 0, k, v + g * kLanes, ldv, v_xi);
        for (int64_t i = 0; i < 4 * ng; ++i) qo[i] = quad_out(w, 4 * g0 + i);
        have = blk;
      }
      const int64_t rb0 = ch * chunk, nrb = std::min(chunk, nb - rb0);
      for (int64_t xi = 0; xi < 36; ++xi)
        for (int64_t rb = 0; rb < nrb; ++rb)
          gemm_tile_n(int(ng), k, w.u + ((xi * nb + rb0 + rb) * k) * kRows, v + xi * v_xi, ldv,
                      mb + xi * m_xi + rb * kRows * ldm, ldm);
      const int64_t o_end = std::min(w.m, (rb0 + nrb) * kRows);
      for (int64_t o = rb0 * kRows; o < o_end; ++o)
        for (int64_t g = 0; g < ng; ++g)
          output_transform_group(w, qo + 4 * g, mb + (o - rb0 * kRows) * ldm + g * kLanes, m_xi, o);
    }
  });
}

// The speed rule, for a correlation with k reduction channels producing a batch of h x w images. From
// measurements against the direct kernels (1 thread, Zen 5; the uncached weight transform included):
// below one full block of 64 tile slots the weight transform (36 k m floats) is not amortised, below
// 6 pixels per slot (small or narrow images: quads of 4 tiles pad each tile row) the saved products do
// not pay for the transforms, and below 8 reduction channels neither do they (4 -> 16: 1.15x).
bool faster(int64_t batch, int64_t h, int64_t w, int64_t k) {
  const int64_t quads = batch * ((h + 3) / 4) * (((w + 3) / 4 + 3) / 4);
  const int64_t slots = (quads + 3) / 4 * kLanes;
  return slots >= 64 && batch * h * w >= 6 * slots && k >= 8;
}

}  // namespace

void winograd::input_transform_group(const WinoConv& w, int64_t q0, int64_t c_begin, int64_t c_end, float* v,
                                     int64_t ldv, int64_t ldx) {
  const int64_t plane = w.src_h * w.src_w;
  int64_t off[4];
  unsigned rows_in[4];  // bit r: window row r inside the image
  __mmask16 m0[4], m1[4];
  for (int i = 0; i < 4; ++i) {
    off[i] = 0;
    rows_in[i] = 0;
    m0[i] = m1[i] = 0;
    if (q0 + i >= w.quads) continue;
    const Quad qd = quad_at(w, q0 + i);
    const int64_t y0 = 4 * qd.ty - w.pad_h, x0 = 16 * qd.qx - w.pad_w;
    off[i] = qd.n * w.channels * plane + y0 * w.src_w + x0;
    for (int r = 0; r < 6; ++r) rows_in[i] |= unsigned(y0 + r >= 0 && y0 + r < w.src_h) << r;
    m0[i] = lane_range(-x0, w.src_w - x0);
    m1[i] = lane_range(-x0 - 4, w.src_w - x0 - 4);
  }
  alignas(64) float h[36 * kLanes];  // h[r][l]: row r of the window after the horizontal transform
  for (int64_t c = c_begin; c < c_end; ++c) {
    const float* s = w.src + c * plane;
    // The windows of a channel a few planes on: the loads jump a plane per channel, which the hardware
    // prefetchers do not follow (the loads' cache misses measured 2/3 of the transform's time).
    if (c + kPrefetch < w.channels)
      for (int i = 0; i < 4; ++i)
        for (int r = 0; r < 6; ++r)
          if (rows_in[i] >> r & 1) {
            const char* p = reinterpret_cast<const char*>(s + kPrefetch * plane + off[i] + r * w.src_w);
            _mm_prefetch(p, _MM_HINT_T0);
            _mm_prefetch(p + 76, _MM_HINT_T0);
          }
    for (int r = 0; r < 6; ++r) {
      __m512 z[4], zs[4], d[6];
      for (int i = 0; i < 4; ++i) {
        if (rows_in[i] >> r & 1) {
          const float* p = s + off[i] + r * w.src_w;
          z[i] = _mm512_maskz_loadu_ps(m0[i], p);
          zs[i] = _mm512_maskz_loadu_ps(m1[i], p + 4);
        } else {
          z[i] = zs[i] = _mm512_setzero_ps();
        }
      }
      transpose4(z, d);
      // Columns 4 and 5 of tile j are columns 0 and 1 of the window 4 columns on.
      const __m512 s0 = _mm512_unpacklo_ps(zs[0], zs[1]), s2 = _mm512_unpacklo_ps(zs[2], zs[3]);
      d[4] = pd_lo(s0, s2);
      d[5] = pd_hi(s0, s2);
      __m512 o[6];
      bt6(d, o);
      for (int l = 0; l < 6; ++l) _mm512_store_ps(h + (r * 6 + l) * kLanes, o[l]);
    }
    for (int l = 0; l < 6; ++l) {
      __m512 d[6], o[6];
      for (int r = 0; r < 6; ++r) d[r] = _mm512_load_ps(h + (r * 6 + l) * kLanes);
      bt6(d, o);
      for (int k = 0; k < 6; ++k) _mm512_store_ps(v + (6 * k + l) * ldx + (c - c_begin) * ldv, o[k]);
    }
  }
}

bool conv2d_winograd_forward_applicable(const ConvGeometry& p) {
  return geometry_ok(p) && faster(p.batch, p.out_h, p.out_w, p.in_channels);
}

void conv2d_winograd_forward(const ConvGeometry& p, const float* input, const float* weight,
                             const float* bias, float* out, bool relu) {
  // The weights are transformed on every call: it costs little beside the convolution, and keeping them
  // for inference would hold 36 / 9 of the weights (~250 MB for DLA-34).
  Pooled<float> u(transformed_weight_floats(p.out_channels, p.in_channels));
  transform_weights(weight, p.out_channels, p.in_channels, false, u.data());
  WinoConv w = forward_correlation(p, input);
  w.u = u.data();
  w.bias = bias;
  w.relu = relu;
  w.out = out;
  run(w);
}

bool conv2d_winograd_backward_input_applicable(const ConvGeometry& p) {
  return geometry_ok(p) && faster(p.batch, p.in_h, p.in_w, p.out_channels);
}

void conv2d_winograd_backward_input(const ConvGeometry& p, const float* grad_out, const float* weight,
                                    float* grad_input) {
  Pooled<float> u(transformed_weight_floats(p.in_channels, p.out_channels));
  transform_weights(weight, p.in_channels, p.out_channels, true, u.data());
  WinoConv w = backward_input_correlation(p, grad_out);
  w.u = u.data();
  w.out = grad_input;
  run(w);
}

#else  // no AVX-512: never applicable

bool conv2d_winograd_forward_applicable(const ConvGeometry&) {
  return false;
}
void conv2d_winograd_forward(const ConvGeometry&, const float*, const float*, const float*, float*, bool) {}
bool conv2d_winograd_backward_input_applicable(const ConvGeometry&) {
  return false;
}
void conv2d_winograd_backward_input(const ConvGeometry&, const float*, const float*, float*) {}

#endif

}  // namespace depthmot::core::kernels
