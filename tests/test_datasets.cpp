// Dataset readers (train/datasets.h), training triplets (train/samples.h) and the batch loader
// (train/loader.h) on tiny look-alike datasets written into temp folders in the real on-disk layouts.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "fixtures.h"
#include "train/datasets.h"
#include "train/loader.h"
#include "train/samples.h"
#include "train/targets.h"

using namespace depthmot;
using namespace depthmot::train;
namespace fs = std::filesystem;

namespace {

// A w x h BGR image of seeded noise (so frames differ and flips are visible).
void write_image(const std::string& path, int w, int h, uint32_t seed) {
  fs::create_directories(fs::path(path).parent_path());
  cv::Mat img(h, w, CV_8UC3);
  std::mt19937 rng(seed);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w * 3; ++x) img.ptr<uint8_t>(y)[x] = uint8_t(rng() % 200 + 28);
  REQUIRE(cv::imwrite(path, img));
}

std::string frame_name(int n, int digits, const std::string& prefix, const std::string& ext) {
  std::string s = std::to_string(n);
  return prefix + std::string(size_t(digits) - s.size(), '0') + s + ext;
}

// ROOT/sequences/<seq>/0000001.<ext>... and ROOT/annotations/<seq>.txt.
void write_visdrone_seq(const testing::TempDir& dir, const std::string& seq, int frames,
                        const std::string& rows, int w = 40, int h = 20, const std::string& ext = ".jpg") {
  for (int f = 1; f <= frames; ++f)
    write_image(dir.file("sequences/" + seq + "/" + frame_name(f, 7, "", ext)), w, h,
                uint32_t(f * 7 + seq.size()));
  dir.write("annotations/" + seq + ".txt", rows);
}

bool same_bytes(const core::Tensor& a, const core::Tensor& b) {
  if (a.sizes() != b.sizes() || a.dtype() != b.dtype()) return false;
  const size_t bytes = size_t(a.numel()) * core::dtype_size(a.dtype());
  return std::memcmp(a.raw_data(), b.raw_data(), bytes) == 0;
}

DatasetIndex one_sequence(const std::string& name, const std::vector<std::string>& images) {
  DatasetIndex index;
  index.layout = "test";
  SequenceRecord seq;
  seq.name = name;
  for (size_t i = 0; i < images.size(); ++i) {
    FrameRecord f;
    f.frame = int(i) + 1;
    f.image = images[i];
    seq.frames.push_back(f);
  }
  index.sequences.push_back(seq);
  return index;
}

SampleOptions small_options() {
  SampleOptions o;
  o.width = 16, o.height = 16, o.max_objs = 8;
  o.class_map = single_class_map({0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11});
  return o;
}

}  // namespace

TEST_CASE("visdrone dataset: id-sorted rows grouped by frame, ignore regions, class filter", "[dataset]") {
  testing::TempDir dir("ds_visdrone");
  // Sorted by id then frame, as the real files: an ignored region (id 0), a pedestrian, "people", an
  // "others" box and a score-0 car.
  write_visdrone_seq(dir, "uav0000001_00000_v", 3,
                     "1,0,0,0,5,5,0,0,0,0\n1,1,1,1,4,6,1,1,0,0\n2,1,2,1,4,6,1,1,0,1\n3,1,3,1,4,6,1,1,0,2\n"
                     "1,2,9,9,3,3,1,2,0,0\n2,3,5,5,2,2,1,11,0,0\n3,4,6,6,8,4,0,4,0,0\n");
  const DatasetIndex index = load_visdrone(dir.path.string());
  REQUIRE(index.layout == "visdrone");
  REQUIRE(index.sequences.size() == 1);
  const SequenceRecord& seq = index.sequences[0];
  REQUIRE(seq.frames.size() == 3);
  CHECK(seq.frames[0].frame == 1);
  CHECK(fs::path(seq.frames[2].image).filename() == "0000003.jpg");
  REQUIRE(seq.frames[0].boxes.size() == 2);
  CHECK(seq.frames[0].boxes[0].id == 1);
  CHECK(seq.frames[0].boxes[1].id == 2);
  CHECK(seq.frames[0].boxes[1].cls == 2);
  REQUIRE(seq.frames[0].ignore.size() == 1);
  CHECK(seq.frames[0].ignore[0].cls == 0);
  REQUIRE(seq.frames[1].boxes.size() == 1);
  CHECK(seq.frames[1].boxes[0].x == 2);
  CHECK(seq.frames[1].boxes[0].occlusion == 1);
  REQUIRE(seq.frames[1].ignore.size() == 1);
  CHECK(seq.frames[1].ignore[0].cls == 11);
  REQUIRE(seq.frames[2].boxes.size() == 1);
  REQUIRE(seq.frames[2].ignore.size() == 1);
  CHECK(seq.frames[2].ignore[0].cls == 4);  // score 0
  CHECK(seq.frames[2].ignore[0].score == 0);

  DatasetOptions only5;
  only5.visdrone_evaluated_only = true;
  const DatasetIndex filtered = load_visdrone(dir.path.string(), only5);
  REQUIRE(filtered.sequences[0].frames[0].boxes.size() == 1);  // "people" (2) dropped
  CHECK(filtered.sequences[0].frames[0].boxes[0].cls == 1);
  CHECK(filtered.sequences[0].frames[0].ignore.size() == 1);
}

