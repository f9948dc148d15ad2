#include "train/samples.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "core/io/image_header.h"
#include "core/random.h"
#include "train/video_frames.h"

namespace depthmot::train {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Random draws of one sample, in FairMOT's order.
struct Draws {
  double hsv_s = 1, hsv_v = 1;
  double angle = 0, scale = 1, tx = 0, ty = 0, shear_x = 0, shear_y = 0;
  bool flip = false;
  double zoom = 1, crop_x = 0, crop_y = 0;  // crop_x, crop_y in [0, 1): the corner within the free range
  double contrast = 1, blur_sigma = 0;      // 1, 0: off
  bool gray = false;
};

Draws draw(const SampleOptions& o, uint64_t seed) {
  core::Generator rng(seed);
  Draws d;
  d.hsv_s = (rng.uniform() * 2 - 1) * o.hsv_fraction + 1;
  d.hsv_v = (rng.uniform() * 2 - 1) * o.hsv_fraction + 1;
  d.angle = rng.uniform() * 2 * o.affine_degrees - o.affine_degrees;
  d.scale = rng.uniform() * (o.affine_scale_max - o.affine_scale_min) + o.affine_scale_min;
  d.tx = (rng.uniform() * 2 - 1) * o.affine_translate * o.height;  // FairMOT: x uses the height
  d.ty = (rng.uniform() * 2 - 1) * o.affine_translate * o.width;
  d.shear_x = std::tan((rng.uniform() * 2 * o.affine_shear - o.affine_shear) * kPi / 180);
  d.shear_y = std::tan((rng.uniform() * 2 * o.affine_shear - o.affine_shear) * kPi / 180);
  d.flip = rng.uniform() < o.flip_prob;
  const bool zoom = rng.uniform() < o.zoom_prob;
  const double lo = std::log(std::max(o.zoom_min, 1.0)), hi = std::log(std::max(o.zoom_max, 1.0));
  const double z = std::exp(lo + rng.uniform() * (hi - lo));
  d.crop_x = rng.uniform();
  d.crop_y = rng.uniform();
  if (zoom && o.zoom_max > 1) d.zoom = z;
  const bool contrast = rng.uniform() < o.appearance_prob;
  const double c = 0.5 + rng.uniform();
  d.gray = rng.uniform() < o.appearance_prob;
  const bool blur = rng.uniform() < o.appearance_prob;
  const double sigma = 0.5 * std::exp(rng.uniform() * std::log(4.0));
  if (contrast) d.contrast = c;
  if (blur) d.blur_sigma = sigma;
  return d;
}

void hsv_jitter(cv::Mat& bgr, double a_s, double a_v) {
  cv::Mat hsv;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  // min(float32(x) * a, 255) truncated to uint8 (numpy's astype), tabulated once per frame.
  uint8_t ts[256], tv[256];
  for (int x = 0; x < 256; ++x) {
    ts[x] = uint8_t(std::min(float(x) * float(a_s), 255.f));
    tv[x] = uint8_t(std::min(float(x) * float(a_v), 255.f));
  }
  for (int y = 0; y < hsv.rows; ++y) {
    uint8_t* p = hsv.ptr<uint8_t>(y);
    for (int x = 0; x < hsv.cols; ++x, p += 3) p[1] = ts[p[1]], p[2] = tv[p[2]];
  }
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
}

// Contrast about the mean grey, grayscale, blur (SampleOptions::appearance_prob), in place on BGR uint8.
void appearance(cv::Mat& bgr, const Draws& d) {
  if (d.contrast != 1) {
    const cv::Scalar mean = cv::mean(bgr);
    const double m = 0.114 * mean[0] + 0.587 * mean[1] + 0.299 * mean[2];
    bgr.convertTo(bgr, CV_8U, d.contrast, m * (1 - d.contrast));
  }
  if (d.gray) {
    cv::Mat g;
    cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
    cv::cvtColor(g, bgr, cv::COLOR_GRAY2BGR);
  }
  if (d.blur_sigma > 0) cv::GaussianBlur(bgr, bgr, cv::Size(0, 0), d.blur_sigma, d.blur_sigma);
}

cv::Mat resize_frame(const cv::Mat& img, const ResizeMap& m, const SampleOptions& o) {
  cv::Mat out;
  cv::resize(img, out, cv::Size(m.new_w, m.new_h), 0, 0, cv::INTER_AREA);
  if (o.resize == ResizeMode::Letterbox) {
    const int right = o.width - m.new_w - m.left, bottom = o.height - m.new_h - m.top;
    cv::copyMakeBorder(out, out, m.top, bottom, m.left, right, cv::BORDER_CONSTANT,
                       cv::Scalar(127.5, 127.5, 127.5));
  }
  return out;
}

// FairMOT's M = S T R (3x3, row-major).
std::array<double, 9> affine_matrix(const Draws& d, int width, int height) {
  const cv::Mat r =
      cv::getRotationMatrix2D(cv::Point2f(float(width) / 2, float(height) / 2), d.angle, d.scale);
  const double R[9] = {r.at<double>(0, 0),
                       r.at<double>(0, 1),
                       r.at<double>(0, 2),
                       r.at<double>(1, 0),
                       r.at<double>(1, 1),
                       r.at<double>(1, 2),
                       0,
                       0,
                       1};
  const double T[9] = {1, 0, d.tx, 0, 1, d.ty, 0, 0, 1};
  const double S[9] = {1, d.shear_x, 0, d.shear_y, 1, 0, 0, 0, 1};
  double st[9], m[9];
  auto mul = [](const double* a, const double* b, double* c) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        c[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
  };
  mul(S, T, st);
  mul(st, R, m);
  std::array<double, 9> out;
  std::copy(m, m + 9, out.begin());
  return out;
}

// Warps tlwh boxes with M: hull of the corners, shrunk by FairMOT's angle reduction; with `filter` the boxes
// failing FairMOT's size / area / aspect tests are removed.
std::vector<InputBox> warp_boxes(const std::vector<InputBox>& boxes, const std::array<double, 9>& M,
                                 double angle_deg, bool filter) {
  const double rad = angle_deg * kPi / 180;
  const double reduction = std::sqrt(std::max(std::abs(std::sin(rad)), std::abs(std::cos(rad))));
  std::vector<InputBox> out;
  for (const InputBox& b : boxes) {
    const double xs[4] = {b.x, b.x + b.w, b.x, b.x + b.w}, ys[4] = {b.y, b.y + b.h, b.y + b.h, b.y};
    double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    for (int k = 0; k < 4; ++k) {
      const double px = M[0] * xs[k] + M[1] * ys[k] + M[2], py = M[3] * xs[k] + M[4] * ys[k] + M[5];
      x0 = std::min(x0, px), x1 = std::max(x1, px), y0 = std::min(y0, py), y1 = std::max(y1, py);
    }
    const double cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const double w = (x1 - x0) * reduction, h = (y1 - y0) * reduction;
    const double area0 = double(b.w) * double(b.h), area = w * h;
    const double ar = std::max(w / (h + 1e-16), h / (w + 1e-16));
    if (filter && !(w > 4 && h > 4 && area / (area0 + 1e-16) > 0.1 && ar < 10)) continue;
    InputBox nb = b;
    nb.x = float(cx - w / 2), nb.y = float(cy - h / 2), nb.w = float(w), nb.h = float(h);
    out.push_back(nb);
  }
  return out;
}

core::Tensor to_tensor(const cv::Mat& bgr) {
  const int64_t h = bgr.rows, w = bgr.cols;
  core::Tensor t = core::empty({3, h, w}, core::DType::Float32);
  float* r = t.data<float>();
  float* g = r + h * w;
  float* b = g + h * w;
  for (int64_t y = 0; y < h; ++y) {
    const uint8_t* p = bgr.ptr<uint8_t>(int(y));
    for (int64_t x = 0; x < w; ++x, p += 3) {
      const int64_t i = y * w + x;
      b[i] = float(p[0]) / 255.f;
      g[i] = float(p[1]) / 255.f;
      r[i] = float(p[2]) / 255.f;
    }
  }
  return t;
}

[[noreturn]] void bad_option(const std::string& what, const std::string& got) {
  throw std::invalid_argument("[check_sample_options] expected " + what + ", got " + got);
}

}  // namespace

