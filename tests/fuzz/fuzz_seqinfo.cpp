// libFuzzer target: MOTChallenge seqinfo.ini as depthmot-track and depthmot-eval read it
// (tracker::eval::read_seqinfo). The training loader's own reader is in fuzz_datasets.
#include <string>

#include "tests/fuzz/fuzz_common.h"
#include "tracker/eval/seqinfo.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::write_scratch("seqinfo.ini", data, size);
  fuzz::expect_errors([&] {
    const tracker::eval::SequenceInfo info = tracker::eval::read_seqinfo(path);
    if (info.seq_length < 0 || info.width < 0 || info.height < 0 || !(info.frame_rate >= 0))
      throw std::logic_error("read_seqinfo returned a negative field");
  });
  return 0;
}
