#include "train/synth/world.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>
#include <tuple>

namespace depthmot::train::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180;

/// splitmix64: a small deterministic generator (std distributions differ between library versions).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  int below(int n) { return static_cast<int>(next() % static_cast<uint64_t>(n)); }

 private:
  uint64_t state_;
};

uint64_t stream_seed(uint64_t seed, uint64_t purpose) {
  Rng r(seed ^ (purpose * 0xD6E8FEB86659FD93ull));
  return r.next();
}

[[noreturn]] void bad(const std::string& what, double got) {
  std::ostringstream msg;
  msg << "[make_world] expected " << what << ", got " << got;
  throw std::invalid_argument(msg.str());
}

float unit_hash(uint32_t a, uint32_t b, uint32_t c) {
  return static_cast<float>(hash32(a, b, c) >> 8) * (1.0f / 16777216.0f);
}

float smooth(float t) {
  return t * t * (3 - 2 * t);
}

/// Value noise in [0, 1] with cells of `cell` m, faded towards 0.5 when the pixel footprint nears the cell.
float value_noise(double x, double y, double cell, uint32_t salt, double footprint) {
  const double fade = std::clamp(cell / std::max(footprint, 1e-6) - 1.0, 0.0, 1.0);
  if (fade <= 0) return 0.5f;
  const double gx = x / cell, gy = y / cell;
  const double fx = std::floor(gx), fy = std::floor(gy);
  const auto ix = static_cast<uint32_t>(static_cast<int64_t>(fx));
  const auto iy = static_cast<uint32_t>(static_cast<int64_t>(fy));
  const float tx = smooth(static_cast<float>(gx - fx)), ty = smooth(static_cast<float>(gy - fy));
  const float a = unit_hash(ix, iy, salt), b = unit_hash(ix + 1, iy, salt);
  const float c = unit_hash(ix, iy + 1, salt), d = unit_hash(ix + 1, iy + 1, salt);
  const float v = (a + (b - a) * tx) * (1 - ty) + (c + (d - c) * tx) * ty;
  return 0.5f + static_cast<float>(fade) * (v - 0.5f);
}

/// Anti-aliased coverage of a band of half width `half` around 0 at signed distance `d`.
float band(double d, double half, double footprint) {
  return static_cast<float>(std::clamp((half - std::abs(d)) / std::max(footprint, 1e-3) + 0.5, 0.0, 1.0));
}

/// Offset of v from the nearest multiple of `period`, in [-period / 2, period / 2).
double wrap(double v, double period) {
  return v - std::floor(v / period + 0.5) * period;
}

Eigen::Vector3f mix(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float t) {
  return a + (b - a) * t;
}

Eigen::Vector3f sample_image(const GroundImage& g, double x, double y) {
  const double u = (x - g.x0) / (g.x1 - g.x0) * g.width - 0.5;
  const double v = (g.y1 - y) / (g.y1 - g.y0) * g.height - 0.5;
  const int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
  const float tu = static_cast<float>(u - u0), tv = static_cast<float>(v - v0);
  Eigen::Vector3f out = Eigen::Vector3f::Zero();
  for (int dv = 0; dv < 2; ++dv) {
    for (int du = 0; du < 2; ++du) {
      const int uu = std::clamp(u0 + du, 0, g.width - 1), vv = std::clamp(v0 + dv, 0, g.height - 1);
      const float w = (du ? tu : 1 - tu) * (dv ? tv : 1 - tv);
      const uint8_t* p = &g.rgb[(static_cast<size_t>(vv) * g.width + uu) * 3];
      for (int k = 0; k < 3; ++k) out[k] += w * (p[k] / 255.0f);
    }
  }
  return out;
}

Eigen::Vector3f road_surface(double x, double y, double footprint, uint32_t salt) {
  const float n =
      value_noise(x, y, 0.4, salt + 1, footprint) * 0.6f + value_noise(x, y, 3, salt + 2, footprint) * 0.4f;
  return Eigen::Vector3f::Constant(0.20f + 0.10f * n);
}

