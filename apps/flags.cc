#include "apps/flags.h"

#include <cmath>

#include "fieldcal/estimator/gyro.h"
#include "fieldcal/estimator/parallel.h"
#include "fieldcal/io/calibration_file.h"

// Input: the recording (every subcommand that reads one).
DEFINE_string(input, "", "Delimited text file with the magnetometer (and, "
              "without --acc_input, the accelerometer) readings");
DEFINE_string(acc_input, "", "Separate accelerometer file, aligned to the "
              "magnetometer by --time_column (linear interpolation)");
DEFINE_string(mag_columns, "mx,my,mz", "Magnetometer columns: header names "
              "or 0-based indices");
DEFINE_string(acc_columns, "ax,ay,az", "Accelerometer columns: header names "
              "or 0-based indices");
DEFINE_string(time_column, "", "Time column (seconds), by name or 0-based "
              "index; required with --acc_input");
DEFINE_double(acc_time_offset, 0.0, "Seconds added to the --acc_input file's "
              "times before it is aligned to the magnetometer's (positive: "
              "the accelerometer's readings were taken later than its clock "
              "says, as when the magnetometer's stream lags)");
DEFINE_bool(strict_time, false, "Refuse a file whose times do not increase "
            "(default: drop the fewest rows that leave them increasing, "
            "counted in the summary and the file)");

// calibrate (some shared by crlb, simulate and montecarlo).
DEFINE_string(output, "", "Output file (calibrate: the calibration JSON; "
              "without it only the summary is printed; export: without it "
              "or '-', standard output)");
DEFINE_string(method, "joint", "Estimator: two_step (the linear seed-paper "
              "method), joint (Ceres refinement of all 22 parameters), ml "
              "(latent-attitude maximum likelihood, started from joint) or "
              "gyro (ml with the attitudes of consecutive samples tied by "
              "the gyroscope, its bias estimated; needs --gyro_columns and "
              "times)");
DEFINE_double(gyro_noise, 0.0, "--method gyro: white noise of one gyroscope "
              "reading, rad/s per axis (0: estimated from the second "
              "differences of its readings)");
DEFINE_bool(estimate_time_offset, true, "--method gyro: estimate the time "
            "to add to the gyroscope's stamps to put them on the "
            "magnetometer's clock (phones' sensor clocks differ by "
            "milliseconds to tens of them)");
DEFINE_string(gyro_model, "bias", "--method gyro: bias (the readings less "
              "the bias are the rate in the accelerometer's axes) or full "
              "(a matrix too: the gyroscope's scales, non-orthogonality and "
              "the rotation to the accelerometer's axes)");
DEFINE_double(gyro_bias_walk, fieldcal::kGyroBiasWalk, "--method gyro: the "
              "random walk of the gyroscope's bias, rad/s per root second, "
              "its bias then estimated once a second (0: a constant bias; "
              "the default is a consumer MEMS gyroscope's upper end)");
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
             "Threads (0: all cores; more than 4 per core are capped at 4 "
             "per core); the ml solve itself runs on one");

// calibrate: the sensors' models, given calibrations, a prior, the start.
DEFINE_string(mag_model, "full", "Magnetometer parameters estimated: full, "
              "symmetric, diagonal, sphere, bias (K held), fixed (nothing), "
              "or auto (the richest the data determines)");
DEFINE_string(acc_model, "full", "Accelerometer parameters estimated: full, "
              "symmetric, diagonal, sphere, bias (K held), fixed (nothing), "
              "or auto (the richest the data determines)");
DEFINE_string(alignment, "full", "The rotation between the two sensors' "
              "frames: full (estimated) or fixed (taken as aligned: a full "
              "model becomes symmetric, and --model auto tries no full "
              "model)");
DEFINE_string(model, "", "auto: --mag_model auto --acc_model auto, except "
              "for a sensor whose model is given");
DEFINE_string(mag_calibration, "", "Calibration file whose magnetometer K, b "
              "a restricted --mag_model holds or starts from");
