#pragma once
// Files the user keeps are written atomically.
#include <string>

namespace depthmot::apps {

/// Writes `data` to `path` atomically: a temporary file in the same directory (".<name>.tmp.<pid>.<n>"),
/// fsync, rename. Missing parent directories are created. On failure the temporary file is removed, any
/// existing `path` is left untouched, and std::runtime_error "path: reason" is thrown.
void write_file_atomic(const std::string& path, const std::string& data);

/// `s` escaped for the inside of a JSON string (quotes, backslashes, control characters as \u00XX).
std::string json_escape(const std::string& s);

}  // namespace depthmot::apps
