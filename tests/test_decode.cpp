// Network-output decoding (apps/pipeline/decode.h) against tests/fixtures/decode.safetensors, written by
// tools/fixtures/decode.py with the official FairMOT / DepthMOT code paths in torch and numpy.
//
// Order of equal scores: mot_decode_heat on torch's own sigmoid output must reproduce torch.topk's order
// exactly, ties (plateaus, equal peaks, saturated 1.0 scores and the zero-score tail) included. From logits,
// our expf-based sigmoid may differ from torch's by one float32 ulp, so there the lists must agree position
// by position in score (1e-6) and as sets of detections among near-equal scores; zero-score tail entries
// (never used by any tracker) are compared by count only.

#include <catch2/catch.hpp>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "apps/pipeline/decode.h"
#include "core/core.h"
#include "fixtures.h"

using namespace depthmot;
using Catch::Matchers::Contains;
using depthmot::testing::fixture_tensor;
using depthmot::testing::load_fixture;
using pipeline::RawDetection;

namespace {

// "<prefix><n><suffix>" (built by appending: GCC 12 warns falsely on "literal" + std::to_string(n)).
std::string key_of(char prefix, int64_t n, const char* suffix = "") {
  std::string key(1, prefix);
  key.append(std::to_string(n)).append(suffix);
  return key;
}

const testing::Fixture& fixture() {
  static const testing::Fixture f = load_fixture("decode");
  return f;
}

core::Tensor get(const std::string& key) {
  return fixture_tensor(fixture(), key);
}

std::vector<int64_t> params(const std::string& key) {
  return get(key).to_vector<int64_t>();
}

std::vector<RawDetection> rows_to_dets(const core::Tensor& t) {
  const std::vector<double> v = t.to_vector<double>();
  const int64_t cols = t.size(1);
  std::vector<RawDetection> out(size_t(t.size(0)));
  for (size_t i = 0; i < out.size(); ++i) {
    const double* r = v.data() + i * size_t(cols);
    out[i].x1 = r[0];
    out[i].y1 = r[1];
    out[i].x2 = r[2];
    out[i].y2 = r[3];
    if (cols >= 6) {
      out[i].score = r[4];
      out[i].cls = int(r[5]);
    }
  }
  return out;
}

bool same_box(const RawDetection& a, const RawDetection& b, double tol) {
  return a.cls == b.cls && std::fabs(a.x1 - b.x1) <= tol && std::fabs(a.y1 - b.y1) <= tol &&
         std::fabs(a.x2 - b.x2) <= tol && std::fabs(a.y2 - b.y2) <= tol;
}

std::string det_str(const RawDetection& d) {
  std::ostringstream os;
  os << "(" << d.x1 << ", " << d.y1 << ", " << d.x2 << ", " << d.y2 << ", score " << d.score << ", cls "
     << d.cls << ")";
  return os.str();
}

// Exact order: same class, same score (float32 values), boxes within `tol`, at every position.
void require_same_order(const std::vector<RawDetection>& got, const std::vector<RawDetection>& want,
                        double tol) {
  REQUIRE(got.size() == want.size());
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < got.size(); ++i)
    if (!(got[i].score == want[i].score && same_box(got[i], want[i], tol)) && bad++ == 0) first = i;
  std::ostringstream msg;
  if (bad)
    msg << "first mismatch at " << first << ": got " << det_str(got[first]) << ", want "
        << det_str(want[first]);
  INFO(msg.str());
  CHECK(bad == 0);
}

struct Heads {
  core::Tensor hm, heat, wh, reg;
  int K = 0;
};

Heads decode_case(int n) {
  const std::string key = key_of('d', n);
  const std::vector<int64_t> p = params(key + ".params");  // K, src, wh_channels, has_reg
  const std::string src = key_of('d', p[1]);
  Heads h;
  h.K = int(p[0]);
  h.hm = get(src + ".hm");
  h.heat = get(src + ".heat");
  h.wh = get(src + ".wh").narrow(1, 0, p[2]).contiguous();
  if (p[3]) h.reg = get(src + ".reg");
  return h;
}

