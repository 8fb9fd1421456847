#include "fieldcal/estimator/gyro.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <string>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/latent_information.h"
#include "fieldcal/estimator/ml.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/estimator/sensor_block.h"
#include "fieldcal/estimator/timing.h"
#include "fieldcal/residuals/gyro_link.h"
#include "fieldcal/residuals/latent_attitude.h"

namespace fieldcal {
namespace {

constexpr int kAttitudeSize = 4;  // quaternion (x, y, z, w)
// The bias's knots (GyroOptions::bias_walk): their spacing (seconds) and
// how many at most.
constexpr double kKnotSpacing = 1.0;
constexpr int kMaxKnots = 200;
// A reading held longer than this many median periods is followed by a gap.
constexpr double kGapPeriods = 5.0;
// The attitudes' ridge relative to their largest information
// (GyroProblem::ReducedInformation).
constexpr double kAttitudeRidge = 1e-12;
// Second differences below which the gyroscope's noise is not estimated.
constexpr int kMinNoiseDifferences = 30;
// Passes of the time offset's first-order fit (CalibrateGyroAided), and
// the correction (seconds) under which it has settled.
constexpr int kOffsetPasses = 4;
constexpr double kOffsetSettled = 1e-4;

// The bias's knots (GyroOptions::bias_walk) and each interval's.
struct BiasKnots {
  int count = 1;
  double spacing = 0.0;
  std::vector<int> of_interval;  // per sample i, the knot of interval i
};

BiasKnots KnotsOf(const Eigen::VectorXd& sample_time, double bias_walk) {
  const Eigen::Index n = sample_time.size();
  BiasKnots knots;
  knots.of_interval.assign(n, 0);
  const double duration = sample_time[n - 1] - sample_time[0];
  if (!(bias_walk > 0.0) || !(duration > 0.0)) return knots;
  knots.spacing = std::max(kKnotSpacing, duration / kMaxKnots);
  knots.count =
      std::max(1, static_cast<int>(std::ceil(duration / knots.spacing)));
  for (Eigen::Index i = 1; i < n; ++i) {
    const double middle =
        0.5 * (sample_time[i - 1] + sample_time[i]) - sample_time[0];
    knots.of_interval[i] = std::min(
        knots.count - 1, static_cast<int>(std::floor(middle / knots.spacing)));
  }
  return knots;
}

// The rotation the gyroscope measures over interval i with bias b.
Eigen::Quaterniond MeasuredRotation(const GyroIntervals& gyro, int i,
                                    const Eigen::Vector3d& b) {
  Eigen::Quaterniond delta = Eigen::Quaterniond::Identity();
  for (int k = gyro.first[i]; k < gyro.first[i + 1]; ++k) {
    delta = delta * RotationExp<double>((gyro.rate.col(k) - b) * gyro.dt[k]);
  }
  return delta.normalized();
}

// TRIAD at the still samples, carried by the gyroscope (bias `b`) to the
// samples after each, and back from the first still sample to those before.
std::vector<Eigen::Quaterniond> StartingAttitudes(
    const Calibration& calibration, const Samples3& mag, const Samples3& acc,
    const std::vector<bool>& still, const GyroIntervals& gyro,
    const Eigen::Vector3d& b) {
  const std::vector<Eigen::Quaterniond> triad =
      TriadAttitudes(calibration, mag, acc);
  const int n = static_cast<int>(mag.cols());
  std::vector<Eigen::Quaterniond> R(triad);
  const int first_still = static_cast<int>(
      std::find(still.begin(), still.end(), true) - still.begin());
  for (int i = first_still + 1; i < n; ++i) {
    if (!still[i] && gyro.Size(i) > 0) {
      R[i] = (R[i - 1] * MeasuredRotation(gyro, i, b)).normalized();
    }
  }
  for (int i = std::min(first_still, n - 1) - 1; i >= 0; --i) {
    if (gyro.Size(i + 1) > 0) {
      R[i] = (R[i + 1] * MeasuredRotation(gyro, i + 1, b).conjugate())
                 .normalized();
    }
  }
  return R;
}

// Mean reading over the intervals between still samples: the bias's start.
Eigen::Vector3d StillMeanRate(const GyroIntervals& gyro,
                              const std::vector<bool>& still) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double time = 0.0;
  for (size_t i = 1; i < still.size(); ++i) {
    if (!still[i - 1] || !still[i]) continue;
    for (int k = gyro.first[i]; k < gyro.first[i + 1]; ++k) {
      sum += gyro.rate.col(k) * gyro.dt[k];
      time += gyro.dt[k];
    }
  }
  return time > 0.0 ? Eigen::Vector3d(sum / time) : Eigen::Vector3d::Zero();
}

class GyroProblem {
 public:
  GyroProblem(const Samples3& mag, const Samples3& acc,
              const GyroIntervals& gyro, const BiasKnots& knots,
              const Calibration& initial, const ReadingUse& use,
              const NoiseModel& noise, const GyroOptions& options)
      : mag_(mag),
        acc_(acc),
        gyro_(gyro),
        knots_(knots),
        like_(initial),
        use_(use),
        options_(options),
        blocks_(CalibrationBlocks::FromCalibration(initial)),
        mag_block_(&blocks_, LatentSensorParts(true)),
        acc_block_(&blocks_, LatentSensorParts(false)),
        loss_(MakeLoss(options.loss, std::sqrt(3.0) * options.loss_scale)),
        mag_sensor_(LatentSensorOf(blocks_, true, initial.field_norm,
                                   noise.mag_sigma)),
        acc_sensor_(LatentSensorOf(blocks_, false, initial.gravity_norm,
                                   noise.acc_sigma)) {
    const Eigen::Vector3d bias = StillMeanRate(gyro, use.acc);
    bias_.assign(knots.count, bias);
    attitudes_ = StartingAttitudes(initial, mag, acc, use.acc, gyro, bias);
  }

