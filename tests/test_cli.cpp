// The command-line layer of every binary (apps/cli/cli.h): value types and their bounds, the error
// messages, the generated help, config files, to_json, the exit codes of cli::run and the version string.

#include <catch2/catch.hpp>

#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <new>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "apps/cli/cli.h"
#include "apps/cli/signals.h"
#include "tests/fixtures.h"

namespace cli = depthmot::cli;
using depthmot::testing::TempDir;
using Args = std::vector<std::string>;

namespace {

// The UsageError message parse() throws, or "(no error)".
std::string error_of(cli::Parser& p, const Args& args) {
  try {
    p.parse(args);
  } catch (const cli::UsageError& e) {
    return e.what();
  }
  return "(no error)";
}

template <class T>
T parsed(const std::string& value, const std::function<void(cli::Option&)>& modify = {}) {
  T v{};
  cli::Parser p("demo", "");
  cli::Option& o = p.option("--v", v, "X", "");
  if (modify) modify(o);
  p.parse({"--v", value});
  return v;
}

template <class T>
std::string rejection(const std::string& value, const std::function<void(cli::Option&)>& modify = {}) {
  T v{};
  cli::Parser p("demo", "");
  cli::Option& o = p.option("--v", v, "X", "");
  if (modify) modify(o);
  return error_of(p, {"--v", value});
}

enum class Tracker { kByteTrack, kDepthMot, kSort };

// The options of a small tracking binary, as the help test and the config tests use them.
struct Demo {
  std::string input;
  int threads = 4;
  double thresh = 0.5, frame_rate = -1;
  bool quiet = false, per_class = false;
  Tracker tracker = Tracker::kSort;
  cli::Size size{1088, 608};
  std::vector<int> classes;
  int letterbox = -1;
  std::string out;
  cli::Parser p{"demo", "[INPUT] [options]", "Tracks objects."};

  Demo() {
    p.positional("INPUT", input, "a video or an image folder");
    p.option("--threads", threads, "N", "OpenMP threads").range(1, 256).alias("-j");
    p.group("tracker");
    p.choice("--tracker", tracker,
             {{"bytetrack", Tracker::kByteTrack}, {"depthmot", Tracker::kDepthMot}, {"sort", Tracker::kSort}},
             "the association");
    p.option("--track-thresh", thresh, "T", "high-score threshold").range(0, 1);
    p.option("--frame-rate", frame_rate, "F", "frames per second")
        .greater_than(0)
        .default_text("the video's");
    p.option("--input-size", size, "WxH", "network input").multiple_of(32);
    p.option("--classes", classes, "all|LIST", "one tracker per class; LIST keeps those classes")
        .min(0)
        .empty_as("all")
        .on_set([this] { per_class = true; })
        .no_default();
    p.flag("--letterbox", letterbox, 1, "FairMOT's letterbox").default_text("the architecture's");
    p.flag("--plain-resize", letterbox, 0, "DepthMOT's plain resize");
    p.group("output");
    p.option("--out", out, "FILE", "results").default_text("stdout");
    p.flag("--quiet", quiet, "no progress bar");
    p.epilog("See docs/tracking.md.");
    p.allow_config();
  }
};

}  // namespace

TEST_CASE("cli: integers are decimal and within the declared range and the variable's type", "[cli]") {
  auto threads = [](cli::Option& o) { o.range(1, 256); };
  CHECK(parsed<int>("4", threads) == 4);
  CHECK(parsed<int>("256", threads) == 256);
  CHECK(parsed<int>("-12") == -12);
  CHECK(parsed<int>("007") == 7);
  CHECK(rejection<int>("0", threads) == "--v: expected an integer in [1, 256], got '0'");
  CHECK(rejection<int>("257", threads) == "--v: expected an integer in [1, 256], got '257'");
  for (const char* bad : {"0x10", "1.5", "12abc", "", "+5", " 5", "5 ", "1e3", "-"})
    CHECK(rejection<int>(bad, threads) ==
          "--v: expected an integer in [1, 256], got '" + std::string(bad) + "'");
  CHECK(rejection<int>("99999999999999999999") == "--v: expected an integer, got '99999999999999999999'");
  // Outside the type: the message names the type's limit.
  CHECK(rejection<int>("3000000000") == "--v: expected an integer <= 2147483647, got '3000000000'");
  CHECK(rejection<int>("3000000000", [](cli::Option& o) { o.min(0); }) ==
        "--v: expected an integer in [0, 2147483647], got '3000000000'");
  CHECK(rejection<unsigned>("-1") == "--v: expected an integer >= 0, got '-1'");
  CHECK(parsed<int64_t>("3000000000") == 3000000000);
  CHECK(rejection<int>("-1", [](cli::Option& o) { o.greater_than(0); }) ==
        "--v: expected an integer >= 1, got '-1'");
  CHECK(rejection<int>("7", [](cli::Option& o) { o.max(5); }) == "--v: expected an integer <= 5, got '7'");
  // Bounds beyond 2^53 compare exactly.
  auto seed = [](cli::Option& o) { o.range(0, double(1ll << 62)); };
  CHECK(parsed<uint64_t>("4611686018427387904", seed) == (uint64_t(1) << 62));
  CHECK(rejection<uint64_t>("4611686018427387905", seed) ==
        "--v: expected an integer in [0, 4611686018427387904], got '4611686018427387905'");
}

