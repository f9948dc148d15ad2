// depthmot-eval: TrackEval-identical MOT metrics of tracker results (see tracker/eval/protocols.h).
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/cli/heap.h"
#include "core/io/atomic_file.h"
#include "tracker/eval/protocols.h"
#include "tracker/eval/readers.h"
#include "tracker/eval/report.h"

namespace depthmot::tracker::eval {

std::string eval_usage_text() {
  return "usage: depthmot-eval --gt GT.txt --res RES.txt [--seq-length N | --seqinfo seqinfo.ini] [options]\n"
         "       depthmot-eval --gt-root DIR --res-root DIR [options]\n\n"
         "MOT metrics with TrackEval's numbers (HOTA, CLEAR, Identity).\n\n"
         "input:\n"
         "  --gt FILE, --res FILE  one sequence (name: --name, else from the gt path)\n"
         "  --seq-length N        sequence length (default: seqinfo.ini, then the last frame in either "
         "file;\n"
         "                        visdrone: the last gt frame, later result rows dropped)\n"
         "  --seqinfo FILE        seqinfo.ini giving seqLength (default: <seq>/seqinfo.ini for "
         "<seq>/gt/gt.txt)\n"
         "  --ignore FILE         uavdt: the *_gt_ignore.txt (default: next to the gt file when present)\n"
         "  --gt-root DIR --res-root DIR   every sequence of a dataset folder, combined:\n"
         "                        mot: DIR/<seq>/gt/gt.txt (+ seqinfo.ini); visdrone: "
         "DIR/annotations/<seq>.txt;\n"
         "                        uavdt: DIR/<seq>_gt_whole.txt (or _gt.txt) + <seq>_gt_ignore.txt;\n"
         "                        results RESDIR/<seq>.txt\n\n"
         "protocol:\n"
         "  --protocol {mot,visdrone,uavdt}  (mot)\n"
         "  --preproc             mot: MOT17-style distractor removal, gt class 1 only\n"
         "  --mot20               with --preproc: class 6 is a distractor too\n"
         "  --per-class           visdrone: one evaluation per class + class averages (default: the five\n"
         "                        evaluated classes merged into one)\n\n"
         "output:\n"
         "  --json FILE           per sequence and COMBINED, TrackEval's field names, ratios in [0,1]\n"
         "  --csv FILE            the same as CSV\n"
         "  --quiet               no table, no notes\n"
         "  --help\n\n"
         "exit codes: 0 ok, 1 file or data error, 2 usage error\n";
}


struct CliOptions {
  std::string gt, res, gt_root, res_root, seqinfo, ignore, name, json, csv;
  int seq_length = 0;
  bool quiet = false, help = false;
  ProtocolOptions proto;
};

CliOptions parse_cli(const std::vector<std::string>& args) {
  CliOptions o;
  auto value = [&](size_t& i) -> const std::string& {
    if (i + 1 >= args.size())
      throw std::invalid_argument("[depthmot-eval] expected a value after " + args[i]);
    return args[++i];
  };
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      o.help = true;
    } else if (a == "--gt") {
      o.gt = value(i);
    } else if (a == "--res") {
      o.res = value(i);
    } else if (a == "--gt-root") {
      o.gt_root = value(i);
    } else if (a == "--res-root") {
      o.res_root = value(i);
    } else if (a == "--seqinfo") {
      o.seqinfo = value(i);
    } else if (a == "--ignore") {
      o.ignore = value(i);
    } else if (a == "--name") {
      o.name = value(i);
    } else if (a == "--json") {
      o.json = value(i);
    } else if (a == "--csv") {
      o.csv = value(i);
    } else if (a == "--seq-length") {
      const std::string& v = value(i);
      size_t pos = 0;
      long n = 0;
      try {
        n = std::stol(v, &pos);
      } catch (const std::exception&) {
        pos = 0;
      }
      if (pos != v.size() || n < 1 || n > kMaxEvalFrame)
        throw std::invalid_argument("[depthmot-eval] expected --seq-length an integer in 1..10000000, got '" +
                                    v + "'");
      o.seq_length = int(n);
    } else if (a == "--protocol") {
      o.proto.protocol = parse_protocol(value(i));
    } else if (a == "--preproc") {
      o.proto.preproc = true;
    } else if (a == "--mot20") {
      o.proto.mot20 = true;
    } else if (a == "--per-class") {
      o.proto.per_class = true;
    } else if (a == "--quiet") {
      o.quiet = true;
    } else {
      throw std::invalid_argument("[depthmot-eval] expected an option (see --help), got '" + a + "'");
    }
  }
  if (o.help) return o;
  const bool single = !o.gt.empty() || !o.res.empty(), root = !o.gt_root.empty() || !o.res_root.empty();
  auto bad = [](const std::string& m) { throw std::invalid_argument("[depthmot-eval] expected " + m); };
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
  return o;
}


int run_eval_cli(const std::vector<std::string>& args, std::string& out, std::string& err) {
  CliOptions o;
  try {
    o = parse_cli(args);
  } catch (const std::invalid_argument& e) {
    err += std::string("depthmot-eval: ") + e.what() + "\n\n" + eval_usage_text();
    return 2;
  }
  if (o.help) {
    out += eval_usage_text();
    return 0;
  }
  try {
    std::vector<SequenceFiles> files;
    if (!o.gt.empty()) {
      files.push_back(sequence_files(o.gt, o.res, o.proto.protocol, o.name, o.seq_length, o.seqinfo, o.ignore));
    } else {
      files = discover_sequences(o.gt_root, o.res_root, o.proto.protocol);
    }
    std::vector<std::string> notes;
    const EvalReport rep = evaluate_sequences(files, o.proto, &notes);
    if (!o.json.empty()) core::io::write_file_atomic(o.json, format_report_json(rep));
    if (!o.csv.empty()) core::io::write_file_atomic(o.csv, format_report_csv(rep));
    if (!o.quiet) {
      for (const std::string& n : notes) err += "depthmot-eval: " + n + "\n";
      if (o.proto.protocol == EvalProtocol::kUavdt)
        for (const SequenceFiles& f : files)
          if (f.ignore_path.empty())
            err += "depthmot-eval: " + f.name + ": no ignore file, no ignore regions\n";
      out += format_report_table(rep);
    }
    return 0;
  } catch (const std::exception& e) {
    err += std::string("depthmot-eval: ") + e.what() + "\n";
    return 1;
  }
}


}  // namespace depthmot::tracker::eval

int main(int argc, char** argv) {
  depthmot::cli::use_batch_heap(512ull << 20);
  std::vector<std::string> args(argv + 1, argv + argc);
  std::string out, err;
  const int rc = depthmot::tracker::eval::run_eval_cli(args, out, err);
  std::fputs(out.c_str(), stdout);
  std::fputs(err.c_str(), stderr);
  return rc;
}
