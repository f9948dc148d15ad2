// DepthMOT's self-supervised depth objective (depth/camera.h, depth/losses.h): float64 gradchecks, values
// and gradients vs PyTorch (tools/fixtures/depth_losses.py), and a rendered two-view plane scene.

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "core/core.h"
#include "depth/camera.h"
#include "depth/geometry.h"
#include "depth/losses.h"
#include "tests/fixtures.h"
#include "tests/gradcheck.h"

using namespace depthmot;
using core::Tensor;
using depthmot::testing::fixture_tensor;
using depthmot::testing::rand_leaf;
using depthmot::testing::require_close;

namespace {

Tensor leaf_of(const Tensor& t) {
  return t.detach().clone().set_requires_grad(true);
}

// [B, 4, 4] pose from small axis-angle / translation values (angle away from 0).
Tensor small_pose(int64_t b, uint64_t seed) {
  core::NoGradGuard no_grad;
  const Tensor aa = rand_leaf({b, 1, 3}, 0.05, 0.15, seed).detach();
  const Tensor t = rand_leaf({b, 1, 3}, -0.2, 0.2, seed + 1).detach();
  return depth::transformation_from_parameters(aa, t);
}

}  // namespace

TEST_CASE("kitti_intrinsics: KITTI-average K and its inverse", "[depth][loss]") {
  const auto in = depth::kitti_intrinsics(1088, 608, core::DType::Float64);
  CHECK(in.K.at({0, 0}) == Approx(0.58 * 1088));
  CHECK(in.K.at({1, 1}) == Approx(1.92 * 608));
  CHECK(in.K.at({0, 2}) == Approx(544));
  CHECK(in.K.at({1, 2}) == Approx(304));
  CHECK(in.K.at({3, 3}) == 1.0);
  const Tensor eye = core::matmul(in.K, in.inv_K);
  for (int64_t i = 0; i < 4; ++i)
    for (int64_t j = 0; j < 4; ++j) CHECK(eye.at({i, j}) == Approx(i == j ? 1.0 : 0.0).margin(1e-12));
  CHECK_THROWS_AS(depth::kitti_intrinsics(0, 4), std::invalid_argument);
}

TEST_CASE("gradcheck: ssim", "[depth][loss][gradcheck]") {
  // Values in [0.2, 0.8] keep the clamp inactive.
  const Tensor x = rand_leaf({1, 2, 4, 5}, 0.2, 0.8, 3), y = rand_leaf({1, 2, 4, 5}, 0.2, 0.8, 4);
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& v) { return depth::ssim(v[0], v[1]); }, {x, y});
}

TEST_CASE("gradcheck: photometric", "[depth][loss][gradcheck]") {
  const Tensor x = rand_leaf({1, 3, 4, 4}, 0.2, 0.8, 5), y = rand_leaf({1, 3, 4, 4}, 0.2, 0.8, 6);
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& v) { return depth::photometric_error(v[0], v[1]); },
                    {x, y});
}

TEST_CASE("gradcheck: backproject", "[depth][loss][gradcheck]") {
  const Tensor d = rand_leaf({2, 1, 3, 4}, 1.0, 3.0, 7);
  const Tensor ik = depth::kitti_intrinsics(4, 3, core::DType::Float64).inv_K.unsqueeze(0).expand({2, 4, 4});
  const Tensor ikl = leaf_of(ik.contiguous());
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& v) { return depth::backproject(v[0], v[1]); }, {d, ikl});
}

TEST_CASE("gradcheck: transform_from_axis_angle", "[depth][loss][gradcheck]") {
  const Tensor aa = rand_leaf({2, 1, 3}, 0.1, 0.6, 8), t = rand_leaf({2, 1, 3}, -0.5, 0.5, 9);
  for (bool invert : {false, true}) {
    INFO("invert " << invert);
    REQUIRE_GRADCHECK(
        [invert](const std::vector<Tensor>& v) {
          return depth::transformation_from_parameters(v[0], v[1], invert);
        },
        {aa, t});
  }
}

TEST_CASE("gradcheck: project", "[depth][loss][gradcheck]") {
  const int64_t h = 3, w = 4;
  const auto in = depth::kitti_intrinsics(w, h, core::DType::Float64);
  core::Tensor pts;
  {
    core::NoGradGuard no_grad;
    pts = depth::backproject(rand_leaf({2, 1, h, w}, 1.0, 3.0, 10).detach(), in.inv_K);
  }
  const Tensor p = leaf_of(pts), T = leaf_of(small_pose(2, 11)), K = leaf_of(in.K);
  REQUIRE_GRADCHECK([&](const std::vector<Tensor>& v) { return depth::project(v[0], v[1], v[2], h, w); },
                    {p, K, T});
}

