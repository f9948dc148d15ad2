// What training and scoring on real video (docs/real-data.md) stands on: frame ranges (core/frame_range.h)
// in depthmot-eval, depthmot-track and depthmot-train, MOTChallenge sequences given as a video (MOT15 as
// distributed: seqinfo.ini + <name>.avi, 10-column gt rows) in the training loader, and the HOG baseline.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "apps/pipeline/hog.h"
#include "apps/pipeline/render.h"
#include "apps/pipeline/tracking.h"
#include "core/frame_range.h"
#include "tests/fixtures.h"
#include "tests/train_fixtures.h"
#include "tracker/eval/protocols.h"
#include "train/datasets.h"
#include "train/samples.h"
#include "train/video_frames.h"

using namespace depthmot;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {

// A MOT15-style sequence ROOT/seq: seqinfo.ini, seq.avi (MJPG, `frames` frames of grey level 20 k for
// frame k, 64x48) and gt/gt.txt with MOT15's 10 columns (world coordinates in columns 8-10).
std::string video_sequence(const testing::TempDir& d, int frames, int seq_length) {
  const fs::path dir = d.path / "mot" / "seq";
  fs::create_directories(dir / "gt");
  cv::VideoWriter w((dir / "seq.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 7,
                    cv::Size(64, 48));
  REQUIRE(w.isOpened());
  for (int k = 1; k <= frames; ++k) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(20 * k)));
  w.release();
  d.write("mot/seq/seqinfo.ini", "[Sequence]\nname=seq\nimDir=img1\nframeRate=7\nseqLength=" +
                                     std::to_string(seq_length) + "\nimWidth=64\nimHeight=48\nimExt=.jpg\n");
  std::string gt;
  for (int k = 1; k <= seq_length; ++k)
    gt += std::to_string(k) + ",1,10,10,12,30,1,3.7,-2.5,0\n" + std::to_string(k) +
          ",2,40,8,10,28,1,-1,-1,-1\n";
  d.write("mot/seq/gt/gt.txt", gt);
  return (d.path / "mot").string();
}

std::vector<std::string> read_lines(const std::string& path) {
  return testing::lines_of(path);
}

}  // namespace

TEST_CASE("frame ranges parse, compare and print back", "[frames]") {
  const core::FrameRange a = core::parse_frame_range("601-795");
  CHECK(a.first == 601);
  CHECK(a.last == 795);
  CHECK(a.contains(601));
  CHECK(a.contains(795));
  CHECK(!a.contains(600));
  CHECK(!a.contains(796));
  CHECK(a.count_in(700) == 100);
  CHECK(a.count_in(500) == 0);
  CHECK(a.text() == "601-795");
  const core::FrameRange open = core::parse_frame_range("5-");
  CHECK(open.last == 0);
  CHECK(open.text() == "5-");
  CHECK(open.count_in(9) == 5);
  CHECK(core::parse_frame_range("7").text() == "7-7");
  CHECK(a.last_in(795) == 795);
  CHECK(a.last_in(900) == 795);
  CHECK(a.last_in(700) == 700);
  CHECK(a.last_in(0) == 795);  // length unknown: the range's end
  CHECK(open.last_in(0) == 0);
  CHECK(open.last_in(9) == 9);
  CHECK_THROWS_WITH(a.last_in(600, "op"),
                    Contains("[op] expected --frames within the input's 600 frames, got '601-795'"));
  CHECK(core::parse_frame_range("1-600").overlaps(core::parse_frame_range("600-")));
  CHECK(!core::parse_frame_range("1-600").overlaps(core::parse_frame_range("601-")));
  CHECK(core::FrameRange{}.whole());
  for (const char* bad : {"", "0-5", "5-4", "a-b", "1-2-3", "-5", "1-1000001", "1.5-2", " 1-2", "+1-2"})
    CHECK_THROWS_WITH(core::parse_frame_range(bad),
                      Contains("[frames] expected A-B") && Contains(std::string("'") + bad + "'"));

  const core::SequenceFrameRanges r = core::parse_sequence_frame_ranges("PETS09-S2L1:1-600,10-,a:b:3-4");
  CHECK(r.of("PETS09-S2L1").text() == "1-600");
  CHECK(r.of("a:b").text() == "3-4");  // the last ':' separates the name
  CHECK(r.of("TUD-Campus").text() == "10-");
  CHECK(core::parse_sequence_frame_ranges(r.text()).text() == r.text());
  CHECK(core::parse_sequence_frame_ranges("").whole());
  CHECK_THROWS_WITH(core::parse_sequence_frame_ranges("s:1-2,s:3-4"), Contains("'s' twice"));
  CHECK_THROWS_WITH(core::parse_sequence_frame_ranges("1-2,3-4"), Contains("one range for the unnamed"));
  CHECK_THROWS_WITH(core::parse_sequence_frame_ranges(":1-2"), Contains("SEQ:A-B"));
}

