#pragma once
// A small strict JSON parser (RFC 8259): the safetensors header and data config files (FairMOT's data JSON)
// read through it. Whole documents only; strings are validated UTF-8 with \u escapes decoded (surrogate
// pairs joined); numbers are kept as their literal text; object members keep file order and a duplicate key
// is an error.
#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace depthmot::core::io {

struct JsonMember;

struct JsonValue {
  enum class Kind { Null, Bool, Number, String, Array, Object };
  Kind kind = Kind::Null;
  bool boolean = false;
  std::string text;  // a string's value, or a number's literal
  std::vector<JsonValue> items;
  std::vector<JsonMember> members;  // in file order
  size_t offset = 0;                // byte offset of the value in the text
};

/// One member of an object: its key and value. (A named struct rather than std::pair: a vector of pairs
/// holding the still incomplete JsonValue does not compile with clang and libstdc++.)
struct JsonMember {
  std::string first;
  JsonValue second;
};

/// A syntax error: what() says what was expected, offset() where (a byte offset into the text).
class JsonError : public std::runtime_error {
 public:
  JsonError(size_t offset, const std::string& what);
  size_t offset() const { return offset_; }

 private:
  size_t offset_;
};

/// Parses one JSON document (surrounding whitespace allowed). Throws JsonError; nesting deeper than
/// max_depth is an error.
JsonValue parse_json(std::string_view text, int max_depth = 64);

/// 1-based (line, column) of a byte offset, for messages.
std::pair<size_t, size_t> json_line_column(std::string_view text, size_t offset);

/// "an object", "a string", ... for messages.
const char* json_kind_name(JsonValue::Kind kind);

/// `s` escaped for the inside of a JSON string: quote and backslash escaped, control characters as \u00XX,
/// everything else (UTF-8 included) as is.
std::string json_escape(std::string_view s);
/// "\"" + json_escape(s) + "\"".
std::string json_quote(std::string_view s);

/// True when `s` is well-formed UTF-8 (no overlong forms, surrogates or code points above U+10FFFF).
bool valid_utf8(std::string_view s);

}  // namespace depthmot::core::io
