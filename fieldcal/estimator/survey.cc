#include "fieldcal/estimator/survey.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <ceres/jet.h>

namespace fieldcal {

double GroupSpreadDeg(const std::vector<Eigen::Vector3d>& directions) {
  const int n = static_cast<int>(directions.size());
  if (n < 2) return NAN;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& w : directions) mean += w / n;
  Eigen::Vector3d variance = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& w : directions) {
    variance += (w - mean).cwiseAbs2() / (n - 1);
  }
  return std::sqrt(variance.sum()) * 180.0 / M_PI;
}

std::vector<std::vector<int>> GroupMembers(const std::vector<int>& group,
                                           int num_groups,
                                           const std::vector<bool>& used) {
  std::vector<std::vector<int>> members(num_groups);
  for (size_t i = 0; i < group.size(); ++i) {
    if (group[i] >= 0 && (used.empty() || used[i])) {
      members[group[i]].push_back(static_cast<int>(i));
    }
  }
  return members;
}

bool ParsePointingAxis(const std::string& name, Eigen::Vector3d* axis) {
  const bool negative = name.size() == 2 && name[0] == '-';
  const std::string letter = name.substr(negative ? 1 : 0);
  const size_t index = std::string("xyz").find(letter);
  if (letter.size() != 1 || index == std::string::npos) return false;
  *axis = (negative ? -1.0 : 1.0) *
          Eigen::Vector3d::Unit(static_cast<int>(index));
  return true;
}

void TiltBasis(const Eigen::Vector3d& axis, Eigen::Vector3d* u1,
               Eigen::Vector3d* u2) {
  *u1 = axis.unitOrthogonal();
  *u2 = axis.cross(*u1);
}

GroupResidual::GroupResidual(Samples3 mag, Samples3 acc, MatrixForm mag_form,
                             MatrixForm acc_form, const SurveyOptions& options,
                             Eigen::Matrix<double, 2, 3> whitening)
    : mag_(std::move(mag)),
      acc_(std::move(acc)),
      mag_form_(mag_form),
      acc_form_(acc_form),
      options_(options),
      whitening_(whitening) {}

Eigen::Matrix3d DirectionCovariance(const Calibration& calibration,
                                    const Eigen::Vector3d& mag,
                                    const Eigen::Vector3d& acc, double sigma_m,
                                    double sigma_a,
                                    const SurveyOptions& options) {
  // d w / d (v_m, v_a) by forward-mode differentiation; the calibrated
  // readings' noise is sigma² K K^T.
  using Jet = ceres::Jet<double, 6>;
  Eigen::Matrix<Jet, 3, 1> v_m, v_a;
  const Eigen::Vector3d m = calibration.mag.Apply(mag);
  const Eigen::Vector3d a = calibration.acc.Apply(acc);
  for (int k = 0; k < 3; ++k) {
    v_m[k] = Jet(m[k], k);
    v_a[k] = Jet(a[k], 3 + k);
  }
  const Eigen::Matrix<Jet, 3, 1> w = WorldDirection<Jet>(
      v_m, v_a, options.pointing_axis, options.reads_gravity);
  Eigen::Matrix<double, 3, 6> J;
  for (int r = 0; r < 3; ++r) J.row(r) = w[r].v.transpose();
  Eigen::Matrix<double, 6, 6> noise = Eigen::Matrix<double, 6, 6>::Zero();
  const Eigen::Matrix3d& K_m = calibration.mag.K;
  const Eigen::Matrix3d& K_a = calibration.acc.K;
  noise.topLeftCorner<3, 3>() = sigma_m * sigma_m * K_m * K_m.transpose();
  noise.bottomRightCorner<3, 3>() = sigma_a * sigma_a * K_a * K_a.transpose();
  return J * noise * J.transpose();
}

