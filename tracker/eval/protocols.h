#pragma once
// Evaluation protocols of depthmot-eval: which rows of the gt / result files are evaluated, per dataset.
// Facts from upstream: TrackEval @ 12c8791 (trackeval/datasets/mot_challenge_2d_box.py, _base_dataset.py),
// the VisDrone2018-MOT toolkit (VisDrone/VisDrone2018-MOT-toolkit, dropObjects) and the UAVDT benchmark's
// GT layout.
//
// kMot (MOTChallenge, TrackEval's MotChallenge2DBox):
//   gt `frame,id,x,y,w,h,conf,class,vis` (read_mot_gt), results read_results(check_class = true,
//   duplicates checked). Without preprocessing a gt row is evaluated iff int(conf) != 0 (class and
//   visibility ignored). With `preproc` (MOT16/17/20 style, DO_PREPROC): per frame, the gt x result IoU
//   matrix over *all* gt rows (any class, conf 0 included) is set to 0 below 0.5 - eps, the maximum-sum
//   assignment is computed (tracker::linear_sum_assignment on the negated scores), pairs with score > eps
//   are matches, and results matched to gt classes {2, 7, 8, 12} (plus 6 with `mot20`) are removed; then gt
//   rows with class == 1 and int(conf) != 0 are kept. With preproc every gt class of a frame that has both
//   gt and results must be in 1..13 (TrackEval raises otherwise). Ties between equal optimal assignments may
//   be broken differently from scipy.
//
// kVisDrone (VisDrone2019-MOT; annotation rows `frame,id,x,y,w,h,score,category,truncation,occlusion`,
//   results `frame,id,x,y,w,h,score,category,-1,-1`, both at least 7 columns, gt at least 8):
//   - Evaluated categories: pedestrian 1, car 4, van 5, truck 6, bus 9.
//   - Ignore regions of a frame: its gt rows of category 0 (ignored region) or 11 (others), any score.
//   - Rule implemented: the official toolkit's dropObjects (not the box-centre rule of u2mot, nor TrackEval's
//     unmatched-tracker IoA rule): a gt or result box is dropped when at least half of its area lies inside
//     the union of the frame's ignore regions (area(box ∩ union) >= 0.5 * area(box)); computed exactly in
//     continuous coordinates (the toolkit rasterises rounded boxes); boxes with area <= 0 are never dropped.
//   - gt rows are evaluated iff the category is evaluated and int(score) != 0, and not dropped.
//   - Sequence length: explicit, else the last gt frame (any row); result rows after it are dropped (the
//     toolkit cuts results after the last gt frame) and counted in PreparedSequence::dropped_after_end.
//   - Class-agnostic mode (default, TrackEval practice): one evaluation in which all evaluated categories are
//     merged into one class; results are kept when their category (column 8) is an evaluated one, or is
//     negative / absent (DepthMOT writes -1: class unknown); other categories are dropped.
//   - Per-class mode: one evaluation per evaluated category (gt and results of that category only; a result
//     row without a category >= 0 throws, since it cannot be assigned to a class). Duplicate ids are checked
//     per evaluated sequence (multi-class trackers may reuse an id across classes). Averaging over classes
//     (see average_classes): cls_comb_cls_av and cls_comb_det_av as TrackEval.
//
// kUavdt (UAVDT-MOT, single class "car"):
//   - gt `*_gt_whole.txt` (DET layout `frame,id,x,y,w,h,out_of_view,occlusion,category`): every row is
//     evaluated (column 7 is not a score there); any other file name (`*_gt.txt`, MOT-layout gt/gt.txt) is
//     read as the MOT gt `frame,id,x,y,w,h,score,in_view,occlusion` and evaluated iff int(score) != 0. Both:
//     at least 7 columns; the category is ignored (all vehicles are one class).
//   - Ignore file `*_gt_ignore.txt` (`frame,id,x,y,w,h,...`, at least 6 columns): its boxes are ignore
//   regions
//     of their frame, with the same at-least-half-inside rule as kVisDrone applied to gt and results.
//   - Results: at least 7 columns, column 8 ignored.
//   - Sequence length: explicit / seqinfo.ini, else the last frame in gt or results.
#include <string>
#include <vector>

#include "tracker/eval/metrics.h"
#include "tracker/eval/readers.h"
#include "tracker/eval/report.h"

