// The joint estimator (docs/DESIGN.md §3): all free parameters (22 with full
// models) refined together on the Sampson-normalised field-norm,
// gravity-norm and dot-product residuals, with a robust loss, estimated noise
// levels and the covariance.
#pragma once

#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/refinement.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/estimator/survey.h"

namespace fieldcal {

/// Gaussian prior on named free parameters (names as in Uncertainty).
struct ParameterPrior {
  std::vector<std::string> names;
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};

struct JointOptions : RefinementOptions {
  /// Relative change of the noise estimate counted as settled.
  double noise_tolerance = 1e-2;
  /// Optional prior, added as residuals to the same problem; its names must
  /// be free parameters of the initial calibration's gauge and models.
  std::optional<ParameterPrior> prior;
  /// Survey shots: per sample its group (-1: none; empty: no groups), each
  /// group of two or more used shots adding a GroupResidual (survey.h),
  /// weighted by the noise levels of the solve.
  std::vector<int> group;
  int num_groups = 0;
  SurveyOptions survey;
  /// Widen the covariance for the residuals' correlation from sample to
  /// sample (ResidualMisfit::correlation), not only for their spread. Off
  /// in the model choice, which judges what the attitudes determine at the
  /// noise level (docs/DESIGN.md §3, "Misfit").
  bool widen_for_correlation = true;
};

/// How far each residual family spreads beyond the noise model.
struct ResidualMisfit {
  /// Per family (field norm, gravity norm, dot product: ResidualFamily) the
  /// RMS of its used normalised residuals (a robust loss: the MAD's sigma),
  /// corrected for the parameters fitted to it: 1 where the noise model
  /// holds; NaN for a family with no residual.
  std::array<double, 3> spread{NAN, NAN, NAN};
  /// Per family, how many samples' residuals count as one independent
  /// residual (the integrated autocorrelation time over consecutive
  /// samples, docs/DESIGN.md §3 "Misfit"): 1 where the lag-one correlation
  /// is within chance; above 1 where the residuals follow a motion that
  /// moves slowly from sample to sample, as a hand's acceleration does.
  std::array<double, 3> correlation{1.0, 1.0, 1.0};
  /// The same of survey groups' residuals: the square root of their sum of
  /// squares per degree of freedom (JointResult::group_misfit); NaN
  /// without groups.
  double group_spread = NAN;
  /// Whether some family's spread (or the groups') exceeds 1 by more than
  /// chance allows (its square beyond 1 + 3 sqrt(2 / n), n its residuals or
  /// degrees of freedom) or its correlation is above 1, and the covariance
  /// was widened for it.
  bool covariance_widened = false;
};

struct JointResult : RefinementResult {
  /// Ceres' cost at the solution with the final weights: half the sum of
  /// the robust loss of the normalised residuals, the prior's included.
  double cost = 0.0;
  /// Normalised residuals the fit used (observations; the prior's are not
  /// counted).
  int residuals = 0;
  /// The residuals' spread against the noise model. Where it is
  /// significant, the covariance is that of the estimate under the measured
  /// spread (SandwichCovariance): the noise levels estimated from the norms
  /// do not make the dot products, and the rotation between the sensors
  /// that they determine, more certain than their scatter allows.
  ResidualMisfit misfit;
  /// The group residuals' sum of squares per degree of freedom (2 (n - 1)
  /// per group); NaN without groups.
  double group_misfit = NAN;
  /// With SurveyOptions::estimate_axis and groups: the pointing axis's tilt
  /// (radians) and its covariance, the calibration's marginalised over it.
  Eigen::Vector2d axis_tilt{NAN, NAN};
  Eigen::Matrix2d axis_tilt_covariance = Eigen::Matrix2d::Constant(NAN);
};

/// Refines `initial` (e.g. the two-step result, any gauge) in
/// initial.gauge.
StatusOr<JointResult> CalibrateJoint(const Samples3& mag, const Samples3& acc,
                                     const Calibration& initial,
                                     const JointOptions& options);

}  // namespace fieldcal
