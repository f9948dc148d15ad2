#include "depth/camera.h"

#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/autograd/node.h"
#include "core/kernels/loops.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/shape_ops.h"
#include "core/profiler.h"
#include "core/shape.h"

namespace depthmot::depth {

namespace {

// Accepts [4, 4] or [B, 4, 4]; returns [B, 4, 4] (a broadcast view for the shared case).
Tensor batched_4x4(const Tensor& m, int64_t batch, const char* op, const char* what) {
  const bool ok =
      (m.dim() == 2 || (m.dim() == 3 && m.size(0) == batch)) && m.size(-1) == 4 && m.size(-2) == 4;
  if (!ok)
    throw std::invalid_argument(std::string("[") + op + "] expected " + what + " [" + std::to_string(batch) +
                                ", 4, 4] or [4, 4], got " + core::shape_str(m.sizes()));
  return m.dim() == 2 ? m.unsqueeze(0).expand({batch, 4, 4}) : m;
}

}  // namespace

Intrinsics kitti_intrinsics(int64_t width, int64_t height, core::DType dtype) {
  if (width < 1 || height < 1)
    throw std::invalid_argument("[kitti_intrinsics] expected a positive size, got " + std::to_string(width) +
                                "x" + std::to_string(height));
  const double fx = 0.58 * double(width), fy = 1.92 * double(height);
  const double cx = 0.5 * double(width), cy = 0.5 * double(height);
  Intrinsics r;
  r.K = core::zeros({4, 4}, dtype);
  r.inv_K = core::zeros({4, 4}, dtype);
  r.K.set({0, 0}, fx);
  r.K.set({0, 2}, cx);
  r.K.set({1, 1}, fy);
  r.K.set({1, 2}, cy);
  r.K.set({2, 2}, 1.0);
  r.K.set({3, 3}, 1.0);
  r.inv_K.set({0, 0}, 1.0 / fx);
  r.inv_K.set({0, 2}, -cx / fx);
  r.inv_K.set({1, 1}, 1.0 / fy);
  r.inv_K.set({1, 2}, -cy / fy);
  r.inv_K.set({2, 2}, 1.0);
  r.inv_K.set({3, 3}, 1.0);
  return r;
}

Tensor backproject(const Tensor& depth, const Tensor& inv_K) {
  if (depth.dim() != 4 || depth.size(1) != 1)
    throw std::invalid_argument("[backproject] expected depth [B, 1, H, W], got " +
                                core::shape_str(depth.sizes()));
  const int64_t b = depth.size(0), h = depth.size(2), w = depth.size(3);
  const Tensor ik = batched_4x4(inv_K, b, "backproject", "inv_K");
  // Homogeneous pixel grid [3, H * W]: row 0 = x (column), row 1 = y (row), row 2 = 1.
  const Tensor pix = core::empty({3, h * w}, depth.dtype());
  core::dispatch_floating(depth.dtype(), "backproject", [&](auto tag) {
    using T = decltype(tag);
    T* d = pix.data<T>();
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x) {
        d[y * w + x] = T(x);
        d[h * w + y * w + x] = T(y);
        d[2 * h * w + y * w + x] = T(1);
      }
  });
  const Tensor rays = core::matmul(ik.narrow(1, 0, 3).narrow(2, 0, 3), pix);  // [B, 3, HW]
  const Tensor cam = depth.reshape({b, 1, h * w}) * rays;
  return core::cat({cam, core::ones({b, 1, h * w}, depth.dtype())}, 1);
}

