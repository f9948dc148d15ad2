#include "apps/pipeline/tracking.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "apps/pipeline/camera_truth.h"
#include "apps/pipeline/decode.h"
#include "apps/pipeline/gmc.h"
#include "apps/pipeline/preprocess.h"
#include "apps/pipeline/render.h"
#include "apps/pipeline/track_io.h"
#include "core/autograd/grad_mode.h"
#include "core/frame_range.h"
#include "core/progress.h"
#include "depth/dla_depth.h"
#include "depth/models.h"
#include "nn/dla.h"
#include "tracker/byte_tracker.h"
#include "tracker/sort.h"

namespace depthmot::pipeline {

using core::now_ms;
using core::ProgressBar;
using depth::Model;
using tracker::Detection;
using tracker::TrackOutput;
using tracker::eval::read_seqinfo;
using tracker::eval::SequenceInfo;

std::string TrackSummary::describe() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "depthmot-track: %d frames, %d tracker calls, %d tracks, %lld boxes -> %s\n"
                "  tracker %.1f ms (%.0f calls/s), camera motion %.1f ms, network %.1f s, pipeline %.1f s "
                "(%.1f fps)",
                frames, tracker_calls, tracks, boxes, out.c_str(), tracker_ms,
                tracker_ms > 0 ? 1000.0 * tracker_calls / tracker_ms : 0.0, cmc_ms, network_ms / 1000,
                total_ms / 1000, total_ms > 0 ? 1000.0 * frames / total_ms : 0.0);
  return buf;
}

namespace {

// One tracker of either family.
struct AnyTracker {
  std::unique_ptr<tracker::ByteTracker> byte;
  std::unique_ptr<tracker::SortTracker> sort;
  std::vector<TrackOutput> update(const std::vector<Detection>& dets, const tracker::FrameContext& ctx) {
    return byte ? byte->update(dets, ctx) : sort->update(dets);
  }
};

AnyTracker make_tracker(const TrackOptions& o, double frame_rate) {
  AnyTracker t;
  if (o.tracker == TrackerKind::kSort) {
    tracker::SortConfig c;
    c.max_age = o.sort_max_age;
    c.min_hits = o.sort_min_hits;
    c.iou_threshold = o.sort_iou;
    t.sort = std::make_unique<tracker::SortTracker>(c);
    return t;
  }
  const bool dm = o.tracker == TrackerKind::kDepthMot;
  tracker::ByteTrackConfig c =
      dm ? tracker::ByteTrackConfig::depthmot(o.track_thresh >= 0 ? o.track_thresh : 0.4)
         : tracker::ByteTrackConfig::bytetrack();
  if (o.track_thresh >= 0) c.track_thresh = o.track_thresh;
  if (o.match_thresh >= 0) c.match_thresh = o.match_thresh;
  if (o.second_thresh >= 0) c.second_thresh = o.second_thresh;
  if (o.unconfirmed_thresh >= 0) c.unconfirmed_thresh = o.unconfirmed_thresh;
  if (o.new_track_thresh >= 0) c.birth_offset = o.new_track_thresh - c.track_thresh;
  c.track_buffer = o.track_buffer;
  c.frame_rate = frame_rate;
  if (o.mot20) c.fuse_score = false;
  if (dm && !o.kf_quirk) c.kalman = tracker::KalmanKind::kXywh;
  c.depth_levels = o.depth_levels;
  c.depth_levels_low = o.depth_levels_low;
  c.depth_source = o.depth_source == DepthSourceKind::kPseudo ? tracker::DepthSource::kPseudo
                   : o.depth_value == DepthValueKind::kDepth  ? tracker::DepthSource::kDepth
                                                              : tracker::DepthSource::kDisparity;
  t.byte = std::make_unique<tracker::ByteTracker>(c);
  return t;
}

// The network side: detections, per-box depth, depth map and relative pose of each frame.
class Network {
 public:
  Network(const TrackOptions& o) : o_(o) {
    std::string summary;
    model_ = depth::load_model(o.arch, o.weights, o.num_classes, true, &summary);
    if (!o.quiet) std::fprintf(stderr, "depthmot-track: %s\n", summary.c_str());
    model_.module->eval();
    letterbox_ = o.letterbox >= 0 ? o.letterbox == 1 : model_.fairmot != nullptr;
  }

  bool has_depth() const { return model_.depthmot != nullptr; }

