// The bundled real recordings (data/nexus5), calibrated with the tool's
// defaults through the library's one entry point, checked against what
// physics and the phone's own data say must hold. benchmarks/RESULTS_real.md
// lists what does not hold yet.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/io/recording.h"
#include "fieldcal/io/result_file.h"

namespace fieldcal {
namespace {

// The local field the phone's data were recorded in (data/nexus5/README.md).
constexpr double kLocalFieldNorm = 47.06;
constexpr double kLocalGravityNorm = 9.80665;

std::string Folder(const std::string& recording) {
  return std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/" + recording + "/";
}

// The tool's default calibration of one recording (as README command 1),
// or with --model auto, or with its gyroscope (--gyro_input: the still test
// then asks it too).
CalibrationResult CalibrateDefault(const std::string& recording,
                                   io::Recording* read, bool auto_models = false,
                                   bool with_gyro = false) {
  io::InputOptions input;
  input.mag_path = Folder(recording) + "magnetometer.txt";
  input.acc_path = Folder(recording) + "accelerometer.txt";
  input.mag_columns = input.acc_columns = "1,2,3";
  input.time_column = "0";
  if (with_gyro) {
    input.gyro_path = Folder(recording) + "gyroscope.txt";
    input.gyro_columns = "1,2,3";
  }
  StatusOr<io::Recording> loaded = io::LoadRecording(input);
  EXPECT_TRUE(loaded.ok()) << loaded.status().message();
  if (!loaded.ok()) return CalibrationResult();
  *read = std::move(*loaded);
  CalibrationOptions options;
  options.two_step.field_norm = kLocalFieldNorm;
  options.two_step.gravity_norm = kLocalGravityNorm;
  options.choice.choose_mag = options.choice.choose_acc = auto_models;
  StatusOr<CalibrationResult> result = Calibrate(*read, options);
  EXPECT_TRUE(result.ok()) << recording << ": " << result.status().message();
  return result.ok() ? *result : CalibrationResult();
}

// Times at which the phone's own calibrated magnetometer stream reads a
// field far from the local one (beyond 1.5x or below 0.5x): a disturbance
// no calibration can explain.
std::vector<double> DisturbedTimes(const std::string& recording) {
  std::ifstream in(Folder(recording) + "magnetometer-calibrated.txt");
  std::vector<double> times;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    double t, x, y, z;
    if (!(fields >> t >> x >> y >> z)) continue;
    const double norm = std::sqrt(x * x + y * y + z * z);
    if (norm > 1.5 * kLocalFieldNorm || norm < 0.5 * kLocalFieldNorm) {
      times.push_back(t);
    }
  }
  return times;
}

TEST(RealData, HandHeldCalibrationsFitTheField) {
  for (const std::string recording :
       {"calib_mag_Nexus5_d1", "calib_mag_Nexus5_d2"}) {
    SCOPED_TRACE(recording);
    io::Recording read;
    const CalibrationResult result = CalibrateDefault(recording, &read);
    ASSERT_TRUE(result.joint.has_value());
    // An undisturbed hand-held recording: one field, nothing left out.
    EXPECT_EQ(result.num_init_rejected, 0);
    EXPECT_LE(result.diagnosis.consistency.field_norm_spread, 0.015);
    EXPECT_NEAR(result.diagnosis.consistency.field_norm_mean, kLocalFieldNorm,
                0.01 * kLocalFieldNorm);
  }
}

// The accelerometer recordings: the phone held on its faces while the
// magnetometer is disturbed for seconds at a time. Every reading the phone
// itself sees far off the local field is one the robust start leaves out.
TEST(RealData, DisturbedStretchesAreLeftOut) {
  for (const std::string recording :
       {"calib_acc_Nexus5_d1", "calib_acc_Nexus5_d2"}) {
    SCOPED_TRACE(recording);
    io::Recording read;
    const CalibrationResult result = CalibrateDefault(recording, &read);
    const std::vector<double> disturbed = DisturbedTimes(recording);
    ASSERT_GT(disturbed.size(), 100u);  // the recordings are disturbed
    ASSERT_TRUE(result.initialisation.robust);
    const SelectedSamples& fit = result.selection.fit;
    const std::vector<bool>& inlier = result.initialisation.mag_inlier;
    int checked = 0;
    for (size_t i = 0; i < fit.source.size(); ++i) {
      const double t = read.time[fit.source[i]];
      for (double d : disturbed) {
        if (std::abs(t - d) < 1e-6) {
          EXPECT_FALSE(inlier[i]) << "t " << t << " s";
          ++checked;
        }
      }
    }
    EXPECT_EQ(checked, static_cast<int>(disturbed.size()));
  }
}

// The rotation between the sensors of the hand-held recordings rests on
// 86 and 137 still samples: --model auto holds what those leave
// undetermined and keeps the magnetometer's whole shape (never a diagonal
// or sphere, whose field norm would spread), and the factory-calibrated
// accelerometer's scales come out near 1.
TEST(RealData, AutoModelsKeepTheSoftIron) {
  for (const std::string recording :
       {"calib_mag_Nexus5_d1", "calib_mag_Nexus5_d2"}) {
    SCOPED_TRACE(recording);
    io::Recording read;
    const CalibrationResult result = CalibrateDefault(recording, &read, true);
    ASSERT_TRUE(result.model_choice.has_value());
    const SensorModel mag = result.model_choice->models.mag_model;
    EXPECT_TRUE(mag == SensorModel::kFull || mag == SensorModel::kSymmetric)
        << SensorModelName(mag);
    EXPECT_LE(result.diagnosis.consistency.field_norm_spread, 0.015);
    for (const DerivedQuantity& q : result.derived) {
      if (q.name.rfind("acc.scale_", 0) == 0) {
        EXPECT_NEAR(q.value, 1.0, 0.015) << q.name;
      }
    }
  }
}

// On the accelerometer recordings the disturbed magnetometer and the
// still accelerometer disagree on the field-gravity angle: the dot products
// pull each sensor off its own norm far beyond chance, and the diagnosis
// says the numbers and their uncertainties do not hold. The hand-held d2,
// undisturbed, passes the same test.
// No sigma is written for what they touch: the magnetometer and the
// rotation between the sensors (calib_acc d2 puts it at -33 deg about z,
// where the other recordings say 1-2), while the accelerometer, fitted to
// its own norm, keeps its sigmas.
TEST(RealData, ConflictingSensorsAreReportedUnreliable) {
  for (const std::string recording :
       {"calib_acc_Nexus5_d1", "calib_acc_Nexus5_d2"}) {
    SCOPED_TRACE(recording);
    io::Recording read;
    const CalibrationResult result = CalibrateDefault(recording, &read);
    EXPECT_TRUE(result.diagnosis.mag_pull.significant)
        << result.diagnosis.mag_pull.statistic;
    EXPECT_EQ(result.diagnosis.verdict, Verdict::kPoor);
    const nlohmann::json file = io::ResultToJson(result, CalibrationOptions());
    EXPECT_EQ(file["uncertainty"]["reliable"], false);
    const nlohmann::json& derived = file["derived"];
    for (const std::string name :
         {"misalignment_z_deg", "angle_deg", "mag.scale_x"}) {
      EXPECT_TRUE(derived.contains(name)) << name;
      EXPECT_FALSE(derived[name].contains("stddev")) << name;
    }
    EXPECT_GT(derived["acc.scale_x"].value("stddev", 0.0), 0.0);
    // The file lists what it writes without a sigma, and a prior taken
    // from it keeps the accelerometer only.
    const auto without_sigma =
        file["uncertainty"]["without_sigma"].get<std::vector<std::string>>();
    for (const std::string name : {"misalignment_z_deg", "mag.K00", "angle_rad"})
      EXPECT_EQ(std::count(without_sigma.begin(), without_sigma.end(), name), 1)
          << name;
    const StatusOr<ParameterPrior> prior =
        io::PriorFromJson(file, recording, result.calibration);
    ASSERT_TRUE(prior.ok()) << prior.status().message();
    EXPECT_EQ(prior->names.size(), 9u);
    for (const std::string& name : prior->names) {
      EXPECT_EQ(name.rfind("acc.", 0), 0u) << name;
      EXPECT_EQ(std::count(without_sigma.begin(), without_sigma.end(), name), 0)
          << name;
    }
  }
  io::Recording read;
  const CalibrationResult d2 = CalibrateDefault("calib_mag_Nexus5_d2", &read);
  EXPECT_FALSE(d2.diagnosis.mag_pull.significant);
  EXPECT_FALSE(d2.diagnosis.acc_pull.significant);
  EXPECT_TRUE(d2.uncertainty_reliable());
  EXPECT_TRUE(io::ResultToJson(d2, CalibrationOptions())["uncertainty"]
                  ["without_sigma"]
                      .empty());
  EXPECT_GT(io::ResultToJson(d2, CalibrationOptions())["derived"]
                ["misalignment_z_deg"]
                    .value("stddev", 0.0),
            0.0);
}

// The same two recordings hold the phone still on each face. Where the
// disturbed magnetometer's dot products pull the accelerometer off its own
// norm, it is calibrated by its own norm alone: the phone's one
// factory-calibrated accelerometer then has scales within 1.5 % of 1 on
// both days, the days agreeing within 3 combined sigma, and the gravity
// norm spreads by under 1 % (the coupled fit gave 1.09-1.13 on d2).
TEST(RealData, DisturbedMagnetometerLeavesTheAccelerometerAlone) {
  std::map<std::string, DerivedQuantity> scales[2];
  for (int day = 0; day < 2; ++day) {
    const std::string recording =
        "calib_acc_Nexus5_d" + std::to_string(day + 1);
    SCOPED_TRACE(recording);
    io::Recording read;
    const CalibrationResult result = CalibrateDefault(recording, &read);
    ASSERT_TRUE(result.decoupling.has_value());
    EXPECT_FALSE(result.decoupling->magnetometer_held);
    EXPECT_TRUE(result.decoupling->acc_pull.significant);
    EXPECT_EQ(result.calibration.gauge, Gauge::kAccUpper);
    EXPECT_LE(result.diagnosis.consistency.gravity_norm_spread, 0.01);
    EXPECT_FALSE(result.diagnosis.acc_pull.significant);
    EXPECT_EQ(result.diagnosis.verdict, Verdict::kPoor);
    for (const DerivedQuantity& q : result.derived) {
      if (q.name.rfind("acc.scale_", 0) != 0) continue;
      EXPECT_NEAR(q.value, 1.0, 0.015) << q.name;
      EXPECT_GT(q.stddev, 0.0) << q.name;
      scales[day][q.name] = q;
    }
  }
  ASSERT_EQ(scales[0].size(), 3u);
  for (const auto& [name, d1] : scales[0]) {
    const DerivedQuantity& d2 = scales[1].at(name);
    EXPECT_LE(std::abs(d1.value - d2.value),
              3.0 * std::hypot(d1.stddev, d2.stddev))
        << name << ": " << d1.value << " +- " << d1.stddev << " against "
        << d2.value << " +- " << d2.stddev;
  }
}

TEST(RealData, WalkCalibratesByDefault) {
  io::Recording read;
  const CalibrationResult result =
      CalibrateDefault("Thibaud_Nexus5_NoDist_AR", &read);
  ASSERT_TRUE(result.joint.has_value());
  EXPECT_EQ(result.num_init_rejected, 0);
  EXPECT_LE(result.diagnosis.consistency.field_norm_spread, 0.02);
  EXPECT_NE(result.diagnosis.verdict, Verdict::kPoor);
  // A chi-square statistic, so not negative: the ellipsoid fit, -96.7
  // against the magnetometer here, is not the minimum the pull needs.
  EXPECT_GE(result.diagnosis.mag_pull.statistic, 0.0);
  // The phone is never still: the walk's bounce, and the field changing
  // along the way, move consecutive residuals together, and the covariance
  // is widened for it.
  const ResidualMisfit& misfit = result.joint->misfit;
  EXPECT_GT(misfit.correlation[kFieldNorm], 10.0);
  EXPECT_GT(misfit.correlation[kGravityNorm], 2.0);
  EXPECT_TRUE(misfit.covariance_widened);
}

// Android's own estimate of the gyroscope's bias (gyroscope.txt, columns
// 4-6 of its first row: the recordings hold it constant).
Eigen::Vector3d AndroidGyroBias(const std::string& recording) {
  std::ifstream in(Folder(recording) + "gyroscope.txt");
  double t, x, y, z;
  Eigen::Vector3d bias = Eigen::Vector3d::Constant(NAN);
  in >> t >> x >> y >> z >> bias[0] >> bias[1] >> bias[2];
  return bias;
}

// The hand-held recordings and the walk with their gyroscope, --method gyro:
// one phone has one offset between its gyroscope's clock and its
// magnetometer's, found alike on every recording to a fraction of a
// millisecond, and the gyroscope's bias is Android's own estimate to a few
// mrad/s (measured: 0.2-10 mrad/s, benchmarks/RESULTS_real.md).
TEST(RealData, OnePhoneHasOneGyroscopeClockOffset) {
  std::vector<double> offset, sigma;
  for (const std::string recording :
       {"calib_mag_Nexus5_d1", "calib_mag_Nexus5_d2",
        "Thibaud_Nexus5_NoDist_AR"}) {
    SCOPED_TRACE(recording);
    const bool walk = recording == "Thibaud_Nexus5_NoDist_AR";
    io::InputOptions input;
    input.mag_path = Folder(recording) + "magnetometer.txt";
    input.acc_path = Folder(recording) + "accelerometer.txt";
    input.gyro_path = Folder(recording) + "gyroscope.txt";
    input.mag_columns = input.acc_columns = input.gyro_columns = "1,2,3";
    input.time_column = "0";
    StatusOr<io::Recording> read = io::LoadRecording(input);
    ASSERT_TRUE(read.ok()) << read.status().message();
    CalibrationOptions options;
    options.method = Method::kGyro;
    options.two_step.field_norm = kLocalFieldNorm;
    options.two_step.gravity_norm = kLocalGravityNorm;
    StatusOr<CalibrationResult> result = Calibrate(*read, options);
    ASSERT_TRUE(result.ok()) << result.status().message();
    ASSERT_TRUE(result->gyro.has_value());
    const GyroResult& gyro = *result->gyro;
    if (walk) {
      // The gyroscope's still test keeps 209 samples seeing 13 % of the
      // directions, too few for the full models: they are chosen, both
      // restricted (so the two sensors' frames are one), and the
      // gyroscope-aided fit starts from them.
      EXPECT_FALSE(result->full_models_failed.empty());
      EXPECT_NE(result->calibration.mag_model, SensorModel::kFull);
      EXPECT_NE(result->calibration.acc_model, SensorModel::kFull);
    } else {
      EXPECT_EQ(result->calibration.gauge, Gauge::kAccUpper);
      // The phone never turns below 0.35 rad/s: the gyroscope's still test
      // finds nothing, and the accelerometer's alone choose the still
      // samples.
      EXPECT_FALSE(result->selection.fell_back);
      EXPECT_NE(result->selection.note.find("never stops turning"),
                std::string::npos)
          << result->selection.note;
    }
    EXPECT_GT(gyro.links, 0.99 * read->mag.cols());
    offset.push_back(gyro.time_offset);
    sigma.push_back(gyro.time_offset_stddev);
    EXPECT_GT(sigma.back(), 0.0);
    EXPECT_LT(sigma.back(), 0.001);
    // The accelerometer, on the gyroscope's chip, was paired again at the
    // offset the first fit found; the second fit finds what little is left.
    EXPECT_NEAR(gyro.acc_shift, gyro.time_offset, 0.001);
    EXPECT_LT((gyro.gyro_bias - AndroidGyroBias(recording)).cwiseAbs().maxCoeff(),
              0.015);
  }
  ASSERT_EQ(offset.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    for (int j = i + 1; j < 3; ++j) {
      EXPECT_LT(std::abs(offset[i] - offset[j]),
                4 * std::hypot(sigma[i], sigma[j]))
          << i << " " << j;
    }
    // Tens of milliseconds, not zero: the clocks differ.
    EXPECT_GT(std::abs(offset[i]), 0.005);
  }
}

// One survey instrument of data/sap6 (README there) as benchmarks/survey.sh
// calibrates it: its groups fitted or only scored. Empty on failure.
CalibrationResult CalibrateSurvey(const std::string& device, bool fit_groups) {
  io::InputOptions input;
  input.mag_path = std::string(FIELDCAL_SOURCE_DIR) + "/data/sap6/shots.csv";
  input.mag_columns = "mag_x,mag_y,mag_z";
  input.acc_columns = "grav_x,grav_y,grav_z";
  input.group_column = "group";
  input.where = "device=" + device;
  StatusOr<io::Recording> read = io::LoadRecording(input);
  EXPECT_TRUE(read.ok()) << read.status().message();
  if (!read.ok()) return CalibrationResult();
  EXPECT_EQ(read->mag.cols(), 24);
  CalibrationOptions options;
  options.two_step.gauge = Gauge::kAccUpper;
  options.robust.mode = RobustInit::kNever;
  options.survey.pointing_axis = Eigen::Vector3d(-1, 0, 0);
  options.survey.reads_gravity = true;
  options.survey.fit_groups = fit_groups;
  StatusOr<CalibrationResult> result = Calibrate(*read, options);
  EXPECT_TRUE(result.ok() && result->survey)
      << device << ": " << result.status().message();
  return result.ok() && result->survey ? *result : CalibrationResult();
}

// With the gyroscope the still test keeps fewer of the phone's faces (d1:
// 17 still intervals seeing 32 % of the directions, against 45 and 57 %), so
// the full models creep beyond the solver's iterations and the models are
// chosen; the refinement of the chosen pair starts from its fit, and
// converges. The accelerometer is still the factory-calibrated one, its
// bias within 0.02 m/s^2 of the calibration without the gyroscope.
TEST(RealData, DisturbedMagnetometerWithTheGyroscopeCalibrates) {
  for (const char* recording : {"calib_acc_Nexus5_d1", "calib_acc_Nexus5_d2"}) {
    SCOPED_TRACE(recording);
    io::Recording read;
    const CalibrationResult without = CalibrateDefault(recording, &read);
    const CalibrationResult with =
        CalibrateDefault(recording, &read, /*auto_models=*/false,
                         /*with_gyro=*/true);
    ASSERT_FALSE(with.derived.empty());
    EXPECT_EQ(with.diagnosis.verdict, Verdict::kPoor);
    int scales = 0;
    for (const DerivedQuantity& q : with.derived) {
      if (q.name.rfind("acc.scale_", 0) != 0) continue;
      EXPECT_NEAR(q.value, 1.0, 0.015) << q.name;
      ++scales;
    }
    EXPECT_EQ(scales, 3);
    EXPECT_LT((with.calibration.acc.b - without.calibration.acc.b)
                  .cwiseAbs()
                  .maxCoeff(),
              0.02)
        << with.calibration.acc.b.transpose() << " against "
        << without.calibration.acc.b.transpose();
  }
}

// Every instrument: a laser mounted within a few degrees of the
// accelerometer's axis, determined to a fraction of a degree, and groups
// that spread less where they are fitted than where they are only scored.
// The laser's sigma grows where the groups spread beyond their noise. The
// accelerometers read m/s^2, so their scales are near g; the diagnosis
// does not offer the model choice, which groups refuse.
TEST(RealData, SurveyInstrumentsFindTheirLaserAxis) {
  for (const std::string device :
       {"BB", "CF", "FG", "HC", "HC_improved", "IB", "JG"}) {
    const CalibrationResult result = CalibrateSurvey(device, true);
    ASSERT_TRUE(result.survey.has_value()) << device;
    const Survey& fitted = *result.survey;
    const Survey scored =
        CalibrateSurvey(device, false).survey.value_or(Survey());
    for (int k = 0; k < 3; ++k) {
      const double scale = result.calibration.acc.K.inverse().row(k).norm();
      EXPECT_NEAR(scale, 9.80665, 0.02 * 9.80665) << device << " axis " << k;
    }
    for (const std::string& advice : result.diagnosis.advice) {
      EXPECT_EQ(advice.find("--model auto"), std::string::npos) << advice;
    }
    ASSERT_EQ(fitted.groups.size(), 2u) << device;
    EXPECT_LT(fitted.tilt_deg.norm(), 5.0) << device;
    EXPECT_LT(fitted.tilt_sigma_deg.maxCoeff(), 1.0) << device;
    // Two groups of 8: 28 degrees of freedom. Beyond chance (FG's aiming
    // errors) the covariance is widened.
    if (fitted.group_misfit > 1.0 + 3.0 * std::sqrt(2.0 / 28)) {
      EXPECT_TRUE(result.joint->misfit.covariance_widened) << device;
      EXPECT_NEAR(result.joint->misfit.group_spread,
                  std::sqrt(fitted.group_misfit), 1e-12);
    }
    EXPECT_LT(fitted.spread_deg, scored.spread_deg) << device;
    EXPECT_TRUE(std::isfinite(fitted.held_out_spread_deg)) << device;
    EXPECT_EQ(fitted.shots.size(), 24u) << device;
  }
}

// HC and HC_improved are two sessions of one instrument: one laser, so one
// tilt within their uncertainties.
TEST(RealData, OneSurveyInstrumentHasOneLaserAxis) {
  const Survey first = CalibrateSurvey("HC", true).survey.value_or(Survey());
  const Survey second =
      CalibrateSurvey("HC_improved", true).survey.value_or(Survey());
  ASSERT_EQ(first.groups.size(), 2u);
  ASSERT_EQ(second.groups.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_LE(std::abs(first.tilt_deg[k] - second.tilt_deg[k]),
              3.0 * std::hypot(first.tilt_sigma_deg[k],
                               second.tilt_sigma_deg[k]))
        << "tilt " << k << ": " << first.tilt_deg[k] << " +- "
        << first.tilt_sigma_deg[k] << " against " << second.tilt_deg[k]
        << " +- " << second.tilt_sigma_deg[k];
  }
}

}  // namespace
}  // namespace fieldcal
