// depthmot-synth output through the rest of the data path: the VisDrone reader with the synthetic ground
// truth (calibration, depth maps, poses), training samples and batches, and the depth / pose metrics.
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "apps/synth_io.h"
#include "depth/metrics.h"
#include "tests/fixtures.h"
#include "train/datasets.h"
#include "train/loader.h"
#include "train/samples.h"

namespace {

using namespace depthmot;

apps::SynthOptions tiny_synth(const std::string& out) {
  apps::SynthOptions o;
  o.out = out;
  o.seed = 7;
  o.sequences = 1;
  o.frames = 6;
  o.width = 128;
  o.height = 72;
  o.objects = 25;
  o.jerk = 2;
  return o;
}

int64_t count_lines(const std::string& path) {
  std::ifstream in(path);
  int64_t n = 0;
  for (std::string line; std::getline(in, line);) n += !line.empty();
  return n;
}

core::Tensor read_depth_png(const std::string& path) {
  const cv::Mat png = cv::imread(path, cv::IMREAD_UNCHANGED);
  REQUIRE(png.type() == CV_16UC1);
  std::vector<float> metres(png.total());
  for (int r = 0; r < png.rows; ++r)
    for (int c = 0; c < png.cols; ++c) metres[size_t(r) * png.cols + c] = png.at<uint16_t>(r, c) / 100.0f;
  return core::from_vector<float>(metres, {png.rows, png.cols});
}

Eigen::Matrix4d pose_matrix(const std::array<double, 12>& p) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = p[size_t(r * 4 + c)];
  return m;
}

}  // namespace

TEST_CASE("synth dataset loads as VisDrone with its calibration, depth maps and poses", "[synth][dataset]") {
  testing::TempDir dir("synth_dataset");
  apps::write_synth_dataset(tiny_synth(dir.path.string()));
  const train::DatasetIndex index = train::load_visdrone(dir.path.string());
  REQUIRE(index.sequences.size() == 1);
  const train::SequenceRecord& seq = index.sequences[0];
  REQUIRE(seq.frames.size() == 6);
  int64_t boxes = 0;
  for (const auto& f : seq.frames) {
    boxes += int64_t(f.boxes.size() + f.ignore.size());
    CHECK(f.has_pose);
    const std::string stem = f.image.substr(f.image.size() - 11, 7);  // 0000001 of .../0000001.jpg
    CHECK(f.depth == (dir.path / "depth" / seq.name / (stem + ".png")).string());
  }
  CHECK(boxes == count_lines((dir.path / "annotations" / (seq.name + ".txt")).string()));
  CHECK(boxes > 0);
  REQUIRE(seq.has_calib);
  std::ifstream calib(dir.path / "calib" / (seq.name + ".txt"));
  double fx = 0, fy = 0, cx = 0, cy = 0;
  calib >> fx >> fy >> cx >> cy;
  CHECK(seq.calib[0] == fx);
  CHECK(seq.calib[1] == fy);
  CHECK(seq.calib[2] == cx);
  CHECK(seq.calib[3] == cy);
  // A malformed pose line names the file and line.
  {
    std::ofstream poses(dir.path / "poses" / (seq.name + ".txt"), std::ios::app);
    poses << "3 1 2 3\n";
  }
  CHECK_THROWS_WITH(train::load_visdrone(dir.path.string()),
                    Catch::Contains(seq.name + ".txt:7: expected a frame number"));
}

TEST_CASE("synth dataset samples and batches carry the true intrinsics through the resize",
          "[synth][dataset]") {
  testing::TempDir dir("synth_samples");
  apps::write_synth_dataset(tiny_synth(dir.path.string()));
  const train::DatasetIndex index = train::load_visdrone(dir.path.string());
  train::SampleOptions so;
  so.width = 64;
  so.height = 36;
  so.flip = true;
  so.flip_prob = 0;  // no flip: K keeps cx
  so.class_map = train::depthmot_visdrone_class_map();
  so.num_classes = 2;
  const auto refs = train::make_sample_refs(index, so);
  REQUIRE(refs.size() == 4);  // DepthMOT's rule: the first and last frame have no triplet
  const train::TrainingSample s = train::load_sample(index, refs[0], so, 0, 0);
  const std::vector<float> K = s.K.to_vector<float>();
  const auto& c = index.sequences[0].calib;
  CHECK(K[0] == Approx(c[0] * 0.5).epsilon(1e-6));
  CHECK(K[4] == Approx(c[1] * 0.5).epsilon(1e-6));
  CHECK(K[2] == Approx(c[2] * 0.5).epsilon(1e-6));
  CHECK(K[5] == Approx(c[3] * 0.5).epsilon(1e-6));
  CHECK(s.frame_numbers == std::array<int, 3>{1, 2, 3});

  train::LoaderOptions lo;
  lo.batch_size = 2;
  lo.workers = 1;
  train::DataLoader loader(index, so, lo);
  loader.start_epoch(0);
  train::Batch b;
  int batches = 0;
  while (loader.next(&b)) {
    ++batches;
    CHECK(b.images[1].sizes() == core::Shape{2, 3, 36, 64});
    CHECK(b.K.sizes() == core::Shape{2, 3, 3});
  }
  CHECK(batches == 2);
}

TEST_CASE("synth dataset ground truth scores perfectly under the depth and pose metrics",
          "[synth][dataset]") {
  testing::TempDir dir("synth_metrics");
  apps::write_synth_dataset(tiny_synth(dir.path.string()));
  const train::DatasetIndex index = train::load_visdrone(dir.path.string());
  const auto& frames = index.sequences[0].frames;

  // The depth PNG against a prediction off by a constant factor: perfect after median scaling.
  const core::Tensor gt = read_depth_png(frames[2].depth);
  std::vector<float> half = gt.to_vector<float>();
  int64_t valid = 0;
  for (float& v : half) {
    valid += v > 0;
    v *= 0.5f;
  }
  REQUIRE(valid > 0);
  depth::DepthEvalOptions eo;
  eo.max_depth = 655.35;
  const depth::ImageDepthErrors e = depth::depth_errors(gt, core::from_vector<float>(half, gt.sizes()), eo);
  CHECK(e.ratio == Approx(2.0).epsilon(1e-6));
  CHECK(e.errors.abs_rel < 1e-6);
  CHECK(e.errors.a1 == 1.0);

  // The true poses against themselves and against a trajectory with every translation doubled.
  std::vector<Eigen::Matrix4d> poses, doubled;
  for (const auto& f : frames) {
    poses.push_back(pose_matrix(f.pose));
    doubled.push_back(poses.back());
    doubled.back().block<3, 1>(0, 3) *= 2.0;
  }
  const depth::PoseErrors same = depth::pose_errors(poses, poses);
  CHECK(same.ate_mean < 1e-9);
  CHECK(same.rot_mean_deg < 1e-6);
  const depth::PoseErrors scaled = depth::pose_errors(poses, doubled);
  CHECK(scaled.ate_mean < 1e-6);
  for (double s : scaled.scales) CHECK(s == Approx(0.5).epsilon(1e-9));
}
