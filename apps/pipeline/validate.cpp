#include "apps/pipeline/validate.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/pipeline/camera_truth.h"
#include "core/io/atomic_file.h"
#include "core/progress.h"
#include "depth/metrics.h"
#include "tracker/eval/protocols.h"

namespace depthmot::pipeline {

namespace fs = std::filesystem;

namespace {

bool is_visdrone(const ValidationSetup& s) {
  if (s.layout == "visdrone") return true;
  if (s.layout == "mot") return false;
  throw std::invalid_argument("[validate] expected a layout of visdrone or mot, got '" + s.layout + "'");
}

fs::path sequence_dir(const ValidationSetup& s, const std::string& seq) {
  return is_visdrone(s) ? fs::path(s.root) / "sequences" / seq : fs::path(s.root) / seq;
}

fs::path gt_path(const ValidationSetup& s, const std::string& seq) {
  return is_visdrone(s) ? fs::path(s.root) / "annotations" / (seq + ".txt")
                        : fs::path(s.root) / seq / "gt" / "gt.txt";
}

core::Tensor to_tensor(const FloatImage& im) {
  return core::from_vector(im.data, {im.height, im.width});
}

// Inverse depth in MAGMA on the scale [lo, hi] (near = bright); pixels without depth black.
cv::Mat colorize_inverse(const FloatImage& depth, double scale, double lo, double hi) {
  cv::Mat v(depth.height, depth.width, CV_8UC1);
  cv::Mat valid(depth.height, depth.width, CV_8UC1);
  for (int y = 0; y < depth.height; ++y)
    for (int x = 0; x < depth.width; ++x) {
      const double d = depth.data[size_t(y) * depth.width + x] * scale;
      valid.at<uint8_t>(y, x) = d > 0 && std::isfinite(d);
      const double t = valid.at<uint8_t>(y, x) ? (1.0 / d - lo) / (hi - lo) : 0.0;
      v.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(255.0 * std::clamp(t, 0.0, 1.0));
    }
  cv::Mat out;
  cv::applyColorMap(v, out, cv::COLORMAP_MAGMA);
  out.setTo(cv::Scalar(0, 0, 0), valid == 0);
  return out;
}

// frame | predicted depth (median-scaled to the truth) | true depth, at half size.
void write_depth_image(const std::string& path, const cv::Mat& bgr, const FloatImage& pred,
                       const FloatImage& gt, double ratio) {
  std::vector<float> inv;
  for (float d : gt.data)
    if (d > 0 && std::isfinite(d)) inv.push_back(1.0f / d);
  if (inv.empty()) return;
  std::sort(inv.begin(), inv.end());
  const double lo = inv.front(), hi = std::max(double(inv[inv.size() * 95 / 100]), lo * 1.001 + 1e-9);
  cv::Mat row;
  cv::hconcat(
      std::vector<cv::Mat>{bgr, colorize_inverse(pred, ratio, lo, hi), colorize_inverse(gt, 1, lo, hi)}, row);
  cv::resize(row, row, cv::Size(row.cols / 2, row.rows / 2), 0, 0, cv::INTER_AREA);
  std::vector<uint8_t> png;
  cv::imencode(".png", row, png);
  core::io::write_file_atomic(path, std::string(png.begin(), png.end()));
}

}  // namespace

std::vector<std::pair<std::string, double>> ValidationScores::named() const {
  std::vector<std::pair<std::string, double>> out = {{"HOTA", hota},
                                                     {"MOTA", mota},
                                                     {"IDF1", idf1},
                                                     {"IDSW", double(idsw)},
                                                     {"depth_abs_rel", depth_abs_rel},
                                                     {"depth_a1", depth_a1},
                                                     {"depth_abs_rel_flat", depth_abs_rel_flat},
                                                     {"pose_ate", pose_ate}};
  for (const auto& [seq, h] : sequence_hota) out.emplace_back("HOTA:" + seq, h);
  return out;
}

std::vector<std::string> validation_sequences(const ValidationSetup& s) {
  const fs::path base = is_visdrone(s) ? fs::path(s.root) / "sequences" : fs::path(s.root);
  std::vector<std::string> names = s.sequences;
  if (names.empty()) {
    if (!fs::is_directory(base)) throw std::runtime_error(base.string() + ": no such folder");
    for (const auto& e : fs::directory_iterator(base))
      if (e.is_directory() && fs::exists(gt_path(s, e.path().filename().string())))
        names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    if (names.empty())
      throw std::runtime_error(base.string() + ": no sequence with ground truth to validate on");
  }
  for (const std::string& n : names) {
    if (!fs::is_directory(sequence_dir(s, n)))
      throw std::runtime_error(sequence_dir(s, n).string() + ": no such sequence folder");
    if (!fs::exists(gt_path(s, n))) throw std::runtime_error(gt_path(s, n).string() + ": no such file");
  }
  return names;
}

TrackOptions validation_track_options(const std::string& weights, const ValidationSetup& s,
                                      const std::string& seq) {
  TrackOptions o;
  o.input = sequence_dir(s, seq).string();
  o.weights = weights;
  o.arch = s.arch;
  o.input_w = s.input_w;
  o.input_h = s.input_h;
  o.cmc = s.cmc;
  o.tracker = s.tracker;
  o.out = (fs::path(s.results_dir) / (seq + ".txt")).string();
  o.format = ResultFormat::kMot;  // class -1: every evaluated category counts (class-agnostic)
  o.quiet = true;
  const core::FrameRange& range = s.frames.of(seq);
  if (!range.whole()) o.frames = range.text();
  return o;
}

ValidationScores validate_checkpoint(const std::string& weights, const ValidationSetup& s) {
  const double t0 = core::now_ms();
  const std::vector<std::string> names = validation_sequences(s);
  const bool visdrone = is_visdrone(s);
  const tracker::eval::EvalProtocol protocol =
      visdrone ? tracker::eval::EvalProtocol::kVisDrone : tracker::eval::EvalProtocol::kMot;
  fs::create_directories(s.results_dir);

  depth::DepthEvaluator depth_eval({.min_depth = 0.1, .max_depth = 500});
  depth::DepthEvaluator flat_eval(depth_eval.options());  // a constant prediction, for reference
  std::vector<double> ates;
  std::vector<tracker::eval::SequenceFiles> files;
  for (const std::string& seq : names) {
    const fs::path dir = sequence_dir(s, seq);
    std::optional<CameraTruth> truth;
    if (s.arch == "depthmot-dla34" && fs::exists(fs::path(s.root) / "poses" / (seq + ".txt")) &&
        fs::is_directory(fs::path(s.root) / "depth" / seq))
      truth = read_camera_truth_for_sequence(dir.string());
    std::vector<Eigen::Matrix4d> gt_poses, pred_relative;

    TrackOptions o = validation_track_options(weights, s, seq);
    const core::FrameRange& range = s.frames.of(seq);
    const int stride = std::max(s.depth_stride, 1);
    auto score_depth = [&](int frame, const cv::Mat& bgr, const FloatImage& disp) {
      const bool scored = (frame - 1) % stride == 0;
      const bool picture = !s.depth_images_dir.empty() && (frame - 1) % 50 == 0 && frame <= 101;
      if (!scored && !picture) return;
      const FloatImage gt = truth->depth(frame);
      if (gt.width != disp.width || gt.height != disp.height) return;
      const FloatImage pred = disparity_to_depth(disp);
      const core::Tensor g = to_tensor(gt), p = to_tensor(pred);
      const depth::ImageDepthErrors e =
          scored ? depth_eval.add(g, p) : depth::depth_errors(g, p, depth_eval.options());
      if (scored) flat_eval.add(g, core::ones({gt.height, gt.width}));
      if (picture) {
        fs::create_directories(s.depth_images_dir);
        write_depth_image(
            (fs::path(s.depth_images_dir) / (seq + "_" + std::to_string(frame) + ".png")).string(), bgr, pred,
            gt, e.valid_pixels > 0 ? e.ratio : 1.0);
      }
    };
    if (truth)
      o.on_network_frame = [&](int frame, const cv::Mat& bgr, const FloatImage& disp,
                               const Eigen::Matrix4d* pose) {
        if (disp.width == 0) return;
        score_depth(frame, bgr, disp);
        // Poses pair up from the first frame on: the network's (prev -> cur) with the true one of cur.
        const auto g = truth->cam_to_world.find(frame);
        if (g == truth->cam_to_world.end()) return;
        if (pose != nullptr && !gt_poses.empty()) pred_relative.push_back(*pose);
        if (pose != nullptr || gt_poses.empty()) gt_poses.push_back(g->second);
      };
    run_tracking(o);
    if (gt_poses.size() >= 2 && pred_relative.size() + 1 == gt_poses.size())
      ates.push_back(
          depth::pose_errors_relative(gt_poses, pred_relative, depth::RelativePose::kCurrentToNext).ate_mean);
    files.push_back(tracker::eval::sequence_files(gt_path(s, seq).string(), o.out, protocol, seq));
    files.back().first_frame = range.first;
    files.back().last_frame = range.last;
  }

  tracker::eval::ProtocolOptions popt;
  popt.protocol = protocol;
  const tracker::eval::EvalReport rep = tracker::eval::evaluate_sequences(files, popt);
  const std::map<std::string, double> f = tracker::eval::summary_fields(rep.blocks.at(0).rows.back().second);
  ValidationScores r;
  r.hota = f.at("HOTA");
  r.mota = f.at("MOTA");
  r.idf1 = f.at("IDF1");
  r.idsw = static_cast<int64_t>(f.at("IDSW"));
  if (names.size() > 1)
    for (size_t k = 0; k < names.size(); ++k)
      r.sequence_hota.emplace_back(names[k],
                                   tracker::eval::summary_fields(rep.blocks.at(0).rows[k].second).at("HOTA"));
  const depth::DepthErrors de = depth_eval.mean();
  r.depth_abs_rel = de.abs_rel;
  r.depth_a1 = de.a1;
  r.depth_abs_rel_flat = flat_eval.mean().abs_rel;
  r.pose_ate = NAN;
  if (!ates.empty()) {
    r.pose_ate = 0;
    for (double a : ates) r.pose_ate += a / double(ates.size());
  }
  r.seconds = (core::now_ms() - t0) / 1000.0;
  return r;
}

}  // namespace depthmot::pipeline
