// The synthetic drone world (train/synth/world.h, render.h) and the depthmot-synth writer (train/synth/io.h).
#include <omp.h>

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "tests/fixtures.h"
#include "train/datasets.h"
#include "train/synth/io.h"
#include "train/synth/render.h"
#include "train/synth/world.h"

namespace {

using namespace depthmot::train::synth;
namespace fs = std::filesystem;

WorldOptions tiny_options(uint64_t seed, int objects = 20) {
  WorldOptions o;
  o.seed = seed;
  o.width = 160, o.height = 96;
  o.frames = 4;
  o.objects = objects;
  o.altitude = 25;
  return o;
}

/// Camera-frame ray (z = 1) through the centre of pixel (col, row).
Eigen::Vector3d pixel_ray(const Intrinsics& k, int col, int row) {
  return Eigen::Vector3d((col + 0.5 - k.cx) / k.fx, (row + 0.5 - k.cy) / k.fy, 1);
}

/// Bilinear RGB sample at continuous image point (u, v); false when a neighbour is outside the image, on an
/// object or on the sky.
bool sample_static(const Frame& f, double u, double v, double rgb[3]) {
  const double x = u - 0.5, y = v - 0.5;
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= f.width || y0 + 1 >= f.height) return false;
  const double tx = x - x0, ty = y - y0;
  rgb[0] = rgb[1] = rgb[2] = 0;
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const size_t p = static_cast<size_t>(y0 + dy) * f.width + x0 + dx;
      if (f.instance[p] != 0 || f.depth[p] <= 0) return false;
      const double w = (dx ? tx : 1 - tx) * (dy ? ty : 1 - ty);
      for (int c = 0; c < 3; ++c) rgb[c] += w * f.rgb[p * 3 + c];
    }
  }
  return true;
}

/// Mean absolute colour error (levels) of frame `b` predicted from frame `a` with b's depth and both poses,
/// over static ground pixels seen in both; `count` = pixels compared. With `identity` the pixel is compared
/// with the same location of `a` (no motion model).
double reprojection_error(const Frame& a, const Frame& b, bool identity, int64_t& count) {
  const Eigen::Matrix3d ra_t = a.pose.rotation.transpose();
  double sum = 0;
  count = 0;
  for (int r = 0; r < b.height; ++r) {
    for (int c = 0; c < b.width; ++c) {
      const size_t p = static_cast<size_t>(r) * b.width + c;
      if (b.instance[p] != 0 || b.depth[p] <= 0) continue;
      double u = c + 0.5, v = r + 0.5;
      if (!identity) {
        const Eigen::Vector3d xw =
            b.pose.rotation * (pixel_ray(b.intrinsics, c, r) * b.depth[p]) + b.pose.translation;
        const Eigen::Vector3d xa = ra_t * (xw - a.pose.translation);
        if (xa.z() <= 0) continue;
        u = a.intrinsics.fx * xa.x() / xa.z() + a.intrinsics.cx;
        v = a.intrinsics.fy * xa.y() / xa.z() + a.intrinsics.cy;
      }
      double rgb[3];
      if (!sample_static(a, u, v, rgb)) continue;
      for (int k = 0; k < 3; ++k) sum += std::abs(rgb[k] - b.rgb[p * 3 + k]);
      ++count;
    }
  }
  return count > 0 ? sum / (3.0 * count) : 1e9;
}

/// A hand-built world of one frame: camera at `eye` looking along heading `yaw` with depression `pitch`.
World one_frame_world(int width, int height, const Eigen::Vector3d& eye, double yaw, double pitch,
                      const std::vector<ObjectState>& objects) {
  World w;
  w.options = tiny_options(1, 0);
  w.options.width = width, w.options.height = height, w.options.frames = 1;
  w.intrinsics = intrinsics_for(width, height, 70);
  Pose p;
  p.rotation = look_rotation(yaw, pitch, 0);
  p.translation = eye;
  w.poses = {p};
  w.objects = {objects};
  return w;
}

ObjectState make_object(int id, ObjectClass cls, double x, double y, double length, double width,
                        double height) {
  ObjectState s;
  s.id = id, s.cls = cls, s.x = x, s.y = y, s.heading = 0;
  s.length = length, s.width = width, s.height = height;
  s.look = 7u * id;
  return s;
}

