// fieldcal calibrate: recording in, calibration file and summary out.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <thread>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/commands.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"
#include "apps/sample_selection.h"
#include "apps/summary.h"
#include "fieldcal/estimator/derived.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/ml.h"
#include "fieldcal/estimator/models.h"
#include "fieldcal/estimator/sample_ranges.h"
#include "apps/model_flags.h"

DEFINE_string(output, "", "Output file (calibrate: the calibration JSON; "
              "none: only the summary is printed)");
DEFINE_string(method, "joint", "Estimator: two_step (the linear seed-paper "
              "method), joint (Ceres refinement of all 22 parameters) or ml "
              "(latent-attitude maximum likelihood, started from joint)");
DEFINE_string(gauge, "mag_upper", "How the common rotation is fixed: "
              "mag_upper, acc_upper or mag_symmetric");
DEFINE_double(field_norm, 1.0, "Magnitude of the field in output units "
              "(e.g. 47.06 for uT)");
DEFINE_double(gravity_norm, 1.0, "Magnitude of gravity in output units "
              "(e.g. 9.80665 for m/s^2)");
DEFINE_string(loss, "huber", "Robust loss: none, huber, cauchy, soft_l1, "
              "arctan");
DEFINE_double(loss_scale, 3.0, "Where the loss starts to down-weight, in "
              "sigmas of the normalised residual");
DEFINE_double(mag_noise, -1.0, "Magnetometer noise stddev per axis, raw "
              "units (calibrate: unset = estimated; simulate: unset = 0.01)");
DEFINE_double(acc_noise, -1.0, "Accelerometer noise stddev per axis, raw "
              "units (calibrate: unset = estimated; simulate: unset = 0.01)");
DEFINE_string(rejected_output, "", "CSV file listing the samples the robust "
              "loss treated as outliers");
DEFINE_int32(num_threads, 0,
             "Threads (0: all cores); the ml solve itself runs on one");
DECLARE_string(input);