TEST_CASE("an evaluation window scores frames A..B as a sequence of their own", "[eval][frames]") {
  testing::TempDir d("eval_window");
  // Frames 1-8: two people; results drift and switch ids after frame 4.
  std::string gt, res, gt_cut, res_cut;
  for (int f = 1; f <= 8; ++f) {
    const std::string g = ",1,10,10,20,40,1,1,1\n", h = ",2,60,10,20,40,1,1,1\n";
    gt += std::to_string(f) + g + std::to_string(f) + h;
    const int dx = f > 4 ? 6 : 0, id = f > 4 ? 3 : 1;
    std::string r1 = ",";  // appended piecewise: GCC 12 warns falsely (-Wrestrict) on "," + std::string
    r1 += std::to_string(id) + ",";
    r1 += std::to_string(10 + dx) + ",10,20,40,0.9,-1,-1,-1\n";
    res += std::to_string(f) + r1 + (f % 3 ? std::to_string(f) + ",2,60,10,20,40,0.8,-1,-1,-1\n" : "");
    if (f >= 3 && f <= 6) {
      gt_cut += std::to_string(f - 2) + g + std::to_string(f - 2) + h;
      res_cut +=
          std::to_string(f - 2) + r1 + (f % 3 ? std::to_string(f - 2) + ",2,60,10,20,40,0.8,-1,-1,-1\n" : "");
    }
  }
  using namespace tracker::eval;
  SequenceFiles win =
      sequence_files(d.write("gt.txt", gt), d.write("res.txt", res), EvalProtocol::kMot, "s", 8);
  win.first_frame = 3;
  win.last_frame = 6;
  const SequenceFiles cut = sequence_files(d.write("gt_cut.txt", gt_cut), d.write("res_cut.txt", res_cut),
                                           EvalProtocol::kMot, "s", 4);
  std::vector<std::string> notes;
  const auto a = summary_fields(evaluate_sequences({win}, {}, &notes).blocks.at(0).rows.back().second);
  const auto b = summary_fields(evaluate_sequences({cut}, {}).blocks.at(0).rows.back().second);
  CHECK(a == b);
  CHECK(a.at("HOTA") < 1);
  REQUIRE(notes.size() == 1);
  CHECK_THAT(notes[0], Contains("4 frames") && Contains("frames 3-6") && Contains("8 result rows outside"));

  win.first_frame = 9;
  win.last_frame = 0;
  CHECK_THROWS_WITH(evaluate_sequences({win}, {}), Contains("start after the sequence's 8 frames"));
  const testing::ToolRun bad = testing::run_tool(
      "depthmot-eval", {"--gt", d.file("gt.txt"), "--res", d.file("res.txt"), "--frames", "6-3"});
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.err, Contains("--frames") && Contains("'6-3'"));
  const testing::ToolRun ok = testing::run_tool(
      "depthmot-eval", {"--gt", d.file("gt.txt"), "--res", d.file("res.txt"), "--seq-length", "8", "--frames",
                        "3-6", "--json", d.file("win.json")});
  CHECK(ok.exit_code == 0);
  CHECK_THAT(ok.err, Contains("frames 3-6"));
}

