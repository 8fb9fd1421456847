#include "fieldcal/estimator/own_norm.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include <Eigen/QR>
#include <ceres/ceres.h>

#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/residuals/metric.h"
#include "fieldcal/residuals/vector_norm.h"

namespace fieldcal {
namespace {

// The joint's norm residual of one reading u for K = U upper triangular (6)
// and b at raw noise sigma, less `offset`, its second-order offset (held
// within a solve, as the joint holds it).
struct OwnNormResidual {
  template <typename T>
  bool operator()(const T* upper, const T* bias, T* residual) const {
    const Eigen::Matrix<T, 3, 3> U = ExpandMatrix(MatrixForm::kUpper, upper);
    const Eigen::Matrix<T, 3, 1> b(bias[0], bias[1], bias[2]);
    const Eigen::Matrix<T, 3, 1> v = U * (reading.cast<T>() - b);
    T metric[6];
    SensorMetric(U, metric);
    VectorNormResidual(norm, sigma)(v.data(), metric, residual);
    residual[0] -= T(offset);
    return true;
  }
  Eigen::Vector3d reading;
  double norm;
  double sigma;
  double offset;
};

// The residual of reading `u` with its offset at (upper, bias), or none
// (`offset` false: the joint's RefinementOptions::correct_bias off).
OwnNormResidual ResidualAt(const Eigen::Vector3d& u, const double* upper,
                           const double* bias, double norm, double sigma,
                           bool offset) {
  const Eigen::Matrix3d U = ExpandMatrix(MatrixForm::kUpper, upper);
  const Eigen::Vector3d v = U * (u - Eigen::Vector3d(bias[0], bias[1], bias[2]));
  double metric[6];
  SensorMetric(U, metric);
  return {u, norm, sigma,
          offset ? VectorNormOffset(v.data(), metric, sigma) : 0.0};
}


// The readings' normalised residuals under (upper, bias) at `sigma`, each
// less its offset (`offsets`), or not: at sigma = 1 and without offsets
// those are in raw units, what the noise is estimated from.
Eigen::VectorXd Residuals(const Samples3& kept, const double* upper,
                          const double* bias, double norm, double sigma,
                          bool offsets) {
  Eigen::VectorXd r(kept.cols());
  for (int i = 0; i < kept.cols(); ++i) {
    ResidualAt(kept.col(i), upper, bias, norm, sigma, offsets)(upper, bias,
                                                                &r[i]);
  }
  return r;
}

// One robust solve of the nine parameters at noise `sigma`; false if the
// solver fails (or, when `converge`, does not converge). `loss` (null:
// squares) is shared by the readings and outlives `problem`.
bool Solve(const Samples3& kept, double norm, double sigma,
           const RefinementOptions& options, bool converge,
           ceres::LossFunction* loss, double* upper, double* bias,
           ceres::Problem* problem) {
  for (int i = 0; i < kept.cols(); ++i) {
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<OwnNormResidual, 1, 6, 3>(
            new OwnNormResidual(ResidualAt(kept.col(i), upper, bias, norm,
                                           sigma, options.correct_bias))),
        loss, upper, bias);
  }
  ceres::Solver::Options solver;
  // Nine parameters: dense normal equations (the sparse default would order
  // a nine-column matrix at every iteration).
  solver.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.num_threads;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, problem, &summary);
  return summary.IsSolutionUsable() &&
         (!converge || summary.termination_type == ceres::CONVERGENCE);
}

}  // namespace

Eigen::Matrix<double, 9, 1> OwnNormParameters(const SensorCalibration& s) {
  Eigen::Matrix3d R = Eigen::HouseholderQR<Eigen::Matrix3d>(s.K)
                          .matrixQR()
                          .triangularView<Eigen::Upper>();
  for (int r = 0; r < 3; ++r) {
    if (R(r, r) < 0) R.row(r) *= -1.0;
  }
  Eigen::Matrix<double, 9, 1> p;
  p << R(0, 0), R(0, 1), R(0, 2), R(1, 1), R(1, 2), R(2, 2), s.b;
  return p;
}

