#include "apps/pipeline/track_options.h"

#include <string>

#include "apps/pipeline/render.h"
#include "apps/pipeline/track_io.h"
#include "core/frame_range.h"
#include "depth/models.h"

namespace depthmot::pipeline {

namespace {

std::string arch_list() {
  std::string s;
  for (const auto& n : depth::arch_names()) s += (s.empty() ? "" : ", ") + n;
  return s;
}

}  // namespace

void declare_track_options(cli::Parser& p, TrackOptions& o) {
  p.positional(
       "INPUT", o.input,
       "a video file, a folder of images, or a MOTChallenge (seqinfo.ini + img1/), VisDrone "
       "(sequences/<seq>/) or UAVDT (<seq>/img000001.jpg) sequence folder; needed to run the network, "
       "for --cmc gmc / truth and for --render")
      .must_exist();

  p.group("detections");
  p.option("--detections", o.detections, "FILE",
           "MOTChallenge rows frame,-1,x,y,w,h,score[,...] (class in column 8 with --classes)")
      .must_exist(cli::PathKind::kFile);
  p.option("--weights", o.weights, "CKPT",
           "run the network (safetensors or PyTorch .pth) on every frame of INPUT")
      .must_exist(cli::PathKind::kFile);
  p.choice("--arch", o.arch, depth::arch_names(), "the network's architecture");
  p.option("--num-classes", o.num_classes, "C", "heatmap classes")
      .range(1, 1000)
      .default_text("the checkpoint's");
  p.size("--input-size", o.input_w, o.input_h, "WxH", "network input").range(32, 8192).multiple_of(32);
  p.flag("--letterbox", o.letterbox, 1, "letterbox preprocessing (default: FairMOT)");
  p.flag("--plain-resize", o.letterbox, 0, "plain resize (default: DepthMOT)");
  p.choice("--map", o.map_official, {{"exact", false}, {"official", true}},
           "boxes back to the frame: the exact inverse of the preprocessing, or CenterNet's uniform-scale "
           "affine as the released code does");
  p.option("--K", o.top_k, "N", "top-K candidates of the decoder").range(1, 100000);
  p.flag("--pose-invert", o.pose_invert, "pose network with invert=True (released HEAD: False)");

  p.group("tracker");
  p.choice("--tracker", o.tracker,
           {{"bytetrack", TrackerKind::kByteTrack},
            {"depthmot", TrackerKind::kDepthMot},
            {"sort", TrackerKind::kSort}},
           "depthmot = DepthMOT's update_depth");
  p.option("--track-thresh", o.track_thresh, "T", "high-score threshold")
      .range(0, 1)
      .default_text("bytetrack 0.5; depthmot: conf_thres 0.4");
  p.option("--match-thresh", o.match_thresh, "M", "stage-1 limit on 1 - IoU")
      .range(0, 1)
      .default_text("bytetrack 0.8, depthmot 0.75");
  p.option("--second-thresh", o.second_thresh, "S", "stage-2 limit on 1 - IoU")
      .range(0, 1)
      .default_text("0.5 / 0.3");
  p.option("--unconfirmed-thresh", o.unconfirmed_thresh, "U", "limit for unconfirmed tracks")
      .range(0, 1)
      .default_text("0.7 / 0.8");
  p.option("--new-track-thresh", o.new_track_thresh, "N", "births need score >= N")
      .range(0, 1)
      .default_text("track-thresh + 0.1 / track-thresh");
  p.option("--track-buffer", o.track_buffer, "B", "frames a lost track is kept, scaled by frame-rate / 30")
      .range(0, 100000);
  p.option("--frame-rate", o.frame_rate, "F", "frames per second")
      .greater_than(0)
      .max(1000)
      .default_text("seqinfo.ini, the video's, else 30");
  p.flag("--mot20", o.mot20, "no score fusion (ByteTrack's mot20 flag)");
  p.flag("--no-kf-quirk", o.kf_quirk, false,
         "depthmot: predict with the xywh filter instead of the released xyah noise");
  p.option("--depth-levels", o.depth_levels, "N",
           "depth-cascade levels of stage 1 (1 = plain IoU, as released)")
      .range(1, 64);
  p.option("--depth-levels-low", o.depth_levels_low, "N", "depth-cascade levels of stage 2").range(1, 64);
  p.choice("--depth-source", o.depth_source,
           {{"network", DepthSourceKind::kNetwork}, {"pseudo", DepthSourceKind::kPseudo}},
           "per-box depth from the network's disparity, or SparseTrack's pseudo-depth (image height - box "
           "bottom)");
  p.choice("--depth-value", o.depth_value,
           {{"disparity", DepthValueKind::kDisparity}, {"depth", DepthValueKind::kDepth}},
           "network depth as the mean disparity of the box's bottom row x 1000 (DepthMOT) or as mean depth");
  p.option("--sort-max-age", o.sort_max_age, "A", "SORT: frames a track survives unmatched").range(0, 100000);
  p.option("--sort-min-hits", o.sort_min_hits, "H", "SORT: hits before a track is reported").range(0, 100000);
  p.option("--sort-iou", o.sort_iou, "I", "SORT: IoU threshold").range(0, 1);
  p.option("--classes", o.classes, "all|LIST",
           "one tracker (and id space) per class, class written in column 8; LIST is comma-separated 0-based "
           "classes to keep")
      .range(0, 1000)
      .empty_as("all")
      .default_text("one class-agnostic tracker")
      .on_set([&o] { o.per_class = true; });

  p.group("camera motion");
  p.choice(
      "--cmc", o.cmc,
      {{"none", CmcMode::kNone},
       {"pose", CmcMode::kPose},
       {"gmc", CmcMode::kGmc},
       {"file", CmcMode::kFile},
       {"truth", CmcMode::kTruth}},
      "pose: DepthMOT's depth + relative-pose compensation (needs the DepthMOT network; K of a "
      "depthmot-synth sequence's calib file, as in training, else DepthMOT's normalised K); gmc: BoT-SORT "
      "sparse optical flow + RANSAC; file: --cmc-file; truth: the pose compensation with the "
      "ground-truth depth and poses of a depthmot-synth sequence (INPUT = ROOT/sequences/<seq>)");
  p.option("--cmc-file", o.cmc_file, "FILE", "BoT-SORT warp file, one line per tracker call")
      .must_exist(cli::PathKind::kFile);
  p.option("--gmc-downscale", o.gmc_downscale, "D", "GMC works on frames downscaled by D").range(1, 64);
  p.flag("--pose-keep-height", o.pose_keep_height,
         "pose: keep the box height (paper) instead of the top edge (released code)");

  p.group("frames");
  p.option("--seq-length", o.seq_length, "N", "track frames 1..N")
      .range(1, kMaxFrames)
      .default_text("seqinfo.ini, the video, or the last detection");
  p.flag("--skip-empty-frames", o.skip_empty_frames,
         "do not call the tracker on frames without detections (official evaluators)");
  p.option("--max-frames", o.max_frames, "N", "stop after N frames").range(1, kMaxFrames).no_default();
  p.option("--frames", o.frames, "A-B",
           "track frames A..B only (A-: to the end; the trackers start at A, rows keep the frame numbers): "
           "held-out frames of a sequence trained on in part")
      .validate([](const std::string& t) { core::parse_frame_range(t); })
      .default_text("all");

  p.group("output");
  p.option("--out", o.out, "FILE", "results").writes().default_text("stdout");
  p.choice("--format", o.format, {{"mot", ResultFormat::kMot}, {"visdrone", ResultFormat::kVisDrone}},
           "result rows");
  p.option("--precision", o.precision, "P", "decimals of boxes and scores").range(0, 9);
  p.option("--min-box-area", o.min_box_area, "A", "keep a box iff w*h > A").min(0).default_text("off");
  p.option("--max-aspect-ratio", o.max_aspect_ratio, "R", "keep a box iff w/h <= R")
      .greater_than(0)
      .default_text("off");
  p.option("--json-lines", o.json_lines, "FILE", "one JSON object per frame").writes().no_default();
  p.option("--save-detections", o.save_detections, "FILE",
           "the network's detections of every frame (score > 0.1), readable by --detections --classes all")
      .no_default()
      .writes();
  p.option("--render", o.render, "OUT",
           "draw boxes, ids, trails and depth: a .mp4/.avi/.mkv video or an image folder (written fresh: an "
           "earlier render there is replaced, any other non-empty folder refused)")
      .no_default()
      .writes([](const std::string& v) {
        return is_video_path(v) ? cli::PathKind::kFile : cli::PathKind::kDirectory;
      });
  p.option("--threads", o.threads, "N", "OpenMP threads").range(1, 1024).default_text("all cores");
  p.flag("--quiet", o.quiet, "no progress bar or summary");
  p.allow_config();
}

void check_track_options(const TrackOptions& o) {
  auto bad = [](const std::string& what) { throw cli::UsageError(what); };
  const bool network = !o.weights.empty();
  if (network == !o.detections.empty()) bad("expected exactly one of --detections FILE and --weights CKPT");
  if (network && o.arch.empty()) bad("--weights needs --arch (" + arch_list() + ")");
  if (network && o.input.empty()) bad("--weights needs an INPUT video, image folder or sequence");
  if (o.cmc == CmcMode::kGmc && o.input.empty()) bad("--cmc gmc needs the INPUT frames");
  if (o.cmc == CmcMode::kFile && o.cmc_file.empty()) bad("--cmc file needs --cmc-file FILE");
  if (o.cmc == CmcMode::kTruth && o.input.empty())
    bad("--cmc truth needs the INPUT sequence folder (a depthmot-synth ROOT/sequences/<seq>)");
  if (o.cmc == CmcMode::kPose && (!network || o.arch != "depthmot-dla34"))
    bad("--cmc pose needs the DepthMOT network (--weights CKPT --arch depthmot-dla34)");
  if (o.tracker == TrackerKind::kSort && o.cmc != CmcMode::kNone)
    bad("--tracker sort has no camera-motion compensation");
  if (!o.render.empty() && o.input.empty()) bad("--render needs the INPUT frames");
  if (!o.save_detections.empty() && !network) bad("--save-detections needs the network (--weights CKPT)");
  if ((o.depth_levels > 1 || o.depth_levels_low > 1) && o.depth_source == DepthSourceKind::kNetwork &&
      o.arch != "depthmot-dla34")
    bad("--depth-levels > 1 with --depth-source network needs the DepthMOT network; use --depth-source "
        "pseudo "
        "with given detections");
}

TrackOptions parse_track_options(const std::vector<std::string>& args) {
  TrackOptions o;
  cli::Parser p("depthmot-track", "");
  declare_track_options(p, o);
  if (p.parse(args) != cli::Action::kRun) throw cli::UsageError("parse_track_options: --help / --version");
  check_track_options(o);
  return o;
}

}  // namespace depthmot::pipeline
