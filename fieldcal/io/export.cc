#include "fieldcal/io/export.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <tuple>
#include <utility>

#include <Eigen/SVD>

#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/parameters.h"

namespace fieldcal::io {
namespace {

// What a target's model holds of one sensor's matrix.
enum class Holds {
  kFull,       // any 3 x 3 matrix
  kSymmetric,  // a symmetric matrix: soft iron without a rotation
  kDiagonal,   // per-axis scale factors
  kOffsets,    // no matrix (the identity): offsets only
};

// A calibration as a target applies it, per sensor v = K (u - b): K what the
// target holds, in the export's frame; b in the target's units with
// fieldcal's sign (each writer gives it its target's); norms in the target's
// units.
struct Target {
  SensorCalibration mag, acc;
  double field_norm = 0.0;
  double gravity_norm = 0.0;
  double angle_deg = 0.0;
};

// Writes a target's formula, with the source it was checked against, and its
// values; adds to `notes` what the target's own limits make of them.
using Writer = void (*)(const Target& t, std::vector<std::string>* notes,
                        std::ostream& out);

struct Convention {
  ExportFormat format;
  const char* name;     // --format
  const char* title;    // the file's first line
  const char* comment;  // the format's comment leader
  Holds mag, acc;
  // The output frame: the accelerometer's own axes (for a target whose
  // accelerometer model cannot rotate), else the calibration file's (the
  // vectors of `fieldcal apply`).
  bool accelerometer_frame;
  // Target units per microtesla and per m/s^2, with their names; 0: the
  // calibration's own units, unconverted.
  double mag_per_ut;
  const char* mag_unit;
  double acc_per_ms2;
  const char* acc_unit;
  Writer write;
};

constexpr char kAxes[] = "XYZ";

// 15 significant digits: a value read back is the one written to 1e-15.
std::string Num(double x) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.15g", x);
  return text;
}

std::string Fixed(double x, int decimals) {
  char text[48];
  std::snprintf(text, sizeof(text), "%.*f", decimals, x);
  return text;
}

std::string Row(const Eigen::Matrix3d& K, int r, const char* separator) {
  return Num(K(r, 0)) + separator + Num(K(r, 1)) + separator + Num(K(r, 2));
}

// ArduPilot (ArduPilot/ardupilot). Compass: libraries/AP_Compass/
// AP_Compass_Backend.cpp, correct_field(), adds the offsets, multiplies by
// the scale factor (COMPASS_SCALE, when within its limits) and then by the
// symmetric [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z], [ODI_Y, ODI_Z,
// DIA_Z]]: m = M (s (u + OFS)), so OFS = -b, in milligauss
// (libraries/AP_Compass/AP_Compass.cpp: @Units mGauss), on the field after
// rotate_field() (AHRS_ORIENTATION for an internal compass, COMPASS_ORIENT
// for an external one). libraries/AP_Arming/AP_Arming.cpp refuses to arm
// when |OFS| exceeds COMPASS_OFFS_MAX (default 1800). Accelerometer:
// libraries/AP_InertialSensor/AP_InertialSensor_Backend.cpp,
// _rotate_and_correct_accel(), subtracts the offset and multiplies each axis
// by its scale before AHRS_ORIENTATION: a = SCAL o (u - OFFS), OFFS = +b in
// m/s/s (AP_InertialSensor_Params.cpp: @Range -3.5 3.5, SCAL 0.8 1.2).
void WriteArdupilot(const Target& t, std::vector<std::string>* notes,
                    std::ostream& out) {
  out << "# ArduPilot applies m = M (COMPASS_SCALE (u + COMPASS_OFS)), mGauss, "
         "M = [[DIA_X ODI_X ODI_Y] [ODI_X DIA_Y ODI_Z] [ODI_Y ODI_Z DIA_Z]]\n"
         "#   (libraries/AP_Compass/AP_Compass_Backend.cpp, correct_field), "
         "u after the compass orientation (AHRS_ORIENTATION, or COMPASS_ORIENT "
         "for an external compass);\n"
         "# and a = INS_ACCSCAL o (u - INS_ACCOFFS), m/s/s "
         "(libraries/AP_InertialSensor/AP_InertialSensor_Backend.cpp, "
         "_rotate_and_correct_accel), u before AHRS_ORIENTATION.\n";
  const auto param = [&out](const std::string& name, double value) {
    out << name << "," << Num(value) << "\n";
  };
  for (int i = 0; i < 3; ++i) {
    param(std::string("COMPASS_OFS_") + kAxes[i], -t.mag.b[i]);
  }
  for (int i = 0; i < 3; ++i) {
    param(std::string("COMPASS_DIA_") + kAxes[i], t.mag.K(i, i));
  }
  param("COMPASS_ODI_X", t.mag.K(0, 1));
  param("COMPASS_ODI_Y", t.mag.K(0, 2));
  param("COMPASS_ODI_Z", t.mag.K(1, 2));
  param("COMPASS_SCALE", 1.0);
  for (int i = 0; i < 3; ++i) {
    param(std::string("INS_ACCOFFS_") + kAxes[i], t.acc.b[i]);
  }
  for (int i = 0; i < 3; ++i) {
    param(std::string("INS_ACCSCAL_") + kAxes[i], t.acc.K(i, i));
  }
  if (t.mag.b.norm() > 1800) {
    notes->push_back("COMPASS_OFS is " + Fixed(t.mag.b.norm(), 0) +
                     " mGauss long, over COMPASS_OFFS_MAX's default 1800 "
                     "(range 500-3000): ArduPilot's arming check refuses it "
                     "(\"Compass offsets too high\")");
  }
  if (t.acc.b.cwiseAbs().maxCoeff() > 3.5) {
    notes->push_back(
        "INS_ACCOFFS is outside its documented range, -3.5 to "
        "3.5 m/s/s");
  }
  if ((t.acc.K.diagonal().array() < 0.8).any() ||
      (t.acc.K.diagonal().array() > 1.2).any()) {
    notes->push_back("INS_ACCSCAL is outside its documented range, 0.8 to 1.2");
  }
}

// PX4 (PX4/PX4-Autopilot). src/lib/sensor_calibration/Magnetometer.hpp,
// Correct(): _rotation * (_scale * (data - _offset)) (with the power
// compensation CAL_MAG0_{X,Y,Z}COMP, left alone): v = R S (u - OFF), OFF =
// +b, in gauss (msg/SensorMag.msg); Magnetometer.cpp fills the symmetric S
// from SCALE (the diagonal, set_scale) and ODIAG (set_offdiagonal: X -> S01,
// Y -> S02, Z -> S12); Utilities.cpp names them CAL_MAG0_{X,Y,Z}{OFF,SCALE,
// ODIAG}. Accelerometer.hpp, Correct(): _rotation * ((data - _thermal_offset
// - _offset) o _scale): a = R (SCALE o (u - OFF)), OFF = +b in m/s^2
// (msg/SensorAccel.msg). R (CAL_MAG0_ROT or SENS_BOARD_ROT) comes after the
// calibration and is not set here. The file is QGroundControl's parameter
// file (tab separated; type 9, MAV_PARAM_TYPE_REAL32).
void WritePx4(const Target& t, std::vector<std::string>*, std::ostream& out) {
  out << "# PX4 applies v = R S (u - CAL_MAG0_OFF), gauss, S = [[XSCALE "
         "XODIAG YODIAG] [XODIAG YSCALE ZODIAG] [YODIAG ZODIAG ZSCALE]]\n"
         "#   (src/lib/sensor_calibration/Magnetometer.hpp Correct, "
         "Magnetometer.cpp set_offdiagonal);\n"
         "# and a = R (CAL_ACC0_SCALE o (u - CAL_ACC0_OFF)), m/s^2 "
         "(src/lib/sensor_calibration/Accelerometer.hpp Correct).\n"
         "# R (CAL_MAG0_ROT, SENS_BOARD_ROT) follows the calibration and is "
         "not set here. The values are those of the sensors\n"
         "# CAL_MAG0_ID and CAL_ACC0_ID name, not set here: keep the "
         "vehicle's (calibrate once in QGroundControl to bind them).\n"
         "#\n"
         "# Vehicle-Id Component-Id Name Value Type\n";
  const auto param = [&out](const std::string& name, double value) {
    out << "1\t1\t" << name << "\t" << Num(value) << "\t9\n";
  };
  for (int i = 0; i < 3; ++i) {
    param(std::string("CAL_MAG0_") + kAxes[i] + "OFF", t.mag.b[i]);
  }
  for (int i = 0; i < 3; ++i) {
    param(std::string("CAL_MAG0_") + kAxes[i] + "SCALE", t.mag.K(i, i));
  }
  param("CAL_MAG0_XODIAG", t.mag.K(0, 1));
  param("CAL_MAG0_YODIAG", t.mag.K(0, 2));
  param("CAL_MAG0_ZODIAG", t.mag.K(1, 2));
  for (int i = 0; i < 3; ++i) {
    param(std::string("CAL_ACC0_") + kAxes[i] + "OFF", t.acc.b[i]);
  }
  for (int i = 0; i < 3; ++i) {
    param(std::string("CAL_ACC0_") + kAxes[i] + "SCALE", t.acc.K(i, i));
  }
}

// Adafruit_Sensor_Calibration (adafruit/Adafruit_Sensor_Calibration), where
// MotionCal's calibrations are kept: Adafruit_Sensor_Calibration.cpp,
// calibrate(), subtracts mag_hardiron and multiplies by mag_softiron, row
// major (x = mx * softiron[0] + my * softiron[1] + mz * softiron[2]), and
// subtracts accel_zerog from the acceleration: m = S (u - hardiron),
// hardiron = +b in uT, a = u - zerog, zerog = +b in m/s^2 (the units of
// Adafruit_Sensor's sensors_event_t). mag_field (uT) is the expected field
// (Adafruit_Sensor_Calibration_SDFat.cpp stores it with the rest). Written
// as statements for a sketch, as the library's
// examples/sensor_calibration_write does: its JSON file takes no comments.
void WriteMotioncal(const Target& t, std::vector<std::string>*,
                    std::ostream& out) {
  out << "// Adafruit_Sensor_Calibration::calibrate() applies m = mag_softiron "
         "(u - mag_hardiron), uT, mag_softiron row major,\n"
         "// and a = u - accel_zerog, m/s^2 (Adafruit_Sensor_Calibration.cpp). "
         "Set these on the calibration object\n"
         "// (cal, as in examples/sensor_calibration_write), then "
         "cal.saveCalibration(); gyro_zerorate is left alone.\n";
  for (int i = 0; i < 3; ++i) {
    out << "cal.mag_hardiron[" << i << "] = " << Num(t.mag.b[i]) << ";\n";
  }
  for (int i = 0; i < 9; ++i) {
    out << "cal.mag_softiron[" << i << "] = " << Num(t.mag.K(i / 3, i % 3))
        << ";\n";
  }
  out << "cal.mag_field = " << Num(t.field_norm) << ";\n";
  for (int i = 0; i < 3; ++i) {
    out << "cal.accel_zerog[" << i << "] = " << Num(t.acc.b[i]) << ";\n";
  }
}

// fieldcal's own model as C constants: v = K (u - b), K row major. The type
// is float unless the includer defines FIELDCAL_REAL (double for the last
// digits).
void WriteCHeader(const Target& t, std::vector<std::string>*,
                  std::ostream& out) {
  out << "// v = K (u - b) per sensor: "
         "v[i] = sum_j K[i][j] * (u[j] - b[j]).\n"
         "#ifndef FIELDCAL_CALIBRATION_H_\n"
         "#define FIELDCAL_CALIBRATION_H_\n"
         "#ifndef FIELDCAL_REAL\n"
         "#define FIELDCAL_REAL float\n"
         "#endif\n";
  for (const auto& [name, s] :
       {std::pair<const char*, const SensorCalibration*>{"MAG", &t.mag},
        {"ACC", &t.acc}}) {
    out << "static const FIELDCAL_REAL FIELDCAL_" << name << "_K[3][3] = {\n";
    for (int r = 0; r < 3; ++r) {
      out << "    {" << Row(s->K, r, ", ") << "}" << (r < 2 ? "," : "") << "\n";
    }
    out << "};\nstatic const FIELDCAL_REAL FIELDCAL_" << name << "_B[3] = {"
        << Num(s->b[0]) << ", " << Num(s->b[1]) << ", " << Num(s->b[2])
        << "};\n";
  }
  out << "static const FIELDCAL_REAL FIELDCAL_FIELD_NORM = "
      << Num(t.field_norm) << ";\n"
      << "static const FIELDCAL_REAL FIELDCAL_GRAVITY_NORM = "
      << Num(t.gravity_norm) << ";\n"
      << "static const FIELDCAL_REAL FIELDCAL_ANGLE_DEG = " << Num(t.angle_deg)
      << ";  // between field and specific force\n"
      << "#endif  // FIELDCAL_CALIBRATION_H_\n";
}

// ROS. The accelerometer as imu_calib reads it (dpkoch/imu_calib,
// src/accel_calib/accel_calib.cpp: loadCalib() takes SM, 9 values row
// major, and bias, 3; applyCalib() gives SM * raw - bias): SM = K, bias =
// K b, the offset after the matrix. The magnetometer in the same form under
// `magnetometer`, in tesla, the unit of sensor_msgs/MagneticField
// (ros/common_msgs, sensor_msgs/msg/MagneticField.msg).
void WriteRosYaml(const Target& t, std::vector<std::string>*,
                  std::ostream& out) {
  out << "# corrected = SM raw - bias (SM row major), as imu_calib applies it "
         "(dpkoch/imu_calib, src/accel_calib/accel_calib.cpp):\n"
         "# the accelerometer at the top level (m/s^2, sensor_msgs/Imu), the "
         "magnetometer under magnetometer (tesla, "
         "sensor_msgs/MagneticField).\n";
  const auto block = [&out](const SensorCalibration& s, const char* indent) {
    const Eigen::Vector3d bias = s.K * s.b;
    out << indent << "SM: [" << Row(s.K, 0, ", ") << ", " << Row(s.K, 1, ", ")
        << ", " << Row(s.K, 2, ", ") << "]\n"
        << indent << "bias: [" << Num(bias[0]) << ", " << Num(bias[1]) << ", "
        << Num(bias[2]) << "]\n";
  };
  block(t.acc, "");
  out << "magnetometer:\n";
  block(t.mag, "  ");
  out << "field_norm: " << Num(t.field_norm) << "  # tesla\n"
      << "gravity_norm: " << Num(t.gravity_norm) << "  # m/s^2\n"
      << "angle_deg: " << Num(t.angle_deg)
      << "  # between field and specific force\n";
}

// MATLAB. magcal (Navigation Toolbox, https://www.mathworks.com/help/nav/ref/
// magcal.html): [A, b, expmfs] = magcal(D), calibrated C = (D - b) * A with
// the readings as rows, so A = K^T and b = b; expmfs the field's magnitude.
// The accelerometer in the same convention.
void WriteMatlab(const Target& t, std::vector<std::string>*,
                 std::ostream& out) {
  out << "% magcal's convention (https://www.mathworks.com/help/nav/ref/"
         "magcal.html): C = (D - b) * A, one reading per row of D.\n";
  for (const auto& [name, s] :
       {std::pair<const char*, const SensorCalibration*>{"mag", &t.mag},
        {"acc", &t.acc}}) {
    const Eigen::Matrix3d A = s->K.transpose();
    out << name << "_A = [" << Row(A, 0, " ") << "; " << Row(A, 1, " ") << "; "
        << Row(A, 2, " ") << "];\n"
        << name << "_b = [" << Num(s->b[0]) << " " << Num(s->b[1]) << " "
        << Num(s->b[2]) << "];\n";
  }
  out << "mag_expmfs = " << Num(t.field_norm) << ";\n"
      << "acc_norm = " << Num(t.gravity_norm) << ";\n"
      << "angle_deg = " << Num(t.angle_deg)
      << ";  % between field and specific force\n";
}

// The conventions, one row per target (DESIGN.md §9).
const std::vector<Convention>& Conventions() {
  static const std::vector<Convention> kConventions = {
      {ExportFormat::kArdupilot, "ardupilot", "ArduPilot parameters (.param)",
       "#", Holds::kSymmetric, Holds::kDiagonal, true, 10.0, "mGauss", 1.0,
       "m/s/s", WriteArdupilot},
      {ExportFormat::kPx4, "px4", "PX4 parameters (QGroundControl .params)",
       "#", Holds::kSymmetric, Holds::kDiagonal, true, 0.01, "gauss", 1.0,
       "m/s^2", WritePx4},
      {ExportFormat::kMotioncal, "motioncal",
       "Adafruit_Sensor_Calibration (MotionCal) values", "//", Holds::kFull,
       Holds::kOffsets, true, 1.0, "uT", 1.0, "m/s^2", WriteMotioncal},
      {ExportFormat::kCHeader, "c_header", "C header", "//", Holds::kFull,
       Holds::kFull, false, 0.0, nullptr, 0.0, nullptr, WriteCHeader},
      {ExportFormat::kRosYaml, "ros_yaml", "ROS YAML (imu_calib's SM, bias)",
       "#", Holds::kFull, Holds::kFull, false, 1e-6, "T", 1.0, "m/s^2",
       WriteRosYaml},
      {ExportFormat::kMatlab, "matlab", "MATLAB script (magcal's convention)",
       "%", Holds::kFull, Holds::kFull, false, 0.0, nullptr, 0.0, nullptr,
       WriteMatlab},
  };
  return kConventions;
}

const Convention& ConventionOf(ExportFormat format) {
  for (const Convention& c : Conventions()) {
    if (c.format == format) return c;
  }
  CHECK(false) << "no convention for format " << static_cast<int>(format);
  return Conventions().front();
}

// The rotation angle of an orthogonal matrix, degrees.
double RotationAngleDeg(const Eigen::Matrix3d& R) {
  return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0)) * kRadToDeg;
}