/// Lane marks painted over `c` with opacity `weight`; `lateral` from the road centre line, `along` the road.
Eigen::Vector3f road_marks(Eigen::Vector3f c, double lateral, double along, double footprint, float weight) {
  const float yellow = std::max(band(lateral - 0.2, 0.08, footprint), band(lateral + 0.2, 0.08, footprint));
  const float dash = band(wrap(along, 9.0), 1.5, footprint);
  const float white = std::max(band(std::abs(lateral) - kLaneWidth, 0.08, footprint) * dash,
                               band(std::abs(lateral) - (kRoadHalfWidth - 0.3), 0.1, footprint));
  c = mix(c, Eigen::Vector3f(0.85f, 0.70f, 0.15f), yellow * weight);
  return mix(c, Eigen::Vector3f(0.88f, 0.88f, 0.86f), white * weight);
}

Eigen::Vector3f sidewalk_color(double x, double y, double footprint, uint32_t salt) {
  const float n = value_noise(x, y, 0.5, salt + 3, footprint);
  Eigen::Vector3f c = Eigen::Vector3f(0.60f, 0.58f, 0.55f) * (0.85f + 0.3f * n);
  const float groove = std::max(band(wrap(x, 1.0), 0.03, footprint), band(wrap(y, 1.0), 0.03, footprint));
  return mix(c, Eigen::Vector3f(0.40f, 0.39f, 0.37f), groove * 0.8f);
}

Eigen::Vector3f block_color(double x, double y, double footprint, uint32_t salt, int64_t bx, int64_t by) {
  const uint32_t kind = hash32(static_cast<uint32_t>(bx), static_cast<uint32_t>(by), salt + 4) % 3;
  const float n1 = value_noise(x, y, 0.6, salt + 5, footprint);
  const float n2 = value_noise(x, y, 4, salt + 6, footprint);
  const float n3 = value_noise(x, y, 16, salt + 7, footprint);
  if (kind == 0) {  // paved plaza / parking with painted bays
    Eigen::Vector3f c = Eigen::Vector3f(0.50f, 0.47f, 0.42f) * (0.75f + 0.25f * n1 + 0.2f * n2);
    const float bay = band(wrap(x, 2.7), 0.06, footprint) * band(wrap(y, 12.0), 2.5, footprint);
    return mix(c, Eigen::Vector3f(0.85f, 0.85f, 0.82f), bay);
  }
  // grass, darker patches and small bright spots
  Eigen::Vector3f c(0.22f + 0.10f * n3, 0.40f + 0.12f * n2, 0.14f + 0.05f * n1);
  return c * (0.75f + 0.4f * n1);
}

}  // namespace

const char* class_name(ObjectClass c) {
  switch (c) {
    case ObjectClass::kPedestrian:
      return "pedestrian";
    case ObjectClass::kCar:
      return "car";
    case ObjectClass::kVan:
      return "van";
    case ObjectClass::kTruck:
      return "truck";
    case ObjectClass::kBus:
      return "bus";
  }
  return "unknown";
}

uint32_t hash32(uint32_t a, uint32_t b, uint32_t c) {
  uint32_t h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u ^ (c + 0x165667B1u) * 0xC2B2AE3Du;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return h;
}

Eigen::Matrix3d Intrinsics::matrix() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

Eigen::Matrix<double, 3, 4> Pose::matrix() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = rotation;
  m.col(3) = translation;
  return m;
}

Eigen::Matrix3d look_rotation(double yaw, double pitch, double roll) {
  const Eigen::Vector3d forward(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                                -std::sin(pitch));
  const Eigen::Vector3d right0(std::sin(yaw), -std::cos(yaw), 0);
  const Eigen::Vector3d down0 = forward.cross(right0);
  const double c = std::cos(roll), s = std::sin(roll);
  Eigen::Matrix3d r;
  r.col(0) = c * right0 + s * down0;
  r.col(1) = -s * right0 + c * down0;
  r.col(2) = forward;
  return r;
}

Eigen::Matrix3d ObjectState::rotation() const {
  return Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

std::vector<Eigen::Vector3d> ObjectState::corners() const {
  const Eigen::Matrix3d r = rotation();
  const Eigen::Vector3d origin(x, y, 0);
  std::vector<Eigen::Vector3d> out;
  out.reserve(8);
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d local((i & 1 ? 0.5 : -0.5) * length, (i & 2 ? 0.5 : -0.5) * width,
                                i & 4 ? height : 0.0);
    out.push_back(origin + r * local);
  }
  return out;
}

Intrinsics intrinsics_for(int width, int height, double hfov_deg) {
  Intrinsics k;
  k.fx = k.fy = width / (2 * std::tan(hfov_deg * kDeg / 2));
  k.cx = width / 2.0;
  k.cy = height / 2.0;
  return k;
}