TEST_CASE("cli: numbers go through from_chars, finite, subnormals as strtod gives them", "[cli]") {
  CHECK(parsed<double>("0.25") == 0.25);
  CHECK(parsed<double>("-1e3") == -1000);
  CHECK(parsed<double>(".5") == 0.5);
  CHECK(parsed<double>("1e-320") == std::strtod("1e-320", nullptr));
  CHECK(parsed<double>("1e-320") > 0);
  CHECK(parsed<double>("2.4e-324") == std::strtod("2.4e-324", nullptr));
  CHECK(parsed<double>("1e-400") == 0);
  for (const char* bad :
       {"nan", "inf", "-inf", "infinity", "0x1p3", "1e400", "-1e400", "1e", "", "+1", "1.5x", " 1"})
    CHECK(rejection<double>(bad) == "--v: expected a number, got '" + std::string(bad) + "'");
  CHECK(rejection<double>("1.5", [](cli::Option& o) { o.range(0, 1); }) ==
        "--v: expected a number in [0, 1], got '1.5'");
  auto fps = [](cli::Option& o) { o.greater_than(0); };
  CHECK(rejection<double>("0", fps) == "--v: expected a number > 0, got '0'");
  CHECK(parsed<double>("1e-300", fps) == 1e-300);
  CHECK(rejection<double>("0", [](cli::Option& o) { o.greater_than(0).max(1000); }) ==
        "--v: expected a number in (0, 1000], got '0'");
  CHECK(rejection<double>("-0.5", [](cli::Option& o) { o.min(0); }) ==
        "--v: expected a number >= 0, got '-0.5'");
}

TEST_CASE("cli: strings, and paths that must exist", "[cli]") {
  TempDir dir("cli_paths");
  const std::string file = dir.write("w.pth", "x"), missing = dir.file("none.pth");
  CHECK(parsed<std::string>("a b,c") == "a b,c");
  CHECK(parsed<std::string>("") == "");
  auto as_file = [](cli::Option& o) { o.must_exist(cli::PathKind::kFile); };
  CHECK(parsed<std::string>(file, as_file) == file);
  CHECK(rejection<std::string>(missing, as_file) == "--v: no such file '" + missing + "'");
  CHECK(rejection<std::string>(dir.path.string(), as_file) ==
        "--v: '" + dir.path.string() + "' is a directory, expected a file");
  auto as_dir = [](cli::Option& o) { o.must_exist(cli::PathKind::kDirectory); };
  CHECK(parsed<std::string>(dir.path.string(), as_dir) == dir.path.string());
  CHECK(rejection<std::string>(file, as_dir) == "--v: '" + file + "' is a file, expected a directory");
  auto any = [](cli::Option& o) { o.must_exist(); };
  CHECK(parsed<std::string>(file, any) == file);
  CHECK(rejection<std::string>(missing, any) == "--v: no such file or directory '" + missing + "'");
  CHECK(rejection<std::string>("", as_file) == "--v: no such file ''");

  // An unset path is null in to_json(), which a config file reads back as "not given".
  std::string weights, detections;
  cli::Parser p("demo", "");
  p.option("--weights", weights, "CKPT", "").must_exist(cli::PathKind::kFile);
  p.option("--detections", detections, "FILE", "").must_exist(cli::PathKind::kFile);
  p.allow_config();
  p.parse({"--detections", file});
  const std::string json = p.to_json();
  CHECK(json == "{\n  \"weights\": null,\n  \"detections\": \"" + file + "\"\n}\n");
  std::string weights2, detections2;
  cli::Parser q("demo", "");
  q.option("--weights", weights2, "CKPT", "").must_exist(cli::PathKind::kFile);
  q.option("--detections", detections2, "FILE", "").must_exist(cli::PathKind::kFile);
  q.allow_config();
  q.parse({"--config", dir.write("resolved.json", json)});
  CHECK(weights2.empty());
  CHECK(detections2 == file);
}