TEST_CASE("depthmot-track --frames starts the trackers at A and keeps the frame numbers", "[track][frames]") {
  testing::TempDir d("track_window");
  // Detections of frames 1..10: one box walking right, a second one from frame 5 on.
  std::string dets, shifted;
  for (int f = 1; f <= 10; ++f) {
    const std::string rows = ",-1," + std::to_string(10 + 3 * f) + ",20,20,40,0.9\n";
    std::string all = std::to_string(f) + rows;
    if (f >= 5) all += std::to_string(f) + ",-1,100,20,20,40,0.8\n";
    dets += all;
    if (f >= 4 && f <= 8) {
      shifted += std::to_string(f - 3) + rows;
      if (f >= 5) shifted += std::to_string(f - 3) + ",-1,100,20,20,40,0.8\n";
    }
  }
  pipeline::TrackOptions o;
  o.detections = d.write("det.txt", dets);
  o.frames = "4-8";
  o.seq_length = 10;
  o.out = d.file("win.txt");
  o.quiet = true;
  pipeline::run_tracking(o);
  pipeline::TrackOptions s = o;
  s.detections = d.write("shifted.txt", shifted);
  s.frames = "";
  s.seq_length = 5;
  s.out = d.file("shifted_out.txt");
  pipeline::run_tracking(s);
  // The same tracks, frame numbers moved back by 3.
  std::vector<std::string> expect;
  for (const std::string& l : read_lines(s.out)) {
    const size_t comma = l.find(',');
    expect.push_back(std::to_string(std::stoi(l.substr(0, comma)) + 3) + l.substr(comma));
  }
  const std::vector<std::string> got = read_lines(o.out);
  CHECK(got == expect);
  REQUIRE(!got.empty());
  CHECK(got.front().rfind("4,", 0) == 0);  // a track born at the window's first frame is reported there

  o.frames = "11-12";
  CHECK_THROWS_WITH(pipeline::run_tracking(o), Contains("within the input's 10 frames"));
  const testing::ToolRun bad =
      testing::run_tool("depthmot-track", {"--detections", d.file("det.txt"), "--frames", "x"});
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.err, Contains("--frames") && Contains("'x'"));
  // The other binaries refuse a malformed range as a usage error too, before any work.
  const testing::ToolRun hog =
      testing::run_tool("depthmot-hog", {d.path.string(), "--out", d.file("h.txt"), "--frames", "9-2"});
  CHECK(hog.exit_code == 2);
  CHECK_THAT(hog.err, Contains("--frames: [frames] expected A-B") && Contains("'9-2'"));
  CHECK(!fs::exists(d.file("h.txt")));
  const testing::ToolRun train = testing::run_tool(
      "depthmot-train", {"--data", d.path.string(), "--out", d.file("run"), "--val-frames", "s:1-2,s:3-4"});
  CHECK(train.exit_code == 2);
  CHECK_THAT(train.err, Contains("--val-frames: ") && Contains("'s' twice"));
  CHECK(!fs::exists(d.file("run")));
}

TEST_CASE("a MOT15 sequence given as a video trains from its decoded frames", "[datasets][video]") {
  testing::TempDir d("video_dataset");
  train::VideoFrameCache::instance().clear();
  const std::string root = video_sequence(d, 8, 8);
  train::DatasetIndex index = train::load_mot(root);
  REQUIRE(index.sequences.size() == 1);
  const train::SequenceRecord& seq = index.sequences[0];
  CHECK(seq.dir == (fs::path(root) / "seq" / "seq.avi").string());
  REQUIRE(seq.frames.size() == 8);
  CHECK(seq.frames[4].video_frame == 5);
  REQUIRE(seq.frames[0].boxes.size() == 2);
  // MOT15's world coordinates are no class or visibility.
  CHECK(seq.frames[0].boxes[0].cls == 1);
  CHECK(seq.frames[0].boxes[1].cls == 1);
  CHECK(seq.frames[0].boxes[0].visibility_pct == -1);

  train::keep_frames(index, core::parse_sequence_frame_ranges("seq:2-6"));
  REQUIRE(index.sequences[0].frames.size() == 5);
  CHECK(index.sequences[0].frames.front().frame == 2);
  train::verify_images(index);
  CHECK(index.sequences[0].width == 64);
  CHECK(index.sequences[0].height == 48);
  CHECK(train::VideoFrameCache::instance().bytes() == size_t(5 * 64 * 48 * 3));

  // Triplets stay inside the range (frames 2 and 6 have no neighbour there), pixels are the right frames.
  train::SampleOptions so;
  so.width = 64;
  so.height = 48;
  so.class_map = {{1, 0}};
  const std::vector<train::SampleRef> refs = train::make_sample_refs(index, so);
  REQUIRE(refs.size() == 3);
  const train::TrainingSample sample = train::load_sample(index, refs[0], so, 0, 0);
  CHECK(sample.frame_numbers == std::array<int, 3>{2, 3, 4});
  for (int k = 0; k < 3; ++k) {
    const core::Tensor& img = sample.images[size_t(k)];
    double sum = 0;
    for (int64_t i = 0; i < img.numel(); ++i) sum += img.data<float>()[i];
    CHECK(std::abs(sum / double(img.numel()) * 255 - 20.0 * (k + 2)) < 3);
  }
  CHECK(sample.boxes.size() == 2);

  CHECK_THROWS_WITH(train::keep_frames(index, core::parse_sequence_frame_ranges("9-")),
                    Contains("seq: no frame in --frames 9-") && Contains("its frames are 2-6"));
  train::VideoFrameCache::instance().clear();
}