Eigen::Vector3f ground_color(const WorldOptions& o, double x, double y, double pixel_footprint) {
  if (o.has_ground_image) {
    const GroundImage& g = o.ground_image;
    if (x >= g.x0 && x < g.x1 && y >= g.y0 && y < g.y1) return sample_image(g, x, y);
  }
  // Box filter of two pixels: thin marks stay smooth enough for bilinear warping (photometric losses).
  const double footprint = 2 * pixel_footprint;
  const auto salt = static_cast<uint32_t>(o.seed * 0x9E3779B1u + (o.seed >> 32));
  const double dy = wrap(y, o.road_spacing_y), dx = wrap(x, o.road_spacing_x);
  const double ay = std::abs(dy), ax = std::abs(dx), walk = kRoadHalfWidth + kSidewalkWidth;
  // Region borders are blended over the pixel footprint (coverage), like the lane marks.
  auto cover = [&](double inside) {
    return static_cast<float>(std::clamp(inside / std::max(footprint, 1e-3) + 0.5, 0.0, 1.0));
  };
  const float road_x = cover(kRoadHalfWidth - ay), road_y = cover(kRoadHalfWidth - ax);
  const float walk_x = cover(walk - ay), walk_y = cover(walk - ax);
  const float road = std::max(road_x, road_y), side = std::max(walk_x, walk_y);
  Eigen::Vector3f c;
  if (road < 1) {
    if (side >= 1) {
      c = sidewalk_color(x, y, footprint, salt);
    } else {
      const auto bx = static_cast<int64_t>(std::floor(x / o.road_spacing_x + 0.5));
      const auto by = static_cast<int64_t>(std::floor(y / o.road_spacing_y + 0.5));
      c = block_color(x, y, footprint, salt, bx, by);
      if (side > 0) c = mix(c, sidewalk_color(x, y, footprint, salt), side);
    }
  }
  if (road > 0) {
    // Marks of a road fade out where the crossing road and its sidewalks are (intersections).
    Eigen::Vector3f r = road_surface(x, y, footprint, salt);
    if (road_x > 0 && walk_y < 1) r = road_marks(r, dy, x, footprint, 1 - walk_y);
    if (road_y > 0 && walk_x < 1) r = road_marks(r, dx, y, footprint, 1 - walk_x);
    c = road >= 1 ? r : mix(c, r, road);
  }
  return c;
}

namespace {

void check_options(const WorldOptions& o) {
  if (o.width <= 0 || o.height <= 0) bad("a positive image size", o.width <= 0 ? o.width : o.height);
  if (o.width > 16384 || o.height > 16384) bad("an image side <= 16384", std::max(o.width, o.height));
  if (o.frames <= 0) bad("frames > 0", o.frames);
  if (!(o.fps > 0)) bad("fps > 0", o.fps);
  if (o.objects < 0) bad("objects >= 0", o.objects);
  if (!(o.pedestrian_fraction >= 0 && o.pedestrian_fraction <= 1))
    bad("pedestrian_fraction in [0, 1]", o.pedestrian_fraction);
  if (!(o.speed >= 0 && o.speed < 1000)) bad("speed in [0, 1000) m/s", o.speed);
  if (!(o.altitude > 1 && o.altitude < 10000)) bad("altitude in (1, 10000) m", o.altitude);
  if (!(o.pitch_deg > 0 && o.pitch_deg < 90)) bad("pitch in (0, 90) degrees", o.pitch_deg);
  if (!(o.hfov_deg > 1 && o.hfov_deg < 170)) bad("hfov in (1, 170) degrees", o.hfov_deg);
  if (!(o.yaw_amplitude_deg >= 0 && o.yaw_amplitude_deg <= 180))
    bad("yaw amplitude in [0, 180]", o.yaw_amplitude_deg);
  if (!(o.jerk >= 0 && o.jerk <= 45)) bad("jerk in [0, 45] degrees", o.jerk);
  if (!(o.jerk_rate >= 0 && o.jerk_rate <= 1)) bad("jerk_rate in [0, 1]", o.jerk_rate);
  if (!(o.road_spacing_x > 4 * (kRoadHalfWidth + kSidewalkWidth)))
    bad("road_spacing_x > 40 m", o.road_spacing_x);
  if (!(o.road_spacing_y > 4 * (kRoadHalfWidth + kSidewalkWidth)))
    bad("road_spacing_y > 40 m", o.road_spacing_y);
  if (o.has_ground_image) {
    const GroundImage& g = o.ground_image;
    if (g.width <= 0 || g.height <= 0)
      bad("a ground image of positive size", g.width <= 0 ? g.width : g.height);
    if (g.rgb.size() != static_cast<size_t>(g.width) * g.height * 3)
      bad("a ground image buffer of width * height * 3 bytes", static_cast<double>(g.rgb.size()));
    const bool zero = g.x0 == 0 && g.x1 == 0 && g.y0 == 0 && g.y1 == 0;
    if (!zero && !(g.x1 > g.x0 && g.y1 > g.y0))
      bad("a ground image extent with x1 > x0 and y1 > y0", g.x1 - g.x0);
    if (!(o.ground_image_extent > 0)) bad("ground_image_extent > 0", o.ground_image_extent);
  }
}

/// Ground point seen through continuous pixel (u, v), false above the horizon.
bool ground_point(const Pose& p, const Intrinsics& k, double u, double v, Eigen::Vector3d& out) {
  const Eigen::Vector3d ray = p.rotation * Eigen::Vector3d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1);
  if (ray.z() > -1e-6) return false;
  out = p.translation + ray * (-p.translation.z() / ray.z());
  return true;
}

