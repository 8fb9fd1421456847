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
#include "fieldcal/residuals/latent_attitude.h"

namespace fieldcal {
namespace {

constexpr int kAttitudeSize = 4;  // quaternion (x, y, z, w)
constexpr int kGyroStateSize = 4;  // bias (3), time offset
// A reading held longer than this many median periods is followed by a gap.
constexpr double kGapPeriods = 5.0;
// Second differences below which the gyroscope's noise is not estimated.
constexpr int kMinNoiseDifferences = 30;
// Passes of the time offset's first-order fit (CalibrateGyroAided), and
// the correction (seconds) under which it has settled.
constexpr int kOffsetPasses = 4;
constexpr double kOffsetSettled = 1e-4;

// Exp(phi) as a quaternion, for autodiff.
template <typename T>
Eigen::Quaternion<T> RotationExp(const Eigen::Matrix<T, 3, 1>& phi) {
  T q[4];  // w, x, y, z
  ceres::AngleAxisToQuaternion(phi.data(), q);
  return Eigen::Quaternion<T>(q[0], q[1], q[2], q[3]);
}

// The link of two consecutive attitudes (gyro.h) over one interval's
// readings; parameters: the earlier attitude, the later one, and the
// gyroscope's state (bias, then the time offset d to add to its stamps to
// put them on the samples' clock: the interval [a, b] of the samples' clock
// is [a - d, b - d] of the gyroscope's, whose rotation is, to first order in
// d,
// Exp((w_a - b_g) d) dR Exp(-(w_b - b_g) d) with w_a, w_b the readings at
// the interval's ends).
struct GyroLinkCost {
  GyroLinkCost(const GyroIntervals& gyro, int interval, double sigma)
      : rate(gyro.rate.middleCols(gyro.first[interval], gyro.Size(interval))),
        dt(gyro.dt.segment(gyro.first[interval], gyro.Size(interval))),
        inverse_sigma(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* from, const T* to, const T* state,
                  T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> R_from(from), R_to(to);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> b(state);
    const T offset = state[3];
    const auto corrected = [&](Eigen::Index k) -> Eigen::Matrix<T, 3, 1> {
      return rate.col(k).template cast<T>() - b;
    };
    Eigen::Quaternion<T> delta = RotationExp<T>(corrected(0) * offset);
    for (Eigen::Index k = 0; k < rate.cols(); ++k) {
      delta = delta * RotationExp<T>(corrected(k) * T(dt[k]));
    }
    delta = delta * RotationExp<T>(corrected(rate.cols() - 1) * -offset);
    const Eigen::Quaternion<T> e = delta.conjugate() * R_from.conjugate() * R_to;
    const T q[4] = {e.w(), e.x(), e.y(), e.z()};
    ceres::QuaternionToAngleAxis(q, residual);
    for (int k = 0; k < 3; ++k) residual[k] *= T(inverse_sigma);
    return true;
  }

