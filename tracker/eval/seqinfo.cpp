#include "tracker/eval/seqinfo.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <stdexcept>

#include "tracker/eval/text.h"

namespace depthmot::tracker::eval {

SequenceInfo read_seqinfo(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open seqinfo file");
  SequenceInfo info;
  bool in_sequence = false, seen_sequence = false;
  std::string raw;
  for (int line_no = 1; std::getline(in, raw); ++line_no) {
    if (line_no == 1 && raw.rfind("\xEF\xBB\xBF", 0) == 0) raw.erase(0, 3);  // a UTF-8 byte-order mark
    std::string line = trim(raw);
    if (line.empty() || line[0] == ';' || line[0] == '#') continue;
    if (line.front() == '[') {
      if (line.back() != ']')
        throw std::runtime_error(at_line(path, line_no) + "unterminated section header");
      in_sequence = lower(trim(line.substr(1, line.size() - 2))) == "sequence";
      seen_sequence = seen_sequence || in_sequence;
      continue;
    }
    size_t eq = line.find('=');
    if (eq == std::string::npos)
      throw std::runtime_error(at_line(path, line_no) + "expected key=value, got '" + line + "'");
    if (!in_sequence) continue;
    const std::string key_raw = trim(line.substr(0, eq)), key = lower(key_raw),
                      value = trim(line.substr(eq + 1));
    auto number = [&](bool integer) {
      double v = 0;
      // Integers become an int: above INT_MAX the conversion would be undefined.
      if (!parse_double(value, v) || !std::isfinite(v) || v < 0 ||
          (integer && (v != std::floor(v) || v > std::numeric_limits<int>::max())))
        throw std::runtime_error(at_line(path, line_no) + key_raw + ": expected a " +
                                 (integer ? "non-negative integer up to 2147483647" : "non-negative number") +
                                 ", got '" + value + "'");
      return v;
    };
    if (key == "name") {
      info.name = value;
    } else if (key == "imdir") {
      if (value.empty()) throw std::runtime_error(at_line(path, line_no) + "imDir: empty value");
      info.im_dir = value;
    } else if (key == "imext") {
      info.im_ext = value.empty() || value[0] == '.' ? value : std::string(".").append(value);
    } else if (key == "framerate") {
      info.frame_rate = number(false);
    } else if (key == "seqlength") {
      info.seq_length = int(number(true));
    } else if (key == "imwidth") {
      info.width = int(number(true));
    } else if (key == "imheight") {
      info.height = int(number(true));
    }
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  if (!seen_sequence) throw std::runtime_error(path + ": no [Sequence] section");
  return info;
}

}  // namespace depthmot::tracker::eval
