#pragma once
// depthmot-eval's reports: the fields under TrackEval's names, as tables, JSON and CSV.
#include <string>
#include <utility>
#include <vector>

#include "tracker/eval/metrics.h"

namespace depthmot::tracker::eval {

/// The fields depthmot-eval reports, in output order, under TrackEval's names.
const std::vector<std::string>& report_fields();
/// True for the count fields (CLR_TP CLR_FN CLR_FP IDSW MT PT ML Frag IDTP IDFN IDFP), printed as integers.
bool is_count_field(const std::string& name);

/// Results of one evaluation run. One block per evaluated class (a single block unless VisDrone per-class);
/// every block lists its sequences in order followed by "COMBINED" (combine_sequences). With per-class
/// blocks, `class_combined` holds TrackEval's "cls_comb_cls_av" and "cls_comb_det_av" rows.
struct EvalReport {
  struct Block {
    std::string cls;
    std::vector<std::pair<std::string, tracker::eval::MetricsResult>> rows;  // sequences, then COMBINED
  };
  std::vector<Block> blocks;
  std::vector<std::pair<std::string, tracker::eval::MetricsResult>> class_combined;
};

/// JSON (2-space indented, keys in report_fields() order; ratios in [0, 1] printed with 17 significant
/// digits ("%.17g", round-trip exact), counts as integers, a non-finite ratio as null):
/// - one block: {"<seq>": {fields}, ..., "COMBINED": {fields}}
/// - per-class: {"<cls>": {"<seq>": {...}, ..., "COMBINED": {...}}, ..., "cls_comb_cls_av": {"COMBINED":
///   {...}}, "cls_comb_det_av": {"COMBINED": {...}}}
std::string format_report_json(const EvalReport& r);
/// CSV with a header line: "seq,<fields>" (one block) or "class,seq,<fields>" (per class; the class
/// combinations as class cls_comb_cls_av / cls_comb_det_av, seq COMBINED); numbers as in the JSON
/// (empty cell for a non-finite ratio).
std::string format_report_csv(const EvalReport& r);
/// TrackEval-like tables (HOTA, CLEAR, Identity; one set per block): ratios in percent with 3 decimals,
/// counts as integers, names left-aligned.
std::string format_report_table(const EvalReport& r);

}  // namespace depthmot::tracker::eval