// K's symmetric polar factor S = R^T K (R the nearest rotation), which
// keeps K's norms: |S x| = |K x|.
Eigen::Matrix3d SymmetricFactor(const Eigen::Matrix3d& K) {
  const Eigen::Matrix3d S = NearestRotation(K).transpose() * K;
  return (S + S.transpose()) / 2.0;  // symmetric to rounding
}

// What the target holds of K, and what that drops ("" for nothing).
Eigen::Matrix3d Restrict(const Eigen::Matrix3d& K, Holds holds,
                         const char* sensor, std::string* dropped) {
  switch (holds) {
    case Holds::kFull:
      return K;
    case Holds::kSymmetric:
      *dropped = std::string("symmetric matrix only: the rotation in the ") +
                 sensor + "'s matrix (" +
                 Fixed(RotationAngleDeg(NearestRotation(K)), 3) +
                 " deg, its axes against the accelerometer's) is dropped";
      return SymmetricFactor(K);
    case Holds::kDiagonal:
      *dropped =
          "per-axis scales only: the cross-axis terms "
          "(non-orthogonality) are dropped";
      return SymmetricFactor(K).diagonal().asDiagonal();
    case Holds::kOffsets:
      *dropped =
          "offsets only: the scale factors and cross-axis terms are "
          "dropped";
      return Eigen::Matrix3d::Identity();
  }
  return K;
}

