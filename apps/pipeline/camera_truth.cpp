#include "apps/pipeline/camera_truth.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <vector>

#include <Eigen/LU>
#include <opencv2/imgcodecs.hpp>

#include "core/io/image_header.h"
#include "depth/camera_files.h"

namespace depthmot::pipeline {

namespace fs = std::filesystem;

Eigen::Matrix4d CameraTruth::relative(int prev, int cur) const {
  const auto a = cam_to_world.find(prev), b = cam_to_world.find(cur);
  if (a == cam_to_world.end() || b == cam_to_world.end())
    throw std::runtime_error("ground-truth poses: no pose for frame " +
                             std::to_string(a == cam_to_world.end() ? prev : cur));
  return b->second.inverse() * a->second;
}

FloatImage CameraTruth::depth(int frame) const {
  const auto it = depth_files.find(frame);
  if (it == depth_files.end())
    throw std::runtime_error("ground-truth depth: no map for frame " + std::to_string(frame));
  const cv::Mat png = core::io::decode_image(
      it->second, [](const std::string& p) { return cv::imread(p, cv::IMREAD_UNCHANGED); });
  if (png.empty()) throw std::runtime_error(it->second + ": cannot read depth map");
  if (png.type() != CV_16UC1)
    throw std::runtime_error(it->second + ": expected a 16-bit single-channel depth PNG (cm)");
  FloatImage out;
  out.width = png.cols;
  out.height = png.rows;
  out.data.resize(png.total());
  for (int r = 0; r < png.rows; ++r) {
    const uint16_t* p = png.ptr<uint16_t>(r);
    for (int c = 0; c < png.cols; ++c) out.data[static_cast<size_t>(r) * png.cols + c] = p[c] * 0.01f;
  }
  return out;
}

CameraTruth read_camera_truth(const std::string& poses_path, const std::string& calib_path,
                              const std::string& depth_dir) {
  CameraTruth t;
  const std::array<double, 4> k = depth::read_calib_file(calib_path);
  t.K << k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1;
  for (const auto& [frame, row] : depth::read_pose_file(poses_path)) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = row.pose[static_cast<size_t>(r * 4 + c)];
    t.cam_to_world.emplace(frame, m);
  }
  std::error_code ec;
  if (!fs::is_directory(depth_dir, ec)) throw std::runtime_error(depth_dir + ": missing depth folder");
  for (const auto& e : fs::directory_iterator(depth_dir, ec)) {
    const std::string name = e.path().stem().string();
    if (e.path().extension() != ".png" || name.empty() ||
        !std::all_of(name.begin(), name.end(), [](unsigned char c) { return std::isdigit(c); }))
      continue;
    t.depth_files[std::stoi(name)] = e.path().string();
  }
  if (t.depth_files.empty()) throw std::runtime_error(depth_dir + ": no depth maps (NNNNNNN.png)");
  return t;
}

namespace {

// ROOT and <seq> of a ROOT/sequences/<seq> folder.
std::pair<fs::path, std::string> synth_root_and_name(const std::string& sequence_dir) {
  fs::path seq = fs::path(sequence_dir).lexically_normal();
  if (!seq.has_filename()) seq = seq.parent_path();
  return {seq.parent_path().parent_path(), seq.filename().string()};
}

}  // namespace

CameraTruth read_camera_truth_for_sequence(const std::string& sequence_dir) {
  const auto [root, name] = synth_root_and_name(sequence_dir);
  return read_camera_truth((root / "poses" / (name + ".txt")).string(),
                           (root / "calib" / (name + ".txt")).string(), (root / "depth" / name).string());
}

std::optional<Eigen::Matrix3d> read_sequence_intrinsics(const std::string& sequence_dir) {
  const auto [root, name] = synth_root_and_name(sequence_dir);
  const fs::path calib = root / "calib" / (name + ".txt");
  std::error_code ec;
  if (!fs::is_regular_file(calib, ec)) return std::nullopt;
  const std::array<double, 4> k = depth::read_calib_file(calib.string());
  Eigen::Matrix3d K;
  K << k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1;
  return K;
}

}  // namespace depthmot::pipeline
