#include "apps/pipeline/render.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <opencv2/videoio/registry.hpp>

#include "apps/pipeline/track_io.h"
#include "core/io/atomic_file.h"

namespace depthmot::pipeline {

using core::io::write_file_atomic;

namespace fs = std::filesystem;
using tracker::TrackOutput;

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// Text with a filled background box; `org` is the top-left corner of the background.
void put_label(cv::Mat& img, const std::string& text, cv::Point org, const cv::Scalar& bg, double scale) {
  int baseline = 0;
  cv::Size ts = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
  cv::Rect r(org.x, org.y, ts.width + 4, ts.height + baseline + 4);
  cv::rectangle(img, r, bg, cv::FILLED, cv::LINE_8);
  // Black text on light colours, white on dark ones (ITU-R 601 luma).
  double luma = 0.114 * bg[0] + 0.587 * bg[1] + 0.299 * bg[2];
  cv::Scalar fg = luma > 140 ? cv::Scalar(0, 0, 0) : cv::Scalar(255, 255, 255);
  cv::putText(img, text, cv::Point(r.x + 2, r.y + 2 + ts.height), cv::FONT_HERSHEY_SIMPLEX, scale, fg, 1,
              cv::LINE_AA);
}

}  // namespace

constexpr const char* kRenderMarker = "depthmot-render.txt";

bool is_video_path(const std::string& path) {
  const std::string ext = lower(fs::path(path).extension().string());
  return ext == ".mp4" || ext == ".avi" || ext == ".mkv";
}

Renderer::Renderer(const std::string& out_path, double fps, int trail) : out_path_(out_path), trail_(trail) {
  if (out_path.empty())
    throw std::invalid_argument("[Renderer] expected an output path, got an empty string");
  if (trail < 0) throw std::invalid_argument("[Renderer] expected trail >= 0, got " + std::to_string(trail));
  const fs::path p(out_path);
  const std::string ext = lower(p.extension().string());
  if (is_video_path(out_path)) {
    if (!std::isfinite(fps) || fps <= 0)
      throw std::invalid_argument("[Renderer] expected fps > 0 for a video output, got " +
                                  std::to_string(fps));
    is_video_ = true;
    fps_ = fps;
    fourcc_name_ = ext == ".avi" ? "MJPG" : "mp4v";
    fourcc_ = cv::VideoWriter::fourcc(fourcc_name_[0], fourcc_name_[1], fourcc_name_[2], fourcc_name_[3]);
    video_file_.emplace(out_path, core::io::AtomicFileOptions{.create_parents = true, .open = false});
  } else {
    std::error_code ec;
    if (fs::exists(p, ec) && !fs::is_directory(p, ec))
      throw std::runtime_error(out_path +
                               ": exists and is not a folder (image-folder output; use .mp4, .avi or "
                               ".mkv for a video)");
    // The folder is written fresh: an earlier render (its marker file) loses its frames first; any other
    // non-empty folder is refused, so that frames are never added to, or mixed with, a user's images.
    const fs::path marker = p / kRenderMarker;
    if (fs::is_directory(p, ec) && !fs::is_empty(p, ec)) {
      if (!fs::exists(marker, ec))
        throw std::runtime_error(out_path +
                                 ": folder exists and is not empty (nor an earlier depthmot-track --render "
                                 "output); choose a new folder");
      for (const auto& e : fs::directory_iterator(p, ec))
        if (e.path().extension() == ".jpg" && e.is_regular_file(ec)) fs::remove(e.path(), ec);
    }
    fs::create_directories(p, ec);
    if (ec) throw std::runtime_error(out_path + ": cannot create output folder (" + ec.message() + ")");
    std::ofstream(marker)
        << "frames written by depthmot-track --render; the next --render here replaces them\n";
  }
}

Renderer::Renderer(Renderer&&) noexcept = default;

Renderer::~Renderer() {
  if (!closed_) discard_video();
}

void Renderer::discard_video() {
  if (!writer_) return;
  writer_->release();
  writer_.reset();
  video_file_->discard();
}

cv::Scalar Renderer::id_color(int track_id) {
  // splitmix-style mix so neighbouring ids get far-apart hues.
  uint32_t x = uint32_t(track_id) * 0x9E3779B9u;
  x ^= x >> 16;
  x *= 0x85EBCA6Bu;
  x ^= x >> 13;
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(double(x % 180), 170 + double((x >> 8) % 86), 255)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
  return cv::Scalar(c[0], c[1], c[2]);
}

