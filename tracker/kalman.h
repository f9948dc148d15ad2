#pragma once
// Constant-velocity Kalman filters of the ByteTrack family (trackers.md 0.5 and 0.6).
//
// State (8): (cx, cy, a, h, vcx, vcy, va, vh) for ByteTrackKalman (a = w / h) and (cx, cy, w, h, vcx, vcy,
// vw, vh) for BotSortKalman; measurement (4) = the first four entries; dt = 1; F = [[I, I], [0, I]],
// H = [I, 0]. Noise standard deviations use _std_weight_position = 1/20 and _std_weight_velocity = 1/160
// scaled by h (ByteTrack; constants 1e-2 / 1e-5 / 1e-1 for a) or by w and h (BoT-SORT), all diagonal,
// squared. Products are evaluated in the same association order as the numpy code (see kalman.cpp).
// DepthMOT quirk (trackers.md 6.4): its tracks initiate/update with BotSortKalman but predict with
// ByteTrackKalman; both classes act on the same KfMean/KfCov, so call ByteTrackKalman::predict on the
// (x, y, w, h) state to reproduce it.
#include <Eigen/Core>
#include <vector>

namespace depthmot::tracker {

using KfMean = Eigen::Matrix<double, 8, 1>;
using KfCov = Eigen::Matrix<double, 8, 8>;
using KfMeasurement = Eigen::Vector4d;
using KfMeasCov = Eigen::Matrix4d;

// scipy.stats.chi2.ppf(0.95, dof) for dof = 1..9, as the table in kalman_filter.py.
double chi2inv95(int dof);

enum class GatingMetric { kMahalanobis, kGaussian };

class KalmanFilterBase {
 public:
  virtual ~KalmanFilterBase() = default;

  // New track from an unassociated measurement: mean = (z, 0, 0, 0, 0), diagonal covariance.
  void initiate(const KfMeasurement& z, KfMean& mean, KfCov& cov) const;
  // mean <- F mean; cov <- F cov F^T + Q(mean before the step).
  void predict(KfMean& mean, KfCov& cov) const;
  // Batched predict (STrack.multi_predict): same as predict for every (means[i], covs[i]); numpy evaluates
  // (F cov) F^T here instead of F (cov F^T), which can differ from predict() in the last bit.
  void multi_predict(std::vector<KfMean>& means, std::vector<KfCov>& covs) const;
  // One element of multi_predict, in place (the trackers' batched predict without the copies).
  void predict_batched(KfMean& mean, KfCov& cov) const;
  // Measurement-space projection: (H mean, H cov H^T + R(mean)).
  void project(const KfMean& mean, const KfCov& cov, KfMeasurement& proj_mean, KfMeasCov& proj_cov) const;
  // Correction: K = cov H^T S^-1 (Cholesky), mean += K (z - H mean), cov -= K S K^T.
  void update(KfMean& mean, KfCov& cov, const KfMeasurement& z) const;
  // Squared Mahalanobis (or squared Euclidean for kGaussian) distance between the projected state and each
  // row of measurements (N x 4); only_position uses (cx, cy) only (2 dof).
  Eigen::VectorXd gating_distance(const KfMean& mean, const KfCov& cov, const Eigen::MatrixXd& measurements,
                                  bool only_position = false,
                                  GatingMetric metric = GatingMetric::kMahalanobis) const;

  static constexpr double kStdWeightPosition = 1.0 / 20;
  static constexpr double kStdWeightVelocity = 1.0 / 160;

 protected:
  // Standard deviations (not squared) as listed in the Python code.
  virtual KfMean initiate_std(const KfMeasurement& z) const = 0;
  virtual KfMean process_std(const KfMean& mean) const = 0;
  virtual KfMeasurement measurement_std(const KfMean& mean) const = 0;
};

// ByteTrack / FairMOT / DepthMOT tracking_utils kalman_filter.py (x, y, a, h).
class ByteTrackKalman : public KalmanFilterBase {
 protected:
  KfMean initiate_std(const KfMeasurement& z) const override;
  KfMean process_std(const KfMean& mean) const override;
  KfMeasurement measurement_std(const KfMean& mean) const override;
};

// BoT-SORT / SparseTrack kalman_filter.py (x, y, w, h).
class BotSortKalman : public KalmanFilterBase {
 protected:
  KfMean initiate_std(const KfMeasurement& z) const override;
  KfMean process_std(const KfMean& mean) const override;
  KfMeasurement measurement_std(const KfMean& mean) const override;
};

}  // namespace depthmot::tracker
