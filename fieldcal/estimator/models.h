// Restricted sensor models (calibrate what the data can determine): the
// starting point of the joint estimator when one sensor's matrix, or all of
// its parameters, are held or limited.
#pragma once

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

/// "full/bias": a pair's name in summaries.
std::string ModelPairName(SensorModel mag_model, SensorModel acc_model);

struct ModelOptions {
  SensorModel mag_model = SensorModel::kFull;
  SensorModel acc_model = SensorModel::kFull;
  /// An existing calibration of a restricted sensor (factory, last
  /// month's): the value held by `bias` (K) and `fixed` (K and b), the start
  /// (projected on the model) otherwise; ignored for a full model, whose
  /// frame would not match (CalibrationOptions::Check refuses one with a
  /// full model the model choice does not replace). Without one, `bias` and
  /// `fixed` hold K = I: the
  /// raw readings are then taken to be in output units.
  std::optional<SensorCalibration> mag_given;
  std::optional<SensorCalibration> acc_given;
  /// Gauge when both models are full.
  Gauge gauge = Gauge::kMagUpper;
};

/// The two-step solution (any gauge) moved into the frame the models fix:
/// the restricted sensor's matrix replaced by its projection on the model
/// (or the given value) and the other matrix rotated with it. Refuses a held
/// K = I whose readings are far from the output norm (wrong units), judged
/// by the median norm of the readings flagged used (`mag_used`, `acc_used`;
/// empty: all), so motion does not count.
StatusOr<Calibration> InitializeModels(const Calibration& two_step,
                                       const Samples3& mag, const Samples3& acc,
                                       const std::vector<bool>& mag_used,
                                       const std::vector<bool>& acc_used,
                                       const ModelOptions& options);

/// The models ChooseModels tries for a sensor, richest first. `symmetric`
/// paired with `full` is the full pair in another gauge and is skipped;
/// paired with a restricted model (or `symmetric`) it is the sensor's whole
/// shape with no rotation between the two sensors' frames: the pair that
/// holds the alignment where the dot products cannot determine it.
constexpr SensorModel kModelLadder[] = {
    SensorModel::kFull,   SensorModel::kSymmetric, SensorModel::kDiagonal,
    SensorModel::kSphere, SensorModel::kBias,      SensorModel::kFixed};

struct ModelChoiceOptions {
  bool choose_mag = false;  ///< false: ModelOptions::mag_model is kept
  bool choose_acc = false;  ///< false: ModelOptions::acc_model is kept
  /// true: no `full` model is tried, so the rotation between the sensors
  /// is held (the sensors' frames taken as aligned).
  bool hold_alignment = false;
  /// A fit is determined when every free parameter's one-sigma uncertainty
  /// relative to its scale (RankParameters) is at most this. Default 0.01,
  /// what the diagnosis calls good: at 5 % an accelerometer bias known to
  /// +-0.04 g, as large as the biases to be found, would pass.
  double max_relative_stddev = 0.01;
};

/// One pair of models tried, with the figures that decide.
struct ModelCandidate {
  SensorModel mag_model = SensorModel::kFull;
  SensorModel acc_model = SensorModel::kFull;
  bool fitted = false;      ///< converged (the figures below are set)
  int parameters = 0;       ///< free
  int residuals = 0;        ///< used residuals (observations)
  double cost = 0.0;        ///< JointResult::cost at the reference noise
  double bic = 0.0;         ///< 2 cost + parameters ln(residuals)
  bool determined = false;  ///< a covariance, every parameter within bound
  std::string weakest;      ///< least determined parameter
  double weakest_relative_stddev = 0.0;
  /// Each sensor's NormPull (diagnosis.h) under this pair.
  double mag_pull = NAN;
  double acc_pull = NAN;
  std::string note;  ///< why not tried, fitted or determined; "" otherwise
  /// The fit at the reference noise (when fitted): where the refinement of
  /// the chosen pair starts.
  Calibration calibration;
};

struct ModelChoice {
  ModelOptions models;  ///< the options with the chosen models
  std::vector<ModelCandidate> candidates;  ///< in the order tried
  int chosen = -1;                         ///< index into candidates
  /// The noise every candidate is weighed with (raw units): given, or
  /// estimated by the first (richest) candidate that fits.
  double mag_noise = 0.0;
  double acc_noise = 0.0;
  double max_relative_stddev = 0.0;  ///< the bound the candidates met
};

/// Chooses per sensor (those `choice` leaves to it) the model the data
/// determines best: every pair of the ladders' models is fitted by the joint
/// estimator from `two_step`, all at one reference noise; a pair is a
/// candidate when its covariance exists, no parameter's relative
/// uncertainty exceeds the bound, and neither sensor's own norm rejects it
/// (its NormPull beyond the richest fitted pair's by more than
/// kNormPullThreshold: a diagonal model of a magnetometer with soft iron,
/// say); a pair that holds the rotation between the sensors (a symmetric
/// model) only where the same shapes with the rotation free are not
/// determined; the candidate of least BIC wins.
/// Degenerate when no pair is determined. `joint` as for CalibrateJoint
/// (its prior must be empty).
StatusOr<ModelChoice> ChooseModels(const Samples3& mag, const Samples3& acc,
                                   const Calibration& two_step,
                                   const ModelOptions& models,
                                   const ModelChoiceOptions& choice,
                                   const JointOptions& joint);

}  // namespace fieldcal