constexpr int kDecodeCases = 5;

}  // namespace

TEST_CASE("mot_decode_heat reproduces the official decode, equal scores in torch.topk's order", "[decode]") {
  for (int n = 0; n < kDecodeCases; ++n) {
    const Heads h = decode_case(n);
    INFO("case d" << n << ": hm " << core::shape_str(h.heat.sizes()) << ", wh "
                  << core::shape_str(h.wh.sizes()) << ", reg " << (h.reg.defined() ? "yes" : "no") << ", K "
                  << h.K);
    const std::vector<RawDetection> got = pipeline::mot_decode_heat(h.heat, h.wh, h.reg, h.K);
    const std::vector<RawDetection> want = rows_to_dets(get(key_of('d', n, ".dets")));
    require_same_order(got, want, 1e-4);
    // The boxes are float32 results in both; the equality is exact in practice.
    double worst = 0;
    for (size_t i = 0; i < got.size(); ++i)
      worst = std::max({worst, std::fabs(got[i].x1 - want[i].x1), std::fabs(got[i].y2 - want[i].y2)});
    CHECK(worst == 0.0);
  }
}

TEST_CASE("mot_decode from logits matches the official decode up to float32 sigmoid rounding", "[decode]") {
  for (int n = 0; n < kDecodeCases; ++n) {
    const Heads h = decode_case(n);
    INFO("case d" << n);
    const std::vector<RawDetection> got = pipeline::mot_decode(h.hm, h.wh, h.reg, h.K);
    const std::vector<RawDetection> want = rows_to_dets(get(key_of('d', n, ".dets")));
    REQUIRE(got.size() == want.size());
    std::vector<bool> used(want.size(), false);
    size_t zeros_got = 0, zeros_want = 0, out_of_place = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      INFO("position " << i << ": got " << det_str(got[i]) << ", want " << det_str(want[i]));
      REQUIRE(std::fabs(got[i].score - want[i].score) <= 1e-6);
      zeros_want += want[i].score == 0;
      if (got[i].score == 0) {
        ++zeros_got;
        continue;
      }
      if (same_box(got[i], want[i], 1e-4) && !used[i]) {
        used[i] = true;
        continue;
      }
      ++out_of_place;  // allowed only among near-equal scores
      bool found = false;
      for (size_t j = 0; j < want.size() && !found; ++j)
        if (!used[j] && std::fabs(want[j].score - got[i].score) <= 1e-6 && same_box(got[i], want[j], 1e-4))
          used[j] = found = true;
      REQUIRE(found);
    }
    CHECK(zeros_got == zeros_want);
    INFO("detections out of place among near-equal scores: " << out_of_place);
    CHECK(out_of_place <= got.size() / 20);
  }
}

TEST_CASE("DepthMOT's detection lists: affine post-process, class grouping and the score split", "[decode]") {
  for (int n = 0; n < 2; ++n) {
    const std::string key = key_of('p', n);
    const std::vector<int64_t> p = params(key + ".params");  // src, input_w, input_h, image_w, image_h, conf
    INFO("case " << key);
    const Heads h = decode_case(int(p[0]));
    std::vector<RawDetection> dets = pipeline::mot_decode_heat(h.heat, h.wh, h.reg, h.K);
    pipeline::InputMapping m;
    m.kind = pipeline::InputMapping::kCenterNetAffine;
    m.input_w = int(p[1]);
    m.input_h = int(p[2]);
    m.image_w = int(p[3]);
    m.image_h = int(p[4]);
    pipeline::map_to_image(dets, m);
    pipeline::group_by_class(dets);
    const double conf = double(p[5]) / 1000.0;
    const pipeline::ScoreSplit split = pipeline::split_by_score(dets, conf);
    require_same_order(split.high, rows_to_dets(get(key + ".high")), 1e-4);
    require_same_order(split.second, rows_to_dets(get(key + ".low")), 1e-4);
    const std::vector<RawDetection> high = pipeline::filter_by_score(dets, conf);
    require_same_order(high, split.high, 0.0);
  }
}

