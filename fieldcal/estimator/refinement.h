// What the two refining estimators, the joint (joint.h) and the
// latent-attitude ML (ml.h), share: their options and the shape of their
// result. Each adds only its own fields.
#pragma once

#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct RefinementOptions {
  /// Robust loss on each normalised residual (joint) or on each sensor's
  /// residual 3-vector (ML).
  LossType loss = LossType::kHuber;
  /// Where the loss starts to down-weight, in sigmas of the normalised
  /// residual (3: three sigma).
  double loss_scale = 3.0;
  /// Raw-noise stddev per axis in raw units; 0 (default): estimated.
  double mag_noise = 0.0;
  double acc_noise = 0.0;
  /// Solves for the noise estimate (and the ML's outlier choice) to settle
  /// before stopping with the last.
  int max_noise_iterations = 8;
  int max_iterations = 100;  ///< Levenberg-Marquardt iterations per solve
  /// Threads for the work outside the solve; the result is the same on any
  /// number.
  int num_threads = 1;
  bool compute_covariance = true;
  /// Remove the estimate's O(sigma²) bias (docs/DESIGN.md §3, §4): the joint
  /// fits its residuals less their second-order offsets, the ML subtracts
  /// its first-order incidental-parameter bias. false: the uncorrected
  /// estimators, for comparison.
  bool correct_bias = true;
  /// Per sample: whether its magnetometer reading is used (false for a
  /// disturbed sample). Empty: all.
  std::vector<bool> mag_used;
  /// Per sample: whether its accelerometer reading is used (false for a
  /// sample in motion). Empty: all.
  std::vector<bool> acc_used;

  /// InvalidInput for a value out of range or a use vector that does not
  /// flag each of `num_samples` samples.
  Status Check(int num_samples) const;
};

struct RefinementResult {
  Calibration calibration;
  double mag_noise = 0.0;  ///< used (given or estimated), raw units
  double acc_noise = 0.0;
  bool noise_estimated = false;
  /// Covariance of the free parameters, to second order
  /// (SecondOrderUncertainty); empty names when not computed.
  Uncertainty uncertainty;
  std::vector<int> rejected;  ///< samples the loss treated as outliers
  int iterations = 0;         ///< LM iterations over all solves
  int solves = 0;             ///< one per noise re-estimate or outlier choice
  double solve_seconds = 0.0;
  double covariance_seconds = 0.0;
};

}  // namespace fieldcal
