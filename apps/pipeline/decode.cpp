#include "apps/pipeline/decode.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include "core/kernels/upsample.h"

namespace depthmot::pipeline {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

using Elem = std::pair<double, int64_t>;

// ATen's topk comparator (largest = true): NaN first, then by value; the index plays no part.
bool topk_before(const Elem& a, const Elem& b) {
  return (std::isnan(a.first) && !std::isnan(b.first)) || a.first > b.first;
}

// CPU torch.topk(values, k), largest and sorted, as ATen 1.13's topk_impl_loop, in place on the (value,
// index) sequence `q`: the same libstdc++ algorithms on the same sequence leave equal values in the same
// order. The first k entries of q are the result.
void torch_topk(std::vector<Elem>& q, int64_t k) {
  if (k * 64 <= int64_t(q.size())) {
    std::partial_sort(q.begin(), q.begin() + k, q.end(), topk_before);
  } else {
    std::nth_element(q.begin(), q.begin() + (k - 1), q.end(), topk_before);
    std::sort(q.begin(), q.begin() + (k - 1), topk_before);
  }
}

// q[j] = (heat * (max_pool2d(heat, 3, stride 1, padding 1) == heat))[j], j) for one H x W plane. The
// padding never wins (-inf) and a NaN wins its window, as in ATen's max pooling.
void max_pool_nms(const float* p, int64_t H, int64_t W, std::vector<Elem>& q) {
  for (int64_t y = 0; y < H; ++y)
    for (int64_t x = 0; x < W; ++x) {
      float m = -std::numeric_limits<float>::infinity();
      for (int64_t yy = std::max<int64_t>(y - 1, 0); yy <= std::min(y + 1, H - 1); ++yy)
        for (int64_t xx = std::max<int64_t>(x - 1, 0); xx <= std::min(x + 1, W - 1); ++xx) {
          const float v = p[yy * W + xx];
          if (v > m || std::isnan(v)) m = v;
        }
      const float v = p[y * W + x];
      q[size_t(y * W + x)] = {double(v * (m == v ? 1.0f : 0.0f)), y * W + x};
    }
}

// The values of t as float32 in row-major order: its own memory when it is contiguous float32, else a copy.
struct FloatValues {
  std::vector<float> copy;
  const float* p = nullptr;
};

FloatValues float_values(const core::Tensor& t) {
  FloatValues v;
  if (t.dtype() == core::DType::Float32 && t.is_contiguous()) {
    v.p = t.data<float>();
  } else {
    v.copy = t.to_vector<float>();
    v.p = v.copy.data();
  }
  return v;
}

void check_head(const char* op, const char* name, const core::Tensor& t, const core::Tensor& hm,
                int64_t channels_a, int64_t channels_b) {
  const bool ok = t.dim() == 4 && t.size(0) == 1 && (t.size(1) == channels_a || t.size(1) == channels_b) &&
                  t.size(2) == hm.size(2) && t.size(3) == hm.size(3) && core::is_floating(t.dtype());
  if (ok) return;
  std::string want = "[1, " + std::to_string(channels_a) + ", H, W]";
  if (channels_b != channels_a) want += " or [1, " + std::to_string(channels_b) + ", H, W]";
  throw std::invalid_argument(std::string("[") + op + "] expected " + name + " of shape " + want +
                              " (floating) with the H, W of hm " + core::shape_str(hm.sizes()) + ", got " +
                              core::shape_str(t.sizes()) + " " + core::dtype_name(t.dtype()));
}

std::vector<RawDetection> decode_impl(const char* op, const core::Tensor& hm, const core::Tensor& wh,
                                      const core::Tensor& reg, int K, int down_ratio, bool apply_sigmoid) {
  if (!hm.defined() || hm.dim() != 4 || hm.size(0) != 1 || hm.size(1) < 1 || hm.size(2) < 1 ||
      hm.size(3) < 1 || !core::is_floating(hm.dtype()))
    throw std::invalid_argument(
        std::string("[") + op + "] expected hm of shape [1, C, H, W] (floating, C, H, W >= 1), got " +
        (hm.defined() ? core::shape_str(hm.sizes()) + " " + core::dtype_name(hm.dtype())
                      : std::string("an undefined tensor")));
  if (!wh.defined())
    throw std::invalid_argument(std::string("[") + op +
                                "] expected wh of shape [1, 4, H, W] or [1, 2, H, W], " +
                                "got an undefined tensor");
  check_head(op, "wh", wh, hm, 4, 2);
  if (reg.defined()) check_head(op, "reg", reg, hm, 2, 2);
  if (K < 1 || down_ratio < 1)
    throw std::invalid_argument(std::string("[") + op + "] expected K >= 1 and down_ratio >= 1, got K = " +
                                std::to_string(K) + ", down_ratio = " + std::to_string(down_ratio));

  const int64_t C = hm.size(1), H = hm.size(2), W = hm.size(3), hw = H * W;
  FloatValues heat = float_values(hm);
  if (apply_sigmoid) {
    heat.copy.resize(size_t(C * hw));
    for (size_t i = 0; i < heat.copy.size(); ++i) heat.copy[i] = 1.0f / (1.0f + std::exp(-heat.p[i]));
    heat.p = heat.copy.data();
  }
  const FloatValues box_values = float_values(wh),
                    off_values = reg.defined() ? float_values(reg) : FloatValues();
  const float *box = box_values.p, *off = off_values.p;
  const bool ltrb = wh.size(1) == 4;

  // _topk: top-k per class, then top-k over the C k candidates (class = candidate / k).
  const int64_t k = std::min<int64_t>(K, hw);
  std::vector<Elem> q(static_cast<size_t>(hw));
  std::vector<Elem> cand(size_t(C * k));
  std::vector<int64_t> cand_index(size_t(C * k));
  for (int64_t c = 0; c < C; ++c) {
    max_pool_nms(heat.p + c * hw, H, W, q);
    torch_topk(q, k);
    for (int64_t j = 0; j < k; ++j) {
      cand[size_t(c * k + j)] = {q[size_t(j)].first, c * k + j};
      cand_index[size_t(c * k + j)] = q[size_t(j)].second;
    }
  }
  torch_topk(cand, k);
  const std::vector<Elem>& top = cand;

  std::vector<RawDetection> dets(static_cast<size_t>(k));
  const float scale = float(down_ratio);
  for (int64_t i = 0; i < k; ++i) {
    const int64_t pick = top[size_t(i)].second, ind = cand_index[size_t(pick)];
    // float32 arithmetic in torch's order; the final scaling by down_ratio is exact for powers of two.
    float cx = float(ind % W), cy = float(ind / W);
    if (reg.defined()) {
      cx = cx + off[ind];
      cy = cy + off[hw + ind];
    } else {
      cx = cx + 0.5f;
      cy = cy + 0.5f;
    }
    float x1, y1, x2, y2;
    if (ltrb) {
      x1 = cx - box[ind];
      y1 = cy - box[hw + ind];
      x2 = cx + box[2 * hw + ind];
      y2 = cy + box[3 * hw + ind];
    } else {
      const float half_w = box[ind] / 2.0f, half_h = box[hw + ind] / 2.0f;
      x1 = cx - half_w;
      y1 = cy - half_h;
      x2 = cx + half_w;
      y2 = cy + half_h;
    }
    RawDetection& d = dets[size_t(i)];
    d.x1 = double(x1 * scale);
    d.y1 = double(y1 * scale);
    d.x2 = double(x2 * scale);
    d.y2 = double(y2 * scale);
    d.score = top[size_t(i)].first;
    d.cls = int(pick / k);
  }
  return dets;
}

// Solves the affine map m (2 x 3) with m [p_i; 1] = q_i for three points, in double with partial
// pivoting (what cv::getAffineTransform computes).
void solve_affine(const float p[3][2], const float q[3][2], double m[2][3]) {
  double a[3][5];
  for (int i = 0; i < 3; ++i) {
    a[i][0] = p[i][0];
    a[i][1] = p[i][1];
    a[i][2] = 1.0;
    a[i][3] = q[i][0];
    a[i][4] = q[i][1];
  }
  for (int col = 0; col < 3; ++col) {
    int piv = col;
    for (int r = col + 1; r < 3; ++r)
      if (std::fabs(a[r][col]) > std::fabs(a[piv][col])) piv = r;
    if (a[piv][col] == 0.0)
      throw std::invalid_argument("[map_to_image] degenerate CenterNet affine transform");
    std::swap(a[piv], a[col]);
    for (int r = col + 1; r < 3; ++r) {
      const double f = a[r][col] / a[col][col];
      for (int c = col; c < 5; ++c) a[r][c] -= f * a[col][c];
    }
  }
  for (int rhs = 0; rhs < 2; ++rhs) {
    double x[3];
    for (int r = 2; r >= 0; --r) {
      double v = a[r][3 + rhs];
      for (int c = r + 1; c < 3; ++c) v -= a[r][c] * x[c];
      x[r] = v / a[r][r];
    }
    for (int c = 0; c < 3; ++c) m[rhs][c] = x[c];
  }
}

// CenterNet get_affine_transform(c, s, 0, (out_w, out_h), inv=1) with numpy's float32 rounding of the
// three point pairs.
void centernet_inverse_affine(const InputMapping& mp, double m[2][3]) {
  const int out_w = mp.input_w / mp.down_ratio, out_h = mp.input_h / mp.down_ratio;
  const float cx = float(mp.image_w / 2.0), cy = float(mp.image_h / 2.0);
  const double s = std::max(double(mp.input_w) / double(mp.input_h) * mp.image_h, double(mp.image_w));
  const float half = float(s) * -0.5f;
  float src[3][2], dst[3][2];
  src[0][0] = cx;
  src[0][1] = cy;
  src[1][0] = float(double(cx) + 0.0);  // c + src_dir is computed in float64, then stored as float32
  src[1][1] = float(double(cy) + double(half));
  dst[0][0] = float(out_w * 0.5);
  dst[0][1] = float(out_h * 0.5);
  dst[1][0] = dst[0][0] + 0.0f;
  dst[1][1] = dst[0][1] + float(out_w * -0.5);
  for (float(*pt)[2] : {src, dst}) {  // get_3rd_point, float32
    const float dx = pt[0][0] - pt[1][0], dy = pt[0][1] - pt[1][1];
    pt[2][0] = pt[1][0] + -dy;
    pt[2][1] = pt[1][1] + dx;
  }
  solve_affine(dst, src, m);
}

std::string mapping_str(const InputMapping& m) {
  return "input " + std::to_string(m.input_w) + "x" + std::to_string(m.input_h) + ", image " +
         std::to_string(m.image_w) + "x" + std::to_string(m.image_h) + ", down_ratio " +
         std::to_string(m.down_ratio);
}

void check_image(const char* op, const FloatImage& img) {
  if (img.width < 1 || img.height < 1 || img.data.size() != size_t(img.width) * size_t(img.height))
    throw std::invalid_argument(std::string("[") + op + "] expected a non-empty image with width * height " +
                                "values, got " + std::to_string(img.width) + "x" +
                                std::to_string(img.height) + " with " + std::to_string(img.data.size()) +
                                " values");
}

// torch's .long() on a float64: truncation toward zero (clamped far beyond any image size).
int64_t trunc_index(double v) {
  return int64_t(std::trunc(std::clamp(v, -4.0e18, 4.0e18)));
}

}  // namespace

