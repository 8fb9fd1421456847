// The sample pairs every estimator takes: what makes them usable, and
// picking columns out of them.
#pragma once

#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/recording.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

/// Fewest sample pairs any estimator accepts.
constexpr int kMinSamples = 12;

/// Refuses data that cannot determine a calibration (too few samples,
/// non-finite values, planar motion), saying what motion is missing.
Status CheckSamples(const Samples3& mag, const Samples3& acc);

/// The rule for the per-sample flag vectors the estimators take (which
/// readings are used): each empty (all) or one flag per sample, else
/// InvalidInput.
Status CheckSampleFlags(int num_samples, const std::vector<bool>& mag_used,
                        const std::vector<bool>& acc_used);

/// The columns of `samples` whose flag is true (one flag per column: CHECK).
Samples3 FlaggedColumns(const Samples3& samples,
                        const std::vector<bool>& flags);

/// A stream of readings at `time` (increasing, not empty) interpolated
/// linearly at t; before the first or after the last reading, that reading.
Eigen::Vector3d InterpolateReading(const Eigen::VectorXd& time,
                                   const Samples3& readings, double t);

/// Whether the pairs have times and the inertial stream (the accelerometer
/// at its own rate) has times too: what ShiftInertial needs.
bool HasInertialTimes(const Recording& recording);

/// The inertial stream's stamps (the accelerometer's and the gyroscope's)
/// shifted by `shift` seconds and the pairs' accelerometer readings
/// interpolated from it again at the pairs' times (a pair within `shift`
/// of the stream's ends takes the end reading). Needs HasInertialTimes
/// (CHECK).
void ShiftInertial(double shift, Recording* recording);

}  // namespace fieldcal
