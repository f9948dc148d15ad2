// The command-line tools' building blocks: architectures by name, checkpoint loading with FairMOT's
// conventions, and image preprocessing.

#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "apps/pipeline/preprocess.h"
#include "core/core.h"
#include "core/io/safetensors.h"
#include "depth/dla_depth.h"
#include "depth/models.h"
#include "nn/dla.h"
#include "nn/seeded.h"
#include "tests/fixtures.h"

using namespace depthmot;
using Catch::Matchers::Contains;

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("depthmot_test_apps_" + name)).string();
}

// A 40 x 30 BGR image with a distinct value per pixel and channel.
cv::Mat test_image() {
  cv::Mat img(30, 40, CV_8UC3);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x)
      img.at<cv::Vec3b>(y, x) = cv::Vec3b(uchar(x * 6), uchar(y * 8), uchar((x + y) % 256));
  return img;
}

}  // namespace

TEST_CASE("apps: load_image converts BGR to RGB / 255 and resizes plainly", "[apps]") {
  const std::string path = temp_path("img.png");
  const cv::Mat img = test_image();
  REQUIRE(cv::imwrite(path, img));
  const core::Tensor same = pipeline::load_image(path, 40, 30);
  REQUIRE(same.sizes() == core::Shape{1, 3, 30, 40});
  // Same size: the values themselves, channels reversed.
  CHECK(same.at({0, 0, 5, 7}) == Approx(img.at<cv::Vec3b>(5, 7)[2] / 255.0));
  CHECK(same.at({0, 2, 5, 7}) == Approx(img.at<cv::Vec3b>(5, 7)[0] / 255.0));
  const core::Tensor half = pipeline::load_image(path, 20, 16);
  REQUIRE(half.sizes() == core::Shape{1, 3, 16, 20});
  std::remove(path.c_str());
}

TEST_CASE("apps: letterbox pads with 127.5 as FairMOT does", "[apps]") {
  const std::string path = temp_path("lb.png");
  REQUIRE(cv::imwrite(path, test_image()));
  // 40 x 30 into 64 x 32: r = min(32 / 30, 64 / 40) = 1.0667 -> 43 x 32, dw = 10.5 -> left 10, right 11.
  const core::Tensor t = pipeline::load_image(path, 64, 32, true);
  REQUIRE(t.sizes() == core::Shape{1, 3, 32, 64});
  for (int64_t c = 0; c < 3; ++c) {
    CHECK(t.at({0, c, 16, 9}) == Approx(127.5 / 255.0));
    CHECK(t.at({0, c, 16, 53}) == Approx(127.5 / 255.0));
  }
  CHECK(t.at({0, 0, 16, 10}) != Approx(127.5 / 255.0));
  CHECK(t.at({0, 0, 16, 52}) != Approx(127.5 / 255.0));
  std::remove(path.c_str());
}

TEST_CASE("apps: load_image names a file it cannot read", "[apps][errors]") {
  CHECK_THROWS_WITH(pipeline::load_image("/nonexistent/x.png", 32, 32), Contains("/nonexistent/x.png"));
}

TEST_CASE("apps: make_model knows the architectures and rejects others", "[apps]") {
  depth::Model fm = depth::make_model("fairmot-dla34");
  REQUIRE(fm.fairmot);
  CHECK(fm.module->state_dict().size() == 404);
  depth::Model dm = depth::make_model("depthmot-dla34", 1);
  REQUIRE(dm.depthmot);
  CHECK(dm.module->state_dict().size() == 556);
  CHECK(dm.depthmot->heads[0].second->named_parameters().back().second.size(0) == 1);
  CHECK_THROWS_WITH(depth::make_model("yolo"), Contains("fairmot-dla34") && Contains("yolo"));
}