Tensor project(const Tensor& points, const Tensor& K, const Tensor& T, int64_t height, int64_t width) {
  if (points.dim() != 3 || points.size(1) != 4 || points.size(2) != height * width || height < 2 || width < 2)
    throw std::invalid_argument("[project] expected points [B, 4, " + std::to_string(height * width) +
                                "] for a " + std::to_string(height) + "x" + std::to_string(width) +
                                " image (both >= 2), got " + core::shape_str(points.sizes()));
  const int64_t b = points.size(0);
  const Tensor P = core::matmul(batched_4x4(K, b, "project", "K"), batched_4x4(T, b, "project", "T"));
  const Tensor cam = core::matmul(P.narrow(1, 0, 3), points);  // [B, 3, N]
  const Tensor pix = cam.narrow(1, 0, 2) / (cam.narrow(1, 2, 1) + 1e-7);
  const Tensor px = (pix.narrow(1, 0, 1) / double(width - 1) - 0.5) * 2.0;
  const Tensor py = (pix.narrow(1, 1, 1) / double(height - 1) - 0.5) * 2.0;
  // [B, 2, N] -> [B, H, W, 2]
  return core::cat({px, py}, 1).reshape({b, 2, height, width}).permute({0, 2, 3, 1}).contiguous();
}

namespace {

// Per-pixel reprojection of pixel (u, v) at depth d: ray = M [u, v, 1], X = d ray, cam = P [X; 1] with
// M = inv_K[:3, :3], P = (K T)[:3]; pix = cam[:2] / (cam[2] + 1e-7), normalised as monodepth2 does.
template <class T>
struct Reprojected {
  T ray[3], x[3], cam[3], z;
};

template <class T>
inline Reprojected<T> reproject_pixel(const T* m, const T* pm, T u, T v, T d) {
  Reprojected<T> r;
  for (int i = 0; i < 3; ++i) r.ray[i] = m[3 * i] * u + m[3 * i + 1] * v + m[3 * i + 2];
  for (int i = 0; i < 3; ++i) r.x[i] = d * r.ray[i];
  for (int i = 0; i < 3; ++i)
    r.cam[i] = pm[4 * i] * r.x[0] + pm[4 * i + 1] * r.x[1] + pm[4 * i + 2] * r.x[2] + pm[4 * i + 3];
  r.z = r.cam[2] + T(1e-7);
  return r;
}

struct ReprojectParams {
  int64_t b = 0, h = 0, w = 0;
};

template <class T>
void reproject_forward(const ReprojectParams& p, const T* depth, const T* m, const T* pm, T* grid) {
  const T sx = T(2) / T(p.w - 1), sy = T(2) / T(p.h - 1);
  core::kernels::parallel_for(p.b * p.h, std::max<int64_t>(1, 4096 / p.w), [&](int64_t r0, int64_t r1) {
    for (int64_t row = r0; row < r1; ++row) {
      const int64_t n = row / p.h;
      const T v = T(row % p.h);
      const T* d = depth + row * p.w;
      T* g = grid + row * p.w * 2;
      for (int64_t j = 0; j < p.w; ++j) {
        const Reprojected<T> r = reproject_pixel(m + 9 * n, pm + 12 * n, T(j), v, d[j]);
        g[2 * j] = (r.cam[0] / r.z) * sx - T(1);
        g[2 * j + 1] = (r.cam[1] / r.z) * sy - T(1);
      }
    }
  });
}

// sum_j a[j] b[j] in double, in 16 lanes (element j feeds lane j % 16) so that the loop vectorises.
template <class T>
double dot_lanes(const T* __restrict a, const T* __restrict b, int64_t n) {
  constexpr int64_t kLanes = 16;
  double lanes[kLanes] = {};
  int64_t i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int64_t j = 0; j < kLanes; ++j) lanes[j] += double(a[i + j]) * double(b[i + j]);
  for (int64_t j = 0; i + j < n; ++j) lanes[j] += double(a[i + j]) * double(b[i + j]);
  double s = 0;
  for (double l : lanes) s += l;
  return s;
}