TEST_CASE("gradcheck: reproject", "[depth][loss][gradcheck]") {
  const int64_t h = 3, w = 4;
  const auto in = depth::kitti_intrinsics(w, h, core::DType::Float64);
  const Tensor d = rand_leaf({2, 1, h, w}, 1.0, 3.0, 20), T = leaf_of(small_pose(2, 21));
  const Tensor K = leaf_of(in.K), ik = leaf_of(in.inv_K.unsqueeze(0).expand({2, 4, 4}).contiguous());
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& v) { return depth::reproject(v[0], v[1], v[2], v[3]); },
                    {d, ik, K, T});
}

TEST_CASE("reproject: equals project(backproject(...)), values and gradients", "[depth][loss]") {
  core::Generator gen(22);
  for (const auto& [b, h, w] : std::vector<std::array<int64_t, 3>>{{2, 5, 7}, {1, 2, 2}, {3, 9, 4}}) {
    const auto in = depth::kitti_intrinsics(w, h, core::DType::Float64);
    const Tensor d0 = rand_leaf({b, 1, h, w}, 0.5, 20.0, 23).detach();
    const Tensor T0 = small_pose(b, 24);
    const Tensor g = core::randn({b, h, w, 2}, core::DType::Float64, &gen);
    auto run = [&](bool fused) {
      const Tensor d = leaf_of(d0), T = leaf_of(T0), K = leaf_of(in.K), ik = leaf_of(in.inv_K);
      const Tensor out =
          fused ? depth::reproject(d, ik, K, T) : depth::project(depth::backproject(d, ik), K, T, h, w);
      out.backward(g);
      return std::vector<Tensor>{out, d.grad(), T.grad(), K.grad(), ik.grad()};
    };
    const auto a = run(true), r = run(false);
    for (size_t i = 0; i < a.size(); ++i) {
      INFO("b " << b << " " << h << "x" << w << " tensor " << i);
      require_close(a[i], r[i], 1e-10, 1e-10);
    }
  }
}

TEST_CASE("gradcheck: smoothness", "[depth][loss][gradcheck]") {
  const Tensor d = rand_leaf({2, 1, 3, 4}, 0.1, 1.0, 12), img = rand_leaf({2, 3, 3, 4}, 0.0, 1.0, 13);
  REQUIRE_GRADCHECK([](const std::vector<Tensor>& v) { return depth::smoothness_loss(v[0], v[1]); },
                    {d, img});
}

TEST_CASE("gradcheck: uncertainty", "[depth][loss][gradcheck]") {
  const Tensor det = rand_leaf({}, 0.5, 2.0, 14), dep = rand_leaf({}, 0.01, 0.2, 15);
  const Tensor sd = rand_leaf({1}, -2.0, -1.5, 16), sp = rand_leaf({1}, -1.2, -0.8, 17);
  REQUIRE_GRADCHECK(
      [](const std::vector<Tensor>& v) { return depth::uncertainty_loss(v[0], v[1], v[2], v[3]); },
      {det, dep, sd, sp});
}

TEST_CASE("uncertainty_loss: DepthMOT's weighting at the initial values", "[depth][loss]") {
  const Tensor det = core::scalar_tensor(1.5, core::DType::Float64);
  const Tensor dep = core::scalar_tensor(0.04, core::DType::Float64);
  const Tensor sd = core::full({1}, depth::kUncertaintyInitDet, core::DType::Float64);
  const Tensor sp = core::full({1}, depth::kUncertaintyInitDepth, core::DType::Float64);
  const double expect = 0.5 * (std::exp(1.85) * 1.5 + std::exp(1.05) * 50 * 0.04 - 1.85 - 1.05);
  CHECK(depth::uncertainty_loss(det, dep, sd, sp).item() == Approx(expect).epsilon(1e-12));
}

