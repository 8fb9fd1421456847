#include "fieldcal/estimator/selection.h"

#include "fieldcal/estimator/robust.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace fieldcal {
namespace {

// Fewest samples a window needs for its spread to mean anything.
constexpr int kMinWindowSamples = 3;

// Inclusive sample range [first, last] of the window centred on each sample.
struct Windows {
  std::vector<int> first;
  std::vector<int> last;
};

Windows CentredWindows(int n, const Eigen::VectorXd& time,
                       const StaticDetectorOptions& options) {
  Windows w;
  w.first.resize(n);
  w.last.resize(n);
  if (time.size() == 0) {
    const int half = options.window_samples / 2;
    for (int i = 0; i < n; ++i) {
      w.first[i] = std::max(0, i - half);
      w.last[i] = std::min(n - 1, i + half);
    }
    return w;
  }
  const double half = 0.5 * options.window_seconds;
  int first = 0, last = 0;
  for (int i = 0; i < n; ++i) {
    while (time[i] - time[first] > half) ++first;
    last = std::max(last, i);
    while (last + 1 < n && time[last + 1] - time[i] <= half) ++last;
    w.first[i] = first;
    w.last[i] = last;
  }
  return w;
}

// Running sums over samples, so each window's mean costs O(1).
class PrefixSums {
 public:
  explicit PrefixSums(const Eigen::MatrixXd& rows)
      : sums_(rows.rows(), rows.cols() + 1) {
    sums_.col(0).setZero();
    for (int i = 0; i < rows.cols(); ++i) {
      sums_.col(i + 1) = sums_.col(i) + rows.col(i);
    }
  }
  /// Mean over samples [first, last], into `mean` (sized once by the
  /// caller, so that no window allocates).
  void Mean(int first, int last, Eigen::VectorXd* mean) const {
    *mean = (sums_.col(last + 1) - sums_.col(first)) / double(last - first + 1);
  }

 private:
  Eigen::MatrixXd sums_;
};

Status CheckOptions(const Samples3& acc, const Eigen::VectorXd& time,
                    const Samples3* gyro, const StaticDetectorOptions& o) {
  const int n = static_cast<int>(acc.cols());
  if (time.size() != 0 && time.size() != n) {
    return InvalidInput("static detection: " + std::to_string(time.size()) +
                        " times for " + std::to_string(n) + " samples");
  }
  if (gyro != nullptr && gyro->cols() != n) {
    return InvalidInput("static detection: the gyroscope has " +
                        std::to_string(gyro->cols()) +
                        " samples, the "
                        "accelerometer " +
                        std::to_string(n));
  }
  for (int i = 1; i < time.size(); ++i) {
    if (!(time[i] > time[i - 1])) {
      return InvalidInput(
          "static detection: sample times must be strictly "
          "increasing (sample " +
          std::to_string(i) + ")");
    }
  }
  if (!acc.allFinite() || (gyro != nullptr && !gyro->allFinite())) {
    return InvalidInput(
        "static detection: readings contain NaN or infinite "
        "values");
  }
  if (gyro != nullptr && gyro->cols() > 1 &&
      (gyro->colwise() - gyro->col(0)).cwiseAbs().maxCoeff() == 0.0) {
    return InvalidInput(
        "the gyroscope's readings never change: a dead or disconnected "
        "gyroscope cannot tell motion from stillness (leave it out)");
  }
  if (time.size() != 0 && !(o.window_seconds > 0)) {
    return InvalidInput("the static window must be positive (seconds)");
  }
  if (time.size() == 0 && o.window_samples < kMinWindowSamples) {
    return InvalidInput("the static window must hold at least " +
                        std::to_string(kMinWindowSamples) + " samples");
  }
  if (!(o.stddev_threshold > 0) || !(o.norm_threshold > 0) ||
      !(o.gyro_threshold > 0)) {
    return InvalidInput("static thresholds must be positive");
  }
  if (o.min_interval_samples < 1) {
    return InvalidInput("the shortest static interval must be >= 1 sample");
  }
  return Status::Ok();
}

// Per axis, the median of the readings flagged (zero where none is): a
// gyroscope's bias from the samples the accelerometer calls still.
Eigen::Vector3d StillMedian(const Samples3& readings,
                            const std::vector<bool>& flagged) {
  Eigen::Vector3d median = Eigen::Vector3d::Zero();
  std::vector<double> axis;
  for (int k = 0; k < 3; ++k) {
    axis.clear();
    for (Eigen::Index i = 0; i < readings.cols(); ++i) {
      if (flagged[i]) axis.push_back(readings(k, i));
    }
    if (axis.empty()) return median;
    median[k] = Median(Eigen::Map<const Eigen::VectorXd>(
        axis.data(), static_cast<Eigen::Index>(axis.size())));
  }
  return median;
}

}  // namespace

