// Input/output layer of depthmot-track: seqinfo.ini, frame sources, detection files, result files, rendering.
// Every input is written by the test itself into a fresh temporary folder.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "apps/pipeline/render.h"
#include "apps/pipeline/track_io.h"
#include "fixtures.h"

using namespace depthmot;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;
using depthmot::testing::TempDir;

namespace {

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A frame whose mean blue level encodes `value` (robust to JPEG / MJPG compression).
cv::Mat level_image(int value, int w = 48, int h = 32) {
  return cv::Mat(h, w, CV_8UC3, cv::Scalar(value, 60, 90));
}

int blue_level(const cv::Mat& img) {
  return int(std::lround(cv::mean(img)[0]));
}

tracker::TrackOutput track(int id, double x, double y, double w, double h, double score, int cls = 0,
                           double depth = std::numeric_limits<double>::quiet_NaN()) {
  tracker::TrackOutput t;
  t.track_id = id;
  t.box = tracker::Box::from_tlwh(x, y, w, h);
  t.score = score;
  t.cls = cls;
  t.depth = depth;
  return t;
}

// Files whose name starts with '.' (the atomic writers' temporaries).
int hidden_files(const fs::path& dir) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().filename().string()[0] == '.';
  return n;
}

// Expects read_detections to throw a message naming "path:line:" and containing `what`.
void expect_bad_det(const TempDir& dir, const std::string& content, int line, const std::string& what,
                    bool with_class = false) {
  const std::string path = dir.file("bad.txt");
  write_text(path, content);
  const std::string where = path + ":" + std::to_string(line) + ":";
  CHECK_THROWS_WITH(pipeline::read_detections(path, with_class), Contains(where) && Contains(what));
}

}  // namespace

TEST_CASE("track_io: read_seqinfo parses a MOTChallenge seqinfo.ini", "[track-io]") {
  TempDir dir("seqinfo");
  const std::string path = dir.file("seqinfo.ini");
  write_text(path,
             "; comment\n[Sequence]\nname=PETS09-S2L1\nimDir = img1\nframeRate=7\nseqLength=795\n"
             "imWidth=768\r\nimHeight=576\nimExt=.jpg\n\n[Other]\nname=ignored\n");
  tracker::eval::SequenceInfo s = tracker::eval::read_seqinfo(path);
  CHECK(s.name == "PETS09-S2L1");
  CHECK(s.im_dir == "img1");
  CHECK(s.im_ext == ".jpg");
  CHECK(s.frame_rate == 7);
  CHECK(s.seq_length == 795);
  CHECK(s.width == 768);
  CHECK(s.height == 576);

  write_text(path, "[Sequence]\nname=x\nimExt=png\n");
  s = tracker::eval::read_seqinfo(path);
  CHECK(s.im_ext == ".png");
  CHECK(s.frame_rate == 0);  // missing keys keep the defaults
  CHECK(s.im_dir == "img1");
}

