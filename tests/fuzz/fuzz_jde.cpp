// libFuzzer target: the FairMOT / JDE training layout (train/jde_dataset.h). The first byte picks what the
// rest is: bit 0 clear, a data config JSON (read_jde_config); set, the label file of one 8 x 6 PNG image
// listed in a list file (read_jde_list, DatasetOptions::skip_bad from bit 1).
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/fuzz/fuzz_common.h"
#include "train/jde_dataset.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const std::string root = [] {
    const std::string image = fuzz::write_scratch("jde/images/seq/000001.png", "");
    if (!cv::imwrite(image, cv::Mat(6, 8, CV_8UC3, cv::Scalar(10, 20, 30))))
      throw std::logic_error("cannot write " + image);
    fuzz::write_scratch("jde/list.train", "images/seq/000001.png\n");
    return (fuzz::scratch_dir() / "jde").string();
  }();
  if (!(data[0] & 1)) {
    const std::string path = fuzz::write_scratch("jde/data.json", data + 1, size - 1);
    fuzz::expect_errors([&] { (void)train::read_jde_config(path); });
  } else {
    fuzz::write_scratch("jde/labels_with_ids/seq/000001.txt", data + 1, size - 1);
    train::JdeOptions options;
    options.skip_bad = data[0] & 2;
    fuzz::expect_errors([&] {
      const train::DatasetIndex index = train::read_jde_list(root + "/list.train", root, options);
      for (const auto& seq : index.sequences)
        if (seq.frames.size() != 1) throw std::logic_error("read_jde_list lost or invented a frame");
    });
  }
  return 0;
}
