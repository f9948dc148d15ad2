// File side and command line of depthmot-eval: readers with TrackEval's rules, protocols (MOT preproc,
// VisDrone, UAVDT), SequenceData construction, reports and the CLI. Every input is written by the test
// into a fresh temporary folder.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "fixtures.h"
#include "tracker/eval/protocols.h"
#include "tracker/eval/readers.h"

using namespace depthmot;
using namespace depthmot::tracker::eval;
using Catch::Matchers::Contains;
using Catch::Matchers::EndsWith;
using Catch::Matchers::StartsWith;
namespace fs = std::filesystem;
using depthmot::testing::TempDir;

namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The message of the std::runtime_error thrown by f ("" if none).
template <class F>
std::string error_of(F f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

size_t count_rows(const std::vector<std::vector<EvalRow>>& frames) {
  size_t n = 0;
  for (const auto& f : frames) n += f.size();
  return n;
}

SequenceFiles files_of(const std::string& gt, const std::string& res, int len = 0) {
  static const std::string kName = "s";
  SequenceFiles f;
  f.name = kName;
  f.gt_path = gt;
  f.res_path = res;
  f.seq_length = len;
  return f;
}

}  // namespace

TEST_CASE("eval reader: delimiters, int() truncation, conf rule of MOT gt", "[eval-io]") {
  TempDir d("read");
  // Whitespace file, a frame key written as a float, spaces and a trailing comma in the comma file.
  const std::string gt = d.write("gt.txt",
                                 "1 1 10 10 20 20 1 1 1\n"
                                 "2.0 1 11 10 20 20 0.5 1 1\n"  // int(0.5) = 0 -> not evaluated
                                 "\n"
                                 "2 2 50 50 20 20 -1 1 1\n"  // int(-1) != 0 -> evaluated
                                 "3 3.7 50 50 20 20 1 1 1\n");
  const std::string res =
      d.write("res.txt", "1, 5, 10, 10, 20, 20, 0.9, -1, -1, -1,\n2,5,11,10,20,20,0.1\r\n");
  const EvalFile g = read_mot_gt(gt);
  REQUIRE(g.rows.size() == 4);
  CHECK(g.rows[1].frame == 2);
  CHECK(g.rows[2].line == 4);
  CHECK(g.rows[3].id == 3);
  CHECK(g.max_frame == 3);
  const EvalFile r = read_results(res, true, true);
  REQUIRE(r.rows.size() == 2);
  CHECK(r.rows[0].num_cols == 10);
  CHECK(r.rows[1].num_cols == 7);
  CHECK(r.rows[0].x == 10);
  CHECK(r.rows[1].col_int(8) == -1);  // absent column -> fallback

  const PreparedSequence p = prepare_sequence(files_of(gt, res), {});
  REQUIRE(p.classes.size() == 1);
  CHECK(p.length_source == "last frame");
  CHECK(p.classes[0].seq_length == 3);
  CHECK(count_rows(p.classes[0].gt) == 3);
  CHECK(p.classes[0].gt[1].size() == 1);
  CHECK(p.classes[0].gt[1][0].id == 2);
  CHECK(count_rows(p.classes[0].res) == 2);
}