std::vector<RawDetection> mot_decode(const core::Tensor& hm_logits, const core::Tensor& wh,
                                     const core::Tensor& reg, int K, int down_ratio) {
  return decode_impl("mot_decode", hm_logits, wh, reg, K, down_ratio, true);
}

std::vector<RawDetection> mot_decode_heat(const core::Tensor& heat, const core::Tensor& wh,
                                          const core::Tensor& reg, int K, int down_ratio) {
  return decode_impl("mot_decode_heat", heat, wh, reg, K, down_ratio, false);
}

void map_to_image(std::vector<RawDetection>& dets, const InputMapping& mp) {
  if (mp.input_w < 1 || mp.input_h < 1 || mp.image_w < 1 || mp.image_h < 1 || mp.down_ratio < 1 ||
      (mp.kind == InputMapping::kCenterNetAffine &&
       (mp.input_w < mp.down_ratio || mp.input_h < mp.down_ratio)))
    throw std::invalid_argument("[map_to_image] expected positive sizes (input >= down_ratio), got " +
                                mapping_str(mp));
  switch (mp.kind) {
    case InputMapping::kPlainResize:
      for (RawDetection& d : dets) {
        d.x1 = d.x1 * mp.image_w / mp.input_w;
        d.x2 = d.x2 * mp.image_w / mp.input_w;
        d.y1 = d.y1 * mp.image_h / mp.input_h;
        d.y2 = d.y2 * mp.image_h / mp.input_h;
      }
      return;
    case InputMapping::kLetterbox: {
      // The same doubles as pipeline::load_image's letterbox.
      const double r = std::min(double(mp.input_h) / mp.image_h, double(mp.input_w) / mp.image_w);
      const double nw = std::nearbyint(mp.image_w * r), nh = std::nearbyint(mp.image_h * r);
      const double dw = (double(mp.input_w) - nw) / 2, dh = (double(mp.input_h) - nh) / 2;
      const double left = std::nearbyint(dw - 0.1), top = std::nearbyint(dh - 0.1);
      for (RawDetection& d : dets) {
        d.x1 = (d.x1 - left) * mp.image_w / nw;
        d.x2 = (d.x2 - left) * mp.image_w / nw;
        d.y1 = (d.y1 - top) * mp.image_h / nh;
        d.y2 = (d.y2 - top) * mp.image_h / nh;
      }
      return;
    }
    case InputMapping::kCenterNetAffine: {
      double m[2][3];
      centernet_inverse_affine(mp, m);
      const auto apply = [&](double& x, double& y) {
        // The official points are float32 grid coordinates; np.dot runs in float64, the result is stored
        // back into the float32 dets array.
        const double gx = float(x / mp.down_ratio), gy = float(y / mp.down_ratio);
        const double nx = m[0][0] * gx + m[0][1] * gy + m[0][2];
        const double ny = m[1][0] * gx + m[1][1] * gy + m[1][2];
        x = double(float(nx));
        y = double(float(ny));
      };
      for (RawDetection& d : dets) {
        apply(d.x1, d.y1);
        apply(d.x2, d.y2);
      }
      return;
    }
  }
  throw std::invalid_argument("[map_to_image] expected kLetterbox, kPlainResize or kCenterNetAffine, got " +
                              std::to_string(int(mp.kind)));
}

