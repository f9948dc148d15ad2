#include "apps/pipeline/preprocess.h"

#include "core/io/image_header.h"

#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace depthmot::pipeline {

core::Tensor load_image(const std::string& path, int64_t width, int64_t height, bool letterbox) {
  const cv::Mat bgr =
      core::io::decode_image(path, [](const std::string& p) { return cv::imread(p, cv::IMREAD_COLOR); });
  if (bgr.empty()) throw std::runtime_error("[load_image] cannot read '" + path + "' as an image");
  return image_to_tensor(bgr, width, height, letterbox);
}

core::Tensor image_to_tensor(const cv::Mat& bgr, int64_t width, int64_t height, bool letterbox) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw std::invalid_argument("[image_to_tensor] expected a non-empty 8-bit BGR image");
  if (width <= 0 || height <= 0)
    throw std::invalid_argument("[image_to_tensor] expected a positive input size, got " +
                                std::to_string(width) + "x" + std::to_string(height));
  cv::Mat sized;
  if (!letterbox) {
    cv::resize(bgr, sized, cv::Size(int(width), int(height)), 0, 0, cv::INTER_LINEAR);
    sized.convertTo(sized, CV_32FC3);
  } else {
    const double r = std::min(double(height) / bgr.rows, double(width) / bgr.cols);
    const int nw = int(std::nearbyint(bgr.cols * r)), nh = int(std::nearbyint(bgr.rows * r));
    cv::Mat small;
    cv::resize(bgr, small, cv::Size(nw, nh), 0, 0, cv::INTER_AREA);
    const double dw = (double(width) - nw) / 2, dh = (double(height) - nh) / 2;
    const int top = int(std::nearbyint(dh - 0.1)), bottom = int(std::nearbyint(dh + 0.1));
    const int left = int(std::nearbyint(dw - 0.1)), right = int(std::nearbyint(dw + 0.1));
    small.convertTo(small, CV_32FC3);
    cv::copyMakeBorder(small, sized, top, bottom, left, right, cv::BORDER_CONSTANT,
                       cv::Scalar(127.5, 127.5, 127.5));
  }
  core::Tensor t = core::zeros({1, 3, height, width});
  float* out = t.data<float>();
  const int64_t plane = height * width;
  for (int64_t y = 0; y < height; ++y) {
    const float* row = sized.ptr<float>(int(y));
    for (int64_t x = 0; x < width; ++x)
      for (int64_t c = 0; c < 3; ++c)
        out[c * plane + y * width + x] = row[3 * x + (2 - c)] / 255.0f;  // BGR -> RGB
  }
  return t;
}

}  // namespace depthmot::pipeline
