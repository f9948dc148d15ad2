#pragma once
// Training samples: a triplet of frames (t - gap, t, t + gap) of one sequence, preprocessed for the network,
// with the detection targets of frame t (FairMOT's JointDataset / DepthMOT's UAVDataset_Depth).
//
// Pipeline per sample (the same geometry and colour factors for the three frames):
//   1. decode (cv::imread, BGR uint8);
//   2. HSV jitter (FairMOT, `hsv`): S *= a_s and V *= a_v with a = 1 + u * fraction, u uniform in [-1, 1),
//      clipped to 255, truncated to uint8 (done in OpenCV's 8-bit HSV, before the resize as FairMOT does);
//   3. resize to width x height: `Plain` (cv::resize, INTER_AREA, anisotropic as DepthMOT, which resizes with
//      PIL's Lanczos: a deliberate difference) or `Letterbox`
//      (FairMOT: ratio = min(H / h, W / w), size round(w ratio) x round(h ratio) with INTER_AREA, grey
//      127.5 border, top = round(dh - 0.1), left = round(dw - 0.1) with dh, dw half the padding);
//   4. random affine (FairMOT's random_affine, `affine`, detection-only training): rotation +-degrees about
//      the image centre with scale in [scale_min, scale_max], translation up to translate x (input HEIGHT
//      for x, WIDTH for y, as FairMOT), shear +-shear degrees; warpPerspective INTER_LINEAR, grey border;
//      boxes = the axis-aligned hull of the warped corners shrunk by sqrt(max(|sin a|, |cos a|)), kept when
//      w > 4, h > 4, area ratio > 0.1 and aspect < 10. Refused with `for_depth` (it breaks the pinhole
//      model);
//   5. horizontal flip (`flip`, probability flip_prob) of the three frames and the boxes (x -> W - x);
//   (between 2 and 3) a random zoom (`zoom_max` > 1, with probability zoom_prob): the same crop of
//      1 / z of the frame's width and height from the three frames, z log-uniform in [zoom_min, zoom_max],
//      its top-left corner uniform over the frame, then resized as the whole frame would be. Boxes and K
//      follow the crop exactly (a crop and a scale are a change of intrinsics), so it is allowed with
//      for_depth; it shows a detector trained on small people what near ones look like (PETS09 ->
//      TUD-Campus);
//   (between 3 and 4) appearance (`appearance_prob` > 0, on the resized input, a letterbox border included),
//      each part with that probability, the same for the three frames, geometry untouched: contrast about
//      the frame's mean grey, x' = m + c (x - m), c uniform in [0.5, 1.5], saturated to uint8; grayscale
//      (BGR -> grey -> BGR); Gaussian blur, sigma log-uniform in [0.5, 2] input pixels (cv::GaussianBlur,
//      reflected border). It keeps sharpness and colour from being cues of one scene: zoomed-in crops are
//      upsampled and soft, near people elsewhere are sharp;
//   6. BGR -> RGB, / 255 (no mean / std).
// Boxes follow the image geometry exactly: letterboxed boxes scale by new_w / w, new_h / h and shift by the
// integer border of the image (FairMOT uses ratio and the fractional dw, dh: up to 0.5 px off). Boxes are not
// clipped to the image (build_targets clips the centre). Track ids are passed through as in the dataset (no
// per-dataset id offsets, which only an ID loss would need).
//
// Intrinsics: `intrinsics` holds (fx, fy, cx, cy) normalised by the ORIGINAL frame size (default monodepth2's
// KITTI average 0.58, 1.92, 0.5, 0.5 as DepthMOT, datasets.md section 5); K is mapped through the same resize
// / flip as the boxes (continuous pixel coordinates, a pixel i spanning [i, i + 1)). With Plain resize K is
// exactly DepthMOT's K scaled by the input size; a flip maps cx to W - cx (unchanged for cx = W / 2). The
// random affine is not applied to K (affine samples are detection-only).
//
// Randomness: a std::mt19937_64 seeded from (seed, epoch, sample index) via splitmix64, drawn in a fixed
// order (HSV a_s, a_v; affine angle, scale, tx, ty, shear x, shear y; flip coin, as FairMOT; then zoom coin,
// zoom factor, crop x, crop y; contrast coin, factor; grayscale coin; blur coin, sigma), each draw made
// whether or not its switch is on (samples without appearance are those of earlier versions); never from
// time or threads.
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "train/dataset.h"
#include "train/targets.h"