namespace fieldcal::apps {
namespace {

Status ParseOptions(TwoStepOptions* two_step, JointOptions* joint) {
  if (!ParseGauge(FLAGS_gauge, &two_step->gauge)) {
    return InvalidInput("unknown --gauge '" + FLAGS_gauge +
                        "' (mag_upper, acc_upper, mag_symmetric)");
  }
  if (!(FLAGS_field_norm > 0) || !(FLAGS_gravity_norm > 0) ||
      !std::isfinite(FLAGS_field_norm) || !std::isfinite(FLAGS_gravity_norm)) {
    return InvalidInput("--field_norm and --gravity_norm must be positive");
  }
  two_step->field_norm = FLAGS_field_norm;
  two_step->gravity_norm = FLAGS_gravity_norm;
  if (!ParseLoss(FLAGS_loss, &joint->loss)) {
    return InvalidInput("unknown --loss '" + FLAGS_loss +
                        "' (none, huber, cauchy, soft_l1, arctan)");
  }
  if (!(FLAGS_loss_scale > 0) || !std::isfinite(FLAGS_loss_scale)) {
    return InvalidInput("--loss_scale must be positive");
  }
  joint->loss_scale = FLAGS_loss_scale;
  joint->mag_noise = std::max(0.0, FLAGS_mag_noise);
  joint->acc_noise = std::max(0.0, FLAGS_acc_noise);
  if (FLAGS_num_threads < 0) {
    return InvalidInput("--num_threads must be >= 0 (0: all cores)");
  }
  joint->num_threads = ThreadCount(FLAGS_num_threads);
  return Status::Ok();
}

MlOptions MlOptionsFrom(const JointOptions& joint) {
  MlOptions ml;
  ml.loss = joint.loss;
  ml.loss_scale = joint.loss_scale;
  ml.mag_noise = joint.mag_noise;
  ml.acc_noise = joint.acc_noise;
  ml.mag_used = joint.mag_used;
  ml.acc_used = joint.acc_used;
  ml.num_threads = joint.num_threads;
  return ml;
}

// The ML result in the report's place for a refinement.
void CopyRefinement(const MlResult& ml, JointResult* out) {
  out->calibration = ml.calibration;
  out->mag_noise = ml.mag_noise;
  out->acc_noise = ml.acc_noise;
  out->noise_estimated = ml.noise_estimated;
  out->uncertainty = ml.uncertainty;
  out->rejected = ml.rejected;
  out->iterations += ml.iterations;
  out->solves += ml.solves;
  out->solve_seconds += ml.solve_seconds;
  out->covariance_seconds = ml.covariance_seconds;
}

std::string RejectedCsv(const io::Recording& recording,
                        const std::vector<int>& rejected) {
  std::ostringstream out;
  out.precision(17);
  out << "sample,line" << (recording.time.size() ? ",t" : "") << "\n";
  for (int i : rejected) {
    out << i << "," << recording.mag_lines[i];
    if (recording.time.size()) out << "," << recording.time[i];
    out << "\n";
  }
  return out.str();
}

SampleOrigin OriginOf(const SelectedSamples& fit,
                      const io::Recording& recording) {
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

}  // namespace

int RunCalibrate() {
  TwoStepOptions two_step_options;
  JointOptions joint_options;
  if (Status s = ParseOptions(&two_step_options, &joint_options); !s.ok()) {
    return Fail(s);
  }
  if (FLAGS_method != "two_step" && FLAGS_method != "joint" &&
      FLAGS_method != "ml") {
    return Fail(InvalidInput("unknown --method '" + FLAGS_method +
                             "' (two_step, joint, ml)"));
  }
  StatusOr<ModelSetup> setup = ModelSetupFromFlags(two_step_options.gauge);
  if (!setup.ok()) return Fail(setup.status());
  const bool restricted = setup->models.mag_model != SensorModel::kFull ||
                          setup->models.acc_model != SensorModel::kFull ||
                          setup->choosing();
  if (FLAGS_method == "two_step" && (restricted || !setup->prior_path.empty())) {
    return Fail(InvalidInput("restricted or auto models and priors need "
                             "--method joint or ml"));
  }
  if (FLAGS_method == "ml" && !setup->prior_path.empty()) {
    return Fail(InvalidInput("--method ml does not take a --prior yet "
                             "(--method joint does)"));
  }
  if (FLAGS_input.empty()) return Fail(InvalidInput("--input is required"));
  StatusOr<io::Recording> recording = io::LoadRecording(InputOptionsFromFlags());
  if (!recording.ok()) return Fail(recording.status());
  VLOG(1) << "read " << recording->mag.cols() << " sample pairs";

  StatusOr<SampleSelection> selection =
      SelectFromFlags(InputOptionsFromFlags(), *recording);
  if (!selection.ok()) return Fail(selection.status());
  // The note goes to the summary and the diagnosis: stderr carries one line,
  // and only for a failure.
  if (!selection->note.empty()) VLOG(1) << selection->note;
  const SelectedSamples& fit = selection->fit;
  const SampleOrigin origin = OriginOf(fit, *recording);
  setup->robust.origin = origin;

  StatusOr<RobustTwoStep> robust = CalibrateTwoStepRobust(
      fit.mag, fit.acc, fit.acc_used, two_step_options, setup->robust);
  if (!robust.ok()) return Fail(robust.status());
  std::vector<bool> init_rejected(robust->mag_inlier.size());
  for (size_t i = 0; i < init_rejected.size(); ++i) {
    init_rejected[i] = !robust->mag_inlier[i];
  }
  joint_options.acc_used = fit.acc_used;
  if (robust->robust) joint_options.mag_used = robust->mag_inlier;
  std::optional<ModelChoice> choice;
  if (setup->choosing()) {
    VLOG(1) << "choosing the models";
    StatusOr<ModelChoice> chosen =
        ChooseModels(fit.mag, fit.acc, robust->calibration, setup->models,
                     setup->choice, joint_options);
    if (!chosen.ok()) return Fail(chosen.status());
    choice = *chosen;
    setup->models = chosen->models;
  }
  StatusOr<Calibration> two_step = InitializeModels(
      robust->calibration, fit.mag, fit.acc, robust->mag_inlier, fit.acc_used,
      setup->models);
  if (!two_step.ok()) return Fail(two_step.status());
  if (!setup->prior_path.empty()) {
    StatusOr<ParameterPrior> prior =
        io::ReadPriorFile(setup->prior_path, *two_step);
    if (!prior.ok()) return Fail(prior.status());
    joint_options.prior = *prior;
  }

  CalibrationReport report;
  std::vector<io::OutputFile> outputs;  // written together at the end
  report.method = FLAGS_method;
  report.calibration = *two_step;
  report.samples_used = static_cast<int>(std::count(
      selection->mag_saturated.begin(), selection->mag_saturated.end(), false));
  report.samples_still = selection->num_still;
  report.samples_saturated = selection->num_saturated;
  report.static_intervals = static_cast<int>(selection->intervals.size());
  report.selection_note = selection->note;
  report.before = ComputeResidualRms(fit, robust->calibration);
  report.init_note = robust->reason;
  report.init_rejected = static_cast<int>(
      std::count(init_rejected.begin(), init_rejected.end(), true));
  report.init_rejected_ranges = FlaggedRanges(init_rejected, origin);
  report.model_choice = choice;
  report.after = report.before;
  if (FLAGS_method != "two_step") {
    VLOG(1) << "joint refinement of the two-step solution";
    StatusOr<JointResult> joint =
        CalibrateJoint(fit.mag, fit.acc, *two_step, joint_options);
    if (!joint.ok()) return Fail(joint.status());
    if (FLAGS_method == "ml") {
      VLOG(1) << "latent-attitude maximum likelihood from the joint solution";
      StatusOr<MlResult> ml =
          CalibrateMl(fit.mag, fit.acc, joint->calibration, MlOptionsFrom(joint_options));
      if (!ml.ok()) return Fail(ml.status());
      CopyRefinement(*ml, &*joint);
    }
    std::vector<bool> rejected(fit.mag.cols(), false);
    for (int& i : joint->rejected) {
      rejected[i] = true;
      i = fit.source[i];  // recording samples
    }
    report.rejected_ranges = FlaggedRanges(rejected, origin);
    report.joint = *joint;
    report.calibration = joint->calibration;
    report.after = ComputeResidualRms(fit, joint->calibration);
    if (!FLAGS_rejected_output.empty()) {
      outputs.push_back(
          {FLAGS_rejected_output, RejectedCsv(*recording, joint->rejected)});
    }
  }
  report.diagnosis = DiagnoseSelection(
      *selection, report.calibration,
      report.joint && !report.joint->uncertainty.names.empty()
          ? &report.joint->uncertainty
          : nullptr,
      report.joint ? static_cast<int>(report.joint->rejected.size()) : 0);
  report.loss = FLAGS_method != "two_step" ? FLAGS_loss : "none";
  report.loss_scale = FLAGS_loss_scale;
  if (!FLAGS_output.empty()) {
    outputs.push_back({FLAGS_output, ReportToJson(report).dump(2) + "\n"});
  }
  if (Status s = io::WriteFilesAtomically(outputs); !s.ok()) return Fail(s);
  PrintSummary(report, std::cout);
  return 0;
}

}  // namespace fieldcal::apps
