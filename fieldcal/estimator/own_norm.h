// One sensor calibrated by its own norm alone: what it determines without
// the other sensor (the pipeline's fallback where the dot products
// contradict a sensor's norm, docs/DESIGN.md §3), and the norm pull that
// measures how far a calibration is from it.
#pragma once

#include <cmath>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/refinement.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

/// Whether the other sensor (through the dot products) pulls a sensor's
/// calibration away from what its own norm says: the increase of its
/// relative norm residuals' sum of squares over the sensor's own fit on the
/// same readings, in units of that fit's residual variance. With the model
/// right it is at most a chi-square on the 9 parameters of the sensor's
/// shape and bias; `significant` above its 0.1 % point.
/// The 0.1 % point of a chi-square on 9 degrees of freedom.
constexpr double kNormPullThreshold = 27.88;

struct NormPull {
  double statistic = NAN;  ///< NaN: not measured (too few readings, no fit)
  int dof = 9;
  bool significant = false;
};

/// A sensor's own ellipsoid fit on the columns of `raw` flagged used
/// (empty: all): an algebraic reference for NormPull, fitted once for any
/// number of calibrations of those readings. Cheap, but the ellipsoid fit's
/// O(sigma²) bias, which the joint corrects, grows the statistic with
/// N sigma²: differences between calibrations are right at any N, a single
/// pull only where it is within chance and not negative.
class NormPullReference {
 public:
  NormPullReference(const Samples3& raw, const std::vector<bool>& used,
                    double norm);
  NormPull Of(const SensorCalibration& sensor) const;

 private:
  // Relative norm residuals' sum of squares.
  double SumOfSquares(const SensorCalibration& sensor) const;

  Samples3 kept_;
  double norm_;
  double own_ = NAN;       ///< of the ellipsoid fit
  double variance_ = NAN;  ///< its residual variance; NaN: no fit
};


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

  /// The norm pull of `other` against this fit: the increase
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

/// The norm pull of `sensor` on the columns of `raw` flagged used: against
/// the ellipsoid fit (NormPullReference) where that is within chance and
/// not negative, else against FitOwnNorm's with `options` (a negative pull
/// shows the ellipsoid far from the norm residuals' minimum: over part of
/// the sphere, with disturbed readings). `own` (may be null) carries that
/// fit between pulls on the same readings, norm and options: one it holds
/// is used, one made is put in it. Where the own fit fails the ellipsoid's
/// pull is kept.
NormPull MeasureNormPull(const Samples3& raw, const std::vector<bool>& used,
                         const SensorCalibration& sensor, double norm,
                         const RefinementOptions& options,
                         std::optional<OwnNormFit>* own = nullptr);

}  // namespace fieldcal
