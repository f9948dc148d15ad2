// train/jde_dataset.h: the FairMOT / JDE reader on a tiny tree written by the tests (images via
// cv::imwrite, label files, a .train list, a data config JSON), image header sizes and error messages.

#include <catch2/catch.hpp>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "tests/fixtures.h"
#include "train/jde_dataset.h"

using namespace depthmot;
using depthmot::testing::TempDir;
namespace fs = std::filesystem;

namespace {

void write_image(const std::string& path, int width, int height) {
  fs::create_directories(fs::path(path).parent_path());
  cv::Mat m(height, width, CV_8UC3, cv::Scalar(40, 120, 200));
  REQUIRE(cv::imwrite(path, m));
}

// The thrown message of `f`, which must throw std::runtime_error.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  FAIL("expected a std::runtime_error");
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// ROOT = <tmp>/data, lists in <tmp>/src/data, config in <tmp>/src/cfg (FairMOT's layout).
// seqA: three 64 x 48 JPEGs listed out of order; seqB: two 40 x 30 PNGs without numbers.
struct JdeTree {
  TempDir tmp{"jde"};
  std::string root = tmp.file("data");
  std::string img(const std::string& rel) const { return root + "/MOT/images/train/" + rel; }
  std::string label(const std::string& rel) const { return "data/MOT/labels_with_ids/train/" + rel; }
  JdeTree() {
    for (const char* f : {"seqA/000002.jpg", "seqA/000001.jpg", "seqA/000010.jpg"})
      write_image(img(f), 64, 48);
    for (const char* f : {"seqB/right.png", "seqB/left.png"}) write_image(img(f), 40, 30);
    tmp.write(label("seqA/000001.txt"), "0 3 0.5 0.5 0.25 0.5\n1 -1 0.25 0.75 0.125 0.25\n");
    tmp.write(label("seqA/000010.txt"), "\n2 7 0.1 0.2 0.1 0.2\r\n");  // blank line and CRLF
    tmp.write(label("seqB/left.txt"), "0 5 0.5 0.5 0.5 1.0\n");
    // seqA/000002 and seqB/right have no label file.
    tmp.write("src/data/mot.train",
              "MOT/images/train/seqA/000002.jpg\nMOT/images/train/seqB/right.png\n"
              "MOT/images/train/seqA/000001.jpg\r\n\n" +
                  img("seqB/left.png") + "\n  MOT/images/train/seqA/000010.jpg  \n");
    tmp.write("src/data/mot.val", "MOT/images/train/seqA/000001.jpg\n");
    tmp.write("src/cfg/data.json",
              "{\n  \"root\": \"../data\",\n  \"train\": {\"mot\": \"./data/mot.train\"},\n"
              "  \"test\": {\"mot_val\": \"data/mot.val\"},\n  \"note\": [1, 2.5e3, {\"k\": null}, true],\n"
              "  \"version\": -3\n}\n");
  }
};

}  // namespace

TEST_CASE("jde dataset: boxes in pixels, missing labels, ids and sequences from a data config", "[dataset]") {
  JdeTree t;
  const train::DatasetIndex idx = train::read_jde(t.tmp.file("src/cfg/data.json"), t.tmp.file("src"));
  CHECK(idx.layout == "jde");
  CHECK(idx.num_frames() == 5);
  REQUIRE(idx.sequences.size() == 2);
  const train::SequenceRecord& a = idx.sequences[0];
  const train::SequenceRecord& b = idx.sequences[1];
  CHECK(a.name == "seqA");
  CHECK(b.name == "seqB");
  CHECK(a.dir == fs::path(t.img("seqA")).lexically_normal().string());
  CHECK(a.width == 64);
  CHECK(a.height == 48);
  CHECK(b.width == 40);
  CHECK(b.height == 30);

  // seqA sorted by file number, frame = that number.
  REQUIRE(a.frames.size() == 3);
  CHECK(a.frames[0].frame == 1);
  CHECK(a.frames[1].frame == 2);
  CHECK(a.frames[2].frame == 10);
  CHECK(fs::path(a.frames[0].image).filename() == "000001.jpg");
  REQUIRE(a.frames[0].boxes.size() == 2);
  const train::Annotation& b0 = a.frames[0].boxes[0];
  CHECK(b0.x == Approx(24));  // (0.5 - 0.125) * 64
  CHECK(b0.y == Approx(12));  // (0.5 - 0.25) * 48
  CHECK(b0.w == Approx(16));
  CHECK(b0.h == Approx(24));
  CHECK(b0.cls == 0);
  CHECK(b0.id == 3);
  const train::Annotation& b1 = a.frames[0].boxes[1];
  CHECK(b1.x == Approx(12));
  CHECK(b1.y == Approx(30));
  CHECK(b1.w == Approx(8));
  CHECK(b1.h == Approx(12));
  CHECK(b1.cls == 1);
  CHECK(b1.id == -1);
  CHECK(a.frames[1].boxes.empty());  // no label file
  REQUIRE(a.frames[2].boxes.size() == 1);
  CHECK(a.frames[2].boxes[0].x == Approx(3.2));  // (0.1 - 0.05) * 64
  CHECK(a.frames[2].boxes[0].id == 7);

  // seqB: no numbers in the names, so list order (right, then the absolute left) with frames 1, 2.
  REQUIRE(b.frames.size() == 2);
  CHECK(fs::path(b.frames[0].image).filename() == "right.png");
  CHECK(b.frames[0].frame == 1);
  CHECK(b.frames[0].boxes.empty());
  CHECK(b.frames[1].frame == 2);
  REQUIRE(b.frames[1].boxes.size() == 1);
  CHECK(b.frames[1].boxes[0].x == Approx(10));
  CHECK(b.frames[1].boxes[0].h == Approx(30));

  // Another split, and the parsed config itself.
  train::JdeOptions test;
  test.split = "test";
  CHECK(train::read_jde(t.tmp.file("src/cfg/data.json"), t.tmp.file("src"), test).num_frames() == 1);
  const train::JdeConfig cfg = train::read_jde_config(t.tmp.file("src/cfg/data.json"));
  CHECK(cfg.root == "../data");
  REQUIRE(cfg.splits.size() == 2);
  CHECK(cfg.splits[0].first == "train");
  CHECK(cfg.splits[0].second.at(0).second == "./data/mot.train");

  // One list and a root directly.
  const train::DatasetIndex one = train::read_jde_list(t.tmp.file("src/data/mot.train"), t.root);
  CHECK(one.num_frames() == 5);
  CHECK(one.sequences.size() == 2);
}

