// Which samples a fit should trust (docs/DESIGN.md §6): static intervals found
// from the accelerometer (and a gyroscope when there is one), and clipped
// (saturated) readings.
//
// At rest the accelerometer measures only gravity, so the gravity-norm and
// dot-product residuals are valid only there; the field norm holds whatever
// the motion. A sample i is still when, over a window centred on it,
//
//   sqrt(trace(cov(a_j)))  < stddev_threshold * G_ref     (little change)
//   | |a_i| - G_ref |      < norm_threshold * G_ref       (no steady push)
//   mean_j |w_j - b_w|     < gyro_threshold               (no rotation)
//
// with G_ref the median raw accelerometer norm of the low-variance samples,
// so the thresholds are fractions of gravity whatever the raw units, and
// b_w the gyroscope's bias, its median reading (per axis) over the samples
// the first two tests call still: a phone's raw rate is off by up to
// 0.1 rad/s (the bundled Nexus 5's by 0.075), as much as the threshold.
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct StaticDetectorOptions {
  /// Window length in seconds, used when sample times are given. Default
  /// 0.1 s, with a loose spread threshold: a quasi-static test that keeps
  /// the slow turning points of hand-held calibration motion and drops the
  /// swings (hand-held recordings measured here have no 0.5 s still at
  /// 0.02 g). For deliberate static poses use 0.5 s and 0.02.
  double window_seconds = 0.1;
  /// Window length in samples, used without times. Default 11.
  int window_samples = 11;
  /// Largest spread of the accelerometer over the window (root of the trace
  /// of its covariance), as a fraction of G_ref. Default 0.1 (1 m/s^2).
  double stddev_threshold = 0.1;
  /// Largest | |a_i| - G_ref |, as a fraction of G_ref. Default 0.05: tight
  /// enough to drop much hand-held motion (on the Nexus 5 recording d1, 0.1
  /// let through enough to pull an accelerometer scale 8 sigma off), loose
  /// enough for a factory-calibrated accelerometer. The raw norm of an
  /// uncalibrated one varies with attitude by its scale and bias errors:
  /// the pipeline then judges again through its first fit
  /// (SelectionOptions::acc_calibration).
  double norm_threshold = 0.05;
  /// Largest mean angular-rate magnitude over the window, less the
  /// gyroscope's bias, gyroscope units
  /// (rad/s for SI data). Default 0.1 rad/s (about 6 deg/s). Used only when
  /// a gyroscope is given.
  double gyro_threshold = 0.1;
  /// Runs of still samples shorter than this are counted as moving.
  /// Default 5.
  int min_interval_samples = 5;
};

/// Samples [begin, end) of one still interval.
struct StaticInterval {
  int begin = 0;
  int end = 0;
  int size() const { return end - begin; }
};

struct StaticDetection {
  std::vector<bool> still;  ///< per sample
  std::vector<StaticInterval> intervals;
  double reference_norm = 0.0;  ///< G_ref, raw accelerometer units
  /// Per sample: the window spread and norm deviation, relative to G_ref.
  Eigen::VectorXd window_stddev;
  Eigen::VectorXd norm_deviation;
  int num_still() const;
};

/// Detects still samples. `time` (seconds, strictly increasing) may be
/// empty, then the window is counted in samples; `gyro` may be null, else
/// 3 x N like `acc`. Returns InvalidInput for bad options, sizes or times.
StatusOr<StaticDetection> DetectStatic(const Samples3& acc,
                                       const Eigen::VectorXd& time,
                                       const Samples3* gyro,
                                       const StaticDetectorOptions& options);

/// Maximal runs of true flags at least `min_size` long.
std::vector<StaticInterval> IntervalsFromFlags(const std::vector<bool>& flags,
                                               int min_size);

struct SaturationOptions {
  /// An axis is clipped at its largest (smallest) value when that value, to
  /// within `tolerance` of the axis' range, occurs at least this often.
  /// Default 5: an unclipped continuous reading repeats its extreme rarely.
  int min_repeats = 5;
  /// Relative to the axis' range (max - min). Default 0: exact repeats.
  double tolerance = 0.0;
};

struct SaturationDetection {
  std::vector<bool> saturated;    ///< per sample: some axis at a clip value
  std::array<int, 3> per_axis{};  ///< samples clipped on each axis
  int count() const;
};

/// Readings stuck at a repeated extreme value on some axis.
SaturationDetection DetectSaturation(const Samples3& raw,
                                     const SaturationOptions& options);

/// Flags of a stream sampled at `source_time` carried to `time` (both
/// increasing): true where a source sample used by linear interpolation at
/// that time (the one before and the one after) is flagged. Times outside the
/// source span take the nearest end.
std::vector<bool> FlagsAtTimes(const std::vector<bool>& flags,
                               const Eigen::VectorXd& source_time,
                               const Eigen::VectorXd& time);

/// The columns of a fit, taken from a recording.
struct SelectedSamples {
  Samples3 mag;
  Samples3 acc;
  /// Per column: its gravity-norm and dot-product residuals count
  /// (JointOptions::acc_used).
  std::vector<bool> acc_used;
  /// Per column: the recording sample it comes from (for an averaged pose,
  /// the first sample of its interval).
  std::vector<int> source;
  int num_acc_used() const;
};

/// Per recording sample: `keep` (false: left out of the fit altogether) and
/// `acc_used`. With `average_intervals`, the kept acc_used samples of each
/// interval become one column, the mean of their readings (a pose with less
/// noise); the others stay as they are. Without, the intervals are unused.
SelectedSamples SelectSamples(const Samples3& mag, const Samples3& acc,
                              const std::vector<bool>& keep,
                              const std::vector<bool>& acc_used,
                              const std::vector<StaticInterval>& intervals,
                              bool average_intervals);

/// ComputeResidualRms with the field norm over every column and the gravity
/// norm and angle over the acc_used ones.
ResidualRms ComputeResidualRms(const SelectedSamples& samples,
                               const Calibration& calibration);

}  // namespace fieldcal