// The exported matrix against the full one, over every direction.
ExportCost Cost(const Eigen::Matrix3d& exported, const Eigen::Matrix3d& full,
                const std::string& dropped) {
  ExportCost cost;
  cost.dropped = dropped;
  const Eigen::Matrix3d A = exported * full.inverse();
  const Eigen::Vector3d gains =
      Eigen::JacobiSVD<Eigen::Matrix3d>(A).singularValues();
  cost.norm_high = gains[0] - 1.0;
  cost.norm_low = gains[2] - 1.0;
  cost.max_deviation =
      Eigen::JacobiSVD<Eigen::Matrix3d>(A - Eigen::Matrix3d::Identity())
          .singularValues()[0];
  // The angle between A n and n over a Fibonacci lattice of unit vectors
  // (spacing 1.4 deg; the angle is smooth, so its maximum is found to about
  // 1e-3 of itself).
  constexpr int kDirections = 20000;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < kDirections; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / kDirections;
    const double r = std::sqrt(1.0 - z * z);
    const Eigen::Vector3d n(r * std::cos(golden * i), r * std::sin(golden * i),
                            z);
    cost.max_angle_deg =
        std::max(cost.max_angle_deg, AngleRad(A * n, n) * kRadToDeg);
  }
  return cost;
}

