// The whole calibration of a recording, in one call: the entry point of the
// tool's `calibrate`, the Monte Carlo harness and the benchmarks.
//
//   recording -> sample selection (still samples, clipped readings; run
//   again through the first fit's accelerometer, and the fit redone, when
//   that changes them)
//             -> two-step, robustly started (linear.h)
//             -> model choice (models.h, when asked)
//             -> the two-step moved into the models' frame
//             -> joint refinement (joint.h) -> latent-attitude ML (ml.h)
//             -> residual RMS, diagnosis, derived quantities
//
// Each stage runs once and hands its result on; the method decides where the
// chain stops. docs/DESIGN.md §7 describes the flow.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/derived.h"
#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/gyro.h"
#include "fieldcal/estimator/ml.h"
#include "fieldcal/estimator/own_norm.h"
#include "fieldcal/estimator/models.h"
#include "fieldcal/estimator/recording.h"
#include "fieldcal/estimator/sample_ranges.h"
#include "fieldcal/estimator/sample_selection.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/estimator/survey.h"
#include "fieldcal/estimator/timing.h"

namespace fieldcal {

enum class Method {
  kNone,      ///< no calibration (K = I, b = 0): a baseline for attitudes
  kSeparate,  ///< an ellipsoid fit per sensor, each in its own frame
  kTwoStep,   ///< the robust two-step (linear.h)
  kJoint,     ///< the joint refinement from the two-step
  kMl,        ///< the latent-attitude ML from the joint
  kGyro,      ///< the gyroscope-aided latent-attitude fit from the joint
};
const char* MethodName(Method method);
/// "none", "separate", "two_step", "joint", "ml", "gyro"; false if unknown.
bool ParseMethod(const std::string& name, Method* method);

struct CalibrationOptions {
  Method method = Method::kJoint;
  /// The output norms and the gauge (also the gauge of two full models).
  TwoStepOptions two_step;
  SelectionOptions selection;
  RobustTwoStepOptions robust;  ///< its `origin` is set from the recording
  /// The sensors' models; a sensor left to `choice` is chosen. The gauge is
  /// two_step.gauge.
  ModelOptions models;
  ModelChoiceOptions choice;
  /// The joint's and the ML's shared options; their use vectors are set by
  /// the selection and the robust start.
  RefinementOptions refinement;
  /// A Gaussian prior for the joint (in the gauge and models of the start).
  std::optional<ParameterPrior> prior;
  /// Whether, with both models full and none chosen, a refinement that
  /// fails (does not converge, or a covariance the data cannot determine)
  /// is followed by the model choice, as `--model auto` would make it; the
  /// result then says why (CalibrationResult::full_models_failed). The
  /// tool's default, off when the user names the models.
  bool choose_when_full_fails = true;
  /// false: only the method's own covariance is computed (the joint's is not
  /// when the method is ml); true: every refinement's (Monte Carlo NEES).
  bool covariance_of_every_stage = false;
  /// false: no residual RMS, diagnosis or derived quantities (Monte Carlo).
  bool summarize = true;
  /// Survey shots (a recording with groups): the pointing axis, in the
  /// accelerometer's frame (gauge acc_upper or a restricted accelerometer),
  /// and whether the groups are fitted (joint) or only scored.
  SurveyOptions survey;
  /// --method gyro: the white noise of one gyroscope reading, rad/s per
  /// axis (0: estimated, GyroNoise).
  double gyro_noise = 0.0;
  /// --method gyro: GyroOptions::estimate_time_offset, ::bias_walk and
  /// ::gyro_model.
  bool estimate_time_offset = true;
  double gyro_bias_walk = kGyroBiasWalk;
  SensorModel gyro_model = SensorModel::kBias;

