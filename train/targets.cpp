#include "train/targets.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <iostream>
#include <stdexcept>
#include <string>

#include "core/ops/shape_ops.h"
#include "core/shape.h"

// GCC contracts a * b + c into an FMA by default in C++ (even with -std=c++20), which changes the last bit
// of gaussian_radius (and so, at integer boundaries, the radius) compared with numpy.
#if defined(__clang__)
#pragma clang fp contract(off)  // clang contracts within an expression by default, and has no GCC optimize
#else
#pragma GCC optimize("fp-contract=off")
#endif

namespace depthmot::train {

double gaussian_radius(double height, double width, double min_overlap) {
  // Written in CenterNet's operation order so the doubles match numpy's bit for bit.
  const double a1 = 1;
  const double b1 = height + width;
  const double c1 = width * height * (1 - min_overlap) / (1 + min_overlap);
  const double r1 = (b1 + std::sqrt(b1 * b1 - 4 * a1 * c1)) / 2;
  const double a2 = 4;
  const double b2 = 2 * (height + width);
  const double c2 = (1 - min_overlap) * width * height;
  const double r2 = (b2 + std::sqrt(b2 * b2 - 4 * a2 * c2)) / 2;
  const double a3 = 4 * min_overlap;
  const double b3 = -2 * min_overlap * (height + width);
  const double c3 = (min_overlap - 1) * width * height;
  const double r3 = (b3 + std::sqrt(b3 * b3 - 4 * a3 * c3)) / 2;
  return std::min(std::min(r1, r2), r3);
}

std::vector<double> gaussian2d(int64_t size, double sigma) {
  if (size < 1) throw std::invalid_argument("[gaussian2d] expected size >= 1, got " + std::to_string(size));
  const double m = (double(size) - 1.0) / 2.0;
  std::vector<double> g(size_t(size * size));
  double peak = 0;
  for (int64_t i = 0; i < size; ++i) {
    const double y = -m + double(i);
    for (int64_t j = 0; j < size; ++j) {
      const double x = -m + double(j);
      const double v = std::exp(-(x * x + y * y) / (2 * sigma * sigma));
      g[size_t(i * size + j)] = v;
      peak = std::max(peak, v);
    }
  }
  for (double& v : g)
    if (v < DBL_EPSILON * peak) v = 0;
  return g;
}

void draw_umich_gaussian(const core::Tensor& heatmap, int64_t center_x, int64_t center_y, int64_t radius) {
  if (heatmap.dim() != 2 || heatmap.dtype() != core::DType::Float32 || !heatmap.is_contiguous())
    throw std::invalid_argument("[draw_umich_gaussian] expected a contiguous Float32 [H, W] heatmap, got " +
                                std::string(core::dtype_name(heatmap.dtype())) + " " +
                                core::shape_str(heatmap.sizes()));
  if (radius < 0)
    throw std::invalid_argument("[draw_umich_gaussian] expected radius >= 0, got " + std::to_string(radius));
  const int64_t diameter = 2 * radius + 1;
  const std::vector<double> g = gaussian2d(diameter, double(diameter) / 6);
  const int64_t height = heatmap.size(0), width = heatmap.size(1);
  const int64_t x = center_x, y = center_y;
  // Python slicing: the bounds below may go negative for centers off the map, which then draws nothing
  // (CenterNet only calls this with clipped centers).
  const int64_t left = std::min(x, radius), right = std::min(width - x, radius + 1);
  const int64_t top = std::min(y, radius), bottom = std::min(height - y, radius + 1);
  if (left + right <= 0 || top + bottom <= 0 || x - left < 0 || y - top < 0) return;
  float* hm = heatmap.data<float>();
  for (int64_t dy = -top; dy < bottom; ++dy) {
    for (int64_t dx = -left; dx < right; ++dx) {
      float& cell = hm[(y + dy) * width + (x + dx)];
      const double v = g[size_t((radius + dy) * diameter + (radius + dx))];
      cell = float(std::max(double(cell), v));
    }
  }
}

DetTargets build_targets(const std::vector<TargetBox>& boxes, int64_t num_classes, int64_t out_h,
                         int64_t out_w, int64_t max_objs, bool ltrb, bool warn) {
  if (num_classes < 1 || out_h < 1 || out_w < 1 || max_objs < 0)
    throw std::invalid_argument(
        "[build_targets] expected num_classes, out_h, out_w >= 1 and max_objs >= 0, got " +
        std::to_string(num_classes) + ", " + std::to_string(out_h) + ", " + std::to_string(out_w) + ", " +
        std::to_string(max_objs));
  DetTargets t;
  t.hm = core::zeros({num_classes, out_h, out_w}, core::DType::Float32);
  t.ind = core::zeros({max_objs}, core::DType::Int64);
  t.reg_mask = core::zeros({max_objs}, core::DType::Float32);
  t.wh = core::zeros({max_objs, ltrb ? 4 : 2}, core::DType::Float32);
  t.reg = core::zeros({max_objs, 2}, core::DType::Float32);
  t.ids = core::zeros({max_objs}, core::DType::Int64);
  const int64_t n = int64_t(boxes.size());
  const int64_t used = std::min(n, max_objs);
  t.dropped = n - used;
  if (t.dropped > 0 && warn)
    std::cerr << "[build_targets] warning: " << n << " boxes but max_objs = " << max_objs << ", dropped "
              << t.dropped << "\n";

  auto* ind = t.ind.data<int64_t>();
  auto* mask = t.reg_mask.data<float>();
  auto* wh = t.wh.data<float>();
  auto* reg = t.reg.data<float>();
  auto* ids = t.ids.data<int64_t>();
  for (int64_t k = 0; k < used; ++k) {
    const TargetBox& b = boxes[size_t(k)];
    if (b.cls < 0 || b.cls >= num_classes)
      throw std::invalid_argument("[build_targets] expected box classes in [0, " +
                                  std::to_string(num_classes) + "), got " + std::to_string(b.cls) +
                                  " for box " + std::to_string(k));
    // numpy: a float32 scalar divided by a Python float is float64, stored back into the float32 array.
    const float x1 = float(double(b.cx) - double(b.w) / 2.0);
    const float y1 = float(double(b.cy) - double(b.h) / 2.0);
    const float x2 = x1 + b.w;
    const float y2 = y1 + b.h;
    const float cx = std::clamp(b.cx, 0.0f, float(out_w - 1));
    const float cy = std::clamp(b.cy, 0.0f, float(out_h - 1));
    if (!(b.h > 0 && b.w > 0)) continue;
    const double r = gaussian_radius(std::ceil(double(b.h)), std::ceil(double(b.w)));
    const int64_t radius = std::max<int64_t>(0, int64_t(r));
    const auto ix = int64_t(int32_t(cx)), iy = int64_t(int32_t(cy));
    draw_umich_gaussian(t.hm.select(0, b.cls), ix, iy, radius);
    if (ltrb) {
      wh[k * 4 + 0] = cx - x1;
      wh[k * 4 + 1] = cy - y1;
      wh[k * 4 + 2] = x2 - cx;
      wh[k * 4 + 3] = y2 - cy;
    } else {
      wh[k * 2 + 0] = b.w;
      wh[k * 2 + 1] = b.h;
    }
    ind[k] = iy * out_w + ix;
    reg[k * 2 + 0] = float(double(cx) - double(ix));
    reg[k * 2 + 1] = float(double(cy) - double(iy));
    mask[k] = 1;
    ids[k] = b.id;
  }
  return t;
}

DetBatch collate_targets(const std::vector<DetTargets>& images) {
  if (images.empty()) throw std::invalid_argument("[collate_targets] expected at least one image, got none");
  const DetTargets& first = images.front();
  std::vector<core::Tensor> hm, mask, ind, wh, reg, ids;
  for (size_t i = 0; i < images.size(); ++i) {
    const DetTargets& t = images[i];
    if (t.hm.sizes() != first.hm.sizes() || t.wh.sizes() != first.wh.sizes())
      throw std::invalid_argument("[collate_targets] expected hm " + core::shape_str(first.hm.sizes()) +
                                  " and wh " + core::shape_str(first.wh.sizes()) + " for every image, got " +
                                  core::shape_str(t.hm.sizes()) + " and " + core::shape_str(t.wh.sizes()) +
                                  " for image " + std::to_string(i));
    hm.push_back(t.hm);
    mask.push_back(t.reg_mask);
    ind.push_back(t.ind);
    wh.push_back(t.wh);
    reg.push_back(t.reg);
    ids.push_back(t.ids);
  }
  DetBatch batch;
  batch.hm = core::stack(hm);
  batch.reg_mask = core::stack(mask);
  batch.ind = core::stack(ind);
  batch.wh = core::stack(wh);
  batch.reg = core::stack(reg);
  batch.ids = core::stack(ids);
  return batch;
}

}  // namespace depthmot::train
