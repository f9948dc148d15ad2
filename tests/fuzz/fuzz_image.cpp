// libFuzzer target: images through our loaders. The input is an image file:
//   1. train::image_size (our JPEG / PNG / BMP header parser, with cv::imread as the fallback);
//   2. pipeline::load_image, the network input of depthmot-infer: core::io::check_image_size (the pixel
//      limit every loader checks before decoding), cv::imread as the frame readers call it, then
//      image_to_tensor (letterbox or plain resize, picked by the last byte).
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>

#include "apps/pipeline/preprocess.h"
#include "tests/fuzz/fuzz_common.h"
#include "train/jde_dataset.h"

using namespace depthmot;

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // imread / imdecode log every file they cannot read; millions of such lines would only slow the run.
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string path = fuzz::write_scratch("image", data, size);
  fuzz::expect_errors([&] {
    const train::ImageSize s = train::image_size(path);
    if (s.width <= 0 || s.height <= 0) throw std::logic_error("image_size returned a non-positive size");
  });
  fuzz::expect_errors([&] {
    const core::Tensor t = pipeline::load_image(path, 32, 24, data[size - 1] & 1);
    if (t.dim() != 4 || t.size(2) != 24 || t.size(3) != 32) throw std::logic_error("load_image: wrong shape");
  });
  return 0;
}
