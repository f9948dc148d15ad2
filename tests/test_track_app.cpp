// depthmot-track end to end through run_tracking: options, given detections, frame loop conventions,
// per-class trackers, camera-motion files and the network path on tiny inputs.
#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/pipeline/track_options.h"
#include "apps/pipeline/tracking.h"
#include "core/io/safetensors.h"
#include "depth/models.h"
#include "nn/seeded.h"
#include "tests/fixtures.h"
#include "tracker/byte_tracker.h"

using namespace depthmot;
using Catch::Matchers::Contains;
using Catch::Matchers::Equals;
using depthmot::testing::TempDir;

namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("depthmot_test_track_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream f(p);
  f << s;
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string l; std::getline(ss, l);)
    if (!l.empty()) out.push_back(l);
  return out;
}

pipeline::TrackOptions parse(const std::vector<std::string>& args) {
  return pipeline::parse_track_options(args);
}

// Two objects walking right for 12 frames, the second missing on frames 5-6 and none at all on frame 8.
std::string two_walkers() {
  std::string s;
  char buf[128];
  for (int f = 1; f <= 12; ++f) {
    if (f == 8) continue;
    std::snprintf(buf, sizeof buf, "%d,-1,%.2f,100,40,80,0.9,-1,-1,-1\n", f, 50.0 + 4 * f);
    s += buf;
    if (f != 5 && f != 6) {
      std::snprintf(buf, sizeof buf, "%d,-1,%.2f,300,40,80,0.8,-1,-1,-1\n", f, 400.0 - 3 * f);
      s += buf;
    }
  }
  return s;
}

}  // namespace

TEST_CASE("depthmot-track options: defaults, values and clear errors", "[track-app]") {
  TempDir d("track_opts");
  const std::string det = d.write("d.txt", ""), warp = d.write("w.txt", ""), ckpt = d.write("w.pth", "");
  const pipeline::TrackOptions o =
      parse({"--detections", det, "--track-thresh", "0.6", "--cmc", "file", "--cmc-file", warp, "--classes",
             "0,2", "--depth-levels", "3", "--depth-source", "pseudo", "--format=visdrone"});
  CHECK(o.detections == det);
  CHECK(o.track_thresh == 0.6);
  CHECK(o.cmc == pipeline::CmcMode::kFile);
  CHECK(o.depth_source == pipeline::DepthSourceKind::kPseudo);
  CHECK(o.format == pipeline::ResultFormat::kVisDrone);
  CHECK(o.per_class);
  CHECK(o.classes == std::vector<int>{0, 2});
  CHECK(o.depth_levels == 3);
  const pipeline::TrackOptions all = parse({"--detections", det, "--classes", "all"});
  CHECK(all.per_class);
  CHECK(all.classes.empty());
  CHECK_FALSE(parse({"--detections", det}).per_class);
  CHECK_THROWS_WITH(parse({}), Contains("exactly one of --detections"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--weights", ckpt, "--arch", "fairmot-dla34"}),
                    Contains("exactly one of"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--bogus"}), Contains("unknown option '--bogus'"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--track-thresh", "x"}),
                    Equals("--track-thresh: expected a number in [0, 1], got 'x'"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--track-thresh", "5"}),
                    Equals("--track-thresh: expected a number in [0, 1], got '5'"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--tracker", "deepsort"}),
                    Equals("--tracker: expected one of bytetrack, depthmot, sort, got 'deepsort'"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--cmc", "pose"}), Contains("DepthMOT network"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--cmc", "gmc"}), Contains("INPUT"));
  CHECK_THROWS_WITH(parse({"--weights", ckpt}), Contains("--arch"));
  CHECK_THROWS_WITH(parse({"--detections", d.file("missing.txt")}), Contains("no such file"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--input-size", "100x60"}), Contains("multiples of 32"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--depth-levels", "2"}), Contains("pseudo"));
  CHECK_THROWS_AS(parse({"--detections", det, "--threads", "0"}), cli::UsageError);
}