  Calibration calibration() const { return blocks_.ToCalibration(like_); }
  const std::vector<Eigen::Quaterniond>& attitudes() const {
    return attitudes_;
  }
  const std::vector<Eigen::Vector3d>& bias_track() const { return bias_; }
  Eigen::Matrix3d matrix() const { return matrix_; }
  double time_offset() const { return time_offset_; }
  int links() const { return static_cast<int>(link_blocks_.size()); }
  // The size of the gyroscope's state: the knots' biases, its matrix, the
  // time offset (each where estimated, in this order).
  int state_size() const {
    return 3 * knots_.count + (full() ? 9 : 0) +
           (options_.estimate_time_offset ? 1 : 0);
  }
  bool full() const { return options_.gyro_model == SensorModel::kFull; }

  // Each knot's weight in the bias averaged over the linked time.
  Eigen::VectorXd KnotWeights() const {
    Eigen::VectorXd time = Eigen::VectorXd::Zero(knots_.count);
    for (int i = 1; i < static_cast<int>(attitudes_.size()); ++i) {
      time[knots_.of_interval[i]] +=
          gyro_.dt.segment(gyro_.first[i], gyro_.Size(i)).sum();
    }
    return time / std::max(time.sum(), 1e-300);
  }

  // The problem with the links' sigma s_g * scale * sqrt(sum dt^2).
  void Build(double link_scale) {
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_ = std::make_unique<ceres::Problem>(problem_options);
    link_blocks_.clear();
    for (Eigen::Quaterniond& R : attitudes_) {
      problem_->AddParameterBlock(R.coeffs().data(), kAttitudeSize,
                                  &quaternion_manifold_);
    }
    mag_values_ = mag_block_.Add(problem_.get());
    acc_values_ = acc_block_.Add(problem_.get());
    for (Eigen::Vector3d& b : bias_) problem_->AddParameterBlock(b.data(), 3);
    if (full()) problem_->AddParameterBlock(matrix_.data(), 9);
    problem_->AddParameterBlock(&time_offset_, 1);
    if (!options_.estimate_time_offset) {
      problem_->SetParameterBlockConstant(&time_offset_);
    }
    const double walk_sigma = options_.bias_walk * std::sqrt(knots_.spacing);
    for (int k = 1; k < knots_.count; ++k) {
      problem_->AddResidualBlock(
          new ceres::AutoDiffCostFunction<BiasWalkCost, 3, 3, 3>(
              new BiasWalkCost{1.0 / walk_sigma}),
          nullptr, bias_[k - 1].data(), bias_[k].data());
    }
    const int n = static_cast<int>(mag_.cols());
    for (int i = 0; i < n; ++i) {
      double* q = attitudes_[i].coeffs().data();
      if (use_.mag[i]) {
        problem_->AddResidualBlock(
            new LatentReadingCost(&mag_sensor_, mag_.col(i)), loss_.get(), q,
            mag_values_);
      }
      if (use_.acc[i]) {
        problem_->AddResidualBlock(
            new LatentReadingCost(&acc_sensor_, acc_.col(i)), loss_.get(), q,
            acc_values_);
      }
      if (i == 0 || gyro_.Size(i) == 0) continue;
      const double sigma =
          options_.gyro_noise * link_scale *
          gyro_.dt.segment(gyro_.first[i], gyro_.Size(i)).norm();
      GyroLinkCost link(gyro_.rate.middleCols(gyro_.first[i], gyro_.Size(i)),
                        gyro_.dt.segment(gyro_.first[i], gyro_.Size(i)),
                        sigma);
      double* from = attitudes_[i - 1].coeffs().data();
      double* bias = bias_[knots_.of_interval[i]].data();
      link_blocks_.push_back(
          full()
              ? problem_->AddResidualBlock(
                    new ceres::AutoDiffCostFunction<GyroLinkCost, 3,
                                                    kAttitudeSize,
                                                    kAttitudeSize, 3, 1, 9>(
                        new GyroLinkCost(std::move(link))),
                    nullptr, from, q, bias, &time_offset_, matrix_.data())
              : problem_->AddResidualBlock(
                    new ceres::AutoDiffCostFunction<GyroBiasLinkCost, 3,
                                                    kAttitudeSize,
                                                    kAttitudeSize, 3, 1>(
                        new GyroBiasLinkCost{std::move(link)}),
                    nullptr, from, q, bias, &time_offset_));
    }
  }

