// depthmot-eval: TrackEval-identical MOT metrics of tracker results (see tracker/eval/protocols.h).
#include <cstdio>
#include <string>
#include <vector>

#include "apps/cli/cli.h"
#include "apps/cli/heap.h"
#include "core/frame_range.h"
#include "core/io/atomic_file.h"
#include "tracker/eval/protocols.h"
#include "tracker/eval/readers.h"
#include "tracker/eval/report.h"

namespace {

using namespace depthmot::tracker::eval;

struct EvalOptions {
  std::string gt, res, gt_root, res_root, seqinfo, ignore, name, json, csv, frames;
  int seq_length = 0;
  bool quiet = false;
  ProtocolOptions proto;
};

void declare(depthmot::cli::Parser& p, EvalOptions& o) {
  using depthmot::cli::PathKind;
  p.group("input");
  p.option("--gt", o.gt, "FILE", "ground truth of one sequence (with --res)").must_exist(PathKind::kFile);
  p.option("--res", o.res, "FILE", "tracker results of that sequence").must_exist(PathKind::kFile);
  p.option("--name", o.name, "NAME", "the sequence's name").default_text("from the gt path");
  p.option("--seq-length", o.seq_length, "N", "sequence length")
      .range(1, kMaxEvalFrame)
      .default_text(
          "seqinfo.ini, then the last frame in either file; visdrone: the last gt frame, later "
          "result rows dropped");
  p.option("--seqinfo", o.seqinfo, "FILE", "seqinfo.ini giving seqLength")
      .must_exist(PathKind::kFile)
      .default_text("<seq>/seqinfo.ini for <seq>/gt/gt.txt");
  p.option("--ignore", o.ignore, "FILE", "uavdt: the *_gt_ignore.txt")
      .must_exist(PathKind::kFile)
      .default_text("next to the gt file when present");
  p.option(
       "--gt-root", o.gt_root, "DIR",
       "every sequence of a dataset folder, combined: mot: DIR/<seq>/gt/gt.txt (+ seqinfo.ini); visdrone: "
       "DIR/annotations/<seq>.txt; uavdt: DIR/<seq>_gt_whole.txt (or _gt.txt) + <seq>_gt_ignore.txt")
      .must_exist(PathKind::kDirectory);
  p.option("--res-root", o.res_root, "DIR", "results RESDIR/<seq>.txt of every sequence")
      .must_exist(PathKind::kDirectory);
  p.option("--frames", o.frames, "A-B",
           "evaluate frames A..B alone (A-: to the end), as a sequence of their own: the held-out frames "
           "of a sequence trained on in part")
      .validate([](const std::string& t) { depthmot::core::parse_frame_range(t); })
      .default_text("all");
  p.group("protocol");
  p.choice(
      "--protocol", o.proto.protocol,
      {{"mot", EvalProtocol::kMot}, {"visdrone", EvalProtocol::kVisDrone}, {"uavdt", EvalProtocol::kUavdt}},
      "which rows are evaluated, ignore regions (tracker/eval/protocols.h)");
  p.flag("--preproc", o.proto.preproc, "mot: MOT17-style distractor removal, gt class 1 only");
  p.flag("--mot20", o.proto.mot20, "with --preproc: class 6 is a distractor too");
  p.flag("--per-class", o.proto.per_class,
         "visdrone: one evaluation per class + class averages (default: the five evaluated classes merged "
         "into one)");
  p.group("output");
  p.option("--json", o.json, "FILE", "per sequence and COMBINED, TrackEval's field names, ratios in [0,1]")
      .no_default()
      .writes();
  p.option("--csv", o.csv, "FILE", "the same as CSV").no_default().writes();
  p.flag("--quiet", o.quiet, "no table, no notes");
  p.allow_config();
}

void check(const EvalOptions& o) {
  auto bad = [](const std::string& m) { throw depthmot::cli::UsageError("expected " + m); };
  const bool single = !o.gt.empty() || !o.res.empty(), root = !o.gt_root.empty() || !o.res_root.empty();
  if (single == root) bad("either --gt/--res or --gt-root/--res-root");
  if (single && (o.gt.empty() || o.res.empty())) bad("both --gt and --res");
  if (root && (o.gt_root.empty() || o.res_root.empty())) bad("both --gt-root and --res-root");
  if (root && (o.seq_length > 0 || !o.seqinfo.empty() || !o.ignore.empty() || !o.name.empty()))
    bad("--seq-length, --seqinfo, --ignore and --name only with --gt");
  if (o.seq_length > 0 && !o.seqinfo.empty()) bad("at most one of --seq-length and --seqinfo");
  const EvalProtocol p = o.proto.protocol;
  if (o.proto.preproc && p != EvalProtocol::kMot) bad("--preproc only with --protocol mot");
  if (o.proto.mot20 && !o.proto.preproc) bad("--mot20 only with --preproc");
  if (o.proto.per_class && p != EvalProtocol::kVisDrone) bad("--per-class only with --protocol visdrone");
  if (!o.ignore.empty() && p != EvalProtocol::kUavdt) bad("--ignore only with --protocol uavdt");
  if (!o.seqinfo.empty() && p == EvalProtocol::kVisDrone) bad("--seqinfo not with --protocol visdrone");
}

int evaluate(const EvalOptions& o) {
  check(o);
  const depthmot::core::FrameRange range =
      o.frames.empty() ? depthmot::core::FrameRange{} : depthmot::core::parse_frame_range(o.frames);
  std::vector<SequenceFiles> files =
      o.gt.empty() ? discover_sequences(o.gt_root, o.res_root, o.proto.protocol)
                   : std::vector<SequenceFiles>{sequence_files(o.gt, o.res, o.proto.protocol, o.name,
                                                               o.seq_length, o.seqinfo, o.ignore)};
  for (SequenceFiles& f : files) f.first_frame = range.first, f.last_frame = range.last;
  std::vector<std::string> notes;
  const EvalReport rep = evaluate_sequences(files, o.proto, &notes);
  if (!o.json.empty()) depthmot::core::io::write_file_atomic(o.json, format_report_json(rep));
  if (!o.csv.empty()) depthmot::core::io::write_file_atomic(o.csv, format_report_csv(rep));
  if (!o.quiet) {
    for (const std::string& n : notes) std::fprintf(stderr, "depthmot-eval: %s\n", n.c_str());
    if (o.proto.protocol == EvalProtocol::kUavdt)
      for (const SequenceFiles& f : files)
        if (f.ignore_path.empty())
          std::fprintf(stderr, "depthmot-eval: %s: no ignore file, no ignore regions\n", f.name.c_str());
    std::fputs(format_report_table(rep).c_str(), stdout);
  }
  return depthmot::cli::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  depthmot::cli::use_batch_heap(512ull << 20);
  EvalOptions o;
  depthmot::cli::Parser p("depthmot-eval",
                          "--gt GT.txt --res RES.txt [--seq-length N | --seqinfo seqinfo.ini] [options]\n"
                          "--gt-root DIR --res-root DIR [options]",
                          "MOT metrics with TrackEval's numbers (HOTA, CLEAR, Identity).");
  declare(p, o);
  return depthmot::cli::run(argc, argv, p, [&] { return evaluate(o); });
}
