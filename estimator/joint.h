// The joint estimator (DESIGN.md §3): all 22 parameters refined together on
// the Sampson-normalised field-norm, gravity-norm and dot-product residuals,
// with a robust loss, estimated noise levels and the covariance.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "estimator/calibration.h"
#include "estimator/covariance.h"
#include "estimator/robust.h"
#include "estimator/status.h"

namespace fieldcal {


/// Gaussian prior on named free parameters (names as in Uncertainty).
struct ParameterPrior {
  std::vector<std::string> names;
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};

struct JointOptions {
  /// Robust loss on each normalised residual.
  LossType loss = LossType::kHuber;
  /// Where the loss starts to down-weight, in units of the normalised
  /// residual (3: three sigma).
  double loss_scale = 3.0;
  /// Raw-noise stddev per axis in raw units; 0 (default): estimated.
  double mag_noise = 0.0;
  double acc_noise = 0.0;
  /// Re-solves for the noise estimate before giving up on its settling.
  int max_noise_iterations = 8;
  /// Relative change of the noise estimate counted as settled.
  double noise_tolerance = 1e-2;
  int max_iterations = 100;  ///< Levenberg-Marquardt iterations per solve
  int num_threads = 1;       ///< threads for evaluation and covariance
  bool compute_covariance = true;
  /// Per sample: whether its accelerometer reading is used (false for
  /// samples in motion: no gravity-norm or dot-product residual). Empty: all.
  std::vector<bool> acc_used;
  /// Per sample: whether its magnetometer reading is used (false for
  /// disturbed samples: no field-norm or dot-product residual). Empty: all.
  std::vector<bool> mag_used;
  /// Optional prior, added as residuals to the same problem; its names must
  /// be free parameters of the initial calibration's gauge and models.
  std::optional<ParameterPrior> prior;
};

struct JointResult {
  Calibration calibration;
  double mag_noise = 0.0;  ///< used (given or estimated), raw units
  double acc_noise = 0.0;
  bool noise_estimated = false;
  /// Covariance of the free parameters, to second order
  /// (SecondOrderUncertainty); empty names when not computed.
  Uncertainty uncertainty;
  std::vector<int> rejected;  ///< samples the loss treated as outliers
  /// Ceres' cost at the solution with the final weights: half the sum of
  /// the robust loss of the normalised residuals, the prior's included.
  double cost = 0.0;
  /// Normalised residuals the fit used (observations; the prior's are not
  /// counted).
  int residuals = 0;
  int iterations = 0;         ///< LM iterations over all solves
  int solves = 0;             ///< solves (one per noise re-estimate)
  double solve_seconds = 0.0;
  double covariance_seconds = 0.0;
};

/// Refines `initial` (e.g. the two-step result, any gauge) in
/// initial.gauge.
StatusOr<JointResult> CalibrateJoint(const Samples3& mag, const Samples3& acc,
                                     const Calibration& initial,
                                     const JointOptions& options);

}  // namespace fieldcal
