#include "fieldcal/estimator/own_norm.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include <Eigen/QR>
#include <ceres/ceres.h>

#include "fieldcal/estimator/compressed_cost.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/residuals/metric.h"
#include "fieldcal/residuals/vector_norm.h"

namespace fieldcal {
namespace {

// A sensor fitted by its own norm is the joint's problem with the sensor's
// readings in the magnetometer's place, K upper triangular, and every other
// block held: the joint's norm residual, batches, loss and covariance.
// Parameters p = (K00 K01 K02 K11 K12 K22 b0 b1 b2), OwnNormParameters'.
using OwnParameters = Eigen::Matrix<double, 9, 1>;

SensorCalibration SensorOf(const OwnParameters& p) {
  return {ExpandMatrix(MatrixForm::kUpper, p.data()), p.tail<3>()};
}

NoiseModel OwnNoise(double norm, double sigma) {
  NoiseModel noise;
  noise.mag_sigma = sigma;
  noise.field_norm = norm;
  return noise;
}

// Each reading's normalised norm residual under p at raw noise `sigma`
// (row 0, NormalizedResiduals' kFieldNorm row) and, when `offsets` (the
// joint's RefinementOptions::correct_bias), its second-order offset (row 1,
// ResidualOffsets'; else 0). At sigma = 1 and without offsets the residuals
// are in raw units, what the noise is estimated from.
Eigen::Matrix<double, 2, Eigen::Dynamic> NormResiduals(const Samples3& kept,
                                                       const OwnParameters& p,
                                                       double norm,
                                                       double sigma,
                                                       bool offsets) {
  const SensorCalibration sensor = SensorOf(p);
  double metric[kMetricSize];
  SensorMetric(Eigen::Matrix3d(sensor.K), metric);
  const VectorNormResidual residual(norm, sigma);
  Eigen::Matrix<double, 2, Eigen::Dynamic> r(2, kept.cols());
  for (int i = 0; i < kept.cols(); ++i) {
    const Eigen::Vector3d v = sensor.Apply(Eigen::Vector3d(kept.col(i)));
    residual(v.data(), metric, &r(0, i));
    r(1, i) = offsets ? VectorNormOffset(v.data(), metric, sigma) : 0.0;
  }
  return r;
}

// The residuals the fit fits: each less its offset (row 0 - row 1).
Eigen::VectorXd Residuals(const Samples3& kept, const OwnParameters& p,
                          double norm, double sigma, bool offsets) {
  const Eigen::Matrix<double, 2, Eigen::Dynamic> r =
      NormResiduals(kept, p, norm, sigma, offsets);
  return (r.row(0) - r.row(1)).transpose();
}

class OwnNormProblem {
 public:
  // `loss` (null: squares) must outlive the problem.
  OwnNormProblem(const Samples3& kept, double norm,
                 const RefinementOptions& options,
                 const ceres::LossFunction* loss, const OwnParameters& start)
      : kept_(kept), norm_(norm), options_(options), loss_(loss) {
    use_.acc.assign(kept.cols(), false);
    blocks_.mag_form = MatrixForm::kUpper;
    blocks_.acc_form = MatrixForm::kSphere;
    blocks_.constant = {false, false, true, true, true};
    blocks_.acc_matrix[0] = 1.0;
    std::copy_n(start.data(), 6, blocks_.mag_matrix.begin());
    std::copy_n(start.data() + 6, 3, blocks_.mag_bias.begin());
  }

  OwnParameters parameters() const {
    OwnParameters p;
    std::copy_n(blocks_.mag_matrix.begin(), 6, p.data());
    std::copy_n(blocks_.mag_bias.begin(), 3, p.data() + 6);
    return p;
  }