bool GroupWhitening(const Calibration& calibration, const Samples3& mag,
                    const Samples3& acc, const std::vector<int>& members,
                    double sigma_m, double sigma_a,
                    const SurveyOptions& options,
                    Eigen::Matrix<double, 2, 3>* whitening) {
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (int i : members) {
    C += DirectionCovariance(calibration, mag.col(i), acc.col(i), sigma_m,
                             sigma_a, options) /
         static_cast<double>(members.size());
  }
  // w is a unit vector: its noise lies in the plane the two largest
  // eigenvectors span (ascending order).
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(C);
  if (eigen.info() != Eigen::Success || !(eigen.eigenvalues()[1] > 0)) {
    return false;
  }
  for (int r = 0; r < 2; ++r) {
    whitening->row(r) = eigen.eigenvectors().col(2 - r).transpose() /
                        std::sqrt(eigen.eigenvalues()[2 - r]);
  }
  return whitening->allFinite();
}

void AzimuthInclinationDeg(const Eigen::Vector3d& w, double* azimuth,
                           double* inclination) {
  constexpr double kDeg = 180.0 / M_PI;
  *azimuth = std::atan2(w[0], w[1]) * kDeg;
  if (*azimuth < 0) *azimuth += 360.0;
  *inclination = std::atan2(w[2], std::hypot(w[0], w[1])) * kDeg;
}

Eigen::Vector3d ShotDirection(const Calibration& calibration,
                              const Eigen::Vector3d& mag,
                              const Eigen::Vector3d& acc,
                              const SurveyOptions& options) {
  return WorldDirection<double>(calibration.mag.Apply(mag),
                                calibration.acc.Apply(acc),
                                options.pointing_axis, options.reads_gravity);
}

namespace {

// (azimuth, inclination) in degrees.
Eigen::Vector2d Angles(const Calibration& calibration,
                       const Eigen::Vector3d& mag, const Eigen::Vector3d& acc,
                       const SurveyOptions& options) {
  Eigen::Vector2d angles;
  AzimuthInclinationDeg(ShotDirection(calibration, mag, acc, options),
                        &angles[0], &angles[1]);
  return angles;
}

// Central difference of the angles, the azimuth's wrapped.
Eigen::Vector2d Difference(const Eigen::Vector2d& plus,
                           const Eigen::Vector2d& minus, double step) {
  return Eigen::Vector2d(std::remainder(plus[0] - minus[0], 360.0),
                         plus[1] - minus[1]) /
         (2 * step);
}

}  // namespace

SurveyShot MeasureShot(const Calibration& calibration,
                       const Uncertainty* uncertainty,
                       const Eigen::Vector3d& mag, const Eigen::Vector3d& acc,
                       double sigma_m, double sigma_a,
                       const SurveyOptions& options) {
  SurveyShot shot;
  const Eigen::Vector2d angles = Angles(calibration, mag, acc, options);
  shot.azimuth_deg = angles[0];
  shot.inclination_deg = angles[1];
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  for (int k = 0; k < 6; ++k) {  // the raw readings' noise
    const bool of_mag = k < 3;
    const Eigen::Vector3d& reading = of_mag ? mag : acc;
    const double step = 1e-6 * reading.norm();
    Eigen::Vector3d plus = reading, minus = reading;
    plus[k % 3] += step;
    minus[k % 3] -= step;
    const Eigen::Vector2d d =
        of_mag ? Difference(Angles(calibration, plus, acc, options),
                            Angles(calibration, minus, acc, options), step)
               : Difference(Angles(calibration, mag, plus, options),
                            Angles(calibration, mag, minus, options), step);
    const double sigma = of_mag ? sigma_m : sigma_a;
    covariance += sigma * sigma * d * d.transpose();
  }
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
  if (uncertainty != nullptr && uncertainty->names == blocks.Names()) {
    const Eigen::VectorXd p = blocks.Pack();
    Eigen::MatrixXd J(2, p.size());
    for (int k = 0; k < p.size(); ++k) {
      const double step = 1e-7 * std::max(1.0, std::abs(p[k]));
      Eigen::VectorXd q = p;
      q[k] = p[k] + step;
      blocks.Unpack(q);
      const Eigen::Vector2d plus =
          Angles(blocks.ToCalibration(calibration), mag, acc, options);
      q[k] = p[k] - step;
      blocks.Unpack(q);
      J.col(k) = Difference(
          plus, Angles(blocks.ToCalibration(calibration), mag, acc, options),
          step);
    }
    covariance += J * uncertainty->covariance * J.transpose();
  }
  shot.azimuth_sigma_deg = std::sqrt(covariance(0, 0));
  shot.inclination_sigma_deg = std::sqrt(covariance(1, 1));
  return shot;
}