int64_t count_id(const Frame& f, int id) {
  return std::count(f.instance.begin(), f.instance.end(), id);
}

const ObjectView* find_view(const Frame& f, int id) {
  for (const ObjectView& v : f.views)
    if (v.id == id) return &v;
  return nullptr;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST_CASE("synth ground depth is the analytic camera-frame z of the ray-plane intersection", "[synth]") {
  WorldOptions o = tiny_options(3, 0);
  o.pitch_deg = 15;  // the horizon is in view
  const World w = make_world(o);
  const Frame f = render_frame(w, 2);
  const Eigen::Vector3d n = f.pose.rotation.transpose() * Eigen::Vector3d::UnitZ();  // ground normal, camera
  int64_t ground = 0, sky = 0;
  double worst = 0;
  for (int r = 0; r < f.height; ++r) {
    for (int c = 0; c < f.width; ++c) {
      const double denom = n.dot(pixel_ray(f.intrinsics, c, r));
      const float d = f.depth[static_cast<size_t>(r) * f.width + c];
      if (std::abs(denom) < 1e-4) continue;  // at the horizon
      if (denom > 0) {
        CHECK(d == 0.0f);
        ++sky;
        continue;
      }
      const double z = -f.pose.translation.z() / denom;
      worst = std::max(worst, std::abs(d - z) / z);
      ++ground;
    }
  }
  INFO("worst relative error " << worst);
  CHECK(ground > 1000);
  CHECK(sky > 100);
  CHECK(worst <= 1e-6);  // float rounding of a double computation
}

TEST_CASE("synth annotation boxes are the projected cuboid corners of unoccluded untruncated objects",
          "[synth]") {
  WorldOptions o = tiny_options(5, 40);
  o.width = 240, o.height = 160;
  const World w = make_world(o);
  int checked = 0;
  for (int i = 0; i < w.frames(); i += 3) {
    const Frame f = render_frame(w, i);
    const Eigen::Matrix3d rt = f.pose.rotation.transpose();
    for (const depthmot::train::Annotation& a : f.annotations) {
      const ObjectState* s = nullptr;
      for (const ObjectState& cand : w.objects[i])
        if (cand.id == a.id) s = &cand;
      REQUIRE(s != nullptr);
      CHECK(a.cls == visdrone_category(s->cls));
      CHECK(a.score == 1.0f);
      // Every instance pixel lies inside the box.
      for (int r = 0; r < f.height; ++r)
        for (int c = 0; c < f.width; ++c)
          if (f.instance[static_cast<size_t>(r) * f.width + c] == a.id) {
            CHECK(c + 0.5 >= a.x);
            CHECK(c + 0.5 <= a.x + a.w);
            CHECK(r + 0.5 >= a.y);
            CHECK(r + 0.5 <= a.y + a.h);
          }
      if (a.truncation != 0 || a.occlusion != 0) continue;
      double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
      for (const Eigen::Vector3d& corner : s->corners()) {
        const Eigen::Vector3d p = rt * (corner - f.pose.translation);
        REQUIRE(p.z() > 0);
        const double u = f.intrinsics.fx * p.x() / p.z() + f.intrinsics.cx;
        const double v = f.intrinsics.fy * p.y() / p.z() + f.intrinsics.cy;
        x0 = std::min(x0, u), x1 = std::max(x1, u), y0 = std::min(y0, v), y1 = std::max(y1, v);
      }
      CHECK(std::abs(a.x - x0) <= 1);
      CHECK(std::abs(a.y - y0) <= 1);
      CHECK(std::abs(a.x + a.w - x1) <= 1);
      CHECK(std::abs(a.y + a.h - y1) <= 1);
      ++checked;
    }
  }
  CHECK(checked >= 5);
}

TEST_CASE("synth frames reproject into the next frame with true depth and poses, also on a jerk", "[synth]") {
  WorldOptions o = tiny_options(11, 25);
  o.width = 192, o.height = 112;
  o.frames = 10;
  o.fps = 10;  // ~1 m of camera motion per frame
  o.jerk = 3;
  o.jerk_rate = 0.3;
  const World w = make_world(o);
  REQUIRE(!w.jerk_frames.empty());
  const int jerk_index = w.jerk_frames.front() - 1;  // 0-based index of the first jerked frame
  REQUIRE(jerk_index >= 1);
  for (int b : {1, jerk_index}) {
    const Frame fa = render_frame(w, b - 1), fb = render_frame(w, b);
    int64_t n = 0, n_identity = 0;
    const double err = reprojection_error(fa, fb, false, n);
    const double err_identity = reprojection_error(fa, fb, true, n_identity);
    INFO("frame " << b + 1 << ": error " << err << " on " << n << " px, identity warp " << err_identity);
    CHECK(n > static_cast<int64_t>(o.width) * o.height / 2);
    CHECK(err < 2.5);
    CHECK(err * 3 < err_identity);
  }
}

TEST_CASE("synth rendering is deterministic, independent of threads, and changes with the seed", "[synth]") {
  const World w1 = make_world(tiny_options(21, 30)), w2 = make_world(tiny_options(21, 30));
  const World w3 = make_world(tiny_options(22, 30));
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const Frame serial = render_frame(w1, 3);
  omp_set_num_threads(std::max(2, threads));
  const Frame a = render_frame(w1, 3), b = render_frame(w2, 3), c = render_frame(w3, 3);
  omp_set_num_threads(threads);
  CHECK(a.rgb == serial.rgb);
  CHECK(a.depth == serial.depth);
  CHECK(a.instance == serial.instance);
  CHECK(a.rgb == b.rgb);
  CHECK(a.depth == b.depth);
  CHECK(a.instance == b.instance);
  REQUIRE(a.annotations.size() == b.annotations.size());
  for (size_t i = 0; i < a.annotations.size(); ++i) {
    CHECK(a.annotations[i].id == b.annotations[i].id);
    CHECK(a.annotations[i].x == b.annotations[i].x);
    CHECK(a.annotations[i].h == b.annotations[i].h);
  }
  CHECK(a.rgb != c.rgb);
  CHECK(a.pose.translation != c.pose.translation);
}

TEST_CASE("synth world objects have realistic sizes, unique ids and stay on the ground", "[synth]") {
  const World w = make_world(tiny_options(4, 60));
  REQUIRE(w.objects.size() == 4u);
  REQUIRE(w.objects[0].size() >= 50u);  // placement may drop a few in full lanes
  std::vector<int> ids;
  for (const ObjectState& s : w.objects[0]) {
    ids.push_back(s.id);
    if (s.cls == ObjectClass::kPedestrian) {  // square standing, 1.5 times as long walking
      CHECK(s.width >= 0.45);
      CHECK(s.width <= 0.6);
      CHECK(s.length == Approx(s.gait_amplitude > 0 ? 1.5 * s.width : s.width));
    } else {
      const double expected_length = s.cls == ObjectClass::kCar     ? 4.5
                                     : s.cls == ObjectClass::kVan   ? 5.0
                                     : s.cls == ObjectClass::kTruck ? 8.0
                                                                    : 12.0;
      CHECK(std::abs(s.length - expected_length) <= 0.1 * expected_length + 0.06);
    }
    for (const Eigen::Vector3d& corner : s.corners()) CHECK(corner.z() >= 0);
  }
  std::sort(ids.begin(), ids.end());
  for (size_t i = 0; i < ids.size(); ++i) CHECK(ids[i] == static_cast<int>(i) + 1);
  // Vehicles move along their heading at road speeds; a walking pedestrian's gait advances one cycle per
  // kStride m walked along its sidewalk.
  int walking = 0;
  for (size_t i = 0; i < w.objects[0].size(); ++i) {
    const ObjectState &s0 = w.objects[0][i], &s1 = w.objects[1][i];
    if (s0.cls == ObjectClass::kPedestrian) {
      if (s0.gait_amplitude == 0) {
        CHECK(s1.gait_phase == s0.gait_phase);
        continue;
      }
      ++walking;
      const double along = std::max(std::abs(s1.x - s0.x), std::abs(s1.y - s0.y));  // roads run along X or Y
      CHECK(s1.gait_phase - s0.gait_phase == Approx(2 * M_PI * along / kStride).margin(1e-9));
      continue;
    }
    const double dx = s1.x - s0.x, dy = s1.y - s0.y, speed = std::hypot(dx, dy) * w.options.fps;
    CHECK(speed > 3);
    CHECK(speed < 20);
    CHECK(std::abs(dx * std::sin(s0.heading) - dy * std::cos(s0.heading)) < 1e-9);
  }
  CHECK(walking >= 3);
}

TEST_CASE("synth pedestrian bodies lie inside their cuboid at every gait phase", "[synth]") {
  for (double width : {0.45, 0.6}) {
    for (double amplitude : {0.0, 1.0}) {
      for (int k = 0; k < 16; ++k) {
        ObjectState s = make_object(1, ObjectClass::kPedestrian, 0, 0, (amplitude > 0 ? 1.5 : 1) * width,
                                    width, k % 2 ? 1.6 : 1.9);
        s.gait_amplitude = amplitude, s.gait_phase = k * M_PI / 8;
        const std::array<BodyPart, kBodyParts> parts = body_parts(s);
        double max_swing = 0;
        for (int i = 0; i < kBodyParts; ++i) {
          const BodyPart& p = parts[i];
          const Eigen::Vector3d lo = p.kind == BodyPart::kEllipsoid ? Eigen::Vector3d(p.a - p.radii)
                                                                    : p.a.cwiseMin(p.b).array() - p.radius;
          const Eigen::Vector3d hi = p.kind == BodyPart::kEllipsoid ? Eigen::Vector3d(p.a + p.radii)
                                                                    : p.a.cwiseMax(p.b).array() + p.radius;
          CHECK(lo.x() >= -s.length / 2 - 1e-12);
          CHECK(hi.x() <= s.length / 2 + 1e-12);
          CHECK(lo.y() >= -s.width / 2 - 1e-12);
          CHECK(hi.y() <= s.width / 2 + 1e-12);
          CHECK(lo.z() >= -1e-12);
          CHECK(hi.z() <= s.height + 1e-12);
          if (i >= kLeftLeg) max_swing = std::max(max_swing, std::abs(p.b.x() - p.a.x()));
        }
        CHECK(parts[kHead].a.z() > parts[kTorso].b.z());
        if (amplitude == 0 || k % 8 == 0) CHECK(max_swing < 1e-12);                           // legs together
        if (amplitude > 0 && std::abs(std::sin(s.gait_phase)) > 0.9) CHECK(max_swing > 0.2);  // mid-stride
      }
    }
  }
}

TEST_CASE(
    "synth pedestrians are drawn as walking bodies: legs apart mid-stride, head narrower than shoulders",
    "[synth]") {
  // Seen from the side at eye level, 6 m away: the pedestrian walks along X, the camera looks along +Y.
  ObjectState walker = make_object(1, ObjectClass::kPedestrian, 0, 0, 0.825, 0.55, 1.8);
  walker.gait_amplitude = 1, walker.gait_phase = M_PI / 2;  // mid-stride
  ObjectState box = walker;
  box.cls = ObjectClass::kCar;  // the same cuboid, drawn as a box
  const Eigen::Vector3d eye(0, -6, 1.2);
  const World w = one_frame_world(240, 240, eye, M_PI / 2, 1e-3, {walker});
  const World wb = one_frame_world(240, 240, eye, M_PI / 2, 1e-3, {box});
  const Frame f = render_frame(w, 0), fb = render_frame(wb, 0);
  REQUIRE(f.annotations.size() == 1u);
  REQUIRE(fb.annotations.size() == 1u);
  const depthmot::train::Annotation &a = f.annotations[0], &ab = fb.annotations[0];
  CHECK(a.x == ab.x);  // the annotation bounds the cuboid
  CHECK(a.w == ab.w);
  CHECK(a.h == ab.h);
  const int64_t body = count_id(f, 1), cuboid = count_id(fb, 1);
  CHECK(body > cuboid / 5);
  CHECK(body < cuboid / 2);
  // Per-row runs of body pixels: the feet row has two (the legs apart), the head is narrower than the
  // shoulders, and no body pixel is nearer than the cuboid's front face at that pixel.
  auto runs_and_width = [&](const Frame& f, double z_world, int& runs, int& width) {
    const Eigen::Vector3d p = f.pose.rotation.transpose() * (Eigen::Vector3d(0, 0, z_world) - eye);
    const int r = static_cast<int>(f.intrinsics.fy * p.y() / p.z() + f.intrinsics.cy);
    runs = width = 0;
    bool in = false;
    for (int c = 0; c < f.width; ++c) {
      const bool on = f.instance[static_cast<size_t>(r) * f.width + c] == 1;
      runs += on && !in;
      width += on;
      in = on;
    }
  };
  int runs = 0, feet_width = 0, head_width = 0, shoulder_width = 0;
  runs_and_width(f, 0.15, runs, feet_width);
  CHECK(runs == 2);
  ObjectState facing = walker;  // seen from behind: the shoulders' full width
  facing.heading = M_PI / 2;
  const Frame ff = render_frame(one_frame_world(240, 240, eye, M_PI / 2, 1e-3, {facing}), 0);
  runs_and_width(ff, 1.8 - 0.1, runs, head_width);
  CHECK(runs == 1);
  runs_and_width(ff, 1.8 * 0.8, runs, shoulder_width);
  CHECK(head_width > 0);
  CHECK(shoulder_width > 2 * head_width);
  for (size_t p = 0; p < f.instance.size(); ++p)
    if (f.instance[p] == 1) {
      REQUIRE(fb.instance[p] == 1);
      CHECK(f.depth[p] >= fb.depth[p] - 1e-4f);
      CHECK(f.depth[p] <= fb.depth[p] + 0.85f);
    }
  // The head's nearest point, where the ray through the head's centre meets it: the ellipsoid's y semi-axis
  // in front of the centre.
  const BodyPart head = body_parts(walker)[kHead];
  const Eigen::Vector3d hc = f.pose.rotation.transpose() * (head.a - eye);
  const int hcol = static_cast<int>(f.intrinsics.fx * hc.x() / hc.z() + f.intrinsics.cx);
  const int hrow = static_cast<int>(f.intrinsics.fy * hc.y() / hc.z() + f.intrinsics.cy);
  CHECK(f.depth[static_cast<size_t>(hrow) * f.width + hcol] == Approx(hc.z() - head.radii.y()).margin(0.01));
  // Standing, the legs are together: one run at the feet.
  walker.gait_amplitude = 0, walker.length = walker.width;
  const Frame fs = render_frame(one_frame_world(240, 240, eye, M_PI / 2, 1e-3, {walker}), 0);
  runs_and_width(fs, 0.15, runs, feet_width);
  CHECK(runs == 1);
  CHECK(feet_width > 0);
}

TEST_CASE("synth street camera: beyond a sidewalk, moving along the road, looking 35 degrees across it",
          "[synth]") {
  WorldOptions o = tiny_options(3, 10);
  o.street = true, o.altitude = 1.7, o.pitch_deg = 5, o.speed = 1, o.yaw_amplitude_deg = 10, o.frames = 30;
  const World w = make_world(o);
  const double lateral = kRoadHalfWidth + kSidewalkWidth + 1.5;
  for (int i = 0; i < w.frames(); ++i) {
    const Pose& p = w.poses[i];
    CHECK(std::abs(p.translation.y()) == Approx(lateral));
    CHECK(p.translation.z() == Approx(1.7).epsilon(0.09));
    const Eigen::Vector3d forward = p.rotation.col(2);
    const double travel = p.translation.y() < 0 ? 0 : M_PI;  // on the right of the direction of travel
    double off = std::atan2(forward.y(), forward.x()) - travel;
    off = std::remainder(off, 2 * M_PI);
    CHECK(off * 180 / M_PI >= 35 - 10 - 1e-9);
    CHECK(off * 180 / M_PI <= 35 + 10 + 1e-9);
    // It looks across the road (towards Y = 0).
    CHECK(forward.y() * p.translation.y() < 0);
    if (i > 0) {
      CHECK(std::abs(p.translation.x() - w.poses[i - 1].translation.x()) == Approx(1.0 / o.fps));
      CHECK(p.translation.y() == w.poses[i - 1].translation.y());
    }
  }
}

TEST_CASE("synth occlusion flags: an object hidden behind a bus, compared with it rendered alone",
          "[synth]") {
  const Eigen::Vector3d eye(0, -20, 10);
  const double yaw = M_PI / 2, pitch = 25 * M_PI / 180;
  const ObjectState bus = make_object(1, ObjectClass::kBus, 0, 0, 12, 2.5, 3.2);
  const ObjectState hidden = make_object(2, ObjectClass::kCar, 0, 4, 4.5, 1.8, 1.5);
  const ObjectState partial = make_object(3, ObjectClass::kCar, 6, 4, 4.5, 1.8, 1.5);
  const Frame f = render_frame(one_frame_world(160, 120, eye, yaw, pitch, {bus, hidden, partial}), 0);
  const Frame hidden_alone = render_frame(one_frame_world(160, 120, eye, yaw, pitch, {hidden}), 0);
  const Frame partial_alone = render_frame(one_frame_world(160, 120, eye, yaw, pitch, {partial}), 0);

  const ObjectView* vb = find_view(f, 1);
  const ObjectView* vh = find_view(f, 2);
  const ObjectView* vp = find_view(f, 3);
  REQUIRE(vb != nullptr);
  REQUIRE(vh != nullptr);
  REQUIRE(vp != nullptr);
  CHECK(vb->occluded == 0);
  CHECK(vb->visible_pixels == count_id(f, 1));
  // Fully hidden: counted when alone, no visible pixel, not annotated.
  CHECK(vh->alone_pixels == count_id(hidden_alone, 2));
  CHECK(vh->alone_pixels > 20);
  CHECK(vh->visible_pixels == 0);
  CHECK(vh->occluded == 1);
  // Partly hidden: the hidden share is 1 - (pixels with everything) / (pixels alone).
  const double alone = static_cast<double>(count_id(partial_alone, 3));
  const double share = 1 - count_id(f, 3) / alone;
  INFO("partial occlusion " << share);
  CHECK(vp->alone_pixels == count_id(partial_alone, 3));
  CHECK(vp->occluded == Approx(share));
  CHECK(share > 0.1);
  CHECK(share < 0.9);
  REQUIRE(f.annotations.size() == 2u);
  CHECK(f.annotations[0].id == 1);
  CHECK(f.annotations[0].occlusion == 0);
  CHECK(f.annotations[1].id == 3);
  CHECK(f.annotations[1].occlusion == occlusion_level(share));
  CHECK(occlusion_level(0) == 0);
  CHECK(occlusion_level(0.3) == 1);
  CHECK(occlusion_level(0.7) == 2);
}

TEST_CASE("synth truncation flags: an object half outside the image", "[synth]") {
  const Eigen::Vector3d eye(0, 0, 30);
  const double yaw = M_PI / 2, pitch = 80 * M_PI / 180;
  const int width = 128, height = 96;
  // The ground point under the left image border at the middle row.
  World probe = one_frame_world(width, height, eye, yaw, pitch, {});
  const Pose& p = probe.poses[0];
  const Intrinsics& k = probe.intrinsics;
  const Eigen::Vector3d ray =
      p.rotation * Eigen::Vector3d((0 - k.cx) / k.fx, (height / 2.0 - k.cy) / k.fy, 1);
  const Eigen::Vector3d edge = p.translation + ray * (-p.translation.z() / ray.z());
  const ObjectState cut = make_object(1, ObjectClass::kBus, edge.x(), edge.y(), 12, 2.5, 3.2);
  const ObjectState inside =
      make_object(2, ObjectClass::kCar, p.translation.x(), edge.y() + 5, 4.5, 1.8, 1.5);
  const Frame f = render_frame(one_frame_world(width, height, eye, yaw, pitch, {cut, inside}), 0);
  // The same view with 3x the width: the part outside the small image becomes visible.
  World wide = one_frame_world(3 * width, height, eye, yaw, pitch, {cut});
  wide.intrinsics = k;
  wide.intrinsics.cx += width;
  const Frame fw = render_frame(wide, 0);
  int64_t total = 0, in_small = 0;
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < 3 * width; ++c)
      if (fw.instance[static_cast<size_t>(r) * 3 * width + c] == 1)
        ++total, in_small += c >= width && c < 2 * width;
  const double outside = 1 - static_cast<double>(in_small) / total;
  const ObjectView* v = find_view(f, 1);
  REQUIRE(v != nullptr);
  INFO("pixel fraction outside " << outside << ", analytic " << v->truncated);
  CHECK(outside > 0.3);
  CHECK(outside < 0.7);
  CHECK(std::abs(v->truncated - outside) < 0.05);
  CHECK(v->alone_pixels == in_small);
  REQUIRE(f.annotations.size() == 2u);
  CHECK(f.annotations[0].truncation == 1);
  CHECK(f.annotations[0].x == 0.0f);  // clipped to the image
  CHECK(f.annotations[1].truncation == 0);
  CHECK(truncation_level(0.7) == 1);
}

