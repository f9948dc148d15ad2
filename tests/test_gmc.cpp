// Camera-motion adapters (apps/pipeline/gmc.h): BoT-SORT sparse-flow GMC on synthetic warps, GMC warp files.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "apps/pipeline/gmc.h"

using depthmot::pipeline::read_warp_file;
using depthmot::pipeline::SparseFlowGmc;
using depthmot::pipeline::write_warp_file;
using Warp = Eigen::Matrix<double, 2, 3>;

namespace {

// Deterministic texture: smoothed uniform noise plus a few filled shapes, 3 slightly different channels.
cv::Mat textured_image(int w = 320, int h = 240) {
  cv::RNG rng(12345);
  cv::Mat noise(h, w, CV_8UC1);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, noise, cv::Size(7, 7), 1.5);
  for (int k = 0; k < 25; ++k) {
    const cv::Point c(rng.uniform(0, w), rng.uniform(0, h));
    const int v = rng.uniform(0, 256);
    if (k % 2)
      cv::rectangle(noise, cv::Rect(c.x, c.y, rng.uniform(8, 40), rng.uniform(8, 40)), cv::Scalar(v),
                    cv::FILLED);
    else
      cv::circle(noise, c, rng.uniform(4, 20), cv::Scalar(v), cv::FILLED);
  }
  cv::Mat bgr;
  cv::merge(std::vector<cv::Mat>{noise, 255 - noise, noise / 2 + 64}, bgr);
  return bgr;
}

Warp to_eigen(const cv::Mat& m) {
  Warp H;
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) H(r, c) = m.at<double>(r, c);
  return H;
}

// Largest displacement between the two warps over the image corners.
double corner_error(const Warp& a, const Warp& b, int w, int h) {
  double worst = 0;
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(0, 0), Eigen::Vector2d(w - 1, 0),
                                   Eigen::Vector2d(0, h - 1), Eigen::Vector2d(w - 1, h - 1)}) {
    const Eigen::Vector3d q(p[0], p[1], 1);
    worst = std::max(worst, (a * q - b * q).norm());
  }
  return worst;
}

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("depthmot_gmc_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

}  // namespace

TEST_CASE("SparseFlowGmc recovers a known small similarity warp", "[gmc][apps]") {
  const cv::Mat img = textured_image();
  // Rotation 1 degree and scale 1.01 about the centre, then a (3, -2) px shift.
  cv::Mat M = cv::getRotationMatrix2D(cv::Point2f(160, 120), 1.0, 1.01);
  M.at<double>(0, 2) += 3.0;
  M.at<double>(1, 2) -= 2.0;
  cv::Mat warped;
  cv::warpAffine(img, warped, M, img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);

  for (int downscale : {2, 1}) {
    INFO("downscale " << downscale);
    SparseFlowGmc gmc(downscale);
    const Warp first = gmc.apply(img);
    CHECK(first == Warp::Identity());
    const Warp H = gmc.apply(warped);
    CHECK(gmc.last_pairs() > 4);
    CHECK(gmc.last_inliers() > 50);
    const double err = corner_error(H, to_eigen(M), img.cols, img.rows);
    INFO("corner error " << err << " px");
    CHECK(err < 0.3);
    // The same frame again: no motion.
    CHECK(corner_error(gmc.apply(warped), Warp::Identity(), img.cols, img.rows) < 0.1);
  }
}

