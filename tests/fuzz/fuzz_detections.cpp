// libFuzzer target: depthmot-track's detection files (pipeline::read_detections). The first byte picks the
// options (with_class, a known sequence length or kMaxFrames); the rest is the file.
#include <string>

#include "apps/pipeline/track_io.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const bool with_class = data[0] & 1;
  const int max_frame = (data[0] & 2) ? 795 : pipeline::kMaxFrames;
  const std::string path = fuzz::write_scratch("det.txt", data + 1, size - 1);
  fuzz::expect_errors([&] {
    const auto dets = pipeline::read_detections(path, with_class, max_frame, "795 frames");
    for (const auto& [frame, list] : dets) {
      if (frame < 1 || frame > max_frame) throw std::logic_error("read_detections returned a bad frame");
      if (list.size() > size_t(pipeline::kMaxDetectionsPerFrame))
        throw std::logic_error("read_detections returned too many detections");
    }
  });
  return 0;
}