std::vector<RawDetection> filter_by_score(const std::vector<RawDetection>& dets, double conf_thres) {
  std::vector<RawDetection> out;
  for (const RawDetection& d : dets)
    if (d.score > conf_thres) out.push_back(d);
  return out;
}

void group_by_class(std::vector<RawDetection>& dets) {
  std::stable_sort(dets.begin(), dets.end(),
                   [](const RawDetection& a, const RawDetection& b) { return a.cls < b.cls; });
}

ScoreSplit split_by_score(const std::vector<RawDetection>& dets, double high_thres, double low_thres) {
  ScoreSplit s;
  for (const RawDetection& d : dets) {
    if (d.score > high_thres)
      s.high.push_back(d);
    else if (d.score > low_thres)
      s.second.push_back(d);
  }
  return s;
}

float FloatImage::at(int x, int y) const {
  if (x < 0 || x >= width || y < 0 || y >= height || data.size() != size_t(width) * size_t(height))
    throw std::invalid_argument("[FloatImage::at] expected 0 <= x < " + std::to_string(width) +
                                " and 0 <= y < " + std::to_string(height) +
                                " (with width * height values), got (" + std::to_string(x) + ", " +
                                std::to_string(y) + ")");
  return data[size_t(y) * size_t(width) + size_t(x)];
}