TEST_CASE("uavdt dataset: layout, ignore file, GT folder option and splits", "[dataset]") {
  CHECK(uavdt_split("all").size() == 50);
  CHECK(uavdt_split("official-train").size() == 30);
  CHECK(uavdt_split("official-test").size() == 20);
  CHECK(uavdt_split("depthmot-train").size() == 40);
  CHECK(uavdt_split("depthmot-test").size() == 10);
  const std::vector<std::string> official_train = uavdt_split("official-train");
  const std::set<std::string> train(official_train.begin(), official_train.end());
  for (const auto& s : uavdt_split("official-test")) CHECK(train.count(s) == 0);
  CHECK_THROWS_AS(uavdt_split("trainval"), std::invalid_argument);

  testing::TempDir dir("ds_uavdt");
  for (const std::string seq : {"M0101", "M0203"})
    for (int f = 1; f <= 2; ++f)
      write_image(dir.file("UAV-benchmark-M/" + seq + "/" + frame_name(f, 6, "img", ".jpg")), 32, 16,
                  uint32_t(f));
  const std::string gt = "UAV-benchmark-MOTD_v1.0/GT/";
  dir.write(gt + "M0101_gt_whole.txt", "1,1,2,3,4,5,1,1,1\n2,1,3,3,4,5,2,3,2\n1,2,10,4,6,6,1,1,3\n");
  dir.write(gt + "M0101_gt_ignore.txt", "1,-1,20,0,8,8,-1,-1,-1\n");
  dir.write(gt + "M0203_gt_whole.txt", "2,7,1,1,5,5,1,1,1\n");

  const DatasetIndex all = load_uavdt(dir.path.string());
  REQUIRE(all.sequences.size() == 2);
  const SequenceRecord& m0101 = all.sequences[0];
  CHECK(m0101.name == "M0101");
  REQUIRE(m0101.frames[0].boxes.size() == 2);
  CHECK(m0101.frames[0].boxes[1].cls == 3);
  CHECK(m0101.frames[1].boxes[0].truncation == 2);  // out_of_view
  CHECK(m0101.frames[1].boxes[0].occlusion == 3);
  REQUIRE(m0101.frames[0].ignore.size() == 1);
  CHECK(m0101.frames[0].ignore[0].x == 20);
  CHECK(all.sequences[1].frames[0].boxes.empty());

  // A split names sequences that this look-alike lacks: an error, or skipped and counted.
  DatasetOptions test;
  test.uavdt_split = "official-test";
  CHECK_THROWS_WITH(load_uavdt(dir.path.string(), test), Catch::Contains("M0205"));
  test.skip_bad = true;
  const DatasetIndex official = load_uavdt(dir.path.string(), test);
  REQUIRE(official.sequences.size() == 1);
  CHECK(official.sequences[0].name == "M0203");
  CHECK(official.report.skipped_sequences == 19);
  test.uavdt_split = "depthmot-test";
  CHECK(load_uavdt(dir.path.string(), test).sequences.size() == 2);

  // The GT folder elsewhere.
  fs::rename(dir.file("UAV-benchmark-MOTD_v1.0"), dir.file("labels"));
  CHECK_THROWS_WITH(load_uavdt(dir.path.string()), Catch::Contains("GT"));
  DatasetOptions moved;
  moved.uavdt_gt_dir = dir.file("labels/GT");
  CHECK(load_uavdt(dir.path.string(), moved).num_frames() == 4);
}

TEST_CASE("mot dataset: seqinfo.ini, conf flag, classes and visibility", "[dataset]") {
  testing::TempDir dir("ds_mot");
  dir.write("MOT17-02/seqinfo.ini",
            "[Sequence]\nname=MOT17-02\nimDir=img1\nframeRate=25\nseqLength=3\nimWidth=24\nimHeight=16\n"
            "imExt=.jpg\n");
  for (int f = 1; f <= 3; ++f)
    write_image(dir.file("MOT17-02/img1/" + frame_name(f, 6, "", ".jpg")), 24, 16, 1);
  dir.write("MOT17-02/gt/gt.txt",
            "1,1,1,2,5,6,1,1,0.9\n1,2,3,3,4,4,0,1,1.0\n2,3,4,4,5,5,1,7,0.5\n3,4,1,1,3,3,1,1,0.1\n"
            "3,5,8,8,4,4,1,-1,-1,-1\n");  // the last row as MOT15 (world coordinates)
  const DatasetIndex index = load_mot(dir.path.string());
  REQUIRE(index.sequences.size() == 1);
  const SequenceRecord& seq = index.sequences[0];
  CHECK(seq.frame_rate == 25);
  CHECK(seq.width == 24);
  CHECK(seq.height == 16);
  REQUIRE(seq.frames[0].boxes.size() == 1);
  CHECK(seq.frames[0].boxes[0].visibility_pct == 90);
  REQUIRE(seq.frames[0].ignore.size() == 1);  // conf 0
  CHECK(seq.frames[0].ignore[0].id == 2);
  CHECK(seq.frames[1].boxes.size() == 1);

  DatasetOptions o;
  o.mot_classes = {1};
  o.mot_min_visibility = 0.25f;
  const DatasetIndex strict = load_mot(dir.path.string(), o);
  CHECK(strict.sequences[0].frames[1].boxes.empty());  // class 7
  CHECK(strict.sequences[0].frames[1].ignore.size() == 1);
  CHECK(seq.frames[2].boxes.size() == 2);
  CHECK(seq.frames[2].boxes[1].visibility_pct == -1);
  o.mot_classes = {};
  const DatasetIndex visible = load_mot(dir.path.string(), o);
  REQUIRE(visible.sequences[0].frames[2].boxes.size() == 1);  // visibility 0.1 goes to ignore
  CHECK(visible.sequences[0].frames[2].boxes[0].id == 5);     // MOT15: unknown visibility is kept
  CHECK(load_dataset("mot", dir.path.string()).num_frames() == 3);
  CHECK_THROWS_AS(load_dataset("kitti", dir.path.string()), std::invalid_argument);
}

