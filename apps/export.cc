// fieldcal export: a calibration file in a firmware's or tool's own format.
#include "fieldcal/io/export.h"

#include <iostream>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/io/calibration_file.h"

namespace fieldcal::apps {

namespace {

// The file's uncertainty.reliable (calibrate writes it), or null.
const nlohmann::json* Reliability(const nlohmann::json& file) {
  if (!file.is_object() || !file.contains("uncertainty")) return nullptr;
  const nlohmann::json& u = file.at("uncertainty");
  if (!u.is_object() || !u.contains("reliable")) return nullptr;
  return &u.at("reliable");
}

}  // namespace

int RunExport() {
  if (FLAGS_calibration.empty() || FLAGS_format.empty()) {
    return Fail(InvalidInput("export needs --calibration and --format (" +
                             io::ExportFormatNames() + ")"));
  }
  io::ExportFormat format;
  if (!io::ParseExportFormat(FLAGS_format, &format)) {
    return Fail(InvalidInput("unknown --format '" + FLAGS_format + "' (" +
                             io::ExportFormatNames() + ")"));
  }
  io::CalibrationUnits units;
  if (!io::ParseMagUnits(FLAGS_mag_units, &units.mag_in_ut)) {
    return Fail(InvalidInput("unknown --mag_units '" + FLAGS_mag_units +
                             "' (uT, nT, gauss, mgauss)"));
  }
  if (!io::ParseAccUnits(FLAGS_acc_units, &units.acc_in_ms2)) {
    return Fail(InvalidInput("unknown --acc_units '" + FLAGS_acc_units +
                             "' (m/s2, g)"));
  }
  StatusOr<nlohmann::json> file = io::ReadJsonFile(FLAGS_calibration);
  if (!file.ok()) return Fail(file.status());
  if (const nlohmann::json* reliable = Reliability(*file);
      reliable != nullptr && *reliable == false) {
    return Fail(InvalidInput(
        FLAGS_calibration +
        ": its diagnosis marks the uncertainty unreliable (diagnosis."
        "norm_pull: a sensor is pulled off its own norm beyond chance); an "
        "export would carry numbers the data contradict: recalibrate away "
        "from magnetic disturbances, or with --model auto"));
  }
  StatusOr<Calibration> calibration =
      io::CalibrationFromJson(*file, FLAGS_calibration);
  if (!calibration.ok()) return Fail(calibration.status());
  StatusOr<std::optional<Uncertainty>> uncertainty =
      io::UncertaintyFromJson(*file, FLAGS_calibration);
  if (!uncertainty.ok()) return Fail(uncertainty.status());
  StatusOr<io::Export> exported = io::ExportCalibration(
      *calibration, *uncertainty, format, units, FLAGS_calibration);
  if (!exported.ok()) return Fail(exported.status());

  const std::string output = FLAGS_output.empty() ? "-" : FLAGS_output;
  if (Status s = WriteOutputs({{output, exported->text}}); !s.ok()) {
    return Fail(s);
  }
  // What was dropped and what it costs, also in the file's comments.
  for (const std::string& note : exported->notes) {
    std::cerr << "export " << FLAGS_format << ": " << note << "\n";
  }
  return 0;
}

}  // namespace fieldcal::apps
