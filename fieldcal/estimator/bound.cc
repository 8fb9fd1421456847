#include "fieldcal/estimator/bound.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <ceres/ceres.h>
#include <Eigen/Eigenvalues>

#include "fieldcal/estimator/attitude.h"
#include "fieldcal/estimator/parallel.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/residuals/latent_attitude.h"

namespace fieldcal {
namespace {

// The attitudes of the same readings after the calibration's matrices are
// multiplied by Q (K -> Q K): R_i -> R_i Q^T. A reflection Q (det K < 0) is
// completed to a rotation by the mirror y -> -y, which leaves g_w and h_w
// (both in the x-z plane) unchanged.
std::vector<Eigen::Quaterniond> MoveAttitudes(
    const std::vector<Eigen::Quaterniond>& attitudes,
    const Eigen::Matrix3d& Q) {
  Eigen::Matrix3d mirror = Eigen::Matrix3d::Identity();
  if (Q.determinant() < 0) mirror(1, 1) = -1.0;
  std::vector<Eigen::Quaterniond> moved;
  moved.reserve(attitudes.size());
  for (const Eigen::Quaterniond& q : attitudes) {
    moved.emplace_back(mirror * q.toRotationMatrix() * Q.transpose());
  }
  return moved;
}

StatusOr<Uncertainty> BoundInGauge(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const PoseCounts& counts, double mag_noise, double acc_noise,
    Gauge gauge) {
  if (!HasInvertibleMatrices(truth)) {
    return InvalidInput("the calibration has a singular matrix");
  }
  // A frame gauge is fixed by restricted sensor models, not reached by a
  // rotation: the truth must come in it.
  const bool frame = gauge == Gauge::kMagFrame || gauge == Gauge::kAccFrame;
  if (frame && (truth.gauge != gauge ||
                ModelGauge(Gauge::kMagUpper, truth.mag_model,
                           truth.acc_model) != gauge)) {
    return InvalidInput(std::string("the bound in ") + GaugeName(gauge) +
                        " needs a truth with that gauge's sensor models");
  }
  const Calibration in_gauge = frame ? truth : ToGauge(truth, gauge);
  StatusOr<LatentInformation> information = ComputeLatentInformation(
      in_gauge,
      frame ? attitudes : MoveAttitudes(attitudes, GaugeRotation(truth, gauge)),
      counts, mag_noise, acc_noise, /*num_threads=*/1);
  if (!information.ok()) return information.status();
  return InvertInformation(information->reduced, in_gauge);
}

}  // namespace

StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    double mag_noise, double acc_noise, Gauge gauge) {
  if (attitudes.empty()) return InvalidInput("no attitudes");
  const int n = static_cast<int>(attitudes.size());
  return BoundInGauge(truth, attitudes, *CountPoses(n, nullptr), mag_noise,
                      acc_noise, gauge);
}

StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& pose, double mag_noise, double acc_noise,
    Gauge gauge) {
  if (pose.empty()) return InvalidInput("no samples");
  StatusOr<PoseCounts> counts =
      CountPoses(static_cast<int>(attitudes.size()), &pose);
  if (!counts.ok()) return counts.status();
  return BoundInGauge(truth, attitudes, *counts, mag_noise, acc_noise, gauge);
}

StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<bool>& acc_used, double mag_noise, double acc_noise,
    Gauge gauge) {
  const int n = static_cast<int>(attitudes.size());
  if (n == 0 || acc_used.size() != attitudes.size()) {
    return InvalidInput("one accelerometer flag per attitude is needed");
  }
  std::vector<int> own(n);
  std::iota(own.begin(), own.end(), 0);
  return BoundInGauge(truth, attitudes,
                      CountReadings(n, own, std::vector<bool>(n, true), acc_used),
                      mag_noise, acc_noise, gauge);
}

StatusOr<SurveyBound> SurveyCramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& group, const Eigen::Vector3d& named_axis,
    const Eigen::Vector2d& tilt, double mag_noise, double acc_noise) {
  if (truth.gauge != Gauge::kAccUpper) {
    return InvalidInput("the survey bound needs a truth in acc_upper");
  }
  if (attitudes.empty() || group.size() != attitudes.size()) {
    return InvalidInput("one group index per attitude is needed");
  }
  StatusOr<Eigen::MatrixXd> information = ComputeSurveyInformation(
      truth, attitudes, group, named_axis, tilt, mag_noise, acc_noise);
  if (!information.ok()) return information.status();
  std::vector<std::string> names =
      CalibrationBlocks::FromCalibration(truth).Names();
  const int p = static_cast<int>(names.size());
  names.push_back("pointing_tilt_1");
  names.push_back("pointing_tilt_2");
  StatusOr<Uncertainty> all = CovarianceFromInformation(*information, names);
  if (!all.ok()) return all.status();
  SurveyBound bound;
  bound.calibration.names.assign(names.begin(), names.begin() + p);
  bound.calibration.covariance = all->covariance.topLeftCorner(p, p);
  bound.tilt = all->covariance.bottomRightCorner<2, 2>();
  return bound;
}

std::vector<Eigen::Quaterniond> TriadAttitudes(const Calibration& calibration,
                                               const Samples3& mag,
                                               const Samples3& acc) {
  CHECK_EQ(mag.cols(), acc.cols());
  const Eigen::Matrix3d world =
      TriadFrame(WorldGravity(calibration), WorldField(calibration));
  const Samples3 v_m = calibration.mag.Apply(mag);
  const Samples3 v_a = calibration.acc.Apply(acc);
  std::vector<Eigen::Quaterniond> attitudes;
  attitudes.reserve(mag.cols());
  for (int i = 0; i < mag.cols(); ++i) {
    // R t_sensor = t_world for the three triad vectors.
    attitudes.emplace_back(world *
                           TriadFrame(v_a.col(i), v_m.col(i)).transpose());
  }
  return attitudes;
}

}  // namespace fieldcal