std::map<int, int> depthmot_visdrone_class_map() {
  return {{1, 0}, {4, 1}, {5, 1}, {6, 1}, {9, 1}};
}

std::map<int, int> single_class_map(const std::vector<int>& classes) {
  std::map<int, int> m;
  for (int c : classes) m[c] = 0;
  return m;
}

void check_sample_options(const SampleOptions& o) {
  if (o.width < 1 || o.height < 1)
    bad_option("a positive input size", std::to_string(o.width) + "x" + std::to_string(o.height));
  if (o.down_ratio < 1) bad_option("down_ratio >= 1", std::to_string(o.down_ratio));
  if (o.width % o.down_ratio || o.height % o.down_ratio)
    bad_option("an input size divisible by down_ratio " + std::to_string(o.down_ratio),
               std::to_string(o.width) + "x" + std::to_string(o.height));
  if (o.frame_gap < 1) bad_option("frame_gap >= 1", std::to_string(o.frame_gap));
  if (o.num_classes < 1) bad_option("num_classes >= 1", std::to_string(o.num_classes));
  if (o.max_objs < 1) bad_option("max_objs >= 1", std::to_string(o.max_objs));
  if (!(o.flip_prob >= 0 && o.flip_prob <= 1)) bad_option("flip_prob in [0, 1]", std::to_string(o.flip_prob));
  if (!(o.hsv_fraction >= 0 && o.hsv_fraction <= 1))
    bad_option("hsv_fraction in [0, 1]", std::to_string(o.hsv_fraction));
  for (const auto& [from, to] : o.class_map)
    if (to < 0 || to >= o.num_classes)
      bad_option("class_map targets in [0, num_classes = " + std::to_string(o.num_classes) + ")",
                 std::to_string(from) + " -> " + std::to_string(to));
  if (!(o.zoom_max >= 1 && o.zoom_max <= 16)) bad_option("zoom_max in [1, 16]", std::to_string(o.zoom_max));
  if (!(o.zoom_min >= 1 && o.zoom_min <= o.zoom_max))
    bad_option("zoom_min in [1, zoom_max = " + std::to_string(o.zoom_max) + "]", std::to_string(o.zoom_min));
  if (!(o.zoom_prob >= 0 && o.zoom_prob <= 1)) bad_option("zoom_prob in [0, 1]", std::to_string(o.zoom_prob));
  if (!(o.appearance_prob >= 0 && o.appearance_prob <= 1))
    bad_option("appearance_prob in [0, 1]", std::to_string(o.appearance_prob));
  if (o.affine && o.for_depth)
    bad_option("affine off for a depth sample (for_depth: the random affine breaks the pinhole model)",
               "affine = true");
}

