// fieldcal export: each format's text read back and applied to raw readings
// with the target's own formula, written here from the source each
// convention was checked against (cited in fieldcal/io/export.cc), then
// compared with fieldcal's calibrated vectors: to 1e-9 where the format holds
// the whole calibration, within the deviation the export reports where it
// does not. On a constructed calibration whose dropped parts are known, and
// on the bundled recording's own readings. Also the refusals: a calibration
// in no physical units, a parameter the recording did not determine, a
// magnetometer never calibrated.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <iterator>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Geometry>

#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/io/export.h"
#include "fieldcal/io/recording.h"
#include "fieldcal/io/result_file.h"

namespace fieldcal {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using io::ExportFormat;

constexpr double kFieldNorm = 47.06;      // uT
constexpr double kGravityNorm = 9.80665;  // m/s^2
constexpr double kDropped = 3.0;          // deg, between the sensors' axes

const ExportFormat kFormats[] = {
    ExportFormat::kArdupilot, ExportFormat::kPx4,     ExportFormat::kMotioncal,
    ExportFormat::kCHeader,   ExportFormat::kRosYaml, ExportFormat::kMatlab};

// A calibration like a real one, in uT and m/s^2, with what no firmware
// format holds: the magnetometer's axes turned by kDropped degrees against
// the accelerometer's (whose own matrix, in its axes, is symmetric with
// cross-axis terms), and the whole in the default gauge (mag_upper), so
// that both matrices carry a rotation.
Calibration MakeCalibration() {
  Calibration c;
  Matrix3d mag_soft, acc_soft;
  mag_soft << 1.02, 0.03, -0.01, 0.03, 0.97, 0.02, -0.01, 0.02, 1.01;
  acc_soft << 1.01, 0.004, -0.006, 0.004, 0.99, 0.003, -0.006, 0.003, 1.02;
  const Matrix3d turn =
      Eigen::AngleAxisd(kDropped / kRadToDeg, Vector3d(1, 2, 3).normalized())
          .toRotationMatrix();
  c.mag.K = turn * mag_soft;
  c.acc.K = acc_soft;
  c.mag.b = Vector3d(58.1, -73.5, 411.6);
  c.acc.b = Vector3d(0.08, -0.05, 0.12);
  c.field_norm = kFieldNorm;
  c.gravity_norm = kGravityNorm;
  c.angle_rad = 151.0 / kRadToDeg;
  return ToGauge(c, Gauge::kMagUpper);
}

// Raw readings the calibration maps to random directions at the norm.
Samples3 RawReadings(const SensorCalibration& s, double norm, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Samples3 raw(3, 2000);
  for (int i = 0; i < raw.cols(); ++i) {
    const Vector3d v(normal(rng), normal(rng), normal(rng));
    raw.col(i) = s.Invert(norm * v.normalized());
  }
  return raw;
}

// The numbers in `text` after the first `key`, up to `end`.
std::vector<double> Numbers(const std::string& text, const std::string& key,
                            char end) {
  const size_t start = text.find(key);
  EXPECT_NE(start, std::string::npos) << "no '" << key << "' in\n" << text;
  std::vector<double> numbers;
  if (start == std::string::npos) return numbers;
  const char* p = text.c_str() + start + key.size();
  while (*p != '\0' && *p != end) {
    char* after = nullptr;
    const double x = std::strtod(p, &after);
    if (after == p) {
      ++p;  // a separator
      continue;
    }
    numbers.push_back(x);
    p = after;
  }
  return numbers;
}

double Number(const std::string& text, const std::string& key, char end) {
  const std::vector<double> n = Numbers(text, key, end);
  EXPECT_EQ(n.size(), 1u) << key;
  return n.empty() ? NAN : n[0];
}

Vector3d Vector(const std::vector<double>& n) {
  EXPECT_EQ(n.size(), 3u);
  return n.size() == 3 ? Vector3d(n[0], n[1], n[2]) : Vector3d::Constant(NAN);
}

Matrix3d RowMajor(const std::vector<double>& n) {
  EXPECT_EQ(n.size(), 9u);
  Matrix3d m = Matrix3d::Constant(NAN);
  for (int i = 0; i < 9 && n.size() == 9; ++i) m(i / 3, i % 3) = n[i];
  return m;
}

// A target's model read back from its text: raw readings (uT, m/s^2) to
// calibrated vectors (uT, m/s^2), as the target computes them.
using Model = std::function<Vector3d(const Vector3d&)>;
struct Applied {
  Model mag, acc;
};

// The parameters PREFIX{X,Y,Z}SUFFIX of a parameter file: ArduPilot's lines
// "NAME,VALUE", QGroundControl's "1\t1\tNAME\tVALUE\tTYPE".
Vector3d Params(const std::string& text, const std::string& prefix,
                const std::string& suffix) {
  const bool qgc = text.find("\t") != std::string::npos;
  Vector3d v;
  for (int i = 0; i < 3; ++i) {
    const std::string name = prefix + "XYZ"[i] + suffix;
    v[i] = qgc ? Number(text, "\t" + name + "\t", '\t')
               : Number(text, "\n" + name + ",", '\n');
  }
  return v;
}

Applied ReadBack(ExportFormat format, const std::string& text) {
  switch (format) {
    case ExportFormat::kArdupilot: {
      // AP_Compass_Backend.cpp correct_field: m = M (s (u + OFS)), mGauss;
      // AP_InertialSensor_Backend.cpp: a = SCAL o (u - OFFS).
      const Vector3d ofs = Params(text, "COMPASS_OFS_", "");
      const Vector3d dia = Params(text, "COMPASS_DIA_", "");
      const Vector3d odi = Params(text, "COMPASS_ODI_", "");
      const double scale = Number(text, "\nCOMPASS_SCALE,", '\n');
      Matrix3d M;
      M << dia.x(), odi.x(), odi.y(), odi.x(), dia.y(), odi.z(), odi.y(),
          odi.z(), dia.z();
      const Vector3d offs = Params(text, "INS_ACCOFFS_", "");
      const Vector3d scal = Params(text, "INS_ACCSCAL_", "");
      return {[=](const Vector3d& u) {
                return Vector3d(M * (scale * (10.0 * u + ofs)) / 10.0);
              },
              [=](const Vector3d& u) {
                return Vector3d(scal.cwiseProduct(u - offs));
              }};
    }
    case ExportFormat::kPx4: {
      // Magnetometer.hpp Correct: v = S (u - OFF), gauss, S symmetric from
      // SCALE and ODIAG (X -> S01, Y -> S02, Z -> S12); Accelerometer.hpp:
      // a = (u - OFF) o SCALE.
      const Vector3d off = Params(text, "CAL_MAG0_", "OFF");
      const Vector3d scale = Params(text, "CAL_MAG0_", "SCALE");
      const Vector3d odiag = Params(text, "CAL_MAG0_", "ODIAG");
      Matrix3d S;
      S << scale.x(), odiag.x(), odiag.y(), odiag.x(), scale.y(), odiag.z(),
          odiag.y(), odiag.z(), scale.z();
      const Vector3d acc_off = Params(text, "CAL_ACC0_", "OFF");
      const Vector3d acc_scale = Params(text, "CAL_ACC0_", "SCALE");
      return {[=](const Vector3d& u) {
                return Vector3d(100.0 * (S * (u / 100.0 - off)));
              },
              [=](const Vector3d& u) {
                return Vector3d((u - acc_off).cwiseProduct(acc_scale));
              }};
    }
    case ExportFormat::kMotioncal: {
      // Adafruit_Sensor_Calibration.cpp calibrate(): m = softiron (u -
      // hardiron), row major, uT; a = u - zerog.
      Vector3d hard, zerog;
      std::vector<double> soft;
      for (int i = 0; i < 3; ++i) {
        const std::string index = "[" + std::to_string(i) + "] =";
        hard[i] = Number(text, "cal.mag_hardiron" + index, ';');
        zerog[i] = Number(text, "cal.accel_zerog" + index, ';');
      }
      for (int i = 0; i < 9; ++i) {
        soft.push_back(
            Number(text, "cal.mag_softiron[" + std::to_string(i) + "] =", ';'));
      }
      const Matrix3d S = RowMajor(soft);
      return {[=](const Vector3d& u) { return Vector3d(S * (u - hard)); },
              [=](const Vector3d& u) { return Vector3d(u - zerog); }};
    }
    case ExportFormat::kCHeader: {
      const Matrix3d Km =
          RowMajor(Numbers(text, "FIELDCAL_MAG_K[3][3] =", ';'));
      const Vector3d bm = Vector(Numbers(text, "FIELDCAL_MAG_B[3] =", ';'));
      const Matrix3d Ka =
          RowMajor(Numbers(text, "FIELDCAL_ACC_K[3][3] =", ';'));
      const Vector3d ba = Vector(Numbers(text, "FIELDCAL_ACC_B[3] =", ';'));
      return {[=](const Vector3d& u) { return Vector3d(Km * (u - bm)); },
              [=](const Vector3d& u) { return Vector3d(Ka * (u - ba)); }};
    }
    case ExportFormat::kRosYaml: {
      // imu_calib's accel_calib.cpp applyCalib: SM raw - bias; the
      // magnetometer in tesla.
      const Matrix3d SMa = RowMajor(Numbers(text, "\nSM: [", ']'));
      const Vector3d ba = Vector(Numbers(text, "\nbias: [", ']'));
      const Matrix3d SMm = RowMajor(Numbers(text, "\n  SM: [", ']'));
      const Vector3d bm = Vector(Numbers(text, "\n  bias: [", ']'));
      return {[=](const Vector3d& u) {
                return Vector3d((SMm * (u * 1e-6) - bm) / 1e-6);
              },
              [=](const Vector3d& u) { return Vector3d(SMa * u - ba); }};
    }
    case ExportFormat::kMatlab: {
      // magcal: C = (D - b) * A, readings as rows.
      const Matrix3d Am = RowMajor(Numbers(text, "mag_A = [", ']'));
      const Vector3d bm = Vector(Numbers(text, "mag_b = [", ']'));
      const Matrix3d Aa = RowMajor(Numbers(text, "acc_A = [", ']'));
      const Vector3d ba = Vector(Numbers(text, "acc_b = [", ']'));
      return {[=](const Vector3d& u) {
                return Vector3d(((u - bm).transpose() * Am).transpose());
              },
              [=](const Vector3d& u) {
                return Vector3d(((u - ba).transpose() * Aa).transpose());
              }};
    }
  }
  return {};
}

io::Export ExportOrDie(const Calibration& c, ExportFormat format,
                       const std::optional<Uncertainty>& uncertainty = {},
                       const io::CalibrationUnits& units = {}) {
  StatusOr<io::Export> e =
      io::ExportCalibration(c, uncertainty, format, units, "cal.json");
  EXPECT_TRUE(e.ok()) << e.status().message();
  return e.ok() ? *e : io::Export();
}

// The target's vectors against fieldcal's (in the export's frame) over the
// raw readings: exact to 1e-9 where the export says so, else within the
// deviation it reports, reaching it.
void ExpectAgrees(const SensorCalibration& s, const Samples3& raw,
                  const Matrix3d& rotation, const Model& target,
                  const io::ExportCost& cost) {
  double worst = 0.0, worst_angle = 0.0;
  for (int i = 0; i < raw.cols(); ++i) {
    const Vector3d full = rotation * s.Apply(Vector3d(raw.col(i)));
    const Vector3d exported = target(raw.col(i));
    const double deviation = (exported - full).norm() / full.norm();
    const double ratio = exported.norm() / full.norm() - 1.0;
    const double angle = AngleRad(exported, full) * kRadToDeg;
    worst = std::max(worst, deviation);
    worst_angle = std::max(worst_angle, angle);
    if (cost.exact()) {
      ASSERT_LE(deviation, 1e-9) << "sample " << i;
      continue;
    }
    ASSERT_LE(deviation, cost.max_deviation + 1e-9) << "sample " << i;
    ASSERT_LE(angle, cost.max_angle_deg * (1 + 2e-3) + 1e-9) << "sample " << i;
    ASSERT_GE(ratio, cost.norm_low - 1e-9) << "sample " << i;
    ASSERT_LE(ratio, cost.norm_high + 1e-9) << "sample " << i;
  }
  if (!cost.exact()) {
    EXPECT_GE(worst, 0.95 * cost.max_deviation) << cost.dropped;
    EXPECT_GE(worst_angle, 0.95 * cost.max_angle_deg) << cost.dropped;
  }
}

TEST(Export, EachFormatAppliedAsItsTargetDoesGivesFieldcalsVectors) {
  const Calibration c = MakeCalibration();
  const Samples3 mag = RawReadings(c.mag, c.field_norm, 1);
  const Samples3 acc = RawReadings(c.acc, c.gravity_norm, 2);
  for (ExportFormat format : kFormats) {
    const io::Export e = ExportOrDie(c, format);
    SCOPED_TRACE(e.text);
    const Applied applied = ReadBack(format, e.text);
    ExpectAgrees(c.mag, mag, e.rotation, applied.mag, e.mag);
    ExpectAgrees(c.acc, acc, e.rotation, applied.acc, e.acc);
  }
}

TEST(Export, WhatEachFormatHoldsAndDrops) {
  const Calibration c = MakeCalibration();
  for (ExportFormat format : {ExportFormat::kCHeader, ExportFormat::kRosYaml,
                              ExportFormat::kMatlab}) {
    const io::Export e = ExportOrDie(c, format);
    EXPECT_TRUE(e.mag.exact() && e.acc.exact()) << e.text;
    EXPECT_TRUE(e.rotation.isIdentity(0.0)) << "the file's frame, as apply";
    EXPECT_NE(e.text.find("exact"), std::string::npos);
  }
  // The rotation between the sensors is folded into Adafruit's full
  // soft-iron matrix; its accelerometer keeps only the offsets.
  const io::Export adafruit = ExportOrDie(c, ExportFormat::kMotioncal);
  EXPECT_TRUE(adafruit.mag.exact());
  EXPECT_FALSE(adafruit.acc.exact());
  // ArduPilot's and PX4's symmetric matrix drops exactly that rotation: the
  // direction off by its angle at most, the norm kept.
  for (ExportFormat format : {ExportFormat::kArdupilot, ExportFormat::kPx4}) {
    const io::Export e = ExportOrDie(c, format);
    EXPECT_NEAR(e.mag.max_angle_deg, kDropped, 1e-3 * kDropped) << e.text;
    EXPECT_NEAR(e.mag.max_deviation, 2 * std::sin(kDropped / kRadToDeg / 2),
                1e-12);
    EXPECT_NEAR(e.mag.norm_low, 0.0, 1e-12);
    EXPECT_NEAR(e.mag.norm_high, 0.0, 1e-12);
    EXPECT_NE(e.text.find("(3.000 deg"), std::string::npos) << e.text;
    EXPECT_FALSE(e.acc.exact()) << "the cross-axis terms are dropped";
    // The accelerometer's frame: its exported matrix has no rotation left.
    const Matrix3d acc = e.rotation * c.acc.K;
    EXPECT_LE((acc - acc.transpose()).norm(), 1e-12);
    // Notes and the figures are in the file as comments.
    EXPECT_FALSE(e.notes.empty());
    for (const std::string& note : e.notes) {
      EXPECT_NE(e.text.find(note), std::string::npos) << note;
    }
  }
}

// A tilt-compensated heading in the sensor frame: the angle about the
// vertical from the horizontal field to the horizontal x axis.
double HeadingDeg(const Vector3d& specific_force, const Vector3d& field) {
  const Vector3d up = specific_force.normalized();
  const Vector3d north = field - field.dot(up) * up;
  const Vector3d x = Vector3d::UnitX() - up.x() * up;
  return std::atan2(up.dot(north.cross(x)), north.dot(x)) * kRadToDeg;
}

// Over random attitudes, the heading from the exported models turns by no
// more than the bound the export reports for a level board, and the
// accelerometer's direction error times tan(pitch) more when pitched.
TEST(Export, HeadingTurnsWithinTheReportedBound) {
  const Calibration c = MakeCalibration();
  const double dip = c.DipRad();
  const Vector3d force(0, 0, c.gravity_norm);  // world: z up
  const Vector3d field =
      c.field_norm * Vector3d(std::cos(dip), 0, -std::sin(dip));
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  for (ExportFormat format : {ExportFormat::kArdupilot, ExportFormat::kPx4,
                              ExportFormat::kMotioncal}) {
    const io::Export e = ExportOrDie(c, format);
    const Applied applied = ReadBack(format, e.text);
    double worst = 0.0;  // the largest turn over its bound
    for (int i = 0; i < 5000; ++i) {
      const Matrix3d attitude =  // world to fieldcal's frame
          Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng))
              .normalized()
              .toRotationMatrix();
      const Vector3d f = e.rotation * attitude * force;
      const Vector3d h = e.rotation * attitude * field;
      const double pitch = std::asin(f.normalized().x());
      if (std::abs(pitch) > 1.0) continue;  // x too near the vertical
      const double turn = std::remainder(
          HeadingDeg(applied.acc(c.acc.Invert(e.rotation.transpose() * f)),
                     applied.mag(c.mag.Invert(e.rotation.transpose() * h))) -
              HeadingDeg(f, h),
          360.0);
      const double bound =
          e.heading_bound_deg + e.acc.max_angle_deg * std::abs(std::tan(pitch));
      ASSERT_LE(std::abs(turn), 1.05 * bound) << "attitude " << i;
      worst = std::max(worst, std::abs(turn) / bound);
    }
    EXPECT_GE(worst, 0.3) << "the bound is far from what happens";
  }
}

