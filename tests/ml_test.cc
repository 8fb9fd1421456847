// The latent-attitude ML estimator: noise-free round trips in every gauge,
// static poses, noise estimation, outliers, and a Monte Carlo against its
// own covariance and the Cramer-Rao bound.
#include <cmath>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/ml.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

constexpr double kNoiseFreeTolerance = 1e-9;
using testing::kChiSquare22Quantile999;
using testing::Nees;
using testing::Sim;
using testing::TwoStep;
constexpr int kFree = 22;

// The truth in `gauge`, every free parameter moved by about `size`.
Calibration Perturbed(const Calibration& truth, Gauge gauge, double size,
                      uint64_t seed) {
  return testing::Perturbed(ToGauge(truth, gauge), size, seed);
}

// The ML estimate with `ml` started from the two-step calibration of `sim`;
// a failed two-step is returned as it is.
StatusOr<MlResult> MlFromTwoStep(const Simulation& sim,
                                 const MlOptions& ml = MlOptions()) {
  StatusOr<Calibration> initial = TwoStep(sim);
  if (!initial.ok()) return initial.status();
  return CalibrateMl(sim.mag, sim.acc, *initial, ml);
}

// e^T C^-1 e of an estimate's error against its own covariance.
double NormalizedError(const MlResult& result, const Calibration& truth) {
  const Eigen::VectorXd e =
      ParameterError(result.calibration, truth, result.calibration.gauge);
  return Nees(e, result.uncertainty);
}

class NoiseFreeRoundTrip : public ::testing::TestWithParam<Gauge> {};

TEST_P(NoiseFreeRoundTrip, RecoversTruth) {
  const Gauge gauge = GetParam();
  const Simulation sim = Simulate(Sim().NoiseFree().RandomTruth().Seed(21));
  MlOptions ml;
  ml.mag_noise = ml.acc_noise = 0.01;
  ml.correct_bias = false;  // it would remove the bias of noise 0.01
  StatusOr<MlResult> result =
      CalibrateMl(sim.mag, sim.acc, Perturbed(sim.truth, gauge, 1e-2, 1), ml);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->calibration.gauge, gauge);
  const Eigen::VectorXd error =
      ParameterError(result->calibration, sim.truth, gauge);
  EXPECT_LT(error.cwiseAbs().maxCoeff(), kNoiseFreeTolerance)
      << "error " << error.transpose();
  EXPECT_TRUE(result->rejected.empty());
  EXPECT_EQ(result->uncertainty.names.size(), size_t(kFree));
}

INSTANTIATE_TEST_SUITE_P(Gauges, NoiseFreeRoundTrip,
                         ::testing::Values(Gauge::kMagUpper, Gauge::kAccUpper,
                                           Gauge::kMagSymmetric));

// Restricted magnetometer models: the truth has the model's form in the
// frame it fixes (mag_frame), the readings are made from it, the held
// blocks start at their true values.
class RestrictedModelRoundTrip : public ::testing::TestWithParam<SensorModel> {
};

TEST_P(RestrictedModelRoundTrip, RecoversTruth) {
  Simulation sim = Simulate(Sim().NoiseFree().Seed(27));
  Calibration& truth = sim.truth;
  truth.mag_model = GetParam();
  truth.gauge = Gauge::kMagFrame;
  truth.mag.K =
      GetParam() == SensorModel::kSphere
          ? Eigen::Matrix3d(1.07 * Eigen::Matrix3d::Identity())
          : Eigen::Matrix3d(Eigen::Vector3d(1.10, 0.93, 1.04).asDiagonal());
  for (int i = 0; i < sim.mag.cols(); ++i) {
    sim.mag.col(i) =
        truth.mag.Invert(sim.attitude[i].conjugate() * WorldField(truth));
  }
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(truth);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Eigen::VectorXd packed = blocks.Pack();
  for (int k = 0; k < packed.size(); ++k) packed[k] += 1e-2 * normal(rng);
  blocks.Unpack(packed);
  MlOptions ml;
  ml.mag_noise = ml.acc_noise = 0.01;
  ml.correct_bias = false;  // it would remove the bias of noise 0.01
  StatusOr<MlResult> result =
      CalibrateMl(sim.mag, sim.acc, blocks.ToCalibration(truth), ml);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->calibration.gauge, Gauge::kMagFrame);
  EXPECT_EQ(result->calibration.mag_model, GetParam());
  const Eigen::VectorXd error =
      CalibrationBlocks::FromCalibration(result->calibration).Pack() -
      CalibrationBlocks::FromCalibration(truth).Pack();
  EXPECT_LT(error.cwiseAbs().maxCoeff(), kNoiseFreeTolerance)
      << "error " << error.transpose();
  EXPECT_LT((result->calibration.mag.K - truth.mag.K).cwiseAbs().maxCoeff(),
            kNoiseFreeTolerance);
  EXPECT_EQ(result->uncertainty.names,
            CalibrationBlocks::FromCalibration(truth).Names());
}