// One row's per-pixel gradient terms: dcam = d loss / d cam, the point x = d ray, and e = d loss / d x
// scaled by depth (the factor of M's gradient), and the depth gradient. Every output has its own restrict
// pointer: offsets into one buffer would need more runtime alias checks than GCC makes, and it would not
// vectorise the loop.
template <class T>
void reproject_backward_row(int64_t w, T v, const T* __restrict cols, const T* __restrict gg,
                            const T* __restrict d, const T* __restrict m, const T* __restrict pm, T sx, T sy,
                            T* __restrict dc0, T* __restrict dc1, T* __restrict dc2, T* __restrict x0,
                            T* __restrict x1, T* __restrict x2, T* __restrict e0, T* __restrict e1,
                            T* __restrict e2, T* __restrict g_depth) {
  for (int64_t j = 0; j < w; ++j) {
    const T u = cols[j], dj = d[j];
    const T r0 = m[0] * u + m[1] * v + m[2], r1 = m[3] * u + m[4] * v + m[5], r2 = m[6] * u + m[7] * v + m[8];
    const T p0 = dj * r0, p1 = dj * r1, p2 = dj * r2;
    const T c0 = pm[0] * p0 + pm[1] * p1 + pm[2] * p2 + pm[3];
    const T c1 = pm[4] * p0 + pm[5] * p1 + pm[6] * p2 + pm[7];
    const T z = pm[8] * p0 + pm[9] * p1 + pm[10] * p2 + pm[11] + T(1e-7);
    const T dpx = gg[2 * j] * sx, dpy = gg[2 * j + 1] * sy;
    const T a0 = dpx / z, a1 = dpy / z, a2 = -(dpx * c0 + dpy * c1) / (z * z);
    const T q0 = pm[0] * a0 + pm[4] * a1 + pm[8] * a2;
    const T q1 = pm[1] * a0 + pm[5] * a1 + pm[9] * a2;
    const T q2 = pm[2] * a0 + pm[6] * a1 + pm[10] * a2;
    dc0[j] = a0, dc1[j] = a1, dc2[j] = a2;
    x0[j] = p0, x1[j] = p1, x2[j] = p2;
    e0[j] = dj * q0, e1[j] = dj * q1, e2[j] = dj * q2;
    g_depth[j] = q0 * r0 + q1 * r1 + q2 * r2;
  }
}

// Gradients for depth (or null), M [B, 3, 3] and P [B, 3, 4] (or null), from grad_grid [B, H, W, 2].
template <class T>
void reproject_backward(const ReprojectParams& p, const T* gg, const T* depth, const T* m, const T* pm,
                        T* g_depth, T* g_m, T* g_p) {
  const T sx = T(2) / T(p.w - 1), sy = T(2) / T(p.h - 1);
  constexpr int kSums = 21;  // 9 of M, then 12 of P
  std::vector<double> rows(size_t(p.b * p.h * kSums), 0.0);
  std::vector<T> cols(size_t(p.w)), ones(size_t(p.w), T(1));
  for (int64_t j = 0; j < p.w; ++j) cols[size_t(j)] = T(j);
  core::kernels::parallel_for(p.b * p.h, std::max<int64_t>(1, 1024 / p.w), [&](int64_t r0, int64_t r1) {
    std::vector<T> buf(size_t(10 * p.w));  // 9 rows of terms, 1 for an unwanted depth gradient
    for (int64_t row = r0; row < r1; ++row) {
      const int64_t n = row / p.h;
      const T v = T(row % p.h);
      T* b = buf.data();
      const int64_t w = p.w;
      reproject_backward_row(w, v, cols.data(), gg + row * w * 2, depth + row * w, m + 9 * n, pm + 12 * n, sx,
                             sy, b, b + w, b + 2 * w, b + 3 * w, b + 4 * w, b + 5 * w, b + 6 * w, b + 7 * w,
                             b + 8 * w, g_depth ? g_depth + row * w : b + 9 * w);
      const T* dcam[3] = {buf.data(), buf.data() + p.w, buf.data() + 2 * p.w};
      const T* xh[4] = {buf.data() + 3 * p.w, buf.data() + 4 * p.w, buf.data() + 5 * p.w, ones.data()};
      const T* e[3] = {buf.data() + 6 * p.w, buf.data() + 7 * p.w, buf.data() + 8 * p.w};
      double* acc = rows.data() + row * kSums;
      // d M[i][k] = sum_j e_i (u, v, 1)_k;  d P[i][k] = sum_j dcam_i [x; 1]_k
      for (int i = 0; i < 3; ++i) {
        const double su = dot_lanes(e[i], cols.data(), p.w), s1 = dot_lanes(e[i], ones.data(), p.w);
        acc[3 * i] = su;
        acc[3 * i + 1] = s1 * double(v);
        acc[3 * i + 2] = s1;
        for (int k = 0; k < 4; ++k) acc[9 + 4 * i + k] = dot_lanes(dcam[i], xh[k], p.w);
      }
    }
  });
  for (int64_t n = 0; n < p.b; ++n) {
    double sums[kSums] = {};
    for (int64_t i = 0; i < p.h; ++i)
      for (int k = 0; k < kSums; ++k) sums[k] += rows[size_t((n * p.h + i) * kSums + k)];
    if (g_m)
      for (int k = 0; k < 9; ++k) g_m[9 * n + k] = T(sums[k]);
    if (g_p)
      for (int k = 0; k < 12; ++k) g_p[12 * n + k] = T(sums[9 + k]);
  }
}

}  // namespace

