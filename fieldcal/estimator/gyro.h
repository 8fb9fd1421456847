// The gyroscope-aided estimator (docs/DESIGN.md §4, "With the gyroscope"):
// the latent-attitude
// model of ml.h with one attitude per sample, consecutive attitudes tied by
// the rotation the gyroscope measures between them,
//
//   r_i = Log(dR_i(b_g)^T R_{i-1}^T R_i) / sigma_i,
//   dR_i(b_g) = prod_k Exp((w_k - b_g) dt_k),  sigma_i^2 = s_g^2 sum_k dt_k^2,
//
// (with the gyroscope's time offset, GyroOptions::estimate_time_offset),
// over the gyroscope readings w_k between the samples' times, each held for
// dt_k (R: sensor -> world, so R(t + dt) = R(t) Exp(w dt); s_g the readings'
// white noise per axis, b_g the gyroscope's bias, estimated: constant, or
// one value per knot of a random walk, GyroOptions::bias_walk). The
// magnetometer's residual enters on every sample it is used on, the
// accelerometer's on the still ones only (acc_used): there it reads
// gravity, elsewhere gravity plus a motion the model does not know. The
// attitudes of moving samples are then held by the gyroscope and the field,
// so a still pose's gravity direction reaches the magnetometer readings
// around it. The gyroscope is taken to share the accelerometer's chip: the
// fit runs in the gauge acc_upper, whose calibrated frame is the
// accelerometer's, and the gyroscope's axes are that frame's, or its
// matrix is estimated (GyroOptions::gyro_model).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/refinement.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

/// The gyroscope's readings between consecutive samples: those of interval
/// i (from sample i - 1 to sample i) are rate.col(k), each held for dt[k],
/// for k in [first[i], first[i + 1]); interval 0 is empty. An interval the
/// readings do not cover (a gap in the stream) is empty too.
struct GyroIntervals {
  std::vector<int> first;  ///< samples + 1 entries
  Samples3 rate;           ///< raw readings, rad/s
  Eigen::VectorXd dt;      ///< seconds
  int Size(int i) const { return first[i + 1] - first[i]; }
};

/// A gyroscope's readings at their own times.
struct GyroReadings {
  Eigen::VectorXd time;  ///< seconds, increasing
  Samples3 rate;         ///< raw, rad/s
  /// Per reading: at the limit of its range, so the rate is not known (empty:
  /// none; DetectSaturation).
  std::vector<bool> clipped;
};

/// Each gyroscope reading held from its time until the next reading's (the
/// sample-and-hold of simulate.h), cut at the sample times. A reading more
/// than five median reading periods before the next holds for one median
/// period: the rest is a gap. An interval with a gap or a `clipped` reading
/// (per reading; empty: none) is left empty. Times in seconds, both
/// increasing.
StatusOr<GyroIntervals> IntegrationIntervals(
    const Eigen::VectorXd& sample_time, const Eigen::VectorXd& gyro_time,
    const Samples3& gyro, const std::vector<bool>& clipped = {});

/// The white noise of a gyroscope's readings (rad/s per axis) from their
/// second differences, w_k+1 - 2 w_k + w_k-1, which have variance 6 s_g^2
/// for white noise and cancel a rate that changes linearly: per axis the
/// median absolute deviation's sigma, the largest of the three. The motion's
/// jerk adds to it (hand-held motion at 200 Hz: some 0.005 rad/s), so where
/// the motion is fast it bounds the noise from above. Where that median is
/// zero (quantised readings that mostly repeat) their RMS; Degenerate where
/// the readings never change.
StatusOr<double> GyroNoise(const Samples3& readings);

/// RefinementOptions as they apply here: loss, loss_scale, mag_used and
/// acc_used as for the ML (ml.h); mag_noise and acc_noise as given, else the
/// start's (InitialNoise); max_noise_iterations unused; correct_bias unused
/// (the attitudes of consecutive samples are not free of each other, and the
/// incidental-parameter bias the ML subtracts has no closed form here).
/// A consumer MEMS gyroscope's rate random walk is some 1e-5 to 1e-4 rad/s
/// per root second; the default takes the upper end, since a walk assumed
/// larger than the gyroscope's costs a little precision, and one assumed
/// smaller a covariance that is too small.
constexpr double kGyroBiasWalk = 1e-4;