std::vector<SampleRef> make_sample_refs(const DatasetIndex& index, const SampleOptions& options) {
  if (options.frame_gap < 1)
    throw std::invalid_argument("[make_sample_refs] expected frame_gap >= 1, got " +
                                std::to_string(options.frame_gap));
  std::vector<SampleRef> refs;
  for (size_t s = 0; s < index.sequences.size(); ++s) {
    const auto& frames = index.sequences[s].frames;
    std::map<int, int> by_number;
    for (size_t i = 0; i < frames.size(); ++i) by_number[frames[i].frame] = int(i);
    // The neighbour of frame i at offset `step` (+-1 times the gap), or -1.
    auto neighbour = [&](int i, int step) {
      const int t = frames[size_t(i)].frame;
      auto it = by_number.find(t + step * options.frame_gap);
      if (it != by_number.end()) return it->second;
      if (options.ends == NeighbourPolicy::Skip) return -1;
      for (int d = options.frame_gap - 1; d >= 0; --d)
        if ((it = by_number.find(t + step * d)) != by_number.end()) return it->second;
      return i;
    };
    for (int i = 0; i < int(frames.size()); ++i) {
      const int prev = neighbour(i, -1), next = neighbour(i, 1);
      if (prev < 0 || next < 0) continue;
      refs.push_back(SampleRef{int(s), {prev, i, next}});
    }
  }
  return refs;
}