TEST_CASE("depthmot-track --config: a JSON file of options, overridden by the command line", "[track-app]") {
  TempDir d("track_cfg");
  const std::string det = d.write("d.txt", "");
  const std::string cfg =
      d.write("cfg.json", "{\"detections\": \"" + det +
                              "\", \"tracker\": \"depthmot\", \"track-thresh\": 0.45,\n"
                              " \"classes\": [1, 3], \"quiet\": true, \"input-size\": \"576x320\"}");
  const pipeline::TrackOptions o = parse({"--config", cfg, "--track-thresh", "0.3"});
  CHECK(o.detections == det);
  CHECK(o.tracker == pipeline::TrackerKind::kDepthMot);
  CHECK(o.track_thresh == 0.3);  // the command line wins wherever --config stands
  CHECK(o.classes == std::vector<int>{1, 3});
  CHECK(o.per_class);
  CHECK(o.quiet);
  CHECK(o.input_w == 576);
  CHECK(o.input_h == 320);
  const std::string bad = d.write("bad.json", "{\"track-tresh\": 0.5}");
  CHECK_THROWS_WITH(parse({"--config", bad}), Contains("unknown key 'track-tresh'"));
}

TEST_CASE("depthmot-track on given detections equals the tracker library frame by frame", "[track-app]") {
  const fs::path dir = temp_dir("dets");
  write_text(dir / "det.txt", two_walkers());
  pipeline::TrackOptions o = parse({"--detections", (dir / "det.txt").string(), "--out",
                                    (dir / "res.txt").string(), "--quiet", "--precision", "3"});
  const pipeline::TrackSummary s = pipeline::run_tracking(o);
  CHECK(s.frames == 12);
  CHECK(s.tracker_calls == 12);  // frame 8 is empty but the tracker is still called
  CHECK(s.tracks == 2);
  const auto lines = lines_of(read_text(dir / "res.txt"));
  CHECK(static_cast<long long>(lines.size()) == s.boxes);
  // Same run through the library.
  tracker::ByteTracker ref;
  std::vector<std::string> expect;
  char buf[160];
  for (int f = 1; f <= 12; ++f) {
    std::vector<tracker::Detection> dets;
    if (f != 8) dets.push_back({tracker::Box::from_tlwh(50.0 + 4 * f, 100, 40, 80), 0.9});
    if (f != 8 && f != 5 && f != 6)
      dets.push_back({tracker::Box::from_tlwh(400.0 - 3 * f, 300, 40, 80), 0.8});
    for (const auto& t : ref.update(dets)) {
      std::snprintf(buf, sizeof buf, "%d,%d,%.3f,%.3f,%.3f,%.3f,%.3f,-1,-1,-1", f, t.track_id, t.box.x1,
                    t.box.y1, t.box.w, t.box.h, t.score);
      expect.push_back(buf);
    }
  }
  CHECK(lines == expect);
  // No temp files left beside the result.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  CHECK(files == 2);

  // The official evaluators' convention: no tracker call on the empty frame.
  o.skip_empty_frames = true;
  const pipeline::TrackSummary skipped = pipeline::run_tracking(o);
  CHECK(skipped.tracker_calls == 11);
  // --seq-length extends the loop with empty frames; the output filter drops boxes.
  o.skip_empty_frames = false;
  o.seq_length = 20;
  o.min_box_area = 5000;  // 40 x 80 = 3200 fails w*h > 5000
  const pipeline::TrackSummary longer = pipeline::run_tracking(o);
  CHECK(longer.tracker_calls == 20);
  CHECK(longer.boxes == 0);
  fs::remove_all(dir);
}

TEST_CASE("depthmot-track reads seqinfo.ini, per-class trackers and warp files", "[track-app]") {
  const fs::path dir = temp_dir("seq");
  fs::create_directories(dir / "seq" / "img1");
  write_text(dir / "seq" / "seqinfo.ini",
             "[Sequence]\nname=seq\nimDir=img1\nframeRate=10\nseqLength=14\nimWidth=640\nimHeight=480\n"
             "imExt=.jpg\n");
  // Class column (8) 0 and 2: each class its own tracker and id space.
  std::string dets;
  for (int f = 1; f <= 10; ++f) {
    dets += std::to_string(f) + ",-1," + std::to_string(10 + f) + ",10,30,60,0.9,0\n";
    dets += std::to_string(f) + ",-1," + std::to_string(200 + f) + ",10,30,60,0.9,2\n";
  }
  write_text(dir / "det.txt", dets);
  pipeline::TrackOptions o = parse({(dir / "seq").string(), "--detections", (dir / "det.txt").string(),
                                    "--out", (dir / "res.txt").string(), "--classes", "all", "--quiet"});
  const pipeline::TrackSummary s = pipeline::run_tracking(o);
  CHECK(s.frames == 14);  // seqLength, beyond the last detection
  CHECK(s.tracks == 2);
  const auto lines = lines_of(read_text(dir / "res.txt"));
  REQUIRE(lines.size() == 20);
  CHECK(lines[0].rfind("1,1,", 0) == 0);
  CHECK(lines[1].rfind("1,1,", 0) == 0);  // same id 1, different class
  CHECK_THAT(lines[0], Contains(",1,-1,-1") || Contains(",0,-1,-1"));

  // A warp file one line short of the tracker calls is an error naming the file.
  std::string warps;
  for (int k = 0; k < 13; ++k) warps += std::to_string(k) + "\t1 0 0 0 1 0\n";
  write_text(dir / "warps.txt", warps);
  o.cmc = pipeline::CmcMode::kFile;
  o.cmc_file = (dir / "warps.txt").string();
  CHECK_THROWS_WITH(pipeline::run_tracking(o), Contains("warps.txt") && Contains("13 warps"));
  o.seq_length = 13;
  CHECK(pipeline::run_tracking(o).tracker_calls == 13);
  // A malformed detection line names file and line.
  write_text(dir / "bad.txt", "1,-1,10,10,30,60,0.9,0\n2,-1,10,10,-30,60,0.9,0\n");
  o.detections = (dir / "bad.txt").string();
  CHECK_THROWS_WITH(pipeline::run_tracking(o), Contains("bad.txt:2"));
  fs::remove_all(dir);
}