TEST_CASE("dataset images of any extension, frame numbers from digits, .png triplets", "[dataset]") {
  testing::TempDir dir("ds_ext");
  write_image(dir.file("a/frame_0003.PNG"), 8, 8, 1);
  write_image(dir.file("a/frame_0001.jpeg"), 8, 8, 2);
  write_image(dir.file("a/frame_0002.bmp"), 8, 8, 3);
  dir.write("a/notes.txt", "not an image");
  const auto images = list_frame_images(dir.file("a"));
  REQUIRE(images.size() == 3);
  CHECK(images[0].first == 1);
  CHECK(fs::path(images[0].second).filename() == "frame_0001.jpeg");
  CHECK(images[2].first == 3);
  write_image(dir.file("a/3.jpg"), 8, 8, 4);
  CHECK_THROWS_WITH(list_frame_images(dir.file("a")), Catch::Contains("two images"));

  // A VisDrone-layout sequence stored as .png: neighbours use the real files, not a guessed extension.
  write_visdrone_seq(dir, "pngseq", 3, "2,1,4,2,8,8,1,4,0,0\n", 40, 20, ".png");
  const DatasetIndex index = load_visdrone(dir.path.string());
  const auto refs = make_sample_refs(index, small_options());
  REQUIRE(refs.size() == 1);
  const TrainingSample s = load_sample(index, refs[0], small_options(), 0, 0);
  CHECK(s.frame_numbers == std::array<int, 3>{1, 2, 3});
  CHECK(s.images[0].sizes() == core::Shape{3, 16, 16});
  CHECK_FALSE(same_bytes(s.images[0], s.images[2]));
  CHECK(s.boxes.size() == 1);
}

TEST_CASE("dataset errors name the file and line, skip_bad counts them", "[dataset]") {
  testing::TempDir dir("ds_errors");
  const std::vector<std::pair<std::string, std::string>> bad_rows = {
      {"1,1,1,1,x,4,1,1,0,0", "non-numeric"},           {"1,1,1,1,4,4,1,1", "columns"},
      {"1,1,1,1,0,4,1,1,0,0", "non-positive"},          {"0,1,1,1,4,4,1,1,0,0", "< 1"},
      {"9,1,1,1,4,4,1,1,0,0", "beyond the last image"},
  };
  std::string all_rows = "1,5,1,1,4,4,1,1,0,0\n";
  for (const auto& [row, reason] : bad_rows) {
    write_visdrone_seq(dir, "s", 2, "1,5,1,1,4,4,1,1,0,0\n" + row + "\n");
    CHECK_THROWS_WITH(load_visdrone(dir.path.string()),
                      Catch::Contains(dir.file("annotations/s.txt") + ":2: ") && Catch::Contains(reason));
    all_rows += row + "\n";
  }
  dir.write("annotations/s.txt", all_rows);
  DatasetOptions skip;
  skip.skip_bad = true;
  skip.max_messages = 3;
  const DatasetIndex index = load_visdrone(dir.path.string(), skip);
  CHECK(index.report.skipped_rows == 5);
  REQUIRE(index.report.messages.size() == 3);
  CHECK_THAT(index.report.messages[2], Catch::Contains("s.txt:4:"));
  CHECK(index.sequences[0].frames[0].boxes.size() == 1);

  // An empty sequence and a missing annotation file: errors, or skipped sequences.
  dir.write("annotations/s.txt", "1,5,1,1,4,4,1,1,0,0\n");
  dir.write("annotations/empty.txt", "");
  fs::create_directories(dir.file("sequences/empty"));
  CHECK_THROWS_WITH(load_visdrone(dir.path.string()), Catch::Contains("has no image"));
  write_image(dir.file("sequences/noann/0000001.jpg"), 8, 8, 1);
  fs::remove(dir.file("annotations/empty.txt"));
  fs::remove(dir.file("sequences/empty"));
  CHECK_THROWS_WITH(load_visdrone(dir.path.string()), Catch::Contains(dir.file("annotations/noann.txt")));
  fs::create_directories(dir.file("sequences/empty"));
  dir.write("annotations/empty.txt", "");
  const DatasetIndex partial = load_visdrone(dir.path.string(), skip);
  REQUIRE(partial.sequences.size() == 1);
  CHECK(partial.sequences[0].name == "s");
  CHECK(partial.report.skipped_sequences == 2);
  CHECK_THROWS_WITH(load_visdrone(dir.file("nowhere"), skip), Catch::Contains("nowhere"));
}

