#include "fieldcal/estimator/joint.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>

#include <Eigen/Cholesky>
#include <ceres/dynamic_autodiff_cost_function.h>

#include "fieldcal/estimator/compressed_cost.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/estimator/timing.h"
#include "fieldcal/residuals/prior.h"

namespace fieldcal {

namespace {

ReadingUse UseOf(const JointOptions& options) {
  return ReadingUse{options.mag_used, options.acc_used};
}

// Scale of a residual family: RMS for least squares, the MAD for a robust
// loss; times sqrt(n / (n - p)) for the parameters fitted to it.
double ResidualScale(const Eigen::VectorXd& all, bool robust, int parameters) {
  std::vector<double> finite;  // residuals of unused samples are NaN
  for (double v : all) {
    if (std::isfinite(v)) finite.push_back(v);
  }
  Eigen::VectorXd r = Eigen::Map<Eigen::VectorXd>(finite.data(), finite.size());
  const int n = static_cast<int>(r.size());
  if (n == 0) return 1.0;
  const double dof = std::sqrt(double(n) / std::max(1, n - parameters));
  if (!robust) return dof * std::sqrt(r.squaredNorm() / n);
  return dof * MadSigma(r);
}

class JointProblem {
 public:
  JointProblem(const Samples3& mag, const Samples3& acc,
               const Calibration& initial, const JointOptions& options)
      : mag_(mag),
        acc_(acc),
        like_(initial),
        blocks_(CalibrationBlocks::FromCalibration(initial)),
        options_(options),
        use_(UseOf(options)),
        loss_(MakeLoss(options.loss, options.loss_scale)) {}

  Calibration calibration() const { return blocks_.ToCalibration(like_); }
  CalibrationBlocks* blocks() { return &blocks_; }
  const ReadingUse& use() const { return use_; }
  ceres::Problem* problem() { return problem_.get(); }

  // The prior as a residual over the calibration blocks, or why not.
  Status PreparePrior() {
    if (!options_.prior) return Status::Ok();
    const ParameterPrior& prior = *options_.prior;
    const int k = static_cast<int>(prior.names.size());
    if (k == 0 || prior.mean.size() != k || prior.covariance.rows() != k ||
        prior.covariance.cols() != k || !prior.mean.allFinite() ||
        !prior.covariance.allFinite()) {
      return InvalidInput("the prior needs as many means and covariance rows "
                          "as names, all finite");
    }
    std::vector<std::pair<int, int>> slots(k);
    for (int i = 0; i < k; ++i) {
      if (!blocks_.FindFree(prior.names[i], &slots[i].first, &slots[i].second)) {
        return InvalidInput("the prior's parameter '" + prior.names[i] +
                            "' is not a free parameter here (gauge " +
                            GaugeName(like_.gauge) +
                            "); give the prior in the same gauge and models");
      }
    }
    Eigen::LLT<Eigen::MatrixXd> llt(prior.covariance);
    if (llt.info() != Eigen::Success) {
      return InvalidInput("the prior's covariance is not positive definite");
    }
    const Eigen::MatrixXd sqrt_information =
        llt.matrixL().solve(Eigen::MatrixXd::Identity(k, k));
    prior_ = std::make_unique<GaussianPriorResidual>(slots, prior.mean,
                                                     sqrt_information);
    return Status::Ok();
  }

  // Builds the problem for these noise levels, from the current estimate,
  // with the residuals' offsets there when the bias is corrected.
  void Build(const NoiseModel& noise) {
    if (options_.correct_bias) {
      offsets_ = ResidualOffsets(mag_, acc_, calibration(), noise);
    }
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.evaluation_callback = &preparer_;
    group_costs_.clear();
    problem_ = std::make_unique<ceres::Problem>(problem_options);
    preparer_.Attach(problem_.get());
    AddSampleBatches(mag_, acc_, &blocks_, noise, loss_.get(), &use_,
                     options_.correct_bias ? &offsets_ : nullptr,
                     problem_.get());
    const std::vector<double*> pointers = blocks_.Pointers();
    if (prior_) {
      auto* cost = new ceres::DynamicAutoDiffCostFunction<
          GaussianPriorResidual, 4>(new GaussianPriorResidual(*prior_));
      for (int size : blocks_.Sizes()) cost->AddParameterBlock(size);
      cost->SetNumResiduals(prior_->size());
      problem_->AddResidualBlock(cost, nullptr, pointers);
    }
    AddGroups(noise);
  }