TEST_CASE("map_to_image: CenterNet affine, exact letterbox and plain-resize inverses", "[decode]") {
  for (int n = 0; n < 8; ++n) {
    const std::string key = key_of('m', n);
    const std::vector<int64_t> p = params(key + ".params");  // input_w, input_h, image_w, image_h, down_ratio
    INFO("case " << key << ": input " << p[0] << "x" << p[1] << ", image " << p[2] << "x" << p[3]);
    const std::vector<RawDetection> boxes = rows_to_dets(get(key + ".boxes"));
    const struct {
      pipeline::InputMapping::Kind kind;
      const char* name;
      double tol;
    } kinds[] = {{pipeline::InputMapping::kCenterNetAffine, "affine", 1e-4},
                 {pipeline::InputMapping::kLetterbox, "letterbox", 1e-9},
                 {pipeline::InputMapping::kPlainResize, "plain", 1e-9}};
    for (const auto& k : kinds) {
      INFO(k.name);
      std::vector<RawDetection> got = boxes;
      pipeline::map_to_image(got, {k.kind, int(p[0]), int(p[1]), int(p[2]), int(p[3]), int(p[4])});
      const std::vector<RawDetection> want = rows_to_dets(get(key + "." + k.name));
      REQUIRE(got.size() == want.size());
      for (size_t i = 0; i < got.size(); ++i) {
        INFO("box " << i << ": got " << det_str(got[i]) << ", want " << det_str(want[i]));
        const double tol = k.tol * std::max(1.0, std::fabs(want[i].x2) + std::fabs(want[i].y2));
        CHECK(same_box(got[i], want[i], tol));
      }
    }
  }
}

TEST_CASE("map_to_image: the letterbox inverse undoes the letterbox, the affine distorts plain resizes",
          "[decode]") {
  // 1920x1080 letterboxed into 1088x608: r = 608 / 1080, new size 1081x608, left pad round(3.5 - 0.1) = 3.
  const double r = 608.0 / 1080.0;
  std::vector<RawDetection> d = {
      {3.0, 0.0, 3.0 + 1081.0, 608.0, 0.9, 0},
      {3.0 + 100 * 1081.0 / 1920, 50 * r, 3.0 + 700 * 1081.0 / 1920, 900 * r, 0.8, 0}};
  std::vector<RawDetection> lb = d, aff = d;
  pipeline::map_to_image(lb, {pipeline::InputMapping::kLetterbox, 1088, 608, 1920, 1080});
  pipeline::map_to_image(aff, {pipeline::InputMapping::kCenterNetAffine, 1088, 608, 1920, 1080});
  CHECK(lb[0].x1 == Approx(0.0).margin(1e-9));
  CHECK(lb[0].x2 == Approx(1920.0));
  CHECK(lb[0].y2 == Approx(1080.0));
  CHECK(lb[1].x1 == Approx(100.0));
  CHECK(lb[1].y1 == Approx(50.0));
  CHECK(lb[1].x2 == Approx(700.0));
  CHECK(lb[1].y2 == Approx(900.0));
  // FairMOT's own inverse agrees to within one input pixel (1 / r image pixels): only the rounding differs.
  for (size_t i = 0; i < d.size(); ++i) {
    CHECK(std::fabs(aff[i].x1 - lb[i].x1) <= 1 / r);
    CHECK(std::fabs(aff[i].y1 - lb[i].y1) <= 1 / r);
    CHECK(std::fabs(aff[i].x2 - lb[i].x2) <= 1 / r);
    CHECK(std::fabs(aff[i].y2 - lb[i].y2) <= 1 / r);
  }
  // UAVDT 1024x540 plain-resized to 1088x608: the official affine puts the top edge about 16 px too high
  // ((0 - 304) * 1024 / 1088 + 270), the exact inverse at 0; x agrees.
  std::vector<RawDetection> top = {{0.0, 0.0, 1088.0, 304.0, 0.5, 0}};
  std::vector<RawDetection> plain = top;
  pipeline::map_to_image(top, {pipeline::InputMapping::kCenterNetAffine, 1088, 608, 1024, 540});
  pipeline::map_to_image(plain, {pipeline::InputMapping::kPlainResize, 1088, 608, 1024, 540});
  CHECK(top[0].y1 == Approx(-304.0 * 1024 / 1088 + 270).margin(1e-4));
  CHECK(top[0].y1 == Approx(-16.1176).margin(1e-3));
  CHECK(plain[0].y1 == 0.0);
  CHECK(top[0].y2 == Approx(270.0).margin(1e-4));  // the centre row is fixed
  CHECK(top[0].x1 == Approx(plain[0].x1).margin(1e-4));
  CHECK(top[0].x2 == Approx(plain[0].x2).margin(1e-4));
}