TEST_CASE("eval reader: every error names the path and the line", "[eval-io]") {
  TempDir d("errors");
  const std::string ok_res = d.write("ok_res.txt", "1,1,0,0,5,5,1\n");
  auto gt_error = [&](const std::string& text) {
    const std::string p = d.write("g.txt", text);
    return error_of([&] { build_sequence_data(prepare_sequence(files_of(p, ok_res, 3), {}).classes.at(0)); });
  };
  const std::string g = (d.path / "g.txt").string();
  CHECK_THAT(gt_error("1,1,0,0,5,5,1,1\n4,1,0,0,5,5,1,1\n"), Contains(g + ":2: frame 4 is outside 1..3"));
  CHECK_THAT(gt_error("0,1,0,0,5,5,1,1\n"), Contains(g + ":1: frame 0 is outside 1..3"));
  // A duplicate is an error even when one of the rows is not evaluated (TrackEval checks the raw rows).
  CHECK_THAT(gt_error("1,1,0,0,5,5,1,1\n1,2,0,0,5,5,1,1\n1,1,9,9,5,5,0,1\n"),
             Contains(g + ":3: id 1 appears twice in frame 1 (first at line 1)"));
  CHECK_THAT(gt_error("1,1,0,0,5,5,1\n"), Contains(g + ":1: expected at least 8 columns"));
  CHECK_THAT(gt_error("1,1,0,0,5,5,1,1\n1,2,0,x,5,5,1,1\n"), Contains(g + ":2: malformed row: column 4"));
  CHECK_THAT(gt_error("1,1,0,0,5,5,1,1\n1,2,0,,5,5,1,1\n"), Contains(g + ":2: malformed row: empty field"));
  CHECK_THAT(gt_error("1,1,0,0,5,5,1,1\n1,2,0,nan,5,5,1,1\n"), Contains(g + ":2: malformed row: column 4"));
  CHECK_THAT(gt_error("1,1,0,0,5,5,1,1\n2,2,0,0,5,5,1,1,1\n1,3,0,0,5,5,1,1,1\n"),
             Contains(g + ":3: malformed row: 9 columns, but line 1 of the same frame 1 has 8"));
  CHECK_THAT(gt_error("1,-4,0,0,5,5,1,1\n"), Contains(g + ":1: negative id -4"));
  CHECK(error_of([&] { read_mot_gt((d.path / "missing.txt").string()); }) ==
        (d.path / "missing.txt").string() + ": cannot open file");

  const std::string ok_gt = d.write("ok_gt.txt", "1,1,0,0,5,5,1,1\n");
  auto res_error = [&](const std::string& text) {
    const std::string p = d.write("r.txt", text);
    return error_of([&] { build_sequence_data(prepare_sequence(files_of(ok_gt, p, 3), {}).classes.at(0)); });
  };
  const std::string r = (d.path / "r.txt").string();
  auto repeat = [](const std::string& s, int n) {
    std::string out;
    for (int i = 0; i < n; ++i) out += s;
    return out;
  };
  CHECK_THAT(res_error("1,1,0,0,5,5\n"), Contains(r + ":1: expected at least 7 columns"));
  CHECK_THAT(res_error("1,1,0,0,5,5,1\n9,1,0,0,5,5,1\n"), Contains(r + ":2: frame 9 is outside 1..3"));
  CHECK_THAT(res_error("2,1,0,0,5,5,1\n2,1,0,0,5,5,1\n"), Contains(r + ":2: id 1 appears twice in frame 2"));
  CHECK_THAT(res_error("1,1,0,0,5,5,1,2\n"), Contains(r + ":1: class column (8) is 2"));
  CHECK(res_error("1,1,0,0,5,5,1,1.9\n2,1,0,0,5,5,1,-1\n").empty());  // int(1.9) = 1 is accepted
  CHECK(res_error("\xEF\xBB\xBF"
                  "1,1,0,0,5,5,1\n")
            .empty());  // a UTF-8 byte-order mark is skipped
  CHECK_THAT(res_error("1,1,0,0,5,5,1" + repeat(",7", 100000) + "\n"),
             Contains(r + ":1: more than 64 columns"));
}

TEST_CASE("eval sequence length: --seq-length, seqinfo.ini, last frame of either file", "[eval-io]") {
  TempDir d("length");
  const std::string gt = d.write("gt.txt", "1,1,0,0,5,5,1,1\n4,1,0,0,5,5,1,1\n");
  const std::string res = d.write("res.txt", "6,1,0,0,5,5,1\n");
  const std::string ini = d.write("seqinfo.ini", "[Sequence]\nname=s\nseqLength=8\n");
  const std::string no_len = d.write("nolen.ini", "[Sequence]\nname=s\n");
  const EvalFile g = read_mot_gt(gt), r = read_results(res, true, true);
  std::string src;
  CHECK(resolve_seq_length(0, "", g, r, &src) == 6);
  CHECK(src == "last frame");
  CHECK(resolve_seq_length(0, ini, g, r, &src) == 8);
  CHECK(src == "seqinfo.ini");
  CHECK(resolve_seq_length(10, ini, g, r, &src) == 10);
  CHECK(src == "--seq-length");
  CHECK(error_of([&] { resolve_seq_length(0, no_len, g, r); }) == no_len + ": no seqLength");
  SequenceFiles f = files_of(gt, res);
  f.seqinfo_path = ini;
  CHECK(prepare_sequence(f, {}).classes[0].gt.size() == 8);
}

