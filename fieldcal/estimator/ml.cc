#include "fieldcal/estimator/ml.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <string>

#include <ceres/ceres.h>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/latent_information.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parallel.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/estimator/sensor_block.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/estimator/timing.h"
#include "fieldcal/residuals/latent_attitude.h"

namespace fieldcal {
namespace {

constexpr int kSensorResiduals = 3;  // residuals per sensor and sample
constexpr int kAttitudeSize = 4;     // quaternion (x, y, z, w)
// Readings beyond this many loss scales (normalised norm or dot-product
// residual) are left out of the fit, not only down-weighted by the loss:
// such a reading's loss, applied by Ceres to its 3-vector, gives the
// Levenberg-Marquardt model too much curvature (the loss's second derivative
// is negative, and Ceres then only reweights), and where it alone holds an
// attitude direction (the rotation about the other sensor's vector) the fit
// creeps, with 100 iterations not enough (benchmarks/RESULTS.md). At twice
// the scale no clean reading of the default 3 sigma is lost (a 6 sigma
// tail), which a cut at the scale itself does (it cost the clean seed-paper
// scenario 2 % in RMSE and 8 % in NEES).
constexpr double kLeaveOutScale = 2.0;
// Gauss-Newton steps on each attitude before the joint solve: from TRIAD,
// which matches gravity exactly, two reach the attitude's optimum for the
// initial calibration to rounding at sigma 0.01.
constexpr int kAttitudeSteps = 2;

// The latent problem: one calibration block per sensor, one attitude block
// per pose a kept reading sees, one residual block per kept reading.
class MlProblem {
 public:
  // initial: in its gauge's form. of_sample: sample -> attitude block.
  // use: the readings the attitudes are first initialised from.
  MlProblem(const Samples3& mag, const Samples3& acc,
            const Calibration& initial, const std::vector<int>& of_sample,
            int num_poses, const ReadingUse& use, const NoiseModel& noise,
            const MlOptions& options)
      : mag_(mag),
        acc_(acc),
        like_(initial),
        blocks_(CalibrationBlocks::FromCalibration(initial)),
        mag_block_(&blocks_, LatentSensorParts(true)),
        acc_block_(&blocks_, LatentSensorParts(false)),
        of_sample_(of_sample),
        options_(options),
        loss_(MakeLoss(options.loss, std::sqrt(double(kSensorResiduals)) *
                                         options.loss_scale)),
        mag_sensor_(LatentSensorOf(blocks_, true, initial.field_norm, 1.0)),
        acc_sensor_(LatentSensorOf(blocks_, false, initial.gravity_norm, 1.0)) {
    InitializeAttitudes(num_poses, use, noise);
  }

  Calibration calibration() const { return blocks_.ToCalibration(like_); }
  const std::vector<Eigen::Quaterniond>& attitudes() const {
    return attitudes_;
  }

  // The problem of the readings `use` keeps; an attitude seen by no kept
  // reading is left out and keeps its value. Built again only when `use`
  // changes: the noise levels are read by the residuals at each evaluation.
  void Build(const NoiseModel& noise, const ReadingUse& use) {
    mag_sensor_.sigma = noise.mag_sigma;
    acc_sensor_.sigma = noise.acc_sigma;
    if (problem_ != nullptr && use == built_use_) return;
    built_use_ = use;
    const PoseCounts counts = CountReadings(static_cast<int>(attitudes_.size()),
                                            of_sample_, use.mag, use.acc);
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    // Each block is added once, with its size: Ceres' checks of that cost
    // about a tenth of building the problem at 10^6 readings.
    problem_options.disable_all_safety_checks = true;
    problem_ = std::make_unique<ceres::Problem>(problem_options);
    ordering_ = std::make_shared<ceres::ParameterBlockOrdering>();
    // Attitudes first in the elimination order: the reduced system is that
    // of the free calibration parameters (22 x 22 with full models),
    // whatever the number of samples.
    for (size_t p = 0; p < attitudes_.size(); ++p) {
      if (counts.mag[p] + counts.acc[p] == 0) continue;
      double* q = attitudes_[p].coeffs().data();
      problem_->AddParameterBlock(q, kAttitudeSize, &quaternion_manifold_);
      ordering_->AddElementToGroup(q, 0);
    }
    double* mag_block = mag_block_.Add(problem_.get());
    double* acc_block = acc_block_.Add(problem_.get());
    // One group each: within a group Ceres orders the blocks by address,
    // which varies from run to run, and with it the rounding of the reduced
    // system.
    ordering_->AddElementToGroup(mag_block, 1);
    ordering_->AddElementToGroup(acc_block, 2);
    for (int i = 0; i < mag_.cols(); ++i) {
      double* q = attitudes_[of_sample_[i]].coeffs().data();
      // One residual block per reading, not per sample: a block with both
      // sensors' rows made Ceres' Schur elimination 1.8x slower at 10^6
      // (the two calibration blocks' product in every row).
      if (use.mag[i]) {
        problem_->AddResidualBlock(
            new LatentReadingCost(&mag_sensor_, mag_.col(i)), loss_.get(), q,
            mag_block);
      }
      if (use.acc[i]) {
        problem_->AddResidualBlock(
            new LatentReadingCost(&acc_sensor_, acc_.col(i)), loss_.get(), q,
            acc_block);
      }
    }
  }

