#pragma once
// Input/output layer of depthmot-track: sequence metadata, frame sources, detection files and result files.
//
// Conventions shared by everything here:
// - Frame numbers are 1-based (MOTChallenge / VisDrone): the first frame of a sequence is frame 1.
// - Boxes are tlwh (x1, y1, w, h) in original image pixels, like tracker::Box.
// - Images are 8-bit BGR cv::Mat (OpenCV's order).
// - File problems throw std::runtime_error whose message starts with the path ("path: reason", or
//   "path:line: reason" for text formats, line numbers 1-based); bad arguments throw std::invalid_argument
//   "[op] expected ..., got ...".
// - Files the user keeps (result text, JSON lines) are written atomically: a temporary file in the same
//   directory, fsync, then rename over the target, so a crash or an error never leaves a half-written file.
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/io/atomic_file.h"
#include "tracker/byte_tracker.h"
#include "tracker/eval/seqinfo.h"

namespace cv {
class VideoCapture;
}

namespace depthmot::pipeline {

// ---------------------------------------------------------------------------------------------------------
// Frame sources

/// Sequential reader of a sequence's frames. open() accepts:
/// - a video file (anything cv::VideoCapture can decode; frame count and fps from the container when it
///   reports them, which for some containers is an estimate);
/// - a folder of images: every file with extension .jpg .jpeg .png .bmp (case-insensitive) directly in the
///   folder, in natural file-name order (runs of digits compare as numbers, so "2.jpg" < "10.jpg"; for
///   zero-padded names such as VisDrone's 0000001.jpg or UAVDT's img000001.jpg this is plain name order);
/// - a single image file (a one-frame sequence, Kind::kImageFolder);
/// - a MOTChallenge sequence folder: with seqinfo.ini, the images of <folder>/<imDir>; if that folder does
///   not exist, a video file in the sequence folder (<name>.<ext> preferred, else the only video there),
///   e.g. MOT15 PETS09-S2L1/{PETS09-S2L1.avi, seqinfo.ini}; without seqinfo.ini, an img1/ subfolder.
///   fps() is seqinfo's frameRate when > 0 (it overrides the container: PETS09-S2L1.avi says 10 fps, the
///   sequence is 7 fps), and seqinfo() is available.
/// A folder is a MOT sequence when it contains seqinfo.ini or an img1/ subfolder, otherwise an image folder.
/// The frame index is the position in the sequence (1-based), not a number parsed from a file name; the
/// first decoded video frame is frame 1 (for MOT15 PETS09-S2L1.avi this matches gt.txt's frame numbers).
/// Missing path, empty folder, unopenable video → std::runtime_error naming the path; an image that cannot
/// be decoded → std::runtime_error naming that image, thrown by next().
/// Move-only.
class FrameSource {
 public:
  enum class Kind { kVideo, kImageFolder, kMotSequence };

  static FrameSource open(const std::string& path);

  FrameSource(FrameSource&&) noexcept;
  FrameSource& operator=(FrameSource&&) noexcept;
  FrameSource(const FrameSource&) = delete;
  FrameSource& operator=(const FrameSource&) = delete;
  ~FrameSource();

  /// Reads the next frame into `bgr` (8-bit, 3 channels; grey images are converted). Returns false at the
  /// end of the sequence (bgr untouched). Throws std::runtime_error for an undecodable image file.
  bool next(cv::Mat& bgr);
  /// 1-based index of the frame returned by the last successful next(); 0 before the first one.
  int frame_index() const { return index_; }
  /// Number of frames (image count, or the container's frame count for videos); 0 if unknown.
  int frame_count() const { return frame_count_; }
  /// Frames per second (seqinfo frameRate, else the container's); 0 if unknown (image folders).
  double fps() const { return fps_; }
  /// The parsed seqinfo.ini, or nullptr when the source has none.
  const tracker::eval::SequenceInfo* seqinfo() const { return has_seqinfo_ ? &seqinfo_ : nullptr; }
  Kind kind() const { return kind_; }
  /// The path given to open().
  const std::string& path() const { return path_; }
  /// Sequence name: seqinfo name, else the folder name or the video file's stem.
  const std::string& name() const { return name_; }
  /// Image files in reading order (empty for videos).
  const std::vector<std::string>& image_paths() const { return images_; }
  /// The image file of the frame just read ("" for videos or before the first next()).
  std::string current_path() const;
  /// One line for logs, e.g. "video a.avi (795 frames, 10 fps)", "image folder seq (5 images, fps unknown)",
  /// "MOT sequence PETS09-S2L1: video .../PETS09-S2L1.avi (795 frames, 7 fps from seqinfo.ini)"; when
  /// seqinfo.ini's seqLength differs from the frame count, "; seqinfo.ini says N frames" is added.
  std::string describe() const;