  StatusOr<int> Solve() {
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    solver_options.max_num_iterations = options_.max_iterations;
    solver_options.num_threads = 1;  // the same result on any machine
    solver_options.function_tolerance = 1e-10;
    solver_options.gradient_tolerance = 1e-14;
    solver_options.parameter_tolerance = 1e-12;
    return SolveLatentProblem(solver_options, problem_.get(), mag_block_,
                              acc_block_, "the gyroscope-aided fit", "");
  }

  // The links' chi-square per residual at the solution.
  double LinkChiSquarePerResidual() const {
    ceres::Problem::EvaluateOptions evaluate;
    evaluate.residual_blocks = link_blocks_;
    double cost = 0.0;
    problem_->Evaluate(evaluate, &cost, nullptr, nullptr, nullptr);
    return 2.0 * cost / (3.0 * static_cast<double>(link_blocks_.size()));
  }

  // Information J^T J at the solution with the attitudes eliminated (their
  // block is block-tridiagonal: a sparse Cholesky), over the calibration's
  // free parameters in CalibrationBlocks::Pack() order, then the state
  // (state_size()).
  StatusOr<Eigen::MatrixXd> ReducedInformation() const {
    std::vector<double*> order;
    for (const Eigen::Quaterniond& R : attitudes_) {
      order.push_back(const_cast<double*>(R.coeffs().data()));
    }
    std::vector<int> pack_index;
    for (const SensorBlock* block : {&mag_block_, &acc_block_}) {
      if (block->all_held()) continue;
      order.push_back(block == &mag_block_ ? mag_values_ : acc_values_);
      pack_index.insert(pack_index.end(), block->pack_index().begin(),
                        block->pack_index().end());
    }
    for (const Eigen::Vector3d& b : bias_) {
      order.push_back(const_cast<double*>(b.data()));
    }
    if (full()) order.push_back(const_cast<double*>(matrix_.data()));
    // A block left out of `order` is held (Problem::Evaluate).
    if (options_.estimate_time_offset) {
      order.push_back(const_cast<double*>(&time_offset_));
    }
    ceres::Problem::EvaluateOptions evaluate;
    evaluate.parameter_blocks = order;
    ceres::CRSMatrix crs;
    problem_->Evaluate(evaluate, nullptr, nullptr, nullptr, &crs);
    Eigen::SparseMatrix<double, Eigen::RowMajor> J(crs.num_rows, crs.num_cols);
    std::vector<Eigen::Triplet<double>> entries;
    for (int r = 0; r < crs.num_rows; ++r) {
      for (int k = crs.rows[r]; k < crs.rows[r + 1]; ++k) {
        entries.emplace_back(r, crs.cols[k], crs.values[k]);
      }
    }
    J.setFromTriplets(entries.begin(), entries.end());
    const Eigen::SparseMatrix<double> I = J.transpose() * J;
    const int a = 3 * static_cast<int>(attitudes_.size());
    const int c = crs.num_cols - a;
    // A run of linked samples without a still one (between clipped or
    // missing readings) turns freely about the field: a direction no
    // residual sees, on which I_ac has no component. A ridge far below the
    // attitudes' information defines the factorisation there and leaves the
    // Schur complement as the pseudo-inverse's.
    Eigen::SparseMatrix<double> I_aa = I.topLeftCorner(a, a);
    const double ridge = kAttitudeRidge * I_aa.diagonal().maxCoeff();
    for (int k = 0; k < a; ++k) I_aa.coeffRef(k, k) += ridge;
    const Eigen::MatrixXd I_ac = I.topRightCorner(a, c);
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> attitude_part(I_aa);
    if (attitude_part.info() != Eigen::Success) {
      return Degenerate(
          "the attitudes are not determined by the readings and the "
          "gyroscope");
    }
    const Eigen::MatrixXd S =
        Eigen::MatrixXd(I.bottomRightCorner(c, c)) -
        I_ac.transpose() * attitude_part.solve(I_ac);
    // Reorder: calibration parameters in Pack() order, then the state.
    const int p = static_cast<int>(pack_index.size());
    std::vector<int> at(c);
    for (int k = 0; k < p; ++k) at[pack_index[k]] = k;
    for (int k = p; k < c; ++k) at[k] = k;
    return Eigen::MatrixXd(S(at, at));
  }