DEFINE_string(acc_calibration, "", "Calibration file whose accelerometer K, "
              "b a restricted --acc_model holds or starts from (e.g. the "
              "factory's)");
DEFINE_string(prior, "", "Calibration file whose 'uncertainty' is a Gaussian "
              "prior on the parameters (same gauge and models)");
DEFINE_string(robust_init, "auto", "Robust initialisation of the ellipsoid: "
              "auto (when a consensus fits far better), always, never");

// apply and report.
DEFINE_string(calibration, "", "Calibration file (JSON) written by "
              "'fieldcal calibrate'");

// export.
DEFINE_string(format, "", "export: the target format: ardupilot, px4, "
              "motioncal, c_header, ros_yaml, matlab");
DEFINE_string(mag_units, "uT", "export: units of the calibration's "
              "magnetometer readings and field_norm: uT, nT, gauss, mgauss "
              "(converted for ardupilot, px4, motioncal, ros_yaml)");
DEFINE_string(acc_units, "m/s2", "export: units of the calibration's "
              "accelerometer readings and gravity_norm: m/s2, g");

// compare.
DEFINE_string(calibrations, "", "compare: comma-separated calibration files");
DEFINE_string(peer_input, "",
              "compare: another calibrated magnetometer "
              "stream of the same recording (same times as --input), e.g. "
              "the phone's own");
DEFINE_string(peer_columns, "1,2,3", "compare: its magnetometer columns");
DEFINE_string(peer_bias_columns, "",
              "compare: columns of --input holding "
              "the peer's running hard-iron estimate (e.g. 4,5,6)");
DEFINE_string(reference_attitude, "",
              "compare: reference attitude table "
              "(time, then a row-major rotation sensor -> world)");
DEFINE_string(reference_columns,
              "t_phone_s,r00,r01,r02,r10,r11,r12,r20,r21,r22",
              "compare: the reference's time and nine rotation columns");

// crlb.
DEFINE_string(truth, "",
              "crlb: the true calibration (a calibration file, "
              "e.g. simulate's --truth_output; its 'noise' key gives the "
              "noise levels unless --mag_noise / --acc_noise do)");

// montecarlo.
DEFINE_string(scenario, "seed_paper",
              "montecarlo: seed_paper, tilt45, "
              "tilt20, noise05, noise10, outliers, equator, raw_units, "
              "static_poses, static_poses_scale20, survey, handheld, "
              "handheld_gyro");
DEFINE_int32(runs, 100,
             "montecarlo: seeded simulations (run r uses "
             "--seed + r)");
DEFINE_string(methods, "two_step,joint,ml",
              "montecarlo: comma-separated "
              "methods: none, separate (an ellipsoid fit per sensor), "
              "two_step, joint, ml, gyro (needs a gyroscope: handheld_gyro)");
DEFINE_string(markdown, "", "montecarlo: Markdown table output file");
DEFINE_bool(known_noise, false,
            "montecarlo: give joint and ml the "
            "simulated noise levels instead of estimating them");
DEFINE_bool(correct_bias, true,
            "montecarlo: joint and ml remove their O(sigma^2) bias (false: "
            "the uncorrected estimators, for comparison)");
DEFINE_bool(bound, true,
            "montecarlo: compute the Cramer-Rao bound of each "
            "run (false: RMSE only)");

// simulate (--samples and --seed also montecarlo).
DEFINE_string(truth_output, "", "simulate: the truth, as a calibration file "
              "with the noise levels");
DEFINE_int32(samples, 300, "simulate: sample pairs");
DEFINE_uint64(seed, 1, "simulate: random seed");
DEFINE_double(angle_deg, 53.130102, "simulate: angle between field and "
              "gravity (53.13: the seed paper's h = (0.8, 0, 0.6))");
DEFINE_double(tilt_limit_deg, 180.0, "simulate: largest tilt of the board's "
              "z axis from vertical (180: uniformly random attitudes)");
DEFINE_int32(static_poses, 0, "simulate: number of static poses the samples "
             "are spread over (0: every sample its own attitude)");