  // A GroupResidual per group of two or more shots both sensors' residuals
  // use, weighted at the current estimate and noise levels.
  void AddGroups(const NoiseModel& noise) {
    group_dof_ = 0;
    if (options_.group.empty()) return;
    std::vector<bool> used(mag_.cols());
    for (int i = 0; i < mag_.cols(); ++i) {
      used[i] = use_.Uses(kFieldNorm, i) && use_.Uses(kGravityNorm, i);
    }
    group_costs_ = AddGroupResiduals(
        mag_, acc_, GroupMembers(options_.group, options_.num_groups, used),
        noise.mag_sigma, noise.acc_sigma, noise.group_scale, options_.survey,
        &blocks_, options_.survey.estimate_axis ? axis_tilt_.data() : nullptr,
        problem_.get());
    for (const ceres::CostFunction* cost : group_costs_) {
      group_dof_ += cost->num_residuals() - 2;  // 2 (n - 1)
    }
  }

  // The parameter blocks estimated beside the calibration's: the pointing
  // axis's tilt where it is in the problem.
  std::vector<double*> Nuisance() {
    if (group_dof_ == 0 || !options_.survey.estimate_axis) return {};
    return {axis_tilt_.data()};
  }
  const std::array<double, 2>& axis_tilt() const { return axis_tilt_; }

  int group_dof() const { return group_dof_; }

  // The group residuals' sum of squares per degree of freedom.
  double GroupMisfit() {
    if (group_dof_ == 0) return NAN;
    double sum = 0.0;
    std::vector<double*> pointers = blocks_.Pointers();
    pointers.push_back(axis_tilt_.data());
    for (const ceres::CostFunction* cost : group_costs_) {
      Eigen::VectorXd r(cost->num_residuals());
      cost->Evaluate(pointers.data(), r.data(), nullptr);
      sum += r.squaredNorm();
    }
    return sum / group_dof_;
  }

  // The residuals the problem fits (offsets subtracted) at the current
  // estimate, those of readings left out NaN.
  Eigen::Matrix<double, 3, Eigen::Dynamic> Residuals(
      const NoiseModel& noise) const {
    Eigen::Matrix<double, 3, Eigen::Dynamic> r =
        NormalizedResiduals(mag_, acc_, calibration(), noise);
    if (options_.correct_bias) r -= offsets_;
    for (int i = 0; i < r.cols(); ++i) {
      for (int f = 0; f < kNumFamilies; ++f) {
        if (!use_.Uses(static_cast<ResidualFamily>(f), i)) r(f, i) = NAN;
      }
    }
    return r;
  }

  StatusOr<int> Solve() {
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    solver_options.max_num_iterations = options_.max_iterations;
    // One thread: Ceres sums the cost and gradient over its threads in an
    // order that varies, which moved the estimate's last digits with the
    // thread count. The batches are evaluated on the threads before
    // (preparer_), and the covariance after the solve uses them.
    solver_options.num_threads = 1;
    solver_options.function_tolerance = 1e-12;
    solver_options.gradient_tolerance = 1e-14;
    solver_options.parameter_tolerance = 1e-12;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, problem_.get(), &summary);
    if (!summary.IsSolutionUsable() ||
        summary.termination_type != ceres::CONVERGENCE) {
      // With a robust loss already, what is left is fewer parameters.
      const char* hint = options_.loss == LossType::kNone
                             ? "a robust --loss"
                             : "fewer parameters (--model auto)";
      return FitFailed("the joint fit did not converge (" + summary.message +
                       "); try " + hint +
                       ", or --method two_step to see the linear solution");
    }
    return static_cast<int>(summary.iterations.size()) - 1;
  }

