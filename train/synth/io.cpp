#include "train/synth/io.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <stdexcept>
#include <tuple>

#include "core/io/atomic_file.h"
#include "core/io/image_header.h"
#include "core/io/json.h"
#include "core/progress.h"
#include "train/synth/detector.h"
#include "train/synth/render.h"

namespace depthmot::train::synth {

namespace synth = train::synth;

namespace {

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string sequence_name(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "synth_%04d", index);
  return buf;
}

std::string frame_file(int frame, const char* ext) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%07d.%s", frame, ext);
  return buf;
}

std::string encode(const std::string& ext, const cv::Mat& image, const std::vector<int>& params,
                   const std::string& path) {
  std::vector<uchar> bytes;
  if (!cv::imencode(ext, image, bytes, params)) throw std::runtime_error(path + ": cannot encode image");
  return std::string(bytes.begin(), bytes.end());
}

synth::GroundImage load_ground(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw std::runtime_error(path + ": missing ground image");
  const cv::Mat bgr =
      core::io::decode_image(path, [](const std::string& p) { return cv::imread(p, cv::IMREAD_COLOR); });
  if (bgr.empty()) throw std::runtime_error(path + ": cannot read the ground image");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  synth::GroundImage g;
  g.width = rgb.cols, g.height = rgb.rows;
  g.rgb.resize(static_cast<size_t>(g.width) * g.height * 3);
  for (int r = 0; r < g.height; ++r)
    std::copy(rgb.ptr<uint8_t>(r), rgb.ptr<uint8_t>(r) + g.width * 3,
              g.rgb.data() + static_cast<size_t>(r) * g.width * 3);
  return g;
}

