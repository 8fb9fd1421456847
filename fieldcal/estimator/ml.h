// The latent-attitude maximum-likelihood estimator (docs/DESIGN.md §4): one
// attitude per sample (or per static pose) and the free calibration
// parameters (22 with full sensor models) fitted to the raw readings
// (residuals/latent_attitude.h),
// the attitudes eliminated by a Schur solver. Its covariance is the
// Cramer-Rao bound (estimator/bound.h) at the estimate, which for this
// model is the Gauss-Newton covariance with the attitudes eliminated,
// carried to second order (SecondOrderUncertainty); the
// first-order bias of fitting an attitude per pose is subtracted from the
// estimate (RefinementOptions::correct_bias).
#pragma once

#include <array>
#include <vector>

#include <Eigen/Geometry>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

/// RefinementOptions as they apply here:
/// - loss: on each sensor's residual 3-vector of each sample. With a loss,
///   gross outliers are also left out of the fit: readings whose
///   Sampson-normalised field-norm or gravity-norm residual
///   (estimator/joint_cost.h) exceeds twice loss_scale, and both readings of
///   a sample whose dot-product residual alone does (which of the two is bad
///   cannot be told). They are judged at the initial calibration and again
///   after each solve, re-solving until the choice settles.
/// - loss_scale: where the loss starts to down-weight a reading: the RMS of
///   the sensor's three normalised residuals, in sigma (3: three sigma per
///   axis); for the outliers above and in `rejected`, in sigma of the one
///   residual.
/// - mag_used, acc_used: a sample with one reading left keeps the other: its
///   attitude is then determined up to the rotation about that reading's
///   vector, which no residual depends on, and the reading still carries its
///   sensor's ellipsoid (norm) information.
/// - mag_noise, acc_noise: 0 is estimated by variance components,
///   sigma^2 = sum |r|^2 / redundancy, re-solving until stable.
/// - num_threads: for the work on every pose outside the solve (the
///   attitudes' start, the noise estimates, the covariance and bias); the
///   solve itself runs on one (its result would otherwise change in the last
///   digits from run to run).
struct MlOptions : RefinementOptions {
  /// Relative change of the noise estimate counted as settled.
  double noise_tolerance = 1e-3;
  /// Static pose of each sample (not owned; null: one attitude per sample).
  /// Samples with the same index share one attitude.
  const std::vector<int>* pose = nullptr;
};

/// RefinementResult, where the covariance is that of the free calibration
/// parameters with the attitudes eliminated, from the samples the loss kept,
/// and `rejected` lists the samples with a normalised residual of an allowed
/// reading beyond loss_scale at the estimate (as the joint estimator reports
/// them); those beyond twice it were left out.
struct MlResult : RefinementResult {
  /// R (sensor -> world) per pose, or per sample without poses, in the
  /// frame of `calibration`. Entries of unused pose indices are identity.
  std::vector<Eigen::Quaterniond> attitudes;
  /// Per sensor (magnetometer, accelerometer), how many samples' residuals
  /// count as one: CorrelationTime of its readings' residuals at the
  /// estimate, the largest over the three axes. The covariance is that of
  /// noise levels larger by its square root (docs/DESIGN.md §4); 1 for
  /// independent attitudes.
  std::array<double, 2> correlation{1.0, 1.0};
};

/// InvalidInput unless `initial` can start a latent-attitude fit: invertible
/// matrices, and full models in a rotation gauge or restricted models in
/// the frame they fix.
Status CheckLatentStart(const Calibration& initial);
/// `initial` in the form its gauge (full models: moved there, in case it is
/// not) or its restricted models (already in their frame, as the estimators
/// return it) fix.
Calibration LatentStart(const Calibration& initial);

/// Refines `initial` (in practice the joint solution) with attitudes
/// initialised by TRIAD from it. Its gauge and sensor models are kept: full
/// models in any rotation gauge, or restricted models in the frame they fix
/// (held blocks stay at their values).
StatusOr<MlResult> CalibrateMl(const Samples3& mag, const Samples3& acc,
                               const Calibration& initial,
                               const MlOptions& options);

}  // namespace fieldcal