struct GyroOptions : RefinementOptions {
  /// White noise of one gyroscope reading, rad/s per axis (GyroNoise).
  double gyro_noise = 0.0;
  /// Whether the time offset of the gyroscope's clock is estimated (else 0):
  /// phones' sensor clocks differ by milliseconds to tens of them, at
  /// hand-held rates degrees.
  bool estimate_time_offset = true;
  /// The bias's random walk, rad/s per root second (0: a constant bias).
  /// The bias is then one value per knot, knots one second apart (on
  /// recordings longer than 200 s, 200 knots evenly), the links of an
  /// interval using the knot of its midpoint, consecutive knots tied by
  /// b_k+1 - b_k ~ N(0, bias_walk^2 spacing).
  double bias_walk = kGyroBiasWalk;
  /// kBias: the readings less the bias are the rate in the accelerometer's
  /// frame. kFull: they are mapped to it by a matrix K_g, estimated (9
  /// parameters: the gyroscope's scales, non-orthogonality and the rotation
  /// from its axes to the accelerometer's), w = K_g (w_raw - b_g).
  SensorModel gyro_model = SensorModel::kBias;
};

/// RefinementResult, with the covariance of the calibration's free
/// parameters with the attitudes and the gyroscope bias eliminated.
struct GyroResult : RefinementResult {
  /// The bias averaged over the linked time (rad/s), and its covariance.
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Matrix3d gyro_bias_covariance = Eigen::Matrix3d::Zero();
  /// The bias at each knot (one, where it is constant), knot_spacing apart
  /// from the first sample's time, and the walk assumed (rad/s per root s).
  std::vector<Eigen::Vector3d> bias_track;
  double knot_spacing = 0.0;
  double bias_walk = 0.0;
  /// K_g (the identity where gyro_model is kBias) and the covariance of its
  /// entries, row by row (zero where not estimated).
  SensorModel gyro_model = SensorModel::kBias;
  Eigen::Matrix3d gyro_matrix = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 9, 9> gyro_matrix_covariance =
      Eigen::Matrix<double, 9, 9>::Zero();
  double gyro_noise = 0.0;  ///< s_g used, rad/s
  /// Seconds to add to the gyroscope's stamps to put them on the samples'
  /// clock (as --acc_time_offset does to the accelerometer's), and its one
  /// sigma (0 where it was not estimated).
  double time_offset = 0.0;
  double time_offset_stddev = 0.0;
  /// The factor the links' sigma was widened by: the root of their chi-square
  /// per residual where it exceeded 1 (a gyroscope the model describes
  /// less well than its noise: scale, misalignment, time offset), else 1.
  double link_scale = 1.0;
  int links = 0;  ///< intervals with a gyroscope link
  /// Gyroscope readings at the limit of their range (GyroReadings::clipped):
  /// their intervals have no link.
  int clipped_readings = 0;
  /// Set by the pipeline (Calibrate): the seconds the accelerometer's stamps
  /// were shifted by before this fit, as the first fit's clock offset said
  /// (it shares the gyroscope's chip and clock), or 0. Included in
  /// time_offset.
  double acc_shift = 0.0;
  /// Why the accelerometer was not paired again where the offset called for
  /// it (the second fit failed; this fit stands), else empty.
  std::string pairing_note;
  /// R (sensor -> world) per sample, in the frame of `calibration`.
  std::vector<Eigen::Quaterniond> attitudes;
};

/// Refines `initial` (in practice the joint solution; full models, moved to
/// acc_upper, or a restricted accelerometer, in its frame) with the
/// gyroscope; InvalidInput for a restricted magnetometer with a full
/// accelerometer (its frame is the magnetometer's).
/// `sample_time`: each sample's time (seconds). The attitudes start from
/// TRIAD at the still samples, carried by the gyroscope to the moving ones.
StatusOr<GyroResult> CalibrateGyroAided(const Samples3& mag, const Samples3& acc,
                                        const Eigen::VectorXd& sample_time,
                                        const GyroReadings& gyro,
                                        const Calibration& initial,
                                        const GyroOptions& options);

}  // namespace fieldcal