TEST_CASE("dataset triplets at sequence ends: clamp and skip, frame gap", "[dataset]") {
  DatasetIndex index = one_sequence("s", {"1", "2", "3", "4", "5"});
  SampleOptions o;
  auto centres = [&](const std::vector<SampleRef>& refs) {
    std::vector<std::array<int, 3>> out;
    for (const auto& r : refs) out.push_back(r.frames);
    return out;
  };
  o.ends = NeighbourPolicy::Skip;
  CHECK(centres(make_sample_refs(index, o)) ==
        std::vector<std::array<int, 3>>{{0, 1, 2}, {1, 2, 3}, {2, 3, 4}});
  o.ends = NeighbourPolicy::Clamp;
  const auto clamped = centres(make_sample_refs(index, o));
  REQUIRE(clamped.size() == 5);
  CHECK(clamped.front() == std::array<int, 3>{0, 0, 1});
  CHECK(clamped.back() == std::array<int, 3>{3, 4, 4});
  o.frame_gap = 2;
  const auto gap2 = centres(make_sample_refs(index, o));
  CHECK(gap2[0] == std::array<int, 3>{0, 0, 2});
  CHECK(gap2[1] == std::array<int, 3>{0, 1, 3});
  o.ends = NeighbourPolicy::Skip;
  CHECK(centres(make_sample_refs(index, o)) == std::vector<std::array<int, 3>>{{0, 2, 4}});
  // A missing image (frame 3) breaks the neighbours of frames 2 and 4.
  index.sequences[0].frames.erase(index.sequences[0].frames.begin() + 2);
  o.frame_gap = 1;
  CHECK(make_sample_refs(index, o).empty());
}

TEST_CASE("dataset letterbox and plain resize transform boxes and K exactly", "[dataset]") {
  const ResizeMap hd = resize_map(1920, 1080, ResizeMode::Letterbox, 1088, 608);
  CHECK(hd.new_w == 1081);  // round(1920 * 608 / 1080) = round(1080.89)
  CHECK(hd.new_h == 608);
  CHECK(hd.left == 3);  // dw = 3.5, round(3.4)
  CHECK(hd.top == 0);
  const ResizeMap plain = resize_map(1920, 1080, ResizeMode::Plain, 1088, 608);
  CHECK(plain.sx == Approx(1088.0 / 1920));
  CHECK(plain.sy == Approx(608.0 / 1080));

  testing::TempDir dir("ds_resize");
  std::vector<std::string> files;
  for (int f = 1; f <= 3; ++f) {
    files.push_back(dir.file(frame_name(f, 3, "", ".png")));
    write_image(files.back(), 40, 20, uint32_t(f));
  }
  DatasetIndex index = one_sequence("s", files);
  Annotation a;
  a.x = 10, a.y = 5, a.w = 20, a.h = 10, a.cls = 0, a.id = 3;
  index.sequences[0].frames[1].boxes = {a};
  const SampleRef ref{0, {0, 1, 2}};

  SampleOptions o = small_options();
  o.resize = ResizeMode::Letterbox;  // 40x20 -> 16x8 content, 4 px grey top and bottom
  TrainingSample s = load_sample(index, ref, o, 0, 0);
  REQUIRE(s.boxes.size() == 1);
  CHECK(s.boxes[0].x == Approx(4.0f));
  CHECK(s.boxes[0].y == Approx(6.0f));
  CHECK(s.boxes[0].w == Approx(8.0f));
  CHECK(s.boxes[0].h == Approx(4.0f));
  CHECK(s.images[1].at({0, 0, 5}) == Approx(128.0 / 255));  // border: 127.5 saturated to 128
  CHECK(s.images[1].at({2, 15, 0}) == Approx(128.0 / 255));
  CHECK(s.K.at({0, 0}) == Approx(0.58 * 16));
  CHECK(s.K.at({1, 1}) == Approx(1.92 * 20 * 0.4));
  CHECK(s.K.at({1, 2}) == Approx(8.0));

  o.resize = ResizeMode::Plain;
  s = load_sample(index, ref, o, 0, 0);
  CHECK(s.boxes[0].x == Approx(4.0f));
  CHECK(s.boxes[0].y == Approx(4.0f));
  CHECK(s.boxes[0].w == Approx(8.0f));
  CHECK(s.boxes[0].h == Approx(8.0f));
  CHECK(s.K.at({0, 0}) == Approx(0.58 * 16));
  CHECK(s.K.at({1, 1}) == Approx(1.92 * 16));
  CHECK(s.K.at({0, 2}) == Approx(8.0));
  CHECK(s.orig_w == 40);
  CHECK(s.orig_h == 20);
}