// The ArduPilot values from a calibration in gauss and g are those from the
// same calibration in uT and m/s^2.
TEST(Export, UnitsAreConverted) {
  const Calibration c = MakeCalibration();
  Calibration in_gauss = c;
  in_gauss.mag.b /= 100.0;
  in_gauss.field_norm /= 100.0;
  in_gauss.acc.b /= 9.80665;
  in_gauss.gravity_norm /= 9.80665;
  io::CalibrationUnits units;
  units.mag_in_ut = 100.0;
  units.acc_in_ms2 = 9.80665;
  const std::string a = ExportOrDie(c, ExportFormat::kArdupilot).text;
  const std::string b =
      ExportOrDie(in_gauss, ExportFormat::kArdupilot, {}, units).text;
  for (const char* key :
       {"\nCOMPASS_OFS_X,", "\nCOMPASS_OFS_Z,", "\nCOMPASS_DIA_Y,",
        "\nINS_ACCOFFS_Y,", "\nINS_ACCSCAL_Z,"}) {
    EXPECT_NEAR(Number(a, key, '\n'), Number(b, key, '\n'),
                1e-12 * std::abs(Number(a, key, '\n')))
        << key;
  }
  // 411.6 uT of hard iron is 4116 mGauss, with ArduPilot's sign; the
  // accelerometer's offset keeps fieldcal's.
  EXPECT_NEAR(Number(a, "\nCOMPASS_OFS_Z,", '\n'), -4116.0, 1e-9);
  EXPECT_NEAR(Number(a, "\nINS_ACCOFFS_Z,", '\n'), 0.12, 1e-12);
}

