// libFuzzer target: BoT-SORT GMC warp files (pipeline::read_warp_file); a file that reads is written back
// and must read back identically.
#include <string>

#include "apps/pipeline/gmc.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::write_scratch("GMC-fuzz.txt", data, size);
  fuzz::expect_errors([&] {
    const auto warps = pipeline::read_warp_file(path);
    if (warps.empty() || warps.size() > 64) return;
    const std::string copy = (fuzz::scratch_dir() / "GMC-copy.txt").string();
    pipeline::write_warp_file(copy, warps);
    if (pipeline::read_warp_file(copy) != warps)
      throw std::logic_error("warp file round trip changed values");
  });
  return 0;
}