int StaticDetection::num_still() const {
  return static_cast<int>(std::count(still.begin(), still.end(), true));
}

std::vector<StaticInterval> IntervalsFromFlags(const std::vector<bool>& flags,
                                               int min_size) {
  std::vector<StaticInterval> intervals;
  const int n = static_cast<int>(flags.size());
  for (int i = 0; i < n;) {
    if (!flags[i]) {
      ++i;
      continue;
    }
    int end = i;
    while (end < n && flags[end]) ++end;
    if (end - i >= min_size) intervals.push_back({i, end});
    i = end;
  }
  return intervals;
}

StatusOr<StaticDetection> DetectStatic(const Samples3& acc,
                                       const Eigen::VectorXd& time,
                                       const Samples3* gyro,
                                       const StaticDetectorOptions& options) {
  if (Status s = CheckOptions(acc, time, gyro, options); !s.ok()) return s;
  const int n = static_cast<int>(acc.cols());
  StaticDetection out;
  out.still.assign(n, false);
  out.window_stddev = Eigen::VectorXd::Constant(n, NAN);
  out.norm_deviation = Eigen::VectorXd::Constant(n, NAN);
  if (n == 0) return out;

  // Window spread from running sums of the centred readings and their
  // squares (centring keeps the difference of sums accurate).
  const Eigen::Vector3d mean = acc.rowwise().mean();
  const Samples3 centred = acc.colwise() - mean;
  const PrefixSums first_moment(centred);
  const PrefixSums second_moment(centred.array().square().matrix());
  const Windows windows = CentredWindows(n, time, options);
  Eigen::VectorXd spread(n);  // raw units
  std::vector<bool> window_ok(n);
  Eigen::VectorXd m(acc.rows()), m2(acc.rows());
  for (int i = 0; i < n; ++i) {
    const int first = windows.first[i], last = windows.last[i];
    window_ok[i] = last - first + 1 >= kMinWindowSamples;
    first_moment.Mean(first, last, &m);
    second_moment.Mean(first, last, &m2);
    spread[i] = std::sqrt(std::max(0.0, m2.sum() - m.squaredNorm()));
  }
  const Eigen::VectorXd norms = acc.colwise().norm().transpose();

  // G_ref: the median norm of the low-spread samples, judged first against
  // the median norm of all.
  const double all_median = Median(norms);
  std::vector<double> quiet;
  for (int i = 0; i < n; ++i) {
    if (window_ok[i] && spread[i] < options.stddev_threshold * all_median) {
      quiet.push_back(norms[i]);
    }
  }
  out.reference_norm =
      quiet.empty()
          ? all_median
          : Median(Eigen::Map<const Eigen::VectorXd>(
                quiet.data(), static_cast<Eigen::Index>(quiet.size())));
  if (!(out.reference_norm > 0)) return out;  // all readings zero: none still

  std::vector<bool> still(n);
  for (int i = 0; i < n; ++i) {
    out.window_stddev[i] = spread[i] / out.reference_norm;
    out.norm_deviation[i] =
        std::abs(norms[i] - out.reference_norm) / out.reference_norm;
    still[i] = window_ok[i] &&
               out.window_stddev[i] < options.stddev_threshold &&
               out.norm_deviation[i] < options.norm_threshold;
  }
  if (gyro != nullptr) {
    const Eigen::Vector3d bias = StillMedian(*gyro, still);
    const PrefixSums rate(
        (gyro->colwise() - bias).colwise().norm().eval());
    Eigen::VectorXd mean_rate(1);
    for (int i = 0; i < n; ++i) {
      rate.Mean(windows.first[i], windows.last[i], &mean_rate);
      still[i] = still[i] && mean_rate[0] < options.gyro_threshold;
    }
  }
  out.intervals = IntervalsFromFlags(still, options.min_interval_samples);
  for (const StaticInterval& interval : out.intervals) {
    for (int i = interval.begin; i < interval.end; ++i) out.still[i] = true;
  }
  return out;
}

int SaturationDetection::count() const {
  return static_cast<int>(std::count(saturated.begin(), saturated.end(), true));
}

SaturationDetection DetectSaturation(const Samples3& raw,
                                     const SaturationOptions& options) {
  SaturationDetection out;
  const int n = static_cast<int>(raw.cols());
  out.saturated.assign(n, false);
  if (n == 0) return out;
  for (int axis = 0; axis < 3; ++axis) {
    const double high = raw.row(axis).maxCoeff();
    const double low = raw.row(axis).minCoeff();
    const double tolerance = options.tolerance * (high - low);
    const auto at_high = [&](int i) { return raw(axis, i) >= high - tolerance; };
    const auto at_low = [&](int i) { return raw(axis, i) <= low + tolerance; };
    int num_high = 0, num_low = 0;
    for (int i = 0; i < n; ++i) {
      num_high += at_high(i);
      num_low += at_low(i);
    }
    // A constant axis is not clipped (the fit says what is wrong with it).
    const bool clipped_high = num_high >= options.min_repeats && low < high;
    const bool clipped_low = num_low >= options.min_repeats && low < high;
    if (!clipped_high && !clipped_low) continue;
    for (int i = 0; i < n; ++i) {
      const bool clipped = (clipped_high && at_high(i)) || (clipped_low && at_low(i));
      out.per_axis[axis] += clipped;
      if (clipped) out.saturated[i] = true;
    }
  }
  return out;
}

