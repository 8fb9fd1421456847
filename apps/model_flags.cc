#include "apps/model_flags.h"

#include <gflags/gflags.h>

#include "fieldcal/io/calibration_file.h"

DEFINE_string(mag_model, "full", "Magnetometer parameters estimated: full, "
              "symmetric, diagonal, sphere, bias (K held), fixed (nothing), "
              "or auto (the richest the data determines)");
DEFINE_string(acc_model, "full", "Accelerometer parameters estimated: full, "
              "symmetric, diagonal, sphere, bias (K held), fixed (nothing), "
              "or auto (the richest the data determines)");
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

namespace fieldcal::apps {
namespace {

Status ReadGiven(const std::string& path, bool magnetometer, SensorModel model,
                 bool choose, std::optional<SensorCalibration>* given) {
  if (path.empty()) return Status::Ok();
  if (model == SensorModel::kFull && !choose) {
    return InvalidInput(std::string("--") + (magnetometer ? "mag" : "acc") +
                        "_calibration needs a restricted --" +
                        (magnetometer ? "mag" : "acc") +
                        "_model (symmetric, diagonal, sphere, bias, fixed, "
                        "auto)");
  }
  StatusOr<Calibration> file = io::ReadCalibrationFile(path);
  if (!file.ok()) return file.status();
  *given = magnetometer ? file->mag : file->acc;
  return Status::Ok();
}

}  // namespace

StatusOr<ModelSetup> ModelSetupFromFlags(Gauge gauge) {
  ModelSetup setup;
  setup.models.gauge = gauge;
  if (FLAGS_model != "" && FLAGS_model != "auto") {
    return InvalidInput("unknown --model '" + FLAGS_model + "' (auto)");
  }
  // --model auto leaves a sensor whose model is given alone.
  const auto chosen = [](const char* flag, const std::string& value) {
    return value == "auto" ||
           (FLAGS_model == "auto" &&
            gflags::GetCommandLineFlagInfoOrDie(flag).is_default);
  };
  setup.choice.choose_mag = chosen("mag_model", FLAGS_mag_model);
  setup.choice.choose_acc = chosen("acc_model", FLAGS_acc_model);
  const auto parse = [](bool choose, const std::string& value,
                        SensorModel* model) {
    return choose || ParseSensorModel(value, model);
  };
  if (!parse(setup.choice.choose_mag, FLAGS_mag_model, &setup.models.mag_model) ||
      !parse(setup.choice.choose_acc, FLAGS_acc_model, &setup.models.acc_model)) {
    return InvalidInput("unknown --mag_model or --acc_model (full, symmetric, "
                        "diagonal, sphere, bias, fixed, auto)");
  }
  if (setup.models.mag_model == SensorModel::kFixed &&
      setup.models.acc_model == SensorModel::kFixed) {
    return InvalidInput("both sensors fixed: nothing left to calibrate");
  }
  if (Status s = ReadGiven(FLAGS_mag_calibration, true,
                           setup.models.mag_model, setup.choice.choose_mag,
                           &setup.models.mag_given);
      !s.ok()) {
    return s;
  }
  if (Status s = ReadGiven(FLAGS_acc_calibration, false,
                           setup.models.acc_model, setup.choice.choose_acc,
                           &setup.models.acc_given);
      !s.ok()) {
    return s;
  }
  if (FLAGS_robust_init == "auto") {
    setup.robust.mode = RobustInit::kAuto;
  } else if (FLAGS_robust_init == "always") {
    setup.robust.mode = RobustInit::kAlways;
  } else if (FLAGS_robust_init == "never") {
    setup.robust.mode = RobustInit::kNever;
  } else {
    return InvalidInput("unknown --robust_init '" + FLAGS_robust_init +
                        "' (auto, always, never)");
  }
  setup.prior_path = FLAGS_prior;
  if (setup.choosing() && !setup.prior_path.empty()) {
    return InvalidInput("--prior decides the weak parameters itself: give "
                        "the models with it, not auto");
  }
  return setup;
}

}  // namespace fieldcal::apps
