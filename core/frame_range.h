#pragma once
// Frame ranges of sequences, as the --frames options of depthmot-track, depthmot-eval and depthmot-train
// take them: 1-based frame numbers (MOTChallenge), both ends included.
//
// Text forms: "A-B" (frames A..B), "A-" (A to the sequence's end), "A" (frame A alone); with sequence names
// (training and validation, where one option covers several sequences) a comma-separated list of "A-B"
// (every sequence not named) and "SEQ:A-B" items, e.g. "PETS09-S2L1:1-600,TUD-Campus:1-" (the last ':'
// separates the name, so names may contain ':' and '-').
#include <map>
#include <string>

namespace depthmot::core {

/// The largest frame number a range may name (9 hours at 30 fps, as the tracker's kMaxFrames).
inline constexpr int kMaxRangeFrame = 1000000;

struct FrameRange {
  int first = 1;
  int last = 0;  // 0: to the sequence's end
  bool contains(int frame) const { return frame >= first && (last == 0 || frame <= last); }
  bool whole() const { return first == 1 && last == 0; }
  /// Frames of a sequence of `length` frames inside the range (0 when none).
  int count_in(int length) const;
  /// The last frame to read of an input of `length` frames (0: length unknown, read to its end): the
  /// nearer of the two ends, 0 when both are open. Throws std::invalid_argument "[op] expected --frames
  /// within the input's N frames, got 'A-B'" when the range starts after the input's last frame.
  int last_in(int length, const std::string& op = "frames") const;
  /// True when the two ranges share a frame.
  bool overlaps(const FrameRange& other) const;
  /// "A-B", "A-" (A-B with B = 0) or "all".
  std::string text() const;
};

/// Parses "A-B", "A-" or "A" with 1 <= A <= B <= kMaxRangeFrame. Throws std::invalid_argument
/// "[frames] expected A-B, A- or A with 1 <= A <= B <= 1000000, got '...'" (the text quoted, cut at 80
/// bytes).
FrameRange parse_frame_range(const std::string& text);

/// A range per sequence name, and the range of every other sequence.
struct SequenceFrameRanges {
  FrameRange others;
  std::map<std::string, FrameRange> named;
  const FrameRange& of(const std::string& sequence) const;
  bool whole() const;
  std::string text() const;  // back to the option's syntax ("" when whole)
};

/// Parses the comma-separated list (see the header comment); "" is every frame of every sequence. Throws
/// std::invalid_argument for a malformed item, a sequence named twice, or two unnamed items.
SequenceFrameRanges parse_sequence_frame_ranges(const std::string& text);

}  // namespace depthmot::core