TEST_CASE("dataset flip applies to all three frames, the boxes and K", "[dataset]") {
  testing::TempDir dir("ds_flip");
  std::vector<std::string> files;
  for (int f = 1; f <= 3; ++f) {
    files.push_back(dir.file(frame_name(f, 3, "", ".png")));
    write_image(files.back(), 16, 16, uint32_t(f));
  }
  DatasetIndex index = one_sequence("s", files);
  Annotation a;
  a.x = 2, a.y = 3, a.w = 5, a.h = 4;
  index.sequences[0].frames[1].boxes = {a};
  SampleOptions o = small_options();
  o.intrinsics = {0.5, 0.5, 0.25, 0.5};  // cx = 4 px: the flip moves it to 12
  const SampleRef ref{0, {0, 1, 2}};
  const TrainingSample plain = load_sample(index, ref, o, 0, 0);
  o.flip = true;
  o.flip_prob = 1;
  const TrainingSample flipped = load_sample(index, ref, o, 0, 0);
  REQUIRE(flipped.flipped);
  for (size_t k = 0; k < 3; ++k)
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t y = 0; y < 16; y += 5)
        for (int64_t x = 0; x < 16; ++x)
          REQUIRE(flipped.images[k].at({c, y, x}) == plain.images[k].at({c, y, 15 - x}));
  REQUIRE(flipped.boxes.size() == 1);
  CHECK(flipped.boxes[0].x == Approx(16 - 2 - 5));
  CHECK(flipped.boxes[0].y == Approx(3));
  CHECK(plain.K.at({0, 2}) == Approx(4));
  CHECK(flipped.K.at({0, 2}) == Approx(12));
  CHECK(flipped.K.at({0, 0}) == plain.K.at({0, 0}));
}

TEST_CASE("dataset hsv jitter uses the same factors for the three frames", "[dataset]") {
  testing::TempDir dir("ds_hsv");
  const std::string file = dir.file("001.png");
  write_image(file, 16, 16, 9);
  const DatasetIndex index = one_sequence("s", {file, file, file});  // three identical frames
  SampleOptions o = small_options();
  const TrainingSample plain = load_sample(index, {0, {0, 1, 2}}, o, 0, 0);
  o.hsv = true;
  int changed = 0;
  for (int64_t i = 0; i < 4; ++i) {
    const TrainingSample s = load_sample(index, {0, {0, 1, 2}}, o, 0, i);
    CHECK(same_bytes(s.images[0], s.images[1]));
    CHECK(same_bytes(s.images[1], s.images[2]));
    changed += same_bytes(s.images[1], plain.images[1]) ? 0 : 1;
    CHECK(same_bytes(s.images[1], load_sample(index, {0, {0, 1, 2}}, o, 0, i).images[1]));  // seeded
  }
  CHECK(changed >= 3);
}

TEST_CASE("dataset appearance: contrast, grayscale and blur alike on the three frames, geometry untouched",
          "[dataset]") {
  testing::TempDir dir("ds_appearance");
  const std::string file = dir.file("001.png");
  write_image(file, 32, 32, 5);
  DatasetIndex index = one_sequence("s", {file, file, file});  // three identical frames
  Annotation a;
  a.x = 4, a.y = 6, a.w = 10, a.h = 12;
  index.sequences[0].frames[1].boxes = {a};
  SampleOptions o = small_options();
  o.width = o.height = 32;
  o.hsv = true;
  const TrainingSample plain = load_sample(index, {0, {0, 1, 2}}, o, 0, 3);
  o.appearance_prob = 0;  // off: the samples of earlier versions, draw for draw
  CHECK(same_bytes(load_sample(index, {0, {0, 1, 2}}, o, 0, 3).images[1], plain.images[1]));
  o.appearance_prob = 1;  // every part on
  auto mean = [](const core::Tensor& t, bool luminance) {
    double sum = 0;
    const float* p = t.data<float>();
    const int64_t n = t.size(1) * t.size(2);
    const double w[3] = {0.299, 0.587, 0.114};
    for (int c = 0; c < 3; ++c)
      for (int64_t i = 0; i < n; ++i) sum += (luminance ? w[c] : 1.0 / 3) * p[c * n + i];
    return sum / double(n);
  };
  for (int64_t i = 0; i < 3; ++i) {
    const TrainingSample s = load_sample(index, {0, {0, 1, 2}}, o, 0, i);
    const TrainingSample base = [&] {
      SampleOptions p = o;
      p.appearance_prob = 0;
      return load_sample(index, {0, {0, 1, 2}}, p, 0, i);
    }();
    CHECK(same_bytes(s.images[0], s.images[1]));
    CHECK(same_bytes(s.images[1], s.images[2]));
    CHECK(same_bytes(s.images[1], load_sample(index, {0, {0, 1, 2}}, o, 0, i).images[1]));  // seeded
    CHECK_FALSE(same_bytes(s.images[1], base.images[1]));
    const core::Tensor& img = s.images[1];
    int coloured = 0;
    for (int64_t y = 0; y < 32; ++y)
      for (int64_t x = 0; x < 32; ++x)
        coloured += img.at({0, y, x}) != img.at({1, y, x}) || img.at({1, y, x}) != img.at({2, y, x});
    CHECK(coloured == 0);  // grayscale
    // Contrast is about the mean grey, blur and grayscale keep it: the mean moves by rounding and clipping.
    CHECK(mean(img, false) == Approx(mean(base.images[1], true)).margin(0.03));
    REQUIRE(s.boxes.size() == 1);
    CHECK(s.boxes[0].x == base.boxes[0].x);
    CHECK(s.boxes[0].h == base.boxes[0].h);
    CHECK(same_bytes(s.K, base.K));
  }
  o.appearance_prob = 1.5;
  CHECK_THROWS_WITH(check_sample_options(o), Catch::Contains("appearance_prob in [0, 1]"));
}