TEST_CASE("eval SequenceData: sorted id relabelling, per-frame IoU, counts", "[eval-io]") {
  EvalSequence s;
  s.seq_length = 3;
  s.gt.resize(3);
  s.res.resize(3);
  auto row = [](int frame, long long id, double x, double y, double w, double h) {
    EvalRow r;
    r.frame = frame;
    r.id = id;
    r.x = x;
    r.y = y;
    r.w = w;
    r.h = h;
    return r;
  };
  s.gt[0] = {row(1, 10, 0, 0, 10, 10), row(1, 3, 20, 0, 10, 10)};
  s.gt[2] = {row(3, 7, 0, 0, 10, 10)};
  s.res[0] = {row(1, 100, 0, 0, 10, 5), row(1, 42, 100, 100, 1, 1)};
  s.res[1] = {row(2, 42, 0, 0, 1, 1)};
  const tracker::eval::SequenceData d = build_sequence_data(s);
  CHECK(d.num_timesteps == 3);
  CHECK(d.num_gt_ids == 3);
  CHECK(d.num_tracker_ids == 2);
  CHECK(d.num_gt_dets == 3);
  CHECK(d.num_tracker_dets == 3);
  CHECK(d.gt_ids[0] == std::vector<int>{2, 0});  // 3 -> 0, 7 -> 1, 10 -> 2
  CHECK(d.gt_ids[2] == std::vector<int>{1});
  CHECK(d.tracker_ids[0] == std::vector<int>{1, 0});  // 42 -> 0, 100 -> 1
  CHECK(d.tracker_ids[1] == std::vector<int>{0});
  // Only positive IoUs are stored: gt 10 with tracker 100 (0.5); the 1 x 1 box 42 overlaps nothing.
  REQUIRE(d.similarity[0].size() == 1);
  CHECK(d.similarity[0][0].row == 0);
  CHECK(d.similarity[0][0].col == 0);
  CHECK(d.similarity[0][0].value == Approx(0.5));
  CHECK(d.similarity[1].empty());
  CHECK(d.similarity[2].empty());
}

TEST_CASE("eval --preproc: distractor matches removed, then gt class 1 with conf != 0 kept", "[eval-io]") {
  TempDir d("preproc");
  const std::string gt = d.write("gt.txt",
                                 "1,1,0,0,10,10,1,1,1\n"     // pedestrian
                                 "1,2,100,0,10,10,0,7,1\n"   // static person (distractor), conf 0
                                 "1,3,200,0,10,10,0,1,1\n"   // pedestrian marked conf 0 (not a distractor)
                                 "1,4,300,0,10,10,1,3,1\n"   // car (not a distractor, not evaluated)
                                 "1,5,400,0,10,10,1,12,1\n"  // reflection (distractor)
                                 "2,1,0,0,10,10,1,1,1\n");
  const std::string res = d.write("res.txt",
                                  "1,1,0,0,10,10,1\n"
                                  "1,2,101,0,10,10,1\n"  // IoU 0.818 with the static person -> removed
                                  "1,3,200,0,10,10,1\n"  // on the conf-0 pedestrian -> kept
                                  "1,4,300,0,10,10,1\n"  // on the car -> kept
                                  "1,5,404,0,10,10,1\n"  // IoU 6/14 < 0.5 with the reflection -> kept
                                  "2,2,100,0,10,10,1\n");
  ProtocolOptions opt;
  opt.preproc = true;
  const PreparedSequence p = prepare_sequence(files_of(gt, res), opt);
  const EvalSequence& s = p.classes[0];
  CHECK(p.dropped_by_preproc == 1);
  REQUIRE(s.res[0].size() == 4);
  CHECK(s.res[0][0].id == 1);
  CHECK(s.res[0][1].id == 3);
  CHECK(s.res[0][2].id == 4);
  CHECK(s.res[0][3].id == 5);
  REQUIRE(s.gt[0].size() == 1);
  CHECK(s.gt[0][0].id == 1);
  CHECK(s.res[1].size() == 1);  // no distractor in frame 2

  // Without preproc the class column is ignored: every conf != 0 gt row counts, nothing is removed.
  const PreparedSequence q = prepare_sequence(files_of(gt, res), {});
  CHECK(q.classes[0].gt[0].size() == 3);
  CHECK(q.classes[0].res[0].size() == 5);

  const std::string bad = d.write("bad.txt", "1,1,0,0,10,10,1,14,1\n");
  CHECK_THAT(error_of([&] { prepare_sequence(files_of(bad, res, 2), opt); }),
             Contains(bad + ":1: gt class 14 is not a MOTChallenge class"));
  CHECK_THROWS_AS(
      prepare_sequence(files_of(gt, res), ProtocolOptions{EvalProtocol::kUavdt, true, false, false}),
      std::invalid_argument);
}

