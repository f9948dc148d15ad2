#include "depth/geometry.h"

#include <cmath>
#include <stdexcept>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/map.h"
#include "core/ops/reduce.h"
#include "core/ops/shape_ops.h"
#include "core/shape.h"

namespace depthmot::depth {

Tensor sin(const Tensor& x) {
  Tensor out = core::detail::map1("sin", x, [](auto v) { return decltype(v)(std::sin(v)); });
  return core::record("sin", out, {x}, [xd = core::save(x)](const Tensor& g) {
    return std::vector<Tensor>{g * depth::cos(xd)};
  });
}

Tensor cos(const Tensor& x) {
  Tensor out = core::detail::map1("cos", x, [](auto v) { return decltype(v)(std::cos(v)); });
  return core::record("cos", out, {x}, [xd = core::save(x)](const Tensor& g) {
    return std::vector<Tensor>{-(g * depth::sin(xd))};
  });
}

namespace {

void check_vec3(const Tensor& t, const char* op, const char* what) {
  if (t.dim() != 3 || t.size(1) != 1 || t.size(2) != 3)
    throw std::invalid_argument(std::string("[") + op + "] expected " + what + " [B, 1, 3], got " +
                                core::shape_str(t.sizes()));
}

// L2 norm over dim 2 (keepdim), with torch.norm's zero gradient at the zero vector.
Tensor norm_dim2(const Tensor& v) {
  Tensor out;
  {
    core::NoGradGuard no_grad;
    out = core::sqrt(core::sum(v * v, {2}, true));
  }
  return core::record("norm", out, {v}, [vd = core::save(v), od = core::save(out)](const Tensor& g) {
    const Tensor& n = od;
    // Where the norm is 0 the vector is 0 too, so dividing by 1 there gives the 0 gradient.
    const Tensor safe = core::where(n == 0.0, core::ones_like(n), n);
    return std::vector<Tensor>{g * vd / safe};
  });
}

// Rows of [B, 1, 1] elements -> [B, rows, cols].
Tensor assemble(const std::vector<std::vector<Tensor>>& rows) {
  std::vector<Tensor> r;
  for (const auto& row : rows) r.push_back(core::cat(row, 2));
  return core::cat(r, 1);
}

}  // namespace

ScaledDispDepth disp_to_depth(const Tensor& disp, double min_depth, double max_depth) {
  if (!(min_depth > 0) || !(max_depth > min_depth))
    throw std::invalid_argument("[disp_to_depth] expected 0 < min_depth < max_depth, got " +
                                std::to_string(min_depth) + ", " + std::to_string(max_depth));
  const double min_disp = 1.0 / max_depth, max_disp = 1.0 / min_depth;
  ScaledDispDepth r;
  r.scaled_disp = min_disp + (max_disp - min_disp) * disp;
  r.depth = 1.0 / r.scaled_disp;
  return r;
}

Tensor rot_from_axisangle(const Tensor& vec) {
  check_vec3(vec, "rot_from_axisangle", "vec");
  const Tensor angle = norm_dim2(vec);  // [B, 1, 1]
  const Tensor axis = vec / (angle + 1e-7);
  const Tensor ca = depth::cos(angle), sa = depth::sin(angle);
  const Tensor C = 1.0 - ca;
  const Tensor x = axis.narrow(2, 0, 1), y = axis.narrow(2, 1, 1), z = axis.narrow(2, 2, 1);
  const Tensor xs = x * sa, ys = y * sa, zs = z * sa;
  const Tensor xC = x * C, yC = y * C, zC = z * C;
  const Tensor xyC = x * yC, yzC = y * zC, zxC = z * xC;
  const Tensor zero = core::zeros(angle.sizes(), vec.dtype()), one = core::ones(angle.sizes(), vec.dtype());
  return assemble({{x * xC + ca, xyC - zs, zxC + ys, zero},
                   {xyC + zs, y * yC + ca, yzC - xs, zero},
                   {zxC - ys, yzC + xs, z * zC + ca, zero},
                   {zero, zero, zero, one}});
}

Tensor get_translation_matrix(const Tensor& translation) {
  if (translation.dim() < 2 || translation.size(-1) != 3 || translation.numel() != translation.size(0) * 3)
    throw std::invalid_argument("[get_translation_matrix] expected translation [B, 1, 3] or [B, 3], got " +
                                core::shape_str(translation.sizes()));
  const int64_t b = translation.size(0);
  const Tensor t = translation.reshape({b, 3, 1});
  const Tensor eye = core::zeros({b, 4, 3}, translation.dtype());
  for (int64_t i = 0; i < b; ++i)
    for (int64_t k = 0; k < 3; ++k) eye.set({i, k, k}, 1.0);
  const Tensor last = core::cat({t, core::ones({b, 1, 1}, translation.dtype())}, 1);  // [B, 4, 1]
  return core::cat({eye, last}, 2);
}

Tensor transformation_from_parameters(const Tensor& axisangle, const Tensor& translation, bool invert) {
  check_vec3(axisangle, "transformation_from_parameters", "axisangle");
  check_vec3(translation, "transformation_from_parameters", "translation");
  if (axisangle.size(0) != translation.size(0) || axisangle.dtype() != translation.dtype())
    throw std::invalid_argument(
        "[transformation_from_parameters] expected axisangle and translation of one "
        "batch and dtype, got " +
        core::shape_str(axisangle.sizes()) + " and " + core::shape_str(translation.sizes()));
  Tensor R = rot_from_axisangle(axisangle);
  Tensor t = translation;
  if (invert) {
    R = R.transpose(1, 2);
    t = -t;
  }
  const Tensor T = get_translation_matrix(t);
  return invert ? core::matmul(R, T) : core::matmul(T, R);
}

}  // namespace depthmot::depth