  struct Frame {
    std::vector<Detection> dets;
    FloatImage disparity;                 // original frame size (DepthMOT only)
    FloatImage depth;                     // its depth, when --depth-value depth or --cmc pose needs it
    std::optional<Eigen::Matrix4d> pose;  // previous camera -> current camera (from frame 2 on)
  };

  Frame run(const cv::Mat& bgr) {
    core::NoGradGuard no_grad;
    const core::Tensor x = image_to_tensor(bgr, o_.input_w, o_.input_h, letterbox_);
    Frame f;
    nn::HeadOutputs heads;
    if (model_.fairmot != nullptr) {
      heads = model_.fairmot->forward_heads(x);
    } else {
      depth::DLADepthOutputs out = model_.depthmot->forward_all(x);
      heads = std::move(out.heads);
      f.disparity = upsample_nearest(out.disps.at(0), bgr.cols, bgr.rows);
      if (prev_input_.defined()) {
        const core::Tensor T =
            model_.depthmot->forward_pose(prev_input_, x, o_.pose_invert).transform.contiguous();
        Eigen::Matrix4d m;
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) m(r, c) = T.data<float>()[r * 4 + c];
        f.pose = m;
      }
      prev_input_ = x;
    }
    const auto reg = heads.find("reg");
    std::vector<RawDetection> raw = mot_decode(heads.at("hm"), heads.at("wh"),
                                               reg == heads.end() ? core::Tensor() : reg->second, o_.top_k);
    InputMapping m;
    m.kind = o_.map_official ? InputMapping::kCenterNetAffine
                             : (letterbox_ ? InputMapping::kLetterbox : InputMapping::kPlainResize);
    m.input_w = o_.input_w;
    m.input_h = o_.input_h;
    m.image_w = bgr.cols;
    m.image_h = bgr.rows;
    map_to_image(raw, m);
    group_by_class(raw);
    if (has_depth() && (o_.depth_value == DepthValueKind::kDepth || o_.cmc == CmcMode::kPose))
      f.depth = disparity_to_depth(f.disparity);
    for (const RawDetection& r : raw) {
      if (!(r.score > 0.1)) continue;               // below every tracker's low-score floor
      if (!(r.x2 > r.x1 && r.y2 > r.y1)) continue;  // degenerate ltrb (the official code passes them on)
      Detection d;
      d.box = tracker::Box::from_tlbr(Eigen::Vector4d(r.x1, r.y1, r.x2, r.y2));
      d.score = r.score;
      d.cls = r.cls;
      if (has_depth())
        d.depth = o_.depth_value == DepthValueKind::kDepth
                      ? box_mean_disparity(f.depth, r.x1, r.y1, r.x2, r.y2)
                      : box_depth(f.disparity, r.x1, r.y1, r.x2, r.y2);
      f.dets.push_back(d);
    }
    return f;
  }

 private:
  const TrackOptions& o_;
  Model model_;
  bool letterbox_ = false;
  core::Tensor prev_input_;
};

// DepthMOT's normalised intrinsics scaled to the frame (the VisDrone K of its code is overwritten).
Eigen::Matrix3d depthmot_intrinsics(int width, int height) {
  Eigen::Matrix3d K;
  K << 0.58 * width, 0, 0.5 * width, 0, 1.92 * height, 0.5 * height, 0, 0, 1;
  return K;
}

// The official output filter, each part off unless its option was given.
bool keep_box(const TrackOptions& o, const TrackOutput& t) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  return tracker::passes_output_filter(t, o.min_box_area >= 0 ? o.min_box_area : -kInf,
                                       o.max_aspect_ratio >= 0 ? o.max_aspect_ratio : kInf);
}

}  // namespace