TEST_CASE("eval ignore regions: at least half inside the union of the regions is dropped", "[eval-io]") {
  EvalRow region;
  region.w = 100;
  region.h = 100;
  auto box = [](double x, double y, double w, double h) {
    EvalRow r;
    r.x = x;
    r.y = y;
    r.w = w;
    r.h = h;
    return r;
  };
  CHECK(fraction_inside(box(90, 0, 20, 10), {region}) == 0.5);
  CHECK(fraction_inside(box(91, 0, 20, 10), {region}) == Approx(0.45));
  CHECK(fraction_inside(box(10, 10, 5, 5), {region}) == 1.0);
  CHECK(fraction_inside(box(200, 0, 5, 5), {region}) == 0.0);
  CHECK(fraction_inside(box(10, 10, 0, 5), {region}) == 0.0);
  // Overlapping regions are not counted twice; two halves in two regions make a whole.
  CHECK(fraction_inside(box(90, 0, 20, 10), {region, region}) == 0.5);
  EvalRow right = box(100, 0, 100, 100);
  CHECK(fraction_inside(box(90, 0, 20, 10), {region, right}) == 1.0);
  CHECK(fraction_inside(box(95, 0, 10, 10), {box(0, 0, 98, 10), box(96, 0, 4, 10)}) == Approx(0.5));
}