Tensor reproject(const Tensor& depth, const Tensor& inv_K, const Tensor& K, const Tensor& T) {
  DM_PROFILE_OP("reproject");
  if (depth.dim() != 4 || depth.size(1) != 1 || depth.size(2) < 2 || depth.size(3) < 2 ||
      !core::is_floating(depth.dtype()))
    throw std::invalid_argument("[reproject] expected a floating depth [B, 1, H, W] with H, W >= 2, got " +
                                core::shape_str(depth.sizes()));
  ReprojectParams p{depth.size(0), depth.size(2), depth.size(3)};
  const Tensor m = batched_4x4(inv_K, p.b, "reproject", "inv_K").narrow(1, 0, 3).narrow(2, 0, 3).contiguous();
  const Tensor P = core::matmul(batched_4x4(K, p.b, "reproject", "K"), batched_4x4(T, p.b, "reproject", "T"))
                       .narrow(1, 0, 3)
                       .contiguous();
  if (m.dtype() != depth.dtype() || P.dtype() != depth.dtype())
    throw std::invalid_argument("[reproject] expected depth, inv_K, K and T of one dtype, got " +
                                std::string(core::dtype_name(depth.dtype())) + ", " +
                                core::dtype_name(m.dtype()) + " and " + core::dtype_name(P.dtype()));
  const Tensor d = depth.contiguous();
  Tensor grid = core::empty({p.b, p.h, p.w, 2}, depth.dtype());
  core::dispatch_floating(depth.dtype(), "reproject", [&](auto tag) {
    using V = decltype(tag);
    reproject_forward<V>(p, d.data<V>(), m.data<V>(), P.data<V>(), grid.data<V>());
  });
  const bool need_depth = depth.requires_grad(), need_m = m.requires_grad(), need_p = P.requires_grad();
  return core::record("reproject", grid, {depth, m, P},
                      [p, dd = core::save(d), md = core::save(m), pd = core::save(P), need_depth, need_m,
                       need_p](const Tensor& g) {
                        const Tensor gc = g.contiguous();
                        const Tensor &dv = dd.get(), &mv = md.get(), &pv = pd.get();
                        Tensor gd = need_depth ? core::empty(dv.sizes(), dv.dtype()) : Tensor();
                        Tensor gm = need_m ? core::empty(mv.sizes(), mv.dtype()) : Tensor();
                        Tensor gp = need_p ? core::empty(pv.sizes(), pv.dtype()) : Tensor();
                        core::dispatch_floating(dv.dtype(), "reproject_backward", [&](auto tag) {
                          using V = decltype(tag);
                          reproject_backward<V>(p, gc.data<V>(), dv.data<V>(), mv.data<V>(), pv.data<V>(),
                                                need_depth ? gd.data<V>() : nullptr,
                                                need_m ? gm.data<V>() : nullptr,
                                                need_p ? gp.data<V>() : nullptr);
                        });
                        return std::vector<Tensor>{gd, gm, gp};
                      });
}

}  // namespace depthmot::depth
