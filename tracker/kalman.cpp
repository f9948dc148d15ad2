#include "tracker/kalman.h"

#include <cmath>
#include <stdexcept>
#include <string>

// Keep a*b+c as two roundings (no FMA contraction) in the element-wise parts, as numpy does.
#pragma GCC optimize("fp-contract=off")

namespace depthmot::tracker {

namespace {

constexpr double kWp = KalmanFilterBase::kStdWeightPosition;
constexpr double kWv = KalmanFilterBase::kStdWeightVelocity;

KfCov diag_sq(const KfMean& std) {
  KfCov m = KfCov::Zero();
  for (int i = 0; i < 8; ++i) m(i, i) = std[i] * std[i];
  return m;
}

// F = [[I, I], [0, I]] applied as explicit sums, so the rounding matches BLAS on the 0/1 matrix:
// numpy's multi_dot((F, P, F.T)) evaluates F (P F^T) (equal-cost tie), multi_predict evaluates (F P) F^T.
KfCov f_p_ft_right_first(const KfCov& p) {
  KfCov x;  // P F^T
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 8; ++j) x(k, j) = j < 4 ? p(k, j) + p(k, j + 4) : p(k, j);
  KfCov out;  // F X
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) out(i, j) = i < 4 ? x(i, j) + x(i + 4, j) : x(i, j);
  return out;
}

KfCov f_p_ft_left_first(const KfCov& p) {
  KfCov y;  // F P
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) y(i, j) = i < 4 ? p(i, j) + p(i + 4, j) : p(i, j);
  KfCov out;  // Y F^T
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) out(i, j) = j < 4 ? y(i, j) + y(i, j + 4) : y(i, j);
  return out;
}

// Unblocked lower Cholesky of the leading d x d block (LAPACK potf2 order); throws if not positive definite.
// Small fixed-size loops on purpose: they avoid Eigen's GEMM kernels for these 4 x 4 problems.
Eigen::Matrix4d cholesky_lower(const KfMeasCov& s, int d, const char* op) {
  Eigen::Matrix4d l = Eigen::Matrix4d::Zero();
  for (int j = 0; j < d; ++j) {
    double diag = s(j, j);
    for (int k = 0; k < j; ++k) diag -= l(j, k) * l(j, k);
    if (!(diag > 0))
      throw std::runtime_error(std::string("[") + op + "] projected covariance is not positive definite");
    l(j, j) = std::sqrt(diag);
    for (int i = j + 1; i < d; ++i) {
      double v = s(i, j);
      for (int k = 0; k < j; ++k) v -= l(i, k) * l(j, k);
      l(i, j) = v / l(j, j);
    }
  }
  return l;
}

KfMean f_mean(const KfMean& m) {
  KfMean out = m;
  for (int i = 0; i < 4; ++i) out[i] = m[i] + m[i + 4];
  return out;
}

}  // namespace

double chi2inv95(int dof) {
  static constexpr double kTable[9] = {3.8415, 5.9915, 7.8147, 9.4877, 11.070,
                                       12.592, 14.067, 15.507, 16.919};
  if (dof < 1 || dof > 9)
    throw std::invalid_argument("[chi2inv95] expected dof in 1..9, got " + std::to_string(dof));
  return kTable[dof - 1];
}

void KalmanFilterBase::initiate(const KfMeasurement& z, KfMean& mean, KfCov& cov) const {
  mean << z, 0, 0, 0, 0;
  cov = diag_sq(initiate_std(z));
}

void KalmanFilterBase::predict(KfMean& mean, KfCov& cov) const {
  const KfCov q = diag_sq(process_std(mean));
  mean = f_mean(mean);
  cov = f_p_ft_right_first(cov) + q;
}

void KalmanFilterBase::multi_predict(std::vector<KfMean>& means, std::vector<KfCov>& covs) const {
  if (means.size() != covs.size())
    throw std::invalid_argument("[multi_predict] expected as many covariances as means, got " +
                                std::to_string(covs.size()) + " and " + std::to_string(means.size()));
  for (size_t i = 0; i < means.size(); ++i) predict_batched(means[i], covs[i]);
}

void KalmanFilterBase::predict_batched(KfMean& mean, KfCov& cov) const {
  const KfCov q = diag_sq(process_std(mean));
  mean = f_mean(mean);
  cov = f_p_ft_left_first(cov) + q;
}

void KalmanFilterBase::project(const KfMean& mean, const KfCov& cov, KfMeasurement& proj_mean,
                               KfMeasCov& proj_cov) const {
  const KfMeasurement std = measurement_std(mean);
  proj_mean = mean.head<4>();
  proj_cov = cov.topLeftCorner<4, 4>();
  for (int i = 0; i < 4; ++i) proj_cov(i, i) += std[i] * std[i];
}