 private:
  const Samples3& mag_;
  const Samples3& acc_;
  const Calibration like_;
  CalibrationBlocks blocks_;
  const JointOptions options_;
  const ReadingUse use_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::unique_ptr<GaussianPriorResidual> prior_;
  CompressedCostPreparer preparer_{options_.num_threads};  // outlives problem_
  std::unique_ptr<ceres::Problem> problem_;
  Eigen::Matrix<double, 3, Eigen::Dynamic> offsets_;  // ResidualOffsets
  std::vector<const ceres::CostFunction*> group_costs_;  // owned by problem_
  int group_dof_ = 0;
  std::array<double, 2> axis_tilt_{0.0, 0.0};
};

// Free parameters of one sensor's blocks, for the degrees of freedom.
int FreeParameters(const CalibrationBlocks& blocks, BlockIndex matrix,
                   BlockIndex bias) {
  const std::vector<int> sizes = blocks.Sizes();
  return (blocks.constant[matrix] ? 0 : sizes[matrix]) +
         (blocks.constant[bias] ? 0 : sizes[bias]);
}

// Solves, re-estimating the noise levels not given by variance components:
// each sensor's sigma rescaled by the spread of its normalised norm
// residuals, re-solving until the levels settle. The problem is left built
// with the final weights (the covariance needs them).
Status SolveForNoise(const JointOptions& options, JointProblem* joint,
                     NoiseModel* noise, JointResult* result) {
  const bool estimate_noise = !(options.mag_noise > 0 && options.acc_noise > 0);
  const bool robust = options.loss != LossType::kNone;
  const int mag_params = FreeParameters(*joint->blocks(), kMagMatrix, kMagBias);
  const int acc_params = FreeParameters(*joint->blocks(), kAccMatrix, kAccBias);
  for (int round = 0;; ++round) {
    joint->Build(*noise);
    StatusOr<int> iterations = joint->Solve();
    if (!iterations.ok()) return iterations.status();
    result->iterations += *iterations;
    ++result->solves;
    if (!estimate_noise || round + 1 >= options.max_noise_iterations) break;
    const Eigen::Matrix<double, 3, Eigen::Dynamic> r = joint->Residuals(*noise);
    NoiseModel next = *noise;
    if (!(options.mag_noise > 0)) {
      next.mag_sigma *= ResidualScale(r.row(kFieldNorm), robust, mag_params);
    }
    if (!(options.acc_noise > 0)) {
      next.acc_sigma *= ResidualScale(r.row(kGravityNorm), robust, acc_params);
    }
    const double change =
        std::max(std::abs(next.mag_sigma / noise->mag_sigma - 1.0),
                 std::abs(next.acc_sigma / noise->acc_sigma - 1.0));
    noise->mag_sigma = std::max(next.mag_sigma, 1e-300);
    noise->acc_sigma = std::max(next.acc_sigma, 1e-300);
    if (change < options.noise_tolerance) {
      joint->Build(*noise);
      break;
    }
  }
  result->noise_estimated = estimate_noise;
  return Status::Ok();
}

// Parameters fitted to the dot products alone: the rotation between the
// sensors and the angle (the norms determine the rest).
constexpr int kDotProductParameters = 4;

// Whether a mean square `mean_square` of n unit-variance residuals exceeds 1
// by more than chance allows (three standard deviations of chi-square(n)/n).
bool BeyondChance(double mean_square, int n) {
  return mean_square > 1.0 + 3.0 * std::sqrt(2.0 / n);
}

// Each family's spread and, when `correlated` (else 1), its correlation
// time, and whether either says the covariance must be widened.
ResidualMisfit MeasureMisfit(const Eigen::Matrix<double, 3, Eigen::Dynamic>& r,
                             bool robust, double loss_scale, bool correlated,
                             const CalibrationBlocks& blocks) {
  const int parameters[kNumFamilies] = {
      FreeParameters(blocks, kMagMatrix, kMagBias),
      FreeParameters(blocks, kAccMatrix, kAccBias),
      std::min(kDotProductParameters, blocks.NumFree())};
  ResidualMisfit misfit;
  for (int f = 0; f < kNumFamilies; ++f) {
    const Eigen::VectorXd row = r.row(f).transpose();
    const int n = static_cast<int>(row.array().isFinite().count());
    if (n == 0) continue;
    misfit.spread[f] = ResidualScale(row, robust, parameters[f]);
    if (correlated) {
      misfit.correlation[f] =
          CorrelationTime(row, robust ? loss_scale : INFINITY);
    }
    misfit.covariance_widened |=
        BeyondChance(misfit.spread[f] * misfit.spread[f], n) ||
        misfit.correlation[f] > 1.0;
  }
  return misfit;
}

// The covariance of the estimate when its residuals spread as `misfit`
// says: the sandwich with each family's residuals scaled by its spread
// (never below 1: a family tighter than its noise model is not trusted to
// narrow the covariance) and by the root of its correlation time (tau
// consecutive residuals that move together carry the information of one,
// where their Jacobian rows change little over tau samples). Leaves the
// problem built with `noise`.
Uncertainty WidenForMisfit(const Uncertainty& weighted,
                           const ResidualMisfit& misfit, NoiseModel noise,
                           int num_threads, JointProblem* joint) {
  const NoiseModel fitted = noise;
  for (int f = 0; f < kNumFamilies; ++f) {
    const double s = misfit.spread[f];
    noise.family_scale[f] = (std::isfinite(s) ? std::max(1.0, s) : 1.0) *
                            std::sqrt(misfit.correlation[f]);
  }
  const double g = misfit.group_spread;
  noise.group_scale = std::isfinite(g) ? std::max(1.0, g) : 1.0;
  joint->Build(noise);
  const Eigen::MatrixXd actual = Information(
      joint->problem(), joint->blocks(), num_threads, joint->Nuisance());
  joint->Build(fitted);
  return SandwichCovariance(weighted, actual);
}

// The factor on the tilts' covariance for the misfit: the largest of the
// families' spreads squared times their correlation times and the groups'
// spread squared (at least 1). The tilts' sandwich
// covariance is H_t^-1 M H_t^-1 with M at most that factor times H_t, the
// tilts' reduced information, so this never narrows it; it is exact when
// every family spreads alike.
double TiltWidening(const ResidualMisfit& misfit) {
  double factor = 1.0;
  for (int f = 0; f < kNumFamilies; ++f) {
    const double s = misfit.spread[f];
    if (std::isfinite(s)) {
      factor = std::max(factor, s * s * misfit.correlation[f]);
    }
  }
  const double g = misfit.group_spread;
  if (std::isfinite(g)) factor = std::max(factor, g * g);
  return factor;
}

// Samples with a residual r (JointProblem::Residuals) beyond the loss scale
// (NaN, a reading left out, compares false: not counted).
std::vector<int> Rejected(const Eigen::Matrix<double, 3, Eigen::Dynamic>& r,
                          double loss_scale) {
  std::vector<int> rejected;
  for (int i = 0; i < r.cols(); ++i) {
    if ((r.col(i).array().abs() > loss_scale).any()) rejected.push_back(i);
  }
  return rejected;
}

}  // namespace