std::vector<bool> FlagsAtTimes(const std::vector<bool>& flags,
                               const Eigen::VectorXd& source_time,
                               const Eigen::VectorXd& time) {
  CHECK_EQ(flags.size(), size_t(source_time.size()));
  CHECK_GT(source_time.size(), 0);
  const double* begin = source_time.data();
  const double* end = begin + source_time.size();
  std::vector<bool> out(time.size());
  for (int k = 0; k < time.size(); ++k) {
    const int after =
        static_cast<int>(std::upper_bound(begin, end, time[k]) - begin);
    if (after == 0) {
      out[k] = flags.front();
    } else if (after == source_time.size()) {
      out[k] = flags.back();
    } else {
      // As in linear interpolation: the later sample has weight zero when
      // the time falls exactly on the earlier one.
      out[k] = flags[after - 1] ||
               (time[k] > source_time[after - 1] && flags[after]);
    }
  }
  return out;
}

int SelectedSamples::num_acc_used() const {
  return static_cast<int>(std::count(acc_used.begin(), acc_used.end(), true));
}

SelectedSamples SelectSamples(const Samples3& mag, const Samples3& acc,
                              const std::vector<bool>& keep,
                              const std::vector<bool>& acc_used,
                              const std::vector<StaticInterval>& intervals,
                              bool average_intervals) {
  const int n = static_cast<int>(mag.cols());
  CHECK_EQ(acc.cols(), n);
  CHECK_EQ(keep.size(), size_t(n));
  CHECK_EQ(acc_used.size(), size_t(n));
  // Interval of each sample, -1 outside; intervals are disjoint.
  std::vector<int> interval_of(n, -1);
  if (average_intervals) {
    for (size_t k = 0; k < intervals.size(); ++k) {
      CHECK(intervals[k].begin >= 0 && intervals[k].end <= n);
      for (int i = intervals[k].begin; i < intervals[k].end; ++i) {
        interval_of[i] = static_cast<int>(k);
      }
    }
  }
  // Last kept, used sample of each interval: where its pose is complete.
  std::vector<int> last_of(intervals.size(), -1);
  for (int i = 0; i < n; ++i) {
    if (interval_of[i] >= 0 && keep[i] && acc_used[i])
      last_of[interval_of[i]] = i;
  }
  std::vector<Eigen::Vector3d> mag_columns, acc_columns;
  SelectedSamples out;
  const auto emit = [&](const Eigen::Vector3d& m, const Eigen::Vector3d& a,
                        bool used, int source) {
    mag_columns.push_back(m);
    acc_columns.push_back(a);
    out.acc_used.push_back(used);
    out.source.push_back(source);
  };
  Eigen::Vector3d mag_sum = Eigen::Vector3d::Zero();
  Eigen::Vector3d acc_sum = Eigen::Vector3d::Zero();
  int count = 0, first = -1;
  for (int i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    const int k = interval_of[i];
    if (k < 0 || !acc_used[i]) {
      emit(mag.col(i), acc.col(i), acc_used[i], i);
      continue;
    }
    if (count == 0) first = i;
    mag_sum += mag.col(i);
    acc_sum += acc.col(i);
    ++count;
    if (i == last_of[k]) {  // the pose is complete
      emit(mag_sum / count, acc_sum / count, true, first);
      mag_sum.setZero();
      acc_sum.setZero();
      count = 0;
    }
  }
  out.mag.resize(3, mag_columns.size());
  out.acc.resize(3, acc_columns.size());
  for (size_t c = 0; c < mag_columns.size(); ++c) {
    out.mag.col(c) = mag_columns[c];
    out.acc.col(c) = acc_columns[c];
  }
  return out;
}

ResidualRms ComputeResidualRms(const SelectedSamples& samples,
                               const Calibration& calibration) {
  ResidualRms rms = ComputeResidualRms(samples.mag, samples.acc, calibration);
  if (samples.num_acc_used() == 0) return rms;
  const ResidualRms used = ComputeResidualRms(
      FlaggedColumns(samples.mag, samples.acc_used),
      FlaggedColumns(samples.acc, samples.acc_used), calibration);
  rms.gravity_norm = used.gravity_norm;
  rms.angle_deg = used.angle_deg;
  return rms;
}

}  // namespace fieldcal
