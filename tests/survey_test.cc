// Survey groups (survey.h): the spread figure, the pointing axis estimated
// from simulated rolled groups, and the degenerate groups.
#include "fieldcal/estimator/survey.h"

#include <gtest/gtest.h>

#include <cmath>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"

namespace fieldcal {
namespace {

constexpr double kDeg = M_PI / 180.0;

// The survey scenario's instrument (simulate.h): `free_shots` free shots,
// then `groups` groups of 8 shots, rolled by `roll_deg` in all and aimed
// with an error of `aiming_deg`.
struct SurveySimulation {
  Simulation sim;
  Eigen::Vector3d axis;  // the true pointing axis
  Recording recording;
};

SurveySimulation SimulateSurvey(int free_shots, int groups, double roll_deg,
                                uint64_t seed, double aiming_deg = 0.0) {
  SimulationOptions options = FindScenario("survey")->simulation;
  options.samples = free_shots;
  options.survey_groups = groups;
  options.survey_roll_deg = roll_deg;
  options.survey_aiming_deg = aiming_deg;
  options.seed = seed;
  SurveySimulation s;
  s.sim = Simulate(options);
  s.axis = TiltedAxis<double>(s.sim.named_axis, s.sim.pointing_tilt.data());
  s.recording = RecordingOf(s.sim);
  return s;
}

// The true (east, north, up) direction of shot i: simulate.h's world has
// the field's horizontal part along x and up along z, so east is -y.
Eigen::Vector3d TrueDirection(const SurveySimulation& s, int i) {
  const Eigen::Vector3d d = s.sim.attitude[i] * s.axis;
  return Eigen::Vector3d(-d.y(), d.x(), d.z());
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
  const SurveySimulation s = SimulateSurvey(16, 2, 360, 3);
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
  // Each shot's azimuth and inclination against the truth's.
  for (int i : {0, 16, 31}) {
    const SurveyShot& shot = survey.shots[i];
    double azimuth, inclination;
    AzimuthInclinationDeg(TrueDirection(s, i), &azimuth, &inclination);
    const double azimuth_error =
        std::remainder(shot.azimuth_deg - azimuth, 360.0);
    EXPECT_LT(std::abs(azimuth_error), 4 * shot.azimuth_sigma_deg) << i;
    EXPECT_LT(std::abs(shot.inclination_deg - inclination),
              4 * shot.inclination_sigma_deg)
        << i;
  }

  // Held at the named axis, the calibration takes up part of the tilt, and
  // the groups spread more.
  StatusOr<CalibrationResult> named =
      Calibrate(s.recording, SurveyOptionsFor(false));
  ASSERT_TRUE(named.ok()) << named.status().message();
  EXPECT_GT(named->survey->spread_deg, 1.3 * survey.spread_deg);
}

TEST(Survey, AGroupOfOneShotIsRefused) {
  SurveySimulation s = SimulateSurvey(16, 2, 360, 4);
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
  const SurveySimulation s = SimulateSurvey(30, 1, 0, 5);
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
  const SurveySimulation s = SimulateSurvey(16, 1, 360, 6);
  StatusOr<CalibrationResult> result =
      Calibrate(s.recording, SurveyOptionsFor(true));
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_LT(result->survey->spread_deg, 0.6);
  EXPECT_TRUE(std::isnan(result->survey->held_out_spread_deg));
}

TEST(Survey, GroupsNeedThePointingAxisAndTheAxisNeedsGroups) {
  SurveySimulation s = SimulateSurvey(16, 2, 360, 7);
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

// The instruments' protocol, 24 shots, is enough shots for the joint (the
// survey Monte Carlo below); the diagnosis does not call it too few.
TEST(Survey, TheProtocolsShotsAreEnoughForTheDiagnosis) {
  const SurveySimulation s = SimulateSurvey(8, 2, 360, 14);
  StatusOr<CalibrationResult> result =
      Calibrate(s.recording, SurveyOptionsFor(true));
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->diagnosis.acc_samples, 24);
  for (const std::string& reason : result->diagnosis.reasons) {
    EXPECT_EQ(reason.find("samples carry"), std::string::npos) << reason;
  }
}

// --- the bound with the groups' constraint (bound.h) ---

StatusOr<SurveyBound> BoundOf(const Simulation& sim) {
  return SurveyCramerRaoBound(sim.truth, sim.attitude, sim.group,
                              sim.named_axis, sim.pointing_tilt, sim.mag_noise,
                              sim.acc_noise);
}

// Shots held to one direction are a sub-model of the same shots free, so
// their information on the calibration is at least as large, although the
// pointing axis is estimated too: the difference of the bounds is positive
// semi-definite, and here most of the gain is real.
TEST(SurveyBound, GroupsAddInformationToTheSameShots) {
  const SurveySimulation s = SimulateSurvey(8, 2, 360, 11);
  const StatusOr<SurveyBound> grouped = BoundOf(s.sim);
  ASSERT_TRUE(grouped.ok()) << grouped.status().message();
  const StatusOr<Uncertainty> free = CramerRaoBound(
      s.sim.truth, s.sim.attitude, s.sim.mag_noise, s.sim.acc_noise,
      Gauge::kAccUpper);
  ASSERT_TRUE(free.ok()) << free.status().message();
  const Eigen::MatrixXd gain =
      free->covariance - grouped->calibration.covariance;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(gain);
  EXPECT_GT(eigen.eigenvalues().minCoeff(), -1e-9 * free->covariance.trace());
  EXPECT_LT(grouped->calibration.covariance.trace(),
            0.9 * free->covariance.trace());
  // A tenth of a degree per tilt from two groups of eight.
  for (int k = 0; k < 2; ++k) {
    EXPECT_GT(std::sqrt(grouped->tilt(k, k)), 0.03 * kDeg);
    EXPECT_LT(std::sqrt(grouped->tilt(k, k)), 0.3 * kDeg);
  }
}

TEST(SurveyBound, GroupsNotRolledDoNotDetermineTheTilt) {
  const SurveySimulation s = SimulateSurvey(8, 2, 0, 12);
  const StatusOr<SurveyBound> bound = BoundOf(s.sim);
  ASSERT_FALSE(bound.ok());
  EXPECT_EQ(bound.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(bound.status().message().find("pointing_tilt"), std::string::npos)
      << bound.status().message();
}

TEST(SurveyBound, NeedsTheAccelerometersFrame) {
  SurveySimulation s = SimulateSurvey(8, 2, 360, 13);
  s.sim.truth = ToGauge(s.sim.truth, Gauge::kMagUpper);
  EXPECT_EQ(BoundOf(s.sim).status().code(), StatusCode::kInvalidInput);
}

// The survey scenario: the joint with the groups at the bound that includes
// them, with an honest covariance, and the two-step (no groups) far above.
TEST(SurveyMonteCarlo, JointIsAtTheBoundOfTheGroups) {
  MonteCarloOptions options;
  options.simulation = FindScenario("survey")->simulation;
  options.runs = 200;
  options.methods = {Method::kTwoStep, Method::kJoint};
  options.method.gauge = Gauge::kAccUpper;
  options.num_threads = 2;
  const StatusOr<MonteCarloResult> result = RunMonteCarlo(options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const MethodSummary& two_step = result->methods[0];
  const MethodSummary& joint = result->methods[1];
  ASSERT_EQ(joint.runs_ok, 200);
  EXPECT_GT(joint.total_ratio, 0.95);
  EXPECT_LT(joint.total_ratio, 1.1);
  EXPECT_GT(joint.nees_median_per_dof, 0.6);
  EXPECT_LT(joint.nees_median_per_dof, 1.2);
  EXPECT_GT(two_step.total_ratio, 1.5);
  options.method.gauge = Gauge::kMagUpper;
  EXPECT_EQ(RunMonteCarlo(options).status().code(), StatusCode::kInvalidInput);
}

// Shots aimed off their group's direction by 0.5 deg, several times what
// the sensors' noise does to a direction, spread their groups beyond that
// noise: the misfit widens the covariance, so that the errors of the tilts
// and of the calibration stay within their reported sigmas.
TEST(SurveyMonteCarlo, AimingErrorsWidenTheCovariance) {
  const int runs = 60;
  double tilt_nees = 0.0, calibration_nees = 0.0, misfit = 0.0;
  int widened = 0;
  for (int r = 0; r < runs; ++r) {
    const SurveySimulation s = SimulateSurvey(8, 2, 360, 200 + r, 0.5);
    CalibrationOptions options = SurveyOptionsFor(true);
    options.survey.hold_out = false;
    StatusOr<CalibrationResult> result = Calibrate(s.recording, options);
    ASSERT_TRUE(result.ok()) << result.status().message();
    const JointResult& joint = *result->joint;
    widened += joint.misfit.covariance_widened;
    misfit += joint.group_misfit / runs;
    const Eigen::Vector2d e = joint.axis_tilt - s.sim.pointing_tilt;
    tilt_nees += e.dot(joint.axis_tilt_covariance.inverse() * e) / 2 / runs;
    const Eigen::VectorXd error =
        ParameterError(result->calibration, s.sim.truth, Gauge::kAccUpper);
    const Eigen::MatrixXd& C = result->uncertainty()->covariance;
    calibration_nees += error.dot(C.ldlt().solve(error)) / error.size() / runs;
  }
  EXPECT_GT(misfit, 2.0);
  EXPECT_GE(widened, runs * 9 / 10);
  EXPECT_LT(tilt_nees, 1.5);
  EXPECT_LT(calibration_nees, 1.5);
}

// The pointing axis's tilt at its own bound over the scenario's runs.
TEST(SurveyMonteCarlo, TiltIsAtItsBound) {
  double squared_error = 0.0, bound_trace = 0.0;
  const int runs = 100;
  for (int r = 0; r < runs; ++r) {
    const SurveySimulation s = SimulateSurvey(8, 2, 360, 100 + r);
    CalibrationOptions options = SurveyOptionsFor(true);
    options.selection.select_static = false;
    options.survey.hold_out = false;
    StatusOr<CalibrationResult> result = Calibrate(s.recording, options);
    ASSERT_TRUE(result.ok()) << result.status().message();
    const StatusOr<SurveyBound> bound = BoundOf(s.sim);
    ASSERT_TRUE(bound.ok()) << bound.status().message();
    squared_error +=
        (result->survey->tilt_deg * kDeg - s.sim.pointing_tilt).squaredNorm();
    bound_trace += bound->tilt.trace();
  }
  const double ratio = std::sqrt(squared_error / bound_trace);
  EXPECT_GT(ratio, 0.8);
  EXPECT_LT(ratio, 1.25);
}

}  // namespace
}  // namespace fieldcal
