#pragma once
// The depthmot-track pipeline as a library call (the binary is option parsing around run_tracking), so
// that tests drive it end to end.
#include <string>
#include <vector>

namespace depthmot::pipeline {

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

  std::string tracker = "bytetrack";
  // Thresholds: NaN / -1 = the tracker's default.
  double track_thresh = -1, match_thresh = -1, second_thresh = -1, unconfirmed_thresh = -1;
  double new_track_thresh = -1;
  int track_buffer = 30;
  double frame_rate = 0;
  bool mot20 = false, kf_quirk = true;
  int depth_levels = 1, depth_levels_low = 1;
  std::string depth_source = "network", depth_value = "disparity";
  int sort_max_age = 1, sort_min_hits = 3;
  double sort_iou = 0.3;
  bool per_class = false;
  std::vector<int> classes;  // per_class: classes kept (empty = all)

  std::string cmc = "none", cmc_file;
  int gmc_downscale = 2;
  bool pose_keep_height = false;

  int seq_length = 0;
  bool skip_empty_frames = false;
  int max_frames = 0;

  std::string out, format = "mot", json_lines, render;
  int precision = 2;
  double min_box_area = -1, max_aspect_ratio = -1;
  int threads = 0;
  bool quiet = false;
};

/// Parses argv into `o`. Returns 1 for --help, 0 otherwise; throws std::invalid_argument naming the bad
/// option (unknown option, missing or malformed value, inconsistent combination).
int parse_track_options(int argc, char** argv, TrackOptions& o);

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