  // One solve at raw noise `sigma` from the current parameters, the offsets
  // held at their values there; false if the solver fails (or, when
  // `converge`, does not converge).
  bool Solve(double sigma, bool converge) {
    const NoiseModel noise = OwnNoise(norm_, sigma);
    offsets_ = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, kept_.cols());
    offsets_.row(kFieldNorm) =
        NormResiduals(kept_, parameters(), norm_, sigma, options_.correct_bias)
            .row(1);
    ceres::Problem::Options problem_options;
    problem_options.evaluation_callback = &preparer_;
    problem_ = std::make_unique<ceres::Problem>(problem_options);
    preparer_.Attach(problem_.get());
    AddSampleBatches(kept_, kept_, &blocks_, noise, loss_, &use_, &offsets_,
                     problem_.get());
    ceres::Solver::Options solver;
    // Nine parameters: dense normal equations.
    solver.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    solver.num_threads = 1;  // the batches on preparer_'s, as the joint's
    solver.max_num_iterations = options_.max_iterations;
    solver.logging_type = ceres::SILENT;
    if (converge) {  // to the minimum, as the joint's solve
      solver.function_tolerance = 1e-12;
      solver.gradient_tolerance = 1e-14;
      solver.parameter_tolerance = 1e-12;
    }
    ceres::Solver::Summary summary;
    ceres::Solve(solver, problem_.get(), &summary);
    return summary.IsSolutionUsable() &&
           (!converge || summary.termination_type == ceres::CONVERGENCE);
  }

  // The covariance of p at the last solve's noise level, or Degenerate.
  StatusOr<Eigen::MatrixXd> Covariance() {
    StatusOr<Uncertainty> u = CovarianceFromInformation(
        Information(problem_.get(), &blocks_, options_.num_threads),
        blocks_.Names());
    if (!u.ok()) return u.status();
    return u->covariance;
  }

 private:
  const Samples3& kept_;
  const double norm_;
  const RefinementOptions options_;
  const ceres::LossFunction* loss_;
  ReadingUse use_;  // the readings' norm residuals only
  CalibrationBlocks blocks_;
  Eigen::Matrix<double, 3, Eigen::Dynamic> offsets_;
  CompressedCostPreparer preparer_{options_.num_threads};  // outlives problem_
  std::unique_ptr<ceres::Problem> problem_;
};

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
    double sum = 0.0;
    for (double r : Residuals(kept, OwnNormParameters(s), norm, sigma,
                              options.correct_bias)) {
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
  const std::unique_ptr<ceres::LossFunction> loss =
      MakeLoss(options.loss, options.loss_scale);
  OwnNormProblem problem(fit.kept, norm, options, loss.get(),
                         OwnNormParameters(*start));
  // Solved twice: the noise from the start's residuals, then from the
  // first solution's; the first solve, from the algebraic fit at its larger
  // noise, need only come close.
  double sigma = 1.0;
  for (int pass = 0; pass < 2; ++pass) {
    sigma = std::max(
        MadSigma(Residuals(fit.kept, problem.parameters(), norm, 1.0, false)),
        1e-12 * norm);
    if (!problem.Solve(sigma, pass == 1)) {
      return FitFailed("the fit of a sensor to its own norm did not converge");
    }
  }
  StatusOr<Eigen::MatrixXd> normalised = problem.Covariance();
  if (!normalised.ok()) {
    return Degenerate(
        "the readings' directions do not determine the sensor by its own "
        "norm");
  }
  const OwnParameters p = problem.parameters();
  fit.sensor = SensorOf(p);
  // The residuals were normalised at sigma; they spread by `spread`.
  const Eigen::VectorXd residuals =
      Residuals(fit.kept, p, norm, sigma, options.correct_bias);
  const double spread = MadSigma(residuals);
  // In sample order, with the readings not used as gaps.
  Eigen::VectorXd in_order = Eigen::VectorXd::Constant(raw.cols(), NAN);
  for (size_t j = 0; j < columns.size(); ++j) {
    in_order[columns[j]] = residuals[j] / spread;
  }
  fit.covariance = *normalised * spread * spread *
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
  if (!algebraic.significant && !(algebraic.statistic < 0)) return algebraic;
  if (own != nullptr && *own) return (*own)->PullOf(sensor);
  StatusOr<OwnNormFit> fit = FitOwnNorm(raw, used, norm, options);
  if (!fit.ok()) return algebraic;
  const NormPull pull = fit->PullOf(sensor);
  if (own != nullptr) *own = std::move(*fit);
  return pull;
}

}  // namespace fieldcal