void Renderer::draw(cv::Mat& bgr, int frame, const std::vector<TrackOutput>& tracks,
                    const cv::Mat* depth_vis) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw std::invalid_argument("[Renderer::draw] expected a non-empty CV_8UC3 frame, got type " +
                                std::to_string(bgr.type()) + " size " + std::to_string(bgr.cols) + "x" +
                                std::to_string(bgr.rows));
  if (depth_vis && (depth_vis->empty() || (depth_vis->type() != CV_8UC3 && depth_vis->type() != CV_8UC1)))
    throw std::invalid_argument(
        "[Renderer::draw] expected a non-empty CV_8UC3 or CV_8UC1 depth_vis, got type " +
        std::to_string(depth_vis->type()));
  const double scale = std::clamp(bgr.rows / 1200.0, 0.35, 1.0);

  // Trails first so boxes and labels stay on top.
  for (const auto& t : tracks) {
    if (!std::isfinite(t.box.x1 + t.box.y1 + t.box.w + t.box.h) || trail_ == 0) continue;
    Trail& tr = trails_[t.track_id];
    tr.points.emplace_back(int(std::lround(t.box.x1 + t.box.w / 2)), int(std::lround(t.box.y1 + t.box.h)));
    while (int(tr.points.size()) > trail_) tr.points.pop_front();
    tr.last_frame = frame;
    if (tr.points.size() >= 2) {
      std::vector<cv::Point> pts(tr.points.begin(), tr.points.end());
      cv::polylines(bgr, pts, false, id_color(t.track_id), 2, cv::LINE_AA);
    }
  }
  // Forget ids unseen for more than `trail` frames (bounded memory on long sequences).
  for (auto it = trails_.begin(); it != trails_.end();)
    it = std::abs(frame - it->second.last_frame) > std::max(trail_, 1) ? trails_.erase(it) : std::next(it);

  for (const auto& t : tracks) {
    if (!std::isfinite(t.box.x1 + t.box.y1 + t.box.w + t.box.h)) continue;
    cv::Scalar c = id_color(t.track_id);
    cv::Point tl(int(std::lround(t.box.x1)), int(std::lround(t.box.y1)));
    cv::Point br(int(std::lround(t.box.x1 + t.box.w)), int(std::lround(t.box.y1 + t.box.h)));
    cv::rectangle(bgr, tl, br, c, 2, cv::LINE_8);
    std::string label = std::to_string(t.track_id) + " " + fixed(t.score, 2);
    if (std::isfinite(t.depth)) label += " d=" + fixed(t.depth, std::abs(t.depth) >= 100 ? 0 : 2);
    int baseline = 0;
    cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
    int h = ts.height + baseline + 4;
    cv::Point org(tl.x, tl.y - h >= 0 ? tl.y - h : tl.y + 2);
    put_label(bgr, label, org, c, scale);
  }

  put_label(bgr, "frame " + std::to_string(frame) + "  tracks " + std::to_string(tracks.size()), {0, 0},
            cv::Scalar(40, 40, 40), scale);

  if (depth_vis) {
    cv::Mat vis = *depth_vis;
    if (vis.type() == CV_8UC1) cv::cvtColor(vis, vis, cv::COLOR_GRAY2BGR);
    int iw = std::max(1, std::min(bgr.cols / 4, bgr.cols - 2));
    int ih = std::max(1, int(std::lround(double(iw) * vis.rows / vis.cols)));
    ih = std::min(ih, bgr.rows - 2);
    if (iw >= 1 && ih >= 1 && bgr.cols > 2 && bgr.rows > 2) {
      cv::Mat small;
      cv::resize(vis, small, cv::Size(iw, ih), 0, 0, cv::INTER_AREA);
      cv::Rect roi(bgr.cols - iw - 1, 1, iw, ih);
      small.copyTo(bgr(roi));
      cv::rectangle(bgr, cv::Rect(roi.x - 1, roi.y - 1, iw + 2, ih + 2), cv::Scalar(255, 255, 255), 1,
                    cv::LINE_8);
    }
  }
}