TEST_CASE("SparseFlowGmc returns the identity on frames without corners and keeps going", "[gmc][apps]") {
  SparseFlowGmc gmc;
  const cv::Mat blank(240, 320, CV_8UC3, cv::Scalar(90, 90, 90));
  CHECK(gmc.apply(blank) == Warp::Identity());
  CHECK(gmc.last_corners() == 0);
  CHECK(gmc.apply(blank) == Warp::Identity());
  const cv::Mat img = textured_image();
  CHECK(gmc.apply(img) == Warp::Identity());  // previous frame had no corners
  cv::Mat M = (cv::Mat_<double>(2, 3) << 1, 0, 4, 0, 1, 2);
  cv::Mat shifted;
  cv::warpAffine(img, shifted, M, img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  CHECK(corner_error(gmc.apply(shifted), to_eigen(M), img.cols, img.rows) < 0.3);
  // Textured -> blank: corners of the previous frame cannot be tracked reliably; must not crash.
  const Warp after_blank = gmc.apply(blank);
  CHECK(after_blank.allFinite());
  // A size change restarts the estimation; the wrong pixel type is rejected.
  CHECK(gmc.apply(textured_image(200, 160)) == Warp::Identity());
  CHECK_THROWS_AS(gmc.apply(cv::Mat(10, 10, CV_32FC1, cv::Scalar(0))), std::invalid_argument);
  CHECK_THROWS_AS(gmc.apply(cv::Mat()), std::invalid_argument);
  CHECK_THROWS_AS(SparseFlowGmc(0), std::invalid_argument);
}

TEST_CASE("GMC warp files round-trip and report bad lines with path and line", "[gmc][apps]") {
  const std::string path = temp_path("roundtrip.txt");
  std::vector<Warp> warps(3, Warp::Identity());
  warps[1] << 1.0001, -0.0012345678901234567, 3.25, 0.0012345678901234567, 1.0001, -2.0 / 3.0;
  warps[2] << 0.99, 1e-17, -1234.5678, -1e-300, 1.0 / 3.0, 7;
  write_warp_file(path, warps);
  const std::vector<Warp> back = read_warp_file(path);
  REQUIRE(back.size() == 3);
  for (size_t i = 0; i < 3; ++i) CHECK(back[i] == warps[i]);
  {
    std::ifstream in(path);
    std::string first;
    std::getline(in, first);
    CHECK(first == "0\t1\t0\t0\t0\t1\t0");  // BoT-SORT's tab-separated layout
  }
  CHECK_THROWS_AS(write_warp_file(path, {Warp::Constant(NAN)}), std::invalid_argument);
  CHECK(read_warp_file(path).size() == 3);  // the failed write left the file alone
  std::filesystem::remove(path);

  // Whitespace-tolerant: spaces, tabs, CRLF and blank lines.
  const std::string loose = temp_path("loose.txt");
  write_text(loose, "0 1 0 0 0 1 0\r\n\n1\t 1.0  0.0 2.5\t0 1 -1.5\r\n");
  const std::vector<Warp> lw = read_warp_file(loose);
  REQUIRE(lw.size() == 2);
  CHECK(lw[1](0, 2) == 2.5);
  CHECK(lw[1](1, 2) == -1.5);
  std::filesystem::remove(loose);

  const std::string bad = temp_path("bad.txt");
  const std::string good0 = "0\t1\t0\t0\t0\t1\t0\n";
  struct Case {
    std::string text, line, reason;
  };
  const std::vector<Case> cases = {
      {good0 + "1\t1\t0\t0\t0\t1\n", ":2:", "expected 7 fields"},
      {good0 + "1\t1\t0\tabc\t0\t1\t0\n", ":2:", "expected a number"},
      {good0 + "\n1\t1\t0\tnan\t0\t1\t0\n", ":3:", "finite"},
      {good0 + "1\t1\t0\tinf\t0\t1\t0\n", ":2:", "finite"},
      {good0 + "2\t1\t0\t0\t0\t1\t0\n", ":2:", "expected index 1"},
      {"1\t1\t0\t0\t0\t1\t0\n", ":1:", "expected index 0"},
      {good0 + "x\t1\t0\t0\t0\t1\t0\n", ":2:", "integer index"},
  };
  for (const Case& c : cases) {
    write_text(bad, c.text);
    INFO(c.text);
    try {
      read_warp_file(bad);
      FAIL("no error");
    } catch (const std::runtime_error& e) {
      const std::string msg = e.what();
      CHECK(msg.find(bad + c.line) != std::string::npos);
      CHECK(msg.find(c.reason) != std::string::npos);
    }
  }
  std::filesystem::remove(bad);
  CHECK_THROWS_WITH(read_warp_file(bad), Catch::Contains(bad));
  write_text(bad, "");
  CHECK(read_warp_file(bad).empty());
  std::filesystem::remove(bad);
}