ResizeMap resize_map(int orig_w, int orig_h, ResizeMode mode, int width, int height) {
  if (orig_w < 1 || orig_h < 1 || width < 1 || height < 1)
    throw std::invalid_argument("[resize_map] expected positive sizes, got " + std::to_string(orig_w) + "x" +
                                std::to_string(orig_h) + " -> " + std::to_string(width) + "x" +
                                std::to_string(height));
  ResizeMap m;
  if (mode == ResizeMode::Plain) {
    m.new_w = width, m.new_h = height;
  } else {
    // Python's round() rounds half to even, as nearbyint does in the default rounding mode.
    const double ratio = std::min(double(height) / orig_h, double(width) / orig_w);
    m.new_w = int(std::nearbyint(orig_w * ratio));
    m.new_h = int(std::nearbyint(orig_h * ratio));
    const double dw = (width - m.new_w) / 2.0, dh = (height - m.new_h) / 2.0;
    m.left = int(std::nearbyint(dw - 0.1));
    m.top = int(std::nearbyint(dh - 0.1));
  }
  m.sx = double(m.new_w) / orig_w, m.sy = double(m.new_h) / orig_h;
  m.tx = m.left, m.ty = m.top;
  return m;
}

uint64_t sample_seed(uint64_t seed, int64_t epoch, int64_t index) {
  using core::splitmix64;
  return splitmix64(splitmix64(splitmix64(seed) ^ uint64_t(epoch)) ^ uint64_t(index));
}