// One note line: what the sensor's export dropped and what it costs.
std::string CostNote(const char* sensor, const ExportCost& cost, double norm,
                     const char* unit) {
  if (cost.exact()) {
    return std::string(sensor) +
           ": exact (the rotation between the sensors "
           "folded into its matrix)";
  }
  const std::string magnitude =
      unit ? " (" + Fixed(cost.max_deviation * norm, 3) + " " + unit + ")" : "";
  const bool norm_kept =
      std::max(std::abs(cost.norm_low), std::abs(cost.norm_high)) < 1e-9;
  return std::string(sensor) + ": " + cost.dropped +
         "; over all directions the exported vector differs from fieldcal's "
         "by up to " +
         Fixed(100 * cost.max_deviation, 3) + " %" + magnitude + ", " +
         Fixed(cost.max_angle_deg, 3) + " deg in direction, " +
         (norm_kept ? std::string("its norm unchanged")
                    : Fixed(100 * cost.norm_low, 3) + " to " +
                          Fixed(100 * cost.norm_high, 3) + " % in norm");
}

// Refuses a parameter the recording did not determine: an export would
// write an arbitrary value.
Status CheckDetermined(const Calibration& c,
                       const std::optional<Uncertainty>& uncertainty,
                       const std::string& source) {
  if (!uncertainty) return Status::Ok();
  if (uncertainty->names != CalibrationBlocks::FromCalibration(c).Names()) {
    return InvalidInput(source +
                        ": 'uncertainty' names other parameters "
                        "than those of the file's gauge and models");
  }
  const double limit = DiagnosisOptions().usable_relative_stddev;
  for (const ParameterDetermination& p : RankParameters(c, *uncertainty)) {
    if (p.name == "angle_rad" || !(p.relative_stddev > limit)) continue;
    return InvalidInput(source + ": " + p.name +
                        " is not determined by the recording (one "
                        "sigma " +
                        Fixed(100 * p.relative_stddev, 1) +
                        " % of its scale, over "
                        "the " +
                        Fixed(100 * limit, 0) +
                        " % the diagnosis calls poor); an "
                        "export would hold an arbitrary value: recalibrate (" +
                        p.advice + ") or with a restricted model");
  }
  return Status::Ok();
}