TEST(Export, CalibrationInNoPhysicalUnitsIsRefusedWhereUnitsMatter) {
  Calibration c = MakeCalibration();
  c.field_norm = 1.0;  // a normalised calibration
  for (ExportFormat format : kFormats) {
    const StatusOr<io::Export> e =
        io::ExportCalibration(c, {}, format, {}, "cal.json");
    const bool own_units =
        format == ExportFormat::kCHeader || format == ExportFormat::kMatlab;
    EXPECT_EQ(e.ok(), own_units) << static_cast<int>(format);
    if (!e.ok()) {
      EXPECT_EQ(e.status().code(), StatusCode::kInvalidInput);
      EXPECT_NE(e.status().message().find("field_norm 1"), std::string::npos)
          << e.status().message();
    }
  }
  // Raw readings in other units than the norms (counts against uT).
  c = MakeCalibration();
  c.mag.K *= 0.15;
  const StatusOr<io::Export> e =
      io::ExportCalibration(c, {}, ExportFormat::kPx4, {}, "cal.json");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("mean gain"), std::string::npos)
      << e.status().message();
}

// The uncertainty of the calibration's own parameters, each `sigma` times
// its scale's size, one of them `weak`.
Uncertainty UncertaintyOf(const Calibration& c, const std::string& weak,
                          double weak_sigma) {
  Uncertainty u;
  u.names = CalibrationBlocks::FromCalibration(c).Names();
  u.covariance =
      Eigen::MatrixXd::Identity(u.names.size(), u.names.size()) * 1e-8;
  for (size_t i = 0; i < u.names.size(); ++i) {
    if (u.names[i] == weak) u.covariance(i, i) = weak_sigma * weak_sigma;
  }
  return u;
}