TEST_CASE("apps: a saved FairMOT checkpoint loads strictly and gives the same heads", "[apps]") {
  depth::Model a = depth::make_model("fairmot-dla34");
  nn::fill_seeded(*a.module, 11);
  std::map<std::string, core::Tensor> tensors;
  for (const auto& [name, t] : a.module->state_dict()) tensors[name] = t;
  tensors["base.fc.weight"] = core::zeros({1000, 512, 1, 1});  // unused classifier: accepted
  const std::string path = temp_path("fm.safetensors");
  core::io::save_safetensors(path, tensors);

  depth::Model b = depth::make_model("fairmot-dla34");
  const std::string summary = depth::load_weights(b, path);
  CHECK_THAT(summary, Contains("loaded 404 tensors"));
  a.module->eval();
  b.module->eval();
  core::NoGradGuard no_grad;
  const core::Tensor x = core::rand({1, 3, 64, 64});
  const auto ya = a.fairmot->forward_heads(x), yb = b.fairmot->forward_heads(x);
  for (const auto& [name, t] : ya) CHECK(t.to_vector<float>() == yb.at(name).to_vector<float>());

  // A wrong-shape key and a missing key: strict names both, non-strict loads the rest.
  tensors["hm.2.weight"] = core::zeros({2, 256, 1, 1});
  tensors.erase("wh.2.bias");
  core::io::save_safetensors(path, tensors);
  depth::Model c = depth::make_model("fairmot-dla34");
  CHECK_THROWS_WITH(depth::load_weights(c, path), Contains("hm.2.weight") && Contains("wh.2.bias"));
  CHECK_THAT(depth::load_weights(c, path, false), Contains("loaded 402 tensors"));
  std::remove(path.c_str());
}

TEST_CASE("depthmot-inspect and depthmot-infer on a saved DepthMOT checkpoint", "[apps][tools]") {
  testing::TempDir d("infer");
  depth::Model a = depth::make_model("depthmot-dla34");
  nn::fill_seeded(*a.module, 5);
  std::map<std::string, core::Tensor> tensors;
  for (const auto& [name, t] : a.module->state_dict()) tensors[name] = t;
  const std::string ckpt = d.file("dm.safetensors");
  core::io::save_safetensors(ckpt, tensors);
  cv::Mat img(48, 80, CV_8UC3), prev(48, 80, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::randu(prev, 0, 255);
  REQUIRE(cv::imwrite(d.file("cur.png"), img));
  REQUIRE(cv::imwrite(d.file("prev.png"), prev));

  const testing::ToolRun inspect = testing::run_tool("depthmot-inspect", {ckpt, "--arch", "depthmot-dla34"});
  CHECK(inspect.exit_code == 0);
  CHECK_THAT(inspect.out, Contains("a strict load succeeds"));
  CHECK(testing::run_tool("depthmot-inspect", {ckpt, "--arch", "fairmot-dla34"}).exit_code == 1);

  const std::string dump = d.file("out.safetensors");
  const testing::ToolRun infer =
      testing::run_tool("depthmot-infer", {"--arch", "depthmot-dla34", "--weights", ckpt, "--image", d.file("cur.png"),
                                           "--prev-image", d.file("prev.png"), "--input-size", "128x96", "--dump", dump,
                                           "--threads", "1"});
  INFO(infer.err);
  REQUIRE(infer.exit_code == 0);
  std::map<std::string, std::string> meta;
  const auto got = core::io::load_safetensors(dump, &meta);
  CHECK(meta.at("input_size") == "128x96");
  // The same outputs in process: raw_outputs on the same preprocessing.
  a.module->eval();
  const auto want = depth::raw_outputs(a, pipeline::load_image(d.file("cur.png"), 128, 96),
                                       pipeline::load_image(d.file("prev.png"), 128, 96));
  REQUIRE(got.size() == want.size());
  for (const char* key : {"hm", "wh", "reg", "disp_0", "disp_3", "axisangle", "translation", "transform"})
    REQUIRE(got.count(key) == 1);
  CHECK(got.at("disp_0").sizes() == core::Shape{1, 1, 96, 128});
  CHECK(got.at("transform").sizes() == core::Shape{1, 4, 4});
  for (const auto& [name, t] : want) {
    INFO(name);
    testing::require_close(got.at(name), t, 1e-5, 1e-6);
  }
}
