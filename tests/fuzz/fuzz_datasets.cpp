// libFuzzer target: the training dataset loaders (train/datasets.h) on a small fixed layout in the scratch
// folder, with the input as one of their text files. The first byte picks the file (low 3 bits) and
// DatasetOptions::skip_bad (bit 3); the rest is the file's content:
//   0 VisDrone annotations/<seq>.txt     1 the same with visdrone_evaluated_only
//   2 UAVDT GT/<seq>_gt_whole.txt         3 UAVDT GT/<seq>_gt_ignore.txt
//   4 MOTChallenge <seq>/gt/gt.txt        5 MOTChallenge <seq>/seqinfo.ini (the training loader's reader)
//   6 VisDrone-layout calib/<seq>.txt     7 VisDrone-layout poses/<seq>.txt (depthmot-synth ground truth)
// Every sequence has the images of frames 1-5 (empty files: the loaders list images, they do not decode).
#include <filesystem>
#include <string>

#include "tests/fuzz/fuzz_common.h"
#include "train/datasets.h"

using namespace depthmot;
namespace fs = std::filesystem;

namespace {

const char* const kVisDroneRow = "1,1,10,20,30,40,1,1,0,0\n";
const char* const kUavdtRow = "1,1,10,20,30,40,1,0,1\n";
const char* const kMotRow = "1,1,10,20,30,40,1,1,1\n";
const char* const kSeqinfo = "[Sequence]\nname=seq\nimDir=img1\nframeRate=30\nseqLength=5\n";

void make_images(const std::string& dir, const std::string& prefix, int digits) {
  for (int f = 1; f <= 5; ++f) {
    std::string n = std::to_string(f);
    n = std::string(size_t(digits) - n.size(), '0') + n;
    fuzz::write_scratch(dir + "/" + prefix + n + ".jpg", "");
  }
}

// The fixed part of the three layouts, made once per process.
void make_layouts() {
  static bool done = false;
  if (done) return;
  make_images("visdrone/sequences/seq", "", 7);
  make_images("uavdt/UAV-benchmark-M/M0101", "img", 6);
  fs::create_directories(fuzz::scratch_dir() / "uavdt/UAV-benchmark-MOTD_v1.0/GT");
  make_images("mot/seq/img1", "", 6);
  done = true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  make_layouts();
  const int which = data[0] & 7;
  train::DatasetOptions options;
  options.skip_bad = data[0] & 8;
  const uint8_t* body = data + 1;
  const size_t n = size - 1;
  const fs::path& dir = fuzz::scratch_dir();
  auto file = [&](const std::string& relative, int index, const char* fallback) {
    if (which == index)
      fuzz::write_scratch(relative, body, n);
    else
      fuzz::write_scratch(relative, fallback);
  };
  fuzz::expect_errors([&] {
    if (which <= 1 || which >= 6) {
      options.visdrone_evaluated_only = which == 1;
      file("visdrone/annotations/seq.txt", which <= 1 ? which : -1, kVisDroneRow);
      std::error_code ec;
      fs::remove(dir / "visdrone/calib/seq.txt", ec);
      fs::remove(dir / "visdrone/poses/seq.txt", ec);
      if (which == 6) fuzz::write_scratch("visdrone/calib/seq.txt", body, n);
      if (which == 7) fuzz::write_scratch("visdrone/poses/seq.txt", body, n);
      (void)train::load_visdrone((dir / "visdrone").string(), options);
    } else if (which <= 3) {
      options.sequences = {"M0101"};
      file("uavdt/UAV-benchmark-MOTD_v1.0/GT/M0101_gt_whole.txt", 2, kUavdtRow);
      file("uavdt/UAV-benchmark-MOTD_v1.0/GT/M0101_gt_ignore.txt", 3, "1,-1,0,0,5,5,-1,-1,-1\n");
      (void)train::load_uavdt((dir / "uavdt").string(), options);
    } else {
      file("mot/seq/gt/gt.txt", 4, kMotRow);
      file("mot/seq/seqinfo.ini", 5, kSeqinfo);
      (void)train::load_mot((dir / "mot").string(), options);
    }
  });
  return 0;
}