TEST_CASE("synth writer produces the VisDrone layout, byte-identical for a seed", "[synth]") {
  depthmot::testing::TempDir d1("synth_a"), d2("synth_b"), d3("synth_c");
  depthmot::train::synth::SynthOptions o;
  o.seed = 9, o.sequences = 2, o.frames = 3, o.width = 64, o.height = 48, o.objects = 12, o.jerk = 2;
  o.jerk_rate = 0.5;
  o.out = d1.path.string();
  const auto summary = depthmot::train::synth::write_synth_dataset(o);
  o.out = d2.path.string();
  depthmot::train::synth::write_synth_dataset(o);
  o.out = d3.path.string();
  o.seed = 10;
  depthmot::train::synth::write_synth_dataset(o);
  REQUIRE(summary.size() == 2u);
  CHECK(summary[0].name == "synth_0000");

  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(d1.path))
    if (e.is_regular_file()) files.push_back(fs::relative(e.path(), d1.path).string());
  std::sort(files.begin(), files.end());
  CHECK(files.size() == 2u * (3 + 3 + 3 + 1) + 1);  // per sequence 3 jpg, 3 png, annotations, poses, calib,
                                                    // preview; the manifest
  bool any_difference = false;
  for (const std::string& name : files) {
    INFO(name);
    CHECK(slurp(d1.path / name) == slurp(d2.path / name));
    any_difference |= slurp(d1.path / name) != slurp(d3.path / name);
  }
  CHECK(any_difference);
  for (const char* name : {"sequences/synth_0001/0000003.jpg", "depth/synth_0000/0000001.png",
                           "annotations/synth_0001.txt", "poses/synth_0000.txt", "calib/synth_0000.txt"})
    CHECK(fs::is_regular_file(d1.path / name));

  // Depth PNG = round(100 z) of the rendered depth.
  o.seed = 9;
  const World w = make_world(depthmot::train::synth::synth_world_options(o, 0));
  const Frame f = render_frame(w, 0);
  const cv::Mat png = cv::imread((d1.path / "depth/synth_0000/0000001.png").string(), cv::IMREAD_UNCHANGED);
  REQUIRE(png.type() == CV_16UC1);
  double worst = 0;
  for (int r = 0; r < png.rows; ++r)
    for (int c = 0; c < png.cols; ++c) {
      const double z = f.depth[static_cast<size_t>(r) * f.width + c];
      if (z <= 0 || z > 655) continue;
      worst = std::max(worst, std::abs(png.at<uint16_t>(r, c) / 100.0 - z));
    }
  CHECK(worst <= 0.005 + 1e-6);

  // Annotation rows: 10 integers, sorted by id then frame, matching the frames' boxes.
  std::ifstream ann(d1.path / "annotations/synth_0000.txt");
  std::string line;
  std::vector<std::pair<long, long>> keys;
  while (std::getline(ann, line)) {
    std::vector<long> v;
    std::stringstream ss(line);
    std::string field;
    while (std::getline(ss, field, ',')) v.push_back(std::stol(field));
    REQUIRE(v.size() == 10u);
    keys.emplace_back(v[1], v[0]);
    CHECK(v[4] >= 1);
    CHECK(v[6] == 1);
  }
  CHECK(!keys.empty());
  CHECK(std::is_sorted(keys.begin(), keys.end()));
  std::ifstream poses(d1.path / "poses/synth_0000.txt");
  int lines = 0;
  while (std::getline(poses, line)) {
    std::stringstream ss(line);
    double v;
    int n = 0;
    while (ss >> v) ++n;
    CHECK(n == 13);
    ++lines;
  }
  CHECK(lines == 3);
  const std::string manifest = slurp(d1.path / "manifest.json");
  CHECK(manifest.find("\"jerk_frames\": [") != std::string::npos);
  CHECK(manifest.find("\"seed\": 9") != std::string::npos);

  // The project's VisDrone reader accepts the output.
  const depthmot::train::DatasetIndex index = depthmot::train::load_visdrone(d1.path.string());
  REQUIRE(index.sequences.size() == 2u);
  CHECK(index.sequences[0].name == "synth_0000");
  CHECK(index.sequences[0].frames.size() == 3u);
}

