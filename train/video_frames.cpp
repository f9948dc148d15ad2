#include "train/video_frames.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>
#ifndef DEPTHMOT_NO_VIDEO
#include <opencv2/videoio.hpp>
#endif
#include <stdexcept>

namespace depthmot::train {

VideoFrameCache& VideoFrameCache::instance() {
  static VideoFrameCache cache;
  return cache;
}

void VideoFrameCache::load(const std::string& path, std::vector<int> frames) {
  std::sort(frames.begin(), frames.end());
  frames.erase(std::unique(frames.begin(), frames.end()), frames.end());
  if (frames.empty()) return;
  if (frames.front() < 1)
    throw std::invalid_argument("[VideoFrameCache] expected frames >= 1, got " +
                                std::to_string(frames.front()));
  std::unique_lock lock(mutex_);
  const std::map<int, cv::Mat>& have = videos_[path];
  std::vector<int> wanted;
  for (int f : frames)
    if (!have.count(f)) wanted.push_back(f);
  if (wanted.empty()) return;
  // Decoding runs unlocked: the frames asked for are only published at the end.
  lock.unlock();
  std::map<int, cv::Mat> decoded;
#ifdef DEPTHMOT_NO_VIDEO
  throw std::runtime_error(path + ": this build decodes no video (CMake option DEPTHMOT_VIDEO=OFF)");
#else
  cv::VideoCapture video;
  if (!video.open(path, cv::CAP_FFMPEG) && !video.open(path, cv::CAP_ANY))
    throw std::runtime_error(path + ": cannot open video");
  size_t frame_bytes = 0;
  cv::Mat img;
  size_t next = 0;
  for (int f = 1; next < wanted.size(); ++f) {
    if (!video.read(img) || img.empty())
      throw std::runtime_error(path + ": the video ends at frame " + std::to_string(f - 1) + ", frame " +
                               std::to_string(wanted[next]) + " is needed");
    if (f != wanted[next]) continue;
    if (img.depth() != CV_8U) img.convertTo(img, CV_8U);
    if (img.channels() == 1) cv::cvtColor(img, img, cv::COLOR_GRAY2BGR);
    if (img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2BGR);
    const size_t b = img.total() * img.elemSize();
    if (frame_bytes == 0) {
      frame_bytes = b;
      const size_t need = frame_bytes * wanted.size();
      std::lock_guard guard(mutex_);
      if (bytes_ + need > kMaxVideoCacheBytes)
        throw std::runtime_error(path + ": " + std::to_string(wanted.size()) + " frames of " +
                                 std::to_string(img.cols) + "x" + std::to_string(img.rows) + " need " +
                                 std::to_string(need >> 20) + " MiB in memory, more than the " +
                                 std::to_string(kMaxVideoCacheBytes >> 30) +
                                 " GiB the loader keeps of videos; extract the frames to an image folder "
                                 "(e.g. ffmpeg -i VIDEO img1/%06d.jpg) and train on that");
    } else if (b != frame_bytes) {
      throw std::runtime_error(path + ": frame " + std::to_string(f) + " changes the video's frame size");
    }
    decoded.emplace(f, img.clone());
    ++next;
  }
#endif
  lock.lock();
  std::map<int, cv::Mat>& dst = videos_[path];
  for (auto& [f, m] : decoded)
    if (dst.emplace(f, m).second) bytes_ += m.total() * m.elemSize();
}

cv::Mat VideoFrameCache::get(const std::string& path, int frame) const {
  std::lock_guard guard(mutex_);
  const auto v = videos_.find(path);
  if (v != videos_.end())
    if (const auto it = v->second.find(frame); it != v->second.end()) return it->second;
  throw std::runtime_error(path + ": frame " + std::to_string(frame) +
                           " was not decoded (train::verify_images loads a dataset's video frames)");
}

size_t VideoFrameCache::bytes() const {
  std::lock_guard guard(mutex_);
  return bytes_;
}

void VideoFrameCache::clear() {
  std::lock_guard guard(mutex_);
  videos_.clear();
  bytes_ = 0;
}

}  // namespace depthmot::train