TEST(Export, UndeterminedMagnetometerIsRefused) {
  const Calibration c = MakeCalibration();
  EXPECT_TRUE(io::ExportCalibration(c, UncertaintyOf(c, "mag.K01", 0.02),
                                    ExportFormat::kArdupilot, {}, "cal.json")
                  .ok());
  const StatusOr<io::Export> e =
      io::ExportCalibration(c, UncertaintyOf(c, "mag.K01", 0.2),
                            ExportFormat::kArdupilot, {}, "cal.json");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(e.status().message().find("mag.K01 is not determined"),
            std::string::npos)
      << e.status().message();
  // A magnetometer held at the identity was never calibrated.
  Calibration held = c;
  held.mag = SensorCalibration();
  held.mag_model = SensorModel::kFixed;
  held.gauge = Gauge::kMagFrame;
  const StatusOr<io::Export> f =
      io::ExportCalibration(held, {}, ExportFormat::kCHeader, {}, "cal.json");
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("magnetometer was not calibrated"),
            std::string::npos);
}

// Field-norm spread and field-gravity angle spread (still samples) of a
// recording under one model per sensor.
Consistency ConsistencyOf(const io::Recording& r, const SampleSelection& s,
                          const Model& mag, const Model& acc) {
  Samples3 v_m(3, r.mag.cols()), v_a(3, r.acc.cols());
  for (int i = 0; i < r.mag.cols(); ++i) {
    v_m.col(i) = mag(r.mag.col(i));
    v_a.col(i) = acc(r.acc.col(i));
  }
  return ComputeConsistency(v_m, v_a, {}, s.still);
}

