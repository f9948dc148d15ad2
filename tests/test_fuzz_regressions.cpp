// Regression tests of the findings of the libFuzzer targets (tests/fuzz, docs/reliability.md "Fuzzing"):
// each case holds the input that crashed a reader (reduced to its essence where it was long) and checks that
// the reader now rejects it with a clear error naming the file and line.
#include <catch2/catch.hpp>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "apps/pipeline/preprocess.h"
#include "apps/pipeline/track_io.h"
#include "fixtures.h"
#include "tracker/eval/seqinfo.h"
#include "train/datasets.h"
#include "train/jde_dataset.h"

using namespace depthmot;
using Catch::Matchers::Contains;
using depthmot::testing::TempDir;

TEST_CASE("fuzz finding: seqinfo.ini integers beyond INT_MAX are refused, not cast", "[fuzz]") {
  // fuzz_seqinfo: imWidth=1900999999999999999999 was converted to int (undefined behaviour, UBSan
  // float-cast-overflow in read_seqinfo).
  TempDir d("fuzz_seqinfo");
  const std::string p =
      d.write("seqinfo.ini", "\xEF\xBB\xBF[SequencE]\r\nimWidth=1900999999999999999999\r\nimWidth=1920\r\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(p),
                    Contains(p + ":2: imWidth: expected a non-negative integer up to 2147483647") &&
                        Contains("1900999999999999999999"));
  for (const char* key : {"seqLength", "imHeight"})
    CHECK_THROWS_WITH(
        tracker::eval::read_seqinfo(d.write("s.ini", std::string("[Sequence]\n") + key + "=2147483648\n")),
        Contains(":2: " + std::string(key) + ": expected a non-negative integer up to 2147483647"));
  const tracker::eval::SequenceInfo ok =
      tracker::eval::read_seqinfo(d.write("ok.ini", "[Sequence]\nseqLength=2147483647\n"));
  CHECK(ok.seq_length == 2147483647);
}

namespace {

// A one-sequence layout of the training loaders with empty image files of frames 1-3 (the loaders list
// images, they do not decode them).
void make_images(const TempDir& d, const std::string& dir, const std::string& prefix, int digits) {
  for (int f = 1; f <= 3; ++f) {
    std::string n = std::to_string(f);
    d.write(dir + "/" + prefix + std::string(size_t(digits) - n.size(), '0') + n + ".jpg", "");
  }
}

}  // namespace

TEST_CASE("fuzz finding: dataset rows with values beyond 2^31 are refused, not cast", "[fuzz]") {
  // fuzz_datasets: a frame of 1e10, an id of 1e30 or a category of 1e20 were converted to int / int64_t
  // (undefined behaviour, UBSan float-cast-overflow in read_rows' callers).
  TempDir d("fuzz_datasets");
  make_images(d, "visdrone/sequences/seq", "", 7);
  const std::string ann = d.file("visdrone/annotations/seq.txt");
  const std::string root = d.file("visdrone");
  for (const char* row : {"1e10,1,10,20,30,40,1,1,0,0", "1,1e30,10,20,30,40,1,1,0,0",
                          "1,1,10,20,30,40,1,1e20,0,0", "1,1,10,20,30,40,1,1,-2147483648,0"}) {
    d.write("visdrone/annotations/seq.txt", std::string("1,1,10,20,30,40,1,1,0,0\n") + row + "\n");
    CHECK_THROWS_WITH(train::load_visdrone(root), Contains(ann + ":2: field '") && Contains("out of range"));
    train::DatasetOptions skip;
    skip.skip_bad = true;
    const train::DatasetIndex index = train::load_visdrone(root, skip);
    CHECK(index.report.skipped_rows == 1);
    REQUIRE(index.sequences.size() == 1);
    CHECK(index.sequences[0].frames[0].boxes.size() == 1);
  }
  // UAVDT and MOTChallenge rows go through the same reader.
  make_images(d, "uavdt/UAV-benchmark-M/M0101", "img", 6);
  d.write("uavdt/UAV-benchmark-MOTD_v1.0/GT/M0101_gt_whole.txt", "1,1,10,20,30,40,1,0,3e9\n");
  train::DatasetOptions uavdt;
  uavdt.sequences = {"M0101"};
  CHECK_THROWS_WITH(train::load_uavdt(d.file("uavdt"), uavdt), Contains("M0101_gt_whole.txt:1: field '3e9'"));
  make_images(d, "mot/seq/img1", "", 6);
  d.write("mot/seq/gt/gt.txt", "1,1,10,20,30,40,1,-1e12,1\n");
  d.write("mot/seq/seqinfo.ini", "[Sequence]\nimDir=img1\n");
  CHECK_THROWS_WITH(train::load_mot(d.file("mot")), Contains("gt.txt:1: field '-1e12' out of range"));
  // The training loader's seqinfo.ini reader and depthmot-synth's pose files.
  d.write("mot/seq/gt/gt.txt", "1,1,10,20,30,40,1,1,1\n");
  d.write("mot/seq/seqinfo.ini", "[Sequence]\nimDir=img1\nseqLength=1e20\n");
  CHECK_THROWS_WITH(
      train::load_mot(d.file("mot")),
      Contains("seqinfo.ini:3: expected a non-negative number below 2^31 for seqlength, got '1e20'"));
  d.write("visdrone/annotations/seq.txt", "1,1,10,20,30,40,1,1,0,0\n");
  d.write("visdrone/poses/seq.txt", "1e20 1 0 0 0 0 1 0 0 0 0 1 0\n");
  CHECK_THROWS_WITH(train::load_visdrone(root), Contains("seq.txt:1: frame number above 2^31 - 1"));
}