TEST_CASE("cli: outputs may not be, or fill a folder holding, an input of the run", "[cli]") {
  namespace fs = std::filesystem;
  TempDir d("cli_outputs");
  const std::string det = d.write("det.txt", "1,-1,1,1,2,2,0.9\n");
  const std::string seq = d.file("seq");
  fs::create_directories(seq);
  fs::create_hard_link(det, d.file("hard.txt"));
  fs::create_symlink(det, d.file("soft.txt"));
  auto parser = [&](cli::Parser& p, std::string& in, std::string& input, std::string& out, std::string& aux,
                    std::string& render) {
    p.positional("INPUT", input, "").must_exist();
    p.option("--detections", in, "FILE", "").must_exist(cli::PathKind::kFile);
    p.option("--out", out, "FILE", "").writes();
    p.option("--json-lines", aux, "FILE", "").writes();
    p.option("--render", render, "OUT", "").writes([](const std::string& v) {
      return v.ends_with(".mp4") ? cli::PathKind::kFile : cli::PathKind::kDirectory;
    });
  };
  auto error = [&](const Args& args) {
    cli::Parser p("t", "");
    std::string in, input, out, aux, render;
    parser(p, in, input, out, aux, render);
    return error_of(p, args);
  };
  CHECK(error({"--detections", det, "--out", det}) == "--out '" + det + "' is also --detections '" + det +
                                                          "': writing it would destroy an input of this run");
  CHECK(error({"--detections", det, "--out", d.file("./det.txt")}).find("is also --detections") !=
        std::string::npos);
  CHECK(error({"--detections", det, "--out", d.file("hard.txt")}).find("is also --detections") !=
        std::string::npos);
  CHECK(error({"--detections", det, "--out", d.file("soft.txt")}).find("is also --detections") !=
        std::string::npos);
  CHECK(error({"--detections", det, "--out", d.file("o.txt"), "--json-lines", d.file("o.txt")}) ==
        "--json-lines '" + d.file("o.txt") + "' and --out '" + d.file("o.txt") +
            "' are one path: one output would overwrite the other");
  // A folder output inside an input folder, or holding an input; file outputs may sit in an input folder.
  CHECK(error({seq, "--render", seq + "/img1"}) ==
        "--render '" + seq + "/img1' lies inside the input folder INPUT '" + seq +
            "': filling it would change an input of this run; choose a folder outside it");
  CHECK(error({seq, "--render", seq}).find("is also INPUT") != std::string::npos);
  CHECK(error({"--detections", det, "--render", d.path.string()}) ==
        "--render '" + d.path.string() + "' holds the input --detections '" + det +
            "': filling that folder could overwrite it; choose another folder");
  CHECK(error({"--render", d.file("r"), "--out", d.file("r/o.txt")}).find("are one path") !=
        std::string::npos);
  CHECK(error({seq, "--detections", det, "--out", seq + "/res.txt", "--render", seq + "/video.mp4"}) ==
        "(no error)");
  CHECK(error({seq, "--detections", det, "--out", d.file("res.txt"), "--render", d.file("frames")}) ==
        "(no error)");
  // An input the outputs may update (resume from the run folder).
  cli::Parser p("t", "");
  std::string run, resume;
  p.option("--out", run, "DIR", "").writes(cli::PathKind::kDirectory);
  p.option("--resume", resume, "DIR", "").must_exist(cli::PathKind::kDirectory).updated_by_outputs();
  CHECK(error_of(p, {"--out", seq, "--resume", seq}) == "(no error)");
  cli::Parser q("t", "");
  std::string n = "";
  CHECK_THROWS_AS(q.flag("--x", n, "x", "").writes(), std::logic_error);
}

TEST_CASE("cli: sizes WxH, into cli::Size or two integers, with multiples and ranges", "[cli]") {
  CHECK(parsed<cli::Size>("576x320") == cli::Size{576, 320});
  for (const char* bad :
       {"96", "x8", "8x", "-8x8", "8x-8", "8X8", "8x8x8", "0x8", "8x0", "8.5x8", " 8x8", "+8x8"})
    CHECK(rejection<cli::Size>(bad) == "--v: expected WxH, got '" + std::string(bad) + "'");
  CHECK(rejection<cli::Size>("65x33", [](cli::Option& o) { o.multiple_of(32); }) ==
        "--v: expected WxH with multiples of 32, got '65x33'");
  CHECK(rejection<cli::Size>("4x8", [](cli::Option& o) { o.range(8, 16384); }) ==
        "--v: expected WxH with sides in [8, 16384], got '4x8'");
  CHECK(rejection<cli::Size>("8192x64", [](cli::Option& o) { o.multiple_of(32).range(32, 4096); }) ==
        "--v: expected WxH with multiples of 32 in [32, 4096], got '8192x64'");

  int w = 1088, h = 608;
  cli::Parser p("demo", "");
  p.size("--input-size", w, h, "WxH", "network input").multiple_of(32);
  p.parse({"--input-size", "576x320"});
  CHECK((w == 576 && h == 320));
  cli::Parser q("demo", "");
  q.size("--input-size", w, h, "WxH", "");
  CHECK(error_of(q, {"--input-size", "3000000000x8"}) ==
        "--input-size: expected WxH with sides <= 2147483647, got '3000000000x8'");
}

