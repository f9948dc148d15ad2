#pragma once
// MOTChallenge seqinfo.ini (no OpenCV: shared by depthmot-track and depthmot-eval).
#include <string>

namespace depthmot::tracker::eval {

/// MOTChallenge seqinfo.ini, section [Sequence]. Keys (matched case-insensitively; unknown keys and other
/// sections are ignored): name, imDir, frameRate, seqLength, imWidth, imHeight, imExt. A key missing from
/// the file keeps the default below (0 means unknown).
struct SequenceInfo {
  std::string name;
  std::string im_dir = "img1";
  std::string im_ext = ".jpg";  // with a leading '.' ("jpg" in the file is read as ".jpg")
  double frame_rate = 0;        // frames per second
  int seq_length = 0;           // number of frames
  int width = 0, height = 0;    // image size in pixels
};

/// Parses a seqinfo.ini. Blank lines and lines starting with ';' or '#' are skipped; whitespace around
/// keys and values is trimmed. Throws std::runtime_error "path: cannot open ..." when the file cannot be
/// read, "path: no [Sequence] section" when the section is absent, and "path:line: reason" for a line that is
/// neither a section header nor key=value, a non-numeric or negative frameRate / seqLength / imWidth /
/// imHeight, or an empty imDir.
SequenceInfo read_seqinfo(const std::string& path);

}  // namespace depthmot::tracker::eval