TEST_CASE("fuzz finding: an image header claiming 30000 x 30000 pixels is refused before decoding",
          "[fuzz]") {
  // fuzz_image: an 8 x 6 BMP whose header was changed to 30000 x 30000 made cv::imread allocate 2.7 GB
  // (libFuzzer out-of-memory under -malloc_limit_mb=2048) before it found the pixel data missing.
  TempDir d("fuzz_image");
  const std::string small = d.file("small.bmp"), big = d.file("0001.bmp");
  REQUIRE(cv::imwrite(small, cv::Mat(6, 8, CV_8UC3, cv::Scalar(1, 2, 3))));
  std::ifstream in(small, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  REQUIRE(bytes.size() > 26);
  const int32_t side = 30000;
  std::memcpy(&bytes[18], &side, 4);  // BITMAPINFOHEADER width and height (little-endian)
  std::memcpy(&bytes[22], &side, 4);
  d.write("0001.bmp", bytes);
  const std::string message = big + ": the image header says 30000 x 30000 pixels, more than the 67108864";
  CHECK_THROWS_WITH(pipeline::load_image(big, 32, 24), Contains(message));
  pipeline::FrameSource src = pipeline::FrameSource::open(d.path.string());
  cv::Mat frame;
  CHECK_THROWS_WITH(src.next(frame), Contains(message));  // 0001.bmp sorts before small.bmp
  // fuzz_image: a BMP header of 3473416 x 6 pixels (under the pixel limit) made cv::imread throw
  // cv::Exception (its sides stop at 2^20), which is no std::runtime_error naming the file.
  const int32_t wide = 0x00350008, rows = 6;
  std::memcpy(&bytes[18], &wide, 4);
  std::memcpy(&bytes[22], &rows, 4);
  const std::string wide_bmp = d.write("wide.bmp", bytes);
  CHECK_THROWS_WITH(
      pipeline::load_image(wide_bmp, 32, 24),
      Contains(wide_bmp + ": the image header says 3473416 x 6 pixels, a side above the 65535"));
  // The header alone is still read (no pixels are decoded for it), and the 8 x 6 original still loads.
  CHECK(train::image_size(big).width == 30000);
  CHECK(pipeline::load_image(small, 32, 24).size(3) == 32);
}

TEST_CASE("fuzz finding: content that is no JPEG, PNG or BMP never reaches OpenCV's other decoders",
          "[fuzz]") {
  // fuzz_image: 140 bytes with a broken PNG signature and "DICM" at offset 128. image_size fell back to
  // cv::imread, which handed it to libgdcm's DICOM reader, whose assert aborted the process.
  const std::string crash(
      "\x89\x50\x4e\x47\x0d\x82\x00\xf5\xe5\xf5\xff\xff\xff\x0d\x49\x48\x44\x52\x00\x00\x44\x49\x50\x4e"
      "\x47\x0d\x76\xff\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x44\x49\x43\x4d\x00\x05\x08"
      "\x00\x00\x02\x00\xa5\x1a\x09\x7e\x00\x00\x00\x1d\x49\xb5\x37\x54\x08\x1b\x63\x94\xfc\xf1\x9d\x71"
      "\xd9\xb9\xbb\x8c\x7b\x42\xae\x31\x8a\x25\x1a\x30\x9e\xe2\xcb\x06\x00\x5d\xd0\x08\x2f\x3c\xda\x2e"
      "\x42\xb1\x00\x00\x00\x00\x4d\xc6\xff\xff\x00\x00\x00\x5d\x49\x44\x41\x54\x08\xff\xdb\x50\x4e\x47"
      "\x0d\x76\x00\x00\x05\x08\x00\x00\x44\x49\x43\x4d\x09\x00\x00\x00\x44\x54\x45\x44",
      140);
  TempDir d("fuzz_dicom");
  const std::string p = d.write("0001.png", crash);
  const std::string message = p + ": not a JPEG, PNG or BMP image";
  CHECK_THROWS_WITH(train::image_size(p), Contains(message));
  CHECK_THROWS_WITH(pipeline::load_image(p, 32, 24), Contains(message));
  pipeline::FrameSource src = pipeline::FrameSource::open(d.path.string());
  cv::Mat frame;
  CHECK_THROWS_WITH(src.next(frame), Contains(message));
}
