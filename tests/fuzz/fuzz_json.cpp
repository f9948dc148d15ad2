// libFuzzer target: core::io::parse_json (the safetensors header and the data config files), and the
// escape / parse round trip of any valid UTF-8 string.
#include <string>
#include <string_view>

#include "core/io/json.h"
#include "tests/fuzz/fuzz_common.h"

using namespace depthmot;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  fuzz::expect_errors([&] {
    try {
      const core::io::JsonValue v = core::io::parse_json(text);
      if (v.offset > size) throw std::logic_error("value offset beyond the text");
    } catch (const core::io::JsonError& e) {
      if (e.offset() > size) throw std::logic_error("JsonError offset beyond the text");
      const auto [line, column] = core::io::json_line_column(text, e.offset());
      if (line < 1 || column < 1) throw std::logic_error("json_line_column returned a 0 position");
    }
  });
  if (core::io::valid_utf8(text)) {
    // Any valid UTF-8 text quoted by json_quote parses back to itself.
    const core::io::JsonValue v = core::io::parse_json(core::io::json_quote(text));
    if (v.kind != core::io::JsonValue::Kind::String || v.text != text)
      throw std::logic_error("json_quote / parse_json round trip changed the string");
  }
  return 0;
}
