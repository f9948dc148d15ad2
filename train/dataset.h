#pragma once
// Datasets on disk, indexed: the common in-memory form every layout reader produces (VisDrone2019-MOT,
// UAVDT, MOTChallenge, FairMOT / JDE lists, depthmot-synth output). Readers live in train/datasets.h
// (VisDrone / UAVDT / MOTChallenge) and train/jde_dataset.h (FairMOT / JDE); samples and batches in
// train/samples.h and train/loader.h. No image is decoded here.
//
// Conventions: boxes are tlwh in original image pixels (x, y = top-left corner); frame numbers are the
// dataset's own, 1-based; ids are the dataset's own track ids (-1 = no identity).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace depthmot::train {

/// One annotated box of a frame.
struct Annotation {
  float x = 0, y = 0, w = 0, h = 0;  // tlwh, pixels
  int64_t id = -1;                   // track id as in the file (-1 none)
  int cls = 0;                       // the dataset's category (VisDrone 0-11, UAVDT 1-3, MOT class column)
  float score = 1;                   // gt flag / confidence column (VisDrone: 0 = ignored box)
  int truncation = -1, occlusion = -1, visibility_pct = -1;  // as in the file when it has them, else -1
};

/// One frame: its image file and annotations. `ignore` holds the frame's ignore regions (VisDrone
/// category 0 / 11 boxes, UAVDT _gt_ignore.txt rows); they are not in `boxes`.
struct FrameRecord {
  int frame = 0;      // 1-based frame number
  std::string image;  // path of the image file, or of the video holding the frame (video_frame > 0)
  /// > 0: `image` is a video and this frame is its video_frame-th decoded frame (1-based); the pixels come
  /// from train/video_frames.h's cache, which verify_images fills.
  int video_frame = 0;
  std::vector<Annotation> boxes;
  std::vector<Annotation> ignore;
  /// Ground truth that only depthmot-synth output has (empty / false otherwise): the depth map (16-bit
  /// PNG, camera-frame z in centimetres, 0 = none) and the camera-to-world pose (3x4, row-major; camera
  /// axes x right, y down, z forward).
  std::string depth;
  bool has_pose = false;
  std::array<double, 12> pose{};
};

/// One sequence: frames in ascending frame number (frames without an image file are absent).
struct SequenceRecord {
  std::string name;
  std::string dir;                // the sequence's image folder
  double frame_rate = 30;         // seqinfo.ini when known, else 30 (VisDrone / UAVDT ship none)
  int width = 0, height = 0;      // seqinfo.ini when known, else 0 (decoded lazily)
  bool has_calib = false;         // pinhole intrinsics known (depthmot-synth's calib/<seq>.txt)
  std::array<double, 4> calib{};  // fx, fy, cx, cy in pixels of the original frames (pixel i spans [i, i+1))
  std::vector<FrameRecord> frames;
};

/// Counted problems that `skip_bad` turned into warnings instead of errors.
struct LoadReport {
  int64_t skipped_rows = 0;           // malformed / out-of-range annotation rows
  int64_t skipped_frames = 0;         // missing or unreadable images
  int64_t skipped_sequences = 0;      // empty sequences
  std::vector<std::string> messages;  // the first few "file:line: reason" texts
};

struct DatasetIndex {
  std::string layout;  // "visdrone", "uavdt", "mot", "jde", ...
  std::vector<SequenceRecord> sequences;
  LoadReport report;
  int64_t num_frames() const {
    int64_t n = 0;
    for (const auto& s : sequences) n += static_cast<int64_t>(s.frames.size());
    return n;
  }
};

}  // namespace depthmot::train