DEFINE_double(disturbance_fraction, 0.0, "simulate: fraction of "
              "magnetometer samples magnetically disturbed");
DEFINE_double(motion_fraction, 0.0, "simulate: fraction of accelerometer "
              "samples taken in motion");
DEFINE_bool(random_truth, false, "simulate: random matrices and biases "
            "(from --seed) instead of the default truth");
DEFINE_string(trajectory, "independent", "simulate: independent (each "
              "sample its own random attitude) or handheld (one smooth "
              "rotation at 50 Hz with holds and linear acceleration; "
              "--samples magnetometer samples, the accelerometer and "
              "gyroscope at 200 Hz in --acc_output)");
DEFINE_string(acc_output, "", "simulate --trajectory handheld: the "
              "accelerometer and gyroscope at their own rate, "
              "t,ax,ay,az,gx,gy,gz (rad/s)");
DEFINE_double(held_fraction, 0.13, "simulate --trajectory handheld: "
              "fraction of the time held still");
DEFINE_string(acc_scale_error, "0,0,0", "simulate: x,y,z: each raw "
              "accelerometer axis reads (1 + e) times what it would (0.2: "
              "20 % too much), as an uncalibrated accelerometer does");

// Sample selection: calibrate, report, compare.
DEFINE_string(manifest, "", "batch: CSV table of the devices, one per row: "
              "columns device, input and optionally acc_input and flags (that "
              "device's own calibrate flags, space-separated); relative paths "
              "from the manifest's folder");
DEFINE_string(output_dir, "", "batch: folder for each device's <device>.json "
              "and <device>.html and summary.csv and summary.html");
DEFINE_int32(jobs, 0, "batch: devices calibrated at once, one core each; 0: "
             "as many as the machine has cores");
DEFINE_bool(resume, false, "batch: skip the devices whose calibration file "
            "and report are already in --output_dir");
DEFINE_string(summarize, "", "batch: only write the summary of the devices "
              "in this folder (calibrated elsewhere, say by a scheduler): of "
              "--manifest's devices if given, else of every <device>.json");
DEFINE_bool(timings, false,
            "calibrate: the wall and CPU time of every stage (loading, the "
            "pipeline's stages, writing) as a table on stderr, and under "
            "'timings' in the calibration file (writing excepted)");
DEFINE_bool(select_static, true,
            "Use only still samples (found from the "
            "accelerometer) for the gravity-norm and dot-product residuals; "
            "the field norm uses every sample. With too few still samples "
            "(e.g. simulated random attitudes) every sample is used, with a "
            "note");
DEFINE_double(static_window, 0.0,
              "Window of the still test: seconds with "
              "--time_column, else samples (0: 0.1 s, or 11 samples; static "
              "poses held on purpose: 0.5)");
DEFINE_double(static_threshold, 0.1,
              "Still when the accelerometer's "
              "spread over the window is below this fraction of gravity "
              "(static poses held on purpose: 0.02)");
DEFINE_double(static_norm_threshold, 0.05,
              "Still when |a| is within this "
              "fraction of gravity");
DEFINE_string(gyro_columns, "",
              "Gyroscope columns (names or 0-based indices) in the "
              "accelerometer's file, or in --gyro_input; used by the still "
              "test when given");
DEFINE_string(gyro_input, "", "Separate gyroscope file with a time column "
              "(--time_column, on the accelerometer's clock: "
              "--acc_time_offset shifts it too), interpolated to the "
              "accelerometer's times; needs --acc_input and --gyro_columns. "
              "The accelerometer's readings outside its span are dropped");
DEFINE_double(gyro_threshold, 0.1,
              "Still when the mean angular rate over "
              "the window is below this, gyroscope units (rad/s)");
DEFINE_bool(average_static, false,
            "Average each static interval into one "
            "pose (one sample with all residuals)");
DEFINE_int32(saturation_repeats, 5,
             "A reading counts as clipped when its "
             "axis' extreme value repeats at least this often (0: off)");

DEFINE_string(group_column, "",
              "Survey shots: the column (a header name) whose equal values "
              "mark shots pointed in one direction, each row one still shot; "
              "needs --pointing_axis");