// The geometric mean of K's gains.
double Gain(const Eigen::Matrix3d& K) {
  return std::cbrt(std::abs(K.determinant()));
}

// A target that applies the calibration in physical units needs the
// calibration's readings and norms in the units given (the file does not
// record them): a plausible field and gravity, and gains near 1 (raw
// readings in the units of the norms).
Status CheckPhysicalUnits(const Calibration& c, const CalibrationUnits& units,
                          const Convention& conv, const std::string& source) {
  const double field_ut = c.field_norm * units.mag_in_ut;
  const double gravity = c.gravity_norm * units.acc_in_ms2;
  const std::string needs = std::string(" (") + conv.name +
                            " applies the calibration in " + conv.mag_unit +
                            " and " + conv.acc_unit + ")";
  if (!(field_ut >= 10.0 && field_ut <= 100.0)) {
    return InvalidInput(
        source + ": field_norm " + Num(c.field_norm) + " (" + Num(field_ut) +
        " uT in the --mag_units given) is not an Earth field, 10-100 uT" +
        needs +
        ": calibrate with --field_norm in the units of the raw "
        "readings (47.06 for uT in Grenoble), or give their --mag_units");
  }
  if (!(gravity >= 9.6 && gravity <= 10.0)) {
    return InvalidInput(
        source + ": gravity_norm " + Num(c.gravity_norm) + " (" + Num(gravity) +
        " m/s^2 in the --acc_units given) is not gravity, "
        "9.6-10 m/s^2" +
        needs +
        ": calibrate with --gravity_norm in the "
        "units of the raw readings (9.80665 for m/s^2), or give their "
        "--acc_units");
  }
  for (const auto& [sensor, K] :
       {std::pair<const char*, const Eigen::Matrix3d*>{"magnetometer",
                                                       &c.mag.K},
        {"accelerometer", &c.acc.K}}) {
    if (!(Gain(*K) >= 0.5 && Gain(*K) <= 2.0)) {
      return InvalidInput(source + ": the " + sensor +
                          "'s K has a mean gain "
                          "of " +
                          Num(Gain(*K)) +
                          ": its raw readings are not "
                          "in the units of its norm" +
                          needs);
    }
  }
  return Status::Ok();
}

}  // namespace

