// One sensor calibrated by its own norm alone: what it determines without
// the other sensor (the pipeline's fallback where the dot products
// contradict a sensor's norm, docs/DESIGN.md §3).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/refinement.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct OwnNormFit {
  /// K upper triangular with a positive diagonal (the sensor's own frame)
  /// and b.
  SensorCalibration sensor;
  /// Of (K00 K01 K02 K11 K12 K22 b0 b1 b2).
  Eigen::Matrix<double, 9, 9> covariance;
  double sigma = 0.0;  ///< the raw noise, estimated (robust spread)
  Samples3 kept;       ///< the readings fitted
  double norm = 1.0;
  RefinementOptions options;

  /// The norm pull (diagnosis.h) of `other` against this fit: the increase
  /// of the robust loss of their normalised norm residuals, each less its
  /// second-order offset (the joint's residual), over this fit's on the same
  /// readings at the same noise. Unlike NormPullReference's algebraic
  /// ellipsoid this reference shares the joint's bias correction, so it
  /// stays a chi-square on 9 degrees of freedom at any N sigma².
  NormPull PullOf(const SensorCalibration& other) const;
};

/// (K00 K01 K02 K11 K12 K22 b0 b1 b2) of R and b, R the upper-triangular
/// factor of K = Q R with a positive diagonal: the norm depends on K only
/// through K^T K, which R keeps. The layout of OwnNormFit::covariance.
Eigen::Matrix<double, 9, 1> OwnNormParameters(const SensorCalibration& s);

/// Fits the joint's norm residual, |K (u - b)| = norm with the second-order
/// offset, over the columns of `raw` flagged in `used` (empty: all), from
/// the sensor's ellipsoid fit, with options' loss, the raw noise estimated.
/// Degenerate where fewer than 18 readings are used or their directions do
/// not determine the nine parameters; FitFailed if the solve fails.
StatusOr<OwnNormFit> FitOwnNorm(const Samples3& raw,
                                const std::vector<bool>& used, double norm,
                                const RefinementOptions& options);

}  // namespace fieldcal
