// libFuzzer target: core::io::load_checkpoint (content dispatch to safetensors, torch.save zip and legacy
// pickle formats) on a file holding the input.
#include <map>
#include <string>

#include "core/io/pth.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::write_scratch("input.pth", data, size);
  fuzz::expect_errors([&] {
    core::io::CheckpointInfo info;
    const std::map<std::string, core::Tensor> tensors = core::io::load_checkpoint(path, &info);
    for (const auto& [name, t] : tensors)
      if (!t.defined() || !t.is_contiguous()) throw std::logic_error("load_checkpoint returned a bad tensor");
  });
  return 0;
}
