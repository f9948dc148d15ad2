#pragma once
// Frames of videos training reads (MOTChallenge sequences shipped as a video, FrameRecord::video_frame),
// decoded once and kept in memory: compressed video has no exact random access (PETS09-S2L1.avi is DivX 3
// with key frames far apart), and a training run visits every frame in random order many times. Frames are
// kept as decoded, 8-bit BGR, w * h * 3 bytes each; only the frames asked for are kept.
#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace depthmot::train {

/// The most bytes the cache holds in all (8 GiB: 1080p video is 6 MB a frame, so about 1,400 frames); a
/// longer video is refused with a message saying to extract its frames (ffmpeg -i V img1/%06d.jpg).
inline constexpr size_t kMaxVideoCacheBytes = size_t(8) << 30;

/// Process-wide and thread-safe (the loader's workers read it concurrently).
class VideoFrameCache {
 public:
  static VideoFrameCache& instance();

  /// Decodes `path` from its first frame up to the largest of `frames` (1-based) and keeps those frames
  /// (frames already kept are not decoded again). Throws std::runtime_error naming the file when it cannot
  /// be opened, ends before a wanted frame ("path: the video ends at frame N, frame M is needed"), a frame's
  /// size changes, or the cache would pass kMaxVideoCacheBytes (checked from the first frame's size before
  /// the rest is decoded).
  void load(const std::string& path, std::vector<int> frames);
  /// The kept frame (shared pixels: do not write to it). Throws std::runtime_error when it was not loaded.
  cv::Mat get(const std::string& path, int frame) const;
  /// Bytes of pixels held.
  size_t bytes() const;
  /// Drops every frame (tests).
  void clear();

 private:
  mutable std::mutex mutex_;
  std::map<std::string, std::map<int, cv::Mat>> videos_;
  size_t bytes_ = 0;
};

}  // namespace depthmot::train
