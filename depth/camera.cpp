#include "depth/camera.h"

#include <stdexcept>
#include <string>

#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/shape_ops.h"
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

}  // namespace depthmot::depth
