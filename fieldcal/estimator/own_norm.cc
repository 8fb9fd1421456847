#include "fieldcal/estimator/own_norm.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include <ceres/ceres.h>

#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"

namespace fieldcal {
namespace {

// (|U (u - b)| - norm) / sigma for one reading u; U upper triangular (6).
struct OwnNormResidual {
  template <typename T>
  bool operator()(const T* upper, const T* bias, T* residual) const {
    const Eigen::Matrix<T, 3, 3> U = ExpandMatrix(MatrixForm::kUpper, upper);
    const Eigen::Matrix<T, 3, 1> b(bias[0], bias[1], bias[2]);
    residual[0] = ((U * (reading.cast<T>() - b)).norm() - T(norm)) / T(sigma);
    return true;
  }
  Eigen::Vector3d reading;
  double norm;
  double sigma;
};

// One robust solve of the nine parameters at noise `sigma`; false if the
// solver fails.
bool Solve(const Samples3& kept, double norm, double sigma,
           const RefinementOptions& options, double* upper, double* bias,
           ceres::Problem* problem) {
  for (int i = 0; i < kept.cols(); ++i) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<OwnNormResidual, 1, 6, 3>(
            new OwnNormResidual{kept.col(i), norm, sigma}),
        MakeLoss(options.loss, options.loss_scale).release(), upper, bias);
  }
  ceres::Solver::Options solver;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.num_threads;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, problem, &summary);
  return summary.IsSolutionUsable() &&
         summary.termination_type == ceres::CONVERGENCE;
}

Eigen::VectorXd NormResiduals(const Samples3& kept, const double* upper,
                              const double* bias, double norm) {
  const SensorCalibration s{ExpandMatrix(MatrixForm::kUpper, upper),
                            Eigen::Vector3d(bias[0], bias[1], bias[2])};
  return s.Apply(kept).colwise().norm().transpose().array() - norm;
}

}  // namespace

StatusOr<OwnNormFit> FitOwnNorm(const Samples3& raw,
                                const std::vector<bool>& used, double norm,
                                const RefinementOptions& options) {
  std::vector<int> columns;
  for (int i = 0; i < raw.cols(); ++i) {
    if (used.empty() || used[i]) columns.push_back(i);
  }
  if (columns.size() < 18) {
    return Degenerate("too few readings (" + std::to_string(columns.size()) +
                      ") to calibrate a sensor by its own norm");
  }
  Samples3 kept(3, columns.size());
  for (size_t j = 0; j < columns.size(); ++j) kept.col(j) = raw.col(columns[j]);
  StatusOr<SensorCalibration> start = FitEllipsoid(kept, norm);
  if (!start.ok()) return start.status();
  double upper[6], bias[3];
  for (int r = 0, k = 0; r < 3; ++r) {
    for (int c = r; c < 3; ++c) upper[k++] = start->K(r, c);
  }
  for (int a = 0; a < 3; ++a) bias[a] = start->b[a];
  // Solved twice: the loss's scale from the start's spread, then from the
  // first solution's.
  std::unique_ptr<ceres::Problem> problem;
  double sigma = 0.0;
  for (int pass = 0; pass < 2; ++pass) {
    sigma = std::max(MadSigma(NormResiduals(kept, upper, bias, norm)),
                     1e-12 * norm);
    problem = std::make_unique<ceres::Problem>();
    if (!Solve(kept, norm, sigma, options, upper, bias, problem.get())) {
      return FitFailed("the fit of a sensor to its own norm did not converge");
    }
  }
  ceres::Covariance covariance{ceres::Covariance::Options()};
  if (!covariance.Compute({{upper, upper}, {upper, bias}, {bias, bias}},
                          problem.get())) {
    return Degenerate(
        "the readings' directions do not determine the sensor by its own "
        "norm");
  }
  Eigen::Matrix<double, 9, 9, Eigen::RowMajor> normalised;
  covariance.GetCovarianceMatrix({upper, bias}, normalised.data());
  OwnNormFit fit;
  fit.sensor.K = ExpandMatrix(MatrixForm::kUpper, upper);
  fit.sensor.b = Eigen::Vector3d(bias[0], bias[1], bias[2]);
  fit.sigma = MadSigma(NormResiduals(kept, upper, bias, norm));
  // The residuals were normalised by sigma; they spread by fit.sigma.
  fit.covariance = normalised * std::pow(fit.sigma / sigma, 2);
  return fit;
}

}  // namespace fieldcal