TrainingSample load_sample(const DatasetIndex& index, const SampleRef& ref, const SampleOptions& o,
                           int64_t epoch, int64_t sample_index) {
  check_sample_options(o);
  if (ref.seq < 0 || size_t(ref.seq) >= index.sequences.size())
    throw std::invalid_argument("[load_sample] expected a sequence index < " +
                                std::to_string(index.sequences.size()) + ", got " + std::to_string(ref.seq));
  const SequenceRecord& seq = index.sequences[size_t(ref.seq)];
  for (int f : ref.frames)
    if (f < 0 || size_t(f) >= seq.frames.size())
      throw std::invalid_argument("[load_sample] expected frame indices < " +
                                  std::to_string(seq.frames.size()) + ", got " + std::to_string(f));
  const Draws d = draw(o, sample_seed(o.seed, epoch, sample_index));
  TrainingSample out;
  out.sequence = seq.name;
  out.flipped = o.flip && d.flip;
  const std::array<double, 9> M = affine_matrix(d, o.width, o.height);
  ResizeMap cur_map;
  for (int k = 0; k < 3; ++k) {
    const FrameRecord& fr = seq.frames[size_t(ref.frames[size_t(k)])];
    out.frame_numbers[size_t(k)] = fr.frame;
    // A video frame is copied: the HSV jitter works in place, and the cache's pixels are shared.
    cv::Mat img = fr.video_frame > 0 ? VideoFrameCache::instance().get(fr.image, fr.video_frame).clone()
                                     : core::io::decode_image(fr.image, [](const std::string& p) {
                                         return cv::imread(p, cv::IMREAD_COLOR);
                                       });
    if (img.empty()) throw std::runtime_error(fr.image + ": cannot read image");
    if (o.hsv) hsv_jitter(img, d.hsv_s, d.hsv_v);
    if (k == 1) out.orig_w = img.cols, out.orig_h = img.rows;
    cv::Rect crop(0, 0, img.cols, img.rows);
    if (d.zoom > 1) {
      crop.width = std::max(1, int(std::lround(img.cols / d.zoom)));
      crop.height = std::max(1, int(std::lround(img.rows / d.zoom)));
      crop.x = std::min(int(d.crop_x * (img.cols - crop.width + 1)), img.cols - crop.width);
      crop.y = std::min(int(d.crop_y * (img.rows - crop.height + 1)), img.rows - crop.height);
      img = img(crop);
    }
    ResizeMap m = resize_map(img.cols, img.rows, o.resize, o.width, o.height);
    img = resize_frame(img, m, o);
    appearance(img, d);
    // The map of the original frame's pixels: the crop's offset folded into the translation.
    m.tx -= m.sx * crop.x;
    m.ty -= m.sy * crop.y;
    if (o.affine) {
      cv::Mat warped;
      const cv::Matx33d mm(M.data());
      cv::warpPerspective(img, warped, cv::Mat(mm), cv::Size(o.width, o.height), cv::INTER_LINEAR,
                          cv::BORDER_CONSTANT, cv::Scalar(127.5, 127.5, 127.5));
      img = warped;
    }
    if (out.flipped) cv::flip(img, img, 1);
    out.images[size_t(k)] = to_tensor(img);
    if (k == 1) cur_map = m;
  }

  // Boxes of frame t: class map, resize, affine, flip.
  const FrameRecord& cur = seq.frames[size_t(ref.frames[1])];
  auto map_box = [&](const Annotation& a, int cls) {
    InputBox b;
    b.x = float(a.x * cur_map.sx + cur_map.tx), b.y = float(a.y * cur_map.sy + cur_map.ty);
    b.w = float(a.w * cur_map.sx), b.h = float(a.h * cur_map.sy);
    b.cls = cls, b.id = a.id;
    return b;
  };
  std::vector<InputBox> boxes, ignore;
  for (const Annotation& a : cur.boxes) {
    int cls = a.cls;
    if (!o.class_map.empty()) {
      auto it = o.class_map.find(a.cls);
      if (it == o.class_map.end()) continue;
      cls = it->second;
    }
    boxes.push_back(map_box(a, cls));
  }
  for (const Annotation& a : cur.ignore) ignore.push_back(map_box(a, a.cls));
  if (o.affine) {
    boxes = warp_boxes(boxes, M, d.angle, true);
    ignore = warp_boxes(ignore, M, d.angle, false);
  }
  if (out.flipped)
    for (auto* list : {&boxes, &ignore})
      for (InputBox& b : *list) b.x = float(o.width) - b.x - b.w;
  out.boxes = std::move(boxes);
  out.ignore = std::move(ignore);

  // K of the input: the sequence's calibration (or the normalised default) through the resize (and flip).
  const std::array<double, 4> k0 =
      seq.has_calib ? seq.calib
                    : std::array<double, 4>{o.intrinsics[0] * out.orig_w, o.intrinsics[1] * out.orig_h,
                                            o.intrinsics[2] * out.orig_w, o.intrinsics[3] * out.orig_h};
  const double fx = k0[0] * cur_map.sx, fy = k0[1] * cur_map.sy;
  double cx = k0[2] * cur_map.sx + cur_map.tx;
  const double cy = k0[3] * cur_map.sy + cur_map.ty;
  if (out.flipped) cx = o.width - cx;
  out.K =
      core::from_vector<float>({float(fx), 0.f, float(cx), 0.f, float(fy), float(cy), 0.f, 0.f, 1.f}, {3, 3});

  std::vector<TargetBox> tb;
  tb.reserve(out.boxes.size());
  const float dr = float(o.down_ratio);
  for (const InputBox& b : out.boxes)
    tb.push_back(
        TargetBox{b.cls, b.id, (b.x + b.w * 0.5f) / dr, (b.y + b.h * 0.5f) / dr, b.w / dr, b.h / dr});
  out.targets = build_targets(tb, o.num_classes, o.height / o.down_ratio, o.width / o.down_ratio, o.max_objs,
                              o.ltrb, false);
  return out;
}

}  // namespace depthmot::train