 private:
  const Samples3& mag_;
  const Samples3& acc_;
  const GyroIntervals& gyro_;
  const BiasKnots& knots_;
  const Calibration like_;
  const ReadingUse use_;
  const GyroOptions options_;
  CalibrationBlocks blocks_;
  SensorBlock mag_block_;
  SensorBlock acc_block_;
  std::unique_ptr<ceres::LossFunction> loss_;
  LatentSensor mag_sensor_;
  LatentSensor acc_sensor_;
  std::vector<Eigen::Vector3d> bias_;  // per knot, rad/s
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> matrix_ =
      Eigen::Matrix3d::Identity();     // K_g
  double time_offset_ = 0.0;           // seconds
  std::vector<Eigen::Quaterniond> attitudes_;
  double* mag_values_ = nullptr;
  double* acc_values_ = nullptr;
  std::vector<ceres::ResidualBlockId> link_blocks_;
  ceres::EigenQuaternionManifold quaternion_manifold_;
  std::unique_ptr<ceres::Problem> problem_;
};

Status CheckInputs(const Samples3& mag, const Samples3& acc,
                   const Eigen::VectorXd& sample_time,
                   const Calibration& initial, const GyroOptions& options) {
  if (Status s = CheckSamples(mag, acc); !s.ok()) return s;
  const int n = static_cast<int>(mag.cols());
  if (Status s = options.Check(n); !s.ok()) return s;
  if (sample_time.size() != n) {
    return InvalidInput("the gyroscope-aided fit needs each sample's time");
  }
  if (Status s = CheckLatentStart(initial); !s.ok()) return s;
  // A full accelerometer in the magnetometer's frame carries the rotation
  // between the sensors, which the gyroscope's axes do not follow; with both
  // models restricted the two frames are one.
  if (initial.mag_model != SensorModel::kFull &&
      initial.acc_model == SensorModel::kFull) {
    return InvalidInput(
        "the gyroscope-aided fit works in the accelerometer's frame (the "
        "gyroscope's): restrict the accelerometer's model, not only the "
        "magnetometer's");
  }
  if (!(options.gyro_noise > 0.0) || !std::isfinite(options.gyro_noise)) {
    return InvalidInput("the gyroscope's noise must be positive and finite");
  }
  if (options.gyro_model != SensorModel::kBias &&
      options.gyro_model != SensorModel::kFull) {
    return InvalidInput("the gyroscope's model is bias or full");
  }
  if (!(options.bias_walk >= 0.0) || !std::isfinite(options.bias_walk)) {
    return InvalidInput(
        "the gyroscope bias's random walk must be finite and not negative");
  }
  return Status::Ok();
}

}  // namespace