struct Lane {
  std::vector<std::pair<double, double>> occupied;  // (s0, half length + margin)
};

/// Camera poses into w (with jerks) and `smooth` (without), so that objects do not depend on the jerks.
void make_camera(const WorldOptions& o, World& w, std::vector<Pose>& smooth) {
  Rng rng(stream_seed(o.seed, 1));
  double yaw0 = rng.uniform(0, 2 * kPi);
  const double yaw_period = rng.uniform(18, 32), yaw_phase = rng.uniform(0, 2 * kPi);
  const double alt_period = rng.uniform(20, 40), alt_phase = rng.uniform(0, 2 * kPi);
  const double pitch_period = rng.uniform(10, 20), pitch_phase = rng.uniform(0, 2 * kPi);
  const double roll_period = rng.uniform(6, 12), roll_phase = rng.uniform(0, 2 * kPi);
  double sx = rng.uniform(0, o.road_spacing_x), sy = rng.uniform(0, o.road_spacing_y);
  double travel = 0;  // street: the direction of travel along the road (the heading turns towards it)
  if (o.street) {     // the same draws: the heading picks the direction and the side of the road
    const bool east = yaw0 < kPi;
    travel = east ? 0 : kPi;
    sy = (east ? -1 : 1) * (kRoadHalfWidth + kSidewalkWidth + 1.5);  // on the right of the travel direction
    yaw0 = travel + 35 * kDeg;
  }
  const double amp = o.yaw_amplitude_deg * kDeg;
  auto yaw_at = [&](double s) { return yaw0 + amp * std::sin(2 * kPi * s / yaw_period + yaw_phase); };

  Rng jerk_rng(stream_seed(o.seed, 2));
  std::vector<std::pair<int, Eigen::Matrix<double, 6, 1>>> jerks;  // (frame index, rotation + translation)
  if (o.jerk > 0) {
    for (int i = 1; i < o.frames; ++i) {
      if (jerk_rng.uniform() >= o.jerk_rate) continue;
      Eigen::Matrix<double, 6, 1> impulse;
      for (int k = 0; k < 3; ++k) impulse[k] = jerk_rng.uniform(-o.jerk, o.jerk) * kDeg;
      for (int k = 3; k < 6; ++k) impulse[k] = jerk_rng.uniform(-0.25, 0.25) * o.jerk;
      jerks.emplace_back(i, impulse);
      w.jerk_frames.push_back(i + 1);
    }
  }
  constexpr double kRecoveryFrames = 6;  // a jerk decays exponentially, as a drone gimbal recovers
  double px = sx, py = sy;
  w.poses.resize(o.frames);
  smooth.resize(o.frames);
  for (int i = 0; i < o.frames; ++i) {
    const double s = i / o.fps;
    if (i > 0) {
      const double mid = o.street ? travel : yaw_at((i - 0.5) / o.fps);
      px += o.speed / o.fps * std::cos(mid);
      py += o.speed / o.fps * std::sin(mid);
    }
    const double alt = o.altitude * (1 + 0.08 * std::sin(2 * kPi * s / alt_period + alt_phase));
    const double pitch = o.pitch_deg * kDeg + 3 * kDeg * std::sin(2 * kPi * s / pitch_period + pitch_phase);
    const double roll = 1.5 * kDeg * std::sin(2 * kPi * s / roll_period + roll_phase);
    Eigen::Matrix<double, 6, 1> offset = Eigen::Matrix<double, 6, 1>::Zero();
    for (const auto& [frame, impulse] : jerks) {
      if (frame <= i) offset += impulse * std::exp(-(i - frame) / kRecoveryFrames);
    }
    Pose& p = w.poses[i];
    p.rotation = look_rotation(yaw_at(s), pitch, roll);
    p.translation = Eigen::Vector3d(px, py, alt);
    smooth[i] = p;
    const Eigen::Vector3d rv(offset[1], offset[0], offset[2]);  // camera x: pitch, y: yaw, z: roll
    if (rv.norm() > 0)
      p.rotation = p.rotation * Eigen::AngleAxisd(rv.norm(), rv.normalized()).toRotationMatrix();
    p.translation = Eigen::Vector3d(px + offset[3], py + offset[4], std::max(1.0, alt + offset[5]));
  }
}