TEST_CASE("depthmot-track runs the DepthMOT network with pose compensation on tiny frames", "[track-app]") {
  const fs::path dir = temp_dir("net");
  // A seeded DepthMOT checkpoint and three 96x64 frames of a moving square.
  depth::Model m = depth::make_model("depthmot-dla34");
  nn::fill_seeded(*m.module, 3);
  std::map<std::string, core::Tensor> tensors;
  for (const auto& [name, t] : m.module->state_dict()) tensors[name] = t.clone();
  // Positive box sides: wh = 2 grid cells on each side everywhere.
  tensors["wh.2.weight"] = core::zeros(tensors["wh.2.weight"].sizes());
  tensors["wh.2.bias"] = core::full(tensors["wh.2.bias"].sizes(), 2.0);
  core::io::save_safetensors((dir / "dm.safetensors").string(), tensors);
  fs::create_directories(dir / "frames");
  for (int f = 1; f <= 3; ++f) {
    cv::Mat img(64, 96, CV_8UC3, cv::Scalar(40, 90, 30));
    cv::rectangle(img, cv::Rect(10 + 5 * f, 20, 20, 30), cv::Scalar(200, 200, 255), cv::FILLED);
    char name[32];
    std::snprintf(name, sizeof name, "%07d.jpg", f);
    cv::imwrite((dir / "frames" / name).string(), img);
  }
  pipeline::TrackOptions o = parse({(dir / "frames").string(),
                                    "--weights",
                                    (dir / "dm.safetensors").string(),
                                    "--arch",
                                    "depthmot-dla34",
                                    "--input-size",
                                    "96x64",
                                    "--tracker",
                                    "depthmot",
                                    "--track-thresh",
                                    "0.0",
                                    "--cmc",
                                    "pose",
                                    "--out",
                                    (dir / "res.txt").string(),
                                    "--json-lines",
                                    (dir / "res.jsonl").string(),
                                    "--render",
                                    (dir / "render").string(),
                                    "--quiet"});
  const pipeline::TrackSummary s = pipeline::run_tracking(o);
  CHECK(s.frames == 3);
  CHECK(s.tracker_calls == 3);
  // Whatever the seeded network detects, the outputs agree with each other and carry depth values.
  const auto lines = lines_of(read_text(dir / "res.txt"));
  CHECK(static_cast<long long>(lines.size()) == s.boxes);
  const auto json = lines_of(read_text(dir / "res.jsonl"));
  CHECK(json.size() == 3);
  REQUIRE_FALSE(lines.empty());
  CHECK_THAT(read_text(dir / "res.jsonl"), Contains("\"depth\":") && !Contains("null"));
  // Every box is the 16 x 16 px the heads encode (4 grid cells x 4), up to the Kalman filter.
  CHECK_THAT(lines[0], Contains(",16.00,16.00,"));
  int rendered = 0;
  for (const auto& e : fs::directory_iterator(dir / "render")) rendered += e.path().extension() == ".jpg";
  CHECK(rendered == 3);
  fs::remove_all(dir);
}