TEST_CASE("synth bad world options and a missing ground image are reported clearly", "[synth]") {
  WorldOptions o = tiny_options(1);
  o.width = 0;
  CHECK_THROWS_WITH(make_world(o), Catch::Contains("[make_world] expected a positive image size"));
  o = tiny_options(1);
  o.pitch_deg = 95;
  CHECK_THROWS_AS(make_world(o), std::invalid_argument);
  o = tiny_options(1);
  o.has_ground_image = true;
  o.ground_image.width = 4, o.ground_image.height = 4;  // empty buffer
  CHECK_THROWS_AS(make_world(o), std::invalid_argument);
  const World w = make_world(tiny_options(1, 0));
  CHECK_THROWS_WITH(render_frame(w, 4), Catch::Contains("[render_frame] expected a frame index in [0, 4)"));

  depthmot::testing::TempDir dir("synth_bad");
  depthmot::train::synth::SynthOptions so;
  so.out = dir.path.string();
  so.ground = dir.file("missing.png");
  CHECK_THROWS_WITH(depthmot::train::synth::write_synth_dataset(so), Catch::Contains("missing.png"));
}

TEST_CASE("synth ground image is spread over its extent", "[synth]") {
  WorldOptions o = tiny_options(2, 0);
  o.has_ground_image = true;
  GroundImage& g = o.ground_image;
  g.width = 2, g.height = 1;
  g.rgb = {255, 0, 0, 0, 0, 255};  // west half red, east half blue
  g.x0 = -1000, g.x1 = 1000, g.y0 = -1000, g.y1 = 1000;
  const Eigen::Vector3f west = ground_color(o, -600, 0, 0.1), east = ground_color(o, 600, 0, 0.1);
  CHECK(west[0] == Approx(1.0f));
  CHECK(west[2] == Approx(0.0f));
  CHECK(east[2] == Approx(1.0f));
  const World w = make_world(o);
  const Frame f = render_frame(w, 0);
  for (size_t p = 0; p < f.depth.size(); ++p)
    if (f.depth[p] > 0) CHECK(f.rgb[p * 3 + 1] == 0);  // only red / blue / blends on the ground
}

