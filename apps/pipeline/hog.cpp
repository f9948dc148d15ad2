#include "apps/pipeline/hog.h"

#include <opencv2/objdetect.hpp>

#include "apps/pipeline/track_io.h"
#include "core/frame_range.h"
#include "core/progress.h"

namespace depthmot::pipeline {

std::vector<HogBox> tighten_hog_boxes(const std::vector<HogBox>& boxes) {
  std::vector<HogBox> out;
  for (size_t i = 0; i < boxes.size(); ++i) {
    bool inside = false;
    for (size_t j = 0; j < boxes.size() && !inside; ++j)
      inside = j != i && (boxes[i].box & boxes[j].box) == boxes[i].box;
    if (inside) continue;
    HogBox b = boxes[i];
    cv::Rect& r = b.box;
    r.x += cvRound(r.width * 0.1);
    r.width = cvRound(r.width * 0.8);
    r.y += cvRound(r.height * 0.07);
    r.height = cvRound(r.height * 0.8);
    out.push_back(b);
  }
  return out;
}

std::vector<HogBox> detect_people(const cv::Mat& bgr, bool tighten) {
  static const std::vector<float> svm = cv::HOGDescriptor::getDefaultPeopleDetector();
  cv::HOGDescriptor hog;
  hog.setSVMDetector(svm);
  std::vector<cv::Rect> found;
  std::vector<double> weights;
  hog.detectMultiScale(bgr, found, weights);
  std::vector<HogBox> boxes;
  for (size_t i = 0; i < found.size(); ++i)
    boxes.push_back({found[i], i < weights.size() ? weights[i] : 0.0});
  return tighten ? tighten_hog_boxes(boxes) : boxes;
}

long long run_hog(const HogOptions& o) {
  const core::FrameRange range = o.frames.empty() ? core::FrameRange{} : core::parse_frame_range(o.frames);
  FrameSource source = FrameSource::open(o.input);
  const int frames = range.last_in(source.frame_count(), "hog");
  DetectionWriter writer(o.out);
  core::ProgressBar progress("HOG", frames > 0 ? frames - range.first + 1 : 0);
  long long count = 0;
  cv::Mat bgr;
  for (int f = 1; frames == 0 || f <= frames; ++f) {
    if (!source.next(bgr)) {
      if (frames == 0) break;
      throw std::runtime_error(source.describe() + " ends at frame " + std::to_string(f - 1) + " of " +
                               std::to_string(frames));
    }
    if (f < range.first) continue;
    std::vector<tracker::Detection> dets;
    for (const HogBox& b : detect_people(bgr, o.tighten)) {
      tracker::Detection d;
      d.box = tracker::Box::from_tlwh(Eigen::Vector4d(b.box.x, b.box.y, b.box.width, b.box.height));
      d.score = b.score;
      dets.push_back(d);
    }
    count += (long long)dets.size();
    writer.add(f, dets);
    if (!o.quiet) progress.update(f - range.first + 1, std::to_string(count) + " people");
  }
  if (!o.quiet) progress.finish(std::to_string(count) + " people");
  writer.commit();
  return count;
}

}  // namespace depthmot::pipeline
