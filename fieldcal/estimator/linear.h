// The linear two-step calibration (the seed paper's method, docs/DESIGN.md §2):
// an algebraic ellipsoid fit of the magnetometer, then the accelerometer from
// the constant projection of gravity on the calibrated field direction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/sample_ranges.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct TwoStepOptions {
  double field_norm = 1.0;    ///< H, output units of the magnetometer
  double gravity_norm = 1.0;  ///< G, output units of the accelerometer
  Gauge gauge = Gauge::kMagUpper;
};

/// Magnetometer from an ellipsoid fit: K upper triangular with positive
/// diagonal (the mag_upper gauge), |K (u - b)| = field_norm on the ellipsoid.
StatusOr<SensorCalibration> FitEllipsoid(const Samples3& mag,
                                         double field_norm);

/// Accelerometer (and the field-gravity angle) from the constant projection
/// w_i . K_a (u_a,i - b_a) = G cos(theta), w_i = unit(K_m (u_m,i - b_m)).
StatusOr<Calibration> FitProjection(const Samples3& mag, const Samples3& acc,
                                    const SensorCalibration& mag_calibration,
                                    const TwoStepOptions& options);

/// Both steps, the result in options.gauge.
StatusOr<Calibration> CalibrateTwoStep(const Samples3& mag,
                                       const Samples3& acc,
                                       const TwoStepOptions& options);

enum class RobustInit {
  kAuto,    ///< robust when the plain fit fails or a consensus fits far
            ///< better
  kAlways,
  kNever,
};
/// "auto", "always", "never"; false if unknown.
bool ParseRobustInit(const std::string& name, RobustInit* mode);

struct RobustTwoStepOptions {
  RobustInit mode = RobustInit::kAuto;
  int trials = 500;   ///< random 6-sample sphere fits
  uint64_t seed = 1;  ///< random subsets; same seed, same result
  /// Where the samples lie in the recording, to name the stretches that
  /// disagree when no consistent ellipsoid exists (empty: sample indices).
  SampleOrigin origin;
};

struct RobustTwoStep {
  Calibration calibration;
  /// Per sample: its magnetometer reading agrees with the consensus
  /// ellipsoid (all true when the plain fit was kept).
  std::vector<bool> mag_inlier;
  bool robust = false;  ///< whether the robust fit was used
  std::string reason;   ///< why (or why not)
};

/// The two-step started from a robust ellipsoid when the plain fit fails
/// (not an ellipsoid) or a consensus of the readings fits far better (a
/// magnet attached for part of the recording, a disturbed stretch): least
/// median of squares over random 6-sample sphere fits; the best sphere's
/// inliers (within 2.5 robust sigmas) get an ellipsoid fit, refitted twice on
/// the inliers of its field-norm error; under kAuto it replaces the plain fit
/// only when its median field-norm residual is under half the plain fit's.
/// The projection step uses the inliers only. Fails when no ellipsoid fits at least half the samples,
/// naming the stretches of readings outside the largest consensus.
/// acc_used (empty: all) flags the samples whose accelerometer reading the
/// projection step may use (still ones).
StatusOr<RobustTwoStep> CalibrateTwoStepRobust(
    const Samples3& mag, const Samples3& acc,
    const std::vector<bool>& acc_used, const TwoStepOptions& options,
    const RobustTwoStepOptions& robust);

}  // namespace fieldcal