void KalmanFilterBase::update(KfMean& mean, KfCov& cov, const KfMeasurement& z) const {
  KfMeasurement pm;
  KfMeasCov s;
  project(mean, cov, pm, s);
  // K^T = cho_solve(cho_factor(S, lower=True), (P H^T)^T): per column, L y = b then L^T x = y.
  const Eigen::Matrix4d l = cholesky_lower(s, 4, "KalmanFilter::update");
  Eigen::Matrix<double, 8, 4> k;
  for (int col = 0; col < 8; ++col) {
    double y[4], x[4];
    for (int i = 0; i < 4; ++i) {
      double v = cov(col, i);  // column `col` of (P H^T)^T
      for (int q = 0; q < i; ++q) v -= l(i, q) * y[q];
      y[i] = v / l(i, i);
    }
    for (int i = 3; i >= 0; --i) {
      double v = y[i];
      for (int q = i + 1; q < 4; ++q) v -= l(q, i) * x[q];
      x[i] = v / l(i, i);
    }
    for (int i = 0; i < 4; ++i) k(col, i) = x[i];
  }
  KfMeasurement innovation;
  for (int i = 0; i < 4; ++i) innovation[i] = z[i] - pm[i];
  for (int i = 0; i < 8; ++i) {
    double acc = 0;
    for (int q = 0; q < 4; ++q) acc += innovation[q] * k(i, q);
    mean[i] = mean[i] + acc;
  }
  // multi_dot((K, S, K^T)) evaluates K (S K^T).
  Eigen::Matrix<double, 4, 8> skt;
  for (int a = 0; a < 4; ++a)
    for (int j = 0; j < 8; ++j) {
      double acc = 0;
      for (int b = 0; b < 4; ++b) acc += s(a, b) * k(j, b);
      skt(a, j) = acc;
    }
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      double acc = 0;
      for (int a = 0; a < 4; ++a) acc += k(i, a) * skt(a, j);
      cov(i, j) = cov(i, j) - acc;
    }
}

Eigen::VectorXd KalmanFilterBase::gating_distance(const KfMean& mean, const KfCov& cov,
                                                  const Eigen::MatrixXd& measurements, bool only_position,
                                                  GatingMetric metric) const {
  if (measurements.rows() > 0 && measurements.cols() != 4)
    throw std::invalid_argument("[gating_distance] expected N x 4 measurements, got " +
                                std::to_string(measurements.rows()) + " x " +
                                std::to_string(measurements.cols()));
  KfMeasurement pm;
  KfMeasCov s;
  project(mean, cov, pm, s);
  const int d = only_position ? 2 : 4;
  Eigen::VectorXd out(measurements.rows());
  if (metric == GatingMetric::kGaussian) {
    for (Eigen::Index n = 0; n < measurements.rows(); ++n) {
      double acc = 0;
      for (int i = 0; i < d; ++i) acc += (measurements(n, i) - pm[i]) * (measurements(n, i) - pm[i]);
      out[n] = acc;
    }
    return out;
  }
  // numpy cholesky + solve_triangular on the leading d x d block.
  const Eigen::Matrix4d l = cholesky_lower(s, d, "gating_distance");
  for (Eigen::Index n = 0; n < measurements.rows(); ++n) {
    double z[4], acc = 0;
    for (int i = 0; i < d; ++i) {
      double v = measurements(n, i) - pm[i];
      for (int k = 0; k < i; ++k) v -= l(i, k) * z[k];
      z[i] = v / l(i, i);
      acc += z[i] * z[i];
    }
    out[n] = acc;
  }
  return out;
}

KfMean ByteTrackKalman::initiate_std(const KfMeasurement& z) const {
  const double h = z[3];
  KfMean s;
  s << 2 * kWp * h, 2 * kWp * h, 1e-2, 2 * kWp * h, 10 * kWv * h, 10 * kWv * h, 1e-5, 10 * kWv * h;
  return s;
}

KfMean ByteTrackKalman::process_std(const KfMean& mean) const {
  const double h = mean[3];
  KfMean s;
  s << kWp * h, kWp * h, 1e-2, kWp * h, kWv * h, kWv * h, 1e-5, kWv * h;
  return s;
}

KfMeasurement ByteTrackKalman::measurement_std(const KfMean& mean) const {
  const double h = mean[3];
  return {kWp * h, kWp * h, 1e-1, kWp * h};
}

KfMean BotSortKalman::initiate_std(const KfMeasurement& z) const {
  const double w = z[2], h = z[3];
  KfMean s;
  s << 2 * kWp * w, 2 * kWp * h, 2 * kWp * w, 2 * kWp * h, 10 * kWv * w, 10 * kWv * h, 10 * kWv * w,
      10 * kWv * h;
  return s;
}

KfMean BotSortKalman::process_std(const KfMean& mean) const {
  const double w = mean[2], h = mean[3];
  KfMean s;
  s << kWp * w, kWp * h, kWp * w, kWp * h, kWv * w, kWv * h, kWv * w, kWv * h;
  return s;
}

KfMeasurement BotSortKalman::measurement_std(const KfMean& mean) const {
  const double w = mean[2], h = mean[3];
  return {kWp * w, kWp * h, kWp * w, kWp * h};
}

}  // namespace depthmot::tracker
