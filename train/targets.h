#pragma once
// FairMOT's training targets (JointDataset.__getitem__ in src/lib/datasets/dataset/jde.py) with CenterNet's
// gaussian helpers (src/lib/utils/image.py), reproduced to the bit: float32 where FairMOT's numpy code is
// float32, double where it is float64.

#include <cstdint>
#include <vector>

#include "core/tensor.h"
#include "train/losses.h"

namespace depthmot::train {

/// CenterNet's gaussian_radius((height, width), min_overlap): the smallest of the three quadratic roots
/// r1 = (b1 + sqrt(b1^2 - 4 c1)) / 2 with b1 = h + w, c1 = w h (1 - o) / (1 + o);
/// r2 = (b2 + sqrt(b2^2 - 16 c2)) / 2 with b2 = 2 (h + w), c2 = (1 - o) w h;
/// r3 = (b3 + sqrt(b3^2 - 16 o c3)) / 2 with b3 = -2 o (h + w), c3 = (o - 1) w h (all in double).
double gaussian_radius(double height, double width, double min_overlap = 0.7);

/// CenterNet's gaussian2D((size, size), sigma): row-major [size * size] values exp(-(x^2 + y^2) / (2
/// sigma^2)) for x, y in -(size-1)/2 .. (size-1)/2, with values below DBL_EPSILON * max set to 0 (double).
std::vector<double> gaussian2d(int64_t size, double sigma);

/// CenterNet's draw_umich_gaussian(heatmap, center, radius, k=1): max-combines the gaussian of diameter
/// 2 radius + 1 and sigma diameter / 6, centred at the integer pixel center = (x, y), into heatmap, a
/// contiguous Float32 [H, W] tensor (or a contiguous [H, W] slice, e.g. hm.select(0, c)); the part outside
/// the map is cut. radius >= 0.
void draw_umich_gaussian(const core::Tensor& heatmap, int64_t center_x, int64_t center_y, int64_t radius);

/// One labelled box, as a row of FairMOT's labels after its `* output_w / * output_h` scaling: center and
/// size in output-grid units (input pixels / down_ratio). id -1 = no identity.
struct TargetBox {
  int64_t cls = 0;
  int64_t id = -1;
  float cx = 0, cy = 0, w = 0, h = 0;
};

/// The per-image targets. K = max_objs slots; slot k belongs to box k (boxes with w <= 0 or h <= 0 keep an
/// all-zero slot with reg_mask 0, as in FairMOT).
struct DetTargets {
  core::Tensor hm;        // Float32 [C, H, W]
  core::Tensor ind;       // Int64 [K], y * W + x of the integer center
  core::Tensor reg_mask;  // Float32 [K], 1 for a drawn object (FairMOT: uint8)
  core::Tensor wh;        // Float32 [K, 4] ltrb distances center - x1, center - y1, x2 - center, y2 - center
                          // (from the clipped center to the unclipped box edges), or [K, 2] (w, h)
  core::Tensor reg;       // Float32 [K, 2] center - int(center)
  core::Tensor ids;       // Int64 [K] track ids (0 in empty slots, as FairMOT)
  int64_t dropped = 0;    // boxes beyond max_objs, ignored (FairMOT silently keeps the first K)
};

/// FairMOT's target code for one image: for box k < K with w > 0 and h > 0 the center is clipped to
/// [0, W-1] x [0, H-1] (size unchanged), radius = max(0, int(gaussian_radius(ceil(h), ceil(w)))), the
/// gaussian is drawn at int(center) in hm[cls], and wh, ind, reg, reg_mask = 1, ids are filled. Boxes past K
/// are counted in `dropped` (and a warning is printed to stderr once per call when `warn`). Throws
/// std::invalid_argument ("[build_targets] expected ...") for a drawn box whose class is outside
/// [0, num_classes) and for non-positive grid sizes.
DetTargets build_targets(const std::vector<TargetBox>& boxes, int64_t num_classes, int64_t out_h,
                         int64_t out_w, int64_t max_objs, bool ltrb = true, bool warn = true);

/// Stacks per-image targets (one num_classes, grid, K and wh layout) into the DetBatch det_loss reads, as
/// PyTorch's default collate: hm [B, C, H, W], reg_mask [B, K], ind [B, K], wh [B, K, 4|2], reg [B, K, 2],
/// ids [B, K]. Throws std::invalid_argument ("[collate_targets] expected ...") for an empty list or
/// mismatched shapes.
DetBatch collate_targets(const std::vector<DetTargets>& images);

}  // namespace depthmot::train
