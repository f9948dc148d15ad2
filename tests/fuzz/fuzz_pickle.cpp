// libFuzzer target: the unpickler of the torch.save loader (core/io/pickle.h) on the input bytes, with a
// persistent_load that returns a None value (the checkpoint loader's storages are covered by fuzz_pth).
#include <string>

#include "core/io/pickle.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;
namespace d = core::io::detail;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::expect_errors([&] {
    d::Arena arena;
    const d::Unpickled u =
        d::unpickle(arena, d::Bytes(data, size), 0, "fuzz.pkl", "data.pkl",
                    [&](d::Value*, uint64_t) { return d::make(arena, d::Value::Kind::None); });
    if (u.value == nullptr || u.consumed == 0 || u.consumed > size)
      throw std::logic_error("unpickle returned a null value or a bad consumed count");
    (void)d::kind_name(u.value);
  });
  return 0;
}
