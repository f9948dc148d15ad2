#include "train/synth/render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace depthmot::train::synth {

namespace {

using Vec2 = Eigen::Vector2d;

double cross2(const Vec2& o, const Vec2& a, const Vec2& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

/// Counter-clockwise convex hull (Andrew's monotone chain).
std::vector<Vec2> convex_hull(std::vector<Vec2> p) {
  std::sort(p.begin(), p.end(),
            [](const Vec2& a, const Vec2& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  if (p.size() < 3) return p;
  std::vector<Vec2> h(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross2(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross2(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

double polygon_area(const std::vector<Vec2>& p) {
  double a = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const Vec2& u = p[i];
    const Vec2& v = p[(i + 1) % p.size()];
    a += u.x() * v.y() - v.x() * u.y();
  }
  return std::abs(a) / 2;
}

/// Sutherland-Hodgman clip of a polygon to the half plane where coordinate `axis` is >= lo (sign +1) or
/// <= lo (sign -1).
std::vector<Vec2> clip_half(const std::vector<Vec2>& p, int axis, double lo, double sign) {
  std::vector<Vec2> out;
  for (size_t i = 0; i < p.size(); ++i) {
    const Vec2& a = p[i];
    const Vec2& b = p[(i + 1) % p.size()];
    const double da = sign * (a[axis] - lo), db = sign * (b[axis] - lo);
    if (da >= 0) out.push_back(a);
    if ((da >= 0) != (db >= 0)) out.push_back(a + (b - a) * (da / (da - db)));
  }
  return out;
}

float noise2(double a, double b, double cell, uint32_t salt) {
  const double ga = a / cell, gb = b / cell;
  const double fa = std::floor(ga), fb = std::floor(gb);
  const auto ia = static_cast<uint32_t>(static_cast<int64_t>(fa));
  const auto ib = static_cast<uint32_t>(static_cast<int64_t>(fb));
  auto h = [&](uint32_t x, uint32_t y) { return static_cast<float>(hash32(x, y, salt) >> 8) / 16777216.0f; };
  const float ta = static_cast<float>(ga - fa), tb = static_cast<float>(gb - fb);
  const float v0 = h(ia, ib) + (h(ia + 1, ib) - h(ia, ib)) * ta;
  const float v1 = h(ia, ib + 1) + (h(ia + 1, ib + 1) - h(ia, ib + 1)) * ta;
  return v0 + (v1 - v0) * tb;
}

Eigen::Vector3f palette(ObjectClass cls, uint32_t look) {
  static const std::array<Eigen::Vector3f, 8> kCars = {
      Eigen::Vector3f(0.92f, 0.92f, 0.92f), Eigen::Vector3f(0.10f, 0.10f, 0.11f),
      Eigen::Vector3f(0.62f, 0.63f, 0.66f), Eigen::Vector3f(0.70f, 0.08f, 0.08f),
      Eigen::Vector3f(0.10f, 0.22f, 0.55f), Eigen::Vector3f(0.35f, 0.36f, 0.38f),
      Eigen::Vector3f(0.85f, 0.75f, 0.55f), Eigen::Vector3f(0.15f, 0.40f, 0.25f)};
  static const std::array<Eigen::Vector3f, 4> kBus = {
      Eigen::Vector3f(0.95f, 0.78f, 0.10f), Eigen::Vector3f(0.80f, 0.15f, 0.12f),
      Eigen::Vector3f(0.20f, 0.50f, 0.75f), Eigen::Vector3f(0.90f, 0.90f, 0.88f)};
  static const std::array<Eigen::Vector3f, 6> kClothes = {
      Eigen::Vector3f(0.80f, 0.15f, 0.15f), Eigen::Vector3f(0.15f, 0.25f, 0.70f),
      Eigen::Vector3f(0.90f, 0.90f, 0.85f), Eigen::Vector3f(0.10f, 0.10f, 0.10f),
      Eigen::Vector3f(0.85f, 0.65f, 0.15f), Eigen::Vector3f(0.30f, 0.60f, 0.30f)};
  switch (cls) {
    case ObjectClass::kBus:
      return kBus[look % kBus.size()];
    case ObjectClass::kPedestrian:
      return kClothes[look % kClothes.size()];
    default:
      return kCars[look % kCars.size()];
  }
}

/// Surface colour of a vehicle at local point p on the box face with object-frame normal `normal`.
Eigen::Vector3f object_color(const ObjectState& s, const Eigen::Vector3d& normal, const Eigen::Vector3d& p) {
  int axis = 0;
  normal.cwiseAbs().maxCoeff(&axis);
  const int sign = normal[axis] > 0 ? 1 : -1;
  const double l = s.length, w = s.width, h = s.height;
  const double zr = p.z() / h;  // 0 bottom .. 1 top
  const Eigen::Vector3f glass(0.12f, 0.16f, 0.22f), dark(0.06f, 0.06f, 0.06f);
  Eigen::Vector3f c = palette(s.cls, s.look);
  const double a = axis == 0 ? p.y() : p.x(), b = axis == 2 ? p.y() : p.z();
  const float grain =
      0.88f + 0.24f * noise2(a, b, 0.18, s.look + static_cast<uint32_t>(axis * 2 + (sign > 0)));
  const bool cab_part = s.cls == ObjectClass::kTruck && p.x() > l / 2 - 2.2;
  if (s.cls == ObjectClass::kTruck && !cab_part)
    c = Eigen::Vector3f(0.85f, 0.85f, 0.80f) * (0.8f + 0.2f * (s.look % 3));
  const bool big = s.cls == ObjectClass::kBus || (s.cls == ObjectClass::kTruck && !cab_part);
  if (axis == 1) {  // sides: windows with pillars, wheels
    const bool window_row = zr > (big ? 0.5 : 0.55) && zr < 0.88;
    const double pitch = s.cls == ObjectClass::kBus ? 1.4 : l / 3;
    const double px = p.x() + l / 2;
    const bool pillar = std::fmod(px, pitch) < (s.cls == ObjectClass::kBus ? 0.25 : 0.18);
    const bool cargo = s.cls == ObjectClass::kTruck && !cab_part;
    if (window_row && !pillar && !cargo && std::abs(p.x()) < l / 2 - 0.3) c = glass;
    const double wheel_x = l / 2 - std::min(1.0, 0.2 * l);
    const double dxw = std::abs(std::abs(p.x()) - wheel_x), wheel_r = std::min(0.45, 0.3 * h);
    if (dxw * dxw + (p.z() - wheel_r) * (p.z() - wheel_r) < wheel_r * wheel_r) c = dark;
    if (cargo && std::fmod(px, 1.0) < 0.06) c *= 0.7f;  // container ribs
  } else if (axis == 0) {                               // front / back: windscreen and lights
    if (zr > 0.55 && zr < 0.9 && std::abs(p.y()) < w / 2 - 0.15 && (sign > 0 || !big)) c = glass;
    if (zr > 0.25 && zr < 0.38 && std::abs(p.y()) > w / 2 - 0.4)
      c = sign > 0 ? Eigen::Vector3f(0.95f, 0.95f, 0.80f) : Eigen::Vector3f(0.80f, 0.05f, 0.05f);
  } else if (sign > 0) {  // roof
    if (s.cls == ObjectClass::kCar && std::abs(p.x()) < l * 0.12 && std::abs(p.y()) < w * 0.3) c = glass;
    if (big && std::fmod(p.x() + l / 2, 2.0) < 0.08) c *= 0.75f;
    c *= 0.95f;
  }
  return c * grain;
}

/// Colour of a pedestrian's body part at local point p with local normal n.
Eigen::Vector3f body_color(const ObjectState& s, int part, const Eigen::Vector3d& p,
                           const Eigen::Vector3d& n) {
  static const std::array<Eigen::Vector3f, 4> kSkin = {
      Eigen::Vector3f(0.85f, 0.67f, 0.53f), Eigen::Vector3f(0.70f, 0.52f, 0.38f),
      Eigen::Vector3f(0.50f, 0.35f, 0.24f), Eigen::Vector3f(0.32f, 0.22f, 0.16f)};
  static const std::array<Eigen::Vector3f, 3> kHair = {Eigen::Vector3f(0.10f, 0.07f, 0.05f),
                                                       Eigen::Vector3f(0.35f, 0.22f, 0.10f),
                                                       Eigen::Vector3f(0.60f, 0.55f, 0.50f)};
  const Eigen::Vector3f skin = kSkin[(s.look >> 16) % kSkin.size()];
  const Eigen::Vector3f shirt = palette(s.cls, s.look), trousers = palette(s.cls, s.look >> 8) * 0.6f;
  const float grain = 0.9f + 0.2f * noise2(p.x() + p.y(), p.z(), 0.05, s.look + static_cast<uint32_t>(part));
  const double h = s.height;
  Eigen::Vector3f c;
  switch (part) {
    case kHead:
      c = n.z() > 0.3 || n.x() < -0.2 ? kHair[(s.look >> 20) % kHair.size()] : skin;
      break;
    case kTorso:
      c = shirt;
      break;
    case kLeftArm:
    case kRightArm:
      c = p.z() < 0.5 * h || ((s.look >> 24) & 1 && p.z() < 0.72 * h) ? skin : shirt;  // hands, short sleeves
      break;
    default:
      c = p.z() < 0.035 * h ? Eigen::Vector3f(0.08f, 0.07f, 0.07f) : trousers;  // shoes
  }
  return c * grain;
}

Eigen::Vector3f sky_color(const Eigen::Vector3d& ray) {
  const float e = static_cast<float>(std::clamp(ray.z() / ray.norm(), 0.0, 1.0));
  return Eigen::Vector3f(0.78f, 0.84f, 0.90f) * (1 - e) + Eigen::Vector3f(0.35f, 0.55f, 0.85f) * e;
}

uint8_t to_byte(float v) {
  return static_cast<uint8_t>(std::clamp(v, 0.0f, 1.0f) * 255.0f + 0.5f);
}

/// An object prepared for ray casting: camera centre and ray map in the object frame, pixel range.
struct Caster {
  const ObjectState* state = nullptr;
  bool has_body = false;  // a pedestrian: the body inside the box is what is drawn
  std::array<BodyPart, kBodyParts> body;
  Eigen::Vector3d origin;    // camera centre in the object frame
  Eigen::Matrix3d to_local;  // camera direction -> object direction
  Eigen::Matrix3d normal_to_world;
  int c0 = 0, c1 = 0, r0 = 0, r1 = 0;  // pixel range [c0, c1) x [r0, r1)
  size_t view = 0;
};

/// Nearest ray parameter t >= kNearPlane where o + t d meets the part (false if none), and the normal there.
bool cast_part(const BodyPart& part, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double& t,
               Eigen::Vector3d& normal) {
  if (part.kind == BodyPart::kEllipsoid) {
    const Eigen::Vector3d oc = (o - part.a).cwiseQuotient(part.radii), ds = d.cwiseQuotient(part.radii);
    const double a = ds.squaredNorm(), b = ds.dot(oc), c = oc.squaredNorm() - 1, disc = b * b - a * c;
    if (disc < 0) return false;
    t = (-b - std::sqrt(disc)) / a;
    if (t < kNearPlane) return false;
    normal = (o + t * d - part.a).cwiseQuotient(part.radii.cwiseProduct(part.radii)).normalized();
    return true;
  }
  const Eigen::Vector3d ba = part.b - part.a, oa = o - part.a;
  const double baba = ba.squaredNorm(), bard = ba.dot(d), baoa = ba.dot(oa), dd = d.squaredNorm();
  const double r2 = part.radius * part.radius;
  const double qa = baba * dd - bard * bard, qb = baba * d.dot(oa) - baoa * bard;
  const double qc = baba * oa.squaredNorm() - baoa * baoa - r2 * baba, disc = qb * qb - qa * qc;
  if (disc < 0) return false;
  t = -1;
  if (qa > 1e-12 * baba * dd) {  // the side of the cylinder, where the hit lies between the ends
    const double ts = (-qb - std::sqrt(disc)) / qa, y = baoa + ts * bard;
    if (y > 0 && y < baba) t = ts;
  }
  if (t < 0) {  // else the nearer end sphere
    for (const Eigen::Vector3d& oc : {oa, Eigen::Vector3d(o - part.b)}) {
      const double b2 = d.dot(oc), disc2 = b2 * b2 - dd * (oc.squaredNorm() - r2);
      if (disc2 < 0) continue;
      const double ts = (-b2 - std::sqrt(disc2)) / dd;
      if (ts >= kNearPlane && (t < 0 || ts < t)) t = ts;
    }
  }
  if (t < kNearPlane) return false;
  const Eigen::Vector3d p = o + t * d;
  const double u = std::clamp((p - part.a).dot(ba) / baba, 0.0, 1.0);
  normal = (p - part.a - u * ba).normalized();
  return true;
}

/// Ray (camera frame, z component 1) against the object: entry depth (= camera z), object-frame normal and
/// body part (-1 for a box face).
bool cast(const Caster& c, const Eigen::Vector3d& ray_cam, double& depth, Eigen::Vector3d& normal,
          int& part) {
  const Eigen::Vector3d o = c.origin, d = c.to_local * ray_cam;
  const ObjectState& s = *c.state;
  int axis = 0, sign = 0;
  const double lo[3] = {-s.length / 2, -s.width / 2, 0}, hi[3] = {s.length / 2, s.width / 2, s.height};
  double t_near = -1e300, t_far = 1e300;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-15) {
      if (o[k] < lo[k] || o[k] > hi[k]) return false;
      continue;
    }
    double t1 = (lo[k] - o[k]) / d[k], t2 = (hi[k] - o[k]) / d[k];
    int face_sign = -1;
    if (t1 > t2) std::swap(t1, t2), face_sign = 1;
    if (t1 > t_near) t_near = t1, axis = k, sign = face_sign;
    t_far = std::min(t_far, t2);
  }
  if (c.has_body) {  // the box bounds the body; the camera may be inside it
    if (!(t_near <= t_far) || t_far < kNearPlane) return false;
    bool hit = false;
    for (int i = 0; i < kBodyParts; ++i) {
      double t;
      Eigen::Vector3d n;
      if (cast_part(c.body[i], o, d, t, n) && (!hit || t < depth))
        depth = t, normal = n, part = i, hit = true;
    }
    return hit;
  }
  if (!(t_near <= t_far) || t_near < kNearPlane) return false;
  depth = t_near;
  normal = Eigen::Vector3d::Zero();
  normal[axis] = sign;
  part = -1;
  return true;
}

}  // namespace

std::array<BodyPart, kBodyParts> body_parts(const ObjectState& s) {
  const double h = s.height, w = s.width, l = s.length;
  std::array<BodyPart, kBodyParts> b;
  const double head_r = std::min(0.062 * h, 0.45 * w);
  b[kHead].a = Eigen::Vector3d(0, 0, h - head_r);
  b[kHead].radii = Eigen::Vector3d(0.9, 0.8, 1) * head_r;
  b[kTorso].kind = BodyPart::kCapsule;  // a rounded block: shoulders above, hips below
  b[kTorso].radius = std::min(0.32 * w, 0.45 * l);
  b[kTorso].a = Eigen::Vector3d(0, 0, 0.5 * h + 0.6 * b[kTorso].radius);
  b[kTorso].b = Eigen::Vector3d(0, 0, h - 2 * head_r - 0.4 * b[kTorso].radius);
  const double leg_r = 0.14 * w, leg = 0.5 * h - leg_r, arm_r = 0.07 * w, arm = 0.34 * h - arm_r;
  const double swing =
      s.gait_amplitude * std::asin(std::clamp((l / 2 - leg_r) / leg, 0.0, 0.35)) * std::sin(s.gait_phase);
  for (int side = 0; side < 2; ++side) {
    const double y = side == 0 ? 1 : -1, leg_angle = side == 0 ? swing : -swing;
    BodyPart& lg = b[kLeftLeg + side];
    lg.kind = BodyPart::kCapsule;
    lg.a = Eigen::Vector3d(0, 0.17 * w * y, 0.5 * h);
    lg.b = lg.a + leg * Eigen::Vector3d(std::sin(leg_angle), 0, -std::cos(leg_angle));
    lg.radius = leg_r;
    BodyPart& am = b[kLeftArm + side];
    am.kind = BodyPart::kCapsule;
    am.a = Eigen::Vector3d(0, 0.43 * w * y, 0.84 * h);
    am.b = am.a + arm * Eigen::Vector3d(std::sin(-0.6 * leg_angle), 0, -std::cos(0.6 * leg_angle));
    am.radius = arm_r;
  }
  return b;
}

int occlusion_level(double occluded) {
  return occluded < 0.01 ? 0 : occluded <= 0.5 ? 1 : 2;
}
int truncation_level(double truncated) {
  return truncated < 0.01 ? 0 : 1;
}

bool project_object(const ObjectState& object, const Pose& pose, const Intrinsics& k, int width, int height,
                    ObjectView& view) {
  const Eigen::Matrix3d rt = pose.rotation.transpose();
  std::array<Eigen::Vector3d, 8> cam;
  const std::vector<Eigen::Vector3d> corners = object.corners();
  for (int i = 0; i < 8; ++i) cam[i] = rt * (corners[i] - pose.translation);
  std::vector<Vec2> points;
  auto add = [&](const Eigen::Vector3d& p) {
    points.emplace_back(k.fx * p.x() / p.z() + k.cx, k.fy * p.y() / p.z() + k.cy);
  };
  for (int i = 0; i < 8; ++i) {
    if (cam[i].z() >= kNearPlane) add(cam[i]);
    for (int bit = 1; bit < 8; bit <<= 1) {
      const int j = i | bit;
      if (j == i) continue;
      const double zi = cam[i].z() - kNearPlane, zj = cam[j].z() - kNearPlane;
      if ((zi >= 0) != (zj >= 0)) add(cam[i] + (cam[j] - cam[i]) * (zi / (zi - zj)));
    }
  }
  view.id = object.id;
  view.cls = object.cls;
  if (points.empty()) return false;
  view.x0 = view.y0 = 1e300, view.x1 = view.y1 = -1e300;
  for (const Vec2& p : points) {
    view.x0 = std::min(view.x0, p.x()), view.x1 = std::max(view.x1, p.x());
    view.y0 = std::min(view.y0, p.y()), view.y1 = std::max(view.y1, p.y());
  }
  std::vector<Vec2> hull = convex_hull(points);
  const double total = polygon_area(hull);
  hull = clip_half(hull, 0, 0, 1);
  hull = clip_half(hull, 0, width, -1);
  hull = clip_half(hull, 1, 0, 1);
  hull = clip_half(hull, 1, height, -1);
  const double inside = hull.size() >= 3 ? polygon_area(hull) : 0;
  view.truncated = total > 0 ? std::clamp(1 - inside / total, 0.0, 1.0) : 1;
  return true;
}

Frame render_frame(const World& world, int index) {
  Frame f;
  render_frame(world, index, f);
  return f;
}

void render_frame(const World& world, int index, Frame& f) {
  if (index < 0 || index >= world.frames()) {
    std::ostringstream msg;
    msg << "[render_frame] expected a frame index in [0, " << world.frames() << "), got " << index;
    throw std::invalid_argument(msg.str());
  }
  const WorldOptions& o = world.options;
  const int W = o.width, H = o.height;
  const Intrinsics& k = world.intrinsics;
  const Pose& pose = world.poses[index];
  f.frame = index + 1;
  f.width = W, f.height = H;
  f.pose = pose;
  f.intrinsics = k;
  f.rgb.resize(static_cast<size_t>(W) * H * 3);  // every pixel is written below
  f.depth.resize(static_cast<size_t>(W) * H);
  f.instance.resize(static_cast<size_t>(W) * H);
  f.views.clear();
  f.annotations.clear();

  std::vector<ObjectView> views;
  std::vector<Caster> casters;
  const Eigen::Matrix3d& rc = pose.rotation;
  for (const ObjectState& s : world.objects[index]) {
    ObjectView v;
    if (!project_object(s, pose, k, W, H, v)) continue;
    if (v.x1 < 0 || v.y1 < 0 || v.x0 > W || v.y0 > H) continue;
    Caster c;
    c.state = &s;
    const Eigen::Matrix3d ro = s.rotation();
    c.origin = ro.transpose() * (pose.translation - Eigen::Vector3d(s.x, s.y, 0));
    c.to_local = ro.transpose() * rc;
    c.normal_to_world = ro;
    c.has_body = s.cls == ObjectClass::kPedestrian;
    if (c.has_body) c.body = body_parts(s);
    c.c0 = std::max(0, static_cast<int>(std::floor(v.x0)) - 1);
    c.c1 = std::min(W, static_cast<int>(std::ceil(v.x1)) + 1);
    c.r0 = std::max(0, static_cast<int>(std::floor(v.y0)) - 1);
    c.r1 = std::min(H, static_cast<int>(std::ceil(v.y1)) + 1);
    c.view = views.size();
    views.push_back(v);
    casters.push_back(c);
  }
  const size_t n = casters.size();
  std::vector<int64_t> alone(static_cast<size_t>(H) * n, 0), visible(static_cast<size_t>(H) * n, 0);
  const Eigen::Vector3d light = Eigen::Vector3d(0.35, 0.25, 0.9).normalized();

#pragma omp parallel for schedule(dynamic, 4)
  for (int r = 0; r < H; ++r) {
    std::vector<size_t> row;
    for (size_t i = 0; i < n; ++i)
      if (r >= casters[i].r0 && r < casters[i].r1) row.push_back(i);
    int64_t* row_alone = alone.data() + static_cast<size_t>(r) * n;
    int64_t* row_visible = visible.data() + static_cast<size_t>(r) * n;
    const double yc = (r + 0.5 - k.cy) / k.fy;
    for (int col = 0; col < W; ++col) {
      const size_t px = static_cast<size_t>(r) * W + col;
      const Eigen::Vector3d ray_cam((col + 0.5 - k.cx) / k.fx, yc, 1);
      const Eigen::Vector3d ray = rc * ray_cam;
      Eigen::Vector3f color;
      float depth = 0;
      if (ray.z() < -1e-12) {
        const double s = -pose.translation.z() / ray.z();  // camera z, as ray_cam.z() == 1
        const double x = pose.translation.x() + s * ray.x(), y = pose.translation.y() + s * ray.y();
        const double len = ray.norm();
        const double footprint = s * len / k.fx / std::sqrt(std::max(-ray.z() / len, 0.02));
        color = ground_color(o, x, y, footprint);
        depth = static_cast<float>(s);
      } else {
        color = sky_color(ray);
      }
      double best = 1e300;
      int32_t id = 0;
      int best_i = -1, best_part = -1;
      Eigen::Vector3d best_normal;
      for (size_t i : row) {
        const Caster& c = casters[i];
        if (col < c.c0 || col >= c.c1) continue;
        double t = 0;
        Eigen::Vector3d normal;
        int part = -1;
        if (!cast(c, ray_cam, t, normal, part)) continue;
        ++row_alone[i];
        if (t < best) best = t, best_i = static_cast<int>(i), best_normal = normal, best_part = part;
      }
      if (best_i >= 0) {
        const Caster& c = casters[best_i];
        ++row_visible[best_i];
        const Eigen::Vector3d local = c.origin + best * (c.to_local * ray_cam);
        const double shade = 0.45 + 0.55 * std::max(0.0, (c.normal_to_world * best_normal).dot(light));
        const Eigen::Vector3f base = c.has_body ? body_color(*c.state, best_part, local, best_normal)
                                                : object_color(*c.state, best_normal, local);
        color = base * static_cast<float>(shade);
        depth = static_cast<float>(best);
        id = c.state->id;
      }
      f.instance[px] = id;
      f.depth[px] = depth;
      for (int ch = 0; ch < 3; ++ch) f.rgb[px * 3 + ch] = to_byte(color[ch]);
    }
  }

  for (size_t i = 0; i < n; ++i) {
    ObjectView& v = views[casters[i].view];
    for (int r = 0; r < H; ++r) {
      v.alone_pixels += alone[static_cast<size_t>(r) * n + i];
      v.visible_pixels += visible[static_cast<size_t>(r) * n + i];
    }
    v.occluded = v.alone_pixels > 0 ? 1.0 - static_cast<double>(v.visible_pixels) / v.alone_pixels : 0.0;
  }
  std::sort(views.begin(), views.end(), [](const ObjectView& a, const ObjectView& b) { return a.id < b.id; });
  for (const ObjectView& v : views) {
    if (v.alone_pixels == 0) continue;
    f.views.push_back(v);
    if (v.visible_pixels == 0) continue;
    Annotation a;
    const double x0 = std::clamp(v.x0, 0.0, static_cast<double>(W)),
                 x1 = std::clamp(v.x1, 0.0, static_cast<double>(W));
    const double y0 = std::clamp(v.y0, 0.0, static_cast<double>(H)),
                 y1 = std::clamp(v.y1, 0.0, static_cast<double>(H));
    a.x = static_cast<float>(x0), a.y = static_cast<float>(y0);
    a.w = static_cast<float>(x1 - x0), a.h = static_cast<float>(y1 - y0);
    a.id = v.id;
    a.cls = visdrone_category(v.cls);
    a.score = 1;
    a.truncation = truncation_level(v.truncated);
    a.occlusion = occlusion_level(v.occluded);
    a.visibility_pct = static_cast<int>(std::lround(100.0 * v.visible_pixels / v.alone_pixels));
    f.annotations.push_back(a);
  }
}

}  // namespace depthmot::train::synth
