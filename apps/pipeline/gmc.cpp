#include "apps/pipeline/gmc.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <sstream>
#include <stdexcept>

#include "core/io/atomic_file.h"
#include "core/io/text.h"

namespace depthmot::pipeline {

using Warp = Eigen::Matrix<double, 2, 3>;

SparseFlowGmc::SparseFlowGmc(int downscale) : downscale_(downscale) {
  if (downscale < 1)
    throw std::invalid_argument("[SparseFlowGmc] expected downscale >= 1, got " + std::to_string(downscale));
}

void SparseFlowGmc::reset() {
  initialized_ = false;
  prev_gray_.release();
  prev_corners_.clear();
}

Warp SparseFlowGmc::apply(const cv::Mat& frame_bgr) {
  if (frame_bgr.empty() || (frame_bgr.type() != CV_8UC3 && frame_bgr.type() != CV_8UC1))
    throw std::invalid_argument(
        "[SparseFlowGmc::apply] expected a non-empty CV_8UC3 (BGR) or CV_8UC1 image, got " +
        std::to_string(frame_bgr.cols) + " x " + std::to_string(frame_bgr.rows) + " of type " +
        std::to_string(frame_bgr.type()));
  cv::Mat gray;
  if (frame_bgr.channels() == 3)
    cv::cvtColor(frame_bgr, gray, cv::COLOR_BGR2GRAY);
  else
    gray = frame_bgr.clone();
  if (downscale_ > 1) {
    const cv::Size size(frame_bgr.cols / downscale_, frame_bgr.rows / downscale_);
    if (size.width < 1 || size.height < 1)
      throw std::invalid_argument(
          "[SparseFlowGmc::apply] expected an image of at least downscale pixels per side, "
          "got " +
          std::to_string(frame_bgr.cols) + " x " + std::to_string(frame_bgr.rows));
    cv::Mat small;
    cv::resize(gray, small, size);  // INTER_LINEAR, as cv2.resize's default
    gray = small;
  }

  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(gray, corners, 1000, 0.01, 1, cv::noArray(), 3, false, 0.04);
  last_corners_ = static_cast<int>(corners.size());
  last_pairs_ = 0;
  last_inliers_ = 0;

  Warp H = Warp::Identity();
  const bool have_prev = initialized_ && prev_gray_.size() == gray.size();
  if (have_prev && !prev_corners_.empty()) {
    std::vector<cv::Point2f> tracked;
    std::vector<unsigned char> status;
    std::vector<float> err;
    cv::calcOpticalFlowPyrLK(prev_gray_, gray, prev_corners_, tracked, status, err);
    std::vector<cv::Point2f> prev_pts, cur_pts;
    for (size_t i = 0; i < status.size(); ++i) {
      if (!status[i]) continue;
      prev_pts.push_back(prev_corners_[i]);
      cur_pts.push_back(tracked[i]);
    }
    last_pairs_ = static_cast<int>(prev_pts.size());
    if (prev_pts.size() > 4) {
      std::vector<unsigned char> inliers;
      const cv::Mat h = cv::estimateAffinePartial2D(prev_pts, cur_pts, inliers, cv::RANSAC);
      if (!h.empty()) {
        for (int r = 0; r < 2; ++r)
          for (int c = 0; c < 3; ++c) H(r, c) = h.at<double>(r, c);
        H(0, 2) *= downscale_;
        H(1, 2) *= downscale_;
        for (unsigned char v : inliers) last_inliers_ += v ? 1 : 0;
      }
    }
  }
  prev_gray_ = gray;
  prev_corners_ = std::move(corners);
  initialized_ = true;
  return H;
}

namespace {

[[noreturn]] void fail(const std::string& path, int line, const std::string& reason) {
  throw std::runtime_error(path + ":" + std::to_string(line) + ": " + reason);
}

}  // namespace

std::vector<Warp> read_warp_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::vector<Warp> warps;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    if (++line_no == 1) core::io::strip_utf8_bom(line);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ss(line);
    std::vector<std::string> tok;
    for (std::string t; ss >> t;) tok.push_back(t);
    if (tok.empty()) continue;
    if (tok.size() != 7)
      fail(path, line_no,
           "expected 7 fields (idx h00 h01 h02 h10 h11 h12), got " + std::to_string(tok.size()));
    errno = 0;
    char* end = nullptr;
    const long long idx = std::strtoll(tok[0].c_str(), &end, 10);
    if (*end != '\0' || errno == ERANGE)
      fail(path, line_no, "expected an integer index, got '" + tok[0] + "'");
    if (idx != static_cast<long long>(warps.size()))
      fail(path, line_no,
           "expected index " + std::to_string(warps.size()) + " (in order), got " + std::to_string(idx));
    Warp H;
    for (int k = 0; k < 6; ++k) {
      const std::string& t = tok[static_cast<size_t>(k + 1)];
      double v = 0;
      if (!core::io::parse_decimal(t, v)) fail(path, line_no, "expected a number, got '" + t + "'");
      if (!std::isfinite(v)) fail(path, line_no, "expected a finite number, got '" + t + "'");
      H(k / 3, k % 3) = v;
    }
    warps.push_back(H);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return warps;
}

void write_warp_file(const std::string& path, const std::vector<Warp>& warps) {
  std::string text;
  char buf[64];
  for (size_t i = 0; i < warps.size(); ++i) {
    if (!warps[i].allFinite())
      throw std::invalid_argument("[write_warp_file] expected finite warps, got a non-finite entry in warp " +
                                  std::to_string(i));
    text += std::to_string(i);
    for (int k = 0; k < 6; ++k) {
      std::snprintf(buf, sizeof buf, "\t%.17g", warps[i](k / 3, k % 3));
      text += buf;
    }
    text += '\n';
  }
  core::io::write_file_atomic(path, text);
}

}  // namespace depthmot::pipeline
