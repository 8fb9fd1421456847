// The linear two-step: noise-free round trips in every gauge, degenerate data.
#include <gtest/gtest.h>

#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

constexpr double kNoiseFreeTolerance = 1e-9;

using testing::TwoStepFor;

class NoiseFreeRoundTrip
    : public ::testing::TestWithParam<std::tuple<Gauge, double>> {};

TEST_P(NoiseFreeRoundTrip, RecoversTruth) {
  const auto [gauge, angle_deg] = GetParam();
  SimulationOptions options;
  options.mag_noise = options.acc_noise = 0.0;
  options.angle_deg = angle_deg;
  options.random_truth = true;
  options.seed = 7;
  const Simulation sim = Simulate(options);
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim, gauge));
  ASSERT_TRUE(estimate.ok()) << estimate.status().message();
  EXPECT_EQ(estimate->gauge, gauge);
  const Eigen::VectorXd error = ParameterError(*estimate, sim.truth, gauge);
  EXPECT_LT(error.cwiseAbs().maxCoeff(), kNoiseFreeTolerance)
      << "error " << error.transpose();
}

// 53.13 deg: the seed paper's h = (0.8, 0, 0.6); 90 deg: the magnetic equator
// (cos(theta) = 0, where a fixed d = 1 normalisation would fail).
INSTANTIATE_TEST_SUITE_P(
    Gauges, NoiseFreeRoundTrip,
    ::testing::Combine(::testing::Values(Gauge::kMagUpper, Gauge::kAccUpper,
                                         Gauge::kMagSymmetric),
                       ::testing::Values(53.130102, 90.0, 120.0)));

TEST(TwoStep, RawUnitsWithLargeHardIron) {
  SimulationOptions options;
  options.field_norm = 47.06;
  options.gravity_norm = 9.80665;
  options.mag_noise = options.acc_noise = 0.0;
  Simulation sim = Simulate(options);
  // 40 uT hard iron on top of the default (in field units).
  sim.mag.colwise() += Eigen::Vector3d(40.0, -25.0, 30.0);
  sim.truth.mag.b += Eigen::Vector3d(40.0, -25.0, 30.0);
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim, Gauge::kMagUpper));
  ASSERT_TRUE(estimate.ok()) << estimate.status().message();
  const Eigen::VectorXd error =
      ParameterError(*estimate, sim.truth, Gauge::kMagUpper);
  EXPECT_LT(error.cwiseAbs().maxCoeff(), 1e-8) << error.transpose();
}

TEST(TwoStep, RefusesTooFewSamples) {
  SimulationOptions options;
  options.samples = kMinSamples - 1;
  const Simulation sim = Simulate(options);
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim, Gauge::kMagUpper));
  ASSERT_FALSE(estimate.ok());
  EXPECT_NE(estimate.status().message().find("too few samples"),
            std::string::npos)
      << estimate.status().message();
}

TEST(TwoStep, RefusesPlanarRotation) {
  SimulationOptions options;
  options.tilt_limit_deg = 0.0;  // yaw only: rotation about one axis
  const Simulation sim = Simulate(options);
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim, Gauge::kMagUpper));
  ASSERT_FALSE(estimate.ok());
  EXPECT_EQ(estimate.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(estimate.status().message().find("one axis"), std::string::npos)
      << estimate.status().message();
}

TEST(TwoStep, RefusesFieldParallelToGravity) {
  SimulationOptions options;
  options.angle_deg = 0.5;
  options.mag_noise = options.acc_noise = 0.0;
  const Simulation sim = Simulate(options);
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim, Gauge::kMagUpper));
  ASSERT_FALSE(estimate.ok());
  EXPECT_NE(estimate.status().message().find("parallel"), std::string::npos)
      << estimate.status().message();
}

TEST(TwoStep, RefusesHyperboloid) {
  // Readings on a hyperboloid x² + y² - z² = 1: no ellipsoid fits.
  Samples3 mag(3, 200), acc(3, 200);
  for (int i = 0; i < 200; ++i) {
    const double t = 0.1 * i, s = std::sin(0.37 * i) * 1.5;
    mag.col(i) << std::cosh(s) * std::cos(t), std::cosh(s) * std::sin(t),
        std::sinh(s);
    acc.col(i) << std::cos(t), std::sin(t), std::sin(0.37 * i);
  }
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(mag, acc, TwoStepOptions());
  ASSERT_FALSE(estimate.ok());
  EXPECT_EQ(estimate.status().code(), StatusCode::kFitFailed);
  EXPECT_NE(estimate.status().message().find("ellipsoid"), std::string::npos)
      << estimate.status().message();
}

// Seeded noisy seed-paper scenario: the two-step error is of the size of the
// noise-limited spread (a few sigma / sqrt(N) per parameter), not more.
TEST(TwoStep, NoisyErrorsAreNoiseSized) {
  SimulationOptions options;
  options.seed = 3;
  const Simulation sim = Simulate(options);
  StatusOr<Calibration> estimate =
      CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim, Gauge::kMagUpper));
  ASSERT_TRUE(estimate.ok()) << estimate.status().message();
  const Eigen::VectorXd error =
      ParameterError(*estimate, sim.truth, Gauge::kMagUpper);
  // sigma / sqrt(N) = 5.8e-4; allow ten times that per parameter.
  EXPECT_LT(error.cwiseAbs().maxCoeff(), 10 * 0.01 / std::sqrt(300.0))
      << error.transpose();
}

}  // namespace
}  // namespace fieldcal