INSTANTIATE_TEST_SUITE_P(Models, RestrictedModelRoundTrip,
                         ::testing::Values(SensorModel::kSymmetric,
                                           SensorModel::kDiagonal,
                                           SensorModel::kSphere,
                                           SensorModel::kBias));

TEST(CalibrateMl, NoiseFreeWithEstimatedNoise) {
  const Simulation sim = Simulate(Sim().NoiseFree().Seed(22));
  StatusOr<MlResult> result =
      CalibrateMl(sim.mag, sim.acc,
                  Perturbed(sim.truth, Gauge::kMagUpper, 1e-2, 2), MlOptions());
  ASSERT_TRUE(result.ok()) << result.status().message();
  const Eigen::VectorXd error =
      ParameterError(result->calibration, sim.truth, Gauge::kMagUpper);
  EXPECT_LT(error.cwiseAbs().maxCoeff(), kNoiseFreeTolerance)
      << "error " << error.transpose();
  EXPECT_LT(result->mag_noise, kNoiseFreeTolerance);
  EXPECT_LT(result->acc_noise, kNoiseFreeTolerance);
}

TEST(CalibrateMl, StaticPosesNoiseFree) {
  const SimulationOptions options = Sim().NoiseFree().StaticPoses(20).Seed(23);
  const Simulation sim = Simulate(options);
  MlOptions ml;
  ml.mag_noise = ml.acc_noise = 0.01;
  ml.correct_bias = false;  // it would remove the bias of noise 0.01
  ml.pose = &sim.pose;
  StatusOr<MlResult> result = CalibrateMl(
      sim.mag, sim.acc, Perturbed(sim.truth, Gauge::kAccUpper, 1e-2, 3), ml);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->attitudes.size(), size_t(options.static_poses));
  const Eigen::VectorXd error =
      ParameterError(result->calibration, sim.truth, Gauge::kAccUpper);
  EXPECT_LT(error.cwiseAbs().maxCoeff(), kNoiseFreeTolerance)
      << "error " << error.transpose();
}

// Static poses with noise: the estimate within its covariance, which is the
// bound for shared attitudes, and the noise recovered although each pose's
// attitude is fitted to only its own few samples.
TEST(CalibrateMl, StaticPosesNoisy) {
  constexpr double kNoiseTolerance = 0.1;       // relative; ~3 sigma at N = 600
  constexpr double kCovarianceTolerance = 0.1;  // estimate vs truth, relative
  const SimulationOptions options = Sim().Samples(600).StaticPoses(30).Seed(24);
  const Simulation sim = Simulate(options);
  MlOptions ml;
  ml.pose = &sim.pose;
  StatusOr<MlResult> result = MlFromTwoStep(sim, ml);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_NEAR(result->mag_noise / sim.mag_noise, 1.0, kNoiseTolerance);
  EXPECT_NEAR(result->acc_noise / sim.acc_noise, 1.0, kNoiseTolerance);
  EXPECT_LT(NormalizedError(*result, sim.truth), kChiSquare22Quantile999);
  std::vector<Eigen::Quaterniond> poses(options.static_poses);
  for (size_t i = 0; i < sim.pose.size(); ++i) {
    poses[sim.pose[i]] = sim.attitude[i];
  }
  StatusOr<Uncertainty> bound =
      CramerRaoBound(sim.truth, poses, sim.pose, sim.mag_noise, sim.acc_noise,
                     Gauge::kMagUpper);
  ASSERT_TRUE(bound.ok()) << bound.status().message();
  const Eigen::ArrayXd ratio =
      result->uncertainty.Stddev().array() / bound->Stddev().array();
  EXPECT_LT((ratio - 1.0).abs().maxCoeff(), kCovarianceTolerance)
      << ratio.transpose();
}

