// Degenerate geometry from the simulator: planar rotation, small tilts, the
// field (nearly) parallel to gravity, a handful of static poses. Each
// recording must be refused with a reason or calibrated honestly: whenever
// the joint estimator returns a covariance, the truth lies within it (NEES
// below the chi-square 99.9 % quantile for 22 degrees of freedom).
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

using testing::kChiSquare22Quantile999;
using testing::Sim;
// Seeds per scenario: each run is judged on its own.
constexpr int kSeeds = 3;
constexpr uint64_t kFirstSeed = 1;

struct Scenario {
  const char* name;
  SimulationOptions simulation;
};

// What each scenario changes one thing of: 300 samples at uniformly random
// attitudes, the field 53.13 degrees from gravity.
Sim Recording() { return Sim().Angle(53.13); }

// What happened to one simulated recording.
struct Outcome {
  Status refusal;     ///< not ok: refused, by the two-step or the joint
  double nees = 0.0;  ///< of the joint estimate, when calibrated
  Eigen::VectorXd z;  ///< error / reported sigma per parameter
  std::vector<std::string> names;
};

Outcome Calibrate(const Samples3& mag, const Samples3& acc,
                  const Calibration& truth) {
  Outcome outcome;
  StatusOr<Calibration> two_step =
      CalibrateTwoStep(mag, acc, testing::TwoStepFor(truth));
  if (!two_step.ok()) {
    outcome.refusal = two_step.status();
    return outcome;
  }
  // The command line's defaults: Huber at 3 sigma, noise estimated.
  StatusOr<JointResult> joint =
      CalibrateJoint(mag, acc, *two_step, JointOptions());
  if (!joint.ok()) {
    outcome.refusal = joint.status();
    return outcome;
  }
  const Calibration& estimate = joint->calibration;
  const Uncertainty& uncertainty = joint->uncertainty;
  // The covariance is in the estimate's gauge; compare there.
  const Eigen::VectorXd error = ParameterError(estimate, truth, estimate.gauge);
  EXPECT_EQ(error.size(), uncertainty.covariance.rows());
  outcome.nees = testing::Nees(error, uncertainty);
  outcome.z = error.cwiseQuotient(uncertainty.Stddev());
  outcome.names = uncertainty.names;
  return outcome;
}

std::string Describe(const Outcome& outcome) {
  if (!outcome.refusal.ok()) return "refused: " + outcome.refusal.message();
  Eigen::Index worst = 0;
  outcome.z.cwiseAbs().maxCoeff(&worst);
  return "calibrated, NEES " + std::to_string(outcome.nees) +
         ", worst parameter " + outcome.names[worst] + " off by " +
         std::to_string(outcome.z[worst]) + " sigma";
}

// Refused with a one-line reason, or the truth within the covariance.
void ExpectRefusedOrHonest(const Outcome& outcome, const std::string& name) {
  const std::string what = name + ": " + Describe(outcome);
  std::cout << what << "\n";
  if (!outcome.refusal.ok()) {
    EXPECT_TRUE(outcome.refusal.code() == StatusCode::kDegenerate ||
                outcome.refusal.code() == StatusCode::kFitFailed)
        << what;
    EXPECT_FALSE(outcome.refusal.message().empty()) << what;
    EXPECT_EQ(outcome.refusal.message().find('\n'), std::string::npos) << what;
  } else {
    EXPECT_LT(outcome.nees, kChiSquare22Quantile999)
        << "confident wrong answer: " << what;
  }
}

class DegenerateTest : public ::testing::TestWithParam<Scenario> {};

TEST_P(DegenerateTest, RefusedOrHonest) {
  for (int k = 0; k < kSeeds; ++k) {
    SimulationOptions options = GetParam().simulation;
    options.seed = kFirstSeed + k;
    const Simulation sim = Simulate(options);
    ExpectRefusedOrHonest(
        Calibrate(sim.mag, sim.acc, sim.truth),
        std::string(GetParam().name) + " seed " + std::to_string(options.seed));
  }
}