TEST_CASE("upsample_nearest reads PyTorch's nearest source pixels (152x272 -> 1080x1920 and others)",
          "[decode]") {
  for (int n = 0; n < 12; ++n) {
    const std::string key = key_of('u', n);
    const std::vector<int64_t> p = params(key + ".params");  // in_h, in_w, out_h, out_w
    INFO("case " << key << ": " << p[0] << "x" << p[1] << " -> " << p[2] << "x" << p[3]);
    const core::Tensor src =
        core::arange(0, double(p[0] * p[1]), 1, core::DType::Float32).view({1, 1, p[0], p[1]});
    const pipeline::FloatImage img = pipeline::upsample_nearest(src, int(p[3]), int(p[2]));
    REQUIRE(img.width == p[3]);
    REQUIRE(img.height == p[2]);
    const std::vector<int64_t> rows = get(key + ".rows").to_vector<int64_t>();
    const std::vector<int64_t> cols = get(key + ".cols").to_vector<int64_t>();
    REQUIRE(int64_t(rows.size()) == p[2]);
    REQUIRE(int64_t(cols.size()) == p[3]);
    int64_t bad = 0;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x)
        bad += int64_t(img.data[size_t(y) * size_t(img.width) + size_t(x)]) !=
               rows[size_t(y)] * p[1] + cols[size_t(x)];
    CHECK(bad == 0);
  }
}

TEST_CASE("box_depth follows DepthMOT's _get_depth on an upsampled map, boxes on every border", "[decode]") {
  const std::vector<int64_t> p = params("b.params");  // image_h, image_w
  const pipeline::FloatImage img = pipeline::upsample_nearest(get("b.disp"), int(p[1]), int(p[0]));
  const std::vector<RawDetection> boxes = rows_to_dets(get("b.boxes"));
  const std::vector<double> mean = get("b.mean").to_vector<double>();
  const std::vector<double> value = get("b.value").to_vector<double>();
  REQUIRE(boxes.size() == mean.size());
  for (size_t i = 0; i < boxes.size(); ++i) {
    const RawDetection& b = boxes[i];
    INFO("box " << i << " " << det_str(b));
    const double m = pipeline::box_mean_disparity(img, b.x1, b.y1, b.x2, b.y2);
    const double v = pipeline::box_depth(img, b.x1, b.y1, b.x2, b.y2);
    if (std::isnan(mean[i])) {
      CHECK(std::isnan(m));
      CHECK(std::isnan(v));
    } else {
      CHECK(m == Approx(mean[i]).margin(1e-6));
      CHECK(v == value[i]);
    }
  }
}