void make_objects(const WorldOptions& o, const std::vector<Pose>& poses, World& w) {
  Rng rng(stream_seed(o.seed, 3));
  std::map<std::tuple<int, int64_t, int, int>, Lane> lanes;  // (axis, road, direction, lane)
  std::vector<std::function<ObjectState(double)>> tracks;
  int id = 0;
  for (int n = 0; n < o.objects; ++n) {
    const bool pedestrian = rng.uniform() < o.pedestrian_fraction;
    ObjectState base;
    base.look = static_cast<uint32_t>(rng.next());
    const double jitter = rng.uniform(0.92, 1.08);
    if (pedestrian) {
      base.cls = ObjectClass::kPedestrian;
      base.length = base.width = rng.uniform(0.45, 0.6);
      base.height = rng.uniform(1.6, 1.9);
    } else {
      const double r = rng.uniform();
      if (r < 0.62) {
        base.cls = ObjectClass::kCar, base.length = 4.5, base.width = 1.8, base.height = 1.5;
      } else if (r < 0.80) {
        base.cls = ObjectClass::kVan, base.length = 5.0, base.width = 2.0, base.height = 2.2;
      } else if (r < 0.90) {
        base.cls = ObjectClass::kTruck, base.length = 8.0, base.width = 2.5, base.height = 3.5;
      } else {
        base.cls = ObjectClass::kBus, base.length = 12.0, base.width = 2.5, base.height = 3.2;
      }
      base.length *= jitter, base.width *= rng.uniform(0.95, 1.05), base.height *= rng.uniform(0.95, 1.05);
    }
    // Where the object is seen: a random pixel of a random frame, snapped to the nearest road.
    bool placed = false;
    for (int attempt = 0; attempt < 30 && !placed; ++attempt) {
      const int f0 = rng.below(o.frames);
      const double t0 = f0 / o.fps;
      Eigen::Vector3d q;
      const double u = rng.uniform(-0.1, 1.1) * o.width, v = rng.uniform(-0.1, 1.1) * o.height;
      if (!ground_point(poses[f0], w.intrinsics, u, v, q)) continue;
      if ((q - poses[f0].translation).norm() > 40 * o.altitude) continue;
      const double ry = std::round(q.y() / o.road_spacing_y) * o.road_spacing_y;
      const double rx = std::round(q.x() / o.road_spacing_x) * o.road_spacing_x;
      const int axis = std::abs(q.y() - ry) < std::abs(q.x() - rx) ? 0 : 1;  // 0: road along X
      const double centre = axis == 0 ? ry : rx;
      const double along_q = axis == 0 ? q.x() : q.y();
      const double lateral_q = (axis == 0 ? q.y() : q.x()) - centre;
      const int dir = rng.uniform() < 0.5 ? 1 : -1;
      // along = axis direction; "left" of the travel direction: +lateral for axis 0 / dir +1.
      const double left_sign = axis == 0 ? dir : -dir;
      const double heading0 = axis == 0 ? (dir > 0 ? 0 : kPi) : (dir > 0 ? kPi / 2 : -kPi / 2);
      if (pedestrian) {
        const double side = lateral_q >= 0 ? 1 : -1;
        const double walk_c = side * (kRoadHalfWidth + kSidewalkWidth / 2);
        const bool standing = rng.uniform() < 0.2;
        const double speed = standing ? 0 : rng.uniform(0.7, 1.6);
        const double wander = standing ? 0 : rng.uniform(0.2, 1.0), wander_w = rng.uniform(0.3, 1.0);
        const double wander_p = rng.uniform(0, 2 * kPi), face = rng.uniform(-kPi, kPi);
        const double s0 = along_q - dir * speed * t0;
        if (!standing) base.length = 1.5 * base.width, base.gait_amplitude = 1;
        const double gait0 = 2 * kPi * unit_hash(base.look, 0x6a17u, 0);
        base.id = ++id;
        tracks.push_back([=](double t) {
          ObjectState s = base;
          const double along = s0 + dir * speed * t;
          const double lat = walk_c + wander * std::sin(wander_w * t + wander_p);
          const double v_along = dir * speed, v_lat = wander * wander_w * std::cos(wander_w * t + wander_p);
          s.x = axis == 0 ? along : centre + lat;
          s.y = axis == 0 ? centre + lat : along;
          s.gait_phase = gait0 + 2 * kPi * speed * t / kStride;
          if (speed > 0) {
            s.heading = axis == 0 ? std::atan2(v_lat, v_along) : std::atan2(v_along, v_lat);
          } else {
            s.heading = face;
          }
          return s;
        });
        placed = true;
      } else {
        const int lane = rng.below(2);
        const auto road =
            static_cast<int64_t>(std::llround(centre / (axis == 0 ? o.road_spacing_y : o.road_spacing_x)));
        const double lat = -left_sign * (lane + 0.5) * kLaneWidth;  // right-hand traffic
        const uint32_t lane_hash =
            hash32(static_cast<uint32_t>(road), static_cast<uint32_t>(axis * 4 + (dir + 1) + lane),
                   static_cast<uint32_t>(o.seed));
        const double speed = (lane == 0 ? 9.0 : 6.0) + 4.0 * (lane_hash >> 8) / 16777216.0;
        const double amp = rng.uniform(0, 1), omega = rng.uniform(0.3, 1.2), phase = rng.uniform(0, 2 * kPi);
        const double s0 = along_q - dir * (speed * t0 + amp * std::sin(omega * t0 + phase));
        Lane& l = lanes[{axis, road, dir, lane}];
        const double half = base.length / 2 + 1 + 1.5;  // oscillation + gap
        bool clash = false;
        for (const auto& [other, other_half] : l.occupied) clash |= std::abs(other - s0) < half + other_half;
        if (clash) continue;
        l.occupied.emplace_back(s0, half);
        base.id = ++id;
        base.heading = heading0;
        tracks.push_back([=](double t) {
          ObjectState s = base;
          const double along = s0 + dir * (speed * t + amp * std::sin(omega * t + phase));
          s.x = axis == 0 ? along : centre + lat;
          s.y = axis == 0 ? centre + lat : along;
          return s;
        });
        placed = true;
      }
    }
  }
  w.objects.assign(o.frames, {});
  for (int i = 0; i < o.frames; ++i) {
    w.objects[i].reserve(tracks.size());
    for (const auto& track : tracks) w.objects[i].push_back(track(i / o.fps));
  }
}

}  // namespace

World make_world(const WorldOptions& options) {
  check_options(options);
  World w;
  w.options = options;
  w.intrinsics = intrinsics_for(options.width, options.height, options.hfov_deg);
  std::vector<Pose> smooth;
  make_camera(options, w, smooth);
  if (options.has_ground_image) {
    GroundImage& g = w.options.ground_image;
    if (g.x0 == 0 && g.x1 == 0 && g.y0 == 0 && g.y1 == 0) {
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      int n = 0;
      for (const Pose& p : smooth) {
        Eigen::Vector3d q;
        if (ground_point(p, w.intrinsics, options.width / 2.0, options.height / 2.0, q)) mean += q, ++n;
      }
      if (n > 0) mean /= n;
      const double half_w = options.ground_image_extent / 2;
      const double half_h = half_w * g.height / g.width;
      g.x0 = mean.x() - half_w, g.x1 = mean.x() + half_w, g.y0 = mean.y() - half_h, g.y1 = mean.y() + half_h;
    }
  }
  make_objects(w.options, smooth, w);
  return w;
}

}  // namespace depthmot::train::synth