  StatusOr<int> Solve() {
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;
    solver_options.linear_solver_ordering = ordering_;
    solver_options.max_num_iterations = options_.max_iterations;
    // One thread: Ceres' threaded Schur elimination adds the samples'
    // products into the reduced system in the order the threads reach them,
    // so the estimate changed in its last digits from run to run (the same
    // input must give the same file), and two threads gained the ML under
    // 5 % (benchmarks/RESULTS.md, Speed).
    solver_options.num_threads = 1;
    // Levenberg-Marquardt damps by diag(J^T J) with or without Jacobi
    // scaling, which only conditions the linear solve (Cholesky, insensitive
    // to a diagonal scaling) and costs two passes over the Jacobian per
    // iteration.
    solver_options.jacobi_scaling = false;
    // The cost is half a chi-square of 6 N terms. Stopping at a relative
    // change of 1e-8 leaves the estimate a few thousandths of its stddev
    // from the optimum even at N = 10^6 (each step changed the cost by
    // 1e-4 to 1e-3 of the one before, measured at 10^4), and saves the one
    // or two last iterations that 1e-12 asked for.
    solver_options.function_tolerance = 1e-8;
    solver_options.gradient_tolerance = 1e-14;
    solver_options.parameter_tolerance = 1e-12;
    return SolveLatentProblem(solver_options, problem_.get(), mag_block_,
                              acc_block_, "the latent-attitude fit",
                              "; start it from the joint solution, or use a "
                              "robust loss");
  }

  // u - u_predicted in raw units: rows 0-2 magnetometer, 3-5 accelerometer.
  Eigen::Matrix<double, 6, Eigen::Dynamic> RawResiduals() const {
    const Calibration c = calibration();
    const Eigen::Vector3d h_w = WorldField(c), g_w = WorldGravity(c);
    Eigen::Matrix<double, 6, Eigen::Dynamic> r(6, mag_.cols());
    for (int i = 0; i < mag_.cols(); ++i) {
      const Eigen::Quaterniond R_t = attitudes_[of_sample_[i]].conjugate();
      r.col(i).head<3>() = LatentReadingResidual(mag_.col(i), 1.0, R_t * h_w,
                                                 c.mag.K, c.mag.b, nullptr);
      r.col(i).tail<3>() = LatentReadingResidual(acc_.col(i), 1.0, R_t * g_w,
                                                 c.acc.K, c.acc.b, nullptr);
    }
    return r;
  }

