#include "fieldcal/estimator/samples.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include <Eigen/Eigenvalues>

namespace fieldcal {
namespace {

// Stddev of the thinnest direction of the magnetometer readings relative to
// the widest under which the motion counts as planar.
constexpr double kPlanarRatio = 0.05;
// Spread relative to the mean reading under which the samples are all the
// same (rounding aside).
constexpr double kConstantRatio = 1e-12;

// Scatter of the centred readings: singular values tell whether the motion
// spanned three dimensions.
Eigen::Vector3d SpreadStddev(const Samples3& x) {
  const Eigen::Vector3d mean = x.rowwise().mean();
  const Samples3 centred = x.colwise() - mean;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(
      centred * centred.transpose() / double(x.cols()));
  return eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();  // ascending
}

}  // namespace

Status CheckSamples(const Samples3& mag, const Samples3& acc) {
  if (mag.cols() != acc.cols()) {
    return InvalidInput("magnetometer and accelerometer sample counts differ");
  }
  if (mag.cols() < kMinSamples) {
    return InvalidInput("too few samples: " + std::to_string(mag.cols()) +
                        " (at least " + std::to_string(kMinSamples) +
                        " needed; a few hundred over many attitudes is "
                        "better)");
  }
  if (!mag.allFinite() || !acc.allFinite()) {
    return InvalidInput("samples contain NaN or infinite values");
  }
  const Eigen::Vector3d spread = SpreadStddev(mag);
  if (!std::isfinite(spread[2])) {
    return InvalidInput("magnetometer readings too large to process (a value "
                        "near the limit of double precision): check the "
                        "samples' units and columns");
  }
  if (spread[2] <= kConstantRatio * mag.colwise().norm().mean()) {
    return Degenerate("the magnetometer samples are all the same: the board "
                      "did not move; rotate it through many attitudes");
  }
  if (!std::isfinite(SpreadStddev(acc)[2])) {
    return InvalidInput("accelerometer readings too large to process (a value "
                        "near the limit of double precision): check the "
                        "samples' units and columns");
  }
  if (spread[0] < kPlanarRatio * spread[2]) {
    std::ostringstream m;
    m << "the magnetometer readings lie in a plane (spread "
      << spread.transpose()
      << "): the board was rotated about one axis only; rotate it about "
         "the other axes too, so the readings cover an ellipsoid";
    return Degenerate(m.str());
  }
  return Status::Ok();
}

Status CheckSampleFlags(int num_samples, const std::vector<bool>& mag_used,
                        const std::vector<bool>& acc_used) {
  for (const std::vector<bool>* used : {&mag_used, &acc_used}) {
    if (!used->empty() && used->size() != size_t(num_samples)) {
      return InvalidInput("a sample-use vector must flag every sample");
    }
  }
  return Status::Ok();
}

Samples3 FlaggedColumns(const Samples3& samples,
                        const std::vector<bool>& flags) {
  CHECK_EQ(flags.size(), size_t(samples.cols()));
  Samples3 out(3, std::count(flags.begin(), flags.end(), true));
  int k = 0;
  for (int i = 0; i < samples.cols(); ++i) {
    if (flags[i]) out.col(k++) = samples.col(i);
  }
  return out;
}

Eigen::Vector3d InterpolateReading(const Eigen::VectorXd& time,
                                   const Samples3& readings, double t) {
  CHECK_GT(time.size(), 0);
  CHECK_EQ(time.size(), readings.cols());
  const Eigen::Index after =
      std::upper_bound(time.begin(), time.end(), t) - time.begin();
  if (after == 0) return readings.col(0);
  if (after == time.size()) return readings.col(after - 1);
  double offset = t - time[after - 1], span = time[after] - time[after - 1];
  if (!std::isfinite(span)) {  // two finite times that far apart: in halves
    offset = t / 2 - time[after - 1] / 2;
    span = time[after] / 2 - time[after - 1] / 2;
  }
  const double w = offset / span;
  return (1 - w) * readings.col(after - 1) + w * readings.col(after);
}

bool HasInertialTimes(const Recording& recording) {
  const InertialStream& inertial = recording.inertial;
  return recording.time.size() > 0 &&
         recording.time.size() == recording.acc.cols() &&
         inertial.time.size() > 0 &&
         inertial.time.size() == inertial.acc.cols();
}

void ShiftInertial(double shift, Recording* recording) {
  CHECK(HasInertialTimes(*recording));
  InertialStream& inertial = recording->inertial;
  inertial.time.array() += shift;
  for (Eigen::Index i = 0; i < recording->acc.cols(); ++i) {
    recording->acc.col(i) =
        InterpolateReading(inertial.time, inertial.acc, recording->time[i]);
  }
}

}  // namespace fieldcal