DEFINE_string(free_group, "free",
              "The --group_column value of a shot in no group (an empty "
              "field is one too)");
DEFINE_string(where, "",
              "COLUMN=VALUE: only the rows whose COLUMN (a header name) is "
              "VALUE, e.g. device=BB in a file of several instruments");
DEFINE_string(pointing_axis, "",
              "Survey shots: the instrument's pointing axis (its laser) in "
              "the accelerometer's frame: x, y, z, -x, -y or -z; the gauge "
              "is then acc_upper and --robust_init never, unless given");
DEFINE_bool(acc_reads_gravity, false,
            "Survey shots: the still accelerometer reads gravity itself "
            "(pointing down, as some survey instruments store it), not the "
            "specific force (up); only the reported angles change");
DEFINE_bool(estimate_pointing_axis, true,
            "Survey shots: estimate the pointing axis from the groups, as "
            "two small tilts of --pointing_axis (the laser's misalignment)");
DEFINE_bool(fit_groups, true,
            "Survey shots: fit the groups' common directions (false: score "
            "them only, the joint without groups)");
DEFINE_bool(hold_out_groups, true,
            "Survey shots: also score each group under a fit without its "
            "shots (one more joint fit per group)");

namespace fieldcal::apps {
namespace {

// --pointing_axis, --acc_reads_gravity, --estimate_pointing_axis,
// --fit_groups, --hold_out_groups, and the survey's defaults.
Status SurveyFromFlags(CalibrationOptions* o) {
  if (FLAGS_pointing_axis.empty()) return Status::Ok();
  SurveyOptions& s = o->survey;
  if (!ParsePointingAxis(FLAGS_pointing_axis, &s.pointing_axis)) {
    return InvalidInput("unknown --pointing_axis '" + FLAGS_pointing_axis +
                        "' (x, y, z, -x, -y, -z)");
  }
  s.reads_gravity = FLAGS_acc_reads_gravity;
  s.estimate_axis = FLAGS_estimate_pointing_axis;
  s.fit_groups = FLAGS_fit_groups;
  s.hold_out = FLAGS_hold_out_groups;
  o->SetSurveyDefaults(
      !gflags::GetCommandLineFlagInfoOrDie("gauge").is_default,
      !gflags::GetCommandLineFlagInfoOrDie("robust_init").is_default);
  return Status::Ok();
}

Status ReadGiven(const std::string& path, bool magnetometer,
                 std::optional<SensorCalibration>* given) {
  if (path.empty()) return Status::Ok();
  StatusOr<Calibration> file = io::ReadCalibrationFile(path);
  if (!file.ok()) return file.status();
  *given = magnetometer ? file->mag : file->acc;
  return Status::Ok();
}

// --model, --mag_model, --acc_model, --alignment, --mag_calibration,
// --acc_calibration.
Status ModelsFromFlags(CalibrationOptions* o) {
  if (FLAGS_model != "" && FLAGS_model != "auto") {
    return InvalidInput("unknown --model '" + FLAGS_model + "' (auto)");
  }
  // --model auto leaves a sensor whose model is given alone.
  const auto chosen = [](const char* flag, const std::string& value) {
    return value == "auto" ||
           (FLAGS_model == "auto" &&
            gflags::GetCommandLineFlagInfoOrDie(flag).is_default);
  };
  o->choice.choose_mag = chosen("mag_model", FLAGS_mag_model);
  o->choice.choose_acc = chosen("acc_model", FLAGS_acc_model);
  // Models the user names are kept even where they fail.
  o->choose_when_full_fails =
      FLAGS_model.empty() &&
      gflags::GetCommandLineFlagInfoOrDie("mag_model").is_default &&
      gflags::GetCommandLineFlagInfoOrDie("acc_model").is_default;
  const auto parse = [](bool choose, const std::string& value,
                        SensorModel* model) {
    return choose || ParseSensorModel(value, model);
  };
  ModelOptions& m = o->models;
  if (!parse(o->choice.choose_mag, FLAGS_mag_model, &m.mag_model) ||
      !parse(o->choice.choose_acc, FLAGS_acc_model, &m.acc_model)) {
    return InvalidInput("unknown --mag_model or --acc_model (full, symmetric, "
                        "diagonal, sphere, bias, fixed, auto)");
  }
  if (FLAGS_alignment != "full" && FLAGS_alignment != "fixed") {
    return InvalidInput("unknown --alignment '" + FLAGS_alignment +
                        "' (full, fixed)");
  }
  if (FLAGS_alignment == "fixed") {
    // Symmetric in the common frame: the sensor's shape, no rotation.
    for (SensorModel* model : {&m.mag_model, &m.acc_model}) {
      if (*model == SensorModel::kFull) *model = SensorModel::kSymmetric;
    }
    o->choice.hold_alignment = true;
  }
  if (Status s = ReadGiven(FLAGS_mag_calibration, true, &m.mag_given);
      !s.ok()) {
    return s;
  }
  return ReadGiven(FLAGS_acc_calibration, false, &m.acc_given);
}

// --robust_init.
Status StartFromFlags(CalibrationOptions* o) {
  if (!ParseRobustInit(FLAGS_robust_init, &o->robust.mode)) {
    return InvalidInput("unknown --robust_init '" + FLAGS_robust_init +
                        "' (auto, always, never)");
  }
  return Status::Ok();
}

// --prior, in the gauge and models of the start.
Status PriorFromFlags(CalibrationOptions* o) {
  StatusOr<nlohmann::json> file = io::ReadJsonFile(FLAGS_prior);
  if (!file.ok()) return file.status();
  StatusOr<ParameterPrior> prior =
      io::PriorFromJson(*file, FLAGS_prior, o->PriorLike());
  if (!prior.ok()) return prior.status();
  o->prior = std::move(*prior);
  return Status::Ok();
}

// --method, --gauge, the norms, --loss, --loss_scale, the noise and threads.
Status EstimationFromFlags(CalibrationOptions* o) {
  if (!ParseMethod(FLAGS_method, &o->method) ||
      o->method == Method::kNone || o->method == Method::kSeparate) {
    return InvalidInput("unknown --method '" + FLAGS_method +
                        "' (two_step, joint, ml, gyro)");
  }
  o->gyro_noise = FLAGS_gyro_noise;
  o->estimate_time_offset = FLAGS_estimate_time_offset;
  o->gyro_bias_walk = FLAGS_gyro_bias_walk;
  StatusOr<SensorModel> gyro_model = GyroModelFromFlag();
  if (!gyro_model.ok()) return gyro_model.status();
  o->gyro_model = *gyro_model;
  if (!ParseGauge(FLAGS_gauge, &o->two_step.gauge)) {
    return InvalidInput("unknown --gauge '" + FLAGS_gauge +
                        "' (mag_upper, acc_upper, mag_symmetric)");
  }
  o->two_step.field_norm = FLAGS_field_norm;
  o->two_step.gravity_norm = FLAGS_gravity_norm;
  RefinementOptions& r = o->refinement;
  if (!ParseLoss(FLAGS_loss, &r.loss)) {
    return InvalidInput("unknown --loss '" + FLAGS_loss +
                        "' (none, huber, cauchy, soft_l1, arctan)");
  }
  if (!(FLAGS_loss_scale > 0) || !std::isfinite(FLAGS_loss_scale)) {
    return InvalidInput("--loss_scale must be positive");
  }
  r.loss_scale = FLAGS_loss_scale;
  if (Status s = NoiseFromFlag("mag_noise", FLAGS_mag_noise, &r.mag_noise);
      !s.ok()) {
    return s;
  }
  if (Status s = NoiseFromFlag("acc_noise", FLAGS_acc_noise, &r.acc_noise);
      !s.ok()) {
    return s;
  }
  if (FLAGS_num_threads < 0) {
    return InvalidInput("--num_threads must be >= 0 (0: all cores)");
  }
  r.num_threads = ThreadCount(FLAGS_num_threads);
  return Status::Ok();
}

}  // namespace

StatusOr<SensorModel> GyroModelFromFlag() {
  SensorModel model;
  if (!ParseSensorModel(FLAGS_gyro_model, &model) ||
      (model != SensorModel::kBias && model != SensorModel::kFull)) {
    return InvalidInput("unknown --gyro_model '" + FLAGS_gyro_model +
                        "' (bias, full)");
  }
  return model;
}

Status NoiseFromFlag(const char* name, double flag, double* noise) {
  if (gflags::GetCommandLineFlagInfoOrDie(name).is_default) {
    *noise = 0.0;
    return Status::Ok();
  }
  if (!(flag > 0) || !std::isfinite(flag)) {
    return InvalidInput(std::string("--") + name +
                        " must be positive and finite (or left unset)");
  }
  *noise = flag;
  return Status::Ok();
}

const std::vector<std::string>& SelectionFlagNames() {
  static const std::vector<std::string> kNames = {
      "select_static",         "static_window",     "static_threshold",
      "static_norm_threshold", "gyro_columns",      "gyro_threshold",
      "average_static",        "saturation_repeats"};
  return kNames;
}

io::InputOptions InputOptionsFromFlags() {
  io::InputOptions options;
  options.mag_path = FLAGS_input;
  options.acc_path = FLAGS_acc_input;
  options.mag_columns = FLAGS_mag_columns;
  options.acc_columns = FLAGS_acc_columns;
  options.time_column = FLAGS_time_column;
  options.gyro_columns = FLAGS_gyro_columns;
  options.gyro_path = FLAGS_gyro_input;
  options.strict_time = FLAGS_strict_time;
  options.acc_time_offset = FLAGS_acc_time_offset;
  options.group_column = FLAGS_group_column;
  options.free_group = FLAGS_free_group;
  options.where = FLAGS_where;
  return options;
}

StatusOr<SelectionOptions> SelectionOptionsFromFlags() {
  SelectionOptions options;
  StaticDetectorOptions& d = options.detector;
  if (FLAGS_static_window < 0 || !std::isfinite(FLAGS_static_window)) {
    return InvalidInput("--static_window must be >= 0");
  }
  if (FLAGS_static_window > 0) {
    if (!FLAGS_time_column.empty()) {
      d.window_seconds = FLAGS_static_window;
    } else {
      d.window_samples = static_cast<int>(std::lround(FLAGS_static_window));
    }
  }
  d.stddev_threshold = FLAGS_static_threshold;
  d.norm_threshold = FLAGS_static_norm_threshold;
  d.gyro_threshold = FLAGS_gyro_threshold;
  options.select_static = FLAGS_select_static;
  options.average_static = FLAGS_average_static;
  options.saturation_repeats = FLAGS_saturation_repeats;
  if (Status s = options.Check(); !s.ok()) return s;
  return options;
}

StatusOr<SampleSelection> SelectFromFlags(const io::Recording& recording) {
  StatusOr<SelectionOptions> options = SelectionOptionsFromFlags();
  if (!options.ok()) return options.status();
  return SelectFromRecording(recording, *options);
}

StatusOr<CalibrationOptions> CalibrationOptionsFromFlags() {
  CalibrationOptions o;
  if (Status s = EstimationFromFlags(&o); !s.ok()) return s;
  StatusOr<SelectionOptions> selection = SelectionOptionsFromFlags();
  if (!selection.ok()) return selection.status();
  o.selection = *selection;
  if (Status s = ModelsFromFlags(&o); !s.ok()) return s;
  if (Status s = StartFromFlags(&o); !s.ok()) return s;
  if (Status s = SurveyFromFlags(&o); !s.ok()) return s;
  // Whether a prior fits the method and models is checked before its file
  // is read.
  if (!FLAGS_prior.empty()) o.prior = ParameterPrior();
  if (Status s = o.Check(); !s.ok()) return s;
  if (o.prior) {
    if (Status s = PriorFromFlags(&o); !s.ok()) return s;
  }
  return o;
}

}  // namespace fieldcal::apps