TEST_CASE("eval VisDrone: ignored regions 0 and 11, evaluated classes merged or per class", "[eval-io]") {
  TempDir d("visdrone");
  const std::string gt = d.write("annotations/uav1.txt",
                                 "1,0,0,0,100,100,0,0,0,0\n"    // ignored region
                                 "1,9,300,0,50,50,0,11,0,0\n"   // others: an ignore region too
                                 "1,1,90,0,20,10,1,1,0,0\n"     // half inside -> dropped
                                 "1,2,91,200,20,10,1,4,0,0\n"   // not inside
                                 "1,3,500,0,10,10,1,2,0,0\n"    // people: not evaluated
                                 "1,4,600,0,10,10,0,4,0,0\n"    // score 0: not evaluated
                                 "2,2,91,200,20,10,1,5,0,0\n"   // class change car -> van
                                 "2,5,700,0,10,10,1,9,0,0\n");  // bus
  const std::string res = d.write("res/uav1.txt",
                                  "1,1,91,0,20,10,0.9,1,-1,-1\n"    // 0.45 inside -> kept
                                  "1,2,310,10,20,20,0.9,4,-1,-1\n"  // inside "others" -> dropped
                                  "1,3,91,200,20,10,0.9,4,-1,-1\n"
                                  "1,4,500,0,10,10,0.9,2,-1,-1\n"  // people: dropped
                                  "2,3,91,200,20,10,0.9,5,-1,-1\n"
                                  "2,6,700,0,10,10,0.9,-1,-1,-1\n"  // unknown class: kept (agnostic)
                                  "3,7,0,0,10,10,0.9,4,-1,-1\n");   // after the last gt frame: dropped
  ProtocolOptions opt;
  opt.protocol = EvalProtocol::kVisDrone;
  const PreparedSequence p = prepare_sequence(files_of(gt, res), opt);
  REQUIRE(p.classes.size() == 1);
  CHECK(p.class_names[0] == "all");
  const EvalSequence& s = p.classes[0];
  CHECK(s.seq_length == 2);
  CHECK(p.length_source == "last gt frame");
  CHECK(p.dropped_after_end == 1);
  CHECK(p.dropped_in_ignore_gt == 1);
  CHECK(p.dropped_in_ignore_res == 1);
  REQUIRE(s.gt[0].size() == 1);
  CHECK(s.gt[0][0].id == 2);
  CHECK(s.gt[1].size() == 2);
  REQUIRE(s.res[0].size() == 2);
  CHECK(s.res[0][0].id == 1);
  CHECK(s.res[0][1].id == 3);
  CHECK(s.res[1].size() == 2);

  opt.per_class = true;
  const std::string res_cls = d.write("res/uav1_cls.txt",
                                      "1,3,91,200,20,10,0.9,4,-1,-1\n"
                                      "2,3,91,200,20,10,0.9,5,-1,-1\n"   // same id, other class
                                      "2,3,700,0,10,10,0.9,9,-1,-1\n");  // same id again, bus
  const PreparedSequence c = prepare_sequence(files_of(gt, res_cls), opt);
  REQUIRE(c.classes.size() == 5);
  CHECK(c.class_names == std::vector<std::string>{"pedestrian", "car", "van", "truck", "bus"});
  CHECK(count_rows(c.classes[0].gt) == 0);  // the pedestrian was in the ignored region
  CHECK(count_rows(c.classes[1].gt) == 1);
  CHECK(count_rows(c.classes[2].gt) == 1);
  CHECK(count_rows(c.classes[4].gt) == 1);
  CHECK(count_rows(c.classes[1].res) == 1);
  CHECK(count_rows(c.classes[4].res) == 1);
  // The same id in two classes of one frame is fine per class but not when merged.
  opt.per_class = false;
  CHECK_THAT(error_of([&] { prepare_sequence(files_of(gt, res_cls), opt); }),
             Contains(res_cls + ":3: id 3 appears twice in frame 2"));
  opt.per_class = true;
  CHECK_THAT(error_of([&] { prepare_sequence(files_of(gt, res), opt); }),
             Contains(res + ":6: per-class evaluation needs the category"));

  // Per-class evaluation and TrackEval's class combinations.
  const EvalReport rep = evaluate_sequences({files_of(gt, res_cls)}, opt);
  REQUIRE(rep.blocks.size() == 5);
  REQUIRE(rep.class_combined.size() == 2);
  const auto& cls_av = rep.class_combined[0].second;
  const auto& det_av = rep.class_combined[1].second;
  CHECK(rep.class_combined[0].first == "cls_comb_cls_av");
  CHECK(cls_av.clear.tp == det_av.clear.tp);
  CHECK(det_av.clear.tp == 3);
  double mota_mean = 0;
  for (const auto& b : rep.blocks) mota_mean += b.rows.back().second.clear.mota / 5;
  CHECK(cls_av.clear.mota == Approx(mota_mean));
  // Pedestrian has neither gt nor results and counts as 0 in the class average (TrackEval's default).
  CHECK(rep.blocks[0].rows.back().second.identity.idf1 == 0);
  CHECK(cls_av.identity.idf1 == Approx(0.6));  // (1 + 1 + 1 + 0 + 0) / 5
  CHECK(det_av.identity.idf1 == 1.0);
  const std::string j = format_report_json(rep);
  CHECK_THAT(j, Contains("\"truck\": {\n    \"s\": {"));
  CHECK_THAT(j, Contains("\"cls_comb_cls_av\": {\n    \"COMBINED\": {\n      \"HOTA\": "));
  CHECK_THAT(j, Contains("\"cls_comb_det_av\": {"));
  const std::string csv = format_report_csv(rep);
  CHECK(csv.substr(0, 15) == "class,seq,HOTA,");
  CHECK_THAT(csv, Contains("\nbus,COMBINED,"));
  CHECK_THAT(csv, Contains("\ncls_comb_det_av,COMBINED,"));
  CHECK(std::count(csv.begin(), csv.end(), '\n') == 1 + 5 * 2 + 2);
}