TEST_CASE("ssim, photometric_error, smoothness_loss match PyTorch", "[depth][loss]") {
  const auto fx = depthmot::testing::load_fixture("dloss_parts");
  auto f = [&](const std::string& k) { return fixture_tensor(fx, k); };
  // A two-input op against the fixture: output, then both input gradients for the stored cotangent.
  auto check_binary = [&](auto op, const std::string& pre, const std::string& a, const std::string& b) {
    const Tensor x = leaf_of(f(pre + "." + a)), y = leaf_of(f(pre + "." + b));
    const Tensor o = op(x, y);
    require_close(o, f(pre + ".out"), 1e-10, 1e-12);
    o.backward(f(pre + ".grad_out"));
    require_close(x.grad(), f(pre + ".grad_" + a), 1e-9, 1e-11);
    require_close(y.grad(), f(pre + ".grad_" + b), 1e-9, 1e-11);
    return o;
  };
  SECTION("ssim") {
    check_binary([](const Tensor& x, const Tensor& y) { return depth::ssim(x, y); }, "ssim", "x", "y");
  }
  SECTION("photometric") {
    const Tensor o =
        check_binary([](const Tensor& p, const Tensor& t) { return depth::photometric_error(p, t); }, "photo",
                     "pred", "target");
    REQUIRE(o.sizes() == core::Shape{1, 1, 6, 7});
  }
  SECTION("smoothness") {
    const Tensor d = leaf_of(f("smooth.disp")), im = leaf_of(f("smooth.img"));
    const Tensor o = depth::smoothness_loss(d, im);
    require_close(o, f("smooth.out"), 1e-10, 1e-12);
    o.backward();
    require_close(d.grad(), f("smooth.grad_disp"), 1e-9, 1e-11);
    require_close(im.grad(), f("smooth.grad_img"), 1e-9, 1e-11);
  }
}

TEST_CASE("backproject and project match monodepth2 (PyTorch)", "[depth][loss]") {
  const auto fx = depthmot::testing::load_fixture("dloss_parts");
  auto f = [&](const std::string& k) { return fixture_tensor(fx, k); };
  const Tensor d = leaf_of(f("cam.depth"));
  const Tensor pts = depth::backproject(d, f("cam.inv_K"));
  require_close(pts, f("cam.points"), 1e-12, 1e-12);
  pts.backward(f("cam.grad_points_out"));
  require_close(d.grad(), f("cam.grad_depth"), 1e-10, 1e-12);

  const Tensor p = leaf_of(f("cam.points")), T = leaf_of(f("cam.T"));
  const Tensor pix = depth::project(p, f("cam.K"), T, 4, 5);
  REQUIRE(pix.sizes() == core::Shape{2, 4, 5, 2});
  require_close(pix, f("cam.pix"), 1e-10, 1e-12);
  pix.backward(f("cam.grad_pix_out"));
  require_close(T.grad(), f("cam.grad_T"), 1e-9, 1e-11);
  require_close(p.grad(), f("cam.grad_points"), 1e-9, 1e-11);
}

TEST_CASE("depth_loss: multi-scale MotDepthLoss matches PyTorch (tie-break off)", "[depth][loss]") {
  const auto fx = depthmot::testing::load_fixture("dloss_full");
  auto f = [&](const std::string& k) { return fixture_tensor(fx, k); };
  std::vector<Tensor> disps;
  for (int s = 0; s < 4; ++s) disps.push_back(leaf_of(f("disp_" + std::to_string(s))));
  const Tensor aa_p = leaf_of(f("aa_prev")), t_p = leaf_of(f("t_prev"));
  const Tensor aa_n = leaf_of(f("aa_next")), t_n = leaf_of(f("t_next"));
  const Tensor T_prev = depth::transformation_from_parameters(aa_p, t_p, true);
  const Tensor T_next = depth::transformation_from_parameters(aa_n, t_n, false);
  depth::DepthLossOptions opt;
  opt.identity_noise = false;
  const auto r =
      depth::depth_loss(disps, f("target"), f("prev"), f("next"), T_prev, T_next, f("K"), f("inv_K"), opt);
  require_close(r.loss, f("loss"), 1e-10, 1e-12);
  REQUIRE(r.scale_losses.size() == 4);
  require_close(core::stack(r.scale_losses), f("scale_loss"), 1e-10, 1e-12);
  r.loss.backward();
  for (int s = 0; s < 4; ++s) {
    INFO("scale " << s);
    require_close(disps[s].grad(), f("grad_disp_" + std::to_string(s)), 1e-7, 1e-11);
  }
  require_close(aa_p.grad(), f("grad_aa_prev"), 1e-7, 1e-11);
  require_close(t_p.grad(), f("grad_t_prev"), 1e-7, 1e-11);
  require_close(aa_n.grad(), f("grad_aa_next"), 1e-7, 1e-11);
  require_close(t_n.grad(), f("grad_t_next"), 1e-7, 1e-11);

  SECTION("float32 agrees, and the tie-break noise barely moves the loss") {
    std::vector<Tensor> d32;
    for (const Tensor& d : disps) d32.push_back(d.detach().to(core::DType::Float32));
    auto f32 = [&](const std::string& k) { return f(k).to(core::DType::Float32); };
    core::Generator gen(5);
    depth::DepthLossOptions noisy;
    noisy.gen = &gen;
    const auto r32 = depth::depth_loss(
        d32, f32("target"), f32("prev"), f32("next"), T_prev.detach().to(core::DType::Float32),
        T_next.detach().to(core::DType::Float32), f32("K"), f32("inv_K"), noisy);
    CHECK(r32.loss.dtype() == core::DType::Float32);
    CHECK(r32.loss.item() == Approx(f("loss").item()).epsilon(1e-4));
  }
}