FloatImage upsample_nearest(const core::Tensor& disp, int out_w, int out_h) {
  if (!disp.defined() || disp.dim() != 4 || disp.size(0) != 1 || disp.size(1) != 1 || disp.size(2) < 1 ||
      disp.size(3) < 1 || !core::is_floating(disp.dtype()) || out_w < 1 || out_h < 1)
    throw std::invalid_argument(
        "[upsample_nearest] expected disp of shape [1, 1, h, w] (floating, h, w >= 1) and a positive output "
        "size, got " +
        (disp.defined() ? core::shape_str(disp.sizes()) : std::string("an undefined tensor")) + " -> " +
        std::to_string(out_w) + "x" + std::to_string(out_h));
  const int64_t in_h = disp.size(2), in_w = disp.size(3);
  const FloatValues src = float_values(disp);
  std::vector<int64_t> sx(size_t(out_w), 0);
  for (int x = 0; x < out_w; ++x) sx[size_t(x)] = core::kernels::nearest_source_index(x, in_w, out_w, 0.0);
  FloatImage img;
  img.width = out_w;
  img.height = out_h;
  img.data.resize(size_t(out_w) * size_t(out_h));
  int64_t prev = -1;
  for (int y = 0; y < out_h; ++y) {
    const int64_t sy = core::kernels::nearest_source_index(y, in_h, out_h, 0.0);
    float* o = img.data.data() + size_t(y) * size_t(out_w);
    if (sy == prev) {  // same source row as the previous output row
      std::copy(o - out_w, o, o);
      continue;
    }
    const float* row = src.p + sy * in_w;
    for (int x = 0; x < out_w; ++x) o[x] = row[sx[size_t(x)]];
    prev = sy;
  }
  return img;
}