TEST_CASE("eval UAVDT: gt_whole keeps every row, gt_ignore regions drop gt and results", "[eval-io]") {
  TempDir d("uavdt");
  const std::string gt = d.write("GT/M0101_gt_whole.txt",
                                 "1,1,0,0,10,10,1,1,1\n"
                                 "1,2,200,200,10,10,2,1,2\n"  // inside the ignore region
                                 "2,1,1,0,10,10,3,1,1\n");
  const std::string ign = d.write("GT/M0101_gt_ignore.txt", "1,-1,190,190,40,40,-1,-1,-1\n");
  const std::string mot_gt = d.write("GT/M0101_gt.txt", "1,1,0,0,10,10,1,-1,-1\n1,2,50,0,10,10,0,-1,-1\n");
  const std::string res = d.write("res/M0101.txt",
                                  "1,1,0,0,10,10,0.9,3,-1,-1\n"
                                  "1,2,195,195,10,10,0.8,-1,-1,-1\n"  // inside -> dropped
                                  "2,1,1,0,10,10,0.9,-1,-1,-1\n");
  ProtocolOptions opt;
  opt.protocol = EvalProtocol::kUavdt;
  SequenceFiles f = files_of(gt, res);
  f.ignore_path = ign;
  const PreparedSequence p = prepare_sequence(f, opt);
  CHECK(p.class_names[0] == "car");
  CHECK(count_rows(p.classes[0].gt) == 2);
  CHECK(count_rows(p.classes[0].res) == 2);
  CHECK(p.dropped_in_ignore_gt == 1);
  CHECK(p.dropped_in_ignore_res == 1);
  // The MOT gt layout uses column 7 as the score.
  const PreparedSequence m = prepare_sequence(files_of(mot_gt, res), opt);
  CHECK(count_rows(m.classes[0].gt) == 1);
  CHECK(count_rows(m.classes[0].res) == 3);

  const auto seqs =
      discover_sequences((d.path / "GT").string(), (d.path / "res").string(), EvalProtocol::kUavdt);
  REQUIRE(seqs.size() == 1);
  CHECK(seqs[0].name == "M0101");
  CHECK(seqs[0].gt_path == gt);
  CHECK(seqs[0].ignore_path == ign);
}

// depthmot-eval itself, run as a process: its exit status, and what it printed to stdout / stderr.
static int run_eval_cli(const std::vector<std::string>& args, std::string& out, std::string& err) {
  const depthmot::testing::ToolRun r = depthmot::testing::run_tool("depthmot-eval", args);
  out += r.out;
  err += r.err;
  return r.exit_code;
}