TEST_CASE("a video shorter than its seqinfo.ini is refused naming the file", "[datasets][video]") {
  testing::TempDir d("video_short");
  train::VideoFrameCache::instance().clear();
  train::DatasetIndex index = train::load_mot(video_sequence(d, 4, 6));
  CHECK_THROWS_WITH(train::verify_images(index),
                    Contains("seq.avi: the video ends at frame 4, frame 5 is needed"));
  // A missing video: the folder and what it lacks.
  fs::remove(d.path / "mot" / "seq" / "seq.avi");
  CHECK_THROWS_WITH(train::load_mot((d.path / "mot").string()),
                    Contains("no image folder 'img1' and no video file"));
  train::VideoFrameCache::instance().clear();
}

TEST_CASE("the HOG baseline tightens boxes as OpenCV's sample and writes detection rows", "[hog]") {
  const std::vector<pipeline::HogBox> boxes = {{cv::Rect(100, 50, 64, 128), 1.5},
                                               {cv::Rect(110, 60, 40, 80), 0.7},  // inside the first
                                               {cv::Rect(300, 40, 50, 100), 0.3}};
  const std::vector<pipeline::HogBox> t = pipeline::tighten_hog_boxes(boxes);
  REQUIRE(t.size() == 2);
  CHECK(t[0].box == cv::Rect(100 + 6, 50 + 9, 51, 102));  // cvRound(6.4), cvRound(8.96), 51.2, 102.4
  CHECK(t[0].score == 1.5);
  CHECK(t[1].box == cv::Rect(305, 47, 40, 80));

  // A person-free video: no detection, an empty (but written) file; frames out of the video are refused.
  testing::TempDir d("hog");
  const fs::path video = d.path / "v.avi";
  cv::VideoWriter w(video.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 5, cv::Size(160, 160));
  REQUIRE(w.isOpened());
  for (int k = 0; k < 3; ++k) w.write(cv::Mat(160, 160, CV_8UC3, cv::Scalar::all(128)));
  w.release();
  CHECK(pipeline::detect_people(cv::Mat(160, 160, CV_8UC3, cv::Scalar::all(128)), false).empty());
  pipeline::HogOptions o;
  o.input = video.string();
  o.out = d.file("det.txt");
  o.frames = "2-3";
  o.quiet = true;
  CHECK(pipeline::run_hog(o) == 0);
  CHECK(fs::exists(o.out));
  o.frames = "5-";
  CHECK_THROWS_WITH(pipeline::run_hog(o), Contains("within the input's 3 frames"));
  const testing::ToolRun help = testing::run_tool("depthmot-hog", {"--help"});
  CHECK(help.exit_code == 0);
  CHECK_THAT(help.out, Contains("--tighten"));
}

TEST_CASE("depthmot-montage puts labelled images side by side", "[render]") {
  const cv::Mat a(40, 60, CV_8UC3, cv::Scalar(0, 0, 255)), b(20, 20, CV_8UC3, cv::Scalar(255, 0, 0));
  const cv::Mat m = pipeline::side_by_side({a, b}, {"left", "right"});
  CHECK(m.rows == 40 + 36);  // the label band
  CHECK(m.cols == 60 + 40);  // b scaled to the first image's height
  CHECK(m.at<cv::Vec3b>(36 + 20, 30) == cv::Vec3b(0, 0, 255));
  CHECK(m.at<cv::Vec3b>(36 + 20, 80) == cv::Vec3b(255, 0, 0));
  CHECK_THROWS_WITH(pipeline::side_by_side({a, b}, {"one"}), Contains("expected 2 labels, got 1"));
  CHECK_THROWS_AS(pipeline::side_by_side({}, {}), std::invalid_argument);

  testing::TempDir d("montage");
  REQUIRE(cv::imwrite(d.file("a.png"), a));
  REQUIRE(cv::imwrite(d.file("b.png"), b));
  const testing::ToolRun ok = testing::run_tool(
      "depthmot-montage", {d.file("a.png"), d.file("b.png"), "--labels", "A,B", "--out", d.file("m.png")});
  CHECK(ok.exit_code == 0);
  const cv::Mat back = cv::imread(d.file("m.png"));
  CHECK(back.size() == m.size());
  const testing::ToolRun missing =
      testing::run_tool("depthmot-montage", {d.file("a.png"), "--out", d.file("a.png")});
  CHECK(missing.exit_code == 2);  // the output would overwrite an input
}

