// Survey groups (survey.h): the spread figure, the pointing axis estimated
// from simulated rolled groups, and the degenerate groups.
#include "fieldcal/estimator/survey.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "fieldcal/estimator/pipeline.h"

namespace fieldcal {
namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr double kNoise = 0.002;  // raw, per axis; the norms are 1

// Shots of an instrument whose accelerometer frame holds a pointing axis
// tilted from -x: free shots in random attitudes, then groups of rolled
// shots, each pointed along one world direction (east, north, up).
struct SurveySimulation {
  Calibration truth;
  Eigen::Vector3d axis;
  Recording recording;
};

Calibration Truth() {
  Calibration c;
  c.gauge = Gauge::kAccUpper;
  c.acc.K << 1.02, 0.01, -0.02, 0, 0.98, 0.015, 0, 0, 1.01;
  c.acc.b << 0.02, -0.01, 0.03;
  const Eigen::Matrix3d turn =
      Eigen::AngleAxisd(2 * kDeg, Eigen::Vector3d(1, 2, 3).normalized())
          .toRotationMatrix();
  Eigen::Matrix3d shape;
  shape << 1.1, 0.05, -0.03, 0, 0.93, 0.04, 0, 0, 1.05;
  c.mag.K = turn * shape;
  c.mag.b << 0.3, -0.2, 0.1;
  return c;
}

// `groups` world directions, each shot `roll` apart when `rolled`.
SurveySimulation Simulate(int free_shots, int groups, int shots_per_group,
                          bool rolled, uint64_t seed) {
  SurveySimulation s;
  s.truth = Truth();
  const Eigen::Vector3d named(-1, 0, 0);
  const double tilt[2] = {0.5 * kDeg, -1.0 * kDeg};
  s.axis = TiltedAxis<double>(named, tilt);
  const double dip = 67 * kDeg;
  const Eigen::Vector3d field(0, std::cos(dip), -std::sin(dip));
  const Eigen::Vector3d up(0, 0, 1);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  const auto add = [&](const Eigen::Matrix3d& R, int group) {
    Recording& r = s.recording;
    const int n = static_cast<int>(r.mag.cols());
    r.mag.conservativeResize(3, n + 1);
    r.acc.conservativeResize(3, n + 1);
    for (int k = 0; k < 3; ++k) {
      r.mag(k, n) = normal(rng) * kNoise;
      r.acc(k, n) = normal(rng) * kNoise;
    }
    r.mag.col(n) += s.truth.mag.Invert(R * field);
    r.acc.col(n) += s.truth.acc.Invert(R * up);
    r.group.push_back(group);
  };
  for (int i = 0; i < free_shots; ++i) {
    add(Eigen::Quaterniond::UnitRandom().toRotationMatrix(), -1);
  }
  for (int g = 0; g < groups; ++g) {
    const double azimuth = (40 + 100 * g) * kDeg, inclination = (10 - 25 * g) * kDeg;
    const Eigen::Vector3d d(std::cos(inclination) * std::sin(azimuth),
                            std::cos(inclination) * std::cos(azimuth),
                            std::sin(inclination));
    // R maps the world to the sensor: R d = axis, then rolled about d.
    const Eigen::Matrix3d R0 =
        Eigen::Quaterniond::FromTwoVectors(d, s.axis).toRotationMatrix();
    for (int i = 0; i < shots_per_group; ++i) {
      const double roll = rolled ? 2 * M_PI * i / shots_per_group : 0.0;
      add(R0 * Eigen::AngleAxisd(roll, d).toRotationMatrix().transpose(), g);
    }
    s.recording.group_names.push_back("group_" + std::to_string(g));
  }
  return s;
}

CalibrationOptions SurveyOptionsFor(bool estimate_axis) {
  CalibrationOptions o;
  o.two_step.gauge = Gauge::kAccUpper;
  o.robust.mode = RobustInit::kNever;
  o.survey.pointing_axis = Eigen::Vector3d(-1, 0, 0);
  o.survey.estimate_axis = estimate_axis;
  return o;
}

TEST(GroupSpread, IsTheNormOfThePerAxisStandardDeviation) {
  const double d = 0.01;
  // x spreads by d sqrt(2) (n - 1 = 1), y and z not at all.
  EXPECT_NEAR(GroupSpreadDeg({{d, 0, 1}, {-d, 0, 1}}),
              d * std::sqrt(2.0) / kDeg, 1e-12);
  EXPECT_TRUE(std::isnan(GroupSpreadDeg({{0, 0, 1}})));
}

// The groups determine the axis's tilt; fitted with it, the groups spread
// by the noise alone, where the named axis leaves them spread by about the
// tilt (1.1 deg here).
TEST(Survey, RolledGroupsFindThePointingAxis) {
  const SurveySimulation s = Simulate(16, 2, 8, true, 3);
  StatusOr<CalibrationResult> result =
      Calibrate(s.recording, SurveyOptionsFor(true));
  ASSERT_TRUE(result.ok()) << result.status().message();
  ASSERT_TRUE(result->survey.has_value());
  const Survey& survey = *result->survey;
  const double error_deg =
      std::acos(std::min(1.0, survey.pointing_axis.dot(s.axis))) / kDeg;
  const double sigma_deg = survey.tilt_sigma_deg.norm();
  EXPECT_GT(sigma_deg, 0.02);
  EXPECT_LT(sigma_deg, 0.5);
  EXPECT_LT(error_deg, 4 * sigma_deg) << "sigma " << sigma_deg;
  // The spread the shots' noise implies (their sigmas, in the plane
  // normal to the direction) against the spread found.
  ASSERT_EQ(survey.shots.size(), 32u);
  double implied = 0.0;
  for (int i = 16; i < 32; ++i) {
    const SurveyShot& shot = survey.shots[i];
    EXPECT_GT(shot.azimuth_sigma_deg, 0.0);
    EXPECT_GT(shot.inclination_sigma_deg, 0.0);
    implied += std::hypot(
                   shot.azimuth_sigma_deg * std::cos(shot.inclination_deg * kDeg),
                   shot.inclination_sigma_deg) /
               16;
  }
  EXPECT_GT(survey.spread_deg, 0.5 * implied);
  EXPECT_LT(survey.spread_deg, 1.5 * implied);
  EXPECT_LT(survey.held_out_spread_deg, 2.0 * implied);
  EXPECT_GT(survey.group_misfit, 0.3);
  EXPECT_LT(survey.group_misfit, 1.7);
  // The first group points at azimuth 40, inclination 10 deg.
  const SurveyShot& first = survey.shots[16];
  EXPECT_LT(std::abs(first.azimuth_deg - 40.0), 4 * first.azimuth_sigma_deg);
  EXPECT_LT(std::abs(first.inclination_deg - 10.0),
            4 * first.inclination_sigma_deg);

  // Held at the named axis, the calibration takes up part of the tilt, and
  // the groups spread more.
  StatusOr<CalibrationResult> named =
      Calibrate(s.recording, SurveyOptionsFor(false));
  ASSERT_TRUE(named.ok()) << named.status().message();
  EXPECT_GT(named->survey->spread_deg, 1.3 * survey.spread_deg);
}

TEST(Survey, AGroupOfOneShotIsRefused) {
  SurveySimulation s = Simulate(16, 2, 8, true, 4);
  s.recording.group[16] = 2;
  s.recording.group_names.push_back("lonely");
  StatusOr<CalibrationResult> result =
      Calibrate(s.recording, SurveyOptionsFor(true));
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(result.status().message().find("'lonely' has one shot"),
            std::string::npos)
      << result.status().message();
}

// A group held in one attitude says nothing of the axis: Degenerate when
// the axis is estimated, a calibration from the free shots when it is not.
TEST(Survey, AGroupNotRolledDoesNotDetermineTheAxis) {
  const SurveySimulation s = Simulate(30, 1, 8, false, 5);
  StatusOr<CalibrationResult> estimated =
      Calibrate(s.recording, SurveyOptionsFor(true));
  ASSERT_FALSE(estimated.ok());
  EXPECT_EQ(estimated.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(estimated.status().message().find("roll the instrument"),
            std::string::npos)
      << estimated.status().message();
  StatusOr<CalibrationResult> named =
      Calibrate(s.recording, SurveyOptionsFor(false));
  ASSERT_TRUE(named.ok()) << named.status().message();
  EXPECT_LT(named->survey->spread_deg, 0.8);  // noise: one attitude
}

// One group: the axis from it, nothing left to score it held out.
TEST(Survey, ASingleGroupIsFittedButNotHeldOut) {
  const SurveySimulation s = Simulate(16, 1, 8, true, 6);
  StatusOr<CalibrationResult> result =
      Calibrate(s.recording, SurveyOptionsFor(true));
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_LT(result->survey->spread_deg, 0.6);
  EXPECT_TRUE(std::isnan(result->survey->held_out_spread_deg));
}

TEST(Survey, GroupsNeedThePointingAxisAndTheAxisNeedsGroups) {
  SurveySimulation s = Simulate(16, 2, 8, true, 7);
  CalibrationOptions no_axis = SurveyOptionsFor(true);
  no_axis.survey.pointing_axis.setZero();
  EXPECT_EQ(Calibrate(s.recording, no_axis).status().code(),
            StatusCode::kInvalidInput);
  s.recording.group.clear();
  EXPECT_EQ(Calibrate(s.recording, SurveyOptionsFor(true)).status().code(),
            StatusCode::kInvalidInput);
  CalibrationOptions mag_frame = SurveyOptionsFor(true);
  mag_frame.two_step.gauge = Gauge::kMagUpper;
  EXPECT_EQ(mag_frame.Check().code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace fieldcal
