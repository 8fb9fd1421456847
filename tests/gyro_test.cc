// The gyroscope-aided estimator (estimator/gyro.h): the readings cut at the
// sample times, the link's derivatives and its first-order clock offset, a simulated hand-held recording's calibration, gyroscope
// bias and clock offset recovered within their sigmas, and its refusals.
#include <cmath>
#include <random>
#include <string>

#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <gtest/gtest.h>

#include "fieldcal/estimator/gyro.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/residuals/gyro_link.h"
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

// A reading at the limit of the gyroscope's range does not give the rate:
// the intervals it covers are left unlinked, the others kept.
TEST(IntegrationIntervals, LeavesAClippedReadingsIntervalsUnlinked) {
  const Eigen::VectorXd sample_time = Eigen::VectorXd::LinSpaced(5, 0.0, 0.4);
  const Eigen::VectorXd gyro_time = Eigen::VectorXd::LinSpaced(41, 0.0, 0.4);
  const Samples3 rate = Samples3::Ones(3, 41);
  std::vector<bool> clipped(41, false);
  clipped[15] = true;  // t = 0.15 s, in interval 2 (0.1 to 0.2 s)
  StatusOr<GyroIntervals> all =
      IntegrationIntervals(sample_time, gyro_time, rate);
  StatusOr<GyroIntervals> cut =
      IntegrationIntervals(sample_time, gyro_time, rate, clipped);
  ASSERT_TRUE(all.ok() && cut.ok()) << cut.status().message();
  for (int i = 1; i < 5; ++i) {
    EXPECT_GT(all->Size(i), 0);
    EXPECT_EQ(cut->Size(i), i == 2 ? 0 : all->Size(i)) << i;
  }
  EXPECT_FALSE(IntegrationIntervals(sample_time, gyro_time, rate,
                                    std::vector<bool>(40, false))
                   .ok());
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

// Readings every 5 ms of the rate (sin 3t, cos 2t, t / 2) rad/s over 1 s.
GyroReadings SmoothRate() {
  GyroReadings gyro;
  gyro.time = Eigen::VectorXd::LinSpaced(201, 0.0, 1.0);
  gyro.rate.resize(3, 201);
  for (Eigen::Index k = 0; k < 201; ++k) {
    const double t = gyro.time[k];
    gyro.rate.col(k) << std::sin(3 * t), std::cos(2 * t), 0.5 * t;
  }
  return gyro;
}

// The link of samples at `sample_time` over their interval 1, unit sigma.
GyroLinkCost LinkOf(const Eigen::VectorXd& sample_time, const GyroReadings& gyro,
                    double shift) {
  StatusOr<GyroIntervals> cut = IntegrationIntervals(
      sample_time, (gyro.time.array() + shift).matrix(), gyro.rate);
  EXPECT_TRUE(cut.ok()) << cut.status().message();
  return GyroLinkCost(cut->rate.middleCols(cut->first[1], cut->Size(1)),
                      cut->dt.segment(cut->first[1], cut->Size(1)), 1.0);
}

TEST(GyroLinkCost, AutodiffAgreesWithNumericDerivatives) {
  Eigen::VectorXd sample_time(2);
  sample_time << 0.3013, 0.3213;
  ceres::AutoDiffCostFunction<GyroLinkCost, 3, 4, 4, 3, 1, 9> cost(
      new GyroLinkCost(LinkOf(sample_time, SmoothRate(), 0.0)));
  const Eigen::Quaterniond from =
      Eigen::Quaterniond(0.9, 0.1, -0.3, 0.2).normalized();
  const Eigen::Quaterniond to =
      (from * Eigen::Quaterniond(1.0, 0.004, 0.011, 0.002)).normalized();
  const Eigen::Vector3d bias(0.01, -0.02, 0.005);
  const double offset = 0.007;
  const double matrix[9] = {1.01, 0.003, -0.02, 0.004, 0.98, 0.01,
                            0.02, -0.01, 1.005};
  const double* parameters[] = {from.coeffs().data(), to.coeffs().data(),
                                bias.data(), &offset, matrix};
  ceres::EigenQuaternionManifold quaternion;
  const std::vector<const ceres::Manifold*> manifolds = {
      &quaternion, &quaternion, nullptr, nullptr, nullptr};
  ceres::GradientChecker checker(&cost, &manifolds, ceres::NumericDiffOptions());
  ceres::GradientChecker::ProbeResults results;
  checker.Probe(parameters, 1e-6, &results);
  EXPECT_TRUE(results.return_value) << results.error_log;
}

// Shifting the gyroscope's stamps by d and cutting again is, to first order
// in d, the link of the unshifted cut with offset d. Over 20 ms whose rate
// changes by some 0.05 rad/s, a 12 ms shift (more than two reading periods)
// moves the rotation by about (w_a - w_b) d = 5e-4 rad; the first order
// leaves under a twentieth of that.
TEST(GyroLinkCost, TimeOffsetIsTheShiftedCutToFirstOrder) {
  Eigen::VectorXd sample_time(2);
  sample_time << 0.3013, 0.3213;
  constexpr double kShift = 0.012;
  const GyroReadings gyro = SmoothRate();
  const GyroBiasLinkCost unshifted{LinkOf(sample_time, gyro, 0.0)};
  const GyroBiasLinkCost shifted{LinkOf(sample_time, gyro, kShift)};
  const Eigen::Quaterniond identity = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  const auto link = [&](const GyroBiasLinkCost& cost, double offset) {
    Eigen::Vector3d r;
    cost(identity.coeffs().data(), identity.coeffs().data(), bias.data(),
         &offset, r.data());
    return r;
  };
  const Eigen::Vector3d exact = link(shifted, 0.0);
  const double unmodelled = (link(unshifted, 0.0) - exact).norm();
  EXPECT_GT(unmodelled, 3e-4);
  EXPECT_LT((link(unshifted, kShift) - exact).norm(), 0.05 * unmodelled);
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

// Readings quantised to steps of 0.01 rad/s, four times their noise of
// 0.0025: most second differences are zero, and their RMS gives the noise
// to within the quantisation's share; readings that never change are
// refused.
TEST(GyroNoise, OfQuantisedReadingsIsTheirRmsAndOfConstantOnesRefused) {
  constexpr double kStep = 0.01;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Samples3 readings(3, 20000);
  for (Eigen::Index k = 0; k < readings.cols(); ++k) {
    for (int a = 0; a < 3; ++a) {
      readings(a, k) = kStep * std::round((0.1 + 0.0025 * normal(rng)) / kStep);
    }
  }
  StatusOr<double> noise = GyroNoise(readings);
  ASSERT_TRUE(noise.ok()) << noise.status().message();
  EXPECT_GT(*noise, 0.001);
  EXPECT_LT(*noise, 0.006);
  readings.setConstant(0.1);
  noise = GyroNoise(readings);
  ASSERT_FALSE(noise.ok());
  EXPECT_EQ(noise.status().code(), StatusCode::kDegenerate);
}

// A simulated hand-held recording of `samples` with its gyroscope (seed 3).
SimulationOptions Handheld(int samples) {
  SimulationOptions options;
  options.trajectory = Trajectory::kHandheld;
  options.samples = samples;
  options.seed = 3;
  return options;
}

// The gyroscope's mean bias and the calibration within their sigmas
// (chi-square at 99.9 %: 3 and 22 degrees of freedom).
void ExpectWithinSigmas(const Simulation& sim, const GyroResult& gyro) {
  const Eigen::Vector3d bias_error = gyro.gyro_bias - sim.mean_gyro_bias;
  EXPECT_LT(bias_error.dot(gyro.gyro_bias_covariance.inverse() * bias_error),
            16.27);
  ASSERT_FALSE(gyro.uncertainty.names.empty());
  const double nees = NeesPerDof(gyro.calibration, sim.truth, gyro.uncertainty);
  EXPECT_LT(nees * 22, testing::kChiSquare22Quantile999);
}

// A simulated minute of hand-held motion whose inertial chip's stamps are
// 20 ms early, its accelerometer paired with the magnetometer by them (20 ms
// off, as a loader would): calibrate --method gyro finds the offset, pairs
// the accelerometer again and finds the gyroscope's bias and the
// calibration within their sigmas.
TEST(GyroAided, RecoversTheCalibrationTheBiasAndTheClockOffset) {
  constexpr double kOffset = 0.02;
  SimulationOptions options = Handheld(3000);
  const Simulation sim = Simulate(options);
  Recording recording = RecordingOf(sim, /*with_gyro=*/true);
  InertialStream& inertial = recording.inertial;
  inertial.time.array() -= kOffset;
  for (Eigen::Index i = 0; i < recording.acc.cols(); ++i) {
    recording.acc.col(i) =
        InterpolateReading(inertial.time, inertial.acc, recording.time[i]);
  }
  CalibrationOptions calibrate;
  calibrate.method = Method::kGyro;
  StatusOr<CalibrationResult> result = Calibrate(recording, calibrate);
  ASSERT_TRUE(result.ok()) << result.status().message();
  ASSERT_TRUE(result->gyro.has_value());
  const GyroResult& gyro = *result->gyro;
  EXPECT_GT(gyro.links, 2900);
  // The simulated bias walks; by default it is estimated once a second.
  EXPECT_EQ(gyro.bias_track.size(), 60u);
  EXPECT_EQ(gyro.bias_walk, kGyroBiasWalk);
  EXPECT_NEAR(gyro.time_offset, kOffset, 4 * gyro.time_offset_stddev);
  EXPECT_NEAR(gyro.acc_shift, kOffset, 0.002);
  EXPECT_LT(gyro.time_offset_stddev, 0.002);
  EXPECT_NEAR(gyro.gyro_noise, options.gyro_noise, 0.25 * options.gyro_noise);
  ExpectWithinSigmas(sim, gyro);
}

// The simulated gyroscope clipped at 1 rad/s (3 % of its readings, in
// bursts): the still test finds the clipped readings, their intervals are
// left unlinked, and the bias and the calibration are still found within
// their sigmas (with every link, the bias was 20 of them off). Runs of
// linked samples between the bursts without a still sample turn freely
// about the field, which the covariance's elimination must take.
TEST(GyroAided, AGyroscopeAtItsRangeLimitLeavesThoseIntervalsUnlinked) {
  constexpr double kRange = 1.0;
  SimulationOptions options = Handheld(3000);
  const Simulation sim = Simulate(options);
  Recording recording = RecordingOf(sim, /*with_gyro=*/true);
  Samples3& gyro_readings = recording.inertial.gyro;
  gyro_readings = gyro_readings.cwiseMax(-kRange).cwiseMin(kRange);
  const int clipped =
      static_cast<int>((gyro_readings.array().abs() >= kRange).colwise().any().count());
  ASSERT_GT(clipped, 0.01 * gyro_readings.cols());
  CalibrationOptions calibrate;
  calibrate.method = Method::kGyro;
  StatusOr<CalibrationResult> result = Calibrate(recording, calibrate);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const GyroResult& gyro = *result->gyro;
  EXPECT_EQ(gyro.clipped_readings, clipped);
  EXPECT_LT(gyro.links, 2950);
  EXPECT_GT(gyro.links, 2000);
  ExpectWithinSigmas(sim, gyro);
}

// A gyroscope whose scales are 1-2 % off and whose axes are turned 1.5 deg
// from the accelerometer's: --gyro_model full finds its matrix within its
// sigmas, and the calibration with it.
TEST(GyroAided, RecoversTheGyroscopesMatrix) {
  SimulationOptions options = Handheld(1500);
  options.gyro_matrix =
      Eigen::AngleAxisd(0.026, Eigen::Vector3d(1, -2, 1).normalized())
          .toRotationMatrix() *
      Eigen::Vector3d(1.02, 0.99, 1.01).asDiagonal();
  const Simulation sim = Simulate(options);
  CalibrationOptions calibrate;
  calibrate.method = Method::kGyro;
  calibrate.gyro_model = SensorModel::kFull;
  StatusOr<CalibrationResult> result =
      Calibrate(RecordingOf(sim, /*with_gyro=*/true), calibrate);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const GyroResult& gyro = *result->gyro;
  ASSERT_EQ(gyro.gyro_model, SensorModel::kFull);
  Eigen::Matrix<double, 9, 1> error;
  for (int e = 0; e < 9; ++e) {
    error[e] = gyro.gyro_matrix(e / 3, e % 3) - options.gyro_matrix(e / 3, e % 3);
  }
  EXPECT_LT(error.dot(gyro.gyro_matrix_covariance.inverse() * error),
            27.88);  // chi-square, 9 degrees of freedom, 99.9 %
  EXPECT_LT(gyro.gyro_matrix_covariance.diagonal().cwiseSqrt().maxCoeff(), 0.01);
  const double nees = NeesPerDof(gyro.calibration, sim.truth, gyro.uncertainty);
  EXPECT_LT(nees * 22, testing::kChiSquare22Quantile999);
}

// The gyroscope's axes are the accelerometer's: a restricted magnetometer
// with a full accelerometer (which then carries the rotation between the
// sensors, so its calibrated frame is the magnetometer's) is refused; with
// both restricted the frames are one, and the fit runs (as where the model
// choice restricts both).
TEST(GyroAided, RefusesOnlyAFullAccelerometerInTheMagnetometersFrame) {
  SimulationOptions options = Handheld(1500);
  const Recording recording =
      RecordingOf(Simulate(options), /*with_gyro=*/true);
  CalibrationOptions calibrate;
  calibrate.method = Method::kGyro;
  calibrate.models.mag_model = SensorModel::kSymmetric;
  calibrate.models.acc_model = SensorModel::kSymmetric;
  StatusOr<CalibrationResult> both = Calibrate(recording, calibrate);
  ASSERT_TRUE(both.ok()) << both.status().message();
  ASSERT_TRUE(both->gyro.has_value());
  EXPECT_EQ(both->calibration.acc_model, SensorModel::kSymmetric);
  EXPECT_GT(both->gyro->links, 1400);
  calibrate.models.acc_model = SensorModel::kFull;
  StatusOr<CalibrationResult> one = Calibrate(recording, calibrate);
  ASSERT_FALSE(one.ok());
  EXPECT_EQ(one.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(one.status().message().find("accelerometer's frame"),
            std::string::npos)
      << one.status().message();
}

// The gyroscope's stream an hour after the samples: no interval has a
// reading, so nothing links the attitudes.
TEST(GyroAided, RefusesAGyroscopeThatLinksNoSamples) {
  const Simulation sim = Simulate(Handheld(500));
  GyroOptions options;
  options.gyro_noise = 0.01;
  const GyroReadings late{(sim.inertial.time.array() + 3600.0).matrix(),
                          sim.inertial.gyro, {}};
  StatusOr<GyroResult> result = CalibrateGyroAided(
      sim.mag, sim.acc, sim.time, late, sim.truth, options);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(result.status().message().find("no gyroscope reading falls"),
            std::string::npos)
      << result.status().message();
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