bool ParseExportFormat(const std::string& name, ExportFormat* format) {
  for (const Convention& c : Conventions()) {
    if (name == c.name) {
      *format = c.format;
      return true;
    }
  }
  return false;
}

std::string ExportFormatNames() {
  std::string names;
  for (const Convention& c : Conventions()) {
    names += (names.empty() ? "" : ", ") + std::string(c.name);
  }
  return names;
}

bool ParseMagUnits(const std::string& name, double* in_ut) {
  const std::pair<const char*, double> kUnits[] = {
      {"uT", 1.0}, {"nT", 1e-3}, {"gauss", 100.0}, {"mgauss", 0.1}};
  for (const auto& [unit, value] : kUnits) {
    if (name != unit) continue;
    *in_ut = value;
    return true;
  }
  return false;
}

bool ParseAccUnits(const std::string& name, double* in_ms2) {
  const std::pair<const char*, double> kUnits[] = {{"m/s2", 1.0},
                                                   {"g", 9.80665}};
  for (const auto& [unit, value] : kUnits) {
    if (name != unit) continue;
    *in_ms2 = value;
    return true;
  }
  return false;
}

StatusOr<Export> ExportCalibration(
    const Calibration& c, const std::optional<Uncertainty>& uncertainty,
    ExportFormat format, const CalibrationUnits& units,
    const std::string& source) {
  const Convention& conv = ConventionOf(format);
  if (c.mag_model == SensorModel::kFixed && c.mag.K.isIdentity(0.0) &&
      c.mag.b.isZero(0.0)) {
    return InvalidInput(source +
                        ": the magnetometer was not calibrated (held "
                        "at K = I, b = 0); an export would erase the "
                        "target's own calibration of it");
  }
  if (Status s = CheckDetermined(c, uncertainty, source); !s.ok()) return s;
  if (conv.mag_per_ut > 0) {
    if (Status s = CheckPhysicalUnits(c, units, conv, source); !s.ok()) {
      return s;
    }
  }
  Export out;
  // The frame: the accelerometer's own axes, where its matrix is its
  // symmetric polar factor (no rotation). Both matrices turn alike, so the
  // calibration is the same one in another gauge (DESIGN.md §1).
  if (conv.accelerometer_frame) {
    if (!(c.mag.K.determinant() > 0 && c.acc.K.determinant() > 0)) {
      return InvalidInput(source +
                          ": a K with a negative determinant (a "
                          "mirrored axis); " +
                          conv.name + " needs both sensors' axes right-handed");
    }
    out.rotation = NearestRotation(c.acc.K).transpose();
  }
  const Eigen::Matrix3d mag_full = out.rotation * c.mag.K;
  const Eigen::Matrix3d acc_full = out.rotation * c.acc.K;
  std::string mag_dropped, acc_dropped;
  const double mag_scale =
      conv.mag_per_ut > 0 ? units.mag_in_ut * conv.mag_per_ut : 1.0;
  const double acc_scale =
      conv.acc_per_ms2 > 0 ? units.acc_in_ms2 * conv.acc_per_ms2 : 1.0;
  Target t;
  t.mag.K = Restrict(mag_full, conv.mag, "magnetometer", &mag_dropped);
  t.acc.K = Restrict(acc_full, conv.acc, "accelerometer", &acc_dropped);
  t.mag.b = c.mag.b * mag_scale;
  t.acc.b = c.acc.b * acc_scale;
  t.field_norm = c.field_norm * mag_scale;
  t.gravity_norm = c.gravity_norm * acc_scale;
  t.angle_deg = c.angle_rad * kRadToDeg;
  out.mag = Cost(t.mag.K, mag_full, mag_dropped);
  out.acc = Cost(t.acc.K, acc_full, acc_dropped);

  if (out.mag.exact() && out.acc.exact()) {
    out.notes.push_back("exact: the target holds the whole calibration");
  }
  if (conv.accelerometer_frame) {
    out.notes.push_back(
        "frame: the accelerometer's axes (its matrix made symmetric, without "
        "rotation), fieldcal's turned by " +
        Fixed(RotationAngleDeg(out.rotation), 3) +
        " deg: the same calibration in another frame");
  }
  // To first order, a field direction off by d_m turns a tilt-compensated
  // heading by up to d_m / cos(dip), gravity's off by d_a by up to
  // d_a tan(dip).
  const double dip = c.DipRad();
  out.heading_bound_deg = out.mag.max_angle_deg / std::cos(dip) +
                          out.acc.max_angle_deg * std::abs(std::tan(dip));
  if (!out.mag.exact() || !out.acc.exact()) {
    out.notes.push_back(
        CostNote("magnetometer", out.mag, t.field_norm, conv.mag_unit));
    out.notes.push_back(
        CostNote("accelerometer", out.acc, t.gravity_norm, conv.acc_unit));
    out.notes.push_back(
        "the field-gravity angle changes by at most " +
        Fixed(out.mag.max_angle_deg + out.acc.max_angle_deg, 3) +
        " deg; a tilt-compensated heading on a level board by up to " +
        Fixed(out.heading_bound_deg, 3) + " deg (first order, dip " +
        Fixed(dip * kRadToDeg, 1) +
        " deg: d_mag / cos(dip) + d_acc tan(dip); pitched, d_acc "
        "tan(pitch) more)");
  }
  for (const auto& [model, note] :
       {std::pair<SensorModel, const char*>{
            c.mag_model,
            "magnetometer: held (--mag_model fixed), not "
            "estimated from the recording"},
        {c.acc_model,
         "accelerometer: held (--acc_model fixed), not "
         "estimated from the recording"}}) {
    if (model == SensorModel::kFixed) out.notes.push_back(note);
  }
  std::ostringstream values;
  conv.write(t, &out.notes, values);

  std::ostringstream text;
  const std::string lead = std::string(conv.comment) + " ";
  text << lead << conv.title << ", exported by fieldcal from " << source << "\n"
       << lead << "fieldcal's model: v = K (u - b) per sensor; field "
       << Num(c.field_norm) << ", gravity " << Num(c.gravity_norm)
       << ", field-gravity angle " << Fixed(t.angle_deg, 3) << " deg\n"
       << lead << "units: ";
  if (conv.mag_unit) {
    text << "magnetometer " << conv.mag_unit << ", accelerometer "
         << conv.acc_unit << " (the calibration's readings in "
         << Num(units.mag_in_ut) << " uT and " << Num(units.acc_in_ms2)
         << " m/s^2 per unit)\n";
  } else {
    text << "the calibration's own, those of its raw readings and norms\n";
  }
  for (const std::string& note : out.notes) text << lead << note << "\n";
  text << values.str();
  out.text = text.str();
  return out;
}

}  // namespace fieldcal::io