TEST_CASE("box_depth: Python slicing and indexing, half-to-even rounding, NaN for empty slices", "[decode]") {
  pipeline::FloatImage img;  // 4 wide, 3 high, value 10 y + x
  img.width = 4;
  img.height = 3;
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) img.data.push_back(float(10 * y + x));
  CHECK(img.at(3, 2) == 23.0f);
  const auto mean = [&](double x1, double x2, double y2) {
    return pipeline::box_mean_disparity(img, x1, 0.0, x2, y2);
  };
  CHECK(mean(-5.0, 1.9, 2.5) == 20.5);       // x0 clamps to 0, columns 0..1 of row 2
  CHECK(mean(0.0, 3.0, 7.0) == 21.5);        // y clamps to the last row
  CHECK(mean(1.0, 1.0, -1.0) == 21.0);       // y = -1 -> row 2
  CHECK(mean(1.0, 1.0, -3.0) == 1.0);        // y = -3 -> row 0
  CHECK(std::isnan(mean(1.0, 1.0, -4.0)));   // the official raises IndexError
  CHECK(mean(1.0, 1.0, -0.7) == 1.0);        // truncation toward zero: row 0
  CHECK(mean(-9.0, -2.0, 0.0) == 1.0);       // stop -1 -> 3: columns 0..2
  CHECK(std::isnan(mean(-9.0, -1.0, 0.0)));  // stop 0: empty
  CHECK(std::isnan(mean(-9.0, -1.5, 0.0)));  // -1.5 -> -1: empty
  CHECK(mean(-9.0, -4.0, 0.0) == 0.0);       // stop -3 -> 1: column 0
  CHECK(std::isnan(mean(-9.0, -5.0, 0.0)));  // stop -4 -> 0: empty
  CHECK(std::isnan(mean(4.0, 9.0, 0.0)));    // x0 = width: empty
  CHECK(mean(3.0, 100.0, 0.0) == 3.0);       // the last column
  CHECK(std::isnan(mean(2.0, 1.0, 0.0)));    // x0 > x1
  CHECK(std::isnan(mean(std::nan(""), 1.0, 0.0)));
  CHECK(pipeline::box_mean_disparity(img, 0.0, 1e9, 1.0, 1.0) ==
        pipeline::box_mean_disparity(img, 0.0, -7.0, 1.0, 1.0));
  CHECK(pipeline::box_depth(img, 0.0, 0.0, 1.0, 1.0) == 10500.0);
  CHECK(std::isnan(pipeline::box_depth(img, 9.0, 0.0, 10.0, 1.0)));
  CHECK_THROWS_WITH(img.at(4, 0), Contains("[FloatImage::at]"));
  CHECK_THROWS_AS(img.at(0, -1), std::invalid_argument);

  // Python's round: 1000 * 0.0625 = 62.5 -> 62, 187.5 -> 188; float32 0.0025 is 0.00249999994 -> 2.
  pipeline::FloatImage flat;
  flat.width = 2;
  flat.height = 1;
  const std::pair<float, double> cases[] = {{0.0625f, 62.0}, {0.1875f, 188.0}, {0.3125f, 312.0},
                                            {0.0025f, 2.0},  {0.0015f, 2.0},   {1.0f, 1000.0}};
  for (const auto& [v, want] : cases) {
    flat.data = {v, v};
    INFO("disparity " << v);
    CHECK(pipeline::box_depth(flat, 0, 0, 1, 0) == want);
  }
  pipeline::FloatImage bad;
  bad.width = 2;
  bad.height = 2;
  CHECK_THROWS_WITH(pipeline::box_depth(bad, 0, 0, 1, 1), Contains("[box_mean_disparity]"));
}