// Unequal noise: the accelerometer, four times quieter, fixes most of each
// attitude, so most of the attitudes' degrees of freedom come out of the
// accelerometer residuals. A fixed half-and-half split of the redundancy
// would be 15-20 % off.
TEST(CalibrateMl, EstimatesUnequalNoiseLevels) {
  constexpr double kNoiseTolerance = 0.06;  // relative; ~3 sigma at N = 1000
  const Simulation sim =
      Simulate(Sim().Samples(1000).Noise(0.02, 0.005).Seed(25));
  StatusOr<MlResult> result =
      CalibrateMl(sim.mag, sim.acc,
                  Perturbed(sim.truth, Gauge::kMagUpper, 1e-3, 4), MlOptions());
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_NEAR(result->mag_noise / sim.mag_noise, 1.0, kNoiseTolerance);
  EXPECT_NEAR(result->acc_noise / sim.acc_noise, 1.0, kNoiseTolerance);
  EXPECT_LT(NormalizedError(*result, sim.truth), kChiSquare22Quantile999);
}

// 10 % of the samples disturbed (magnetometer) or moving (accelerometer),
// by 30 sigma: each loss finds them, the fit converges (the Huber loss used
// to stall on the outliers' attitudes) and the estimate stays within its
// covariance.
class RejectsDisturbedSamples : public ::testing::TestWithParam<LossType> {};

TEST_P(RejectsDisturbedSamples, WithinItsCovariance) {
  constexpr double kMinRecall = 0.9;        // outliers found
  constexpr double kMaxFalseAlarms = 0.03;  // clean samples rejected
  const SimulationOptions options =
      Sim().Samples(500).Outliers(0.05, 0.05).Seed(26);
  const Simulation sim = Simulate(options);
  MlOptions ml;
  ml.loss = GetParam();
  StatusOr<MlResult> result = MlFromTwoStep(sim, ml);
  ASSERT_TRUE(result.ok()) << result.status().message();
  int outliers = 0, found = 0, false_alarms = 0;
  std::vector<bool> rejected(sim.outlier.size(), false);
  for (int i : result->rejected) rejected[i] = true;
  for (size_t i = 0; i < sim.outlier.size(); ++i) {
    outliers += sim.outlier[i];
    found += sim.outlier[i] && rejected[i];
    false_alarms += !sim.outlier[i] && rejected[i];
  }
  EXPECT_GE(found, kMinRecall * outliers) << found << " of " << outliers;
  EXPECT_LE(false_alarms, kMaxFalseAlarms * (options.samples - outliers));
  EXPECT_LT(NormalizedError(*result, sim.truth), kChiSquare22Quantile999);
}

INSTANTIATE_TEST_SUITE_P(Losses, RejectsDisturbedSamples,
                         ::testing::Values(LossType::kHuber,
                                           LossType::kCauchy));

