#pragma once
// The classical baseline of docs/real-data.md: OpenCV's HOG people detector (Dalal & Triggs,
// cv::HOGDescriptor with getDefaultPeopleDetector(): a 64x128 window, its linear SVM) on every frame of a
// sequence, written as a detection file depthmot-track --detections reads.
//
// Detection: cv::HOGDescriptor::detectMultiScale with its default parameters (hit threshold 0, the cell
// stride 8x8, no padding, scale step 1.05, group threshold 2, no mean-shift grouping). The score of a box is
// the SVM margin OpenCV returns beside it (> 0; not a probability: about 0 to 3).
// With `tighten`, as OpenCV's people-detect sample draws its boxes: a box lying wholly inside another one
// is dropped, and each box is shrunk to x + 0.1 w, y + 0.07 h, 0.8 w, 0.8 h (cvRound of each term), since the
// window has a margin around the person.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace depthmot::pipeline {

struct HogOptions {
  std::string input;   // video / image folder / sequence folder (FrameSource)
  std::string out;     // detection file, written atomically
  std::string frames;  // "A-B" (core/frame_range.h); "" = every frame
  bool tighten = false;
  bool quiet = false;
};

/// One detection of the people detector: tlwh box (pixels) and SVM margin.
struct HogBox {
  cv::Rect box;
  double score = 0;
};

/// The sample's box post-processing (see the header comment): boxes inside another dropped, the rest shrunk.
std::vector<HogBox> tighten_hog_boxes(const std::vector<HogBox>& boxes);

/// The people detector on one BGR frame (after `tighten` when set).
std::vector<HogBox> detect_people(const cv::Mat& bgr, bool tighten);

/// Runs the detector on the frames of `o.input` and writes `frame,-1,x,y,w,h,score,0,-1,-1` rows. Returns
/// the number of detections. Throws what FrameSource and the writer throw (naming the file).
long long run_hog(const HogOptions& o);

}  // namespace depthmot::pipeline