TEST_CASE("depth_loss rejects bad shapes", "[depth][loss]") {
  const Tensor img = core::zeros({1, 3, 4, 6});
  const Tensor T = core::zeros({1, 4, 4});
  const auto in = depth::kitti_intrinsics(6, 4);
  CHECK_THROWS_AS(depth::depth_loss({}, img, img, img, T, T, in.K, in.inv_K), std::invalid_argument);
  CHECK_THROWS_AS(depth::depth_loss({core::zeros({1, 2, 4, 6})}, img, img, img, T, T, in.K, in.inv_K),
                  std::invalid_argument);
  CHECK_THROWS_AS(depth::depth_loss({core::zeros({1, 1, 4, 6})}, img, core::zeros({1, 3, 4, 5}), img, T, T,
                                    in.K, in.inv_K),
                  std::invalid_argument);
  CHECK_THROWS_AS(depth::ssim(img, core::zeros({1, 3, 4, 5})), std::invalid_argument);
  CHECK_THROWS_AS(depth::project(core::zeros({1, 4, 10}), in.K, T, 4, 6), std::invalid_argument);
}

namespace {

// Smooth texture of the plane Z = z0, in plane coordinates (X, Y).
double plane_texture(double X, double Y, int c) {
  return 0.5 + 0.2 * std::sin(3.1 * X + 0.7 * c) * std::cos(2.3 * Y - 0.4 * c) +
         0.1 * std::sin(5.3 * X + 4.1 * Y);
}

// Renders the fronto-parallel plane Z = z0 (target camera coordinates) seen by a camera with pose
// p_src = R p_tgt + t. The target view (sampled = false) puts pixel (i, j) at projection coordinate
// (u, v) = (j, i), as backproject does. A view that grid_sample reads (sampled = true) puts it at
// u = (j + 0.5) (W - 1) / W, v = (i + 0.5) (H - 1) / H: monodepth2 normalises by W - 1 but samples with
// align_corners=False, and under this convention a perfect warp lands exactly on the rendered content.
Tensor render_plane(int64_t h, int64_t w, const depth::Intrinsics& in, const double R[3][3],
                    const double t[3], double z0, bool sampled) {
  const double fx = in.K.at({0, 0}), fy = in.K.at({1, 1}), cx = in.K.at({0, 2}), cy = in.K.at({1, 2});
  Tensor img = core::zeros({1, 3, h, w}, core::DType::Float64);
  for (int64_t i = 0; i < h; ++i)
    for (int64_t j = 0; j < w; ++j) {
      const double u = sampled ? (double(j) + 0.5) * double(w - 1) / double(w) : double(j);
      const double v = sampled ? (double(i) + 0.5) * double(h - 1) / double(h) : double(i);
      const double d[3] = {(u - cx) / fx, (v - cy) / fy, 1.0};  // source ray
      // p_tgt = R^T (s d - t); solve p_tgt.z = z0 for s.
      const double rd = R[0][2] * d[0] + R[1][2] * d[1] + R[2][2] * d[2];
      const double rt = R[0][2] * t[0] + R[1][2] * t[1] + R[2][2] * t[2];
      const double s = (z0 + rt) / rd;
      double p[2];
      for (int k = 0; k < 2; ++k)
        p[k] = R[0][k] * (s * d[0] - t[0]) + R[1][k] * (s * d[1] - t[1]) + R[2][k] * (s * d[2] - t[2]);
      for (int c = 0; c < 3; ++c) img.set({0, c, i, j}, plane_texture(p[0], p[1], c));
    }
  return img;
}

}  // namespace