// Readings the use vectors leave out do not enter: replacing them by
// nonsense changes nothing (beyond where the solver stops, the other start
// of those attitudes), and their samples keep the other reading.
TEST(CalibrateMl, LeftOutReadingsDoNotEnter) {
  // A thousandth of the bound's stddev at N = 300 (about 1e-3).
  constexpr double kSolverTolerance = 1e-6;
  const Simulation sim = Simulate(Sim().Seed(28));
  MlOptions ml;
  ml.loss = LossType::kNone;
  ml.mag_noise = sim.mag_noise;
  ml.acc_noise = sim.acc_noise;
  ml.mag_used.assign(sim.mag.cols(), true);
  ml.acc_used.assign(sim.mag.cols(), true);
  Samples3 mag = sim.mag, acc = sim.acc;
  for (int i = 0; i < 20; ++i) {
    ml.acc_used[i] = false;
    acc.col(i) *= 5.0;
    ml.mag_used[20 + i] = false;
    mag.col(20 + i) = -mag.col(20 + i);
  }
  StatusOr<MlResult> clean = CalibrateMl(sim.mag, sim.acc, sim.truth, ml);
  StatusOr<MlResult> spoilt = CalibrateMl(mag, acc, sim.truth, ml);
  ASSERT_TRUE(clean.ok()) << clean.status().message();
  ASSERT_TRUE(spoilt.ok()) << spoilt.status().message();
  const Eigen::VectorXd difference = ParameterError(
      spoilt->calibration, clean->calibration, Gauge::kMagUpper);
  EXPECT_LT(difference.cwiseAbs().maxCoeff(), kSolverTolerance)
      << difference.transpose();
  EXPECT_TRUE(spoilt->rejected.empty());
  // The single readings still count: the covariance is smaller than
  // without those 40 samples.
  std::vector<int> rest;
  for (int i = 40; i < sim.mag.cols(); ++i) rest.push_back(i);
  ml.mag_used.clear();
  ml.acc_used.clear();
  StatusOr<MlResult> without = CalibrateMl(
      sim.mag(Eigen::all, rest), sim.acc(Eigen::all, rest), sim.truth, ml);
  ASSERT_TRUE(without.ok()) << without.status().message();
  EXPECT_LT(spoilt->uncertainty.covariance.trace(),
            without->uncertainty.covariance.trace());
}

// The seed paper's scenario (Simulate defaults: N = 300, sigma 0.01, full
// sphere), ML from the two-step with estimated noise: the normalised error
// per degree of freedom near 1 against its own covariance, and the RMSE at
// the Cramer-Rao bound.
TEST(CalibrateMl, MonteCarloAtTheBound) {
  constexpr int kRuns = 30;
  constexpr double kNeesLow = 0.6, kNeesHigh = 1.5;
  constexpr double kRmseOverBoundLow = 0.8, kRmseOverBoundHigh = 1.25;
  Eigen::ArrayXd squared_error = Eigen::ArrayXd::Zero(kFree);
  Eigen::ArrayXd bound_variance = Eigen::ArrayXd::Zero(kFree);
  double nees = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    const Simulation sim = Simulate(Sim().Seed(1000 + run));
    StatusOr<MlResult> result = MlFromTwoStep(sim);
    ASSERT_TRUE(result.ok())
        << "run " << run << ": " << result.status().message();
    StatusOr<Uncertainty> bound =
        CramerRaoBound(sim.truth, sim.attitude, sim.mag_noise, sim.acc_noise,
                       Gauge::kMagUpper);
    ASSERT_TRUE(bound.ok()) << bound.status().message();
    const Eigen::VectorXd e =
        ParameterError(result->calibration, sim.truth, Gauge::kMagUpper);
    squared_error += e.array().square();
    bound_variance += bound->covariance.diagonal().array();
    nees += NormalizedError(*result, sim.truth) / kFree;
  }
  nees /= kRuns;
  const Eigen::ArrayXd ratio = (squared_error / bound_variance).sqrt();
  const double mean_ratio = ratio.mean();
  RecordProperty("nees_per_dof", std::to_string(nees));
  RecordProperty("rmse_over_bound", std::to_string(mean_ratio));
  EXPECT_GT(nees, kNeesLow);
  EXPECT_LT(nees, kNeesHigh);
  EXPECT_GT(mean_ratio, kRmseOverBoundLow) << ratio.transpose();
  EXPECT_LT(mean_ratio, kRmseOverBoundHigh) << ratio.transpose();
  std::cout << "NEES per dof " << nees << ", RMSE / bound " << mean_ratio
            << " (per parameter " << ratio.transpose() << ")\n";
}

