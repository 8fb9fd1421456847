// The gyroscope-aided estimator (estimator/gyro.h): the readings cut at the
// sample times, a simulated hand-held recording's calibration, gyroscope
// bias and clock offset recovered within their sigmas, and its refusals.
#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "fieldcal/estimator/gyro.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"
#include "testing.h"

namespace fieldcal {
namespace {

TEST(IntegrationIntervals, CutsEachReadingAtTheSampleTimes) {
  Eigen::VectorXd gyro_time(4);
  gyro_time << 0.0, 0.1, 0.2, 0.3;
  Samples3 rate(3, 4);
  rate << 0, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0;
  Eigen::VectorXd sample_time(3);
  sample_time << 0.05, 0.25, 0.3;
  StatusOr<GyroIntervals> intervals =
      IntegrationIntervals(sample_time, gyro_time, rate);
  ASSERT_TRUE(intervals.ok()) << intervals.status().message();
  EXPECT_EQ(intervals->Size(0), 0);
  // [0.05, 0.25]: readings 0, 1 and 2 for 0.05, 0.1 and 0.05 s.
  ASSERT_EQ(intervals->Size(1), 3);
  const int f = intervals->first[1];
  EXPECT_NEAR(intervals->dt[f], 0.05, 1e-12);
  EXPECT_NEAR(intervals->dt[f + 1], 0.1, 1e-12);
  EXPECT_NEAR(intervals->dt[f + 2], 0.05, 1e-12);
  EXPECT_EQ(intervals->rate(0, f + 2), 2.0);
  // [0.25, 0.3]: the rest of reading 2.
  ASSERT_EQ(intervals->Size(2), 1);
  EXPECT_NEAR(intervals->dt[intervals->first[2]], 0.05, 1e-12);
}

TEST(IntegrationIntervals, LeavesAGapInTheStreamUnlinked) {
  // Readings every 0.1 s over [0, 1] and [2, 3]: nothing over (1.1, 2).
  Eigen::VectorXd gyro_time(22);
  for (int k = 0; k < 11; ++k) {
    gyro_time[k] = 0.1 * k;
    gyro_time[11 + k] = 2.0 + 0.1 * k;
  }
  const Samples3 rate = Samples3::Ones(3, 22);
  Eigen::VectorXd sample_time(4);
  sample_time << 0.5, 0.9, 1.5, 2.5;
  StatusOr<GyroIntervals> intervals =
      IntegrationIntervals(sample_time, gyro_time, rate);
  ASSERT_TRUE(intervals.ok()) << intervals.status().message();
  EXPECT_GT(intervals->Size(1), 0);
  EXPECT_EQ(intervals->Size(2), 0);  // [0.9, 1.5] runs into the gap
  EXPECT_EQ(intervals->Size(3), 0);  // [1.5, 2.5] starts in it
}

TEST(IntegrationIntervals, RefusesTimesThatDoNotIncrease) {
  Eigen::VectorXd gyro_time(3);
  gyro_time << 0.0, 0.1, 0.1;
  EXPECT_EQ(IntegrationIntervals(Eigen::VectorXd::LinSpaced(2, 0.0, 0.1),
                                 gyro_time, Samples3::Zero(3, 3))
                .status()
                .code(),
            StatusCode::kInvalidInput);
}

TEST(GyroNoise, IsTheWhiteNoiseOfReadingsOfASmoothRate) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  Samples3 readings(3, 20000);
  for (Eigen::Index k = 0; k < readings.cols(); ++k) {
    const double t = 0.005 * k;
    readings.col(k) = Eigen::Vector3d(std::sin(t), 0.5 * std::cos(2 * t), 0.1) +
                      0.004 * Eigen::Vector3d(normal(rng), normal(rng),
                                              normal(rng));
  }
  StatusOr<double> noise = GyroNoise(readings);
  ASSERT_TRUE(noise.ok()) << noise.status().message();
  EXPECT_NEAR(*noise, 0.004, 0.0003);
}

// A simulated minute of hand-held motion whose gyroscope's stamps are 20 ms
// early: calibrate --method gyro finds the offset, the gyroscope's bias and
// the calibration within their sigmas.
TEST(GyroAided, RecoversTheCalibrationTheBiasAndTheClockOffset) {
  constexpr double kOffset = 0.02;
  SimulationOptions options;
  options.trajectory = Trajectory::kHandheld;
  options.samples = 3000;
  options.seed = 3;
  const Simulation sim = Simulate(options);
  Recording recording = RecordingOf(sim, /*with_gyro=*/true);
  recording.inertial.time.array() -= kOffset;
  CalibrationOptions calibrate;
  calibrate.method = Method::kGyro;
  StatusOr<CalibrationResult> result = Calibrate(recording, calibrate);
  ASSERT_TRUE(result.ok()) << result.status().message();
  ASSERT_TRUE(result->gyro.has_value());
  const GyroResult& gyro = *result->gyro;
  EXPECT_GT(gyro.links, 2900);
  EXPECT_NEAR(gyro.time_offset, kOffset, 4 * gyro.time_offset_stddev);
  EXPECT_LT(gyro.time_offset_stddev, 0.002);
  const Eigen::Vector3d bias_error = gyro.gyro_bias - sim.mean_gyro_bias;
  EXPECT_LT(bias_error.dot(gyro.gyro_bias_covariance.inverse() * bias_error),
            16.27);  // chi-square, 3 degrees of freedom, 99.9 %
  EXPECT_NEAR(gyro.gyro_noise, options.gyro_noise, 0.25 * options.gyro_noise);
  ASSERT_FALSE(gyro.uncertainty.names.empty());
  const double nees = NeesPerDof(gyro.calibration, sim.truth, gyro.uncertainty);
  EXPECT_LT(nees * 22, testing::kChiSquare22Quantile999);
}

TEST(GyroAided, NeedsAGyroscopeWithTimes) {
  SimulationOptions options;
  options.trajectory = Trajectory::kHandheld;
  options.samples = 1000;
  const Recording recording =
      RecordingOf(Simulate(options), /*with_gyro=*/false);
  CalibrationOptions calibrate;
  calibrate.method = Method::kGyro;
  StatusOr<CalibrationResult> result = Calibrate(recording, calibrate);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(result.status().message().find("needs a gyroscope"),
            std::string::npos)
      << result.status().message();
}

}  // namespace
}  // namespace fieldcal