TEST_CASE("dataset random affine is refused for depth samples", "[dataset]") {
  SampleOptions o = small_options();
  o.affine = true;
  CHECK_THROWS_WITH(check_sample_options(o), Catch::Contains("for_depth"));
  testing::TempDir dir("ds_affine");
  std::vector<std::string> files;
  for (int f = 1; f <= 3; ++f) {
    files.push_back(dir.file(frame_name(f, 3, "", ".png")));
    write_image(files.back(), 64, 64, uint32_t(f));
  }
  DatasetIndex index = one_sequence("s", files);
  Annotation a;
  a.x = 16, a.y = 16, a.w = 32, a.h = 32;
  Annotation tiny = a;
  tiny.w = tiny.h = 6;  // 3 x 3 after the zoom: FairMOT drops boxes of w or h <= 4
  index.sequences[0].frames[1].boxes = {a, tiny};
  o.width = o.height = 64;
  CHECK_THROWS_AS(load_sample(index, {0, {0, 1, 2}}, o, 0, 0), std::invalid_argument);
  o.for_depth = false;
  o.affine_degrees = 0, o.affine_translate = 0, o.affine_shear = 0, o.affine_scale_min = 0.5,
  o.affine_scale_max = 0.5;  // a pure 0.5x zoom about the centre
  const TrainingSample s = load_sample(index, {0, {0, 1, 2}}, o, 0, 0);
  REQUIRE(s.boxes.size() == 1);
  CHECK(s.boxes[0].x == Approx(24).margin(1e-4));
  CHECK(s.boxes[0].w == Approx(16).margin(1e-4));
  CHECK(s.images[1].at({0, 0, 0}) == Approx(128.0 / 255));  // grey border
}

TEST_CASE("dataset targets equal build_targets on the transformed, class-mapped boxes", "[dataset]") {
  testing::TempDir dir("ds_targets");
  write_visdrone_seq(
      dir, "s", 3,
      "2,1,4,2,8,8,1,1,0,0\n2,2,20,6,10,8,1,4,0,0\n2,3,30,10,6,6,1,2,0,0\n2,4,1,12,9,5,1,9,0,0\n", 40, 20,
      ".png");
  const DatasetIndex index = load_visdrone(dir.path.string());
  SampleOptions o;
  o.width = 32, o.height = 32, o.max_objs = 6, o.num_classes = 2;
  o.class_map = depthmot_visdrone_class_map();
  o.flip = true;
  const auto refs = make_sample_refs(index, o);
  REQUIRE(refs.size() == 1);
  const TrainingSample s = load_sample(index, refs[0], o, 3, 7);
  REQUIRE(s.boxes.size() == 3);  // class 2 ("people") has no mapping
  CHECK(s.boxes[0].cls == 0);
  CHECK(s.boxes[1].cls == 1);
  CHECK(s.boxes[2].cls == 1);
  std::vector<TargetBox> tb;
  for (const InputBox& b : s.boxes)
    tb.push_back({b.cls, b.id, (b.x + b.w / 2) / 4, (b.y + b.h / 2) / 4, b.w / 4, b.h / 4});
  const DetTargets ref = build_targets(tb, 2, 8, 8, 6, true, false);
  CHECK(same_bytes(s.targets.hm, ref.hm));
  CHECK(same_bytes(s.targets.ind, ref.ind));
  CHECK(same_bytes(s.targets.wh, ref.wh));
  CHECK(same_bytes(s.targets.reg, ref.reg));
  CHECK(same_bytes(s.targets.reg_mask, ref.reg_mask));
  CHECK(s.targets.reg_mask.to_vector<float>() == std::vector<float>{1, 1, 1, 0, 0, 0});
  CHECK(s.targets.hm.sizes() == core::Shape{2, 8, 8});
}

