#include "fieldcal/estimator/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <tuple>
#include <utility>

#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/own_norm.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/timing.h"

namespace fieldcal {
namespace {

// Mean over the samples of the angle between the two readings as they are
// (the angle a calibration without one would report).
double MeanAngle(const Samples3& v_m, const Samples3& v_a) {
  double sum = 0.0;
  for (int i = 0; i < v_m.cols(); ++i) {
    sum += AngleRad(v_m.col(i), v_a.col(i));
  }
  return sum / static_cast<double>(v_m.cols());
}

// K = I, b = 0, and the readings' mean angle: a baseline for attitudes.
StatusOr<Calibration> Uncalibrated(const SelectedSamples& fit,
                                   const TwoStepOptions& options) {
  if (Status s = CheckSamples(fit.mag, fit.acc); !s.ok()) return s;
  Calibration c;
  c.field_norm = options.field_norm;
  c.gravity_norm = options.gravity_norm;
  c.angle_rad = MeanAngle(fit.mag, fit.acc);
  c.gauge = options.gauge;  // K = I is in every gauge's form
  return c;
}

// Each sensor by its own ellipsoid fit, K upper triangular in its own
// frame: the misalignment between the two frames is left in.
StatusOr<Calibration> Separate(const SelectedSamples& fit,
                               const TwoStepOptions& options) {
  if (Status s = CheckSamples(fit.mag, fit.acc); !s.ok()) return s;
  StatusOr<SensorCalibration> mag = FitEllipsoid(fit.mag, options.field_norm);
  if (!mag.ok()) return mag.status();
  StatusOr<SensorCalibration> acc =
      FitEllipsoid(fit.acc, options.gravity_norm);
  if (!acc.ok()) return acc.status();
  Calibration c;
  c.mag = *mag;
  c.acc = *acc;
  c.field_norm = options.field_norm;
  c.gravity_norm = options.gravity_norm;
  c.angle_rad = MeanAngle(c.mag.Apply(fit.mag), c.acc.Apply(fit.acc));
  c.gauge = Gauge::kMagUpper;
  return ToGauge(c, options.gauge);
}

SampleOrigin OriginOf(const SelectedSamples& fit, const Recording& recording) {
  SampleOrigin origin;
  origin.index = fit.source;
  if (recording.time.size()) {
    origin.time.resize(fit.source.size());
    for (size_t i = 0; i < fit.source.size(); ++i) {
      origin.time[i] = recording.time[fit.source[i]];
    }
  }
  return origin;
}

Status CheckRecording(const Recording& recording) {
  const Eigen::Index n = recording.mag.cols();
  if (recording.acc.cols() != n ||
      (recording.time.size() != 0 && recording.time.size() != n)) {
    return InvalidInput("the recording's readings and times differ in count");
  }
  const InertialStream& inertial = recording.inertial;
  if (inertial.acc.size() != 0 &&
      ((inertial.time.size() != 0 && inertial.time.size() != inertial.acc.cols()) ||
       (inertial.gyro.size() != 0 && inertial.gyro.cols() != inertial.acc.cols()))) {
    return InvalidInput("the accelerometer's stream and its times or "
                        "gyroscope differ in count");
  }
  return Status::Ok();
}

// The refinement options of one estimator: the shared ones, the readings the
// selection and the robust start allow, and whether a covariance is wanted.
template <typename Options>
Options RefinementFor(const CalibrationOptions& options,
                      const CalibrationResult& result, bool final_stage) {
  Options out;
  static_cast<RefinementOptions&>(out) = options.refinement;
  out.acc_used = result.selection.fit.acc_used;
  if (result.initialisation.robust) {
    out.mag_used = result.initialisation.mag_inlier;
  }
  out.compute_covariance =
      options.refinement.compute_covariance &&
      (final_stage || options.covariance_of_every_stage);
  return out;
}

// The two-step, robustly started, and the start of the refinements: the
// models chosen (when asked) and the two-step moved into their frame.
Status StartRefinement(const Recording& recording,
                       const CalibrationOptions& options,
                       CalibrationResult* result) {
  const SelectedSamples& fit = result->selection.fit;
  RobustTwoStepOptions robust = options.robust;
  robust.origin = OriginOf(fit, recording);
  {
    StageTimer timer("two_step", &result->timings);
    StatusOr<RobustTwoStep> two_step = CalibrateTwoStepRobust(
        fit.mag, fit.acc, fit.acc_used, options.two_step, robust);
    if (!two_step.ok()) return two_step.status();
    result->initialisation = std::move(*two_step);
  }
  ModelOptions models = options.models;
  models.gauge = options.two_step.gauge;
  const Calibration& two_step = result->initialisation.calibration;
  if (options.choosing()) {
    StageTimer timer("model_choice", &result->timings);
    JointOptions joint = RefinementFor<JointOptions>(options, *result, true);
    StatusOr<ModelChoice> choice = ChooseModels(
        fit.mag, fit.acc, two_step, models, options.choice, joint);
    if (!choice.ok()) return choice.status();
    models = choice->models;
    result->model_choice = std::move(*choice);
  }
  StatusOr<Calibration> start =
      InitializeModels(two_step, fit.mag, fit.acc,
                       result->initialisation.mag_inlier, fit.acc_used, models);
  if (!start.ok()) return start.status();
  result->start = *start;
  return Status::Ok();
}

// The joint from the start, and the ML from the joint when asked.
// Each fit sample's survey group (the recording's, through fit.source).
std::vector<int> FitGroups(const Recording& recording,
                           const SelectedSamples& fit) {
  std::vector<int> group;
  for (int source : fit.source) group.push_back(recording.group[source]);
  return group;
}

// The joint's survey groups, where they are fitted.
void SetGroups(const Recording& recording, const CalibrationOptions& options,
               const CalibrationResult& result, JointOptions* joint) {
  if (recording.group.empty() || !options.survey.fit_groups) return;
  joint->survey = options.survey;
  joint->num_groups = static_cast<int>(recording.group_names.size());
  joint->group = FitGroups(recording, result.selection.fit);
}

// The gyroscope-aided fit from the joint, with the joint's noise levels
// where they were estimated.
Status RefineWithGyroscope(const Recording& recording,
                           const CalibrationOptions& options,
                           CalibrationResult* result) {
  StageTimer timer("gyro", &result->timings);
  const SelectedSamples& fit = result->selection.fit;
  const InertialStream& inertial = recording.inertial;
  Eigen::VectorXd time(fit.source.size());
  for (size_t i = 0; i < fit.source.size(); ++i) {
    time[i] = recording.time[fit.source[i]];
  }
  GyroOptions gyro = RefinementFor<GyroOptions>(options, *result, true);
  gyro.gyro_noise = options.gyro_noise;
  gyro.estimate_time_offset = options.estimate_time_offset;
  gyro.bias_walk = options.gyro_bias_walk;
  gyro.gyro_model = options.gyro_model;
  if (!(gyro.gyro_noise > 0)) {
    StatusOr<double> noise = GyroNoise(inertial.gyro);
    if (!noise.ok()) return noise.status();
    gyro.gyro_noise = *noise;
  }
  if (!(gyro.mag_noise > 0)) gyro.mag_noise = result->joint->mag_noise;
  if (!(gyro.acc_noise > 0)) gyro.acc_noise = result->joint->acc_noise;
  StatusOr<GyroResult> fitted =
      CalibrateGyroAided(fit.mag, fit.acc, time,
                         {inertial.time, inertial.gyro,
                          result->selection.gyro_saturated},
                         result->joint->calibration, gyro);
  if (!fitted.ok()) return fitted.status();
  fitted->noise_estimated = result->joint->noise_estimated;
  result->gyro = std::move(*fitted);
  result->calibration = result->gyro->calibration;
  return Status::Ok();
}

// Where the joint starts: the chosen pair's fit where the models were
// chosen (it differs from the joint by the noise levels only: the choice's
// reference there, estimated here), else the start.
const Calibration& JointStart(const CalibrationResult& result) {
  if (!result.model_choice) return result.start;
  const ModelChoice& choice = *result.model_choice;
  return choice.candidates[choice.chosen].calibration;
}

Status Refine(const Recording& recording, const CalibrationOptions& options,
              CalibrationResult* result) {
  const SelectedSamples& fit = result->selection.fit;
  const bool ml = options.method == Method::kMl;
  const bool latent = ml || options.method == Method::kGyro;
  {
    // After a model choice too: its candidates' covariances leave out the
    // residuals' correlation (JointOptions::widen_for_correlation).
    StageTimer timer("joint", &result->timings);
    JointOptions joint =
        RefinementFor<JointOptions>(options, *result, !latent);
    joint.prior = options.prior;
    SetGroups(recording, options, *result, &joint);
    StatusOr<JointResult> fitted =
        CalibrateJoint(fit.mag, fit.acc, JointStart(*result), joint);
    if (!fitted.ok()) return fitted.status();
    result->joint = std::move(*fitted);
  }
  result->calibration = result->joint->calibration;
  if (options.method == Method::kGyro) {
    return RefineWithGyroscope(recording, options, result);
  }
  if (!ml) return Status::Ok();
  StageTimer timer("ml", &result->timings);
  StatusOr<MlResult> fitted =
      CalibrateMl(fit.mag, fit.acc, result->joint->calibration,
                  RefinementFor<MlOptions>(options, *result, true));
  if (!fitted.ok()) return fitted.status();
  result->ml = std::move(*fitted);
  result->calibration = result->ml->calibration;
  return Status::Ok();
}

// One sensor (the magnetometer when `magnetometer_held`) held at `held`
// and the rest refitted from `start` (any gauge): the other sensor's full
// matrix then carries the rotation between the sensors. `noise` > 0 (raw
// units, both) holds the noise levels.
StatusOr<JointResult> RefitWithSensorHeld(const CalibrationOptions& options,
                                          const CalibrationResult& result,
                                          const Calibration& start,
                                          bool magnetometer_held,
                                          const SensorCalibration& held_sensor,
                                          const JointResult* noise) {
  const SelectedSamples& fit = result.selection.fit;
  ModelOptions models;
  (magnetometer_held ? models.mag_model : models.acc_model) =
      SensorModel::kFixed;
  (magnetometer_held ? models.mag_given : models.acc_given) = held_sensor;
  StatusOr<Calibration> held =
      InitializeModels(start, fit.mag, fit.acc,
                       result.initialisation.mag_inlier, fit.acc_used, models);
  if (!held.ok()) return held.status();
  JointOptions joint =
      RefinementFor<JointOptions>(options, result, noise == nullptr);
  if (noise != nullptr) {
    joint.mag_noise = noise->mag_noise;
    joint.acc_noise = noise->acc_noise;
  }
  return CalibrateJoint(fit.mag, fit.acc, *held, joint);
}

// The covariance, over `names`, of the held sensor's nine parameters
// (`prefix` "mag." or "acc."; upper-triangular K, then b: C_h) and of the
// rest refitted with it held (`rest`, conditional on it), the rest moving
// with the held sensor by G = d(rest)/d(held): C_rest = C_rest|h + G C_h G^T,
// C_rest,h = G C_h.
Uncertainty CombineCovariance(const Eigen::MatrixXd& C_h,
                              const Eigen::MatrixXd& G,
                              const Uncertainty& rest, const std::string& prefix,
                              const std::vector<std::string>& names) {
  const int n_rest = static_cast<int>(rest.names.size());
  Eigen::MatrixXd full(9 + n_rest, 9 + n_rest);  // held first, then the rest
  full.topLeftCorner(9, 9) = C_h;
  full.bottomLeftCorner(n_rest, 9) = G * C_h;
  full.topRightCorner(9, n_rest) = (G * C_h).transpose();
  full.bottomRightCorner(n_rest, n_rest) =
      rest.covariance + G * C_h * G.transpose();
  std::vector<std::string> full_names;
  for (const char* name :
       {"K00", "K01", "K02", "K11", "K12", "K22", "b0", "b1", "b2"}) {
    full_names.push_back(prefix + name);
  }
  full_names.insert(full_names.end(), rest.names.begin(), rest.names.end());
  std::vector<int> at;
  for (const std::string& name : names) {
    at.push_back(static_cast<int>(
        std::find(full_names.begin(), full_names.end(), name) -
        full_names.begin()));
    CHECK_LT(at.back(), static_cast<int>(full_names.size())) << name;
  }
  return Uncertainty{names, full(at, at)};
}

// Where the dot products pull the joint's accelerometer away from what its
// own norm says (MeasureNormPull significant; both models full), one sensor
// is taken from its own norm (FitOwnNorm) and held, and the rest refitted:
// the one whose own norm contradicts it less (the smaller pull, both
// chi-square on 9 degrees of freedom where the model holds):
// - the accelerometer, where the magnetometer is further off its own norm
//   (or its pull cannot be measured): a disturbed magnetometer or
//   unsynchronised sensors then cost the rotation between the sensors and
//   the angle, not the accelerometer (gauge acc_upper);
// - else the magnetometer: the accelerometer's still samples are the
//   suspect (hand-held motion taken as still), its own norm no better, and
//   its errors would reach the magnetometer through the dot products (gauge
//   mag_upper).
// The held sensor's covariance is its own fit's, carried into the rest
// through d(rest)/d(held), central differences of the refit at one-sigma
// steps: C_rest = C_rest|h + G C_h G^T, C_rest,h = G C_h.
// Nothing changes when the fallback cannot be computed.
void Decouple(const CalibrationOptions& options, CalibrationResult* result) {
  const Calibration& coupled = result->calibration;
  const SelectedSamples& fit = result->selection.fit;
  // Fitted survey groups tie the accelerometer to the magnetometer through
  // more than the dot products; the refit would drop them.
  const bool groups = options.survey.enabled() && options.survey.fit_groups;
  if (options.method != Method::kJoint || !result->joint || groups ||
      coupled.mag_model != SensorModel::kFull ||
      coupled.acc_model != SensorModel::kFull) {
    return;
  }
  StageTimer timer("decoupling", &result->timings);
  std::optional<OwnNormFit>& own_acc = result->acc_own_norm;
  const NormPull acc_pull =
      MeasureNormPull(fit.acc, fit.acc_used, coupled.acc, coupled.gravity_norm,
                      options.refinement, &own_acc);
  if (!acc_pull.significant || !own_acc) return;
  std::optional<OwnNormFit> own_mag;  // filled where the pull needed it
  const NormPull mag_pull =
      MeasureNormPull(fit.mag, {}, coupled.mag, coupled.field_norm,
                      options.refinement, &own_mag);
  const bool magnetometer_held = mag_pull.statistic < acc_pull.statistic;
  if (magnetometer_held && !own_mag) {
    StatusOr<OwnNormFit> fitted =
        FitOwnNorm(fit.mag, {}, coupled.field_norm, options.refinement);
    if (!fitted.ok()) return;
    own_mag = std::move(*fitted);
  }
  const OwnNormFit& own = magnetometer_held ? *own_mag : *own_acc;
  StatusOr<JointResult> held = RefitWithSensorHeld(
      options, *result, coupled, magnetometer_held, own.sensor, nullptr);
  if (!held.ok() || held->uncertainty.names.empty()) return;
  // The refit's free parameters of the held sensor's nine.
  const auto rest = [&](const Eigen::VectorXd& p) {
    const SensorCalibration sensor{ExpandMatrix(MatrixForm::kUpper, p.data()),
                                   p.tail<3>()};
    StatusOr<JointResult> refit = RefitWithSensorHeld(
        options, *result, held->calibration, magnetometer_held, sensor, &*held);
    return refit.ok() ? CalibrationBlocks::FromCalibration(refit->calibration)
                            .Pack()
                      : Eigen::VectorXd::Constant(held->uncertainty.names.size(),
                                                  NAN);
  };
  const Eigen::MatrixXd G = NumericJacobian(
      rest, OwnNormParameters(own.sensor),
      own.covariance.diagonal().cwiseSqrt());
  if (!G.allFinite()) return;
  // Both in the layout of the held sensor's upper gauge with full models.
  Calibration c = held->calibration;
  c.mag_model = c.acc_model = SensorModel::kFull;
  c.gauge = magnetometer_held ? Gauge::kMagUpper : Gauge::kAccUpper;
  held->uncertainty = CombineCovariance(
      own.covariance, G, held->uncertainty, magnetometer_held ? "mag." : "acc.",
      CalibrationBlocks::FromCalibration(c).Names());
  held->calibration = c;
  result->joint = std::move(*held);
  result->calibration = c;
  result->decoupling = Decoupling{magnetometer_held, acc_pull};
}

Status Fit(const Recording& recording, const CalibrationOptions& options,
           CalibrationResult* result);

// A refinement of the full models that failed (`failure`: no convergence, an
// undetermined covariance), done again with the models chosen, as --model
// auto does, where the options allow it; `failure` otherwise. Where no pair
// is determined either, the choice's Degenerate says why, after `failure`.
Status ChooseInstead(const Recording& recording,
                     const CalibrationOptions& options, const Status& failure,
                     CalibrationResult* result) {
  const bool full = options.models.mag_model == SensorModel::kFull &&
                    options.models.acc_model == SensorModel::kFull;
  // The model choice does not fit survey groups.
  if (!options.choose_when_full_fails || options.choosing() || !full ||
      options.prior || options.survey.enabled() ||
      (failure.code() != StatusCode::kFitFailed &&
       failure.code() != StatusCode::kDegenerate)) {
    return failure;
  }
  CalibrationOptions chosen = options;
  chosen.choice.choose_mag = chosen.choice.choose_acc = true;
  CalibrationResult again;
  again.method = result->method;
  again.selection = result->selection;
  again.timings = result->timings;
  again.first_num_still = result->first_num_still;
  if (Status s = Fit(recording, chosen, &again); !s.ok()) {
    return Status(s.code(),
                  "with the full models " + failure.message() + "; " +
                      s.message());
  }
  again.full_models_failed = failure.message();
  *result = std::move(again);
  return Status::Ok();
}

// The two-step (robustly started, models chosen) and, unless the method is
// two_step, the refinements, on result->selection.
Status Fit(const Recording& recording, const CalibrationOptions& options,
           CalibrationResult* result) {
  if (Status s = StartRefinement(recording, options, result); !s.ok()) {
    return s;
  }
  result->calibration = result->start;
  if (options.method == Method::kTwoStep) return Status::Ok();
  if (Status s = Refine(recording, options, result); !s.ok()) {
    return ChooseInstead(recording, options, s, result);
  }
  Decouple(options, result);
  return Status::Ok();
}

// The accelerometer to judge stillness through, if any: its own ellipsoid
// fit to the samples still by the window's spread alone (the norm test off:
// it is what raw scale errors fail), which neither the dot products nor the
// model choice move. It is trusted where nearly all of those samples
// (kJudgeConsistent) are then within the norm threshold of gravity, so
// they are still poses of one mis-scaled accelerometer (hand-held motion,
// which the norm test is also there to reject, is not), and where it moves
// the readings' norms by more than half the threshold (median over the
// recording), as scale errors do; a factory-calibrated accelerometer's raw
// norms are the better judge.
std::optional<SensorCalibration> StillnessJudge(
    const Recording& recording, const CalibrationOptions& options) {
  constexpr double kJudgeConsistent = 0.95;
  const double threshold = options.selection.detector.norm_threshold;
  SelectionOptions spread_only = options.selection;
  spread_only.detector.norm_threshold = std::numeric_limits<double>::infinity();
  StatusOr<SampleSelection> wide = SelectFromRecording(recording, spread_only);
  if (!wide.ok() || wide->fell_back) return std::nullopt;
  const double gravity = options.two_step.gravity_norm;
  const Samples3 still = FlaggedColumns(wide->fit.acc, wide->fit.acc_used);
  StatusOr<SensorCalibration> own = FitEllipsoid(still, gravity);
  if (!own.ok()) return std::nullopt;
  const Eigen::ArrayXd off =
      (own->Apply(still).colwise().norm().transpose().array() / gravity - 1)
          .abs();
  if ((off < threshold).count() < kJudgeConsistent * off.size()) {
    return std::nullopt;
  }
  const Eigen::VectorXd raw = recording.acc.colwise().norm().transpose();
  const Eigen::VectorXd calibrated =
      own->Apply(recording.acc).colwise().norm().transpose() / gravity;
  const Eigen::VectorXd change = (calibrated - raw / Median(raw)).cwiseAbs();
  if (!(Median(change) > 0.5 * threshold)) return std::nullopt;
  return *own;
}

// The still samples. The still test judges raw norms against gravity, so
// an uncalibrated accelerometer's scale errors fail still poses, and on
// what is left the fit can fail or choose a model that holds the scales.
// Where the accelerometer's own fit corrects the norms (StillnessJudge) the
// test is run again through it, once, and its still samples are the ones
// fitted.
Status SelectStill(const Recording& recording,
                   const CalibrationOptions& options,
                   CalibrationResult* result) {
  StageTimer timer("selection", &result->timings);
  StatusOr<SampleSelection> first =
      SelectFromRecording(recording, options.selection);
  if (!first.ok()) return first.status();
  result->selection = std::move(*first);
  if (!options.selection.select_static || !recording.group.empty()) {
    return Status::Ok();
  }
  SelectionOptions again = options.selection;
  again.acc_calibration = StillnessJudge(recording, options);
  if (!again.acc_calibration) return Status::Ok();
  StatusOr<SampleSelection> second = SelectFromRecording(recording, again);
  if (!second.ok() || second->still == result->selection.still) {
    return Status::Ok();
  }
  result->first_num_still = result->selection.num_still;
  result->selection = std::move(*second);
  return Status::Ok();
}

// Rejected samples in the recording's numbering, and where they lie.
void LocateRejections(const Recording& recording, CalibrationResult* result) {
  const SelectedSamples& fit = result->selection.fit;
  const SampleOrigin origin = OriginOf(fit, recording);
  const std::vector<bool>& inlier = result->initialisation.mag_inlier;
  std::vector<bool> init_rejected(inlier.size());
  for (size_t i = 0; i < inlier.size(); ++i) init_rejected[i] = !inlier[i];
  result->num_init_rejected = static_cast<int>(
      std::count(init_rejected.begin(), init_rejected.end(), true));
  result->init_rejected_ranges = FlaggedRanges(init_rejected, origin);
  const RefinementResult* refinement = result->refinement();
  if (refinement == nullptr) return;
  std::vector<bool> rejected(fit.mag.cols(), false);
  for (int i : refinement->rejected) {
    rejected[i] = true;
    result->rejected.push_back(fit.source[i]);
  }
  result->rejected_ranges = FlaggedRanges(rejected, origin);
}

void Summarize(const CalibrationOptions& options, CalibrationResult* result) {
  StageTimer timer("summary", &result->timings);
  const SelectedSamples& fit = result->selection.fit;
  result->before = ComputeResidualRms(fit, result->initialisation.calibration);
  result->after = result->refinement() == nullptr
                      ? result->before
                      : ComputeResidualRms(fit, result->calibration);
  // Judged on the readings the fit used; those it left out or rejected
  // count as outliers.
  const RobustTwoStep& start = result->initialisation;
  DiagnosisOptions diagnosis;
  diagnosis.norm_fit = options.refinement;
  diagnosis.offer_model_choice = !options.survey.enabled();
  result->diagnosis = DiagnoseFit(
      result->selection, start.robust ? start.mag_inlier : std::vector<bool>(),
      result->calibration, result->uncertainty(),
      static_cast<int>(result->rejected.size()) + result->num_init_rejected,
      diagnosis, &result->acc_own_norm);
  result->acc_own_norm.reset();
  if (result->decoupling && !result->decoupling->magnetometer_held) {
    char statistic[32];
    std::snprintf(statistic, sizeof statistic, "%.3g",
                  result->decoupling->acc_pull.statistic);
    result->diagnosis.AddConcern(
        Verdict::kPoor,
        std::string("the dot products pulled the accelerometer from its own "
                    "norm (norm pull ") +
            statistic +
            " under the joint fit), so it is calibrated by its own norm "
            "alone; the rotation between the sensors and the angle rest on "
            "those dot products and carry errors their uncertainties do not "
            "include",
        "record away from magnetic disturbances, with the two sensors' "
        "clocks synchronised");
  }
  result->derived =
      DeriveQuantities(result->calibration, result->uncertainty());
}

// The spread of the shots `members` of the fit's samples under `c`, with
// the pointing axis `options.pointing_axis`.
double SpreadOf(const Calibration& c, const SelectedSamples& fit,
                const std::vector<int>& members, const SurveyOptions& options) {
  std::vector<Eigen::Vector3d> directions;
  for (int i : members) {
    directions.push_back(
        ShotDirection(c, fit.mag.col(i), fit.acc.col(i), options));
  }
  return GroupSpreadDeg(directions);
}

// The pointing axis's tilt under `joint`'s calibration: the joint's own
// where it fitted the groups with the axis, else fitted to the groups
// `members` with the calibration held; none unless it is estimated.
// Degenerate where its one sigma exceeds 0.1 rad, beyond the small tilts
// it stands for (a group held without rolling).
StatusOr<AxisTilt> TiltOf(const JointResult* joint, const Calibration& c,
                          const SelectedSamples& fit,
                          const std::vector<std::vector<int>>& members,
                          const SurveyOptions& options) {
  if (!options.estimate_axis) return AxisTilt();
  StatusOr<AxisTilt> tilt =
      joint != nullptr && joint->axis_tilt.allFinite()
          ? AxisTilt{joint->axis_tilt, joint->axis_tilt_covariance}
          : FitAxisTilt(c, fit.mag, fit.acc, members,
                        joint ? joint->mag_noise : NAN,
                        joint ? joint->acc_noise : NAN, options);
  if (tilt.ok() && tilt->covariance.diagonal().maxCoeff() > 0.01) {
    return Degenerate(kAxisUndetermined);
  }
  return tilt;
}

// `options` with the pointing axis tilted by `tilt`.
SurveyOptions Tilted(SurveyOptions options, const AxisTilt& tilt) {
  options.pointing_axis =
      TiltedAxis<double>(options.pointing_axis, tilt.tilt.data());
  return options;
}

// The spread of group `g` under a joint fit without its shots (the other
// groups fitted as the estimate's were, the axis found from them); NaN if
// that fit fails or no other group finds the axis.
double HeldOutSpread(const Recording& recording,
                     const CalibrationOptions& options,
                     const CalibrationResult& result,
                     std::vector<std::vector<int>> members, size_t g) {
  const SelectedSamples& fit = result.selection.fit;
  JointOptions joint = RefinementFor<JointOptions>(options, result, false);
  joint.compute_covariance = false;
  joint.prior = options.prior;
  SetGroups(recording, options, result, &joint);
  const size_t n = fit.mag.cols();
  if (joint.mag_used.empty()) joint.mag_used.assign(n, true);
  if (joint.acc_used.empty()) joint.acc_used.assign(n, true);
  const std::vector<int> held_out = std::move(members[g]);
  members[g].clear();
  for (int i : held_out) {
    joint.mag_used[i] = joint.acc_used[i] = false;
    if (!joint.group.empty()) joint.group[i] = -1;
  }
  StatusOr<JointResult> held =
      CalibrateJoint(fit.mag, fit.acc, JointStart(result), joint);
  if (!held.ok()) return NAN;
  StatusOr<AxisTilt> tilt =
      TiltOf(&*held, held->calibration, fit, members, options.survey);
  if (!tilt.ok()) return NAN;
  return SpreadOf(held->calibration, fit, held_out,
                  Tilted(options.survey, *tilt));
}

// Each shot's azimuth and inclination and each group's spread under the
// estimate, and held out (options.survey.hold_out, the joint).
Status MeasureSurvey(const Recording& recording,
                     const CalibrationOptions& options,
                     CalibrationResult* result) {
  StageTimer timer("survey", &result->timings);
  const Calibration& c = result->calibration;
  if (c.gauge != Gauge::kAccUpper && c.gauge != Gauge::kAccFrame) {
    return InvalidInput(
        std::string("the calibration came out in the magnetometer's frame "
                    "(gauge ") +
        GaugeName(c.gauge) +
        "); the pointing axis is in the accelerometer's: give "
        "--gauge acc_upper with full or accelerometer-restricted models");
  }
  const SelectedSamples& fit = result->selection.fit;
  const std::vector<int> group = FitGroups(recording, fit);
  const std::vector<std::vector<int>> members = GroupMembers(
      group, static_cast<int>(recording.group_names.size()), {});
  const JointResult* joint = result->joint ? &*result->joint : nullptr;
  StatusOr<AxisTilt> tilt = TiltOf(joint, c, fit, members, options.survey);
  if (!tilt.ok()) return tilt.status();
  const SurveyOptions so = Tilted(options.survey, *tilt);
  Survey survey;
  survey.named_axis = options.survey.pointing_axis;
  survey.pointing_axis = so.pointing_axis;
  if (options.survey.estimate_axis) {
    constexpr double kDeg = 180.0 / M_PI;
    survey.tilt_deg = kDeg * tilt->tilt;
    survey.tilt_sigma_deg = kDeg * tilt->covariance.diagonal().cwiseSqrt();
  }
  survey.reads_gravity = so.reads_gravity;
  survey.groups_fitted = so.fit_groups && joint != nullptr;
  const RefinementResult* refinement = result->refinement();
  const double sigma_m = refinement ? refinement->mag_noise : NAN;
  const double sigma_a = refinement ? refinement->acc_noise : NAN;
  for (size_t i = 0; i < fit.source.size(); ++i) {
    SurveyShot shot =
        MeasureShot(c, result->uncertainty(), fit.mag.col(i), fit.acc.col(i),
                    sigma_m, sigma_a, so);
    shot.sample = fit.source[i];
    shot.group = group[i];
    survey.shots.push_back(shot);
  }
  double spread = 0.0, held_out = 0.0;
  int spread_count = 0, held_out_count = 0;
  for (size_t g = 0; g < members.size(); ++g) {
    SurveyGroup out;
    out.name = recording.group_names[g];
    out.shots = static_cast<int>(members[g].size());
    out.spread_deg = SpreadOf(c, fit, members[g], so);
    if (so.hold_out && joint != nullptr && members[g].size() >= 2) {
      out.held_out_spread_deg =
          HeldOutSpread(recording, options, *result, members, g);
    }
    if (std::isfinite(out.spread_deg)) spread += out.spread_deg, ++spread_count;
    if (std::isfinite(out.held_out_spread_deg)) {
      held_out += out.held_out_spread_deg, ++held_out_count;
    }
    survey.groups.push_back(out);
  }
  if (spread_count > 0) survey.spread_deg = spread / spread_count;
  if (held_out_count > 0) survey.held_out_spread_deg = held_out / held_out_count;
  if (survey.groups_fitted) survey.group_misfit = joint->group_misfit;
  result->survey = std::move(survey);
  return Status::Ok();
}

}  // namespace

const char* MethodName(Method method) {
  switch (method) {
    case Method::kNone:
      return "none";
    case Method::kSeparate:
      return "separate";
    case Method::kTwoStep:
      return "two_step";
    case Method::kJoint:
      return "joint";
    case Method::kMl:
      return "ml";
    case Method::kGyro:
      return "gyro";
  }
  return "unknown";
}

bool ParseMethod(const std::string& name, Method* method) {
  for (Method m : {Method::kNone, Method::kSeparate, Method::kTwoStep,
                   Method::kJoint, Method::kMl, Method::kGyro}) {
    if (name == MethodName(m)) {
      *method = m;
      return true;
    }
  }
  return false;
}

bool CalibrationOptions::restricted() const {
  return models.mag_model != SensorModel::kFull ||
         models.acc_model != SensorModel::kFull || choosing();
}

Status CalibrationOptions::Check() const {
  const TwoStepOptions& t = two_step;
  if (!(t.field_norm > 0) || !(t.gravity_norm > 0) ||
      !std::isfinite(t.field_norm) || !std::isfinite(t.gravity_norm)) {
    return InvalidInput("--field_norm and --gravity_norm must be positive");
  }
  if (t.gauge == Gauge::kMagFrame || t.gauge == Gauge::kAccFrame) {
    return InvalidInput("the frame gauges follow from restricted models; "
                        "choose mag_upper, acc_upper or mag_symmetric");
  }
  const bool refined = method == Method::kJoint || method == Method::kMl ||
                       method == Method::kGyro;
  if (!refined && (restricted() || prior)) {
    return InvalidInput("restricted or auto models and priors need "
                        "--method joint, ml or gyro");
  }
  if ((method == Method::kMl || method == Method::kGyro) && prior) {
    return InvalidInput(std::string("--method ") + MethodName(method) +
                        " does not take a --prior yet (--method joint does)");
  }
  if (!(gyro_noise >= 0.0) || !std::isfinite(gyro_noise)) {
    return InvalidInput("--gyro_noise must be positive (0: estimated)");
  }
  if (!(gyro_bias_walk >= 0.0) || !std::isfinite(gyro_bias_walk)) {
    return InvalidInput("--gyro_bias_walk must be finite and not negative");
  }
  if (choosing() && prior) {
    return InvalidInput("--prior decides the weak parameters itself: give "
                        "the models with it, not auto");
  }
  if (models.mag_model == SensorModel::kFixed &&
      models.acc_model == SensorModel::kFixed) {
    return InvalidInput("both sensors fixed: nothing left to calibrate");
  }
  // A given calibration supplies what a restricted model holds; a full
  // model holds nothing.
  for (const auto& [given, model, choose, sensor] :
       {std::tuple(models.mag_given.has_value(), models.mag_model,
                   choice.choose_mag, "mag"),
        std::tuple(models.acc_given.has_value(), models.acc_model,
                   choice.choose_acc, "acc")}) {
    if (given && model == SensorModel::kFull && !choose) {
      return InvalidInput(std::string("--") + sensor +
                          "_calibration needs a restricted --" + sensor +
                          "_model (symmetric, diagonal, sphere, bias, fixed, "
                          "auto)");
    }
  }
  if (Status s = selection.Check(); !s.ok()) return s;
  if (survey.enabled()) {
    if (method != Method::kJoint && method != Method::kTwoStep) {
      return InvalidInput("survey groups need --method joint or two_step");
    }
    if (choosing()) {
      return InvalidInput("survey groups need the models named: the model "
                          "choice (auto) does not fit groups yet");
    }
    if (std::abs(survey.pointing_axis.norm() - 1.0) > 1e-9) {
      return InvalidInput("the pointing axis must be a unit vector");
    }
    const Gauge gauge =
        ModelGauge(two_step.gauge, models.mag_model, models.acc_model);
    if (gauge != Gauge::kAccUpper && gauge != Gauge::kAccFrame) {
      return InvalidInput("the pointing axis is in the accelerometer's frame: "
                          "give --gauge acc_upper (or a restricted "
                          "--acc_model)");
    }
  }
  return refinement.Check(0);
}

Calibration CalibrationOptions::PriorLike() const {
  Calibration like;
  like.mag_model = models.mag_model;
  like.acc_model = models.acc_model;
  like.gauge = ModelGauge(two_step.gauge, like.mag_model, like.acc_model);
  return like;
}

void CalibrationOptions::SetSurveyDefaults(bool gauge_given,
                                           bool robust_init_given) {
  if (!gauge_given) two_step.gauge = Gauge::kAccUpper;
  if (!robust_init_given) robust.mode = RobustInit::kNever;
}

const RefinementResult* CalibrationResult::refinement() const {
  if (gyro) return &*gyro;
  if (ml) return &*ml;
  if (joint) return &*joint;
  return nullptr;
}

const Uncertainty* CalibrationResult::uncertainty() const {
  const RefinementResult* r = refinement();
  return r != nullptr && !r->uncertainty.names.empty() ? &r->uncertainty
                                                       : nullptr;
}

bool CalibrationResult::SigmaReliable(const std::string& name) const {
  const bool acc_held = decoupling && !decoupling->magnetometer_held;
  const bool mag_held = decoupling && decoupling->magnetometer_held;
  const bool mag = !diagnosis.mag_pull.significant && !acc_held;
  const bool acc = !diagnosis.acc_pull.significant && !mag_held &&
                   (acc_held || !diagnosis.mag_pull.significant);
  if (name.rfind("mag.", 0) == 0) return mag;
  if (name.rfind("acc.", 0) == 0) return acc;
  return mag && acc;
}

bool CalibrationResult::uncertainty_reliable() const {
  return SigmaReliable("");
}

double CalibrationResult::ReportedStddev(const std::string& name,
                                         double stddev) const {
  return stddev == 0.0 || SigmaReliable(name) ? stddev : NAN;
}

std::vector<std::string> CalibrationResult::NamesWithoutSigma() const {
  std::vector<std::string> names;
  const Uncertainty* u = uncertainty();
  if (u == nullptr) return names;
  const auto add = [&](const std::string& name, double stddev) {
    if (!std::isnan(stddev) && std::isnan(ReportedStddev(name, stddev)))
      names.push_back(name);
  };
  const Eigen::VectorXd stddev = u->Stddev();
  for (size_t i = 0; i < u->names.size(); ++i) add(u->names[i], stddev[i]);
  for (const DerivedQuantity& q : derived) add(q.name, q.stddev);
  return names;
}

namespace {

// Below this, and below kRepairSigmas of its sigma, the gyroscope's clock
// offset is not worth pairing the accelerometer again for (seconds; at
// hand-held rates of 1-3 rad/s, 0.1-0.3 deg).
constexpr double kRepairOffset = 2e-3;
constexpr double kRepairSigmas = 4.0;

// Calibrate on a checked recording.
StatusOr<CalibrationResult> FitRecording(const Recording& recording,
                                         const CalibrationOptions& options) {
  CalibrationResult result;
  result.method = options.method;
  if (Status s = SelectStill(recording, options, &result); !s.ok()) return s;
  const SelectedSamples& fit = result.selection.fit;
  if (options.method == Method::kNone || options.method == Method::kSeparate) {
    StageTimer timer(MethodName(options.method), &result.timings);
    StatusOr<Calibration> baseline = options.method == Method::kNone
                                         ? Uncalibrated(fit, options.two_step)
                                         : Separate(fit, options.two_step);
    if (!baseline.ok()) return baseline.status();
    result.calibration = result.start = result.initialisation.calibration =
        *baseline;
    result.initialisation.mag_inlier.assign(fit.mag.cols(), true);
  } else {
    if (Status s = Fit(recording, options, &result); !s.ok()) return s;
  }
  if (!recording.group.empty()) {
    if (Status s = MeasureSurvey(recording, options, &result); !s.ok()) {
      return s;
    }
  }
  LocateRejections(recording, &result);
  if (options.summarize) Summarize(options, &result);
  return result;
}

}  // namespace

StatusOr<CalibrationResult> Calibrate(const Recording& recording,
                                      const CalibrationOptions& options) {
  if (Status s = options.Check(); !s.ok()) return s;
  if (Status s = CheckRecording(recording); !s.ok()) return s;
  if (recording.group.empty() == options.survey.enabled()) {
    return InvalidInput(
        recording.group.empty()
            ? "a pointing axis needs survey shots in groups (--group_column)"
            : "survey shots in groups need the pointing axis "
              "(--pointing_axis)");
  }
  const std::vector<std::vector<int>> groups = GroupMembers(
      recording.group, static_cast<int>(recording.group_names.size()), {});
  for (size_t g = 0; g < groups.size(); ++g) {
    if (groups[g].size() < 2) {
      return InvalidInput("survey group '" + recording.group_names[g] +
                          "' has one shot (sample " +
                          std::to_string(groups[g][0]) +
                          "); a group is two or more shots pointed in one "
                          "direction");
    }
  }
  if (options.method == Method::kGyro &&
      (recording.inertial.gyro.size() == 0 ||
       recording.inertial.time.size() == 0 || recording.time.size() == 0)) {
    return InvalidInput(
        "--method gyro needs a gyroscope (--gyro_input or --gyro_columns) "
        "and the readings' times (--time_column)");
  }
  if (options.method != Method::kGyro) return FitRecording(recording, options);
  CalibrationOptions first_fit = options;
  first_fit.summarize = false;
  StatusOr<CalibrationResult> result = FitRecording(recording, first_fit);
  if (!result.ok()) return result;
  // The accelerometer shares the gyroscope's chip and clock (as
  // --acc_time_offset takes it): paired again at the gyroscope's offset, the
  // still test, the start and both fits run again.
  const double shift = result->gyro->time_offset;
  if (!HasInertialTimes(recording) ||
      !(std::abs(shift) > std::max(kRepairOffset, kRepairSigmas *
                                       result->gyro->time_offset_stddev))) {
    if (options.summarize) Summarize(options, &*result);
    return result;
  }
  Recording shifted = recording;
  ShiftInertial(shift, &shifted);
  // Models chosen on the first pairing are kept: the shift moves the
  // readings by tens of milliseconds, and the choice costs 30 joint fits.
  CalibrationOptions second_fit = options;
  if (result->model_choice) {
    second_fit.models = result->model_choice->models;
    second_fit.choice.choose_mag = second_fit.choice.choose_acc = false;
  }
  StatusOr<CalibrationResult> again = FitRecording(shifted, second_fit);
  if (!again.ok()) {
    // The first fit stands, with the reason.
    if (again.status().code() == StatusCode::kCancelled) return again;
    result->gyro->pairing_note =
        "the accelerometer paired again at the gyroscope's clock offset did "
        "not fit: " + again.status().message();
    if (options.summarize) Summarize(options, &*result);
    return result;
  }
  again->model_choice = std::move(result->model_choice);
  again->full_models_failed = std::move(result->full_models_failed);
  GyroResult& gyro = *again->gyro;
  gyro.acc_shift = shift;
  gyro.time_offset += shift;
  for (StageTime& stage : result->timings) stage.stage += " (first fit)";
  again->timings.insert(again->timings.begin(), result->timings.begin(),
                        result->timings.end());
  return again;
}

}  // namespace fieldcal