StatusOr<double> GyroNoise(const Samples3& readings) {
  const Eigen::Index m = readings.cols();
  if (m < kMinNoiseDifferences + 2) {
    return Degenerate("too few gyroscope readings (" + std::to_string(m) +
                      ") to estimate the gyroscope's noise: give it");
  }
  if (!readings.allFinite()) {
    return InvalidInput("a gyroscope reading is not finite");
  }
  const Samples3 second = readings.middleCols(2, m - 2) -
                          2.0 * readings.middleCols(1, m - 2) +
                          readings.leftCols(m - 2);
  double sigma = 0.0;
  for (int k = 0; k < 3; ++k) {
    const Eigen::VectorXd axis = second.row(k).transpose();
    const Eigen::VectorXd deviation =
        (axis.array() - Median(axis)).abs().matrix();
    sigma = std::max(sigma, kMadToSigma * Median(deviation) / std::sqrt(6.0));
  }
  // A quantised gyroscope repeats its readings, so that most second
  // differences can be zero: then their RMS measures the noise.
  if (sigma == 0.0) {
    sigma = std::sqrt(second.rowwise().squaredNorm().maxCoeff() /
                      (6.0 * second.cols()));
  }
  if (!(sigma > 0.0)) {
    return Degenerate(
        "the gyroscope's readings never change: a dead or disconnected "
        "gyroscope cannot link the samples");
  }
  return sigma;
}