TEST_CASE("cli: choices map names to values", "[cli]") {
  Tracker t = Tracker::kByteTrack;
  std::string format = "mot";
  cli::Parser p("demo", "");
  p.choice("--tracker", t,
           {{"bytetrack", Tracker::kByteTrack}, {"depthmot", Tracker::kDepthMot}, {"sort", Tracker::kSort}},
           "");
  p.choice("--format", format, {"mot", "visdrone"}, "");
  CHECK(error_of(p, {"--tracker", "x"}) == "--tracker: expected one of bytetrack, depthmot, sort, got 'x'");
  CHECK(error_of(p, {"--format", "MOT"}) == "--format: expected one of mot, visdrone, got 'MOT'");
  cli::Parser q("demo", "");
  q.choice("--tracker", t,
           {{"bytetrack", Tracker::kByteTrack}, {"depthmot", Tracker::kDepthMot}, {"sort", Tracker::kSort}},
           "");
  q.choice("--format", format, {"mot", "visdrone"}, "");
  q.parse({"--tracker", "depthmot", "--format=visdrone"});
  CHECK(t == Tracker::kDepthMot);
  CHECK(format == "visdrone");
}

TEST_CASE("cli: flags store a constant, several flags may share a variable, the last one wins", "[cli]") {
  bool quiet = false, kf_quirk = true;
  int letterbox = -1;
  cli::Parser p("demo", "");
  p.flag("--quiet", quiet, "");
  p.flag("--no-kf-quirk", kf_quirk, false, "");
  p.flag("--letterbox", letterbox, 1, "");
  p.flag("--plain-resize", letterbox, 0, "");
  p.parse({"--quiet", "--no-kf-quirk", "--plain-resize", "--letterbox"});
  CHECK(quiet);
  CHECK_FALSE(kf_quirk);
  CHECK(letterbox == 1);
  CHECK(error_of(p, {"--quiet=1"}) == "--quiet: expected no value, got '1'");
}

TEST_CASE("cli: comma-separated lists with element bounds, and a word for the empty list", "[cli]") {
  CHECK(parsed<std::vector<int>>("0,3,7") == std::vector<int>{0, 3, 7});
  CHECK(parsed<std::vector<int>>("5") == std::vector<int>{5});
  CHECK(parsed<std::vector<int>>("").empty());
  CHECK(parsed<std::vector<double>>("0.5,1e-3") == std::vector<double>{0.5, 1e-3});
  CHECK(parsed<std::vector<std::string>>("a,,b") == std::vector<std::string>{"a", "", "b"});
  CHECK(parsed<std::vector<cli::Size>>("8x8,16x4") == std::vector<cli::Size>{{8, 8}, {16, 4}});
  auto classes = [](cli::Option& o) { o.min(0); };
  CHECK(rejection<std::vector<int>>("1,,2", classes) ==
        "--v: expected a comma-separated list of integers >= 0, got '1,,2'");
  CHECK(rejection<std::vector<int>>("1,-2", classes) ==
        "--v: expected a comma-separated list of integers >= 0, got '1,-2'");
  CHECK(rejection<std::vector<double>>("0.5,x") ==
        "--v: expected a comma-separated list of numbers, got '0.5,x'");
  CHECK(rejection<std::vector<int>>("all") == "--v: expected a comma-separated list of integers, got 'all'");

  // "--classes all|LIST" as depthmot-track has it: per_class set by the action, "all" the empty list.
  std::vector<int> list = {9};
  bool per_class = false;
  cli::Parser p("demo", "");
  p.option("--classes", list, "all|LIST", "").min(0).empty_as("all").on_set([&] { per_class = true; });
  CHECK_FALSE(p.given("--classes"));
  p.parse({"--classes", "2,1", "--classes", "all"});
  CHECK(list.empty());
  CHECK(per_class);
  CHECK(p.given("--classes"));
}

TEST_CASE("cli: --name=value, --name value, last wins, '--' ends the options", "[cli]") {
  std::string out, input;
  int n = 0;
  cli::Parser p("demo", "");
  p.option("--out", out, "FILE", "");
  p.option("--n", n, "N", "").alias("-n");
  p.positional("INPUT", input, "");
  p.parse({"--out=a=b", "--n", "-3", "-n", "4", "--", "--n"});
  CHECK(out == "a=b");
  CHECK(n == 4);
  CHECK(input == "--n");
  CHECK(p.given("-n"));

  cli::Parser q("demo", "");
  q.option("--out", out, "FILE", "");
  q.option("--n", n, "N", "");
  q.parse({"--out=--weird", "--out", "-"});
  CHECK(out == "-");
  bool quiet = false;
  cli::Parser r("demo", "");
  r.option("--out", out, "FILE", "");
  r.flag("--quiet", quiet, "");
  CHECK(error_of(r, {"--out"}) == "--out: expected a value");
  CHECK(error_of(r, {"--out", "--quiet"}) == "--out: expected a value");
}