 private:
  // TRIAD from the initial calibration, on each pose's mean of the readings
  // `use` keeps (the mean reading of a pose is its best single reading), of
  // all its readings of a sensor when none is kept; then, for poses with
  // kept readings of both sensors, Gauss-Newton steps on the pose's latent
  // residuals with the calibration held (the mean stands for the pose's
  // readings: sum_i |u_i - f|^2 = n |mean - f|^2 + const). Starting the
  // joint solve from these attitudes leaves it the calibration's step only,
  // which saves it about one of its three iterations.
  void InitializeAttitudes(int num_poses, const ReadingUse& use,
                           const NoiseModel& noise) {
    const PoseCounts counts =
        CountReadings(num_poses, of_sample_, use.mag, use.acc);
    Samples3 mag_mean = Samples3::Zero(3, num_poses);
    Samples3 acc_mean = Samples3::Zero(3, num_poses);
    std::vector<int> mag_taken(num_poses, 0), acc_taken(num_poses, 0);
    for (int i = 0; i < mag_.cols(); ++i) {
      const int p = of_sample_[i];
      if (use.mag[i] || counts.mag[p] == 0) {
        mag_mean.col(p) += mag_.col(i);
        ++mag_taken[p];
      }
      if (use.acc[i] || counts.acc[p] == 0) {
        acc_mean.col(p) += acc_.col(i);
        ++acc_taken[p];
      }
    }
    for (int p = 0; p < num_poses; ++p) {
      if (mag_taken[p] == 0) continue;  // no sample at p
      mag_mean.col(p) /= mag_taken[p];
      acc_mean.col(p) /= acc_taken[p];
    }
    attitudes_ = TriadAttitudes(like_, mag_mean, acc_mean);
    const Eigen::Vector3d h_w = WorldField(like_), g_w = WorldGravity(like_);
    const Eigen::Matrix3d h_cross = CrossMatrix(h_w);
    const Eigen::Matrix3d g_cross = CrossMatrix(g_w);
    const auto refine = [&](int p) {
      if (mag_taken[p] == 0) {
        attitudes_[p] = Eigen::Quaterniond::Identity();
        return;
      }
      if (counts.mag[p] == 0 || counts.acc[p] == 0) return;
      const double mag_weight = std::sqrt(double(counts.mag[p]));
      const double acc_weight = std::sqrt(double(counts.acc[p]));
      for (int step = 0; step < kAttitudeSteps; ++step) {
        // R = Exp(delta) R_p: x = R^T w moves by R_p^T [w]x delta.
        const Eigen::Matrix3d R_t =
            attitudes_[p].toRotationMatrix().transpose();
        LatentReadingJacobian d_m, d_a;
        Eigen::Matrix<double, 6, 1> r;
        r << mag_weight * LatentReadingResidual(
                              mag_mean.col(p), noise.mag_sigma, R_t * h_w,
                              like_.mag.K, like_.mag.b, &d_m),
            acc_weight * LatentReadingResidual(
                             acc_mean.col(p), noise.acc_sigma, R_t * g_w,
                             like_.acc.K, like_.acc.b, &d_a);
        Eigen::Matrix<double, 6, 3> J;
        J << mag_weight * d_m.position * R_t * h_cross,
            acc_weight * d_a.position * R_t * g_cross;
        const Eigen::Vector3d delta =
            (J.transpose() * J).ldlt().solve(-J.transpose() * r);
        // Not finite: the field is parallel to gravity (reported later).
        if (!delta.allFinite() || delta.norm() == 0.0) break;
        attitudes_[p] =
            (Eigen::Quaterniond(Eigen::AngleAxisd(delta.norm(),
                                                  delta.normalized())) *
             attitudes_[p])
                .normalized();
      }
    };
    ParallelForChunks(num_poses, options_.num_threads,
                      [&](int, int begin, int end) {
                        for (int p = begin; p < end; ++p) refine(p);
                      });
  }