TEST_CASE("track_io: read_seqinfo errors name the file and line", "[track-io]") {
  TempDir dir("seqinfo_bad");
  const std::string path = dir.file("seqinfo.ini");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(dir.file("missing.ini")), Contains(dir.file("missing.ini")));
  write_text(path, "[Sequence]\nname=a\nframeRate=fast\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(path), Contains(path + ":3:") && Contains("frameRate"));
  write_text(path, "[Sequence]\nseqLength=-4\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(path), Contains(path + ":2:"));
  write_text(path, "[Sequence]\nseqLength=10.5\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(path), Contains(path + ":2:"));
  write_text(path, "[Sequence]\nname=a\njunk line\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(path), Contains(path + ":3:") && Contains("key=value"));
  write_text(path, "[Other]\nname=a\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(path), Contains(path) && Contains("[Sequence]"));
}

TEST_CASE("track_io: FrameSource reads an image folder in natural name order", "[track-io]") {
  TempDir dir("imgfolder");
  // Written out of order, mixed extensions and case, one non-image file that must be ignored.
  const char* names[] = {"10.png", "2.JPG", "1.jpg", "3.bmp"};
  const int levels[] = {200, 100, 50, 150};
  for (int i = 0; i < 4; ++i) REQUIRE(cv::imwrite(dir.file(names[i]), level_image(levels[i])));
  write_text(dir.file("notes.txt"), "not an image");

  pipeline::FrameSource src = pipeline::FrameSource::open(dir.path.string());
  CHECK(src.kind() == pipeline::FrameSource::Kind::kImageFolder);
  CHECK(src.frame_count() == 4);
  CHECK(src.fps() == 0);
  CHECK(src.seqinfo() == nullptr);
  CHECK(src.frame_index() == 0);
  CHECK_THAT(src.describe(), Contains("image folder") && Contains("4 images"));
  const int expected[] = {50, 100, 150, 200};  // 1.jpg, 2.JPG, 3.bmp, 10.png
  cv::Mat img;
  for (int i = 0; i < 4; ++i) {
    REQUIRE(src.next(img));
    CHECK(src.frame_index() == i + 1);
    CHECK(img.type() == CV_8UC3);
    CHECK(std::abs(blue_level(img) - expected[i]) <= 3);
  }
  CHECK(fs::path(src.current_path()).filename() == "10.png");
  CHECK_FALSE(src.next(img));
  CHECK(src.frame_index() == 4);

  // A single image file is a one-frame sequence.
  pipeline::FrameSource one = pipeline::FrameSource::open(dir.file("2.JPG"));
  CHECK(one.frame_count() == 1);
  CHECK(one.name() == "2");
  REQUIRE(one.next(img));
  CHECK(std::abs(blue_level(img) - 100) <= 3);
  CHECK_FALSE(one.next(img));
}

TEST_CASE("track_io: FrameSource reads MOT sequence folders with and without seqinfo.ini", "[track-io]") {
  TempDir dir("motseq");
  fs::create_directories(dir.path / "seq" / "frames");
  for (int i = 1; i <= 3; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.jpg", i);
    REQUIRE(cv::imwrite((dir.path / "seq" / "frames" / name).string(), level_image(40 * i)));
  }
  write_text((dir.path / "seq" / "seqinfo.ini").string(),
             "[Sequence]\nname=MySeq\nimDir=frames\nframeRate=14\nseqLength=3\nimWidth=48\nimHeight=32\n"
             "imExt=.jpg\n");
  pipeline::FrameSource src = pipeline::FrameSource::open((dir.path / "seq").string());
  CHECK(src.kind() == pipeline::FrameSource::Kind::kMotSequence);
  REQUIRE(src.seqinfo() != nullptr);
  CHECK(src.seqinfo()->name == "MySeq");
  CHECK(src.name() == "MySeq");
  CHECK(src.fps() == 14);
  CHECK(src.frame_count() == 3);
  CHECK_THAT(src.describe(), Contains("MOT sequence MySeq") && Contains("14 fps from seqinfo.ini"));
  cv::Mat img;
  int n = 0;
  while (src.next(img)) {
    ++n;
    CHECK(std::abs(blue_level(img) - 40 * n) <= 3);
  }
  CHECK(n == 3);

  // A seqinfo.ini that disagrees with the folder is reported by describe(); the folder wins.
  write_text((dir.path / "seq" / "seqinfo.ini").string(),
             "[Sequence]\nname=MySeq\nimDir=frames\nseqLength=10\n");
  pipeline::FrameSource truncated = pipeline::FrameSource::open((dir.path / "seq").string());
  CHECK(truncated.frame_count() == 3);
  CHECK(truncated.fps() == 0);
  CHECK_THAT(truncated.describe(), Contains("seqinfo.ini says 10 frames"));

  // No seqinfo.ini: the img1/ subfolder is used and the folder name is the sequence name.
  fs::create_directories(dir.path / "plain" / "img1");
  REQUIRE(cv::imwrite((dir.path / "plain" / "img1" / "000001.png").string(), level_image(10)));
  pipeline::FrameSource plain = pipeline::FrameSource::open((dir.path / "plain").string() + "/");
  CHECK(plain.kind() == pipeline::FrameSource::Kind::kMotSequence);
  CHECK(plain.seqinfo() == nullptr);
  CHECK(plain.name() == "plain");
  CHECK(plain.frame_count() == 1);
}

TEST_CASE("track_io: FrameSource errors name the path", "[track-io]") {
  TempDir dir("src_err");
  const std::string missing = dir.file("nope");
  CHECK_THROWS_WITH(pipeline::FrameSource::open(missing), Contains(missing));
  fs::create_directories(dir.path / "empty");
  CHECK_THROWS_WITH(pipeline::FrameSource::open(dir.file("empty")), Contains(dir.file("empty")));
  // An image that does not decode: listed at open(), reported by next().
  fs::create_directories(dir.path / "broken");
  write_text((dir.path / "broken" / "000001.jpg").string(), "garbage");
  pipeline::FrameSource src = pipeline::FrameSource::open(dir.file("broken"));
  cv::Mat img;
  CHECK_THROWS_WITH(src.next(img), Contains((dir.path / "broken" / "000001.jpg").string()));
  // seqinfo.ini whose imDir is absent and no video next to it.
  fs::create_directories(dir.path / "novideo");
  write_text((dir.path / "novideo" / "seqinfo.ini").string(), "[Sequence]\nname=novideo\n");
  CHECK_THROWS_WITH(pipeline::FrameSource::open(dir.file("novideo")), Contains(dir.file("novideo")));
}

TEST_CASE("track_io: FrameSource reads an MJPG .avi and a MOT folder holding the video", "[track-io]") {
  TempDir dir("video");
  fs::create_directories(dir.path / "vid");
  const std::string avi = (dir.path / "vid" / "vid.avi").string();
  {
    cv::VideoWriter w(avi, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 12, cv::Size(48, 32));
    REQUIRE(w.isOpened());  // Debian 12 OpenCV 4.6 (FFmpeg backend) writes MJPG .avi
    for (int i = 0; i < 5; ++i) w.write(level_image(30 + 40 * i));
  }
  pipeline::FrameSource src = pipeline::FrameSource::open(avi);
  CHECK(src.kind() == pipeline::FrameSource::Kind::kVideo);
  CHECK(src.frame_count() == 5);
  CHECK(src.fps() == Approx(12));
  CHECK(src.name() == "vid");
  CHECK_THAT(src.describe(), Contains("video") && Contains("5 frames") && Contains("12 fps"));
  cv::Mat img;
  for (int i = 0; i < 5; ++i) {
    REQUIRE(src.next(img));
    CHECK(src.frame_index() == i + 1);
    CHECK(img.size() == cv::Size(48, 32));
    CHECK(std::abs(blue_level(img) - (30 + 40 * i)) <= 4);
  }
  CHECK_FALSE(src.next(img));

  // MOT15 as shipped here: seqinfo.ini + <name>.avi, no img1/; seqinfo's frameRate overrides the container.
  write_text((dir.path / "vid" / "seqinfo.ini").string(), "[Sequence]\nname=vid\nframeRate=7\nseqLength=5\n");
  pipeline::FrameSource seq = pipeline::FrameSource::open(dir.file("vid"));
  CHECK(seq.kind() == pipeline::FrameSource::Kind::kMotSequence);
  CHECK(seq.fps() == 7);
  CHECK(seq.frame_count() == 5);
  int n = 0;
  while (seq.next(img)) ++n;
  CHECK(n == 5);
}

TEST_CASE("track_io: read_detections keeps row order, class column and whitespace separation", "[track-io]") {
  TempDir dir("dets");
  const std::string path = dir.file("det.txt");
  write_text(path,
             "# comment\n"
             "2,-1,10,20,30,40,0.9,1,-1,-1\n"
             "1,-1,1.5,2.5,3.5,4.5,0.8,0\n"
             "\n"
             "2,-1,-5,-6,7,8,-0.5,3\n"  // negative box origin and (DPM-style) negative score are fine
             "1, -1, 100, 200, 10, 20, 0.7, 2,\n");
  auto dets = pipeline::read_detections(path, true);
  REQUIRE(dets.size() == 2);
  REQUIRE(dets[1].size() == 2);
  REQUIRE(dets[2].size() == 2);
  CHECK(dets[1][0].box.x1 == 1.5);
  CHECK(dets[1][0].box.h == 4.5);
  CHECK(dets[1][0].score == 0.8);
  CHECK(dets[1][0].cls == 0);
  CHECK(dets[1][1].box.x1 == 100);
  CHECK(dets[1][1].cls == 2);
  CHECK(dets[2][0].box.w == 30);
  CHECK(dets[2][0].cls == 1);
  CHECK(dets[2][1].box.x1 == -5);
  CHECK(dets[2][1].score == -0.5);
  CHECK(dets[2][1].cls == 3);
  CHECK(std::isnan(dets[2][1].depth));
  CHECK(pipeline::last_frame(dets) == 2);

  // Without the class flag everything is class 0 (column 8 may even be -1, as in MOT17 det.txt).
  write_text(path, "3 -1 1 2 3 4 0.5 -1 -1 -1\n3\t-1\t5\t6\t7\t8\t0.25\n");
  auto ws = pipeline::read_detections(path, false);
  REQUIRE(ws.size() == 1);
  REQUIRE(ws[3].size() == 2);
  CHECK(ws[3][0].cls == 0);
  CHECK(ws[3][1].box.x1 == 5);
  CHECK(ws[3][1].score == 0.25);
  CHECK(pipeline::last_frame(ws) == 3);
  CHECK(pipeline::last_frame({}) == 0);
}

TEST_CASE("track_io: read_detections rejects a missing file", "[track-io]") {
  TempDir dir("dets_missing");
  CHECK_THROWS_WITH(pipeline::read_detections(dir.file("none.txt"), false), Contains(dir.file("none.txt")));
}

TEST_CASE("track_io: read_detections rejects fewer than 7 columns", "[track-io]") {
  TempDir dir("dets_cols");
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9\n1,-1,1,2,3,4\n", 2, "at least 7 columns");
}

TEST_CASE("track_io: read_detections rejects non-numeric and empty fields", "[track-io]") {
  TempDir dir("dets_num");
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9\n\n1,-1,1,abc,3,4,0.9\n", 3, "column 4");
  expect_bad_det(dir, "1,-1,1,,3,4,0.9\n", 1, "empty field");
}

TEST_CASE("track_io: read_detections rejects bad frame numbers", "[track-io]") {
  TempDir dir("dets_frame");
  expect_bad_det(dir, "0,-1,1,2,3,4,0.9\n", 1, "frame");
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9\n2.5,-1,1,2,3,4,0.9\n", 2, "frame");
  expect_bad_det(dir, "-3,-1,1,2,3,4,0.9\n", 1, "frame");
}

TEST_CASE("track_io: read_detections rejects NaN and inf in box or score", "[track-io]") {
  TempDir dir("dets_nan");
  expect_bad_det(dir, "1,-1,nan,2,3,4,0.9\n", 1, "x");
  expect_bad_det(dir, "1,-1,1,2,inf,4,0.9\n", 1, "w");
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9\n1,-1,1,2,3,4,nan\n", 2, "score");
}

TEST_CASE("track_io: read_detections rejects zero and negative sizes", "[track-io]") {
  TempDir dir("dets_size");
  expect_bad_det(dir, "1,-1,1,2,0,4,0.9\n", 1, "w > 0");
  expect_bad_det(dir, "1,-1,1,2,3,-4,0.9\n", 1, "h > 0");
}

TEST_CASE("track_io: read_detections rejects bad classes", "[track-io]") {
  TempDir dir("dets_cls");
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9,-1\n", 1, "class", true);
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9,1.5\n", 1, "class", true);
  expect_bad_det(dir, "1,-1,1,2,3,4,0.9,0\n1,-1,1,2,3,4,0.9\n", 2, "column 8", true);
}

TEST_CASE("track_io: format_result_line writes MOT and VisDrone lines", "[track-io]") {
  auto t = track(7, 10.126, -0.001, 30, 40.5, 0.876, 1);
  CHECK(pipeline::format_result_line(3, t, pipeline::ResultFormat::kMot, false) ==
        "3,7,10.13,0.00,30.00,40.50,0.88,-1,-1,-1");
  CHECK(pipeline::format_result_line(3, t, pipeline::ResultFormat::kMot, true) ==
        "3,7,10.13,0.00,30.00,40.50,0.88,2,-1,-1");
  CHECK(pipeline::format_result_line(3, t, pipeline::ResultFormat::kMot, false, 0) ==
        "3,7,10,0,30,40,1,-1,-1,-1");
  CHECK(pipeline::format_result_line(3, t, pipeline::ResultFormat::kMot, false, 4) ==
        "3,7,10.1260,-0.0010,30.0000,40.5000,0.8760,-1,-1,-1");
  CHECK(pipeline::format_result_line(12, t, pipeline::ResultFormat::kVisDrone, false) ==
        "12,7,10.13,0.00,30.00,40.50,0.88,2,-1,-1");
  // DepthMOT's two VisDrone classes: 0 pedestrian -> 1, 1 vehicles -> 4 (car).
  CHECK(pipeline::format_result_line(12, t, pipeline::ResultFormat::kVisDrone, true, 1, {1, 4}) ==
        "12,7,10.1,0.0,30.0,40.5,0.9,4,-1,-1");
  CHECK_THROWS_AS(
      pipeline::format_result_line(1, track(1, 0, 0, 1, 1, 1, 10), pipeline::ResultFormat::kVisDrone, false),
      std::invalid_argument);
  CHECK_THROWS_AS(pipeline::format_result_line(0, t, pipeline::ResultFormat::kMot, false),
                  std::invalid_argument);
  CHECK_THROWS_AS(
      pipeline::format_result_line(1, track(1, NAN, 0, 1, 1, 1), pipeline::ResultFormat::kMot, false),
      std::invalid_argument);
}

TEST_CASE("track_io: ResultWriter commits atomically with exact content", "[track-io]") {
  TempDir dir("results");
  const std::string path = (dir.path / "sub" / "seq.txt").string();  // parent folder created on commit
  pipeline::ResultWriter w(path, pipeline::ResultFormat::kMot);
  w.add(1, {track(1, 1, 2, 3, 4, 0.5), track(2, 5, 6, 7, 8, 1)});
  w.add(2, {});
  CHECK_THROWS_AS(w.add(3, {track(3, 1, 1, 1, 1, 1), track(4, INFINITY, 1, 1, 1, 1)}), std::invalid_argument);
  w.add(3, {track(1, 1.5, 2, 3, 4, 0.25)});
  CHECK_FALSE(fs::exists(path));  // nothing before commit()
  w.commit();
  const std::string expected =
      "1,1,1.00,2.00,3.00,4.00,0.50,-1,-1,-1\n"
      "1,2,5.00,6.00,7.00,8.00,1.00,-1,-1,-1\n"
      "3,1,1.50,2.00,3.00,4.00,0.25,-1,-1,-1\n";
  CHECK(read_text(path) == expected);
  CHECK(w.num_lines() == 3);
  CHECK(hidden_files(dir.path / "sub") == 0);

  // A second commit rewrites the whole file; an empty writer still produces an (empty) file.
  w.add_line("4,9,0,0,1,1,1,-1,-1,-1");
  w.commit();
  CHECK(read_text(path) == expected + "4,9,0,0,1,1,1,-1,-1,-1\n");
  pipeline::ResultWriter empty(dir.file("empty.txt"), pipeline::ResultFormat::kVisDrone);
  empty.commit();
  CHECK(fs::exists(dir.file("empty.txt")));
  CHECK(fs::file_size(dir.file("empty.txt")) == 0);

  // Failure (target is a folder): the error names the path, the folder survives and no temp file is left.
  fs::create_directories(dir.path / "taken");
  pipeline::ResultWriter bad(dir.file("taken"), pipeline::ResultFormat::kMot);
  bad.add(1, {track(1, 1, 2, 3, 4, 0.5)});
  CHECK_THROWS_WITH(bad.commit(), Contains(dir.file("taken")));
  CHECK(fs::is_directory(dir.path / "taken"));
  CHECK(hidden_files(dir.path) == 0);
}

TEST_CASE("track_io: JsonLinesWriter writes one object per frame, NaN depth as null", "[track-io]") {
  TempDir dir("jsonl");
  const std::string path = dir.file("seq.jsonl");
  pipeline::JsonLinesWriter w(path);
  w.add(1, {track(3, 1, 2, 3, 4, 0.5, 1, 123.456), track(4, 5, 6, 7, 8, 0.75)});
  w.add(2, {});
  w.commit();
  CHECK(read_text(path) ==
        "{\"frame\":1,\"tracks\":[{\"id\":3,\"box\":[1.00,2.00,3.00,4.00],\"score\":0.50,\"class\":1,"
        "\"depth\":123.46},{\"id\":4,\"box\":[5.00,6.00,7.00,8.00],\"score\":0.75,\"class\":0,\"depth\":null}"
        "]}\n"
        "{\"frame\":2,\"tracks\":[]}\n");
  CHECK(w.num_lines() == 2);
  CHECK(hidden_files(dir.path) == 0);
  CHECK_THROWS_AS(w.add(0, {}), std::invalid_argument);
  CHECK(w.num_lines() == 2);
}

TEST_CASE("track_io: Renderer draws id-coloured boxes into an image folder", "[track-io]") {
  TempDir dir("render");
  const std::string out = dir.file("vis");
  pipeline::Renderer r(out, 0);
  CHECK_FALSE(r.is_video());
  const cv::Scalar c7 = pipeline::Renderer::id_color(7);
  CHECK(c7 == pipeline::Renderer::id_color(7));  // stable
  CHECK(c7 != pipeline::Renderer::id_color(8));

  cv::Mat depth_vis = pipeline::Renderer::colorize_depth(cv::Mat(20, 30, CV_32F, cv::Scalar(1.0f)));
  for (int f = 1; f <= 2; ++f) {
    cv::Mat img(120, 160, CV_8UC3, cv::Scalar(128, 128, 128));
    r.draw(img, f, {track(7, 40 + f, 50, 40, 50, 0.9, 0, 250.0)}, &depth_vis);
    // Left edge at mid-height is exactly the id's colour in the drawn frame.
    const cv::Vec3b px = img.at<cv::Vec3b>(75, 40 + f);
    CHECK(cv::Scalar(px[0], px[1], px[2]) == c7);
    r.write(img);
  }
  r.close();
  CHECK(r.frames_written() == 2);
  CHECK(hidden_files(out) == 0);
  cv::Mat back = cv::imread((fs::path(out) / "000002.jpg").string());
  REQUIRE_FALSE(back.empty());
  CHECK(back.size() == cv::Size(160, 120));
  CHECK(fs::exists(fs::path(out) / "000001.jpg"));
  // After JPEG the edge pixel is still close to the id's colour (the background is grey 128).
  const cv::Vec3b px = back.at<cv::Vec3b>(75, 42);
  for (int ch = 0; ch < 3; ++ch) CHECK(std::abs(int(px[ch]) - int(c7[ch])) <= 40);
  CHECK_THROWS_AS(r.write(back), std::logic_error);
}

TEST_CASE("track_io: Renderer writes a video atomically at close()", "[track-io]") {
  TempDir dir("render_video");
  const std::string out = dir.file("vis.avi");
  {
    pipeline::Renderer r(out, 10);
    CHECK(r.is_video());
    cv::Mat img(64, 80, CV_8UC3, cv::Scalar(20, 20, 20));
    for (int f = 1; f <= 3; ++f) {
      cv::Mat frame = img.clone();
      r.draw(frame, f, {track(1, 10, 10 + f, 20, 30, 0.5)});
      r.write(frame);
    }
    CHECK_FALSE(fs::exists(out));  // only the temporary exists before close()
    CHECK_THROWS_AS(r.write(cv::Mat(10, 10, CV_8UC3)), std::invalid_argument);
    r.close();
  }
  REQUIRE(fs::exists(out));
  CHECK(hidden_files(dir.path) == 0);
  pipeline::FrameSource src = pipeline::FrameSource::open(out);
  CHECK(src.frame_count() == 3);

  // A renderer destroyed without close() leaves nothing behind.
  {
    pipeline::Renderer r(dir.file("unfinished.mp4"), 10);
    r.write(cv::Mat(64, 80, CV_8UC3, cv::Scalar(0, 0, 0)));
  }
  CHECK_FALSE(fs::exists(dir.file("unfinished.mp4")));
  CHECK(hidden_files(dir.path) == 0);
  CHECK_THROWS_AS(pipeline::Renderer(dir.file("x.mp4"), 0), std::invalid_argument);
}

TEST_CASE("track_io: colorize_depth returns a CV_8UC3 image of the input size", "[track-io]") {
  cv::Mat disp(24, 40, CV_32F);
  for (int y = 0; y < disp.rows; ++y)
    for (int x = 0; x < disp.cols; ++x) disp.at<float>(y, x) = float(x);
  disp.at<float>(0, 0) = std::numeric_limits<float>::quiet_NaN();
  cv::Mat vis = pipeline::Renderer::colorize_depth(disp);
  CHECK(vis.type() == CV_8UC3);
  CHECK(vis.size() == disp.size());
  CHECK(vis.at<cv::Vec3b>(0, 0) == cv::Vec3b(0, 0, 0));  // non-finite -> black
  // Larger disparity (near) is brighter; the top 5 % saturate to the same colour.
  auto brightness = [&](int x) {
    const cv::Vec3b p = vis.at<cv::Vec3b>(5, x);
    return int(p[0]) + int(p[1]) + int(p[2]);
  };
  CHECK(brightness(30) > brightness(5));
  CHECK(vis.at<cv::Vec3b>(5, 39) == vis.at<cv::Vec3b>(6, 39));
  CHECK_THROWS_AS(pipeline::Renderer::colorize_depth(cv::Mat(4, 4, CV_8UC1)), std::invalid_argument);
  CHECK(pipeline::Renderer::colorize_depth(cv::Mat(8, 8, CV_64F, cv::Scalar(2.0))).type() == CV_8UC3);
}

TEST_CASE("track_io: read_detections takes a UTF-8 BOM, decimal numbers only, and bounded pixel boxes",
          "[track-io]") {
  TempDir dir("dets_text");
  // A byte-order mark before the first row (Windows editors write one) is skipped.
  write_text((dir.path / "bom.txt").string(),
             "\xEF\xBB\xBF"
             "1,-1,1,2,3,4,0.9\n");
  CHECK(pipeline::read_detections((dir.path / "bom.txt").string(), false).at(1).size() == 1);
  // Hex is not a number (strtod read "0x10" as 16); a subnormal is one (strtod called it a range error).
  expect_bad_det(dir, "0x10,-1,1,2,3,4,0.9\n", 1, "column 1: expected a number, got '0x10'");
  expect_bad_det(dir, "1,-1,1,2,3,4,1e-320\n1,-1,1,2,3,4,+0.5\n1,-1,1,2,0x3,4,0.9\n", 3, "column 5");
  // Boxes where areas or aspect ratios overflow (they surfaced as NaN costs deep in the assignment).
  expect_bad_det(dir, "1,-1,1e300,2,1e300,4,0.9\n", 1, "expected a pixel box with |x|, |y|, w, h <= 1e6");
  expect_bad_det(dir, "1,-1,1,2,3,1e-320,0.9\n", 1, "w, h >= 1e-3");
}