TEST_CASE("cli: unknown options are named with the nearest declared one", "[cli]") {
  int foo = 0, threads = 0;
  bool quiet = false;
  cli::Parser p("demo", "");
  p.option("--foo", foo, "N", "");
  p.option("--threads", threads, "N", "");
  p.flag("--quiet", quiet, "");
  CHECK(error_of(p, {"--fo"}) == "unknown option '--fo' (did you mean '--foo'?)");
  CHECK(error_of(p, {"--thraeds=2"}) == "unknown option '--thraeds' (did you mean '--threads'?)");
  CHECK(error_of(p, {"--versoin"}) == "unknown option '--versoin' (did you mean '--version'?)");
  CHECK(error_of(p, {"--completely-else"}) == "unknown option '--completely-else'");
  CHECK(error_of(p, {"-x"}) == "unknown option '-x'");
  CHECK(error_of(p, {"--config", "c.json"}) == "unknown option '--config'");
  CHECK(error_of(p, {"stray"}) == "unexpected argument 'stray'");
}

TEST_CASE("cli: positional arguments fill in order, optional or required, at most their count", "[cli]") {
  std::string input, out;
  cli::Parser p("demo", "");
  p.positional("INPUT", input, "");
  p.option("--out", out, "FILE", "").required();
  CHECK(error_of(p, {"a", "--out", "o", "b"}) == "more than one INPUT given ('a' and 'b')");
  CHECK(error_of(p, {"a"}) == "missing --out FILE");

  std::string ckpt;
  std::vector<std::string> files;
  cli::Parser q("demo", "");
  q.positional("CKPT", ckpt, "").required();
  q.positional("FILE", files, "").max_count(2);
  CHECK(error_of(q, {}) == "missing CKPT");
  CHECK(error_of(q, {"c", "x", "y", "z"}) == "more than 2 FILE given ('z')");
  cli::Parser r("demo", "");
  r.positional("CKPT", ckpt, "").required();
  r.positional("FILE", files, "").max_count(2);
  r.parse({"c", "x", "--", "-y"});
  CHECK(ckpt == "c");
  CHECK(files == Args{"x", "-y"});
}

TEST_CASE("cli: declaration mistakes are logic errors", "[cli]") {
  int n = 0;
  std::string s;
  std::vector<std::string> rest;
  cli::Parser p("demo", "");
  p.option("--n", n, "N", "").alias("-n");
  CHECK_THROWS_AS(p.option("--n", n, "N", ""), std::logic_error);
  CHECK_THROWS_AS(p.option("-m", n, "N", ""), std::logic_error);
  CHECK_THROWS_AS(p.option("--help", n, "N", ""), std::logic_error);
  CHECK_THROWS_AS(p.option("--s", s, "S", "").range(0, 1), std::logic_error);
  CHECK_THROWS_AS(p.option("--t", n, "N", "").alias("-n"), std::logic_error);
  CHECK_THROWS_AS(p.option("--u", n, "N", "").must_exist(), std::logic_error);
  p.positional("REST", rest, "");
  CHECK_THROWS_AS(p.positional("MORE", s, ""), std::logic_error);
  CHECK_THROWS_AS(p.given("--nothing"), std::logic_error);
}

TEST_CASE("cli: help lists the groups in order with aligned, wrapped entries and the exit status", "[cli]") {
  Demo d;
  CHECK(d.p.help() ==
        "usage: demo [INPUT] [options]\n"
        "\n"
        "Tracks objects.\n"
        "\n"
        "arguments:\n"
        "  INPUT               a video or an image folder\n"
        "\n"
        "options:\n"
        "  -j, --threads N     OpenMP threads (default: 4)\n"
        "\n"
        "tracker:\n"
        "  --tracker {bytetrack,depthmot,sort}\n"
        "                      the association (default: sort)\n"
        "  --track-thresh T    high-score threshold (default: 0.5)\n"
        "  --frame-rate F      frames per second (default: the video's)\n"
        "  --input-size WxH    network input (default: 1088x608)\n"
        "  --classes all|LIST  one tracker per class; LIST keeps those classes\n"
        "  --letterbox         FairMOT's letterbox (default: the architecture's)\n"
        "  --plain-resize      DepthMOT's plain resize\n"
        "\n"
        "output:\n"
        "  --out FILE          results (default: stdout)\n"
        "  --quiet             no progress bar\n"
        "\n"
        "general:\n"
        "  --config FILE       read options from a JSON object {\"option-name\": value, ...}; the command "
        "line\n"
        "                      overrides it\n"
        "  -h, --help          print this help and exit\n"
        "  --version           print the version and build of this binary and exit\n"
        "\n"
        "See docs/tracking.md.\n"
        "\n"
        "Exit status: 0 success, 1 bad data or a failed run, 2 usage error (bad option or value).\n");
}

