// libFuzzer target: the ZIP central directory reader of the torch.save loader (core/io/zip.h) on the input
// bytes, then every entry's data (local header, bounds, CRC-32).
#include <string>

#include "core/io/zip.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = "fuzz.zip";
  const core::io::detail::Bytes file(data, size);
  fuzz::expect_errors([&] {
    const core::io::detail::ZipArchive zip(file, path);
    for (const core::io::detail::ZipEntry& e : zip.entries()) {
      if (zip.find(e.name) == nullptr) throw std::logic_error("ZipArchive::find misses a listed entry");
      fuzz::expect_errors([&] {
        const auto [bytes, offset] = zip.read(e);
        if (offset > size || bytes.size() > size - offset)
          throw std::logic_error("ZipArchive::read returned bytes outside the file");
      });
    }
  });
  return 0;
}