std::string encode_rgb(const synth::Frame& f, const std::vector<int>& params, const std::string& path) {
  const cv::Mat rgb(f.height, f.width, CV_8UC3, const_cast<uint8_t*>(f.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return encode(".jpg", bgr, params, path);
}

/// Depth as uint16 centimetres (0 for sky, no depth or beyond 655.35 m).
std::string encode_depth(const synth::Frame& f, const std::vector<int>& params, const std::string& path) {
  cv::Mat depth(f.height, f.width, CV_16UC1);
  for (int r = 0; r < f.height; ++r) {
    auto* d = depth.ptr<uint16_t>(r);
    const float* z = f.depth.data() + static_cast<size_t>(r) * f.width;
    for (int c = 0; c < f.width; ++c) {
      const double cm = std::floor(100.0 * z[c] + 0.5);
      d[c] = cm > 0 && cm <= 65535 ? static_cast<uint16_t>(cm) : 0;
    }
  }
  return encode(".png", depth, params, path);
}

// One tile of the preview sheet: the frame with its boxes and ids above its depth (inverse depth through
// the turbo colour map, black where there is none), each scaled to at most 480 px wide.
cv::Mat preview_tile(const synth::Frame& f) {
  const cv::Mat rgb(f.height, f.width, CV_8UC3, const_cast<uint8_t*>(f.rgb.data()));
  cv::Mat bgr, inv(f.height, f.width, CV_8UC1), depth;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  float zmin = 0, zmax = 0;
  for (float z : f.depth)
    if (z > 0) {
      zmin = zmin == 0 ? z : std::min(zmin, z);
      zmax = std::max(zmax, z);
    }
  // Inverse depth stretched over the frame's range: near = red, far = blue.
  const double lo = zmax > 0 ? 1.0 / zmax : 0, hi = zmin > 0 ? 1.0 / zmin : 1;
  for (int r = 0; r < f.height; ++r)
    for (int c = 0; c < f.width; ++c) {
      const float z = f.depth[static_cast<size_t>(r) * f.width + c];
      inv.at<uint8_t>(r, c) =
          z > 0 ? cv::saturate_cast<uint8_t>(1 + 254.0 * (1.0 / z - lo) / std::max(1e-12, hi - lo)) : 0;
    }
  cv::applyColorMap(inv, depth, cv::COLORMAP_TURBO);
  depth.setTo(cv::Scalar(0, 0, 0), inv == 0);
  const double scale = std::min(1.0, 480.0 / f.width);
  for (const train::Annotation& a : f.annotations) {
    const cv::Scalar colour = a.cls == 1 ? cv::Scalar(60, 220, 60) : cv::Scalar(40, 160, 255);
    cv::rectangle(bgr, cv::Rect2f(a.x, a.y, a.w, a.h), colour, std::max(1, int(std::lround(1 / scale))));
    cv::putText(bgr, std::to_string(a.id), cv::Point(int(a.x), std::max(10, int(a.y) - 2)),
                cv::FONT_HERSHEY_SIMPLEX, 0.4 / scale, colour, std::max(1, int(std::lround(1 / scale))));
  }
  cv::putText(bgr, "frame " + std::to_string(f.frame), cv::Point(8, int(24 / scale)),
              cv::FONT_HERSHEY_SIMPLEX, 0.6 / scale, cv::Scalar(255, 255, 255),
              std::max(1, int(std::lround(2 / scale))));
  cv::Mat tile;
  cv::vconcat(bgr, depth, tile);
  cv::resize(tile, tile, cv::Size(), scale, scale, cv::INTER_AREA);
  return tile;
}

struct Row {
  int frame;
  train::Annotation a;
};

/// Integer box with rounded edges, at least 1 px, inside the image.
std::array<long, 4> integer_box(const train::Annotation& a, int width, int height) {
  long x0 = std::lround(a.x), y0 = std::lround(a.y);
  long x1 = std::lround(a.x + a.w), y1 = std::lround(a.y + a.h);
  x0 = std::min<long>(x0, width - 1), y0 = std::min<long>(y0, height - 1);
  x1 = std::max(x1, x0 + 1), y1 = std::max(y1, y0 + 1);
  return {x0, y0, x1 - x0, y1 - y0};
}

std::string json_counts(const std::map<std::string, int>& m) {
  std::string s = "{";
  for (const auto& [k, v] : m)
    s += std::string(s.size() > 1 ? ", " : "") + "\"" + k + "\": " + std::to_string(v);
  return s + "}";
}

}  // namespace

synth::WorldOptions synth_world_options(const SynthOptions& o, int index) {
  synth::WorldOptions w;
  w.seed =
      static_cast<uint64_t>(synth::hash32(static_cast<uint32_t>(o.seed), static_cast<uint32_t>(o.seed >> 32),
                                          static_cast<uint32_t>(index))) |
      (static_cast<uint64_t>(index) << 32);
  w.width = o.width, w.height = o.height, w.frames = o.frames, w.fps = o.fps, w.objects = o.objects;
  w.pedestrian_fraction = o.pedestrians;
  w.speed = o.speed, w.altitude = o.altitude, w.pitch_deg = o.pitch, w.hfov_deg = o.hfov;
  w.yaw_amplitude_deg = o.yaw_amplitude;
  w.street = o.street;
  w.jerk = o.jerk, w.jerk_rate = o.jerk_rate;
  w.ground_image_extent = o.ground_extent;
  return w;
}

std::vector<SynthSequenceSummary> write_synth_dataset(const SynthOptions& o, bool force_progress) {
  if (o.out.empty()) throw std::invalid_argument("[write_synth_dataset] expected an output folder, got \"\"");
  if (o.sequences < 1 || o.quality < 1 || o.quality > 100)
    throw std::invalid_argument(
        "[write_synth_dataset] expected sequences >= 1 and quality in [1, 100], got " +
        std::to_string(o.sequences) + " and " + std::to_string(o.quality));
  synth::GroundImage ground;
  if (!o.ground.empty()) ground = load_ground(o.ground);
  const std::string root = o.out + "/";
  std::vector<SynthSequenceSummary> out;
  std::vector<synth::World> worlds;
  for (int s = 0; s < o.sequences; ++s) {  // all worlds first: option errors before any file is written
    synth::WorldOptions wo = synth_world_options(o, s);
    if (!o.ground.empty()) wo.has_ground_image = true, wo.ground_image = ground;
    worlds.push_back(synth::make_world(wo));
  }
  core::ProgressBar bar("synth", static_cast<int64_t>(o.sequences) * o.frames, force_progress);
  int64_t done = 0;
  const std::vector<int> jpeg_params = {cv::IMWRITE_JPEG_QUALITY, o.quality};
  const std::vector<int> png_params = {cv::IMWRITE_PNG_COMPRESSION, 1};
  for (int s = 0; s < o.sequences; ++s) {
    const synth::World& world = worlds[s];
    SynthSequenceSummary sum;
    sum.name = sequence_name(s);
    sum.frames = world.frames();
    sum.jerk_frames = world.jerk_frames;
    for (const synth::ObjectState& obj : world.objects[0]) ++sum.objects[synth::class_name(obj.cls)];
    std::vector<Row> rows;
    std::set<int> annotated_ids;
    // Frames in parallel (each rendered by one thread: nested regions are serial), written as they come.
    const std::string image_dir = root + "sequences/" + sum.name, depth_dir = root + "depth/" + sum.name;
    std::error_code ec;
    std::filesystem::create_directories(image_dir, ec);
    std::filesystem::create_directories(depth_dir, ec);
    std::vector<std::vector<train::Annotation>> per_frame(world.frames());
    // Four evenly spaced frames (all of a shorter sequence) for the preview sheet.
    std::map<int, cv::Mat> preview;
    for (int k = 0; k < std::min(4, world.frames()); ++k)
      preview[world.frames() <= 4 ? k : k * (world.frames() - 1) / 3] = cv::Mat();
    std::exception_ptr error;
#pragma omp parallel
    {
      synth::Frame f;  // one per thread, its buffers reused
#pragma omp for schedule(dynamic, 1)
      for (int i = 0; i < world.frames(); ++i) {
        try {
          synth::render_frame(world, i, f);
          const std::string image_path = image_dir + "/" + frame_file(f.frame, "jpg");
          const std::string depth_path = depth_dir + "/" + frame_file(f.frame, "png");
          core::io::write_file_atomic(image_path, encode_rgb(f, jpeg_params, image_path));
          core::io::write_file_atomic(depth_path, encode_depth(f, png_params, depth_path));
          per_frame[i] = f.annotations;
          if (auto it = preview.find(i); it != preview.end()) it->second = preview_tile(f);
        } catch (...) {
#pragma omp critical(synth_error)
          if (!error) error = std::current_exception();
        }
#pragma omp critical(synth_progress)
        bar.update(++done, sum.name);
      }
    }
    if (error) std::rethrow_exception(error);
    std::vector<cv::Mat> tiles;
    for (auto& kv : preview) tiles.push_back(kv.second);
    cv::Mat sheet;
    cv::hconcat(tiles, sheet);
    std::filesystem::create_directories(root + "preview", ec);
    const std::string preview_path = root + "preview/" + sum.name + ".jpg";
    core::io::write_file_atomic(preview_path,
                                encode(".jpg", sheet, {cv::IMWRITE_JPEG_QUALITY, 90}, preview_path));
    for (int i = 0; i < world.frames(); ++i) {
      for (const train::Annotation& a : per_frame[i]) {
        rows.push_back({i + 1, a});
        annotated_ids.insert(static_cast<int>(a.id));
      }
    }
    std::stable_sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) {
      return std::tie(a.a.id, a.frame) < std::tie(b.a.id, b.frame);
    });
    std::string ann;
    for (const Row& r : rows) {
      const auto b = integer_box(r.a, o.width, o.height);
      char line[160];
      std::snprintf(line, sizeof line, "%d,%lld,%ld,%ld,%ld,%ld,1,%d,%d,%d\n", r.frame,
                    static_cast<long long>(r.a.id), b[0], b[1], b[2], b[3], r.a.cls, r.a.truncation,
                    r.a.occlusion);
      ann += line;
    }
    sum.rows = static_cast<int64_t>(rows.size());
    for (const synth::ObjectState& obj : world.objects[0])
      if (annotated_ids.count(obj.id)) ++sum.annotated[synth::class_name(obj.cls)];
    std::string poses;
    for (int i = 0; i < world.frames(); ++i) {
      const Eigen::Matrix<double, 3, 4> m = world.poses[i].matrix();
      poses += std::to_string(i + 1);
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) poses.append(" ").append(fmt("%.17g", m(r, c)));
      poses += "\n";
    }
    const synth::Intrinsics& k = world.intrinsics;
    const std::string calib = fmt("%.17g", k.fx) + " " + fmt("%.17g", k.fy) + " " + fmt("%.17g", k.cx) + " " +
                              fmt("%.17g", k.cy) + "\n";
    core::io::write_file_atomic(root + "annotations/" + sum.name + ".txt", ann);
    if (o.detections) {
      train::synth::DetectorOptions det = o.detector;
      det.seed = worlds[s].options.seed ^ 0xD7E7EC7ull;
      std::string text;
      for (int i = 0; i < world.frames(); ++i)
        for (const auto& d : train::synth::simulate_detections(per_frame[i], i + 1, o.width, o.height, det)) {
          char line[160];
          std::snprintf(line, sizeof line, "%d,-1,%.2f,%.2f,%.2f,%.2f,%.3f,%d,-1,-1\n", i + 1, d.x, d.y, d.w,
                        d.h, d.score, d.cls);
          text += line;
        }
      std::filesystem::create_directories(root + "detections", ec);
      core::io::write_file_atomic(root + "detections/" + sum.name + ".txt", text);
    }
    core::io::write_file_atomic(root + "poses/" + sum.name + ".txt", poses);
    core::io::write_file_atomic(root + "calib/" + sum.name + ".txt", calib);
    out.push_back(std::move(sum));
  }
  bar.finish();

  std::string j =
      "{\n  \"tool\": \"depthmot-synth\",\n  \"version\": \"" + std::string(kSynthVersion) + "\",\n";
  j += "  \"seed\": " + std::to_string(o.seed) + ",\n  \"options\": {";
  j += "\"sequences\": " + std::to_string(o.sequences) + ", \"frames\": " + std::to_string(o.frames) +
       ", \"width\": " + std::to_string(o.width) + ", \"height\": " + std::to_string(o.height) +
       ", \"objects\": " + std::to_string(o.objects) + ", \"pedestrians\": " + fmt("%.10g", o.pedestrians) +
       ", \"fps\": " + fmt("%.10g", o.fps) + ", \"speed\": " + fmt("%.10g", o.speed) +
       ", \"altitude\": " + fmt("%.10g", o.altitude) + ", \"pitch\": " + fmt("%.10g", o.pitch) +
       ", \"hfov\": " + fmt("%.10g", o.hfov) + ", \"yaw_amplitude\": " + fmt("%.10g", o.yaw_amplitude) +
       ", \"street\": " + (o.street ? "true" : "false") + ", \"jerk\": " + fmt("%.10g", o.jerk) +
       ", \"jerk_rate\": " + fmt("%.10g", o.jerk_rate) + ", \"ground\": \"" +
       core::io::json_escape(o.ground) + "\", \"ground_extent\": " + fmt("%.10g", o.ground_extent) +
       ", \"quality\": " + std::to_string(o.quality) +
       ", \"detections\": " + (o.detections ? "true" : "false") +
       ", \"det_miss\": " + fmt("%.10g", o.detector.miss_rate) +
       ", \"det_jitter\": " + fmt("%.10g", o.detector.jitter) +
       ", \"det_fp\": " + fmt("%.10g", o.detector.false_positives) + "},\n";
  j += "  \"conventions\": {\"world\": \"X east, Y north, Z up, ground Z = 0, metres\", "
       "\"camera\": \"x right, y down, z forward (OpenCV)\", \"pose\": \"camera-to-world 3x4, row-major\", "
       "\"pixel_centre\": \"(col + 0.5, row + 0.5)\", \"depth\": \"uint16 PNG, camera-frame z in cm, 0 = sky "
       "/ "
       "none / beyond 655.35 m\", \"categories\": {\"1\": \"pedestrian\", \"4\": \"car\", \"5\": \"van\", "
       "\"6\": "
       "\"truck\", \"9\": \"bus\"}},\n  \"sequences\": [";
  for (size_t s = 0; s < out.size(); ++s) {
    const SynthSequenceSummary& sum = out[s];
    const synth::Intrinsics& k = worlds[s].intrinsics;
    std::string jerks;
    for (int f : sum.jerk_frames) jerks.append(jerks.empty() ? "" : ", ").append(std::to_string(f));
    j += std::string(s ? "," : "") + "\n    {\"name\": \"" + sum.name +
         "\", \"seed\": " + std::to_string(worlds[s].options.seed) +
         ", \"frames\": " + std::to_string(sum.frames) + ", \"width\": " + std::to_string(o.width) +
         ", \"height\": " + std::to_string(o.height) + ", \"fps\": " + fmt("%.10g", o.fps) +
         ",\n     \"K\": [" + fmt("%.17g", k.fx) + ", 0, " + fmt("%.17g", k.cx) + ", 0, " +
         fmt("%.17g", k.fy) + ", " + fmt("%.17g", k.cy) + ", 0, 0, 1]" + ",\n     \"jerk_frames\": [" +
         jerks + "],\n     \"objects\": " + json_counts(sum.objects) +
         ", \"annotated_objects\": " + json_counts(sum.annotated) +
         ", \"annotation_rows\": " + std::to_string(sum.rows) +
         ",\n     \"files\": {\"images\": \"sequences/" + sum.name + "/%07d.jpg\", \"depth\": \"depth/" +
         sum.name + "/%07d.png\", \"annotations\": \"annotations/" + sum.name +
         ".txt\", \"poses\": \"poses/" + sum.name + ".txt\", \"calib\": \"calib/" + sum.name +
         ".txt\", \"preview\": \"preview/" + sum.name + ".jpg\"" +
         (o.detections ? ", \"detections\": \"detections/" + sum.name + ".txt\"" : std::string()) + "}}";
  }
  j += "\n  ]\n}\n";
  core::io::write_file_atomic(root + "manifest.json", j);
  return out;
}

}  // namespace depthmot::train::synth