TEST_CASE("cli: help wraps long texts at 100 columns and keeps line breaks", "[cli]") {
  int n = 0;
  std::string word(120, 'w');
  cli::Parser p("demo", "--a A\n--b B",
                "First paragraph, long enough to wrap: " + std::string(30, 'x') + " " + std::string(30, 'y') +
                    " " + std::string(30, 'z') + ".\n\n  indented line");
  p.option(
       "--n", n, "N",
       "a help text that goes on and on, well beyond the right margin of the help, so that it has to wrap "
       "onto a second line\nand a forced line")
      .no_default();
  const std::string help = p.help();
  std::istringstream lines(help);
  for (std::string line; std::getline(lines, line);) CHECK(line.size() <= 100);
  CHECK(help.rfind(
            "usage: demo --a A\n       demo --b B\n\nFirst paragraph, long enough to wrap: " +
                std::string(30, 'x') + " " + std::string(30, 'y') + "\n" + std::string(30, 'z') +
                ".\n\n  indented line\n\noptions:\n"
                "  --n N       a help text that goes on and on, well beyond the right margin of the help, "
                "so that it\n"
                "              has to wrap onto a second line\n"
                "              and a forced line\n",
            0) == 0);
}

TEST_CASE("cli: a config file sets options by their long names, the command line overrides it", "[cli]") {
  TempDir dir("cli_config");
  const std::string cfg = dir.write("cfg.json",
                                    "{\"track-thresh\": 0.6, \"tracker\": \"depthmot\", \"quiet\": true,\n"
                                    " \"classes\": [0, 3], \"input-size\": \"576x320\", \"threads\": 8,\n"
                                    " \"input\": \"video.mp4\", \"out\": \"res.txt\", \"letterbox\": false,\n"
                                    " \"frame-rate\": null}");
  {
    Demo d;
    d.p.parse({"--threads", "2", "--config", cfg});
    CHECK(d.thresh == 0.6);
    CHECK(d.tracker == Tracker::kDepthMot);
    CHECK(d.quiet);
    CHECK(d.classes == std::vector<int>{0, 3});
    CHECK(d.per_class);
    CHECK(d.size == cli::Size{576, 320});
    CHECK(d.threads == 2);  // the command line wins though --config comes later
    CHECK(d.input == "video.mp4");
    CHECK(d.out == "res.txt");
    CHECK(d.letterbox == -1);   // false leaves a flag's variable as it is
    CHECK(d.frame_rate == -1);  // null: not given
    CHECK(d.p.given("--tracker"));
    CHECK_FALSE(d.p.given("--letterbox"));
    CHECK_FALSE(d.p.given("--frame-rate"));
  }
  {
    Demo d;
    d.p.parse({"--config", dir.write("c2.json", "{\"classes\": \"all\", \"threads\": \"16\"}"), "in.mp4"});
    CHECK(d.classes.empty());
    CHECK(d.per_class);
    CHECK(d.threads == 16);
    CHECK(d.input == "in.mp4");
  }
  // The message after the file's path.
  auto config_error = [&](const std::string& text) {
    Demo d;
    const std::string path = dir.write("bad.json", text), e = error_of(d.p, {"--config", path});
    return e.rfind(path, 0) == 0 ? e.substr(path.size()) : "not prefixed: " + e;
  };
  CHECK(config_error("{\"track-thresh\": \"x\"}") ==
        ": key 'track-thresh': expected a number in [0, 1], got \"x\"");
  CHECK(config_error("{\"threads\": 0}") == ": key 'threads': expected an integer in [1, 256], got 0");
  CHECK(config_error("{\"threads\": 1.5}") == ": key 'threads': expected an integer in [1, 256], got 1.5");
  CHECK(config_error("{\"threads\": true}") == ": key 'threads': expected an integer in [1, 256], got true");
  CHECK(config_error("{\"quiet\": 1}") == ": key 'quiet': expected true or false, got 1");
  CHECK(config_error("{\"out\": [\"a\"]}") == ": key 'out': expected a string, got [\"a\"]");
  CHECK(config_error("{\"classes\": [0, \"x\"]}") ==
        ": key 'classes': expected a comma-separated list of integers >= 0, got [0, \"x\"]");
  CHECK(config_error("{\"classes\": [[0]]}") ==
        ": key 'classes': expected a comma-separated list of integers >= 0, got [[0]]");
  CHECK(config_error("{\"tracker\": \"x\"}") ==
        ": key 'tracker': expected one of bytetrack, depthmot, sort, got \"x\"");
  CHECK(config_error("{\"input-size\": \"65x33\"}") ==
        ": key 'input-size': expected WxH with multiples of 32, got \"65x33\"");
  CHECK(config_error("{\"foo\": 1}") == ": unknown key 'foo'");
  CHECK(config_error("{\"thread\": 1}") == ": unknown key 'thread' (did you mean 'threads'?)");
  CHECK(config_error("{\"config\": \"x\"}") == ": unknown key 'config'");
  CHECK(config_error("{\n  \"threads\": 2,\n    3\n}") == ":3:5: expected a string key");
  CHECK(config_error("{\"threads\": 2, \"threads\": 3}") == ":1:16: duplicate key \"threads\"");
  CHECK(config_error("[1]") == ": expected a JSON object, got an array");
  Demo d;
  CHECK(error_of(d.p, {"--config", dir.file("none.json")}) ==
        "--config: no such file '" + dir.file("none.json") + "'");
  CHECK(error_of(d.p, {"--config"}) == "--config: expected a value");
}

