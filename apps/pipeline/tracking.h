#pragma once
// The depthmot-track pipeline as a library call (the binary is option parsing around run_tracking), so
// that tests drive it end to end.
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "apps/pipeline/decode.h"
#include "apps/pipeline/track_io.h"

namespace depthmot::pipeline {

enum class TrackerKind { kByteTrack, kDepthMot, kSort };
/// Camera-motion compensation: none; DepthMOT's depth + pose (network); BoT-SORT's sparse-flow GMC; a warp
/// file; the pose compensation with a depthmot-synth sequence's true depth and poses.
enum class CmcMode { kNone, kPose, kGmc, kFile, kTruth };
enum class DepthSourceKind { kNetwork, kPseudo };
enum class DepthValueKind { kDisparity, kDepth };

struct TrackOptions {
  std::string input;       // video / image folder / sequence folder ("" = none)
  std::string detections;  // MOT det file
  std::string weights, arch;
  int num_classes = 0;
  int input_w = 1088, input_h = 608;
  int letterbox = -1;  // -1: the architecture's default
  bool map_official = false;
  int top_k = 500;
  bool pose_invert = false;

  TrackerKind tracker = TrackerKind::kByteTrack;
  // Thresholds: NaN / -1 = the tracker's default.
  double track_thresh = -1, match_thresh = -1, second_thresh = -1, unconfirmed_thresh = -1;
  double new_track_thresh = -1;
  int track_buffer = 30;
  double frame_rate = 0;
  bool mot20 = false, kf_quirk = true;
  int depth_levels = 1, depth_levels_low = 1;
  DepthSourceKind depth_source = DepthSourceKind::kNetwork;
  DepthValueKind depth_value = DepthValueKind::kDisparity;
  int sort_max_age = 1, sort_min_hits = 3;
  double sort_iou = 0.3;
  bool per_class = false;
  std::vector<int> classes;  // per_class: classes kept (empty = all)

  CmcMode cmc = CmcMode::kNone;
  std::string cmc_file;
  int gmc_downscale = 2;
  bool pose_keep_height = false;

  int seq_length = 0;
  bool skip_empty_frames = false;
  int max_frames = 0;
  /// "A-B" / "A-" (core/frame_range.h): frames before A are read and skipped (the trackers start at A),
  /// frames after B are not read; result rows keep the sequence's frame numbers. "" = every frame.
  std::string frames;

  std::string out;
  ResultFormat format = ResultFormat::kMot;
  std::string json_lines, render;
  std::string save_detections;  // the network's detections as a detection file (DetectionWriter)
  int precision = 2;
  double min_box_area = -1, max_aspect_ratio = -1;
  int threads = 0;
  bool quiet = false;

  /// Called after the network ran on frame `frame` (1-based, pixels `bgr`) with the DepthMOT disparity at
  /// the frame's size (empty for FairMOT) and the pose network's previous-camera -> current-camera
  /// transform (null on the first frame and for FairMOT); validation scores depth and pose from it.
  std::function<void(int frame, const cv::Mat& bgr, const FloatImage& disparity, const Eigen::Matrix4d* pose)>
      on_network_frame;
};

struct TrackSummary {
  int frames = 0;         // frames processed
  int tracker_calls = 0;  // update() calls
  int tracks = 0;         // distinct reported ids (per class in per-class mode)
  long long boxes = 0;    // result lines
  double tracker_ms = 0;  // time inside the trackers' update()
  double cmc_ms = 0;      // camera-motion estimation (GMC)
  double network_ms = 0;  // network forward, decode and per-box depth
  double total_ms = 0;    // whole pipeline
  std::string out;        // where results went
  std::string describe() const;
};

/// Runs the whole pipeline; results, JSON lines and renderings are written atomically at the end. Throws
/// std::runtime_error (files, data) or std::invalid_argument (options) with a message naming the cause.
TrackSummary run_tracking(const TrackOptions& o);

}  // namespace depthmot::pipeline
