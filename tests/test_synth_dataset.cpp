// depthmot-synth output through the rest of the data path: the VisDrone reader with the synthetic ground
// truth (calibration, depth maps, poses), training samples and batches, and the depth / pose metrics.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "apps/pipeline/camera_truth.h"
#include "apps/pipeline/track_options.h"
#include "apps/pipeline/tracking.h"
#include "depth/metrics.h"
#include "tests/fixtures.h"
#include "tracker/cmc.h"
#include "tracker/eval/protocols.h"
#include "train/datasets.h"
#include "train/loader.h"
#include "train/samples.h"
#include "train/synth/detector.h"
#include "train/synth/io.h"
#include "train/synth/world.h"

namespace {

using namespace depthmot;
namespace fs = std::filesystem;

train::synth::SynthOptions tiny_synth(const std::string& out) {
  train::synth::SynthOptions o;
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
  train::synth::write_synth_dataset(tiny_synth(dir.path.string()));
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
  train::synth::write_synth_dataset(tiny_synth(dir.path.string()));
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
  train::synth::write_synth_dataset(tiny_synth(dir.path.string()));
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

TEST_CASE("synth detector: exact boxes without noise, misses grow with occlusion, deterministic", "[synth]") {
  std::vector<train::Annotation> anns;
  for (int k = 0; k < 2000; ++k) {
    train::Annotation a;
    a.x = float(10 + k % 40 * 20), a.y = float(10 + k / 40 * 8), a.w = 16, a.h = 12, a.cls = 4;
    a.visibility_pct = k % 2 ? 100 : 20;  // half fully visible, half 80 % hidden
    anns.push_back(a);
  }
  train::synth::DetectorOptions exact;
  exact.miss_rate = 0, exact.occlusion_miss = 0, exact.jitter = 0, exact.false_positives = 0;
  const auto same = train::synth::simulate_detections(anns, 1, 960, 540, exact);
  REQUIRE(same.size() == anns.size());
  for (size_t k = 0; k < anns.size(); ++k) {
    CHECK(same[k].x == anns[k].x);
    CHECK(same[k].w == anns[k].w);
    CHECK(same[k].score > (anns[k].visibility_pct == 100 ? 0.6f : 0.1f));
  }
  train::synth::DetectorOptions o;  // defaults: 5 % misses when visible, 5 + 0.5 * 0.8 = 45 % at 20 %
  o.false_positives = 0;
  o.seed = 3;
  const auto dets = train::synth::simulate_detections(anns, 7, 960, 540, o);
  CHECK(dets.size() > 1000 * 0.95 + 1000 * 0.55 - 60);
  CHECK(dets.size() < 1000 * 0.95 + 1000 * 0.55 + 60);
  // The fully visible half scores 0.95 +- 0.08, the 80 % hidden half 0.43 +- 0.08.
  double high = 0, low = 0, low_sum = 0;
  for (const auto& d : dets) {
    (d.score > 0.7f ? high : low) += 1;
    if (d.score <= 0.7f) low_sum += d.score;
  }
  CHECK(high > 800);
  CHECK(low > 400);
  CHECK(low_sum / low < 0.55);
  const auto again = train::synth::simulate_detections(anns, 7, 960, 540, o);
  REQUIRE(again.size() == dets.size());
  CHECK(again.back().x == dets.back().x);
  o.false_positives = 5;
  CHECK(train::synth::simulate_detections({}, 1, 960, 540, o).size() < 30);
  o.miss_rate = -1;
  CHECK_THROWS_AS(train::synth::simulate_detections(anns, 1, 960, 540, o), std::invalid_argument);
}

// Tracks ROOT/sequences/synth_0000 from its simulated detections with `extra` options into ROOT/<tag>/ and
// returns depthmot-eval's COMBINED value of each requested field.
std::map<std::string, double> track_and_eval(const fs::path& root, const std::string& tag,
                                             std::vector<std::string> extra,
                                             const std::vector<std::string>& fields) {
  const std::string seq = "synth_0000";
  fs::create_directories(root / tag);
  std::vector<std::string> args = {(root / "sequences" / seq).string(),
                                   "--detections",
                                   (root / "detections" / (seq + ".txt")).string(),
                                   "--out",
                                   (root / tag / (seq + ".txt")).string(),
                                   "--quiet",
                                   "--track-thresh",
                                   "0.3"};
  args.insert(args.end(), extra.begin(), extra.end());
  pipeline::run_tracking(pipeline::parse_track_options(args));
  const std::string json_path = (root / (tag + ".json")).string();
  const testing::ToolRun run =
      testing::run_tool("depthmot-eval", {"--gt-root", root.string(), "--res-root", (root / tag).string(),
                                          "--protocol", "visdrone", "--json", json_path});
  INFO(run.err);
  REQUIRE(run.exit_code == 0);
  std::ifstream j(json_path);
  const std::string json((std::istreambuf_iterator<char>(j)), std::istreambuf_iterator<char>());
  std::map<std::string, double> values;
  for (const std::string& name : fields) {
    const size_t p = json.find("\"" + name + "\": ", json.find("\"COMBINED\""));
    REQUIRE(p != std::string::npos);
    values[name] = std::stod(json.substr(p + name.size() + 4));
  }
  return values;
}

TEST_CASE("synth dataset tracked from its simulated detections scores high under depthmot-eval", "[synth]") {
  testing::TempDir dir("synth_track");
  train::synth::SynthOptions so = tiny_synth(dir.path.string());
  so.frames = 30;
  so.width = 320, so.height = 180;
  so.jerk = 0;
  so.detections = true;
  so.detector.miss_rate = 0, so.detector.occlusion_miss = 0, so.detector.jitter = 0.01;
  so.detector.false_positives = 0;
  train::synth::write_synth_dataset(so);
  const auto v = track_and_eval(dir.path, "res", {}, {"MOTA", "IDF1", "HOTA"});
  CHECK(v.at("MOTA") > 0.8);  // near-perfect detections: only the tracker's start-up and occlusions cost
  CHECK(v.at("IDF1") > 0.8);
  CHECK(v.at("HOTA") > 0.6);
}

TEST_CASE("synth dataset ground-truth camera maps a ground pixel of frame t-1 onto frame t", "[synth]") {
  testing::TempDir dir("synth_truth");
  train::synth::SynthOptions so = tiny_synth(dir.path.string());
  so.jerk = 4;
  train::synth::write_synth_dataset(so);
  const std::string seq_dir = (dir.path / "sequences" / "synth_0000").string();
  const pipeline::CameraTruth truth = pipeline::read_camera_truth_for_sequence(seq_dir);
  REQUIRE(truth.cam_to_world.size() == 6);
  const pipeline::FloatImage d1 = truth.depth(1);
  tracker::PoseCompensation pc;
  pc.K = truth.K;
  pc.T = truth.relative(1, 2);
  pc.depth = tracker::DepthView{d1.data.data(), d1.width, d1.height};
  // Pixel (u, v) of frame 1 (depth sampled at its integer corner, as DepthMOT): its world point, seen from
  // camera 2, must land where map_pixel puts it.
  int checked = 0;
  for (int v = 40; v < 70; v += 7)
    for (int u = 5; u < 120; u += 13) {
      const double z = d1.at(u, v);
      if (z <= 0) continue;
      const Eigen::Vector3d x1 = z * truth.K.inverse() * Eigen::Vector3d(u, v, 1);
      const Eigen::Vector4d w = truth.cam_to_world.at(1) * Eigen::Vector4d(x1.x(), x1.y(), x1.z(), 1);
      const Eigen::Vector4d x2 = truth.cam_to_world.at(2).inverse() * w;
      const Eigen::Vector3d p = truth.K * x2.head<3>();
      const Eigen::Vector2d m = tracker::map_pixel(pc, u, v);
      CHECK(std::abs(m.x() - p.x() / p.z()) < 1e-3);
      CHECK(std::abs(m.y() - p.y() / p.z()) < 1e-3);
      ++checked;
    }
  CHECK(checked > 20);
  CHECK_THROWS_WITH(truth.depth(99), Catch::Contains("frame 99"));
  fs::remove(dir.path / "poses" / "synth_0000.txt");
  CHECK_THROWS_WITH(pipeline::read_camera_truth_for_sequence(seq_dir),
                    Catch::Contains("synth_0000.txt: cannot open"));
}

TEST_CASE("synth dataset tracked with --cmc truth keeps its ids through camera jerks", "[synth]") {
  testing::TempDir dir("synth_jerks");
  train::synth::SynthOptions so = tiny_synth(dir.path.string());
  so.frames = 40;
  so.width = 320, so.height = 180;
  so.jerk = 4, so.jerk_rate = 0.15;
  so.detections = true;
  so.detector.miss_rate = 0, so.detector.jitter = 0.01, so.detector.false_positives = 0;
  train::synth::write_synth_dataset(so);
  const auto none = track_and_eval(dir.path, "none", {}, {"AssA", "IDSW"});
  const auto truth =
      track_and_eval(dir.path, "truth", {"--cmc", "truth", "--pose-keep-height"}, {"AssA", "IDSW"});
  INFO("AssA " << none.at("AssA") << " -> " << truth.at("AssA") << ", IDSW " << none.at("IDSW") << " -> "
               << truth.at("IDSW"));
  CHECK(truth.at("AssA") > none.at("AssA") + 0.1);
  CHECK(truth.at("IDSW") < none.at("IDSW"));
}
