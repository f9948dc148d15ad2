#include "core/frame_range.h"

#include <algorithm>
#include <charconv>
#include <stdexcept>

namespace depthmot::core {

namespace {

std::string quoted(const std::string& text) {
  return "'" + (text.size() > 80 ? text.substr(0, 80) + "..." : text) + "'";
}

[[noreturn]] void refuse(const std::string& text) {
  throw std::invalid_argument("[frames] expected A-B, A- or A with 1 <= A <= B <= " +
                              std::to_string(kMaxRangeFrame) + ", got " + quoted(text));
}

// A whole decimal integer in [1, kMaxRangeFrame].
bool frame_number(const std::string& s, int& out) {
  if (s.empty() || s.size() > 8) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && end == s.data() + s.size() && out >= 1 && out <= kMaxRangeFrame;
}

}  // namespace

int FrameRange::count_in(int length) const {
  const int end = last == 0 ? length : std::min(last, length);
  return end >= first ? end - first + 1 : 0;
}

int FrameRange::last_in(int length, const std::string& op) const {
  if (length > 0 && first > length)
    throw std::invalid_argument("[" + op + "] expected --frames within the input's " +
                                std::to_string(length) + " frames, got '" + text() + "'");
  return last == 0 || (length > 0 && length < last) ? length : last;
}

bool FrameRange::overlaps(const FrameRange& o) const {
  const long a_end = last == 0 ? long(kMaxRangeFrame) : last,
             b_end = o.last == 0 ? long(kMaxRangeFrame) : o.last;
  return first <= b_end && o.first <= a_end;
}

std::string FrameRange::text() const {
  if (whole()) return "all";
  return std::to_string(first) + "-" + (last == 0 ? "" : std::to_string(last));
}

FrameRange parse_frame_range(const std::string& text) {
  FrameRange r;
  const size_t dash = text.find('-');
  if (dash == std::string::npos) {
    if (!frame_number(text, r.first)) refuse(text);
    r.last = r.first;
    return r;
  }
  if (!frame_number(text.substr(0, dash), r.first)) refuse(text);
  const std::string tail = text.substr(dash + 1);
  if (!tail.empty() && (!frame_number(tail, r.last) || r.last < r.first)) refuse(text);
  return r;
}

const FrameRange& SequenceFrameRanges::of(const std::string& sequence) const {
  const auto it = named.find(sequence);
  return it == named.end() ? others : it->second;
}

bool SequenceFrameRanges::whole() const {
  if (!others.whole()) return false;
  for (const auto& [name, r] : named)
    if (!r.whole()) return false;
  return true;
}

std::string SequenceFrameRanges::text() const {
  if (whole()) return "";
  std::string out = others.whole() ? "" : others.text();
  for (const auto& [name, r] : named) out += (out.empty() ? "" : ",") + name + ":" + r.text();
  return out;
}

SequenceFrameRanges parse_sequence_frame_ranges(const std::string& text) {
  SequenceFrameRanges out;
  if (text.empty()) return out;
  bool have_others = false;
  size_t start = 0;
  for (;;) {
    const size_t comma = text.find(',', start);
    const std::string item =
        text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    const size_t colon = item.rfind(':');
    if (colon == std::string::npos) {
      if (have_others)
        throw std::invalid_argument("[frames] expected one range for the unnamed sequences, got " +
                                    quoted(text));
      out.others = parse_frame_range(item);
      have_others = true;
    } else {
      const std::string name = item.substr(0, colon);
      if (name.empty()) throw std::invalid_argument("[frames] expected SEQ:A-B, got " + quoted(item));
      if (!out.named.emplace(name, parse_frame_range(item.substr(colon + 1))).second)
        throw std::invalid_argument("[frames] expected each sequence once, got '" + name + "' twice");
    }
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace depthmot::core