TEST_CASE("depthmot-track with detections takes the length of an image folder without seqinfo.ini",
          "[track-app]") {
  const fs::path dir = temp_dir("folder_length");
  fs::create_directories(dir / "frames");
  for (int f = 1; f <= 15; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "%07d.jpg", f);
    cv::imwrite((dir / "frames" / name).string(), cv::Mat(24, 32, CV_8UC3, cv::Scalar(f, 2 * f, 3 * f)));
  }
  write_text(dir / "det.txt", two_walkers());  // detections up to frame 12
  pipeline::TrackOptions o = parse({(dir / "frames").string(), "--detections", (dir / "det.txt").string(),
                                    "--out", (dir / "res.txt").string(), "--quiet"});
  const pipeline::TrackSummary s = pipeline::run_tracking(o);
  CHECK(s.frames == 15);  // the folder's 15 images, not the last detection's frame
  CHECK(s.tracker_calls == 15);
}

TEST_CASE("depthmot-track: empty files end, frame numbers and rows per frame are bounded, renders are fresh",
          "[track-app]") {
  const fs::path dir = temp_dir("bounds");
  const std::string det = (dir / "det.txt").string(), res = (dir / "res.txt").string();
  // An empty (or comment-only) detection file without INPUT: no frames, an empty result (it used to spin).
  write_text(det, "# nothing\n");
  pipeline::TrackOptions o = parse({"--detections", det, "--out", res, "--quiet"});
  CHECK(pipeline::run_tracking(o).frames == 0);
  CHECK(read_text(res).empty());
  // One row of frame 10^9 would walk a billion empty frames: refused, naming file and line.
  write_text(det, "1,-1,10,10,30,60,0.9\n1000000000,-1,10,10,30,60,0.9\n");
  CHECK_THROWS_WITH(pipeline::run_tracking(o),
                    Contains("det.txt:2: frame 1000000000: beyond 1000000 frames, the most a run tracks"));
  // Beyond the sequence's known length: refused, not dropped.
  fs::create_directories(dir / "seq");
  write_text(dir / "seq" / "seqinfo.ini", "[Sequence]\nname=seq\nimDir=img1\nframeRate=10\nseqLength=3\n");
  write_text(det, "1,-1,10,10,30,60,0.9\n5,-1,10,10,30,60,0.9\n");
  o = parse({(dir / "seq").string(), "--detections", det, "--out", res, "--quiet"});
  CHECK_THROWS_WITH(pipeline::run_tracking(o),
                    Contains("det.txt:2: frame 5: beyond the sequence's 3 frames (seqinfo.ini)"));
  o.seq_length = 8;
  CHECK(pipeline::run_tracking(o).frames == 8);
  // A frame may hold at most kMaxDetectionsPerFrame rows (a file of one repeated row made millions of
  // tracks).
  std::string many;
  for (int i = 0; i <= pipeline::kMaxDetectionsPerFrame; ++i) many += "1,-1,10,10,30,60,0.9\n";
  write_text(det, many);
  o = parse({"--detections", det, "--out", res, "--quiet"});
  CHECK_THROWS_WITH(
      pipeline::run_tracking(o),
      Contains("det.txt:" + std::to_string(pipeline::kMaxDetectionsPerFrame + 1) + ": frame 1: more than"));
  CHECK_THROWS_WITH(parse({"--detections", det, "--seq-length", "1000001"}), Contains("--seq-length"));

  // --render into a folder: refused when it holds anything but an earlier render, whose frames it replaces.
  fs::create_directories(dir / "frames");
  for (int f = 1; f <= 4; ++f)
    cv::imwrite((dir / "frames" / ("000000" + std::to_string(f) + ".jpg")).string(),
                cv::Mat(24, 32, CV_8UC3, cv::Scalar(f, 2 * f, 3 * f)));
  write_text(det, "1,-1,10,10,8,8,0.9\n2,-1,11,10,8,8,0.9\n4,-1,13,10,8,8,0.9\n");
  fs::create_directories(dir / "mine");
  write_text(dir / "mine" / "notes.txt", "keep me");
  o = parse({(dir / "frames").string(), "--detections", det, "--out", res, "--quiet", "--render",
             (dir / "mine").string()});
  CHECK_THROWS_WITH(pipeline::run_tracking(o), Contains("folder exists and is not empty"));
  CHECK(read_text(dir / "mine" / "notes.txt") == "keep me");
  o.render = (dir / "render").string();
  pipeline::run_tracking(o);
  o.max_frames = 2;
  pipeline::run_tracking(o);  // an earlier render: replaced, not added to
  int jpgs = 0;
  for (const auto& e : fs::directory_iterator(dir / "render")) jpgs += e.path().extension() == ".jpg";
  CHECK(jpgs == 2);
  fs::remove_all(dir);
}