StatusOr<GyroIntervals> IntegrationIntervals(
    const Eigen::VectorXd& sample_time, const Eigen::VectorXd& gyro_time,
    const Samples3& gyro, const std::vector<bool>& clipped) {
  const Eigen::Index m = gyro_time.size();
  if (m < 2 || gyro.cols() != m ||
      (!clipped.empty() && clipped.size() != static_cast<size_t>(m))) {
    return InvalidInput("the gyroscope needs two readings or more, with times");
  }
  if (!gyro.allFinite() || !gyro_time.allFinite() ||
      !sample_time.allFinite()) {
    return InvalidInput("a gyroscope reading or time is not finite");
  }
  std::vector<double> periods(m - 1);
  for (Eigen::Index k = 0; k + 1 < m; ++k) {
    periods[k] = gyro_time[k + 1] - gyro_time[k];
    if (!(periods[k] > 0.0)) {
      return InvalidInput("the gyroscope's times must increase");
    }
  }
  std::nth_element(periods.begin(), periods.begin() + periods.size() / 2,
                   periods.end());
  const double period = periods[periods.size() / 2];
  // Reading k holds over [gyro_time[k], end(k)).
  const auto end = [&](Eigen::Index k) {
    const double hold = k + 1 < m ? gyro_time[k + 1] - gyro_time[k] : period;
    return gyro_time[k] + (hold > kGapPeriods * period ? period : hold);
  };
  const int n = static_cast<int>(sample_time.size());
  GyroIntervals out;
  out.first.assign(n + 1, 0);
  std::vector<double> dt;
  std::vector<Eigen::Index> reading;
  Eigen::Index k = 0;
  for (int i = 1; i < n; ++i) {
    const double from = sample_time[i - 1], to = sample_time[i];
    out.first[i] = static_cast<int>(dt.size());
    while (k < m && end(k) <= from) ++k;
    double covered = 0.0;
    bool any_clipped = false;
    const size_t start = dt.size();
    for (Eigen::Index j = k; j < m && gyro_time[j] < to; ++j) {
      const double piece =
          std::min(end(j), to) - std::max(gyro_time[j], from);
      if (piece <= 0.0) continue;
      dt.push_back(piece);
      reading.push_back(j);
      covered += piece;
      any_clipped = any_clipped || (!clipped.empty() && clipped[j]);
    }
    // A gap or a rate beyond the range: the interval has no link.
    if (any_clipped || covered < (to - from) * (1.0 - 1e-9)) {
      dt.resize(start);
      reading.resize(start);
    }
  }
  out.first[n] = static_cast<int>(dt.size());
  if (n > 0) out.first[0] = 0;
  out.rate.resize(3, static_cast<Eigen::Index>(dt.size()));
  out.dt.resize(static_cast<Eigen::Index>(dt.size()));
  for (size_t j = 0; j < dt.size(); ++j) {
    out.rate.col(j) = gyro.col(reading[j]);
    out.dt[j] = dt[j];
  }
  return out;
}