// The bundled hand-held recording calibrated as README command 1 does, its
// file read back, exported; each target's formula on the recording's own
// raw readings against fieldcal's vectors, and what the export costs there.
TEST(Export, BundledRecordingRoundTrip) {
  const std::string folder =
      std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/calib_mag_Nexus5_d1/";
  io::InputOptions input;
  input.mag_path = folder + "magnetometer.txt";
  input.acc_path = folder + "accelerometer.txt";
  input.mag_columns = input.acc_columns = "1,2,3";
  input.time_column = "0";
  StatusOr<io::Recording> recording = io::LoadRecording(input);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  CalibrationOptions options;
  options.two_step.field_norm = kFieldNorm;
  options.two_step.gravity_norm = kGravityNorm;
  // --model auto: the default full accelerometer is undetermined on this
  // hand-held recording (acc.K01 to 6.6 %), which export refuses.
  options.choice.choose_mag = options.choice.choose_acc = true;
  StatusOr<CalibrationResult> result = Calibrate(*recording, options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const nlohmann::json file = io::ResultToJson(*result, options);
  StatusOr<Calibration> c = io::CalibrationFromJson(file, "d1.json");
  ASSERT_TRUE(c.ok()) << c.status().message();
  StatusOr<std::optional<Uncertainty>> u =
      io::UncertaintyFromJson(file, "d1.json");
  ASSERT_TRUE(u.ok() && u->has_value());

  const auto full = [&](const SensorCalibration& s, const Matrix3d& rotation) {
    return [&s, rotation](const Vector3d& raw) {
      return Vector3d(rotation * s.Apply(raw));
    };
  };
  const Consistency reference = ConsistencyOf(
      *recording, result->selection, full(c->mag, Matrix3d::Identity()),
      full(c->acc, Matrix3d::Identity()));
  for (size_t f = 0; f < std::size(kFormats); ++f) {
    const ExportFormat format = kFormats[f];
    const io::Export e = ExportOrDie(*c, format, **u);
    SCOPED_TRACE(e.text);
    const Applied applied = ReadBack(format, e.text);
    for (int i = 0; i < recording->mag.cols(); i += 7) {
      for (const auto& [s, target, cost, raw] :
           {std::tuple<const SensorCalibration*, const Model*,
                       const io::ExportCost*, Vector3d>{
                &c->mag, &applied.mag, &e.mag, recording->mag.col(i)},
            {&c->acc, &applied.acc, &e.acc, recording->acc.col(i)}}) {
        const Vector3d want = full(*s, e.rotation)(raw);
        const Vector3d got = (*target)(raw);
        ASSERT_LE(
            (got - want).norm(),
            (cost->exact() ? 1e-9 : cost->max_deviation + 1e-9) * want.norm())
            << "sample " << i;
      }
    }
    // On the recording: the field norm is the full model's where the norm
    // is kept; the mean angle and its spread move by at most the bound
    // the export reports.
    const Consistency exported =
        ConsistencyOf(*recording, result->selection, applied.mag, applied.acc);
    const double bound = e.mag.max_angle_deg + e.acc.max_angle_deg + 1e-9;
    EXPECT_LE(std::abs(exported.angle_mean_deg - reference.angle_mean_deg),
              bound);
    EXPECT_LE(std::abs(exported.angle_spread_deg - reference.angle_spread_deg),
              bound);
    if (std::max(std::abs(e.mag.norm_low), std::abs(e.mag.norm_high)) < 1e-9) {
      EXPECT_NEAR(exported.field_norm_spread, reference.field_norm_spread,
                  1e-9);
    }
    const char* kNames[] = {"ardupilot", "px4",      "motioncal",
                            "c_header",  "ros_yaml", "matlab"};
    std::cout << "d1 " << kNames[f] << ": field-norm spread "
              << 100 * exported.field_norm_spread << " % (fieldcal "
              << 100 * reference.field_norm_spread << " %), angle "
              << exported.angle_mean_deg << " +- " << exported.angle_spread_deg
              << " deg (fieldcal " << reference.angle_mean_deg << " +- "
              << reference.angle_spread_deg << ")\n";
  }
}

}  // namespace
}  // namespace fieldcal