 private:
  FrameSource() = default;

  Kind kind_ = Kind::kVideo;
  std::string path_, name_, media_path_;  // media_path_: the video file or the image folder actually read
  std::vector<std::string> images_;
  std::unique_ptr<cv::VideoCapture> video_;
  tracker::eval::SequenceInfo seqinfo_;
  bool has_seqinfo_ = false;
  int frame_count_ = 0;
  double fps_ = 0;
  bool fps_from_seqinfo_ = false;
  int index_ = 0;
};

/// True when `path`'s extension is .jpg .jpeg .png or .bmp (case-insensitive).
bool is_image_file(const std::string& path);

// ---------------------------------------------------------------------------------------------------------
// Detection files

/// The longest sequence the tracker runs (9 hours at 30 fps): --seq-length, --max-frames and the frame
/// numbers of a detection file stay at or below it, which bounds the work of a run whose length comes
/// from one line of a file.
inline constexpr int kMaxFrames = 1000000;
/// The most detections one frame of a detection file may hold (VisDrone frames hold a few hundred).
inline constexpr int kMaxDetectionsPerFrame = 20000;

/// Reads a MOTChallenge-style detection file: one detection per line, `frame,id,x,y,w,h,score[,...]`
/// (comma-separated with optional spaces around the commas and one optional trailing comma, or, for a line
/// without any comma, whitespace-separated; blank lines and lines starting with '#' are skipped).
/// Columns (1-based): 1 frame (integer >= 1), 2 id (ignored), 3-6 the tlwh box, 7 the score (any finite
/// value; DPM scores in MOT16/17 det.txt are negative). With `with_class`, column 8 is the 0-based class (an
/// integer >= 0, required); without it every detection gets class 0 and columns 8+ are only checked to be
/// numeric. Depth is left NaN.
/// Rows need not be sorted by frame (VisDrone files are sorted by id); within a frame the file's row order is
/// kept, since it decides which detection starts which track id.
/// Throws std::runtime_error "path: cannot open ..." or "path:line: reason" for: fewer than 7 columns, an
/// empty or non-numeric field, a frame that is < 1 or not an integer, a NaN/inf box value or score,
/// w <= 0 or h <= 0, a box beyond |x|, |y|, w, h <= 1e6 or below w, h >= 1e-3 pixels, (with_class) a missing,
/// non-integer or negative class, a frame above `max_frame` (the sequence's length when the run knows it,
/// else kMaxFrames; `length_text` says which, as in "beyond the sequence's 795 frames"), and more than
/// kMaxDetectionsPerFrame rows of one frame.
std::map<int, std::vector<tracker::Detection>> read_detections(const std::string& path, bool with_class,
                                                               int max_frame = kMaxFrames,
                                                               const std::string& length_text = "");

/// Largest frame number in `dets` (0 when empty).
int last_frame(const std::map<int, std::vector<tracker::Detection>>& dets);

// ---------------------------------------------------------------------------------------------------------
// Result files

enum class ResultFormat {
  kMot,       // MOTChallenge / TrackEval: frame,id,x,y,w,h,score,-1,-1,-1
  kVisDrone,  // VisDrone-MOT toolkit:      frame,id,x,y,w,h,score,category,-1,-1
};

/// Default class -> VisDrone category table: class c (0..9) -> category c + 1 (1 pedestrian, 2 people,
/// 3 bicycle, 4 car, 5 van, 6 truck, 7 tricycle, 8 awning-tricycle, 9 bus, 10 motor).
/// DepthMOT's VisDrone model has class 0 = pedestrian and class 1 = car/van/truck/bus merged, so its table
/// would be {1, 4}.
const std::vector<int>& default_visdrone_categories();

/// One result line (no trailing newline) for a track of `frame` (>= 1):
/// - kMot: `frame,id,x,y,w,h,score,-1,-1,-1`. With multi_class, column 8 holds cls + 1 instead of the
///   first -1 (FairMOT's multi-class variants write the class in that column; +1 makes it 1-based like
///   MOTChallenge's GT class column, where 1 = pedestrian, and keeps -1 meaning "no class").
///   DepthMOT itself writes 1 in place of the score; pass t.score = 1 to reproduce that.
/// - kVisDrone: `frame,id,x,y,w,h,score,category,-1,-1` with category = categories[t.cls]; the category
///   is written whatever multi_class says (the toolkit only matches predictions of the same category).
/// Box values and the score are printed with `precision` decimals ("%.*f", C locale, "-0.00" printed as
/// "0.00"); frame, id and class as integers.
/// Throws std::invalid_argument for frame < 1, precision outside [0, 12], a non-finite box or score, or
/// (kVisDrone) t.cls outside [0, categories.size()).
std::string format_result_line(int frame, const tracker::TrackOutput& t, ResultFormat f, bool multi_class,
                               int precision = 2,
                               const std::vector<int>& categories = default_visdrone_categories());

/// Text kept in memory and written to `path` atomically by commit() (never before; the destructor does not
/// commit). commit() may be called again: each call rewrites the whole file.
class BufferedTextFile {
 public:
  explicit BufferedTextFile(std::string path) : path_(std::move(path)) {}
  size_t num_lines() const { return num_lines_; }
  const std::string& path() const { return path_; }
  /// The file content commit() would write.
  const std::string& text() const { return text_; }
  void commit() const { core::io::write_file_atomic(path_, text_); }