TEST_CASE("jde dataset: label paths and image header sizes for JPEG / PNG / BMP", "[dataset]") {
  CHECK(train::jde_label_path("/d/MOT/images/train/s1/000001.jpg") ==
        "/d/MOT/labels_with_ids/train/s1/000001.txt");
  CHECK(train::jde_label_path("x/images/a/images/b/img01.PNG") == "x/images/a/labels_with_ids/b/img01.txt");
  CHECK(train::jde_label_path("r/images/s/f.jpeg") == "r/labels_with_ids/s/f.txt");
  CHECK_THROWS_AS(train::jde_label_path("/d/pictures/s/1.jpg"), std::runtime_error);

  TempDir tmp("jde_hdr");
  struct Case {
    const char* name;
    int w, h;
  };
  for (const Case& c :
       {Case{"a.jpg", 65, 33}, Case{"b.png", 41, 29}, Case{"c.bmp", 17, 9}, Case{"d.jpeg", 300, 7}}) {
    INFO(c.name);
    const std::string path = tmp.file(c.name);
    write_image(path, c.w, c.h);
    train::ImageSize s;
    REQUIRE(train::read_image_header(path, &s));
    CHECK(s.width == c.w);
    CHECK(s.height == c.h);
    const cv::Mat decoded = cv::imread(path);
    CHECK(decoded.cols == s.width);
    CHECK(decoded.rows == s.height);
  }
  // A progressive JPEG has its size in an SOF2 segment.
  const cv::Mat img(21, 34, CV_8UC1, cv::Scalar(90));
  REQUIRE(cv::imwrite(tmp.file("p.jpg"), img, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  train::ImageSize p;
  REQUIRE(train::read_image_header(tmp.file("p.jpg"), &p));
  CHECK(p.width == 34);
  CHECK(p.height == 21);
  // Other formats are refused (OpenCV would try all its decoders on them, see core/io/image_header.h);
  // garbage and missing files throw with the path.
  write_image(tmp.file("e.ppm"), 13, 11);
  train::ImageSize s;
  CHECK_FALSE(train::read_image_header(tmp.file("e.ppm"), &s));
  CHECK(contains(error_of([&] { train::image_size(tmp.file("e.ppm")); }),
                 "e.ppm: not a JPEG, PNG or BMP image"));
  tmp.write("junk.jpg", "\xFF\xD8 not really a jpeg");
  CHECK_FALSE(train::read_image_header(tmp.file("junk.jpg"), &s));
  // A JPEG / PNG / BMP signature without a readable size is refused before OpenCV sees it
  // (core::io::check_image_size), other content that OpenCV cannot decode is an unreadable image.
  CHECK(contains(error_of([&] { train::image_size(tmp.file("junk.jpg")); }),
                 "junk.jpg: a JPEG, PNG or BMP file whose header gives no valid image size"));
  tmp.write("junk.png", "not an image at all");
  CHECK(contains(error_of([&] { train::image_size(tmp.file("junk.png")); }),
                 "junk.png: not a JPEG, PNG or BMP image"));
  CHECK(contains(error_of([&] { train::image_size(tmp.file("none.png")); }), "none.png: missing image"));
}

TEST_CASE("jde dataset: malformed label lines and missing images name the file and line", "[dataset]") {
  JdeTree t;
  t.tmp.write(t.label("seqA/000001.txt"),
              "0 3 0.5 0.5 0.25 0.5\n0 4 0.5 0.5 0.1\n1.5 2 0.1 0.1 0.1 0.1\n0 x 0.1 0.1 0.1 0.1\n"
              "0 -2 0.1 0.1 0.1 0.1\n0 1 0.1 0.1 -0.1 0.1\n2.0 8 0.5 0.5 0.5 0.5\n");
  const std::string json = t.tmp.file("src/cfg/data.json"), base = t.tmp.file("src");
  const std::string msg = error_of([&] { train::read_jde(json, base); });
  CHECK(contains(msg, "labels_with_ids/train/seqA/000001.txt:2: expected 6 fields"));

  train::JdeOptions skip;
  skip.skip_bad = true;
  const train::DatasetIndex idx = train::read_jde(json, base, skip);
  CHECK(idx.report.skipped_rows == 5);
  REQUIRE(idx.report.messages.size() == 5);
  CHECK(contains(idx.report.messages[1], "000001.txt:3: expected a non-negative integer class"));
  CHECK(contains(idx.report.messages[2], "000001.txt:4: expected a number, got 'x'"));
  CHECK(contains(idx.report.messages[3], "000001.txt:5: expected an integer id >= -1"));
  CHECK(contains(idx.report.messages[4], "000001.txt:6: expected w, h >= 0"));
  const auto& boxes = idx.sequences[0].frames[0].boxes;
  REQUIRE(boxes.size() == 2);
  CHECK(boxes[1].cls == 2);
  CHECK(boxes[1].id == 8);

  // A listed image that does not exist.
  fs::remove(t.img("seqA/000002.jpg"));
  t.tmp.write(t.label("seqA/000001.txt"), "0 3 0.5 0.5 0.25 0.5\n");
  CHECK(
      contains(error_of([&] { train::read_jde(json, base); }), "seqA/000002.jpg: missing image (listed in"));
  const train::DatasetIndex partial = train::read_jde(json, base, skip);
  CHECK(partial.report.skipped_frames == 1);
  CHECK(partial.num_frames() == 4);
  // Missing list and config files.
  CHECK(contains(error_of([&] { train::read_jde_list(t.tmp.file("nope.train"), t.root); }),
                 "nope.train: missing image list file"));
  CHECK(contains(error_of([&] { train::read_jde(t.tmp.file("nope.json")); }),
                 "nope.json: missing data config"));
}

TEST_CASE("jde dataset: JSON errors give the file, line and column", "[dataset]") {
  TempDir tmp("jde_json");
  auto err = [&](const std::string& text) {
    const std::string path = tmp.write("c.json", text);
    return error_of([&] { train::read_jde_config(path); });
  };
  CHECK(contains(err("{\n  \"root\": \"r\",\n  \"train\": {\"a\": \"b\",}\n}"),
                 "c.json:3:22: expected a string key"));
  CHECK(contains(err("{\"root\": \"r\" \"train\": {}}"), "c.json:1:14: expected ',' or '}' in an object"));
  CHECK(contains(err("{\"root\": \"r\", \"train\": {\"a\": 12}}"),
                 "c.json:1:30: \"train\".\"a\": expected a list file path string, got a number"));
  CHECK(contains(err("{\"root\": [\"r\"]}"), "\"root\": expected a string, got an array"));
  CHECK(contains(err("{\"train\": {}}"), "c.json: no \"root\" key"));
  CHECK(contains(err("[1, 2]"), "c.json:1:1: expected a JSON object at the top level"));
  CHECK(
      contains(err("{\"root\": \"r\", \"x\": 1.}"), "c.json:1:22: expected a digit after the decimal point"));
  CHECK(contains(err("{\"root\": \"unterminated}"), "c.json:1:24: unterminated string"));
  CHECK(contains(err("{\"root\": \"r\"} extra"),
                 "c.json:1:15: unexpected character after the top-level value"));
  CHECK(contains(err("{\"root\": \"r\", "), "c.json:1:15: expected a string key"));

  // Escapes are decoded; a missing split lists the available ones.
  const std::string ok =
      tmp.write("ok.json", "{\"root\": \"a\\/b\\u00e9\\n\", \"train\": {\"x\": \"l.train\"}}");
  CHECK(train::read_jde_config(ok).root == "a/b\xC3\xA9\n");
  train::JdeOptions o;
  o.split = "test";
  CHECK(contains(error_of([&] { train::read_jde(ok, tmp.path.string(), o); }),
                 "ok.json: no split \"test\" (has: train)"));
}