namespace depthmot::train {

enum class ResizeMode { Plain, Letterbox };
/// What a triplet does when t - gap or t + gap is not in the sequence: Clamp uses the nearest existing frame
/// between t and t +- gap (t itself at the sequence ends); Skip drops frame t (DepthMOT drops the first and
/// last frame of every sequence).
enum class NeighbourPolicy { Clamp, Skip };

struct SampleOptions {
  int width = 1088, height = 608;  // network input, pixels
  ResizeMode resize = ResizeMode::Plain;
  NeighbourPolicy ends = NeighbourPolicy::Skip;
  int frame_gap = 1;  // in frame numbers
  // Augmentation.
  bool hsv = false;
  double hsv_fraction = 0.5;
  bool flip = false;
  double flip_prob = 0.5;
  double zoom_min = 1, zoom_max = 1, zoom_prob = 0.5;  // zoom_max 1: no zoom
  double appearance_prob = 0;  // contrast, grayscale, blur: each with this probability (0: off)
  bool affine = false;
  double affine_degrees = 5, affine_translate = 0.1, affine_scale_min = 0.5, affine_scale_max = 1.2,
         affine_shear = 2;
  bool for_depth = true;  // a sample for the photometric depth loss: affine must be off
  // Targets.
  /// Dataset class -> training class; boxes whose class is absent are dropped. Empty: identity. E.g.
  /// DepthMOT VisDrone {1:0, 4:1, 5:1, 6:1, 9:1}, FairMOT single-class {c:0 for every c}.
  std::map<int, int> class_map;
  int num_classes = 1;
  int max_objs = 500;  // K
  int down_ratio = 4;
  bool ltrb = true;
  /// fx/w, fy/h, cx/w, cy/h of the original frame, used for sequences without a calibration
  /// (SequenceRecord::has_calib, e.g. depthmot-synth's calib/<seq>.txt, takes precedence).
  std::array<double, 4> intrinsics = {0.58, 1.92, 0.5, 0.5};
  uint64_t seed = 0;
};

/// DepthMOT's VisDrone mapping {1:0, 4:1, 5:1, 6:1, 9:1} (pedestrian / vehicle).
std::map<int, int> depthmot_visdrone_class_map();
/// Every class in `classes` -> 0 (FairMOT single-class training).
std::map<int, int> single_class_map(const std::vector<int>& classes);

/// Throws std::invalid_argument ("[check_sample_options] expected ..., got ...") for non-positive sizes,
/// sizes not divisible by down_ratio, frame_gap < 1, num_classes < 1, max_objs < 1, probabilities outside
/// [0, 1] (appearance_prob too), a mapped class outside [0, num_classes), and affine together with for_depth.
void check_sample_options(const SampleOptions& options);

/// A triplet by position in the DatasetIndex: frames[k] indexes sequences[seq].frames (prev, cur, next).
struct SampleRef {
  int seq = 0;
  std::array<int, 3> frames = {0, 0, 0};
};

/// Every frame of every sequence as the centre of a triplet, in index order, under options.ends / frame_gap
/// (frames with no neighbour within the sequence's frame numbers are dropped with Skip).
std::vector<SampleRef> make_sample_refs(const DatasetIndex& index, const SampleOptions& options);

/// A box after the transform: tlwh in input pixels, class after class_map, id as in the dataset.
struct InputBox {
  float x = 0, y = 0, w = 0, h = 0;
  int cls = 0;
  int64_t id = -1;
};

/// The 2-D map from original pixels to input pixels of the resize (x' = sx x + tx, y' = sy y + ty).
struct ResizeMap {
  double sx = 1, sy = 1, tx = 0, ty = 0;
  int new_w = 0, new_h = 0;  // size of the resized content (the input size for Plain)
  int left = 0, top = 0;     // letterbox border, pixels
};
/// The resize of an orig_w x orig_h frame into options.width x options.height.
ResizeMap resize_map(int orig_w, int orig_h, ResizeMode mode, int width, int height);

struct TrainingSample {
  /// prev, cur, next: contiguous Float32 [3, H, W], channels R, G, B in [0, 1], row-major pixels.
  std::array<core::Tensor, 3> images;
  core::Tensor K;                // Float32 [3, 3] intrinsics of the input image (pixels)
  std::vector<InputBox> boxes;   // frame t, kept and mapped boxes (dropped-class boxes removed)
  std::vector<InputBox> ignore;  // frame t ignore regions (resize / flip only; cls as in the dataset)
  DetTargets targets;            // build_targets on boxes / down_ratio, grid (H / down, W / down)
  std::string sequence;
  std::array<int, 3> frame_numbers = {0, 0, 0};
  int orig_w = 0, orig_h = 0;  // size of frame t on disk
  bool flipped = false;
};

/// Builds sample `ref` (options checked first). `epoch` and `sample_index` (the position of ref in the full
/// sample list) seed the randomness. Throws std::runtime_error naming the file when an image cannot be read.
TrainingSample load_sample(const DatasetIndex& index, const SampleRef& ref, const SampleOptions& options,
                           int64_t epoch, int64_t sample_index);

/// splitmix64-mixed seed of (seed, epoch, index), the seed of a sample's generator.
uint64_t sample_seed(uint64_t seed, int64_t epoch, int64_t index);

}  // namespace depthmot::train