// Accelerometer errors correlated from sample to sample on a hand-held
// trajectory (testing::HandheldWithCorrelatedAccError, rho 0.95): the
// accelerometer's residuals are measured correlated (and the
// magnetometer's, through the attitudes they share), and the covariance
// widened for it has NEES per dof under 3 (the joint's computed as if
// independent: 21-33, joint_test).
TEST(CalibrateMl, CovarianceWidensForResidualsCorrelatedInTime) {
  constexpr int kRuns = 8;
  double nees = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    const Simulation sim =
        testing::HandheldWithCorrelatedAccError(40 + run, 1500, 0.95, 0.02);
    StatusOr<MlResult> result = MlFromTwoStep(sim);
    ASSERT_TRUE(result.ok()) << result.status().message();
    EXPECT_GT(result->correlation[1], 5.0) << run;
    nees += NormalizedError(*result, sim.truth) / kFree;
  }
  EXPECT_LT(nees / kRuns, 3.0);
  EXPECT_GT(nees / kRuns, 0.5);
  std::cout << "NEES per dof " << nees / kRuns << "\n";
}

// At sigma 0.1 the ML with one attitude per sample is biased by up to
// about 0.9 sigma (the incidental-parameter bias, which more samples do not
// shrink); its first-order correction removes it. The measure is the sum
// over the parameters of the squared mean normalised error, which is about
// 22 / runs without a bias.
TEST(CalibrateMl, BiasCorrectionAtHighNoise) {
  constexpr int kRuns = 40;
  constexpr double kUnbiasedAbove = 1.0;  // 22 / 40 = 0.55 expected
  Eigen::ArrayXd corrected = Eigen::ArrayXd::Zero(kFree);
  Eigen::ArrayXd uncorrected = Eigen::ArrayXd::Zero(kFree);
  for (int run = 0; run < kRuns; ++run) {
    const Simulation sim = Simulate(Sim().Noise(0.1, 0.1).Seed(2000 + run));
    StatusOr<Calibration> initial = TwoStep(sim);
    ASSERT_TRUE(initial.ok()) << initial.status().message();
    for (const bool correct : {true, false}) {
      MlOptions ml;
      ml.correct_bias = correct;
      StatusOr<MlResult> result = CalibrateMl(sim.mag, sim.acc, *initial, ml);
      ASSERT_TRUE(result.ok())
          << "run " << run << ": " << result.status().message();
      const Eigen::ArrayXd normalized =
          ParameterError(result->calibration, sim.truth, Gauge::kMagUpper)
              .array() /
          result->uncertainty.covariance.diagonal().array().sqrt();
      (correct ? corrected : uncorrected) += normalized / kRuns;
    }
  }
  std::cout << "squared mean normalised error: corrected "
            << corrected.square().sum() << ", uncorrected "
            << uncorrected.square().sum() << "\n";
  EXPECT_LT(corrected.square().sum(), kUnbiasedAbove) << corrected.transpose();
  EXPECT_GT(uncorrected.square().sum(), kUnbiasedAbove)
      << uncorrected.transpose();
}

// No accelerometer reading left: the accelerometer is not determined, and
// the fit says so instead of returning a calibration.
TEST(CalibrateMl, RefusesWithoutAnAccelerometerReading) {
  const Simulation sim = Simulate(SimulationOptions());
  MlOptions ml;
  ml.acc_used.assign(sim.mag.cols(), false);
  StatusOr<MlResult> result = CalibrateMl(sim.mag, sim.acc, sim.truth, ml);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kDegenerate)
      << result.status().message();
  EXPECT_NE(result.status().message().find("no accelerometer reading"),
            std::string::npos)
      << result.status().message();
}

TEST(CalibrateMl, RefusesMismatchedPoseColumn) {
  const Simulation sim = Simulate(SimulationOptions());
  const std::vector<int> pose(sim.mag.cols() - 1, 0);
  MlOptions ml;
  ml.pose = &pose;
  StatusOr<MlResult> result = CalibrateMl(sim.mag, sim.acc, sim.truth, ml);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace fieldcal
