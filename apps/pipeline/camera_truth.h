#pragma once
// Ground-truth camera motion of a sequence, in the files depthmot-synth writes: poses (one line per frame:
// the frame number, then the 12 numbers of the camera-to-world 3x4, row-major; camera axes x right, y down,
// z forward), calibration (`fx fy cx cy`, pixels) and per-frame depth maps (16-bit PNG, camera-frame z in
// centimetres, 0 = none; the frame number is the number in the file name). depthmot-track's `--cmc truth`
// feeds them to DepthMOT's pose compensation, which shows what the compensation can do with a perfect
// depth and pose network.
#include <map>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "apps/pipeline/decode.h"

namespace depthmot::pipeline {

struct CameraTruth {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  std::map<int, Eigen::Matrix4d> cam_to_world;  // by frame number
  std::map<int, std::string> depth_files;       // by frame number

  /// The transform from camera `prev` to camera `cur` coordinates, G_cur^-1 G_prev. Throws
  /// std::runtime_error when a pose is missing.
  Eigen::Matrix4d relative(int prev, int cur) const;
  /// The depth map of `frame` in metres (0 where there is none). Throws std::runtime_error naming the file
  /// when it is missing, unreadable or not a 16-bit single-channel image.
  FloatImage depth(int frame) const;
};

/// Reads the three sources; errors are std::runtime_error "path: ..." or "path:line: reason".
CameraTruth read_camera_truth(const std::string& poses_path, const std::string& calib_path,
                              const std::string& depth_dir);

/// The files of a depthmot-synth sequence folder ROOT/sequences/<seq>: ROOT/poses/<seq>.txt,
/// ROOT/calib/<seq>.txt and ROOT/depth/<seq>/.
CameraTruth read_camera_truth_for_sequence(const std::string& sequence_dir);

/// The pinhole K of a depthmot-synth sequence folder ROOT/sequences/<seq> from ROOT/calib/<seq>.txt, or
/// none when there is no such file (std::runtime_error "path:line: reason" for a malformed one).
std::optional<Eigen::Matrix3d> read_sequence_intrinsics(const std::string& sequence_dir);

}  // namespace depthmot::pipeline