void Renderer::write(const cv::Mat& bgr) {
  if (closed_) throw std::logic_error("[Renderer::write] expected an open renderer, got a closed one");
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw std::invalid_argument("[Renderer::write] expected a non-empty CV_8UC3 frame, got type " +
                                std::to_string(bgr.type()));
  if (!is_video_) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.jpg", frames_written_ + 1);
    std::vector<uchar> buf;
    if (!cv::imencode(".jpg", bgr, buf, {cv::IMWRITE_JPEG_QUALITY, 95}))
      throw std::runtime_error((fs::path(out_path_) / name).string() + ": JPEG encoding failed");
    write_file_atomic((fs::path(out_path_) / name).string(), std::string(buf.begin(), buf.end()));
    ++frames_written_;
    return;
  }
  if (!writer_) {
    size_ = bgr.size();
    writer_ = std::make_unique<cv::VideoWriter>();
    // FFmpeg when OpenCV has it (Debian does); CAP_ANY would also try GStreamer, which only adds noise here.
    const auto api = cv::videoio_registry::hasBackend(cv::CAP_FFMPEG) ? cv::CAP_FFMPEG : cv::CAP_ANY;
    bool ok = writer_->open(video_file_->temp_path(), api, fourcc_, fps_, size_, true);
    if (!ok) {
      discard_video();
      throw std::runtime_error(out_path_ + ": OpenCV cannot open a video writer (fourcc " + fourcc_name_ +
                               ", " + std::to_string(size_.width) + "x" + std::to_string(size_.height) +
                               "); try .avi (MJPG) or an image-folder output");
    }
  }
  if (bgr.size() != size_)
    throw std::invalid_argument("[Renderer::write] expected " + std::to_string(size_.width) + "x" +
                                std::to_string(size_.height) + " frames, got " + std::to_string(bgr.cols) +
                                "x" + std::to_string(bgr.rows));
  writer_->write(bgr);
  ++frames_written_;
}

void Renderer::close() {
  if (closed_) return;
  closed_ = true;
  if (!writer_) return;
  writer_->release();
  writer_.reset();
  video_file_->commit();
}

cv::Mat Renderer::colorize_depth(const cv::Mat& disp_float) {
  if (disp_float.empty() || disp_float.channels() != 1 ||
      (disp_float.depth() != CV_32F && disp_float.depth() != CV_64F))
    throw std::invalid_argument(
        "[Renderer::colorize_depth] expected a non-empty CV_32FC1 or CV_64FC1 map, got type " +
        std::to_string(disp_float.type()));
  cv::Mat d;
  disp_float.convertTo(d, CV_64F);
  std::vector<double> finite;
  finite.reserve(d.total());
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x)
      if (std::isfinite(d.at<double>(y, x))) finite.push_back(d.at<double>(y, x));
  cv::Mat u8(d.size(), CV_8UC1, cv::Scalar(0));
  cv::Mat mask(d.size(), CV_8UC1, cv::Scalar(0));
  if (!finite.empty()) {
    double vmin = *std::min_element(finite.begin(), finite.end());
    size_t k = size_t(std::floor(0.95 * double(finite.size() - 1)));
    std::nth_element(finite.begin(), finite.begin() + std::ptrdiff_t(k), finite.end());
    double vmax = finite[k];
    double range = vmax > vmin ? vmax - vmin : 1.0;
    for (int y = 0; y < d.rows; ++y)
      for (int x = 0; x < d.cols; ++x) {
        double v = d.at<double>(y, x);
        if (!std::isfinite(v)) continue;
        u8.at<uchar>(y, x) = cv::saturate_cast<uchar>(std::clamp((v - vmin) / range, 0.0, 1.0) * 255.0);
        mask.at<uchar>(y, x) = 255;
      }
  }
  cv::Mat out;
  cv::applyColorMap(u8, out, cv::COLORMAP_MAGMA);
  out.setTo(cv::Scalar(0, 0, 0), mask == 0);
  return out;
}

cv::Mat side_by_side(const std::vector<cv::Mat>& images, const std::vector<std::string>& labels) {
  if (images.empty()) throw std::invalid_argument("[side_by_side] expected at least one image, got none");
  if (!labels.empty() && labels.size() != images.size())
    throw std::invalid_argument("[side_by_side] expected " + std::to_string(images.size()) + " labels, got " +
                                std::to_string(labels.size()));
  const int h = images[0].rows, band = labels.empty() ? 0 : 36;
  std::vector<cv::Mat> columns;
  for (size_t i = 0; i < images.size(); ++i) {
    if (images[i].empty()) throw std::invalid_argument("[side_by_side] expected non-empty images");
    cv::Mat img = images[i];
    if (img.rows != h) cv::resize(img, img, cv::Size(int(std::lround(double(img.cols) * h / img.rows)), h));
    cv::Mat col(h + band, img.cols, CV_8UC3, cv::Scalar::all(0));
    img.copyTo(col(cv::Rect(0, band, img.cols, h)));
    if (band)
      cv::putText(col, labels[i], cv::Point(8, 26), cv::FONT_HERSHEY_SIMPLEX, 0.8, cv::Scalar::all(255), 2);
    columns.push_back(col);
  }
  cv::Mat out;
  cv::hconcat(columns, out);
  return out;
}

}  // namespace depthmot::pipeline
