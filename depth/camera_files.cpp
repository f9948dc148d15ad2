#include "depth/camera_files.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include "core/io/text.h"

namespace depthmot::depth {

namespace {

std::string where(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

// Non-blank lines as numbers (spaces or commas between them), with their 1-based line numbers.
std::vector<std::pair<int, std::vector<double>>> read_number_lines(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  std::vector<std::pair<int, std::vector<double>>> out;
  std::string text;
  for (int line = 1; std::getline(in, text); ++line) {
    if (line == 1) core::io::strip_utf8_bom(text);
    for (char& c : text)
      if (c == ',') c = ' ';
    std::istringstream fields(text);
    std::vector<double> v;
    std::string f;
    while (fields >> f) {
      double x = 0;
      if (!core::io::parse_decimal(f, x) || !std::isfinite(x))
        throw std::runtime_error(where(path, line) + "non-numeric field '" + f + "'");
      v.push_back(x);
    }
    if (!v.empty()) out.emplace_back(line, std::move(v));
  }
  return out;
}

}  // namespace

std::array<double, 4> read_calib_file(const std::string& path) {
  const auto lines = read_number_lines(path);
  if (lines.empty() || lines[0].second.size() != 4 || lines[0].second[0] <= 0 || lines[0].second[1] <= 0)
    throw std::runtime_error(where(path, lines.empty() ? 1 : lines[0].first) +
                             "expected 'fx fy cx cy' with fx, fy > 0");
  return {lines[0].second[0], lines[0].second[1], lines[0].second[2], lines[0].second[3]};
}

std::map<int, PoseRow> read_pose_file(const std::string& path) {
  std::map<int, PoseRow> out;
  for (const auto& [line, v] : read_number_lines(path)) {
    if (v.size() != 13 || v[0] < 1 || v[0] != std::floor(v[0]))
      throw std::runtime_error(where(path, line) + "expected a frame number and 12 pose values, got " +
                               std::to_string(v.size()) + " values");
    if (v[0] > 2147483647.0)
      throw std::runtime_error(where(path, line) + "frame number above 2^31 - 1");
    PoseRow row;
    row.line = line;
    for (size_t k = 0; k < 12; ++k) row.pose[k] = v[k + 1];
    if (!out.emplace(int(v[0]), row).second)
      throw std::runtime_error(where(path, line) + "frame " + std::to_string(int(v[0])) + " appears twice");
  }
  return out;
}

}  // namespace depthmot::depth
