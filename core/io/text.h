#pragma once
// Text fields and lines as the readers of annotation, detection, calibration and warp files take them.
// (tracker/eval keeps its own copy: the tracker library does not depend on core.)

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <string>
#include <string_view>
#include <system_error>

namespace depthmot::core::io {

/// The whole of `s` as a decimal number: std::from_chars syntax (no hex such as "0x10", no leading
/// whitespace) plus an optional leading '+'. Subnormals such as 1e-320 are kept and values below them round
/// to 0 (strtod calls both a range error); a value beyond the double range is refused. "nan" and "inf" are
/// accepted: callers check finiteness.
inline bool parse_decimal(std::string_view s, double& out) {
  if (s.size() > 1 && s[0] == '+' && s[1] != '-') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  if (end != s.data() + s.size()) return false;
  if (ec == std::errc::result_out_of_range) {
    out = std::strtod(std::string(s).c_str(), nullptr);
    return std::abs(out) < 1;
  }
  return ec == std::errc();
}

/// Drops a UTF-8 byte-order mark from the start of `line` (call it on a file's first line: editors on
/// Windows write one, and it would otherwise be part of the first field).
inline void strip_utf8_bom(std::string& line) {
  if (line.size() >= 3 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
}

}  // namespace depthmot::core::io