  Samples3 rate;
  Eigen::VectorXd dt;
  double inverse_sigma;
};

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
              const GyroIntervals& gyro, const Calibration& initial,
              const ReadingUse& use, const NoiseModel& noise,
              const GyroOptions& options)
      : mag_(mag),
        acc_(acc),
        gyro_(gyro),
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
    state_ << bias, 0.0;
    if (!options.estimate_time_offset) {
      offset_held_ = std::make_unique<ceres::SubsetManifold>(
          kGyroStateSize, std::vector<int>{3});
    }
    attitudes_ = StartingAttitudes(initial, mag, acc, use.acc, gyro, bias);
  }

  Calibration calibration() const { return blocks_.ToCalibration(like_); }
  const std::vector<Eigen::Quaterniond>& attitudes() const {
    return attitudes_;
  }
  Eigen::Vector3d bias() const { return state_.head<3>(); }
  double time_offset() const { return state_[3]; }
  int links() const { return static_cast<int>(link_blocks_.size()); }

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
    problem_->AddParameterBlock(state_.data(), kGyroStateSize,
                                offset_held_.get());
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
      link_blocks_.push_back(problem_->AddResidualBlock(
          new ceres::AutoDiffCostFunction<GyroLinkCost, 3, kAttitudeSize,
                                          kAttitudeSize, kGyroStateSize>(
              new GyroLinkCost(gyro_, i, sigma)),
          nullptr, attitudes_[i - 1].coeffs().data(), q, state_.data()));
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
  // free parameters in CalibrationBlocks::Pack() order, then the bias (3)
  // and, when estimated, the time offset.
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
    order.push_back(const_cast<double*>(state_.data()));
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
    const Eigen::SparseMatrix<double> I_aa = I.topLeftCorner(a, a);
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
    // Reorder: calibration parameters in Pack() order, then the bias.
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
  const Calibration like_;
  const ReadingUse use_;
  const GyroOptions options_;
  CalibrationBlocks blocks_;
  SensorBlock mag_block_;
  SensorBlock acc_block_;
  std::unique_ptr<ceres::LossFunction> loss_;
  LatentSensor mag_sensor_;
  LatentSensor acc_sensor_;
  Eigen::Vector4d state_;  // the gyroscope's bias (rad/s), time offset (s)
  std::unique_ptr<ceres::Manifold> offset_held_;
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
  if (ModelGauge(Gauge::kAccUpper, initial.mag_model, initial.acc_model) ==
      Gauge::kMagFrame) {
    return InvalidInput(
        "the gyroscope-aided fit works in the accelerometer's frame (the "
        "gyroscope's): restrict the accelerometer's model, not only the "
        "magnetometer's");
  }
  if (!(options.gyro_noise > 0.0) || !std::isfinite(options.gyro_noise)) {
    return InvalidInput("the gyroscope's noise must be positive and finite");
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
  return std::max(sigma, 1e-12);
}

StatusOr<GyroIntervals> IntegrationIntervals(const Eigen::VectorXd& sample_time,
                                             const Eigen::VectorXd& gyro_time,
                                             const Samples3& gyro) {
  const Eigen::Index m = gyro_time.size();
  if (m < 2 || gyro.cols() != m) {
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
    const size_t start = dt.size();
    for (Eigen::Index j = k; j < m && gyro_time[j] < to; ++j) {
      const double piece =
          std::min(end(j), to) - std::max(gyro_time[j], from);
      if (piece <= 0.0) continue;
      dt.push_back(piece);
      reading.push_back(j);
      covered += piece;
    }
    // A gap: the interval has no link.
    if (covered < (to - from) * (1.0 - 1e-9)) {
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
  GyroResult result;
  // The links' offset is first order (GyroLinkCost): each pass cuts the
  // readings again at the offset found so far and fits what is left.
  double shift = 0.0;
  Calibration pass_start = in_form;
  std::unique_ptr<GyroIntervals> intervals;
  std::unique_ptr<GyroProblem> problem;
  for (int pass = 0; pass < kOffsetPasses; ++pass) {
    StatusOr<GyroIntervals> cut = IntegrationIntervals(
        sample_time, (gyro.time.array() + shift).matrix(), gyro.rate);
    if (!cut.ok()) return cut.status();
    intervals = std::make_unique<GyroIntervals>(std::move(*cut));
    problem = std::make_unique<GyroProblem>(mag, acc, *intervals, pass_start,
                                            use, noise, options);
    // Solved with the links at the gyroscope's noise; where they misfit
    // beyond it, once more with their sigma widened by the misfit.
    result.link_scale = 1.0;
    for (int round = 0; round < 2; ++round) {
      problem->Build(result.link_scale);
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
  result.gyro_bias = problem->bias();
  result.time_offset = shift;
  result.gyro_noise = options.gyro_noise;
  result.links = problem->links();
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
  const Eigen::Index g = options.estimate_time_offset ? 4 : 3;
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
  result.gyro_bias_covariance = C_gg.topLeftCorner(3, 3);
  if (options.estimate_time_offset) {
    result.time_offset_stddev = std::sqrt(C_gg(3, 3));
  }
  result.covariance_seconds = Seconds(covariance_start);
  return result;
}

}  // namespace fieldcal
