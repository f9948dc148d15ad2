#include "tracker/cmc.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace depthmot::tracker {

void apply_affine(const Affine2x3& H, StateLayout layout, KfMean& mean, KfCov& cov) {
  // M is block diagonal; plain loops (Eigen's fixed 8x8 products trip GCC 12's AVX-512 warnings).
  double M[8][8] = {};
  if (layout == StateLayout::kXywh) {
    for (int k = 0; k < 4; ++k)
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b) M[2 * k + a][2 * k + b] = H(a, b);
  } else {
    const double s = std::sqrt(std::abs(H(0, 0) * H(1, 1) - H(0, 1) * H(1, 0)));
    for (int k : {0, 4})
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b) M[k + a][k + b] = H(a, b);
    M[2][2] = M[6][6] = 1;
    M[3][3] = M[7][7] = s;
  }
  KfMean m;
  double mp[8][8];
  for (int i = 0; i < 8; ++i) {
    m[i] = 0;
    for (int j = 0; j < 8; ++j) {
      m[i] += M[i][j] * mean[j];
      mp[i][j] = 0;
      for (int k = 0; k < 8; ++k) mp[i][j] += M[i][k] * cov(k, j);
    }
  }
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      double acc = 0;
      for (int k = 0; k < 8; ++k) acc += mp[i][k] * M[j][k];
      cov(i, j) = acc;
    }
  mean = m;
  mean[0] += H(0, 2);
  mean[1] += H(1, 2);
}

Eigen::Vector2d map_pixel(const PoseCompensation& pc, double u, double v) {
  const DepthView& d = pc.depth;
  if (d.data == nullptr || d.width <= 0 || d.height <= 0)
    throw std::invalid_argument("[map_pixel] expected a depth map, got none");
  // torch .long() truncates toward zero, then clamp (DepthMOT map_coord).
  const int col = static_cast<int>(std::clamp<double>(std::trunc(u), 0, d.width - 1));
  const int row = static_cast<int>(std::clamp<double>(std::trunc(v), 0, d.height - 1));
  const Eigen::Vector3d ray = pc.K.inverse() * Eigen::Vector3d(u, v, 1);
  Eigen::Vector4d X;
  X << ray * static_cast<double>(d.at(col, row)), 1;
  Eigen::Matrix<double, 3, 4> P = pc.K * pc.T.topRows<3>();
  const Eigen::Vector3d p = P * X;
  return p.head<2>() / (p[2] + 1e-7);
}

Box compensate_box(const PoseCompensation& pc, const Box& b) {
  const Eigen::Vector4d tlbr = b.tlbr();
  const Eigen::Vector2d bl = map_pixel(pc, tlbr[0], tlbr[3]);
  const Eigen::Vector2d br = map_pixel(pc, tlbr[2], tlbr[3]);
  const double x1 = bl[0], x2 = br[0], y2 = br[1];
  const double y1 = pc.keep_height ? y2 - b.h : tlbr[1];
  return Box::from_tlbr(Eigen::Vector4d(x1, y1, x2, y2));
}

void set_box(StateLayout layout, const Box& box, KfMean& mean) {
  mean.head<4>() = layout == StateLayout::kXywh ? box.xywh() : box.xyah();
}

}  // namespace depthmot::tracker
