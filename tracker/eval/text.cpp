#include "tracker/eval/text.h"

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>

namespace depthmot::tracker::eval {

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  size_t b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  size_t e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::string at_line(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

bool parse_double(const std::string& s, double& out) {
  // Decimal only (strtod would take "0x10" as 16), an optional leading '+', subnormals kept (strtod flags
  // 1e-320 as a range error); a value beyond the double range is refused, one below it rounds to 0.
  const char* b = s.data() + (s.size() > 1 && s[0] == '+' && s[1] != '-' ? 1 : 0);
  const char* e = s.data() + s.size();
  if (b == e) return false;
  const auto [end, ec] = std::from_chars(b, e, out);
  if (end != e) return false;
  if (ec == std::errc::result_out_of_range) {
    out = std::strtod(std::string(b, e).c_str(), nullptr);
    return std::abs(out) < 1;
  }
  return ec == std::errc();
}

}  // namespace depthmot::tracker::eval