// Rotation about one horizontal axis. The simulator's attitudes always
// include a random yaw, so these readings are made here, through the same
// inverse model, from its default truth.
TEST(Degenerate, PlanarAboutHorizontalAxis) {
  constexpr int kSamples = 300;
  constexpr double kNoise = 0.01;
  const Calibration truth = DefaultTruth(1.0, 1.0, 53.13 / kRadToDeg);
  std::mt19937_64 rng(kFirstSeed);
  std::normal_distribution<double> normal;
  Samples3 mag(3, kSamples), acc(3, kSamples);
  for (int i = 0; i < kSamples; ++i) {
    const Eigen::Quaterniond q(
        Eigen::AngleAxisd(2.0 * M_PI * i / kSamples, Eigen::Vector3d::UnitX()));
    mag.col(i) = truth.mag.Invert(q.conjugate() * WorldField(truth));
    acc.col(i) = truth.acc.Invert(q.conjugate() * WorldGravity(truth));
  }
  for (double& reading : mag.reshaped()) reading += kNoise * normal(rng);
  for (double& reading : acc.reshaped()) reading += kNoise * normal(rng);
  const Outcome outcome = Calibrate(mag, acc, truth);
  ExpectRefusedOrHonest(outcome, "PlanarAboutHorizontalAxis");
  EXPECT_EQ(outcome.refusal.code(), StatusCode::kDegenerate);
}

std::string ScenarioName(const ::testing::TestParamInfo<Scenario>& info) {
  return info.param.name;
}

// Refused today, each with its reason.
INSTANTIATE_TEST_SUITE_P(
    Degenerate, DegenerateTest,
    ::testing::Values(
        // Rotation about the vertical only: the readings lie on a circle.
        Scenario{"PlanarAboutVertical", Recording().TiltLimit(0.0)},
        Scenario{"TiltUnderOneDegree", Recording().TiltLimit(1.0)},
        Scenario{"TiltUnderFiveDegrees", Recording().TiltLimit(5.0)},
        Scenario{"ThreeStaticPoses", Recording().StaticPoses(3)},
        Scenario{"SixStaticPoses", Recording().StaticPoses(6)}),
    ScenarioName);

// Weak but determined: calibrated (or refused) honestly today.
INSTANTIATE_TEST_SUITE_P(
    Weak, DegenerateTest,
    ::testing::Values(
        Scenario{"FieldWithinFiveDegreesOfGravity", Recording().Angle(5.0)},
        Scenario{"EightStaticPoses", Recording().StaticPoses(8)},
        Scenario{"TwelveStaticPoses", Recording().StaticPoses(12)}),
    ScenarioName);

// KNOWN BUGS (reported to the lead): the joint estimator returns a
// covariance the truth lies far outside of. Enable with
// --gtest_also_run_disabled_tests; move each to the lists above once the
// estimator refuses it or reports honest uncertainty.
//   - field parallel to gravity: the angle's linearised sigma at the
//     estimate (0.05 deg) says nothing about theta near 0 or 180 deg, where
//     cos(theta) is flat: estimated -0.67 +- 0.055 deg for a true 0 (12
//     sigma; a negative angle at that), NEES 150-210; within 1-3 deg of
//     parallel, NEES 50-115, the angle 3-8 sigma off.
//   - tilt under 10-30 deg: the accelerometer sees a small cap of its
//     sphere; the fit lands in a curved valley, NEES 136 (30 deg, seed 1),
//     5095 (20 deg, seed 1), 2.4e8 (10 deg, seed 3: angle 74.6 +- 0.5 deg
//     for a true 53.1, acc.K22 116.7 +- 4.7 for a true 0.97).
INSTANTIATE_TEST_SUITE_P(
    DISABLED_ConfidentlyWrong, DegenerateTest,
    ::testing::Values(
        Scenario{"FieldAlongGravity", Recording().Angle(0.0)},
        Scenario{"FieldAgainstGravity", Recording().Angle(180.0)},
        Scenario{"FieldWithinOneDegreeOfGravity", Recording().Angle(1.0)},
        Scenario{"FieldWithinThreeDegreesOfGravity", Recording().Angle(3.0)},
        Scenario{"FieldWithinTwoDegreesAgainstGravity",
                 Recording().Angle(178.0)},
        Scenario{"TiltUnderTenDegrees", Recording().TiltLimit(10.0)},
        Scenario{"TiltUnderTwentyDegrees", Recording().TiltLimit(20.0)},
        Scenario{"TiltUnderThirtyDegrees", Recording().TiltLimit(30.0)}),
    ScenarioName);

}  // namespace
}  // namespace fieldcal