 protected:
  void append(const std::string& lines, size_t count) {
    text_ += lines;
    num_lines_ += count;
  }

 private:
  std::string path_;
  std::string text_;
  size_t num_lines_ = 0;
};

/// Collects result lines in memory and writes them in one go. A run that throws leaves no (or the previous)
/// result file. An empty result (no lines) still produces an empty file, which evaluators expect for a
/// sequence without tracks.
class ResultWriter : public BufferedTextFile {
 public:
  ResultWriter(std::string path, ResultFormat format, bool multi_class = false, int precision = 2,
               std::vector<int> categories = default_visdrone_categories());

  /// Appends one line per track of `frame` (format_result_line; validates every track before appending
  /// any, so a throw leaves the writer unchanged).
  void add(int frame, const std::vector<tracker::TrackOutput>& tracks);
  /// Appends a line verbatim (a trailing '\n' is added; the line must not contain '\n').
  void add_line(const std::string& line);

 private:
  ResultFormat format_;
  bool multi_class_;
  int precision_;
  std::vector<int> categories_;
};

/// JSON Lines output: one object per add() call (normally one per frame, also for frames without tracks):
/// {"frame":N,"tracks":[{"id":I,"box":[x,y,w,h],"score":S,"class":C,"depth":D},...]}
/// Box and score with `precision` decimals, depth with `precision` decimals or null when not finite,
/// no spaces. Same commit semantics as ResultWriter (nothing written before commit(), atomic).
class JsonLinesWriter : public BufferedTextFile {
 public:
  explicit JsonLinesWriter(std::string path, int precision = 2);

  /// Throws std::invalid_argument for frame < 1 or a non-finite box or score (leaving the writer unchanged).
  void add(int frame, const std::vector<tracker::TrackOutput>& tracks);

 private:
  int precision_;
};

/// The network's detections of every frame as a detection file read_detections reads back (with_class
/// true): `frame,-1,x,y,w,h,score,class,-1,-1`, boxes with 4 decimals, scores with 5, class 0-based, rows in
/// the order the tracker receives them.
class DetectionWriter : public BufferedTextFile {
 public:
  using BufferedTextFile::BufferedTextFile;
  /// Throws std::invalid_argument for frame < 1 or a non-finite box or score (leaving the writer unchanged).
  void add(int frame, const std::vector<tracker::Detection>& dets);
};

}  // namespace depthmot::pipeline