TEST_CASE("disparity_to_depth matches torch's disp_to_depth(disp, 0.1, 500) bit for bit", "[decode]") {
  const pipeline::FloatImage disp = pipeline::upsample_nearest(get("b.disp"), 53, 37);  // same size: a copy
  const std::vector<float> want = get("b.depth").to_vector<float>();
  const pipeline::FloatImage depth = pipeline::disparity_to_depth(disp);
  REQUIRE(depth.data.size() == want.size());
  size_t bad = 0;
  for (size_t i = 0; i < want.size(); ++i) bad += depth.data[i] != want[i];
  CHECK(bad == 0);
  pipeline::FloatImage ends;
  ends.width = 2;
  ends.height = 1;
  ends.data = {0.0f, 1.0f};
  const pipeline::FloatImage d = pipeline::disparity_to_depth(ends);
  CHECK(d.data[0] == Approx(500.0).epsilon(1e-6));
  CHECK(d.data[1] == Approx(0.1).epsilon(1e-6));
  CHECK(pipeline::disparity_to_depth(ends, 0.1, 100).data[0] == Approx(100.0).epsilon(1e-6));
  CHECK_THROWS_WITH(pipeline::disparity_to_depth(ends, 1.0, 1.0), Contains("[disparity_to_depth]"));
}

TEST_CASE("mot_decode on a hand-made grid: plateaus survive NMS, K is clamped, centres and scaling",
          "[decode]") {
  // 1 class, 3 x 4 grid. Logit 2 on a 1x2 plateau at (x 1..2, y 1), an isolated 1 at the corner (3, 0)
  // that is bigger than its in-image neighbours, -3 elsewhere.
  core::Tensor hm = core::full({1, 1, 3, 4}, -3.0);
  hm.set({0, 0, 1, 1}, 2.0);
  hm.set({0, 0, 1, 2}, 2.0);
  hm.set({0, 0, 0, 3}, 1.0);  // next to the plateau (2, 1): suppressed
  hm.set({0, 0, 2, 0}, 1.0);  // only -3 and the plateau pixel (1, 1) around it: suppressed too
  core::Tensor wh = core::zeros({1, 2, 3, 4});
  wh.fill_(2.0);
  const std::vector<RawDetection> d = pipeline::mot_decode(hm, wh, core::Tensor(), 100, 4);
  REQUIRE(d.size() == 12);  // K clamped to H W
  const float s2 = 1.0f / (1.0f + std::exp(-2.0f));
  CHECK(d[0].score == double(s2));
  CHECK(d[1].score == double(s2));
  for (size_t i = 2; i < d.size(); ++i) CHECK(d[i].score == 0.0);
  // No reg: centre = grid + 0.5; wh / 2 = 1; times 4.
  const bool first_is_left = d[0].x1 < d[1].x1;
  const RawDetection& left = first_is_left ? d[0] : d[1];
  CHECK(left.x1 == (1.5 - 1.0) * 4);
  CHECK(left.x2 == (1.5 + 1.0) * 4);
  CHECK(left.y1 == (1.5 - 1.0) * 4);
  CHECK(left.y2 == (1.5 + 1.0) * 4);
  // Float64 heads give the same result (read as float32).
  const std::vector<RawDetection> d64 =
      pipeline::mot_decode(hm.to(core::DType::Float64), wh.to(core::DType::Float64), core::Tensor(), 100, 4);
  require_same_order(d64, d, 0.0);
  // down_ratio 1 keeps grid units.
  const std::vector<RawDetection> g = pipeline::mot_decode(hm, wh, core::Tensor(), 2, 1);
  REQUIRE(g.size() == 2);
  CHECK(std::min(g[0].x1, g[1].x1) == 0.5);
}

