#include "depth/metrics.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/check.h"

namespace depthmot::depth {

using core::Tensor;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// [H, W] or [1, H, W] -> [H, W] as a contiguous double vector.
std::vector<double> map_values(const Tensor& t, const char* op, const char* what, core::Shape* hw,
                               bool any_dtype = false) {
  DM_CHECK(t.defined(), op, "expected a defined ", what, " tensor, got an undefined one");
  DM_CHECK(t.dim() == 2 || (t.dim() == 3 && t.size(0) == 1), op, "expected ", what,
           " of shape [H, W] or [1, H, W], got ", t.sizes());
  *hw = {t.size(t.dim() - 2), t.size(t.dim() - 1)};
  DM_CHECK(any_dtype || core::is_floating(t.dtype()), op, "expected a Float32 or Float64 ", what, ", got ",
           core::dtype_name(t.dtype()));
  return t.contiguous().to_vector<double>();
}

// numpy's median: the mean of the two middle values for an even count. Reorders `v`.
double median_of(std::vector<double>& v) {
  if (v.empty()) return kNaN;
  const size_t n = v.size(), mid = n / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (n % 2 == 1) return upper;
  const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

double mean_of(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

double pop_std(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  const double m = mean_of(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size()));
}

DepthErrors nan_errors() {
  return {kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN};
}

}  // namespace

ImageDepthErrors depth_errors(const Tensor& gt, const Tensor& pred, const DepthEvalOptions& options,
                              const Tensor& mask) {
  const char* op = "depth_errors";
  DM_CHECK(options.min_depth > 0 && options.min_depth < options.max_depth, op,
           "expected 0 < min_depth < max_depth, got ", options.min_depth, " and ", options.max_depth);
  DM_CHECK(options.pred_scale > 0 && std::isfinite(options.pred_scale), op,
           "expected a positive pred_scale, got ", options.pred_scale);
  core::Shape gt_hw, pred_hw, mask_hw;
  const std::vector<double> g = map_values(gt, op, "gt", &gt_hw);
  const std::vector<double> p = map_values(pred, op, "pred", &pred_hw);
  DM_CHECK(gt_hw == pred_hw, op, "expected gt and pred of the same size, got ", gt.sizes(), " and ",
           pred.sizes(), " (resize the prediction to the gt size first)");
  std::vector<double> m;
  if (mask.defined()) {
    m = map_values(mask, op, "mask", &mask_hw, true);
    DM_CHECK(mask_hw == gt_hw, op, "expected a mask of the gt size, got ", mask.sizes(), " and gt ",
             gt.sizes());
  }

  std::vector<double> gv, pv;
  for (size_t i = 0; i < g.size(); ++i) {
    // The comparisons are false for NaN gt, so NaN pixels are invalid.
    if (!(g[i] > options.min_depth && g[i] < options.max_depth)) continue;
    if (!m.empty() && m[i] == 0) continue;
    DM_CHECK(!std::isnan(p[i]), op, "expected a non-NaN prediction on valid pixels, got NaN at index ", i);
    gv.push_back(g[i]);
    pv.push_back(p[i] * options.pred_scale);
  }
  ImageDepthErrors out;
  out.valid_pixels = static_cast<int64_t>(gv.size());
  if (gv.empty()) {
    out.errors = nan_errors();
    out.ratio = kNaN;
    return out;
  }
  if (options.median_scaling) {
    std::vector<double> gs = gv, ps = pv;
    const double med_pred = median_of(ps);
    DM_CHECK(med_pred > 0 && std::isfinite(med_pred), op,
             "expected a positive, finite median prediction for median scaling, got ", med_pred);
    out.ratio = median_of(gs) / med_pred;
    for (double& x : pv) x *= out.ratio;
  }
  double abs_rel = 0, sq_rel = 0, sq = 0, sq_log = 0;
  int64_t a1 = 0, a2 = 0, a3 = 0;
  for (size_t i = 0; i < gv.size(); ++i) {
    const double gi = gv[i], pi = std::clamp(pv[i], options.min_depth, options.max_depth);
    const double d = gi - pi, dl = std::log(gi) - std::log(pi);
    const double thresh = std::max(gi / pi, pi / gi);
    abs_rel += std::abs(d) / gi;
    sq_rel += d * d / gi;
    sq += d * d;
    sq_log += dl * dl;
    a1 += thresh < 1.25;
    a2 += thresh < 1.25 * 1.25;
    a3 += thresh < 1.25 * 1.25 * 1.25;
  }
  const double n = static_cast<double>(gv.size());
  out.errors = {abs_rel / n,
                sq_rel / n,
                std::sqrt(sq / n),
                std::sqrt(sq_log / n),
                static_cast<double>(a1) / n,
                static_cast<double>(a2) / n,
                static_cast<double>(a3) / n};
  return out;
}

DepthEvaluator::DepthEvaluator(DepthEvalOptions options) : options_(options) {}

ImageDepthErrors DepthEvaluator::add(const Tensor& gt, const Tensor& pred, const Tensor& mask) {
  ImageDepthErrors r = depth_errors(gt, pred, options_, mask);
  if (r.valid_pixels == 0) {
    ++skipped_;
  } else {
    per_image_.push_back(r.errors);
    ratios_.push_back(r.ratio);
  }
  return r;
}

DepthErrors DepthEvaluator::mean() const {
  if (per_image_.empty()) return nan_errors();
  DepthErrors s;
  for (const DepthErrors& e : per_image_) {
    s.abs_rel += e.abs_rel;
    s.sq_rel += e.sq_rel;
    s.rmse += e.rmse;
    s.rmse_log += e.rmse_log;
    s.a1 += e.a1;
    s.a2 += e.a2;
    s.a3 += e.a3;
  }
  const double n = static_cast<double>(per_image_.size());
  return {s.abs_rel / n, s.sq_rel / n, s.rmse / n, s.rmse_log / n, s.a1 / n, s.a2 / n, s.a3 / n};
}

double DepthEvaluator::ratio_median() const {
  std::vector<double> r = ratios_;
  return median_of(r);
}

double DepthEvaluator::ratio_std() const {
  const double med = ratio_median();
  std::vector<double> r = ratios_;
  for (double& x : r) x /= med;
  return pop_std(r);
}

// ---------------------------------------------------------------------------------------------------
// Box masks

namespace {

struct PixelSpan {
  int64_t x0, x1, y0, y1;  // inclusive; empty when x0 > x1 or y0 > y1
};

// DepthMOT's integer truncation of a tlwh box, clipped to the image.
PixelSpan box_span(const PixelBox& b, int64_t height, int64_t width) {
  PixelSpan s{1, 0, 1, 0};
  if (!(b.w > 0 && b.h > 0) || !std::isfinite(b.x) || !std::isfinite(b.y)) return s;
  const double x1 = std::trunc(b.x + b.w), y1 = std::trunc(b.y + b.h);
  if (x1 < 0 || y1 < 0 || b.x >= static_cast<double>(width) || b.y >= static_cast<double>(height)) return s;
  s.x0 = std::max<int64_t>(static_cast<int64_t>(std::trunc(b.x)), 0);
  s.y0 = std::max<int64_t>(static_cast<int64_t>(std::trunc(b.y)), 0);
  s.x1 = std::min<int64_t>(static_cast<int64_t>(x1), width - 1);
  s.y1 = std::min<int64_t>(static_cast<int64_t>(y1), height - 1);
  return s;
}

Tensor paint_boxes(const std::vector<PixelBox>& boxes, int64_t height, int64_t width, int64_t rows,
                   const char* op) {
  DM_CHECK(height > 0 && width > 0, op, "expected a positive mask size, got ", height, " x ", width);
  Tensor mask = core::zeros({height, width}, core::DType::Bool);
  uint8_t* px = mask.data<uint8_t>();  // Bool storage is one byte per element
  for (const PixelBox& b : boxes) {
    PixelSpan s = box_span(b, height, width);
    if (rows > 0) s.y0 = std::max(s.y0, s.y1 - rows + 1);
    for (int64_t y = s.y0; y <= s.y1; ++y)
      for (int64_t x = s.x0; x <= s.x1; ++x) px[y * width + x] = 1;
  }
  return mask;
}

}  // namespace

Tensor box_mask(const std::vector<PixelBox>& boxes, int64_t height, int64_t width) {
  return paint_boxes(boxes, height, width, 0, "box_mask");
}

Tensor box_bottom_mask(const std::vector<PixelBox>& boxes, int64_t height, int64_t width, int64_t rows) {
  DM_CHECK(rows >= 1, "box_bottom_mask", "expected rows >= 1, got ", rows);
  return paint_boxes(boxes, height, width, rows, "box_bottom_mask");
}

// ---------------------------------------------------------------------------------------------------
// Pose

namespace {

void check_poses(const std::vector<Eigen::Matrix4d>& poses, const char* op, const char* what) {
  for (size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Matrix4d& p = poses[i];
    const bool ok = std::abs(p(3, 0)) < 1e-9 && std::abs(p(3, 1)) < 1e-9 && std::abs(p(3, 2)) < 1e-9 &&
                    std::abs(p(3, 3) - 1) < 1e-9 && p.allFinite();
    DM_CHECK(ok, op, "expected finite 4x4 poses with last row [0 0 0 1], got ", what, " pose ", i,
             " with last row [", p(3, 0), " ", p(3, 1), " ", p(3, 2), " ", p(3, 3), "]");
  }
}

double rotation_angle_deg(const Eigen::Matrix3d& r) {
  const double c = std::clamp((r.trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / 3.14159265358979323846;
}

}  // namespace

std::vector<Eigen::Matrix4d> relative_poses(const std::vector<Eigen::Matrix4d>& cam_to_world,
                                            RelativePose convention) {
  check_poses(cam_to_world, "relative_poses", "a");
  std::vector<Eigen::Matrix4d> out;
  for (size_t t = 0; t + 1 < cam_to_world.size(); ++t) {
    const Eigen::Matrix4d next_in_current = cam_to_world[t].inverse() * cam_to_world[t + 1];
    out.push_back(convention == RelativePose::kNextInCurrent ? next_in_current
                                                             : Eigen::Matrix4d(next_in_current.inverse()));
  }
  return out;
}

std::vector<Eigen::Matrix4d> chain_relative_poses(const std::vector<Eigen::Matrix4d>& relative,
                                                  RelativePose convention) {
  check_poses(relative, "chain_relative_poses", "a relative");
  std::vector<Eigen::Matrix4d> out{Eigen::Matrix4d::Identity()};
  for (const Eigen::Matrix4d& t : relative)
    out.push_back(convention == RelativePose::kNextInCurrent ? Eigen::Matrix4d(out.back() * t)
                                                             : Eigen::Matrix4d(out.back() * t.inverse()));
  return out;
}

double snippet_ate(const std::vector<Eigen::Vector3d>& gt, const std::vector<Eigen::Vector3d>& pred,
                   AteNorm norm, double* scale) {
  DM_CHECK(!gt.empty() && gt.size() == pred.size(), "snippet_ate",
           "expected gt and pred snippets of the same non-zero length, got ", gt.size(), " and ",
           pred.size());
  const Eigen::Vector3d offset = gt[0] - pred[0];
  double gp = 0, pp = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    const Eigen::Vector3d p = pred[i] + offset;
    gp += gt[i].dot(p);
    pp += p.dot(p);
  }
  const double s = pp > 0 ? gp / pp : 0.0;
  double err = 0;
  for (size_t i = 0; i < gt.size(); ++i) err += (s * (pred[i] + offset) - gt[i]).squaredNorm();
  if (scale) *scale = s;
  const double n = static_cast<double>(gt.size());
  return norm == AteNorm::kMonodepth2 ? std::sqrt(err) / n : std::sqrt(err / n);
}

namespace {

// Positions of frames i .. i + len - 1 in frame i's coordinates, chained as dump_xyz does.
std::vector<Eigen::Vector3d> snippet_positions(const std::vector<Eigen::Matrix4d>& rel, size_t i,
                                               size_t len) {
  std::vector<Eigen::Vector3d> xyz;
  Eigen::Matrix4d c = Eigen::Matrix4d::Identity();
  xyz.push_back(c.block<3, 1>(0, 3));
  for (size_t k = i; k + 1 < i + len; ++k) {
    c = c * rel[k];
    xyz.push_back(c.block<3, 1>(0, 3));
  }
  return xyz;
}

PoseErrors score_relative(const std::vector<Eigen::Matrix4d>& gt_rel,
                          const std::vector<Eigen::Matrix4d>& pred_rel, const PoseEvalOptions& options) {
  PoseErrors out;
  const size_t n = gt_rel.size() + 1, L = static_cast<size_t>(options.snippet_length);
  for (size_t i = 0; i + 1 < n; ++i) {
    const size_t len = std::min(L, n - i);
    if (len < L && !options.include_short_tail) break;
    double s = 0;
    out.ates.push_back(snippet_ate(snippet_positions(gt_rel, i, len), snippet_positions(pred_rel, i, len),
                                   options.norm, &s));
    out.scales.push_back(s);
  }
  for (size_t t = 0; t < gt_rel.size(); ++t) {
    const Eigen::Matrix3d r = gt_rel[t].block<3, 3>(0, 0).transpose() * pred_rel[t].block<3, 3>(0, 0);
    out.rot_errors_deg.push_back(rotation_angle_deg(r));
  }
  out.ate_mean = mean_of(out.ates);
  out.ate_std = pop_std(out.ates);
  out.rot_mean_deg = mean_of(out.rot_errors_deg);
  std::vector<double> r = out.rot_errors_deg;
  out.rot_median_deg = median_of(r);
  return out;
}

}  // namespace

PoseErrors pose_errors(const std::vector<Eigen::Matrix4d>& gt_cam_to_world,
                       const std::vector<Eigen::Matrix4d>& pred_cam_to_world,
                       const PoseEvalOptions& options) {
  const char* op = "pose_errors";
  DM_CHECK(gt_cam_to_world.size() >= 2 && gt_cam_to_world.size() == pred_cam_to_world.size(), op,
           "expected as many gt as predicted poses, at least 2, got ", gt_cam_to_world.size(), " and ",
           pred_cam_to_world.size());
  DM_CHECK(options.snippet_length >= 2, op, "expected snippet_length >= 2, got ", options.snippet_length);
  check_poses(gt_cam_to_world, op, "gt");
  check_poses(pred_cam_to_world, op, "predicted");
  return score_relative(relative_poses(gt_cam_to_world), relative_poses(pred_cam_to_world), options);
}

PoseErrors pose_errors_relative(const std::vector<Eigen::Matrix4d>& gt_cam_to_world,
                                const std::vector<Eigen::Matrix4d>& pred_relative, RelativePose convention,
                                const PoseEvalOptions& options) {
  const char* op = "pose_errors_relative";
  DM_CHECK(gt_cam_to_world.size() >= 2 && pred_relative.size() + 1 == gt_cam_to_world.size(), op,
           "expected n >= 2 gt poses and n - 1 relative predictions, got ", gt_cam_to_world.size(), " and ",
           pred_relative.size());
  DM_CHECK(options.snippet_length >= 2, op, "expected snippet_length >= 2, got ", options.snippet_length);
  check_poses(gt_cam_to_world, op, "gt");
  check_poses(pred_relative, op, "relative predicted");
  std::vector<Eigen::Matrix4d> pred_rel = pred_relative;
  if (convention == RelativePose::kCurrentToNext)
    for (Eigen::Matrix4d& t : pred_rel) t = Eigen::Matrix4d(t.inverse());
  return score_relative(relative_poses(gt_cam_to_world), pred_rel, options);
}

}  // namespace depthmot::depth