TrackSummary run_tracking(const TrackOptions& o) {
  const double t_start = now_ms();
  TrackSummary summary;
  // Frames are read only when something looks at them; a sequence folder otherwise gives its seqinfo.ini.
  const bool need_frames = !o.weights.empty() || o.cmc == CmcMode::kGmc || !o.render.empty();
  std::optional<FrameSource> source;
  std::optional<SequenceInfo> ini;
  int input_frames = 0;  // length and rate of an image folder / video that is not decoded
  double input_fps = 0;
  if (need_frames) {
    source.emplace(FrameSource::open(o.input));
  } else if (!o.input.empty()) {
    const std::filesystem::path p = std::filesystem::path(o.input) / "seqinfo.ini";
    if (std::filesystem::is_directory(o.input) && std::filesystem::exists(p)) {
      ini = read_seqinfo(p.string());
    } else {
      const FrameSource probe = FrameSource::open(o.input);
      if (probe.seqinfo()) ini = *probe.seqinfo();
      input_frames = probe.frame_count();
      input_fps = probe.fps();
    }
  }
  const SequenceInfo* info = source ? source->seqinfo() : (ini ? &*ini : nullptr);

  // The sequence's length when the run knows it (0 = a video until it ends, or the detection file's last
  // frame); detection rows beyond it are refused rather than dropped.
  int frames = o.seq_length;
  std::string length_text = frames ? "--seq-length " + std::to_string(frames) : "";
  if (frames == 0 && info != nullptr) {
    frames = info->seq_length;
    length_text = "the sequence's " + std::to_string(frames) + " frames (seqinfo.ini)";
  }
  if (frames == 0 && source) frames = source->frame_count();
  if (frames == 0) frames = input_frames;
  if (length_text.empty() && frames) length_text = "the input's " + std::to_string(frames) + " frames";
  std::map<int, std::vector<Detection>> file_dets;
  if (!o.detections.empty())
    file_dets = read_detections(o.detections, o.per_class, frames ? frames : kMaxFrames, length_text);
  std::unique_ptr<Network> network;
  if (!o.weights.empty()) network = std::make_unique<Network>(o);
  if (frames == 0 && !source) frames = last_frame(file_dets);  // 0: an empty detection file, no frames
  if (!o.detections.empty() && file_dets.empty() && !o.quiet)
    std::fprintf(stderr, "depthmot-track: note: %s holds no detections\n", o.detections.c_str());
  if (o.max_frames > 0 && (frames == 0 || frames > o.max_frames)) frames = o.max_frames;
  const core::FrameRange range = o.frames.empty() ? core::FrameRange{} : core::parse_frame_range(o.frames);
  frames = range.last_in(frames, "track");
  double frame_rate = o.frame_rate;
  if (frame_rate <= 0 && info != nullptr) frame_rate = info->frame_rate;
  if (frame_rate <= 0 && source) frame_rate = source->fps();
  if (frame_rate <= 0) frame_rate = input_fps;
  if (frame_rate <= 0) frame_rate = 30;

  // Trackers: one class-agnostic, or one per class (own id space).
  std::set<int> classes(o.classes.begin(), o.classes.end());
  if (o.per_class && classes.empty()) {
    for (const auto& [f, ds] : file_dets)
      for (const auto& d : ds) classes.insert(d.cls);
    for (int c = 0; network && c < std::max(o.num_classes, 1); ++c) classes.insert(c);
  }
  std::map<int, AnyTracker> trackers;
  if (o.per_class)
    for (int c : classes) trackers.emplace(c, make_tracker(o, frame_rate));
  else
    trackers.emplace(0, make_tracker(o, frame_rate));

  std::unique_ptr<SparseFlowGmc> gmc;
  if (o.cmc == CmcMode::kGmc) gmc = std::make_unique<SparseFlowGmc>(o.gmc_downscale);
  std::vector<tracker::Affine2x3> warps;
  if (o.cmc == CmcMode::kFile) warps = read_warp_file(o.cmc_file);
  std::optional<CameraTruth> truth;
  if (o.cmc == CmcMode::kTruth) truth = read_camera_truth_for_sequence(o.input);
  // The pose network learns with the K the loader gives it: a synthetic sequence's own calibration, else
  // DepthMOT's normalised K; the compensation uses the same.
  std::optional<Eigen::Matrix3d> pose_K;
  if (o.cmc == CmcMode::kPose) pose_K = read_sequence_intrinsics(o.input);

  const ResultFormat format = o.format;
  ResultWriter results(o.out, format, o.per_class, o.precision);
  std::optional<JsonLinesWriter> json;
  if (!o.json_lines.empty()) json.emplace(o.json_lines, o.precision);
  std::optional<DetectionWriter> saved_dets;
  if (!o.save_detections.empty()) saved_dets.emplace(o.save_detections);
  std::optional<Renderer> renderer;
  if (!o.render.empty()) renderer.emplace(o.render, frame_rate);

  std::set<std::pair<int, int>> ids;
  FloatImage prev_depth;
  ProgressBar progress("tracking", frames > 0 ? frames - range.first + 1 : 0, false);
  cv::Mat bgr;
  for (int f = 1; (frames == 0 && source) || f <= frames; ++f) {
    if (source) {
      if (!source->next(bgr)) {
        if (frames == 0) break;
        throw std::runtime_error(source->describe() + " ends at frame " + std::to_string(f - 1) + " of " +
                                 std::to_string(frames));
      }
    }
    if (f < range.first) continue;
    std::vector<Detection> dets;
    Network::Frame net;
    if (network) {
      const double t0 = now_ms();
      net = network->run(bgr);
      summary.network_ms += now_ms() - t0;
      if (o.on_network_frame) o.on_network_frame(f, bgr, net.disparity, net.pose ? &*net.pose : nullptr);
      dets = std::move(net.dets);
      if (saved_dets) saved_dets->add(f, dets);
    } else if (auto it = file_dets.find(f); it != file_dets.end()) {
      dets = it->second;
    }
    if (o.per_class && !classes.empty())
      dets.erase(
          std::remove_if(dets.begin(), dets.end(), [&](const Detection& d) { return !classes.count(d.cls); }),
          dets.end());
    ++summary.frames;
    std::vector<TrackOutput> out;
    if (!(o.skip_empty_frames && dets.empty())) {
      double t0 = now_ms();
      tracker::FrameContext ctx;
      ctx.image_height = source && !bgr.empty() ? bgr.rows : (info ? info->height : 0);
      tracker::Affine2x3 warp;
      if (gmc) {
        warp = gmc->apply(bgr);
        ctx.warp = &warp;
      } else if (!warps.empty() || o.cmc == CmcMode::kFile) {
        if (static_cast<size_t>(summary.tracker_calls) >= warps.size())
          throw std::runtime_error(o.cmc_file + ": has " + std::to_string(warps.size()) +
                                   " warps, tracker call " + std::to_string(summary.tracker_calls + 1) +
                                   " (frame " + std::to_string(f) + ") needs another");
        warp = warps[static_cast<size_t>(summary.tracker_calls)];
        ctx.warp = &warp;
      }
      summary.cmc_ms += now_ms() - t0;
      t0 = now_ms();
      tracker::PoseCompensation pc;
      if (o.cmc == CmcMode::kPose && net.pose && prev_depth.width > 0) {
        pc.K = pose_K ? *pose_K : depthmot_intrinsics(bgr.cols, bgr.rows);
        pc.T = *net.pose;
      } else if (truth && f > 1) {
        prev_depth = truth->depth(f - 1);
        pc.K = truth->K;
        pc.T = truth->relative(f - 1, f);
      }
      if ((o.cmc == CmcMode::kPose || truth) && prev_depth.width > 0) {
        pc.depth = tracker::DepthView{prev_depth.data.data(), prev_depth.width, prev_depth.height};
        pc.keep_height = o.pose_keep_height;
        ctx.pose = &pc;
      }
      for (auto& [cls, trk] : trackers) {
        std::vector<Detection> mine;
        if (!o.per_class)
          mine = dets;
        else
          for (const auto& d : dets)
            if (d.cls == cls) mine.push_back(d);
        for (const auto& t : trk.update(mine, ctx))
          if (keep_box(o, t)) out.push_back(t);
      }
      ++summary.tracker_calls;
      summary.tracker_ms += now_ms() - t0;
    }
    if (o.cmc == CmcMode::kPose) prev_depth = std::move(net.depth);
    for (const auto& t : out) ids.emplace(o.per_class ? t.cls : 0, t.track_id);
    results.add(f, out);
    if (json) json->add(f, out);
    if (renderer) {
      cv::Mat canvas = bgr.clone();
      cv::Mat depth_vis;
      if (net.disparity.width > 0) {
        const cv::Mat disp(net.disparity.height, net.disparity.width, CV_32F, net.disparity.data.data());
        depth_vis = Renderer::colorize_depth(disp);
      }
      renderer->draw(canvas, f, out, depth_vis.empty() ? nullptr : &depth_vis);
      renderer->write(canvas);
    }
    if (!o.quiet) progress.update(f - range.first + 1, std::to_string(out.size()) + " tracks");
  }
  if (!o.quiet) progress.finish();
  if (o.out.empty())
    std::fwrite(results.text().data(), 1, results.text().size(), stdout);
  else
    results.commit();
  if (json) json->commit();
  if (saved_dets) saved_dets->commit();
  if (renderer) renderer->close();
  summary.tracks = static_cast<int>(ids.size());
  summary.boxes = static_cast<long long>(results.num_lines());
  summary.out = o.out.empty() ? "stdout" : o.out;
  summary.total_ms = now_ms() - t_start;
  return summary;
}

}  // namespace depthmot::pipeline
