#include "apps/pipeline/track_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/io/image_header.h"
#include "core/io/media_files.h"
#include "core/io/text.h"
#include "tracker/eval/text.h"

namespace depthmot::pipeline {

using tracker::eval::at_line;
using tracker::eval::lower;
using tracker::eval::parse_double;
using tracker::eval::read_seqinfo;
using tracker::eval::trim;

namespace fs = std::filesystem;
using tracker::Detection;
using tracker::TrackOutput;

namespace {

// Natural order: digit runs compare by value (then by length, so "01" < "1" stays deterministic), other
// characters by byte.
bool natural_less(const std::string& a, const std::string& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    bool da = std::isdigit(static_cast<unsigned char>(a[i])),
         db = std::isdigit(static_cast<unsigned char>(b[j]));
    if (da && db) {
      size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      size_t iz = i, jz = j;  // skip leading zeros for the value comparison
      while (iz + 1 < ie && a[iz] == '0') ++iz;
      while (jz + 1 < je && b[jz] == '0') ++jz;
      if (ie - iz != je - jz) return ie - iz < je - jz;
      int c = a.compare(iz, ie - iz, b, jz, je - jz);
      if (c != 0) return c < 0;
      if (ie - i != je - j) return ie - i > je - j;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

std::vector<std::string> list_images(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_regular_file(ec) && is_image_file(it->path().string()))
      names.push_back(it->path().filename().string());
  }
  if (ec) throw std::runtime_error(dir.string() + ": cannot list folder (" + ec.message() + ")");
  std::sort(names.begin(), names.end(), natural_less);
  std::vector<std::string> paths;
  paths.reserve(names.size());
  for (const auto& n : names) paths.push_back((dir / n).string());
  return paths;
}

std::string fps_text(double fps) {
  if (fps <= 0) return "fps unknown";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g fps", fps);
  return buf;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
// FrameSource

bool is_image_file(const std::string& path) {
  std::string e = lower(fs::path(path).extension().string());
  return e == ".jpg" || e == ".jpeg" || e == ".png" || e == ".bmp";
}

FrameSource::FrameSource(FrameSource&&) noexcept = default;
FrameSource& FrameSource::operator=(FrameSource&&) noexcept = default;
FrameSource::~FrameSource() = default;

FrameSource FrameSource::open(const std::string& path) {
  std::error_code ec;
  fs::path p(path);
  if (!fs::exists(p, ec)) throw std::runtime_error(path + ": no such file or folder");

  FrameSource src;
  src.path_ = path;
  fs::path media;  // the video file or image folder actually read
  bool is_video = false;

  if (fs::is_directory(p, ec)) {
    fs::path ini = p / "seqinfo.ini";
    fs::path abs = fs::absolute(p, ec).lexically_normal();
    src.name_ = abs.has_filename() ? abs.filename().string() : abs.parent_path().filename().string();
    if (fs::is_regular_file(ini, ec)) {
      src.kind_ = Kind::kMotSequence;
      src.seqinfo_ = read_seqinfo(ini.string());
      src.has_seqinfo_ = true;
      if (!src.seqinfo_.name.empty()) src.name_ = src.seqinfo_.name;
      fs::path im_dir = p / src.seqinfo_.im_dir;
      if (fs::is_directory(im_dir, ec)) {
        media = im_dir;
      } else {
        // No image folder: MOT15 as distributed here ships the sequence as <name>.avi / .mp4 instead.
        media = core::io::find_sequence_video(p.string(), src.seqinfo_.name, src.seqinfo_.im_dir);
        is_video = true;
      }
    } else if (fs::is_directory(p / "img1", ec)) {
      src.kind_ = Kind::kMotSequence;
      media = p / "img1";
    } else {
      src.kind_ = Kind::kImageFolder;
      media = p;
    }
  } else if (is_image_file(path)) {
    src.kind_ = Kind::kImageFolder;  // a single image: a one-frame sequence
    src.name_ = p.stem().string();
    media = p;
  } else {
    src.kind_ = Kind::kVideo;
    src.name_ = p.stem().string();
    media = p;
    is_video = true;
  }
  src.media_path_ = media.string();

  if (is_video) {
    src.video_ = std::make_unique<cv::VideoCapture>();
    // CAP_FFMPEG first: CAP_ANY would try GStreamer / image-sequence backends and print noise on failure.
    if (!src.video_->open(src.media_path_, cv::CAP_FFMPEG) && !src.video_->open(src.media_path_, cv::CAP_ANY))
      throw std::runtime_error(src.media_path_ + ": cannot open video");
    double n = src.video_->get(cv::CAP_PROP_FRAME_COUNT);
    double fps = src.video_->get(cv::CAP_PROP_FPS);
    src.frame_count_ = std::isfinite(n) && n > 0 && n < 1e9 ? int(std::lround(n)) : 0;
    src.fps_ = std::isfinite(fps) && fps > 0 && fps < 1e4 ? fps : 0;
  } else if (!fs::is_directory(media, ec)) {
    src.images_ = {src.media_path_};
    src.frame_count_ = 1;
  } else {
    src.images_ = list_images(media);
    if (src.images_.empty())
      throw std::runtime_error(src.media_path_ + ": no images (.jpg .jpeg .png .bmp) in folder");
    src.frame_count_ = int(src.images_.size());
  }
  if (src.has_seqinfo_) {
    if (src.seqinfo_.frame_rate > 0) {
      src.fps_ = src.seqinfo_.frame_rate;
      src.fps_from_seqinfo_ = true;
    }
    if (src.frame_count_ == 0) src.frame_count_ = src.seqinfo_.seq_length;
  }
  return src;
}

bool FrameSource::next(cv::Mat& bgr) {
  cv::Mat img;
  if (video_) {
    if (!video_->read(img) || img.empty()) return false;
  } else {
    if (size_t(index_) >= images_.size()) return false;
    const std::string& file = images_[size_t(index_)];
    img = core::io::decode_image(file, [](const std::string& p) { return cv::imread(p, cv::IMREAD_COLOR); });
    if (img.empty()) throw std::runtime_error(file + ": cannot read image");
  }
  if (img.depth() != CV_8U) img.convertTo(img, CV_8U);
  if (img.channels() == 1) cv::cvtColor(img, img, cv::COLOR_GRAY2BGR);
  if (img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2BGR);
  bgr = img;
  ++index_;
  return true;
}

std::string FrameSource::current_path() const {
  if (video_ || index_ == 0) return "";
  return images_[size_t(index_ - 1)];
}

std::string FrameSource::describe() const {
  std::string count = frame_count_ > 0 ? std::to_string(frame_count_) : "unknown number of";
  std::string fps = fps_text(fps_) + (fps_from_seqinfo_ ? " from seqinfo.ini" : "");
  std::string what;
  if (video_) {
    what = "video " + media_path_ + " (" + count + " frames, " + fps;
  } else if (images_.size() == 1 && images_[0] == media_path_) {
    what = "image " + media_path_ + " (1 frame, " + fps;
  } else {
    what =
        "image folder " + media_path_ + " (" + count + (frame_count_ == 1 ? " image, " : " images, ") + fps;
  }
  // A seqinfo.ini that disagrees with what is on disk usually means a truncated copy of the sequence.
  if (has_seqinfo_ && seqinfo_.seq_length > 0 && frame_count_ > 0 && seqinfo_.seq_length != frame_count_)
    what += "; seqinfo.ini says " + std::to_string(seqinfo_.seq_length) + " frames";
  what += ')';
  if (kind_ == Kind::kMotSequence) return "MOT sequence " + name_ + ": " + what;
  return what;
}

// ---------------------------------------------------------------------------------------------------------
// Detection files

namespace {

// Splits a detection line: on commas when it has any (fields trimmed; one trailing comma tolerated),
// otherwise on whitespace. An empty field is reported as such rather than silently merged.
std::vector<std::string> split_fields(const std::string& line, const std::string& where) {
  std::vector<std::string> out;
  if (line.find(',') != std::string::npos) {
    std::stringstream ss(line);
    std::string f;
    while (std::getline(ss, f, ',')) out.push_back(trim(f));
    // getline drops a trailing empty field ("a,b," -> {a, b}), so one trailing comma is tolerated.
    for (size_t i = 0; i < out.size(); ++i)
      if (out[i].empty())
        throw std::runtime_error(where + "column " + std::to_string(i + 1) + ": empty field");
  } else {
    std::istringstream ss(line);
    std::string f;
    while (ss >> f) out.push_back(f);
  }
  return out;
}

}  // namespace

constexpr double kMaxBoxPixels = 1e6, kMinBoxPixels = 1e-3;

std::map<int, std::vector<Detection>> read_detections(const std::string& path, bool with_class, int max_frame,
                                                      const std::string& length_text) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open detection file");
  std::map<int, std::vector<Detection>> out;
  std::string raw;
  std::vector<double> v;
  for (int line_no = 1; std::getline(in, raw); ++line_no) {
    if (line_no == 1) core::io::strip_utf8_bom(raw);
    std::string line = trim(raw);
    if (line.empty() || line[0] == '#') continue;
    const std::string where = at_line(path, line_no);
    std::vector<std::string> fields = split_fields(line, where);
    if (fields.size() < 7)
      throw std::runtime_error(where + "expected at least 7 columns (frame,id,x,y,w,h,score), got " +
                               std::to_string(fields.size()));
    if (with_class && fields.size() < 8)
      throw std::runtime_error(where + "expected a class in column 8, got " + std::to_string(fields.size()) +
                               " columns");
    v.assign(fields.size(), 0);
    for (size_t i = 0; i < fields.size(); ++i)
      if (!parse_double(fields[i], v[i]))
        throw std::runtime_error(where + "column " + std::to_string(i + 1) + ": expected a number, got '" +
                                 fields[i] + "'");
    if (!std::isfinite(v[0]) || v[0] != std::floor(v[0]) || v[0] < 1)
      throw std::runtime_error(where + "frame: expected an integer >= 1, got '" + fields[0] + "'");
    if (v[0] > max_frame)
      throw std::runtime_error(
          where + "frame " + fields[0] + ": beyond " +
          (length_text.empty() ? std::to_string(max_frame) + " frames, the most a run tracks" : length_text));
    static const char* kNames[] = {"x", "y", "w", "h", "score"};
    for (int i = 2; i < 7; ++i)
      if (!std::isfinite(v[size_t(i)]))
        throw std::runtime_error(where + kNames[i - 2] + ": expected a finite number, got '" +
                                 fields[size_t(i)] + "'");
    if (v[4] <= 0 || v[5] <= 0)
      throw std::runtime_error(where + "expected w > 0 and h > 0, got w = " + fields[4] +
                               ", h = " + fields[5]);
    // Pixel boxes of any real frame; beyond these, box arithmetic (areas, aspect ratios, the Kalman
    // filter) overflows or divides by almost 0.
    if (std::abs(v[2]) > kMaxBoxPixels || std::abs(v[3]) > kMaxBoxPixels || v[4] > kMaxBoxPixels ||
        v[5] > kMaxBoxPixels || v[4] < kMinBoxPixels || v[5] < kMinBoxPixels)
      throw std::runtime_error(where +
                               "expected a pixel box with |x|, |y|, w, h <= 1e6 and w, h >= 1e-3, got " +
                               fields[2] + ", " + fields[3] + ", " + fields[4] + ", " + fields[5]);
    Detection d;
    d.box = tracker::Box::from_tlwh(v[2], v[3], v[4], v[5]);
    d.score = v[6];
    if (with_class) {
      if (!std::isfinite(v[7]) || v[7] != std::floor(v[7]) || v[7] < 0 || v[7] > 1e6)
        throw std::runtime_error(where + "class: expected an integer >= 0, got '" + fields[7] + "'");
      d.cls = int(v[7]);
    }
    std::vector<Detection>& frame = out[int(v[0])];
    if (frame.size() == size_t(kMaxDetectionsPerFrame))
      throw std::runtime_error(where + "frame " + fields[0] + ": more than " +
                               std::to_string(kMaxDetectionsPerFrame) +
                               " detections, the most one frame may hold");
    frame.push_back(d);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return out;
}

int last_frame(const std::map<int, std::vector<Detection>>& dets) {
  return dets.empty() ? 0 : dets.rbegin()->first;
}

// ---------------------------------------------------------------------------------------------------------
// Result files

namespace {

void append_fixed(std::string& out, double v, int precision) {
  char buf[64];
  int n = std::snprintf(buf, sizeof buf, "%.*f", precision, v);
  std::string s(buf, size_t(std::max(n, 0)));
  if (s[0] == '-' && s.find_first_of("123456789") == std::string::npos) s.erase(0, 1);  // "-0.00"
  out += s;
}

void check_track(const char* op, int frame, const TrackOutput& t, int precision) {
  if (frame < 1)
    throw std::invalid_argument(std::string("[") + op + "] expected frame >= 1, got " +
                                std::to_string(frame));
  if (precision < 0 || precision > 12)
    throw std::invalid_argument(std::string("[") + op + "] expected precision in [0, 12], got " +
                                std::to_string(precision));
  if (!std::isfinite(t.box.x1) || !std::isfinite(t.box.y1) || !std::isfinite(t.box.w) ||
      !std::isfinite(t.box.h) || !std::isfinite(t.score))
    throw std::invalid_argument(std::string("[") + op + "] expected a finite box and score, got track " +
                                std::to_string(t.track_id) + " with a NaN/inf value");
}

}  // namespace

const std::vector<int>& default_visdrone_categories() {
  static const std::vector<int> table = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  return table;
}

std::string format_result_line(int frame, const TrackOutput& t, ResultFormat f, bool multi_class,
                               int precision, const std::vector<int>& categories) {
  check_track("format_result_line", frame, t, precision);
  int column8 = -1;
  if (f == ResultFormat::kVisDrone) {
    if (t.cls < 0 || size_t(t.cls) >= categories.size())
      throw std::invalid_argument("[format_result_line] expected class in [0, " +
                                  std::to_string(categories.size()) + "), got " + std::to_string(t.cls));
    column8 = categories[size_t(t.cls)];
  } else if (multi_class) {
    if (t.cls < 0)
      throw std::invalid_argument("[format_result_line] expected class >= 0, got " + std::to_string(t.cls));
    column8 = t.cls + 1;
  }
  std::string s = std::to_string(frame);
  s += ',';
  s += std::to_string(t.track_id);
  for (double v : {t.box.x1, t.box.y1, t.box.w, t.box.h, t.score}) {
    s += ',';
    append_fixed(s, v, precision);
  }
  s += ',';
  s += std::to_string(column8);
  s += ",-1,-1";
  return s;
}

ResultWriter::ResultWriter(std::string path, ResultFormat format, bool multi_class, int precision,
                           std::vector<int> categories)
    : BufferedTextFile(std::move(path)),
      format_(format),
      multi_class_(multi_class),
      precision_(precision),
      categories_(std::move(categories)) {
  if (precision_ < 0 || precision_ > 12)
    throw std::invalid_argument("[ResultWriter] expected precision in [0, 12], got " +
                                std::to_string(precision_));
}

void ResultWriter::add(int frame, const std::vector<TrackOutput>& tracks) {
  std::string block;
  for (const auto& t : tracks) {
    block += format_result_line(frame, t, format_, multi_class_, precision_, categories_);
    block += '\n';
  }
  append(block, tracks.size());
}

void ResultWriter::add_line(const std::string& line) {
  if (line.find('\n') != std::string::npos)
    throw std::invalid_argument("[ResultWriter::add_line] expected a single line, got one containing '\\n'");
  append(line + '\n', 1);
}

JsonLinesWriter::JsonLinesWriter(std::string path, int precision)
    : BufferedTextFile(std::move(path)), precision_(precision) {
  if (precision_ < 0 || precision_ > 12)
    throw std::invalid_argument("[JsonLinesWriter] expected precision in [0, 12], got " +
                                std::to_string(precision_));
}

void JsonLinesWriter::add(int frame, const std::vector<TrackOutput>& tracks) {
  std::string s = "{\"frame\":" + std::to_string(frame) + ",\"tracks\":[";
  if (frame < 1) check_track("JsonLinesWriter::add", frame, TrackOutput{}, precision_);
  for (size_t i = 0; i < tracks.size(); ++i) {
    const TrackOutput& t = tracks[i];
    check_track("JsonLinesWriter::add", frame, t, precision_);
    if (i) s += ',';
    s += "{\"id\":" + std::to_string(t.track_id) + ",\"box\":[";
    append_fixed(s, t.box.x1, precision_);
    s += ',';
    append_fixed(s, t.box.y1, precision_);
    s += ',';
    append_fixed(s, t.box.w, precision_);
    s += ',';
    append_fixed(s, t.box.h, precision_);
    s += "],\"score\":";
    append_fixed(s, t.score, precision_);
    s += ",\"class\":" + std::to_string(t.cls) + ",\"depth\":";
    if (std::isfinite(t.depth)) {
      append_fixed(s, t.depth, precision_);
    } else {
      s += "null";
    }
    s += '}';
  }
  s += "]}\n";
  append(s, 1);
}

void DetectionWriter::add(int frame, const std::vector<tracker::Detection>& dets) {
  if (frame < 1)
    throw std::invalid_argument("[DetectionWriter] expected frame >= 1, got " + std::to_string(frame));
  std::string block;
  for (const tracker::Detection& d : dets) {
    const Eigen::Vector4d b = d.box.tlwh();
    if (!b.allFinite() || !std::isfinite(d.score))
      throw std::invalid_argument(
          "[DetectionWriter] expected finite boxes and scores, got a NaN/inf in frame " +
          std::to_string(frame));
    char buf[192];
    std::snprintf(buf, sizeof buf, "%d,-1,%.4f,%.4f,%.4f,%.4f,%.5f,%d,-1,-1\n", frame, b[0], b[1], b[2], b[3],
                  d.score, d.cls);
    block += buf;
  }
  append(block, dets.size());
}

}  // namespace depthmot::pipeline