std::vector<const ceres::CostFunction*> AddGroupResiduals(
    const Samples3& mag, const Samples3& acc,
    const std::vector<std::vector<int>>& members, double sigma_m,
    double sigma_a, double scale, const SurveyOptions& options,
    CalibrationBlocks* blocks, double* tilt, ceres::Problem* problem) {
  SurveyOptions residual_options = options;
  residual_options.estimate_axis = tilt != nullptr;
  // The whitening at the axis in use.
  SurveyOptions current = options;
  if (tilt != nullptr) {
    current.pointing_axis = TiltedAxis<double>(options.pointing_axis, tilt);
  }
  const Calibration calibration = blocks->ToCalibration(Calibration());
  std::vector<double*> pointers = blocks->Pointers();
  std::vector<int> sizes = blocks->Sizes();
  if (tilt != nullptr) {
    pointers.push_back(tilt);
    sizes.push_back(2);
  }
  std::vector<const ceres::CostFunction*> costs;
  for (const std::vector<int>& group : members) {
    Eigen::Matrix<double, 2, 3> whitening;
    if (group.size() < 2 ||
        !GroupWhitening(calibration, mag, acc, group, sigma_m, sigma_a,
                        current, &whitening)) {
      continue;
    }
    Samples3 m(3, group.size()), a(3, group.size());
    for (size_t k = 0; k < group.size(); ++k) {
      m.col(k) = mag.col(group[k]);
      a.col(k) = acc.col(group[k]);
    }
    auto* residual = new GroupResidual(std::move(m), std::move(a),
                                       blocks->mag_form, blocks->acc_form,
                                       residual_options, scale * whitening);
    auto* cost =
        new ceres::DynamicAutoDiffCostFunction<GroupResidual, 4>(residual);
    for (int size : sizes) cost->AddParameterBlock(size);
    cost->SetNumResiduals(residual->size());
    problem->AddResidualBlock(cost, nullptr, pointers);
    costs.push_back(cost);
  }
  return costs;
}

StatusOr<AxisTilt> FitAxisTilt(const Calibration& calibration,
                               const Samples3& mag, const Samples3& acc,
                               const std::vector<std::vector<int>>& members,
                               double sigma_m, double sigma_a,
                               const SurveyOptions& options) {
  // Without noise levels (the two-step) the groups are weighed alike.
  const bool noise = std::isfinite(sigma_m) && std::isfinite(sigma_a);
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
  AxisTilt out;
  ceres::Problem problem;
  const size_t groups =
      AddGroupResiduals(mag, acc, members, noise ? sigma_m : 1.0,
                        noise ? sigma_a : 1.0, 1.0, options, &blocks,
                        out.tilt.data(), &problem)
          .size();
  if (groups == 0) {
    return Degenerate("no group of two or more shots to find the pointing "
                      "axis from");
  }
  for (double* block : blocks.Pointers()) {
    problem.SetParameterBlockConstant(block);
  }
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_QR;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  if (!summary.IsSolutionUsable()) {
    return FitFailed("the fit of the pointing axis to the groups failed");
  }
  ceres::Covariance covariance{ceres::Covariance::Options()};
  const std::vector<std::pair<const double*, const double*>> tilt = {
      {out.tilt.data(), out.tilt.data()}};
  if (!covariance.Compute(tilt, &problem)) {
    return Degenerate(kAxisUndetermined);
  }
  if (noise) {
    covariance.GetCovarianceBlock(out.tilt.data(), out.tilt.data(),
                                  out.covariance.data());
  }
  return out;
}

}  // namespace fieldcal
