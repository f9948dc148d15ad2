#pragma once
// File side of depthmot-eval: ground-truth and tracker-result text files read with the rules of TrackEval's
// MotChallenge2DBox (JonathonLuiten/TrackEval @ 12c8791, trackeval/datasets/mot_challenge_2d_box.py and
// _base_dataset.py), and the conversion of one sequence into tracker::eval::SequenceData.
//
// Text format (shared by every reader here):
// - One box per line, `frame,id,x,y,w,h,col7[,col8,...]`, boxes tlwh in pixels, frames 1-based.
// - Delimiter: comma when the first non-blank line contains a comma, otherwise runs of spaces / tabs
//   (TrackEval sniffs the delimiter from the first line and uses it for the whole file). Spaces around
//   fields and one trailing empty field ("...,1,") are ignored; '\r' line ends are accepted.
// - Every field must be a number (TrackEval converts the whole row to float); columns 1-8 must be finite.
// - frame = int(float(col 1)) and id = int(col 2), both truncated toward zero as numpy's astype(int) does;
//   |frame| <= kMaxEvalFrame.
// - All rows of one frame must have the same number of columns (TrackEval reads a frame as one array).
// - Deliberate leniency: blank lines are skipped (TrackEval's csv reader fails on them).
// Errors: std::runtime_error "path: cannot open ..." or "path:line: reason" (1-based line numbers) for a
// malformed row (non-numeric / empty / non-finite field), too few columns, mixed column counts within a
// frame, a frame outside 1..seqLength, a duplicate id within a frame, a negative id among the evaluated
// rows, and (results, MOT rule) a class column > 1.
#include <array>
#include <limits>
#include <string>
#include <vector>

#include "tracker/eval/metrics.h"
#include "tracker/eval/sequence.h"

namespace depthmot::tracker::eval {

/// Largest accepted frame number (a sanity bound: per-frame storage is allocated up to the sequence length).
inline constexpr int kMaxEvalFrame = 10000000;

/// One row of an evaluation text file.
struct EvalRow {
  int frame = 0;                      // int(float(col 1))
  long long id = 0;                   // int(col 2), truncated toward zero
  double x = 0, y = 0, w = 0, h = 0;  // columns 3-6, tlwh in pixels
  /// Columns 7..10 as read (NaN where the row is shorter): MOT gt conf, class, visibility; VisDrone
  /// score, category, truncation, occlusion; results score, class/category, ...
  std::array<double, 4> tail{
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
  int num_cols = 0;  // number of columns of the row
  int line = 0;      // 1-based line number in the file

  /// True when the row has 1-based column `col`.
  bool has(int col) const { return col >= 1 && col <= num_cols; }
  /// int() of 1-based column col (7..10), truncated toward zero; `fallback` when the row is shorter (or the
  /// value is not finite, possible in columns 9-10 only).
  long long col_int(int col, long long fallback = -1) const;
};

/// A parsed file: every row in file order.
struct EvalFile {
  std::string path;
  std::vector<EvalRow> rows;
  int max_frame = 0;  // largest frame number (0 for an empty file)
};

/// Parses `path` with the text rules above; rows with fewer than `min_columns` columns throw
/// "path:line: expected at least N columns (<layout>), got M". An empty file gives no rows.
EvalFile read_eval_file(const std::string& path, int min_columns, const std::string& layout);

/// MOTChallenge ground truth `frame,id,x,y,w,h,conf,class,vis`: at least 8 columns (TrackEval raises
/// "GT data is not in a valid format" without the class column, even without preprocessing). All rows are
/// returned, conf-0 rows included (preprocessing matches against them); whether a row is evaluated is
/// decided by the protocol (MOT: int(conf) != 0). Duplicate ids within a frame are checked over all rows,
/// as TrackEval does before any filtering.
EvalFile read_mot_gt(const std::string& path);

/// Tracker results `frame,id,x,y,w,h,conf[,class,...]`: at least 7 columns, conf ignored (no threshold).
/// With `check_class` (the MOT protocol), column 8, when present, must satisfy int(col 8) <= 1, as
/// TrackEval's MotChallenge2DBox demands ("Evaluation is only valid for pedestrian class"); -1 is fine.
/// With `check_duplicates`, an id twice in one frame throws (the VisDrone protocol checks after the class
/// split instead, see eval_protocols.h).
EvalFile read_results(const std::string& path, bool check_class, bool check_duplicates);

/// Throws "path:line: id I appears twice in frame F (first at line L)" for the first duplicate.
void check_unique_ids(const EvalFile& file);

/// Throws "path:line: frame F is outside 1..L (sequence length L)" for the first such row.
void check_frame_range(const EvalFile& file, int seq_length);

/// The sequence length TrackEval would use: `explicit_length` when > 0, else seqLength of `seqinfo_path`
/// when that is non-empty (read_seqinfo; a file without seqLength throws "path: no seqLength"),
/// else the last frame present in `gt` or `res`. `source` (optional) receives "--seq-length",
/// "seqinfo.ini" or "last frame".
int resolve_seq_length(int explicit_length, const std::string& seqinfo_path, const EvalFile& gt,
                       const EvalFile& res, std::string* source = nullptr);

/// The evaluated boxes of one sequence (one class) after a protocol has filtered them.
struct EvalSequence {
  std::string name;
  int seq_length = 0;
  std::string gt_path, res_path;              // for messages
  std::vector<std::vector<EvalRow>> gt, res;  // [t] rows of frame t + 1, in file order
};

/// Rows of `file` grouped by frame (index frame - 1), file order kept; checks the frame range first.
std::vector<std::vector<EvalRow>> group_by_frame(const EvalFile& file, int seq_length);

/// TrackEval's data for the metrics: ids relabelled to 0..n-1 in ascending order of the file ids (over the
/// evaluated rows only), similarity[t] = tracker::eval::box_iou_matrix(gt boxes, tracker boxes) in row
/// order, counts of ids and boxes. Throws "path:line: ..." for a negative id (TrackEval's relabelling
/// indexes an array with the id) or a duplicate id within a frame among the evaluated rows.
tracker::eval::SequenceData build_sequence_data(const EvalSequence& seq);

}  // namespace depthmot::tracker::eval
