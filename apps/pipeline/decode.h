#pragma once
// Decoding of the FairMOT / DepthMOT heads of one image (batch 1) into boxes, the way back to image
// coordinates, and DepthMOT's per-box "depth" (mean disparity of the box's bottom row).
//
// Official chain (FairMOT `mot_decode` + CenterNet `ctdet_post_process`, DepthMOT `Tracker_d.update_depth`):
//   sigmoid(hm) -> 3x3 max-pool NMS -> top-K per class -> top-K overall -> centre = grid + reg, box from
//   ltrb (or wh / 2) in output-grid units -> ctdet_post_process (one uniform scale) -> grouped class by
//   class -> high = score > conf_thres, second = 0.1 < score <= conf_thres -> _get_depth on the disparity
//   map upsampled (nearest) to the image size.
// Here: mot_decode returns boxes in network-INPUT pixels (grid x down_ratio), map_to_image takes them to
// the image (the official affine, or the exact inverse of the preprocessing), group_by_class /
// split_by_score give the official order and split, upsample_nearest + box_depth give `_get_depth`.
// Classes are 0-based (the official dets carry class + 1). Nothing here clips boxes to the image: the
// official code does not either, and boxes partly outside the image are normal.

#include <vector>

#include "core/tensor.h"

namespace depthmot::pipeline {

/// One decoded box: corners x1, y1, x2, y2 (pixels, continuous coordinates with pixel i covering
/// [i, i + 1)), score in [0, 1], 0-based class. After mot_decode the box is in network-input pixels; after
/// map_to_image in image pixels.
struct RawDetection {
  double x1 = 0, y1 = 0, x2 = 0, y2 = 0, score = 0;
  int cls = 0;
};

/// FairMOT's mot_decode on raw head outputs of one image, float32 like the official (any floating dtype
/// is converted to float32 first):
///   hm_logits [1, C, H, W] heatmap logits (C >= 1 classes), wh [1, 4, H, W] (ltrb: distances from the
///   centre to the left, top, right and bottom edges) or [1, 2, H, W] (box width and height), reg
///   [1, 2, H, W] sub-pixel centre offsets (x, y) or an undefined tensor (then the centre is grid + 0.5),
///   all in output-grid units.
/// Steps: sigmoid; 3x3 max-pool NMS (stride 1, padding 1; a pixel survives when it equals its window's
/// max, so every pixel of a plateau survives; suppressed pixels get score 0 and stay candidates); top-K
/// per class, then top-K over the C x K candidates; centre = (x + reg_x, y + reg_y); box = (cx - l,
/// cy - t, cx + r, cy + b) or (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), computed in float32 as
/// torch does, then multiplied by down_ratio (exact) into network-input pixels. The official decode
/// stops at grid units and its post-process divides by the grid size instead (see map_to_image).
/// Returns exactly min(K, H W) detections (zero-score ones included, as the official), in descending
/// score order. Equal scores come in the order of CPU torch.topk (ATen 1.13 topk_impl_loop: with
/// k * 64 <= n std::partial_sort, else std::nth_element then std::sort of the first k - 1 elements, over
/// (value, index) pairs compared by value only, NaN first), which this code reproduces with the same
/// libstdc++ algorithms (Debian's torch is built with GCC 12 too): ties are not ordered by index but by
/// what those algorithms leave. The official code raises for K > H W; here K is clamped to H W. Scores
/// are float32 values; the sigmoid uses expf and may differ from torch's vectorised (Sleef) sigmoid by one
/// float32 ulp, which can reorder near-equal scores; mot_decode_heat on torch's own sigmoid output
/// reproduces the order exactly.
/// Throws std::invalid_argument ("[mot_decode] expected ..., got ...", naming the shapes) for wrong
/// shapes, K < 1 or down_ratio < 1.
std::vector<RawDetection> mot_decode(const core::Tensor& hm_logits, const core::Tensor& wh,
                                     const core::Tensor& reg, int K = 500, int down_ratio = 4);

/// mot_decode on an already-sigmoided heatmap `heat` [1, C, H, W] (what the official decode receives:
/// DepthMOT applies sigmoid_ before calling it).
std::vector<RawDetection> mot_decode_heat(const core::Tensor& heat, const core::Tensor& wh,
                                          const core::Tensor& reg, int K = 500, int down_ratio = 4);

/// How the network input was made from the image, for map_to_image.
struct InputMapping {
  enum Kind {
    /// Exact inverse of FairMOT's letterbox (pipeline::load_image with letterbox): r = min(input_h / image_h,
    /// input_w / image_w), new size nw = round(image_w r), nh = round(image_h r), left = round(dw - 0.1),
    /// top = round(dh - 0.1) with dw = (input_w - nw) / 2, dh = (input_h - nh) / 2 (Python rounding):
    /// x = (x_in - left) image_w / nw, y = (y_in - top) image_h / nh. The resized content spans exactly
    /// [left, left + nw) x [top, top + nh), so this inverts the pixels the network saw. FairMOT's own
    /// inverse is kCenterNetAffine, which differs by the rounding of nw, nh and of the padding (up to about
    /// one input pixel; 1920x1080 at 1088x608: about 1 image pixel at the left edge), as does the inverse
    /// of the training labels, x = (x_in - dw) / r with the unrounded dw.
    kLetterbox,
    /// Exact inverse of a plain (anisotropic) resize to input_w x input_h (DepthMOT's preprocessing):
    /// x = x_in image_w / input_w, y = y_in image_h / input_h.
    kPlainResize,
    /// The official ctdet_post_process, what FairMOT and DepthMOT run (DepthMOT even on its plain-resized
    /// input): with out = input / down_ratio (integer division), c = image / 2 and s = max(input_w /
    /// input_h * image_h, image_w): x = (x_grid - out_w / 2) s / out_w + c_x, y = (y_grid - out_h / 2) s /
    /// out_w + c_y, one scale for both axes. Exact for an ideal letterbox; on a plain resize whose aspect
    /// ratio differs from the input's it stretches one axis (UAVDT 1024x540 at 1088x608: y by about 6%
    /// about the centre). Reproduces the official numpy float32 steps (float32 points, affine solved in
    /// double, results stored as float32), so the boxes equal the official ones to the float32 ulp.
    kCenterNetAffine,
  };
  Kind kind = kCenterNetAffine;
  int input_w = 0, input_h = 0;  // network input size (pixels)
  int image_w = 0, image_h = 0;  // original image size (pixels)
  int down_ratio = 4;            // output stride; used by kCenterNetAffine only
};

/// Maps the boxes of `dets` from network-input pixels to image pixels in place (scores and classes
/// unchanged, no clipping). Throws std::invalid_argument for non-positive sizes.
void map_to_image(std::vector<RawDetection>& dets, const InputMapping& mapping);

/// The detections with score > conf_thres (strictly, as FairMOT's remain_inds), order kept.
std::vector<RawDetection> filter_by_score(const std::vector<RawDetection>& dets, double conf_thres);

/// Stable reorder by ascending class: ctdet_post_process groups the top-K list class by class (class 0
/// first), each class keeping the descending-score order of the list. DepthMOT concatenates the groups.
void group_by_class(std::vector<RawDetection>& dets);

/// DepthMOT's ByteTrack-style split, order kept: high = score > high_thres, second = low_thres < score <=
/// high_thres (with the default low_thres 0.1 and conf_thres 0.1 the second set is empty).
struct ScoreSplit {
  std::vector<RawDetection> high, second;
};
ScoreSplit split_by_score(const std::vector<RawDetection>& dets, double high_thres, double low_thres = 0.1);

/// A row-major float32 image: pixel (x, y) at data[y * width + x].
struct FloatImage {
  int width = 0, height = 0;
  std::vector<float> data;
  /// Pixel (x, y); throws std::invalid_argument outside [0, width) x [0, height).
  float at(int x, int y) const;
};

/// F.interpolate(disp, size=(out_h, out_w), mode='nearest')[0, 0] of disp [1, 1, h, w] (any floating
/// dtype, read as float32): output (x, y) reads input (sx, sy) with PyTorch 1.13's rule per axis: src =
/// dst when out == in, dst / 2 when out == 2 in, else min(floor(float(dst) * float(in / out)), in - 1)
/// in float32 (core::kernels::nearest_source_index). Throws std::invalid_argument for other shapes or
/// non-positive sizes.
FloatImage upsample_nearest(const core::Tensor& disp, int out_w, int out_h);

/// DepthMOT's `_get_depth` before rounding: the mean of row y of `disp` over columns x0 .. x1 inclusive,
/// where x0 = max(trunc(x1_box), 0), x1 = trunc(x2_box), y = min(trunc(y2_box), height - 1) (truncation
/// toward zero, as torch .long()), with torch / Python indexing: a negative y counts from the bottom
/// (y + height), the column slice [x0 : x1 + 1] is clamped at the right edge and a negative stop counts
/// from the right (x1 + 1 + width, then clamped at 0), so a box left of the image can still read columns.
/// Returned as the float32 value the official stores (the sum runs in double, so it can differ from
/// torch's float32 sum by an ulp). NaN when the slice is empty (the official later crashes in round), when
/// y < -height (the official raises IndexError) or for a NaN coordinate.
double box_mean_disparity(const FloatImage& disp, double x1, double y1, double x2, double y2);

/// The value DepthMOT stores per detection: round(1000 * box_mean_disparity) with Python's round (half to
/// even: 62.5 -> 62); NaN where box_mean_disparity is NaN. Larger means closer.
double box_depth(const FloatImage& disp, double x1, double y1, double x2, double y2);

/// monodepth2's disp_to_depth as DepthMOT's pose compensation uses it (`map_coord`, 0.1 / 500): depth =
/// 1 / (1 / max_depth + (1 / min_depth - 1 / max_depth) disp), evaluated in float32 as torch does (the two
/// constants rounded to float32, multiply, add, reciprocal). Throws std::invalid_argument unless
/// 0 < min_depth < max_depth.
FloatImage disparity_to_depth(const FloatImage& disp, double min_depth = 0.1, double max_depth = 500);

}  // namespace depthmot::pipeline
