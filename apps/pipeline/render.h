#pragma once
// Visualisation of tracking results for depthmot-track: boxes, ids, trails and an optional depth inset,
// written to a video file or a folder of numbered JPEGs.
//
// Coordinates are tlwh pixels of the frame being drawn (tracker::TrackOutput boxes); images are 8-bit BGR.
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/io/atomic_file.h"
#include "tracker/byte_tracker.h"

namespace cv {
class VideoWriter;
}

namespace depthmot::pipeline {

/// Draws tracks onto frames and writes the frames out.
///
/// Output kind by out_path's extension (case-insensitive):
/// - .mp4 (fourcc mp4v), .avi (MJPG), .mkv (mp4v): a video through OpenCV's FFmpeg backend (Debian 12's
///   OpenCV 4.6 writes all three; checked when this was written). The video is written to a temporary file
///   in the same folder (".<stem>.tmp.<pid>.<ext>", the extension kept because FFmpeg picks the container
///   from it) and renamed to out_path by close(); a missing parent folder is created. The writer is opened at
///   the first write(), when the frame size is known; if OpenCV cannot open it, write() throws
///   std::runtime_error naming out_path and the fourcc and suggesting an image folder instead.
/// - anything else: a folder (created if missing) of JPEGs 000001.jpg, 000002.jpg, ... numbered by write()
///   call (1-based), each written atomically (encode in memory, temp file, rename). Files already in the
///   folder are overwritten by name, never deleted.
///
/// Usage per frame: draw(frame_bgr, frame_no, tracks[, &depth_colour]); write(frame_bgr); at the end close().
/// The destructor of a renderer that was not closed removes the temporary video (no half-written output).
/// Move-constructible only.
/// True for the video extensions Renderer writes (.mp4, .avi, .mkv, any case); other paths are folders.
bool is_video_path(const std::string& path);

class Renderer {
 public:
  /// fps: frame rate stored in the video (must be finite and > 0 for video outputs; ignored for folders).
  /// trail: number of bottom-centre points kept per id (0 disables trails).
  /// Throws std::invalid_argument for a bad fps / trail, std::runtime_error when the output folder cannot
  /// be created.
  Renderer(const std::string& out_path, double fps, int trail = 30);
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) = delete;  // would have to finalise or discard the target's video
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;
  ~Renderer();

  /// Draws onto `bgr` (CV_8UC3, modified in place) for frame number `frame`:
  /// - per track a 2-px rectangle in id_color(track_id) (box rounded to whole pixels), a filled label
  ///   "<id> <score>" (score with 2 decimals) above the box (inside it when the box touches the top edge),
  ///   followed by " d=<depth>" when the depth is finite;
  /// - the trail: a polyline through the last `trail` bottom-centre points (x1 + w / 2, y1 + h) of each id
  ///   present in this frame (points are recorded by every draw() call);
  /// - a header "frame N  tracks M" at the top left;
  /// - when depth_vis is given (CV_8UC3 or CV_8UC1, e.g. colorize_depth()), an inset resized to a quarter
  ///   of the frame width (aspect kept) at the top right, with a 1-px white border.
  /// Throws std::invalid_argument for an empty or non-CV_8UC3 frame or a depth_vis of another type.
  void draw(cv::Mat& bgr, int frame, const std::vector<tracker::TrackOutput>& tracks,
            const cv::Mat* depth_vis = nullptr);

  /// Appends one frame (CV_8UC3). All frames of a video must have the size of the first one
  /// (std::invalid_argument otherwise). Throws std::runtime_error on write failures, std::logic_error
  /// after close().
  void write(const cv::Mat& bgr);

  /// Finalises the output: releases the video writer and renames the temporary video to out_path. A
  /// video renderer that never received a frame writes nothing. Idempotent.
  void close();

  /// Stable colour of an id (BGR, bright and saturated): hue from a hash of the id.
  static cv::Scalar id_color(int track_id);

  /// False-colour image of a disparity / depth map (CV_32FC1 or CV_64FC1, any size): values are normalised
  /// to [min, 95th percentile] of the finite values (the Monodepth2 visualisation), clipped, and mapped
  /// with cv::COLORMAP_MAGMA (large disparity = near = bright). Non-finite pixels are black. Returns
  /// CV_8UC3 of the input size. Throws std::invalid_argument for an empty or non-float single-channel input.
  static cv::Mat colorize_depth(const cv::Mat& disp_float);

  bool is_video() const { return is_video_; }
  const std::string& out_path() const { return out_path_; }
  int frames_written() const { return frames_written_; }

 private:
  void discard_video();

  std::string out_path_;
  std::optional<core::io::AtomicFile> video_file_;  // video only: written under a temporary name
  bool is_video_ = false;
  int fourcc_ = 0;
  std::string fourcc_name_;
  double fps_ = 0;
  int trail_ = 30;
  int frames_written_ = 0;
  bool closed_ = false;
  cv::Size size_;
  std::unique_ptr<cv::VideoWriter> writer_;
  struct Trail {
    std::deque<cv::Point> points;
    int last_frame = 0;
  };
  std::map<int, Trail> trails_;
};

/// Images side by side (left to right), each with its label in a black band above it; images of other
/// heights are scaled to the first one's height. Throws std::invalid_argument for no image, an empty image
/// or a label count that is neither 0 nor the image count.
cv::Mat side_by_side(const std::vector<cv::Mat>& images, const std::vector<std::string>& labels);

}  // namespace depthmot::pipeline