  bool choosing() const { return choice.choose_mag || choice.choose_acc; }
  /// Whether a sensor's model is restricted or chosen.
  bool restricted() const;
  /// InvalidInput naming the first option out of range or combination that
  /// the method cannot take.
  Status Check() const;
  /// The gauge and models a prior must be in (those of the start), as a
  /// calibration of identity matrices.
  Calibration PriorLike() const;
  /// Survey shots' defaults where the caller gave no other: the gauge
  /// acc_upper (the pointing axis is in the accelerometer's frame) and no
  /// robust start (a consensus of subsets of a few shots, a group of them in
  /// one direction, takes the group for the field).
  void SetSurveyDefaults(bool gauge_given, bool robust_init_given);
};

/// One sensor taken from its own norm and held because the dot products
/// pulled the joint's accelerometer from its own (CalibrationResult).
struct Decoupling {
  /// The magnetometer (its own norm contradicts it less than the
  /// accelerometer's: the accelerometer's still samples are the suspect;
  /// gauge mag_upper), else the accelerometer (the magnetometer is further
  /// off its own norm, or not measurable; gauge acc_upper).
  bool magnetometer_held = false;
  NormPull acc_pull;  ///< the accelerometer's, under the coupled fit
};

struct CalibrationResult {
  Method method = Method::kJoint;
  Calibration calibration;  ///< the method's estimate
  SampleSelection selection;
  /// The robust two-step: its calibration (options' gauge), the readings it
  /// kept and why.
  RobustTwoStep initialisation;
  std::optional<ModelChoice> model_choice;  ///< when models were chosen
  /// The two-step in the models' frame: the joint's start (and the result of
  /// two_step).
  Calibration start;
  std::optional<JointResult> joint;  ///< joint, ml and gyro
  std::optional<MlResult> ml;        ///< ml
  std::optional<GyroResult> gyro;    ///< gyro
  /// Recording samples the loss treated as outliers, and where they lie;
  /// the robust start's left-out readings likewise.
  std::vector<int> rejected;
  std::vector<SampleRange> rejected_ranges;
  std::vector<SampleRange> init_rejected_ranges;
  int num_init_rejected = 0;
  /// With CalibrationOptions::summarize.
  ResidualRms before;  ///< of the two-step
  ResidualRms after;   ///< of the estimate
  Diagnosis diagnosis;
  std::vector<DerivedQuantity> derived;
  std::vector<StageTime> timings;  ///< in the order run
  /// Set when the still test, run again through the accelerometer's own
  /// ellipsoid fit, changed the still samples (`selection` is then the
  /// second): the first selection's count, by raw norms.
  std::optional<int> first_num_still;

  /// Set when the joint's accelerometer was pulled from its own norm by the
  /// dot products and one sensor was taken from its own norm and held, the
  /// rest refitted (docs/DESIGN.md §3).
  std::optional<Decoupling> decoupling;
  /// The accelerometer's own-norm fit on the fit's still samples, where the
  /// decoupling made one; the diagnosis's norm pull is measured against it
  /// rather than fitting it again, and the summary then drops it (it holds
  /// a copy of the readings).
  std::optional<OwnNormFit> acc_own_norm;
  /// A recording with survey groups: each shot's azimuth and inclination,
  /// each group's spread.
  std::optional<Survey> survey;
  /// Why the full models did not fit, when the models were chosen instead
  /// (CalibrationOptions::choose_when_full_fails); empty otherwise.
  std::string full_models_failed;
  /// The estimate's refinement (the gyroscope-aided fit's, the ML's or the
  /// joint's); null for two_step
  /// and the baselines.
  const RefinementResult* refinement() const;
  /// Its covariance; null when there is none.
  const Uncertainty* uncertainty() const;
  /// Whether the sigma of a parameter or derived quantity (by name) holds,
  /// or the diagnosis finds errors the covariance omits. A sensor's ("mag."
  /// and "acc." names) holds unless its norm is pulled beyond chance; the
  /// accelerometer's also needs the magnetometer unpulled, unless it was
  /// decoupled to its own norm; the magnetometer's, the accelerometer not
  /// held at its own norm (the dot products it was refitted with pulled);
  /// the accelerometer's, the magnetometer not held (the accelerometer was
  /// refitted with the dot products that pulled it). The others (the
  /// angle, the dip, the rotation between the sensors) need all of these.
  bool SigmaReliable(const std::string& name) const;
  /// SigmaReliable for every name.
  bool uncertainty_reliable() const;
  /// The sigma to report for `name`: `stddev` where it holds or is 0 (held
  /// by the model), NaN where the diagnosis finds errors it omits.
  double ReportedStddev(const std::string& name, double stddev) const;
  /// The parameters and derived quantities that have a sigma but get none
  /// from ReportedStddev (the file's uncertainty.without_sigma); empty
  /// without a covariance.
  std::vector<std::string> NamesWithoutSigma() const;
};

/// Calibrates the recording. Errors: InvalidInput (options, sizes, too few
/// samples), Degenerate (data that cannot determine the models), FitFailed.
StatusOr<CalibrationResult> Calibrate(const Recording& recording,
                                      const CalibrationOptions& options);

}  // namespace fieldcal
