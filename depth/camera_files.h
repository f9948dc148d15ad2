#pragma once
// depthmot-synth's camera truth beside a VisDrone layout: calib/<seq>.txt and poses/<seq>.txt. Read by the
// dataset readers (training) and by depthmot-track --cmc truth.
#include <array>
#include <map>
#include <string>

namespace depthmot::depth {

/// depthmot-synth's calib/<seq>.txt: `fx fy cx cy` in pixels. Throws std::runtime_error "path: ..." or
/// "path:line: reason".
std::array<double, 4> read_calib_file(const std::string& path);

/// One line of depthmot-synth's poses/<seq>.txt: the camera-to-world 3x4, row-major (camera axes x right,
/// y down, z forward), and the line it came from.
struct PoseRow {
  std::array<double, 12> pose{};
  int line = 0;
};
/// poses/<seq>.txt by frame number (lines `frame r11 r12 r13 t1 ... r33 t3`, spaces or commas). Throws
/// std::runtime_error "path:line: reason" for a malformed line or a frame given twice.
std::map<int, PoseRow> read_pose_file(const std::string& path);

}  // namespace depthmot::depth
