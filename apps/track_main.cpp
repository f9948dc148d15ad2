// depthmot-track: multi-object tracking of a video, an image folder or a MOTChallenge / VisDrone / UAVDT
// sequence, from given detections or from a FairMOT / DepthMOT network.

#include <omp.h>

#include <cstdio>
#include <exception>
#include <stdexcept>

#include "apps/pipeline/tracking.h"

namespace {

using depthmot::pipeline::TrackOptions;

void usage(FILE* out) {
  std::fprintf(
      out,
      "usage: depthmot-track [INPUT] (--detections DET.txt | --weights CKPT --arch A) [options]\n\n"
      "INPUT is a video file, a folder of images, or a MOTChallenge (seqinfo.ini + img1/), VisDrone\n"
      "(sequences/<seq>/) or UAVDT (<seq>/img000001.jpg) sequence folder. It is needed to run the network,\n"
      "for --cmc gmc and for --render; with --detections alone it is optional.\n\n"
      "detections:\n"
      "  --detections FILE     MOTChallenge rows frame,-1,x,y,w,h,score[,...] (class in column 8 with "
      "--classes)\n"
      "  --weights CKPT        run the network (safetensors or PyTorch .pth) on every frame of INPUT\n"
      "  --arch A              fairmot-dla34 | depthmot-dla34\n"
      "  --num-classes C       heatmap classes (default: the architecture's)\n"
      "  --input-size WxH      network input (default 1088x608)\n"
      "  --letterbox / --plain-resize   preprocessing (default: letterbox for FairMOT, plain for DepthMOT)\n"
      "  --map {exact,official}  boxes back to the frame: exact inverse of the preprocessing (default), or\n"
      "                        CenterNet's uniform-scale affine as the released code does\n"
      "  --K N                 top-K candidates of the decoder (500)\n"
      "  --pose-invert         pose network with invert=True (released HEAD: False)\n\n"
      "tracker:\n"
      "  --tracker {bytetrack,depthmot,sort}  (default bytetrack; depthmot = DepthMOT's update_depth)\n"
      "  --track-thresh T      high-score threshold (bytetrack 0.5; depthmot: conf_thres 0.4)\n"
      "  --match-thresh M      stage-1 limit on 1 - IoU (bytetrack 0.8, depthmot 0.75)\n"
      "  --second-thresh S     stage-2 limit (0.5 / 0.3)   --unconfirmed-thresh U (0.7 / 0.8)\n"
      "  --new-track-thresh N  births need score >= N (default track-thresh + 0.1 / track-thresh)\n"
      "  --track-buffer B      frames a lost track is kept, scaled by frame-rate / 30 (30)\n"
      "  --frame-rate F        default: seqinfo.ini, the video's, else 30\n"
      "  --mot20               no score fusion (ByteTrack's mot20 flag)\n"
      "  --no-kf-quirk         depthmot: predict with the xywh filter instead of the released xyah noise\n"
      "  --depth-levels N      depth-cascade levels of stage 1 (1 = plain IoU, as released)\n"
      "  --depth-levels-low N  levels of stage 2 (1)\n"
      "  --depth-source {network,pseudo}  per-box depth from the network's disparity, or SparseTrack's\n"
      "                        pseudo-depth (image height - box bottom)\n"
      "  --depth-value {disparity,depth}  network depth as mean disparity of the box's bottom row x 1000\n"
      "                        (DepthMOT) or as mean depth\n"
      "  --sort-max-age A --sort-min-hits H --sort-iou I   SORT parameters (1, 3, 0.3)\n"
      "  --classes all|LIST    one tracker (and id space) per class, class written in column 8; LIST is\n"
      "                        comma-separated 0-based classes to keep (default: one class-agnostic "
      "tracker)\n\n"
      "camera motion:\n"
      "  --cmc {none,pose,gmc,file,truth}  pose: DepthMOT's depth + relative-pose compensation (needs the\n"
      "                        DepthMOT network); gmc: BoT-SORT sparse optical flow + RANSAC; file:\n"
      "                        --cmc-file; truth: the pose compensation with the ground-truth depth and\n"
      "                        poses of a depthmot-synth sequence (INPUT = ROOT/sequences/<seq>)\n"
      "  --cmc-file FILE       BoT-SORT warp file, one line per tracker call\n"
      "  --gmc-downscale D     (2)\n"
      "  --pose-keep-height    pose: keep the box height (paper) instead of the top edge (released code)\n\n"
      "frames:\n"
      "  --seq-length N        track frames 1..N (default: seqinfo.ini, the video, or the last detection)\n"
      "  --skip-empty-frames   do not call the tracker on frames without detections (official evaluators)\n"
      "  --max-frames N        stop after N frames\n\n"
      "output:\n"
      "  --out FILE            results (default: stdout)\n"
      "  --format {mot,visdrone}  (mot)    --precision P decimals (2)\n"
      "  --min-box-area A      keep a box iff w*h > A (off)   --max-aspect-ratio R: keep iff w/h <= R (off)\n"
      "  --json-lines FILE     one JSON object per frame\n"
      "  --render OUT          draw boxes, ids, trails and depth: a .mp4/.avi/.mkv video or an image folder\n"
      "  --threads N           OpenMP threads (default: all cores)\n"
      "  --quiet               no progress bar or summary\n");
}

}  // namespace

int main(int argc, char** argv) {
  TrackOptions o;
  try {
    const int parsed = depthmot::pipeline::parse_track_options(argc, argv, o);
    if (parsed == 1) {
      usage(stdout);
      return 0;
    }
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "depthmot-track: %s\n\n", e.what());
    usage(stderr);
    return 2;
  }
  try {
    if (o.threads > 0) omp_set_num_threads(o.threads);
    const depthmot::pipeline::TrackSummary s = depthmot::pipeline::run_tracking(o);
    if (!o.quiet) std::fprintf(stderr, "%s\n", s.describe().c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "depthmot-track: %s\n", e.what());
    return 1;
  }
}
