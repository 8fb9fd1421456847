// A calibration in the formats firmware and other tools read (`fieldcal
// export`): ArduPilot and PX4 parameter files, the members of
// Adafruit_Sensor_Calibration (where MotionCal's calibrations are kept), a C
// header, a ROS YAML file and a MATLAB script. The targets differ in formula,
// units, the sign of the offset and the frame; one table in export.cc holds
// each target's convention, checked against the target's own source (cited
// there and in DESIGN.md §9). What a target cannot hold is folded where it
// can be and otherwise dropped, and what that costs is measured.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal::io {

enum class ExportFormat {
  kArdupilot,  ///< ArduPilot .param (COMPASS_*, INS_ACC*)
  kPx4,        ///< PX4 / QGroundControl .params (CAL_MAG0_*, CAL_ACC0_*)
  kMotioncal,  ///< Adafruit_Sensor_Calibration members (C++ statements)
  kCHeader,    ///< fieldcal's model as C constants
  kRosYaml,    ///< imu_calib's YAML (SM, bias), SI units
  kMatlab,     ///< magcal's row-vector convention, a MATLAB script
};

/// Parses a --format name ("ardupilot", "px4", "motioncal", "c_header",
/// "ros_yaml", "matlab"); false if unknown.
bool ParseExportFormat(const std::string& name, ExportFormat* format);
/// The format names, comma separated, for messages.
std::string ExportFormatNames();

/// The units of a calibration's raw readings and of its norms (field_norm,
/// gravity_norm), which the calibration file does not record.
struct CalibrationUnits {
  double mag_in_ut = 1.0;   ///< microtesla per magnetometer unit
  double acc_in_ms2 = 1.0;  ///< m/s^2 per accelerometer unit
};
/// --mag_units: uT, nT, gauss, mgauss; false if unknown.
bool ParseMagUnits(const std::string& name, double* in_ut);
/// --acc_units: m/s2, g (9.80665 m/s^2); false if unknown.
bool ParseAccUnits(const std::string& name, double* in_ms2);

/// What exporting one sensor changed. Its exported model gives v' = A v for
/// the full model's v (both in the export's frame), over every direction v
/// may take. Exact when A is the identity (to rounding).
struct ExportCost {
  std::string dropped;  ///< what the target cannot hold; empty: nothing
  /// max |v' - v| / |v|: the largest singular value of A - I.
  double max_deviation = 0.0;
  /// min and max of |v'| / |v| - 1: A's smallest and largest singular
  /// values less 1.
  double norm_low = 0.0;
  double norm_high = 0.0;
  /// max angle between v' and v, degrees (over 20,000 directions).
  double max_angle_deg = 0.0;
  bool exact() const { return max_deviation <= 1e-12; }
};

struct Export {
  std::string text;  ///< the exported file
  /// The export's frame: its vectors are fieldcal's (`fieldcal apply`'s)
  /// multiplied by this rotation.
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  ExportCost mag, acc;
  /// How far a tilt-compensated heading on a level board may turn, to first
  /// order: the magnetometer's direction error over cos(dip) plus the
  /// accelerometer's times tan(dip), degrees (pitched, the accelerometer's
  /// times tan(pitch) more).
  double heading_bound_deg = 0.0;
  /// What was folded or dropped, what it costs, the target's limits met:
  /// one line each, also comments in `text`.
  std::vector<std::string> notes;
};

/// `calibration` (read from `source`, named in the file and in errors) in
/// `format`. InvalidInput when the calibration cannot be exported truthfully:
/// a magnetometer never calibrated (held at K = I, b = 0); a parameter the
/// recording did not determine (`uncertainty`'s one sigma over 5 % of the
/// parameter's scale, what the diagnosis calls poor); for a target with
/// physical units, norms or gains that do not fit `units` (a normalised
/// calibration, the wrong --mag_units).
StatusOr<Export> ExportCalibration(
    const Calibration& calibration,
    const std::optional<Uncertainty>& uncertainty, ExportFormat format,
    const CalibrationUnits& units, const std::string& source);

}  // namespace fieldcal::io