TEST_CASE("cli: to_json writes every resolved value and reads back through --config", "[cli]") {
  TempDir dir("cli_to_json");
  Demo a;
  CHECK(a.p.to_json() ==
        "{\n"
        "  \"input\": \"\",\n"
        "  \"threads\": 4,\n"
        "  \"tracker\": \"sort\",\n"
        "  \"track-thresh\": 0.5,\n"
        "  \"frame-rate\": null,\n"
        "  \"input-size\": \"1088x608\",\n"
        "  \"classes\": null,\n"
        "  \"letterbox\": false,\n"
        "  \"plain-resize\": false,\n"
        "  \"out\": \"\",\n"
        "  \"quiet\": false\n"
        "}\n");
  a.p.parse({"in \"1\".mp4", "-j", "3", "--track-thresh", "0.1", "--frame-rate", "1e-320", "--classes", "all",
             "--plain-resize", "--out", "r\\s.txt", "--quiet", "--input-size", "64x32",
             "--tracker=bytetrack"});
  const std::string json = a.p.to_json();
  CHECK(json.find("\"classes\": \"all\"") != std::string::npos);
  CHECK(json.find("\"input\": \"in \\\"1\\\".mp4\"") != std::string::npos);

  Demo b;
  b.p.parse({"--config", dir.write("resolved.json", json)});
  CHECK(b.input == a.input);
  CHECK(b.threads == 3);
  CHECK(b.tracker == Tracker::kByteTrack);
  CHECK(b.thresh == 0.1);
  CHECK(b.frame_rate == a.frame_rate);
  CHECK(b.frame_rate > 0);
  CHECK(b.size == cli::Size{64, 32});
  CHECK(b.classes.empty());
  CHECK(b.per_class);
  CHECK(b.letterbox == 0);
  CHECK(b.out == "r\\s.txt");
  CHECK(b.quiet);
  CHECK(b.p.to_json() == json);

  Demo c;
  c.p.parse({"--classes", "3,1"});
  CHECK(c.p.to_json().find("\"classes\": [3, 1]") != std::string::npos);
}

TEST_CASE("cli::run: exit codes and messages for success, help, version, usage and data errors", "[cli]") {
  auto run = [](const Args& args, const std::function<int()>& body, std::string* out, std::string* err) {
    int threads = 1;
    cli::Parser p("demo", "[options]");
    p.option("--threads", threads, "N", "").range(1, 256);
    std::ostringstream o, e;
    const int rc = cli::run(args, p, body, o, e);
    *out = o.str(), *err = e.str();
    return rc;
  };
  std::string out, err;
  bool ran = false;
  CHECK(run(
            {"--threads", "2"}, [&] { return ran = true, cli::kExitOk; }, &out, &err) == 0);
  CHECK(ran);
  CHECK((out.empty() && err.empty()));
  CHECK(run(
            {}, [] { return cli::kExitData; }, &out, &err) == 1);

  ran = false;
  CHECK(run(
            {"--threads", "0"}, [&] { return ran = true, 0; }, &out, &err) == cli::kExitUsage);
  CHECK_FALSE(ran);
  CHECK(out.empty());
  CHECK(err == "demo: --threads: expected an integer in [1, 256], got '0'\nTry 'demo --help'.\n");

  // --help wins over bad values, wherever it stands.
  CHECK(run(
            {"--threads", "0", "-h"}, [&] { return ran = true, 0; }, &out, &err) == cli::kExitOk);
  CHECK_FALSE(ran);
  CHECK(out.rfind("usage: demo [options]\n", 0) == 0);
  CHECK(err.empty());
  CHECK(run(
            {"--version"}, [] { return 0; }, &out, &err) == cli::kExitOk);
  CHECK(out == "demo " + cli::version_string() + "\n");

  CHECK(run(
            {}, []() -> int { throw cli::UsageError("--weights needs --arch"); }, &out, &err) == 2);
  CHECK(err == "demo: --weights needs --arch\nTry 'demo --help'.\n");
  CHECK(run(
            {}, []() -> int { throw std::runtime_error("x.txt:3: bad row"); }, &out, &err) == 1);
  CHECK(err == "demo: x.txt:3: bad row\n");
  CHECK(run(
            {}, []() -> int { throw std::runtime_error("demo: already prefixed"); }, &out, &err) == 1);
  CHECK(err == "demo: already prefixed\n");
  CHECK(run(
            {}, []() -> int { throw std::invalid_argument("not a usage error"); }, &out, &err) == 1);
  CHECK(err == "demo: not a usage error\n");
  CHECK(run(
            {}, []() -> int { throw std::bad_alloc(); }, &out, &err) == 1);
  CHECK(err == "demo: out of memory\n");
}

