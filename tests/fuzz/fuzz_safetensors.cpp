// libFuzzer target: core::io::load_safetensors on a file holding the input.
#include <map>
#include <string>

#include "core/io/safetensors.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::write_scratch("input.safetensors", data, size);
  fuzz::expect_errors([&] {
    std::map<std::string, std::string> metadata;
    const std::map<std::string, core::Tensor> tensors = core::io::load_safetensors(path, &metadata);
    for (const auto& [name, t] : tensors)
      if (!t.defined() || !t.is_contiguous())
        throw std::logic_error("load_safetensors returned a bad tensor");
  });
  return 0;
}