namespace {

// Two VisDrone-layout sequences of 6 frames with a few boxes each.
void write_loader_data(const testing::TempDir& dir) {
  for (const std::string seq : {"a", "b"}) {
    std::string rows;
    for (int f = 1; f <= 6; ++f) rows += std::to_string(f) + ",1," + std::to_string(f) + ",2,8,6,1,1,0,0\n";
    write_visdrone_seq(dir, seq, 6, rows, 24, 16, ".png");
  }
}

std::vector<Batch> run_epoch(const DatasetIndex& index, const SampleOptions& so, const LoaderOptions& lo,
                             int64_t epoch) {
  DataLoader loader(index, so, lo);
  loader.start_epoch(epoch);
  std::vector<Batch> out;
  Batch b;
  while (loader.next(&b)) out.push_back(b);
  return out;
}

}  // namespace

TEST_CASE("loader batches are identical for 0, 1 and 3 workers", "[dataset]") {
  testing::TempDir dir("ds_loader_det");
  write_loader_data(dir);
  const DatasetIndex index = load_visdrone(dir.path.string());
  SampleOptions so = small_options();
  so.hsv = so.flip = true;
  so.seed = 5;
  LoaderOptions lo;
  lo.batch_size = 3;
  lo.seed = 11;
  lo.workers = 1;
  const std::vector<Batch> one = run_epoch(index, so, lo, 2);
  REQUIRE(one.size() == 2);  // 8 samples (ends skipped), drop_last
  for (int workers : {0, 3}) {
    lo.workers = workers;
    lo.prefetch = workers == 3 ? 4 : 2;
    const std::vector<Batch> other = run_epoch(index, so, lo, 2);
    REQUIRE(other.size() == one.size());
    for (size_t i = 0; i < one.size(); ++i) {
      CHECK(other[i].sample_indices == one[i].sample_indices);
      for (size_t k = 0; k < 3; ++k) CHECK(same_bytes(other[i].images[k], one[i].images[k]));
      CHECK(same_bytes(other[i].K, one[i].K));
      CHECK(same_bytes(other[i].det.hm, one[i].det.hm));
      CHECK(same_bytes(other[i].det.wh, one[i].det.wh));
      CHECK(same_bytes(other[i].det.ind, one[i].det.ind));
    }
  }
  CHECK(one[0].images[1].sizes() == core::Shape{3, 3, 16, 16});
  CHECK(one[0].K.sizes() == core::Shape{3, 3, 3});
  CHECK(one[0].det.hm.sizes() == core::Shape{3, 1, 4, 4});
  CHECK(one[0].build_ms > 0);
}

TEST_CASE("loader started mid-epoch gives the batches an uninterrupted epoch gives next", "[dataset]") {
  testing::TempDir dir("ds_loader_resume");
  write_loader_data(dir);
  const DatasetIndex index = load_visdrone(dir.path.string());
  SampleOptions so = small_options();
  so.hsv = so.flip = true;
  so.seed = 5;
  LoaderOptions lo;
  lo.batch_size = 2;
  lo.seed = 11;
  lo.workers = 2;
  const std::vector<Batch> whole = run_epoch(index, so, lo, 1);
  REQUIRE(whole.size() == 4);
  DataLoader loader(index, so, lo);
  loader.start_epoch(1, 2);
  Batch b;
  for (size_t i = 2; i < whole.size(); ++i) {
    REQUIRE(loader.next(&b));
    CHECK(b.index == int64_t(i));
    CHECK(b.sample_indices == whole[i].sample_indices);
    CHECK(same_bytes(b.images[1], whole[i].images[1]));
  }
  CHECK_FALSE(loader.next(&b));
  CHECK_THROWS_WITH(loader.start_epoch(0, 5), Catch::Contains("expected a first batch in [0, 4], got 5"));
}

TEST_CASE("loader restarted while its workers build gives the single-threaded batches", "[dataset]") {
  // Each restart discards the batches in flight (built for the previous generation); what is handed out
  // afterwards must still be exactly what next() builds by itself, in order.
  testing::TempDir dir("ds_loader_restart");
  write_loader_data(dir);
  const DatasetIndex index = load_visdrone(dir.path.string());
  SampleOptions so = small_options();
  so.hsv = so.flip = true;
  so.seed = 3;
  LoaderOptions lo;
  lo.batch_size = 2;
  lo.seed = 7;
  lo.workers = 0;
  const std::vector<Batch> serial0 = run_epoch(index, so, lo, 0), serial1 = run_epoch(index, so, lo, 1);
  REQUIRE(serial0.size() == 4);
  REQUIRE(serial1.size() == 4);
  lo.workers = 4;
  lo.prefetch = 3;
  DataLoader loader(index, so, lo);
  Batch b;
  for (int round = 0; round < 3; ++round) {
    loader.start_epoch(0);
    REQUIRE(loader.next(&b));  // the workers are still building batches 1..3 of epoch 0
    CHECK(b.sample_indices == serial0[0].sample_indices);
    CHECK(same_bytes(b.images[1], serial0[0].images[1]));
    loader.start_epoch(1, int64_t(round));
    for (size_t i = size_t(round); i < serial1.size(); ++i) {
      REQUIRE(loader.next(&b));
      CHECK(b.epoch == 1);
      CHECK(b.index == int64_t(i));
      CHECK(b.sample_indices == serial1[i].sample_indices);
      for (size_t k = 0; k < 3; ++k) CHECK(same_bytes(b.images[k], serial1[i].images[k]));
      CHECK(same_bytes(b.K, serial1[i].K));
      CHECK(same_bytes(b.det.hm, serial1[i].det.hm));
    }
    CHECK_FALSE(loader.next(&b));
  }
}

