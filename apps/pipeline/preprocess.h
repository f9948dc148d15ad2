#pragma once
// Network input from an image file: OpenCV reads BGR; the networks take RGB in [0, 1], NCHW.

#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "core/tensor.h"

namespace depthmot::pipeline {

/// The image at `path` as a [1, 3, height, width] float32 tensor, RGB / 255. Plain resize with bilinear
/// interpolation (cv::INTER_LINEAR), or with letterbox FairMOT's letterbox: resize by
/// r = min(height / h, width / w) to (round(w r), round(h r)) with cv::INTER_AREA, then pad with 127.5 to
/// width x height, top / bottom = round(dh - 0.1) / round(dh + 0.1) (dh = half the vertical padding), left /
/// right likewise (round = Python's, half to even). Throws std::runtime_error naming the file when it cannot
/// be read as an image.
core::Tensor load_image(const std::string& path, int64_t width, int64_t height, bool letterbox = false);
/// The same preprocessing on a BGR 8-bit image already in memory.
core::Tensor image_to_tensor(const cv::Mat& bgr, int64_t width, int64_t height, bool letterbox = false);

}  // namespace depthmot::pipeline