TEST_CASE("a zoomed sample crops the three frames alike, and boxes and K follow the crop",
          "[samples][video]") {
  testing::TempDir d("zoom");
  train::VideoFrameCache::instance().clear();
  // 8 frames of a red 12x30 box at (10, 10) on grey (as video_sequence, recoloured per frame).
  const fs::path dir = d.path / "mot" / "seq";
  fs::create_directories(dir / "gt");
  cv::VideoWriter w((dir / "seq.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 7,
                    cv::Size(160, 120));
  REQUIRE(w.isOpened());
  for (int k = 1; k <= 4; ++k) {
    cv::Mat f(120, 160, CV_8UC3, cv::Scalar::all(128));
    cv::rectangle(f, cv::Rect(60, 40, 24, 40), cv::Scalar(0, 0, 255), cv::FILLED);
    w.write(f);
  }
  w.release();
  d.write("mot/seq/seqinfo.ini", "[Sequence]\nname=seq\nimDir=img1\nframeRate=7\nseqLength=4\n");
  std::string gt;
  for (int k = 1; k <= 4; ++k) gt += std::to_string(k) + ",1,60,40,24,40,1,1,1\n";
  d.write("mot/seq/gt/gt.txt", gt);
  train::DatasetIndex index = train::load_mot((d.path / "mot").string());
  train::verify_images(index);
  train::SampleOptions so;
  so.width = 96;
  so.height = 64;  // a different aspect: the plain resize is anisotropic
  so.class_map = {{1, 0}};
  const train::SampleRef ref = train::make_sample_refs(index, so).at(0);
  const train::TrainingSample plain = train::load_sample(index, ref, so, 0, 0);
  so.zoom_max = 4;
  so.zoom_prob = 1;
  int zoomed = 0;
  for (int64_t i = 0; i < 12; ++i) {
    const train::TrainingSample s = train::load_sample(index, ref, so, 0, i);
    if (s.boxes.empty()) continue;  // the crop missed the box's centre
    const train::InputBox& b = s.boxes[0];
    const double scale = double(b.w) / 24;  // input pixels per original pixel
    if (scale < 96.0 / 160 * 1.01) continue;
    ++zoomed;
    // (the crop's sides are rounded to whole pixels separately)
    CHECK(double(b.h) / 40 == Approx(scale * (160.0 / 96) * (64.0 / 120)).epsilon(0.02));
    // K: the principal point through the same map as the box corner.
    const float* K = s.K.data<float>();
    const double cx0 = 0.5 * 160, tx = b.x - 60 * scale;
    CHECK(K[2] == Approx(cx0 * scale + tx).epsilon(1e-4));
    CHECK(K[0] == Approx(plain.K.data<float>()[0] * scale / (96.0 / 160)).epsilon(1e-4));
    // The box's centre is red in all three frames.
    const int cx = int(b.x + b.w / 2), cy = int(b.y + b.h / 2);
    if (cx < 0 || cy < 0 || cx >= 96 || cy >= 64) continue;
    for (const core::Tensor& img : s.images) {
      const float* p = img.data<float>();
      CHECK(p[cy * 96 + cx] > 0.8f);                // R
      CHECK(p[2 * 96 * 64 + cy * 96 + cx] < 0.2f);  // B
    }
  }
  CHECK(zoomed >= 6);
  // A fixed zoom (zoom_min = zoom_max = 2): every crop is half the frame, so the box is twice the plain
  // sample's size.
  so.zoom_min = so.zoom_max = 2;
  int fixed = 0;
  for (int64_t i = 0; i < 12; ++i) {
    const train::TrainingSample s = train::load_sample(index, ref, so, 0, i);
    if (s.boxes.empty()) continue;
    ++fixed;
    CHECK(double(s.boxes[0].w) == Approx(2 * plain.boxes.at(0).w).epsilon(0.03));
    CHECK(double(s.boxes[0].h) == Approx(2 * plain.boxes.at(0).h).epsilon(0.03));
  }
  CHECK(fixed >= 3);
  so.zoom_min = 3;
  CHECK_THROWS_WITH(train::load_sample(index, ref, so, 0, 0), Contains("zoom_min in [1, zoom_max = 2"));
  so.zoom_min = 1;
  so.zoom_max = 20;
  CHECK_THROWS_WITH(train::load_sample(index, ref, so, 0, 0), Contains("zoom_max in [1, 16]"));
  train::VideoFrameCache::instance().clear();
}