TEST_CASE("warping a rendered plane with the true depth and pose reproduces the target", "[depth][loss]") {
  const int64_t h = 24, w = 32;
  const double z0 = 2.0;
  const auto in = depth::kitti_intrinsics(w, h, core::DType::Float64);
  // Source pose: a small rotation about y and z and a sideways / forward translation.
  const Tensor aa = core::from_vector<double>({0.0, 0.02, 0.01}, {1, 1, 3});
  const Tensor tr = core::from_vector<double>({0.08, -0.02, 0.05}, {1, 1, 3});
  const Tensor T = depth::transformation_from_parameters(aa, tr);
  double R[3][3], t[3];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R[r][c] = T.at({0, r, c});
    t[r] = T.at({0, r, 3});
  }
  const double I[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, zero[3] = {0, 0, 0};
  const Tensor target = render_plane(h, w, in, I, zero, z0, false);
  const Tensor source = render_plane(h, w, in, R, t, z0, true);

  const Tensor depth_map = core::full({1, 1, h, w}, z0, core::DType::Float64);
  const Tensor points = depth::backproject(depth_map, in.inv_K);
  auto interior_error = [&](const Tensor& pose) {
    const Tensor warped =
        core::grid_sample(source, depth::project(points, in.K, pose, h, w), core::GridPadding::Border, false);
    // Drop a 4-pixel frame: the border padding and SSIM's reflection pad are not geometric.
    return core::mean(depth::photometric_error(warped, target).narrow(2, 4, h - 8).narrow(3, 4, w - 8))
        .item();
  };
  const double identity_err = core::mean(depth::photometric_error(source, target)).item();
  const double true_err = interior_error(T);
  const Tensor wrong =
      depth::transformation_from_parameters(core::from_vector<double>({0.0, -0.02, 0.0}, {1, 1, 3}),
                                            core::from_vector<double>({-0.08, 0.03, 0.0}, {1, 1, 3}));
  const double wrong_err = interior_error(wrong);
  INFO("identity " << identity_err << ", true pose " << true_err << ", wrong pose " << wrong_err);
  CHECK(true_err < 1e-3);  // bilinear interpolation error only (4x smaller at 2x resolution)
  CHECK(wrong_err > 10 * true_err);
  CHECK(identity_err > 10 * true_err);

  SECTION("depth_loss is lowest at the true disparity") {
    // disp giving depth z0 under disp_to_depth(0.1, 500), at all four scales; frame t+1 = t-1 = source.
    const double disp_true = (1.0 / z0 - 1.0 / 500) / (1.0 / 0.1 - 1.0 / 500);
    depth::DepthLossOptions opt;
    opt.identity_noise = false;
    auto loss_at = [&](double disp) {
      std::vector<Tensor> disps;
      for (int s = 0; s < 4; ++s)
        disps.push_back(core::full({1, 1, h >> s, w >> s}, disp, core::DType::Float64));
      return depth::depth_loss(disps, target, source, source, T, T, in.K, in.inv_K, opt).loss.item();
    };
    const double l_true = loss_at(disp_true);
    INFO("loss at true disp " << l_true << ", at 2x " << loss_at(2 * disp_true) << ", at 0.5x "
                              << loss_at(0.5 * disp_true));
    CHECK(l_true < loss_at(2 * disp_true));
    CHECK(l_true < loss_at(0.5 * disp_true));
  }
}

TEST_CASE("gradcheck: depth_loss", "[depth][loss][gradcheck]") {
  // Two scales on a 6x8 image; gradients w.r.t. the disparities and both poses' parameters.
  const int64_t h = 6, w = 8;
  const auto in = depth::kitti_intrinsics(w, h, core::DType::Float64);
  Tensor target, prev, next;
  {
    core::NoGradGuard no_grad;
    target = rand_leaf({1, 3, h, w}, 0.1, 0.9, 20).detach();
    prev = rand_leaf({1, 3, h, w}, 0.1, 0.9, 21).detach();
    next = rand_leaf({1, 3, h, w}, 0.1, 0.9, 22).detach();
  }
  const Tensor d0 = rand_leaf({1, 1, h, w}, 0.02, 0.08, 23),
               d1 = rand_leaf({1, 1, h / 2, w / 2}, 0.02, 0.08, 24);
  const Tensor aa = rand_leaf({1, 1, 3}, 0.02, 0.06, 25), t = rand_leaf({1, 1, 3}, -0.3, 0.3, 26);
  depth::DepthLossOptions opt;
  opt.identity_noise = false;
  REQUIRE_GRADCHECK(
      [&](const std::vector<Tensor>& v) {
        const Tensor Tp = depth::transformation_from_parameters(v[2], v[3], true);
        const Tensor Tn = depth::transformation_from_parameters(v[2], v[3], false);
        return depth::depth_loss({v[0], v[1]}, target, prev, next, Tp, Tn, in.K, in.inv_K, opt).loss;
      },
      {d0, d1, aa, t});
}