TEST_CASE("depthmot-eval CLI on a MOTChallenge layout: table, --json, --csv, exit codes", "[eval-io]") {
  TempDir d("cli");
  d.write("gt/seqA/gt/gt.txt",
          "1,1,10,10,20,20,1,1,1\n1,2,50,50,20,20,1,1,1\n2,1,11,10,20,20,1,1,1\n2,2,51,50,20,20,0,1,1\n"
          "3,1,12,10,20,20,1,1,1\n");
  d.write("gt/seqA/seqinfo.ini", "[Sequence]\nname=seqA\nseqLength=4\n");
  d.write("gt/seqB/gt/gt.txt", "1,3,0,0,10,10,1,1,1\n2,3,0,0,10,10,1,1,1\n");
  d.write("gt/seqB/seqinfo.ini", "[Sequence]\nname=seqB\nseqLength=2\n");
  d.write("res/seqA.txt",
          "1,5,10,10,20,20,0.9,-1,-1,-1\n2,5,11,11,20,20,0.9,-1,-1,-1\n3,6,12,10,20,20,0.9,-1,-1,-1\n"
          "4,7,0,0,5,5,0.9,-1,-1,-1\n");
  d.write("res/seqB.txt", "1,1,0,0,10,10,1,-1,-1,-1\n2,1,0,0,10,10,1,-1,-1,-1\n");
  const std::string json = (d.path / "out" / "m.json").string(), csv = (d.path / "out" / "m.csv").string();
  std::string out, err;
  const int rc = run_eval_cli({"--gt-root", (d.path / "gt").string(), "--res-root", (d.path / "res").string(),
                               "--json", json, "--csv", csv},
                              out, err);
  INFO(err);
  REQUIRE(rc == 0);
  CHECK_THAT(out, Contains("HOTA: pedestrian"));
  CHECK_THAT(out, Contains("COMBINED"));
  CHECK_THAT(out, Contains("seqA             56.337    "));  // percent, 3 decimals
  CHECK_THAT(err, Contains("seqA: 4 frames (seqinfo.ini)"));

  const std::string j = read_text(json);
  for (const char* key : {"\"seqA\": {", "\"seqB\": {", "\"COMBINED\": {"}) CHECK_THAT(j, Contains(key));
  for (const std::string& f : report_fields()) {
    const std::regex re("\"" + f + "\": (-?[0-9.e+-]+)");
    auto it = std::sregex_iterator(j.begin(), j.end(), re);
    REQUIRE(std::distance(it, std::sregex_iterator()) == 3);  // seqA, seqB, COMBINED
    for (; it != std::sregex_iterator(); ++it) {
      const std::string v = (*it)[1];
      if (is_count_field(f))
        CHECK(v.find_first_of(".e") == std::string::npos);
      else
        CHECK(std::stod(v) <= 1.0);
    }
  }
  // Values of the hand case (TrackEval numbers: seqA 3 TP, 1 FN, 1 FP, 1 IDSW; seqB perfect).
  CHECK_THAT(j, Contains("\"CLR_TP\": 5"));
  CHECK_THAT(j, Contains("\"IDSW\": 1"));
  CHECK_THAT(j, Contains("\"MOTA\": 1,"));
  // seqA as TrackEval 12c8791 reports it for the same files (run through its MotChallenge2DBox).
  CHECK_THAT(j, Contains("\"HOTA\": 0.56337419092865404"));
  CHECK_THAT(j, Contains("\"AssA\": 0.54166666666666652"));

  const std::string c = read_text(csv);
  CHECK(c.substr(0, c.find('\n')) ==
        "seq,HOTA,DetA,AssA,DetRe,DetPr,AssRe,AssPr,LocA,MOTA,MOTP,MODA,CLR_TP,CLR_FN,CLR_FP,IDSW,MT,PT,ML,"
        "Frag,IDF1,IDR,IDP,IDTP,IDFN,IDFP");
  CHECK(std::count(c.begin(), c.end(), '\n') == 4);
  CHECK_THAT(c, Contains("\nseqB,1,1,1,1,1,1,1,1,1,1,1,2,0,0,0,1,0,0,0,1,1,1,2,0,0\n"));

  // Single-sequence mode with an explicit length, and the errors.
  out.clear();
  err.clear();
  CHECK(run_eval_cli({"--gt", (d.path / "gt/seqB/gt/gt.txt").string(), "--res",
                      (d.path / "res/seqB.txt").string(), "--seq-length", "3", "--quiet"},
                     out, err) == 0);
  CHECK(out.empty());
  err.clear();
  CHECK(run_eval_cli({"--gt", (d.path / "nope.txt").string(), "--res", (d.path / "res/seqB.txt").string()},
                     out, err) == 2);  // a missing input is a usage error, found before any work
  CHECK_THAT(err, Contains("depthmot-eval: --gt: no such file '" + (d.path / "nope.txt").string() + "'"));
  err.clear();
  CHECK(run_eval_cli({"--gt", (d.path / "gt/seqA/gt/gt.txt").string(), "--res",
                      (d.path / "res/seqA.txt").string(), "--seq-length", "3"},
                     out, err) == 1);
  CHECK_THAT(err, Contains("seqA.txt:4: frame 4 is outside 1..3"));
  const std::string g = (d.path / "gt/seqB/gt/gt.txt").string(), r = (d.path / "res/seqB.txt").string();
  const std::string root = (d.path / "gt").string(), res_root = (d.path / "res").string();
  const std::vector<std::pair<std::vector<std::string>, std::string>> usage_errors = {
      {{"--bogus"}, "unknown option '--bogus'"},
      {{"--gt", g}, "expected both --gt and --res"},
      {{"--gt", g, "--res", r, "--gt-root", root, "--res-root", res_root},
       "expected either --gt/--res or --gt-root/--res-root"},
      {{"--gt", g, "--res", r, "--per-class"}, "expected --per-class only with --protocol visdrone"},
      {{"--gt", g, "--res", r, "--protocol", "visdrone", "--preproc"},
       "expected --preproc only with --protocol mot"},
      {{"--gt", g, "--res", r, "--protocol", "kitti"},
       "--protocol: expected one of mot, visdrone, uavdt, got 'kitti'"},
      {{"--gt", g, "--res", r, "--seq-length", "0"},
       "--seq-length: expected an integer in [1, 10000000], got '0'"}};
  for (const auto& [bad, message] : usage_errors) {
    err.clear();
    CHECK(run_eval_cli(bad, out, err) == 2);
    CHECK(err == "depthmot-eval: " + message + "\nTry 'depthmot-eval --help'.\n");
  }
  out.clear();
  CHECK(run_eval_cli({"--help"}, out, err) == 0);
  CHECK_THAT(out, Contains("--protocol {mot,visdrone,uavdt}"));
  CHECK_THAT(out, Contains("Exit status: 0 success, 1 bad data or a failed run, 2 usage error"));
}