namespace depthmot::tracker::eval {

enum class EvalProtocol { kMot, kVisDrone, kUavdt };

/// "mot", "visdrone", "uavdt".
const char* protocol_name(EvalProtocol p);

struct ProtocolOptions {
  EvalProtocol protocol = EvalProtocol::kMot;
  bool preproc = false;    // kMot only
  bool mot20 = false;      // kMot + preproc: class 6 (non_mot_vehicle) is a distractor too
  bool per_class = false;  // kVisDrone only
};

/// The files of one sequence.
struct SequenceFiles {
  std::string name;
  std::string gt_path, res_path;
  std::string seqinfo_path;  // optional (kMot / kUavdt)
  std::string ignore_path;   // kUavdt: the *_gt_ignore.txt; empty = no ignore regions
  int seq_length = 0;        // > 0: explicit length
  /// Frames first..last (1-based, last 0 = the end) alone are evaluated, as a sequence of their own (frame
  /// `first` becomes frame 1): held-out frames of a sequence trained on in part. Rows outside are dropped
  /// (PreparedSequence::dropped_outside).
  int first_frame = 1, last_frame = 0;
};

/// One sequence ready for the metrics: one EvalSequence per evaluated class.
struct PreparedSequence {
  std::vector<std::string> class_names;  // "pedestrian" (kMot), "all" (kVisDrone agnostic), "car" (kUavdt),
                                         // or the five VisDrone category names in per-class mode
  std::vector<EvalSequence> classes;     // same order as class_names
  std::string length_source;             // "--seq-length", "seqinfo.ini", "last frame", "last gt frame"
  long long dropped_after_end = 0;       // kVisDrone: result rows after the sequence length
  long long dropped_by_preproc = 0;      // kMot + preproc: result rows removed as distractor matches
  long long dropped_in_ignore_gt = 0, dropped_in_ignore_res = 0;  // kVisDrone / kUavdt ignore regions
  long long dropped_outside = 0;  // result rows outside SequenceFiles' first_frame..last_frame
};

/// Reads and filters one sequence according to `opt` (see the header comment). Throws std::runtime_error
/// naming the file (and line) for file problems, std::invalid_argument for option combinations that do not
/// apply to the protocol (preproc without kMot, per_class without kVisDrone).
PreparedSequence prepare_sequence(const SequenceFiles& files, const ProtocolOptions& opt);

/// VisDrone's evaluated categories {1, 4, 5, 6, 9} and their names.
const std::vector<std::pair<int, std::string>>& visdrone_eval_classes();

/// Fraction of the box's area inside the union of `regions` (tlwh rectangles); 0 for a box with area <= 0.
double fraction_inside(const EvalRow& box, const std::vector<EvalRow>& regions);

/// MOT17-style distractor removal on one frame (see the header comment): returns the indices (ascending) of
/// `res` rows to remove. `gt` are all gt rows of the frame.
std::vector<size_t> mot_distractor_matches(const std::vector<EvalRow>& gt, const std::vector<EvalRow>& res,
                                           bool mot20, const std::string& gt_path);

/// Sequences of a dataset folder, sorted by name:
/// - kMot: TrackEval's layout gt_root/<seq>/gt/gt.txt (+ gt_root/<seq>/seqinfo.ini when present; without it
///   the length falls back to the last frame), results res_root/<seq>.txt.
/// - kVisDrone: gt_root/annotations/<seq>.txt (or gt_root/<seq>.txt when there is no annotations/ folder),
///   results res_root/<seq>.txt.
/// - kUavdt: gt_root/<seq>_gt_whole.txt when any exist, else gt_root/<seq>_gt.txt, else the MOT layout
///   gt_root/<seq>/gt/gt.txt; ignore files <seq>_gt_ignore.txt next to them (gt/gt_ignore.txt in the MOT
///   layout), used when present; results res_root/<seq>.txt.
/// Throws std::runtime_error when gt_root is not a folder, no sequence is found, or a result file is missing
/// (TrackEval requires one per sequence).
std::vector<SequenceFiles> discover_sequences(const std::string& gt_root, const std::string& res_root,
                                              EvalProtocol protocol);

/// TrackEval's class combinations of per-class results (each already combined over sequences):
/// cls_comb_cls_av: counts summed over classes, every ratio the plain mean over classes (empty classes
/// included, as TrackEval's evaluator calls it with ignore_empty_classes=False; HOTA arrays averaged per
/// alpha before the alpha mean); cls_comb_det_av: tracker::eval::combine_sequences over the classes.
tracker::eval::MetricsResult class_average(const std::vector<tracker::eval::MetricsResult>& per_class);
tracker::eval::MetricsResult detection_average(const std::vector<tracker::eval::MetricsResult>& per_class);

/// Evaluates every sequence of `files` (prepare_sequence, build_sequence_data, compute_metrics) and
/// combines them: per block (class) the sequences then COMBINED; with per-class VisDrone, cls_comb_cls_av
/// and cls_comb_det_av. Notes about dropped rows / length sources are appended to `notes` when non-null.
EvalReport evaluate_sequences(const std::vector<SequenceFiles>& files, const ProtocolOptions& opt,
                              std::vector<std::string>* notes = nullptr);

/// The files of one sequence given by its gt and result paths (depthmot-eval --gt / --res): the name is
/// `name`, else taken from the gt path (<seq>/gt/gt.txt -> <seq>, M0101_gt_whole.txt / M0101_gt.txt ->
/// M0101, else the file's stem); without seq_length and seqinfo, a MOT-layout <seq>/gt/gt.txt takes
/// <seq>/seqinfo.ini when present (not with kVisDrone); kUavdt takes `ignore`, else the *_gt_ignore.txt next
/// to the gt file when present. Throws std::runtime_error "path: no such file" for a named file that is
/// missing.
SequenceFiles sequence_files(const std::string& gt, const std::string& res, EvalProtocol protocol,
                             const std::string& name = "", int seq_length = 0,
                             const std::string& seqinfo = "", const std::string& ignore = "");

}  // namespace depthmot::tracker::eval