  const Samples3& mag_;
  const Samples3& acc_;
  const Calibration like_;
  CalibrationBlocks blocks_;
  SensorBlock mag_block_;
  SensorBlock acc_block_;
  const std::vector<int>& of_sample_;
  std::vector<Eigen::Quaterniond> attitudes_;
  const MlOptions options_;
  std::unique_ptr<ceres::LossFunction> loss_;
  LatentSensor mag_sensor_;
  LatentSensor acc_sensor_;
  ReadingUse built_use_;
  ceres::EigenQuaternionManifold quaternion_manifold_;
  std::shared_ptr<ceres::ParameterBlockOrdering> ordering_;
  std::unique_ptr<ceres::Problem> problem_;
};

// The readings `allowed` permits that are not outliers at `calibration`
// (MlOptions::loss): normalised field-norm or gravity-norm residual beyond
// `limit`, or, with both within it, a dot-product residual beyond it.
ReadingUse Inliers(const Samples3& mag, const Samples3& acc,
                   const Calibration& calibration, const NoiseModel& noise,
                   double limit, const ReadingUse& allowed) {
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(mag, acc, calibration, noise);
  ReadingUse use = allowed;
  for (int i = 0; i < r.cols(); ++i) {
    const bool mag_in = std::abs(r(kFieldNorm, i)) <= limit;
    const bool acc_in = std::abs(r(kGravityNorm, i)) <= limit;
    const bool consistent = !(use.mag[i] && use.acc[i] && mag_in && acc_in) ||
                            std::abs(r(kDotProduct, i)) <= limit;
    use.mag[i] = use.mag[i] && mag_in && consistent;
    use.acc[i] = use.acc[i] && acc_in && consistent;
  }
  return use;
}

// Variance components: per sensor s, sigma_s^2 = sum_i |r_i,s|^2 / (3 n_s -
// h_s) over its n_s used readings, with h_s the trace of the hat matrix over s's
// rows: its share of the attitudes plus tr(C I_s), C the calibration
// covariance and I_s the sensor's part of the reduced information.
StatusOr<NoiseModel> EstimateNoise(
    const Eigen::Matrix<double, 6, Eigen::Dynamic>& r, const ReadingUse& use,
    const PoseCounts& counts, const Calibration& calibration,
    const std::vector<Eigen::Quaterniond>& attitudes, const NoiseModel& noise,
    const MlOptions& options) {
  StatusOr<LatentInformation> information = ComputeLatentInformation(
      calibration, attitudes, counts, noise.mag_sigma, noise.acc_sigma,
      options.num_threads);
  if (!information.ok()) return information.status();
  StatusOr<Uncertainty> uncertainty =
      InvertInformation(information->reduced, calibration);
  if (!uncertainty.ok()) return uncertainty.status();
  const Eigen::MatrixXd& C = uncertainty->covariance;
  const auto residuals = [](const std::vector<int>& count) {
    return kSensorResiduals *
           double(std::accumulate(count.begin(), count.end(), 0));
  };
  const double mag_redundancy = residuals(counts.mag) -
                                information->mag_attitude_share -
                                (C * information->mag_reduced).trace();
  const double acc_redundancy = residuals(counts.acc) -
                                information->acc_attitude_share -
                                (C * information->acc_reduced).trace();
  if (!(mag_redundancy > 0.0 && acc_redundancy > 0.0)) {
    return Degenerate(
        "too few samples to estimate the noise levels: give "
        "them, or record more samples");
  }
  double mag_squares = 0.0, acc_squares = 0.0;
  for (int i = 0; i < r.cols(); ++i) {
    if (use.mag[i]) mag_squares += r.col(i).head<3>().squaredNorm();
    if (use.acc[i]) acc_squares += r.col(i).tail<3>().squaredNorm();
  }
  NoiseModel next = noise;
  if (!(options.mag_noise > 0)) {
    next.mag_sigma = std::max(std::sqrt(mag_squares / mag_redundancy), 1e-300);
  }
  if (!(options.acc_noise > 0)) {
    next.acc_sigma = std::max(std::sqrt(acc_squares / acc_redundancy), 1e-300);
  }
  return next;
}

bool FullModels(const Calibration& c) {
  return c.mag_model == SensorModel::kFull && c.acc_model == SensorModel::kFull;
}

Status CheckInputs(const Samples3& mag, const Samples3& acc,
                   const Calibration& initial, const MlOptions& options) {
  if (Status s = CheckSamples(mag, acc); !s.ok()) return s;
  if (Status s = CheckLatentStart(initial); !s.ok()) return s;
  if (Status s = options.Check(static_cast<int>(mag.cols())); !s.ok()) return s;
  if (options.pose != nullptr) {
    if (static_cast<int>(options.pose->size()) != mag.cols()) {
      return InvalidInput(
          "the pose column has " + std::to_string(options.pose->size()) +
          " entries for " + std::to_string(mag.cols()) + " samples");
    }
    if (*std::min_element(options.pose->begin(), options.pose->end()) < 0) {
      return InvalidInput("negative pose index");
    }
  }
  return Status::Ok();
}

// The readings the use vectors allow (all where empty); Degenerate when a
// sensor has none.
StatusOr<ReadingUse> AllowedReadings(int n, const MlOptions& options) {
  const ReadingUse allowed{
      options.mag_used.empty() ? std::vector<bool>(n, true) : options.mag_used,
      options.acc_used.empty() ? std::vector<bool>(n, true) : options.acc_used};
  for (const auto& [used, sensor] :
       {std::pair(&allowed.mag, "magnetometer"),
        std::pair(&allowed.acc, "accelerometer")}) {
    if (std::none_of(used->begin(), used->end(), [](bool u) { return u; })) {
      return Degenerate(std::string("no ") + sensor +
                        " reading is left to fit: all are left out");
    }
  }
  return allowed;
}

// The pose of each sample and the number of poses.
int PosesOf(int n, const MlOptions& options, std::vector<int>* of_sample) {
  of_sample->resize(n);
  if (options.pose == nullptr) {
    std::iota(of_sample->begin(), of_sample->end(), 0);
    return n;
  }
  *of_sample = *options.pose;
  return 1 + *std::max_element(of_sample->begin(), of_sample->end());
}

// Per sensor, the largest CorrelationTime over its three axes of the raw
// residuals (rows 0-2 magnetometer, 3-5 accelerometer) of the readings `use`
// keeps, each in units of its noise and clipped at `clip`.
std::array<double, 2> SensorCorrelation(
    const Eigen::Matrix<double, 6, Eigen::Dynamic>& raw, const ReadingUse& use,
    const NoiseModel& noise, double clip) {
  std::array<double, 2> tau{1.0, 1.0};
  for (int s = 0; s < 2; ++s) {
    const std::vector<bool>& used = s == 0 ? use.mag : use.acc;
    const double sigma = s == 0 ? noise.mag_sigma : noise.acc_sigma;
    for (int axis = 0; axis < 3; ++axis) {
      Eigen::VectorXd row = raw.row(3 * s + axis).transpose() / sigma;
      for (Eigen::Index i = 0; i < row.size(); ++i) {
        if (!used[i]) row[i] = NAN;
      }
      tau[s] = std::max(tau[s], CorrelationTime(row, clip));
    }
  }
  return tau;
}

// The covariance (with the attitudes eliminated) and the bias correction at
// the estimate, from the readings `use` keeps. The bias is that of the
// noise; the covariance is that of each sensor's noise times the root of
// its correlation time.
Status AddCovarianceAndBias(const std::vector<int>& of_sample, int num_poses,
                            const ReadingUse& use, const NoiseModel& noise,
                            const MlOptions& options, MlResult* result) {
  const auto start = std::chrono::steady_clock::now();
  const PoseCounts counts =
      CountReadings(num_poses, of_sample, use.mag, use.acc);
  const auto invert = [&](double mag_sigma, double acc_sigma,
                          Eigen::VectorXd* attitude_bias)
      -> StatusOr<Uncertainty> {
    StatusOr<LatentInformation> information = ComputeLatentInformation(
        result->calibration, result->attitudes, counts, mag_sigma, acc_sigma,
        options.num_threads);
    if (!information.ok()) return information.status();
    if (attitude_bias != nullptr) *attitude_bias = information->attitude_bias;
    return InvertInformation(information->reduced, result->calibration);
  };
  Eigen::VectorXd attitude_bias;
  StatusOr<Uncertainty> uncertainty =
      invert(noise.mag_sigma, noise.acc_sigma, &attitude_bias);
  if (!uncertainty.ok()) return uncertainty.status();
  if (options.correct_bias) {
    CalibrationBlocks blocks =
        CalibrationBlocks::FromCalibration(result->calibration);
    blocks.Unpack(blocks.Pack() - uncertainty->covariance * attitude_bias);
    result->calibration = blocks.ToCalibration(result->calibration);
  }
  if (!options.compute_covariance) return Status::Ok();
  const std::array<double, 2>& tau = result->correlation;
  if (tau[0] > 1.0 || tau[1] > 1.0) {
    // With the widened noise (at the corrected calibration).
    uncertainty = invert(noise.mag_sigma * std::sqrt(tau[0]),
                         noise.acc_sigma * std::sqrt(tau[1]), nullptr);
    if (!uncertainty.ok()) return uncertainty.status();
  }
  result->uncertainty =
      SecondOrderUncertainty(*uncertainty, result->calibration);
  result->covariance_seconds = Seconds(start);
  return Status::Ok();
}

}  // namespace

Status CheckLatentStart(const Calibration& initial) {
  if (!HasInvertibleMatrices(initial)) {
    return InvalidInput("the initial calibration has a singular matrix");
  }
  if (FullModels(initial) && (initial.gauge == Gauge::kMagFrame ||
                              initial.gauge == Gauge::kAccFrame)) {
    return InvalidInput(std::string("the initial calibration is in ") +
                        GaugeName(initial.gauge) +
                        " but has no restricted sensor model to fix it");
  }
  return Status::Ok();
}

Calibration LatentStart(const Calibration& initial) {
  return FullModels(initial) ? ToGauge(initial, initial.gauge) : initial;
}

StatusOr<MlResult> CalibrateMl(const Samples3& mag, const Samples3& acc,
                               const Calibration& initial,
                               const MlOptions& options) {
  if (Status s = CheckInputs(mag, acc, initial, options); !s.ok()) return s;
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(mag.cols());
  std::vector<int> of_sample;
  const int num_poses = PosesOf(n, options, &of_sample);
  const Calibration in_gauge = LatentStart(initial);
  StatusOr<ReadingUse> allowed = AllowedReadings(n, options);
  if (!allowed.ok()) return allowed.status();
  // Noise levels to start from: given, or StartingNoise's over the allowed
  // readings.
  NoiseModel noise =
      InitialNoise(mag, acc, in_gauge, allowed->mag, allowed->acc,
                   options.mag_noise, options.acc_noise);
  const bool estimate_noise = !(options.mag_noise > 0 && options.acc_noise > 0);
  const bool robust = options.loss != LossType::kNone;
  const auto inliers = [&](const Calibration& calibration,
                           const NoiseModel& levels, double scale) {
    return robust ? Inliers(mag, acc, calibration, levels,
                            scale * options.loss_scale, *allowed)
                  : *allowed;
  };
  ReadingUse use = inliers(in_gauge, noise, kLeaveOutScale);
  MlProblem ml(mag, acc, in_gauge, of_sample, num_poses, use, noise, options);

  MlResult result;
  for (int round = 0;; ++round) {
    ml.Build(noise, use);
    StatusOr<int> iterations = ml.Solve();
    if (!iterations.ok()) return iterations.status();
    result.iterations += *iterations;
    ++result.solves;
    if (round + 1 >= options.max_noise_iterations) break;
    NoiseModel next = noise;
    if (estimate_noise) {
      StatusOr<NoiseModel> estimate =
          EstimateNoise(ml.RawResiduals(), use,
                        CountReadings(num_poses, of_sample, use.mag, use.acc),
                        ml.calibration(), ml.attitudes(), noise, options);
      if (!estimate.ok()) return estimate.status();
      next = *estimate;
    }
    const double change =
        std::max(std::abs(next.mag_sigma / noise.mag_sigma - 1.0),
                 std::abs(next.acc_sigma / noise.acc_sigma - 1.0));
    noise = next;
    const ReadingUse next_use = inliers(ml.calibration(), noise, kLeaveOutScale);
    if (change < options.noise_tolerance && next_use == use) break;
    use = next_use;
  }
  result.solve_seconds = Seconds(start);
  result.calibration = ml.calibration();
  result.attitudes = ml.attitudes();
  result.mag_noise = noise.mag_sigma;
  result.acc_noise = noise.acc_sigma;
  result.noise_estimated = estimate_noise;
  const ReadingUse within = inliers(result.calibration, noise, 1.0);
  for (int i = 0; i < n; ++i) {
    if (within.mag[i] != allowed->mag[i] || within.acc[i] != allowed->acc[i]) {
      result.rejected.push_back(i);
    }
  }
  if (!HasInvertibleMatrices(result.calibration)) {
    return FitFailed(
        "the latent-attitude fit gave a singular calibration matrix");
  }
  result.correlation = SensorCorrelation(
      ml.RawResiduals(), use, noise, robust ? options.loss_scale : INFINITY);
  if (options.compute_covariance || options.correct_bias) {
    if (Status s = AddCovarianceAndBias(of_sample, num_poses, use, noise,
                                        options, &result);
        !s.ok()) {
      return s;
    }
  }
  return result;
}

}  // namespace fieldcal