NormPull OwnNormFit::PullOf(const SensorCalibration& other) const {
  const std::unique_ptr<ceres::LossFunction> loss =
      MakeLoss(options.loss, options.loss_scale);
  const auto cost = [&](const SensorCalibration& s) {
    const Eigen::Matrix<double, 9, 1> p = OwnNormParameters(s);
    const double* upper = p.data();
    const double* bias = p.data() + 6;
    double sum = 0.0;
    for (double r :
         Residuals(kept, upper, bias, norm, sigma, options.correct_bias)) {
      double rho[3] = {r * r, 1.0, 0.0};
      if (loss) loss->Evaluate(r * r, rho);
      sum += rho[0];
    }
    return sum;
  };
  NormPull pull;
  pull.statistic = cost(other) - cost(sensor);
  pull.significant = pull.statistic > kNormPullThreshold;
  return pull;
}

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
  OwnNormFit fit;
  fit.kept.resize(3, columns.size());
  for (size_t j = 0; j < columns.size(); ++j) {
    fit.kept.col(j) = raw.col(columns[j]);
  }
  fit.norm = norm;
  fit.options = options;
  StatusOr<SensorCalibration> start = FitEllipsoid(fit.kept, norm);
  if (!start.ok()) return start.status();
  Eigen::Matrix<double, 9, 1> p = OwnNormParameters(*start);
  double* upper = p.data();
  double* bias = p.data() + 6;
  // Solved twice: the noise from the start's residuals, then from the
  // first solution's; the first solve, from
  // the algebraic fit at its larger noise, need only come close.
  const std::unique_ptr<ceres::LossFunction> loss =
      MakeLoss(options.loss, options.loss_scale);
  ceres::Problem::Options shared_loss;
  shared_loss.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  std::unique_ptr<ceres::Problem> problem;
  double sigma = 1.0;
  for (int pass = 0; pass < 2; ++pass) {
    sigma = std::max(
        MadSigma(Residuals(fit.kept, upper, bias, norm, 1.0, false)),
        1e-12 * norm);
    problem = std::make_unique<ceres::Problem>(shared_loss);
    if (!Solve(fit.kept, norm, sigma, options, pass == 1, loss.get(), upper,
               bias, problem.get())) {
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
  fit.sensor.K = ExpandMatrix(MatrixForm::kUpper, upper);
  fit.sensor.b = Eigen::Vector3d(bias[0], bias[1], bias[2]);
  // The residuals were normalised at sigma; they spread by `spread`.
  const Eigen::VectorXd residuals =
      Residuals(fit.kept, upper, bias, norm, sigma, options.correct_bias);
  const double spread = MadSigma(residuals);
  // In sample order, with the readings not used as gaps.
  Eigen::VectorXd in_order = Eigen::VectorXd::Constant(raw.cols(), NAN);
  for (size_t j = 0; j < columns.size(); ++j) {
    in_order[columns[j]] = residuals[j] / spread;
  }
  fit.covariance = normalised * spread * spread *
                   CorrelationTime(in_order, options.loss_scale);
  fit.sigma = sigma;
  return fit;
}

NormPullReference::NormPullReference(const Samples3& raw,
                                     const std::vector<bool>& used,
                                     double norm)
    : kept_(3, raw.cols()), norm_(norm) {
  int n = 0;
  for (int i = 0; i < raw.cols(); ++i) {
    if (used.empty() || used[i]) kept_.col(n++) = raw.col(i);
  }
  kept_.conservativeResize(3, n);
  const int dof = NormPull().dof;
  if (n <= 2 * dof) return;
  StatusOr<SensorCalibration> alone = FitEllipsoid(kept_, norm);
  if (!alone.ok()) return;
  own_ = SumOfSquares(*alone);
  if (own_ > 0) variance_ = own_ / (n - dof);
}

double NormPullReference::SumOfSquares(const SensorCalibration& s) const {
  return (s.Apply(kept_).colwise().norm().array() / norm_ - 1.0)
      .square()
      .sum();
}

NormPull NormPullReference::Of(const SensorCalibration& sensor) const {
  NormPull pull;
  if (!(variance_ > 0)) return pull;
  pull.statistic = (SumOfSquares(sensor) - own_) / variance_;
  pull.significant = pull.statistic > kNormPullThreshold;
  return pull;
}

NormPull MeasureNormPull(const Samples3& raw, const std::vector<bool>& used,
                         const SensorCalibration& sensor, double norm,
                         const RefinementOptions& options,
                         std::optional<OwnNormFit>* own) {
  const NormPull algebraic = NormPullReference(raw, used, norm).Of(sensor);
  if (!algebraic.significant) return algebraic;
  StatusOr<OwnNormFit> fit = FitOwnNorm(raw, used, norm, options);
  if (!fit.ok()) return algebraic;
  const NormPull pull = fit->PullOf(sensor);
  if (own != nullptr) *own = std::move(*fit);
  return pull;
}

}  // namespace fieldcal