TEST_CASE("cli::run_commands: one parser per subcommand, a list of them for --help", "[cli]") {
  Args seen;
  const std::vector<cli::Command> commands = {
      {"layers", "conv layers, forward and backward",
       [&](const Args& args, std::ostream& out, std::ostream& err) {
         int runs = 7;
         cli::Parser p("bench layers", "[--runs R]");
         p.option("--runs", runs, "R", "timed runs").min(7);
         return cli::run(
             args, p, [&] { return seen = args, runs == 9 ? 0 : 1; }, out, err);
       }},
      {"model", "whole networks", [](const Args&, std::ostream&, std::ostream&) { return 0; }}};
  auto run = [&](const Args& args, std::string* out, std::string* err) {
    std::ostringstream o, e;
    const int rc = cli::run_commands(args, "bench", "Times our kernels.", commands, o, e);
    *out = o.str(), *err = e.str();
    return rc;
  };
  std::string out, err;
  CHECK(run({"layers", "--runs", "9"}, &out, &err) == 0);
  CHECK(seen == Args{"--runs", "9"});
  CHECK(run({"layers", "--runs", "3"}, &out, &err) == 2);
  CHECK(err == "bench layers: --runs: expected an integer >= 7, got '3'\nTry 'bench layers --help'.\n");
  CHECK(run({"layers", "--help"}, &out, &err) == 0);
  CHECK(out.rfind("usage: bench layers [--runs R]\n", 0) == 0);
  CHECK(run({"--help"}, &out, &err) == 0);
  CHECK(out ==
        "usage: bench <command> [options]\n"
        "\n"
        "Times our kernels.\n"
        "\n"
        "commands:\n"
        "  layers  conv layers, forward and backward\n"
        "  model   whole networks\n"
        "\n"
        "'bench <command> --help' describes a command's options.\n"
        "\n"
        "Exit status: 0 success, 1 bad data or a failed run, 2 usage error (bad option or value).\n");
  CHECK(run({"--version"}, &out, &err) == 0);
  CHECK(out == "bench " + cli::version_string() + "\n");
  CHECK(run({"layer"}, &out, &err) == 2);
  CHECK(err == "bench: unknown command 'layer' (did you mean 'layers'?)\nTry 'bench --help'.\n");
  CHECK(run({}, &out, &err) == 2);
  CHECK(err == "bench: expected a command (layers, model)\nTry 'bench --help'.\n");
}

TEST_CASE("cli: the version names the project version, the commit and the build", "[cli]") {
  const std::string v = cli::version_string();
  INFO(v);
  CHECK(std::regex_match(v,
                         std::regex(R"(0\.1\.0 \(git ([0-9a-f]{7,}(-dirty)?|unknown), [^,]+, [^,]+, .*\))")));
}

TEST_CASE("StopOnSignals turns SIGINT / SIGTERM into a stop request and restores the handlers", "[cli]") {
  struct sigaction before {};
  sigaction(SIGINT, nullptr, &before);
  {
    cli::StopOnSignals guard;
    CHECK(cli::stop_signal() == 0);
    CHECK_THROWS_AS(cli::StopOnSignals(), std::logic_error);
    std::raise(SIGTERM);
    CHECK(cli::stop_signal() == SIGTERM);
    std::raise(SIGINT);  // another kind of signal does not change the first
    CHECK(cli::stop_signal() == SIGTERM);
    CHECK(cli::exit_status_for_signal(SIGINT) == 130);
    CHECK(cli::exit_status_for_signal(SIGTERM) == 143);
  }
  struct sigaction now {};
  sigaction(SIGINT, nullptr, &now);
  CHECK(now.sa_handler == before.sa_handler);
  cli::StopOnSignals again;  // a new instance starts clear
  CHECK(cli::stop_signal() == 0);
}