double box_mean_disparity(const FloatImage& disp, double x1, [[maybe_unused]] double y1, double x2,
                          double y2) {
  check_image("box_mean_disparity", disp);
  if (std::isnan(x1) || std::isnan(x2) || std::isnan(y2)) return kNaN;
  const int64_t W = disp.width, H = disp.height;
  int64_t row = std::min(trunc_index(y2), H - 1);
  if (row < 0) row += H;  // torch / Python indexing from the end
  if (row < 0) return kNaN;
  // Slice [max(x1, 0) : x2 + 1] with Python's clamping.
  const int64_t start = std::min(std::max<int64_t>(trunc_index(x1), 0), W);
  int64_t stop = trunc_index(x2) + 1;
  if (stop < 0) stop = std::max<int64_t>(stop + W, 0);
  stop = std::min(stop, W);
  if (stop <= start) return kNaN;
  const float* p = disp.data.data() + row * W;
  double sum = 0;
  for (int64_t x = start; x < stop; ++x) sum += p[x];
  return double(float(sum / double(stop - start)));
}

double box_depth(const FloatImage& disp, double x1, double y1, double x2, double y2) {
  const double mean = box_mean_disparity(disp, x1, y1, x2, y2);
  return std::isnan(mean) ? kNaN : std::nearbyint(mean * 1000.0);  // half to even, as Python's round
}

FloatImage disparity_to_depth(const FloatImage& disp, double min_depth, double max_depth) {
  check_image("disparity_to_depth", disp);
  if (!(min_depth > 0) || !(max_depth > min_depth))
    throw std::invalid_argument("[disparity_to_depth] expected 0 < min_depth < max_depth, got " +
                                std::to_string(min_depth) + ", " + std::to_string(max_depth));
  const double min_disp = 1.0 / max_depth, max_disp = 1.0 / min_depth;
  const float range = float(max_disp - min_disp), offset = float(min_disp);
  FloatImage out = disp;
  // torch rounds after the multiply and after the add. Two passes keep GCC (which contracts a * b + c into
  // an FMA by default in C++, with -march=native) from fusing them.
  for (float& v : out.data) v = v * range;
  for (float& v : out.data) v = 1.0f / (v + offset);
  return out;
}

}  // namespace depthmot::pipeline