StatusOr<GyroResult> CalibrateGyroAided(const Samples3& mag, const Samples3& acc,
                                        const Eigen::VectorXd& sample_time,
                                        const GyroReadings& gyro,
                                        const Calibration& initial,
                                        const GyroOptions& options) {
  if (Status s = CheckInputs(mag, acc, sample_time, initial, options);
      !s.ok()) {
    return s;
  }
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(mag.cols());
  const bool full = initial.mag_model == SensorModel::kFull &&
                    initial.acc_model == SensorModel::kFull;
  const Calibration in_form =
      full ? ToGauge(initial, Gauge::kAccUpper) : LatentStart(initial);
  const ReadingUse use{
      options.mag_used.empty() ? std::vector<bool>(n, true) : options.mag_used,
      options.acc_used.empty() ? std::vector<bool>(n, true) : options.acc_used};
  if (std::none_of(use.acc.begin(), use.acc.end(), [](bool u) { return u; })) {
    return Degenerate("no still sample: the gyroscope-aided fit needs some");
  }
  const NoiseModel noise = InitialNoise(mag, acc, in_form, use.mag, use.acc,
                                        options.mag_noise, options.acc_noise);
  const BiasKnots knots = KnotsOf(sample_time, options.bias_walk);
  GyroResult result;
  // The links' offset is first order (GyroLinkCost): each pass cuts the
  // readings again at the offset found so far and fits what is left.
  double shift = 0.0;
  Calibration pass_start = in_form;
  std::unique_ptr<GyroIntervals> intervals;
  std::unique_ptr<GyroProblem> problem;
  for (int pass = 0; pass < kOffsetPasses; ++pass) {
    StatusOr<GyroIntervals> cut =
        IntegrationIntervals(sample_time, (gyro.time.array() + shift).matrix(),
                             gyro.rate, gyro.clipped);
    if (!cut.ok()) return cut.status();
    intervals = std::make_unique<GyroIntervals>(std::move(*cut));
    problem = std::make_unique<GyroProblem>(mag, acc, *intervals, knots,
                                            pass_start, use, noise, options);
    // Solved with the links at the gyroscope's noise; where they misfit
    // beyond it, once more with their sigma widened by the misfit.
    result.link_scale = 1.0;
    for (int round = 0; round < 2; ++round) {
      problem->Build(result.link_scale);
      if (problem->links() == 0) {
        return Degenerate(
            "no gyroscope reading falls between two samples: the "
            "gyroscope's times do not cover the recording's");
      }
      StatusOr<int> iterations = problem->Solve();
      if (!iterations.ok()) return iterations.status();
      result.iterations += *iterations;
      ++result.solves;
      const double chi2 = problem->LinkChiSquarePerResidual();
      if (round > 0 || !(chi2 > 1.0)) break;
      result.link_scale = std::sqrt(chi2);
    }
    pass_start = problem->calibration();
    shift += problem->time_offset();
    if (!(std::abs(problem->time_offset()) > kOffsetSettled)) break;
  }
  result.solve_seconds = Seconds(start);
  result.calibration = problem->calibration();
  result.attitudes = problem->attitudes();
  result.bias_track = problem->bias_track();
  result.gyro_model = options.gyro_model;
  result.gyro_matrix = problem->matrix();
  result.knot_spacing = knots.spacing;
  result.bias_walk = knots.count > 1 ? options.bias_walk : 0.0;
  const Eigen::VectorXd weights = problem->KnotWeights();
  for (int k = 0; k < knots.count; ++k) {
    result.gyro_bias += weights[k] * result.bias_track[k];
  }
  result.time_offset = shift;
  result.gyro_noise = options.gyro_noise;
  result.links = problem->links();
  result.clipped_readings = static_cast<int>(
      std::count(gyro.clipped.begin(), gyro.clipped.end(), true));
  result.mag_noise = noise.mag_sigma;
  result.acc_noise = noise.acc_sigma;
  result.noise_estimated = !(options.mag_noise > 0 && options.acc_noise > 0);
  if (!HasInvertibleMatrices(result.calibration)) {
    return FitFailed("the gyroscope-aided fit gave a singular calibration matrix");
  }
  if (!options.compute_covariance) return result;
  const auto covariance_start = std::chrono::steady_clock::now();
  StatusOr<Eigen::MatrixXd> S = problem->ReducedInformation();
  if (!S.ok()) return S.status();
  // The gyroscope's state g eliminated too: the calibration's information
  // is S's Schur complement, and with C its inverse, C_cg = -C S_cg S_gg^-1
  // and C_gg = S_gg^-1 - S_gg^-1 S_gc C_cg.
  const Eigen::Index g = problem->state_size();
  const Eigen::Index p = S->rows() - g;
  const Eigen::MatrixXd S_cg = S->topRightCorner(p, g);
  const Eigen::LDLT<Eigen::MatrixXd> state_part(S->bottomRightCorner(g, g));
  const Eigen::MatrixXd reduced =
      S->topLeftCorner(p, p) - S_cg * state_part.solve(S_cg.transpose());
  StatusOr<Uncertainty> uncertainty =
      InvertInformation(reduced, result.calibration);
  if (!uncertainty.ok()) return uncertainty.status();
  result.uncertainty = std::move(*uncertainty);
  const Eigen::MatrixXd C_cg =
      -result.uncertainty.covariance * state_part.solve(S_cg.transpose()).transpose();
  const Eigen::MatrixXd C_gg =
      state_part.solve(Eigen::MatrixXd::Identity(g, g)) -
      state_part.solve(S_cg.transpose()) * C_cg;
  // The averaged bias is W b over the knots' biases b, W = weights^T (x) I.
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(3, g);
  for (int k = 0; k < knots.count; ++k) {
    W.middleCols(3 * k, 3) = weights[k] * Eigen::Matrix3d::Identity();
  }
  result.gyro_bias_covariance = W * C_gg * W.transpose();
  if (problem->full()) {
    result.gyro_matrix_covariance =
        C_gg.block<9, 9>(3 * knots.count, 3 * knots.count);
  }
  if (options.estimate_time_offset) {
    result.time_offset_stddev = std::sqrt(C_gg(g - 1, g - 1));
  }
  result.covariance_seconds = Seconds(covariance_start);
  return result;
}

}  // namespace fieldcal
