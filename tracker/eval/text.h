#pragma once
// Small text helpers shared by the binaries' readers.
#include <string>

namespace depthmot::tracker::eval {

/// ASCII lower case.
std::string lower(std::string s);
/// `s` without leading / trailing spaces, tabs, '\r' and '\n'.
std::string trim(const std::string& s);
/// "path:line: " (1-based line), the prefix of every file-and-line error message.
std::string at_line(const std::string& path, int line);
/// A whole token as a decimal number (std::from_chars syntax plus an optional leading '+'): false for an
/// empty string, trailing garbage, hex ("0x10") and overflow; subnormals such as 1e-320 are kept, values
/// below them round to 0. Accepts "nan" / "inf" (callers check finiteness).
bool parse_double(const std::string& s, double& out);

}  // namespace depthmot::tracker::eval