TEST_CASE("loader shuffle by seed and epoch, drop_last, rank sharding", "[dataset]") {
  const DatasetIndex index = one_sequence("s", std::vector<std::string>(12, "unused.png"));  // 10 samples
  SampleOptions so = small_options();
  LoaderOptions lo;
  lo.batch_size = 4;
  lo.workers = 0;
  lo.seed = 1;
  auto batches = [&](const LoaderOptions& o, int64_t epoch) {
    DataLoader loader(index, so, o);
    std::vector<std::vector<int64_t>> out;
    for (int64_t b = 0; b < loader.batches_per_epoch(); ++b) out.push_back(loader.batch_samples(epoch, b));
    return out;
  };
  const auto e0 = batches(lo, 0);
  REQUIRE(e0.size() == 2);
  CHECK(e0 == batches(lo, 0));
  CHECK(e0 != batches(lo, 1));
  LoaderOptions other = lo;
  other.seed = 2;
  CHECK(e0 != batches(other, 0));
  other = lo;
  other.drop_last = false;
  const auto all = batches(other, 0);
  REQUIRE(all.size() == 3);
  CHECK(all[2].size() == 2);
  std::vector<int64_t> flat;
  for (const auto& b : all) flat.insert(flat.end(), b.begin(), b.end());
  std::sort(flat.begin(), flat.end());
  for (int64_t i = 0; i < 10; ++i) CHECK(flat[size_t(i)] == i);
  other.shuffle = false;
  CHECK(batches(other, 3)[0] == std::vector<int64_t>{0, 1, 2, 3});
  // Rank r of 2 takes global batches r, r + 2: ranks 0 and 1 each get one of the two batches.
  LoaderOptions r0 = lo, r1 = lo;
  r0.world_size = r1.world_size = 2;
  r1.rank = 1;
  CHECK(batches(r0, 0) == std::vector<std::vector<int64_t>>{e0[0]});
  CHECK(batches(r1, 0) == std::vector<std::vector<int64_t>>{e0[1]});
  r1.rank = 2;
  CHECK_THROWS_AS(DataLoader(index, so, r1), std::invalid_argument);
}

TEST_CASE("loader rethrows a worker's error naming the file, then continues", "[dataset]") {
  testing::TempDir dir("ds_loader_err");
  write_loader_data(dir);
  const DatasetIndex index = load_visdrone(dir.path.string());
  const std::string broken = dir.file("sequences/b/0000003.png");  // in the triplets of samples 4, 5, 6
  std::ofstream(broken, std::ios::trunc) << "not a png";
  LoaderOptions lo;
  lo.batch_size = 1;
  lo.shuffle = false;
  lo.workers = 2;
  DataLoader loader(index, small_options(), lo);
  loader.start_epoch(0);
  Batch b;
  int ok = 0, failed = 0;
  for (;;) {
    try {
      if (!loader.next(&b)) break;
      ++ok;
    } catch (const std::runtime_error& e) {
      CHECK_THAT(e.what(), Catch::Contains(broken) &&
                               Catch::Contains("[DataLoader] batch " + std::to_string(4 + failed) + ": "));
      ++failed;
    }
  }
  CHECK(failed == 3);
  CHECK(ok == 5);
  loader.start_epoch(1);  // restarts cleanly; the destructor joins with batches in flight
  REQUIRE(loader.next(&b));
  CHECK(b.epoch == 1);
}

TEST_CASE("dataset verify_images reads sizes, names an unreadable image, or skips it under skip_bad",
          "[dataset]") {
  testing::TempDir dir("ds_verify");
  write_visdrone_seq(dir, "good", 3, "1,1,4,2,8,8,1,4,0,0\n", 40, 20, ".jpg");
  write_visdrone_seq(dir, "bad", 3, "1,1,4,2,8,8,1,4,0,0\n", 40, 20, ".jpg");
  dir.write("sequences/bad/0000002.jpg", "this is not a JPEG");
  DatasetIndex index = load_visdrone(dir.path.string());
  REQUIRE(index.sequences.size() == 2);
  DatasetIndex strict = index;
  CHECK_THROWS_WITH(verify_images(strict), Catch::Contains("0000002.jpg"));

  DatasetOptions skip;
  skip.skip_bad = true;
  verify_images(index, skip);
  CHECK(index.report.skipped_frames == 1);
  REQUIRE(index.report.messages.size() == 1);
  CHECK_THAT(index.report.messages[0], Catch::Contains("0000002.jpg"));
  const SequenceRecord& bad = index.sequences[0].name == "bad" ? index.sequences[0] : index.sequences[1];
  CHECK(bad.frames.size() == 2);
  CHECK(bad.width == 40);
  CHECK(bad.height == 20);
}
