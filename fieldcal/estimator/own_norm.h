// One sensor calibrated by its own norm alone: what it determines without
// the other sensor (the pipeline's fallback where the dot products
// contradict a sensor's norm, docs/DESIGN.md §3).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/refinement.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct OwnNormFit {
  /// K upper triangular with a positive diagonal (the sensor's own frame)
  /// and b.
  SensorCalibration sensor;
  /// Of (K00 K01 K02 K11 K12 K22 b0 b1 b2).
  Eigen::Matrix<double, 9, 9> covariance;
  double sigma = 0.0;  ///< the norm residuals' robust spread, output units
};

/// Fits |K (u - b)| = norm over the columns of `raw` flagged in `used`
/// (empty: all), from the sensor's ellipsoid fit, with options' loss at its
/// scale in sigmas of the residuals' robust spread, which is estimated.
/// Degenerate where fewer than 18 readings are used or their directions do
/// not determine the nine parameters; FitFailed if the solve fails.
StatusOr<OwnNormFit> FitOwnNorm(const Samples3& raw,
                                const std::vector<bool>& used, double norm,
                                const RefinementOptions& options);

}  // namespace fieldcal