TEST_CASE("filter_by_score and split_by_score are strict at their thresholds, group_by_class is stable",
          "[decode]") {
  std::vector<RawDetection> d = {{0, 0, 1, 1, 0.9, 1}, {0, 0, 2, 2, 0.4, 0}, {0, 0, 3, 3, 0.1, 1},
                                 {0, 0, 4, 4, 0.7, 0}, {0, 0, 5, 5, 0.2, 1}, {0, 0, 6, 6, 0.05, 0}};
  const std::vector<RawDetection> f = pipeline::filter_by_score(d, 0.4);
  REQUIRE(f.size() == 2);
  CHECK(f[0].x2 == 1);
  CHECK(f[1].x2 == 4);
  const pipeline::ScoreSplit s = pipeline::split_by_score(d, 0.4);
  REQUIRE(s.high.size() == 2);
  REQUIRE(s.second.size() == 2);  // 0.4 (= conf_thres) and 0.2; 0.1 is not > 0.1
  CHECK(s.second[0].x2 == 2);
  CHECK(s.second[1].x2 == 5);
  CHECK(pipeline::split_by_score(d, 0.1).second.empty());
  pipeline::group_by_class(d);
  const double want_x2[] = {2, 4, 6, 1, 3, 5};
  for (size_t i = 0; i < d.size(); ++i) CHECK(d[i].x2 == want_x2[i]);
}

TEST_CASE("mot_decode and friends reject wrong shapes, naming the op and both shapes", "[decode]") {
  const core::Tensor hm = core::zeros({1, 1, 38, 68}), wh = core::zeros({1, 4, 38, 68});
  const core::Tensor reg = core::zeros({1, 2, 38, 68});
  CHECK_NOTHROW(pipeline::mot_decode(hm, wh, reg, 5));
  CHECK_THROWS_WITH(
      pipeline::mot_decode(hm, core::zeros({1, 3, 38, 68}), reg),
      Contains("[mot_decode]") && Contains("wh") && Contains("[1, 1, 38, 68]") && Contains("[1, 3, 38, 68]"));
  CHECK_THROWS_WITH(pipeline::mot_decode(hm, core::zeros({1, 4, 38, 67}), reg),
                    Contains("[1, 1, 38, 68]") && Contains("[1, 4, 38, 67]"));
  CHECK_THROWS_WITH(pipeline::mot_decode(hm, wh, core::zeros({1, 2, 19, 34})),
                    Contains("[mot_decode]") && Contains("reg") && Contains("[1, 1, 38, 68]") &&
                        Contains("[1, 2, 19, 34]"));
  CHECK_THROWS_WITH(pipeline::mot_decode(core::zeros({2, 1, 38, 68}), wh, reg),
                    Contains("[mot_decode]") && Contains("[2, 1, 38, 68]"));
  CHECK_THROWS_WITH(pipeline::mot_decode(core::zeros({1, 38, 68}), wh, reg), Contains("[1, 38, 68]"));
  CHECK_THROWS_WITH(pipeline::mot_decode(hm, core::Tensor(), reg),
                    Contains("[mot_decode]") && Contains("undefined"));
  CHECK_THROWS_WITH(pipeline::mot_decode(hm, core::zeros({1, 4, 38, 68}, core::DType::Int64), reg),
                    Contains("int64"));
  CHECK_THROWS_WITH(pipeline::mot_decode(hm, wh, reg, 0), Contains("K = 0"));
  CHECK_THROWS_WITH(pipeline::mot_decode_heat(hm, core::zeros({1, 3, 38, 68}), reg),
                    Contains("[mot_decode_heat]"));
  CHECK_THROWS_WITH(pipeline::upsample_nearest(core::zeros({1, 2, 4, 4}), 8, 8),
                    Contains("[upsample_nearest]") && Contains("[1, 2, 4, 4]"));
  CHECK_THROWS_WITH(pipeline::upsample_nearest(core::zeros({1, 1, 4, 4}), 0, 8), Contains("0x8"));
  std::vector<RawDetection> d(1);
  CHECK_THROWS_WITH(pipeline::map_to_image(d, {pipeline::InputMapping::kPlainResize, 0, 608, 1920, 1080}),
                    Contains("[map_to_image]") && Contains("input 0x608"));
  CHECK_THROWS_WITH(pipeline::map_to_image(d, {pipeline::InputMapping::kCenterNetAffine, 2, 608, 1920, 1080}),
                    Contains("[map_to_image]"));
}