StatusOr<JointResult> CalibrateJoint(const Samples3& mag, const Samples3& acc,
                                     const Calibration& initial,
                                     const JointOptions& options) {
  if (Status s = CheckSamples(mag, acc); !s.ok()) return s;
  if (Status s = options.Check(static_cast<int>(mag.cols())); !s.ok()) return s;
  const auto start = std::chrono::steady_clock::now();
  JointProblem joint(mag, acc, initial, options);
  if (Status s = joint.PreparePrior(); !s.ok()) return s;
  NoiseModel noise =
      InitialNoise(mag, acc, initial, options.mag_used, options.acc_used,
                   options.mag_noise, options.acc_noise);
  JointResult result;
  if (Status s = SolveForNoise(options, &joint, &noise, &result);
      !s.ok()) {
    return s;
  }
  result.solve_seconds = Seconds(start);
  joint.problem()->Evaluate(ceres::Problem::EvaluateOptions(), &result.cost,
                            nullptr, nullptr, nullptr);
  const ReadingUse& use = joint.use();
  for (int i = 0; i < mag.cols(); ++i) {
    for (ResidualFamily f : {kFieldNorm, kGravityNorm, kDotProduct}) {
      result.residuals += use.Uses(f, i);
    }
  }
  result.calibration = joint.calibration();
  result.mag_noise = noise.mag_sigma;
  result.acc_noise = noise.acc_sigma;
  if (!HasInvertibleMatrices(result.calibration)) {
    return FitFailed("the joint fit gave a singular calibration matrix");
  }
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r = joint.Residuals(noise);
  if (options.loss != LossType::kNone) {
    result.rejected = Rejected(r, options.loss_scale);
  }
  result.misfit =
      MeasureMisfit(r, options.loss != LossType::kNone, options.loss_scale,
                    options.widen_for_correlation, *joint.blocks());
  result.group_misfit = joint.GroupMisfit();
  if (joint.group_dof() > 0) {
    result.misfit.group_spread = std::sqrt(result.group_misfit);
    result.misfit.covariance_widened |=
        BeyondChance(result.group_misfit, joint.group_dof());
  }
  if (!joint.Nuisance().empty()) {
    result.axis_tilt = Eigen::Vector2d(joint.axis_tilt()[0], joint.axis_tilt()[1]);
  }
  if (options.compute_covariance) {
    const auto covariance_start = std::chrono::steady_clock::now();
    const std::vector<double*> nuisance = joint.Nuisance();
    Eigen::MatrixXd tilt_information;
    StatusOr<Uncertainty> uncertainty =
        CovarianceFromInformation(Information(joint.problem(), joint.blocks(),
                                              options.num_threads, nuisance,
                                              &tilt_information),
                                  joint.blocks()->Names());
    if (!nuisance.empty() && !tilt_information.allFinite()) {
      return Degenerate(kAxisUndetermined);
    }
    if (!uncertainty.ok()) return uncertainty.status();
    if (!nuisance.empty()) {
      result.axis_tilt_covariance = tilt_information.inverse();
    }
    if (result.misfit.covariance_widened) {
      *uncertainty = WidenForMisfit(*uncertainty, result.misfit, noise,
                                    options.num_threads, &joint);
      result.axis_tilt_covariance *= TiltWidening(result.misfit);
    }
    result.uncertainty =
        SecondOrderUncertainty(*uncertainty, result.calibration);
    result.covariance_seconds = Seconds(covariance_start);
  }
  return result;
}

}  // namespace fieldcal