TEST_CASE("synth jerks are sudden pose impulses of bounded size at the listed frames", "[synth]") {
  WorldOptions o = tiny_options(8, 10);
  o.frames = 40;
  const World smooth = make_world(o);
  o.jerk = 4;
  o.jerk_rate = 0.1;
  const World jerky = make_world(o);
  REQUIRE(smooth.jerk_frames.empty());
  REQUIRE(!jerky.jerk_frames.empty());
  const int first = jerky.jerk_frames.front() - 1;  // 0-based
  for (int i = 0; i < first; ++i) {
    CHECK(jerky.poses[i].rotation == smooth.poses[i].rotation);
    CHECK(jerky.poses[i].translation == smooth.poses[i].translation);
  }
  // The impulse: rotation up to 4 degrees per axis, translation up to 1 m per axis.
  const Eigen::AngleAxisd kick(smooth.poses[first].rotation.transpose() * jerky.poses[first].rotation);
  const double moved = (jerky.poses[first].translation - smooth.poses[first].translation).norm();
  CHECK(kick.angle() > 0);
  CHECK(kick.angle() <= std::sqrt(3.0) * 4 * M_PI / 180 + 1e-9);
  CHECK(moved <= std::sqrt(3.0) + 1e-9);
  // Smooth steps are small next to the jerk.
  double smooth_step = 0;
  for (int i = 1; i < o.frames; ++i)
    smooth_step = std::max(
        smooth_step,
        Eigen::AngleAxisd(smooth.poses[i - 1].rotation.transpose() * smooth.poses[i].rotation).angle());
  CHECK(smooth_step < 0.2 * M_PI / 180);
  // Objects do not depend on the camera jerks.
  REQUIRE(jerky.objects[first].size() == smooth.objects[first].size());
  REQUIRE(!smooth.objects[first].empty());
  for (size_t k = 0; k < smooth.objects[first].size(); ++k) {
    CHECK(jerky.objects[first][k].x == smooth.objects[first][k].x);
    CHECK(jerky.objects[first][k].y == smooth.objects[first][k].y);
  }
}
