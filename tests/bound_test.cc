// The latent-attitude residual and the Cramer-Rao bound: derivatives,
// scaling laws, invariances, an independent full-information inverse, and
// the degenerate cases.
#include <array>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/residuals/latent_attitude.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

constexpr double kGradientTolerance = 1e-7;  // analytic vs Ridders
constexpr double kNoiseFreeTolerance = 1e-12;  // residuals, attitudes
constexpr double kExactTolerance = 1e-9;       // identities, relative
constexpr double kNumericTolerance = 1e-5;     // against numeric derivatives
constexpr double kSigma = 0.01;
constexpr Gauge kGauges[] = {Gauge::kMagUpper, Gauge::kAccUpper,
                             Gauge::kMagSymmetric};

using testing::Sim;

Simulation NoiseFree(int samples, uint64_t seed) {
  return Simulate(Sim().Samples(samples).Seed(seed).NoiseFree());
}

// max |a - b| / max |b|.
double RelativeDifference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff();
}

Uncertainty Bound(const Calibration& truth,
                  const std::vector<Eigen::Quaterniond>& attitudes,
                  double sigma, Gauge gauge) {
  StatusOr<Uncertainty> bound =
      CramerRaoBound(truth, attitudes, sigma, sigma, gauge);
  EXPECT_TRUE(bound.ok()) << bound.status().message();
  return bound.ok() ? *bound : Uncertainty();
}

// The analytic Jacobians of a reading's cost against Ridders' differences,
// for each matrix form's layout: a magnetometer reading (with the angle) and
// an accelerometer reading.
class LatentReadingCostGradient : public ::testing::TestWithParam<MatrixForm> {
};

TEST_P(LatentReadingCostGradient, MatchesNumericDifferences) {
  const MatrixForm form = GetParam();
  const Calibration truth = DefaultTruth(1.0, 1.0, 0.9);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  q.normalize();
  for (const bool with_angle : {true, false}) {
    LatentSensor sensor;
    for (int e = 0; e < 9; ++e) {
      sensor.layout[e] = EntryParameter(form, e / 3, e % 3);
    }
    sensor.matrix_entries = FreeEntries(form);
    sensor.with_angle = with_angle;
    sensor.norm = with_angle ? 1.3 : 0.8;
    sensor.sigma = with_angle ? 0.02 : 0.03;
    // A block of the form near the truth's magnetometer (entries of its
    // full matrix where the form has them), its bias, the angle.
    std::vector<double> block(sensor.BlockSize());
    for (int e = 8; e >= 0; --e) {
      const int k = sensor.layout[e];
      if (k >= 0) block[k] = truth.mag.K(e / 3, e % 3);
    }
    for (int k = 0; k < 3; ++k) block[sensor.matrix_entries + k] = truth.mag.b[k];
    if (with_angle) block.back() = truth.angle_rad;
    const LatentReadingCost cost(&sensor, Eigen::Vector3d(0.4, -0.7, 0.9));
    const double* parameters[] = {q.coeffs().data(), block.data()};
    ceres::EigenQuaternionManifold quaternion;
    const std::vector<const ceres::Manifold*> manifolds = {&quaternion,
                                                           nullptr};
    ceres::NumericDiffOptions numeric;
    numeric.ridders_relative_initial_step_size = 1e-3;
    ceres::GradientChecker checker(&cost, &manifolds, numeric);
    ceres::GradientChecker::ProbeResults results;
    checker.Probe(parameters, kGradientTolerance, &results);
    ASSERT_TRUE(results.return_value);
    // Entry by entry relative to the block's scale: entries that are zero
    // in exact arithmetic differ in rounding only, which the checker's own
    // entry-relative test counts as bad.
    for (size_t b = 0; b < results.local_jacobians.size(); ++b) {
      const ceres::Matrix& numeric = results.local_numeric_jacobians[b];
      EXPECT_LT((results.local_jacobians[b] - numeric).cwiseAbs().maxCoeff(),
                kGradientTolerance * numeric.cwiseAbs().maxCoeff())
          << "block " << b << (with_angle ? " with" : " without")
          << " the angle\n"
          << results.error_log;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Forms, LatentReadingCostGradient,
                         ::testing::Values(MatrixForm::kFull,
                                           MatrixForm::kUpper,
                                           MatrixForm::kSymmetric,
                                           MatrixForm::kDiagonal,
                                           MatrixForm::kSphere));

TEST(LatentReadingResidual, VanishesOnNoiseFreeReadings) {
  const Simulation sim = NoiseFree(20, 4);
  const Calibration& c = sim.truth;
  for (int i = 0; i < sim.mag.cols(); ++i) {
    const Eigen::Quaterniond R_t = sim.attitude[i].conjugate();
    Eigen::Matrix<double, 6, 1> r;
    r << LatentReadingResidual(sim.mag.col(i), kSigma, R_t * WorldField(c),
                               c.mag.K, c.mag.b, nullptr),
        LatentReadingResidual(sim.acc.col(i), kSigma, R_t * WorldGravity(c),
                              c.acc.K, c.acc.b, nullptr);
    EXPECT_LT(r.cwiseAbs().maxCoeff() * kSigma, kNoiseFreeTolerance)
        << "sample " << i << ": " << r.transpose();
  }
}

TEST(TriadAttitudes, RecoverNoiseFreeAttitudes) {
  const Simulation sim = NoiseFree(50, 5);
  const std::vector<Eigen::Quaterniond> triad =
      TriadAttitudes(sim.truth, sim.mag, sim.acc);
  ASSERT_EQ(triad.size(), sim.attitude.size());
  for (size_t i = 0; i < triad.size(); ++i) {
    EXPECT_LT(triad[i].angularDistance(sim.attitude[i]), kNoiseFreeTolerance)
        << "sample " << i;
  }
}

TEST(CramerRaoBound, ScalesWithNoiseSquared) {
  const Simulation sim = NoiseFree(200, 6);
  constexpr double kFactor = 3.0;
  const Uncertainty base =
      Bound(sim.truth, sim.attitude, kSigma, Gauge::kMagUpper);
  const Uncertainty scaled =
      Bound(sim.truth, sim.attitude, kFactor * kSigma, Gauge::kMagUpper);
  EXPECT_LT(RelativeDifference(scaled.covariance,
                               kFactor * kFactor * base.covariance),
            kExactTolerance);
}

// Leaving accelerometer readings out (a hand-held recording's moving
// samples) can only loosen the bound; with none left out it is the bound of
// every reading.
TEST(CramerRaoBound, AccelerometerReadingsLeftOutOnlyLoosenIt) {
  const Simulation sim = NoiseFree(200, 9);
  const Uncertainty every =
      Bound(sim.truth, sim.attitude, kSigma, Gauge::kMagUpper);
  std::vector<bool> acc_used(sim.attitude.size(), true);
  StatusOr<Uncertainty> same = CramerRaoBound(
      sim.truth, sim.attitude, acc_used, kSigma, kSigma, Gauge::kMagUpper);
  ASSERT_TRUE(same.ok()) << same.status().message();
  EXPECT_LT(RelativeDifference(same->covariance, every.covariance),
            kExactTolerance);
  for (size_t i = 0; i < acc_used.size(); i += 3) acc_used[i] = false;
  StatusOr<Uncertainty> fewer = CramerRaoBound(
      sim.truth, sim.attitude, acc_used, kSigma, kSigma, Gauge::kMagUpper);
  ASSERT_TRUE(fewer.ok()) << fewer.status().message();
  const Eigen::MatrixXd loosened = fewer->covariance - every.covariance;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(loosened);
  EXPECT_GT(eigen.eigenvalues().minCoeff(),
            -kExactTolerance * every.covariance.norm());
  EXPECT_GT(loosened.trace(), 0.1 * every.covariance.trace());
  acc_used.pop_back();
  EXPECT_EQ(CramerRaoBound(sim.truth, sim.attitude, acc_used, kSigma, kSigma,
                           Gauge::kMagUpper)
                .status()
                .code(),
            StatusCode::kInvalidInput);
}

TEST(CramerRaoBound, HalvesWhenEveryAttitudeIsRecordedTwice) {
  const Simulation sim = NoiseFree(150, 7);
  std::vector<Eigen::Quaterniond> twice = sim.attitude;
  twice.insert(twice.end(), sim.attitude.begin(), sim.attitude.end());
  const Uncertainty once =
      Bound(sim.truth, sim.attitude, kSigma, Gauge::kMagUpper);
  const Uncertainty doubled = Bound(sim.truth, twice, kSigma, Gauge::kMagUpper);
  EXPECT_LT(RelativeDifference(doubled.covariance, 0.5 * once.covariance),
            kExactTolerance);
}

// n samples held at one pose carry what one sample with noise sigma/sqrt(n)
// does: their mean is sufficient.
TEST(CramerRaoBound, StaticPoseEqualsItsMeanSample) {
  const SimulationOptions options = Sim().Samples(240).StaticPoses(24).Seed(8);
  const Simulation sim = Simulate(options);
  std::vector<Eigen::Quaterniond> poses(options.static_poses);
  for (size_t i = 0; i < sim.pose.size(); ++i)
    poses[sim.pose[i]] = sim.attitude[i];
  const double per_pose = double(options.samples) / options.static_poses;
  StatusOr<Uncertainty> shared = CramerRaoBound(
      sim.truth, poses, sim.pose, kSigma, kSigma, Gauge::kMagUpper);
  ASSERT_TRUE(shared.ok()) << shared.status().message();
  const Uncertainty mean =
      Bound(sim.truth, poses, kSigma / std::sqrt(per_pose), Gauge::kMagUpper);
  EXPECT_LT(RelativeDifference(shared->covariance, mean.covariance),
            kExactTolerance);
  // Sharing the attitude is information: tighter than free attitudes at
  // the same sample attitudes.
  const Uncertainty free =
      Bound(sim.truth, sim.attitude, kSigma, Gauge::kMagUpper);
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(free.covariance -
                                                           shared->covariance)
                .eigenvalues()
                .minCoeff(),
            -kExactTolerance * free.covariance.norm());
}

// The bound in gauge B is the bound in gauge A carried through the gauge
// map's Jacobian; the gauge the truth arrives in does not matter.
TEST(CramerRaoBound, GaugesAgreeThroughTheGaugeMap) {
  const Simulation sim = NoiseFree(300, 9);
  const Uncertainty in_a =
      Bound(sim.truth, sim.attitude, kSigma, Gauge::kMagUpper);
  const Calibration truth_a = ToGauge(sim.truth, Gauge::kMagUpper);
  for (Gauge gauge : {Gauge::kAccUpper, Gauge::kMagSymmetric}) {
    SCOPED_TRACE(GaugeName(gauge));
    const auto to_gauge = [&](const Eigen::VectorXd& packed) {
      CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(truth_a);
      blocks.Unpack(packed);
      return CalibrationBlocks::FromCalibration(
                 ToGauge(blocks.ToCalibration(truth_a), gauge))
          .Pack();
    };
    const Eigen::MatrixXd carried = PropagateCovariance(
        to_gauge, CalibrationBlocks::FromCalibration(truth_a).Pack(),
        in_a.covariance);
    const Uncertainty in_b = Bound(sim.truth, sim.attitude, kSigma, gauge);
    EXPECT_LT(RelativeDifference(carried, in_b.covariance), kNumericTolerance);
    EXPECT_EQ(
        in_b.names,
        CalibrationBlocks::FromCalibration(ToGauge(sim.truth, gauge)).Names());

    // The same readings described in gauge B: K -> Q K, R_i -> R_i Q^T.
    const Eigen::Matrix3d Q = GaugeRotation(sim.truth, gauge);
    std::vector<Eigen::Quaterniond> moved;
    for (const Eigen::Quaterniond& q : sim.attitude) {
      moved.emplace_back(q.toRotationMatrix() * Q.transpose());
    }
    const Uncertainty from_b =
        Bound(ToGauge(sim.truth, gauge), moved, kSigma, Gauge::kMagUpper);
    EXPECT_LT(RelativeDifference(from_b.covariance, in_a.covariance),
              kExactTolerance);
  }
}

// Residuals of all samples as a function of (attitude perturbations, free
// parameters), for an independent dense information matrix.
Eigen::VectorXd StackedResiduals(const Calibration& like,
                                 const std::vector<Eigen::Quaterniond>& at,
                                 const Eigen::VectorXd& x) {
  const int n = static_cast<int>(at.size());
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(like);
  blocks.Unpack(x.tail(blocks.NumFree()));
  const Calibration c = blocks.ToCalibration(like);
  Eigen::VectorXd r(6 * n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d delta = x.segment<3>(3 * i);
    const Eigen::Quaterniond q = delta.norm() > 0
                                     ? Eigen::Quaterniond(Eigen::AngleAxisd(
                                           delta.norm(), delta.normalized())) *
                                           at[i]
                                     : at[i];
    const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
    r.segment<3>(6 * i) =
        LatentReadingResidual(zero, kSigma, q.conjugate() * WorldField(c),
                              c.mag.K, c.mag.b, nullptr);
    r.segment<3>(6 * i + 3) =
        LatentReadingResidual(zero, kSigma, q.conjugate() * WorldGravity(c),
                              c.acc.K, c.acc.b, nullptr);
  }
  return r;
}

TEST(CramerRaoBound, MatchesTheFullInformationInverse) {
  const Simulation sim = NoiseFree(40, 10);
  const int n = static_cast<int>(sim.attitude.size());
  const Calibration truth = ToGauge(sim.truth, Gauge::kMagUpper);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * n + 22);
  x.tail(22) = CalibrationBlocks::FromCalibration(truth).Pack();
  constexpr double kStep = 1e-6;
  Eigen::MatrixXd J(6 * n, x.size());
  for (int k = 0; k < x.size(); ++k) {
    Eigen::VectorXd plus = x, minus = x;
    plus[k] += kStep;
    minus[k] -= kStep;
    J.col(k) = (StackedResiduals(truth, sim.attitude, plus) -
                StackedResiduals(truth, sim.attitude, minus)) /
               (2 * kStep);
  }
  const Eigen::MatrixXd full = (J.transpose() * J).inverse();
  const Uncertainty bound =
      Bound(truth, sim.attitude, kSigma, Gauge::kMagUpper);
  EXPECT_LT(
      RelativeDifference(bound.covariance, full.bottomRightCorner(22, 22)),
      kNumericTolerance);
}

// A restricted model (diagonal K_m, in the frame it fixes) is bounded over
// its own free parameters, and needs the truth in that frame.
TEST(CramerRaoBound, RestrictedModelInItsFrame) {
  const Simulation sim = NoiseFree(200, 13);
  Calibration truth = sim.truth;
  truth.mag_model = SensorModel::kDiagonal;
  truth.gauge = Gauge::kMagFrame;
  truth.mag.K = Eigen::Vector3d(1.10, 0.93, 1.04).asDiagonal();
  StatusOr<Uncertainty> bound =
      CramerRaoBound(truth, sim.attitude, kSigma, kSigma, Gauge::kMagFrame);
  ASSERT_TRUE(bound.ok()) << bound.status().message();
  EXPECT_EQ(bound->names, CalibrationBlocks::FromCalibration(truth).Names());
  EXPECT_EQ(bound->covariance.rows(), 3 + 3 + 9 + 3 + 1);
  EXPECT_EQ(
      CramerRaoBound(sim.truth, sim.attitude, kSigma, kSigma, Gauge::kMagFrame)
          .status()
          .code(),
      StatusCode::kInvalidInput);
}

// The split used for variance components adds up: the sensors' parts of the
// reduced information, and three attitude parameters per pose.
TEST(ComputeLatentInformation, SensorSharesAddUp) {
  const Simulation sim = NoiseFree(100, 14);
  StatusOr<LatentInformation> information =
      ComputeLatentInformation(sim.truth, sim.attitude,
                               *CountPoses(int(sim.attitude.size()), nullptr),
                               0.02, 0.005, 1);
  ASSERT_TRUE(information.ok()) << information.status().message();
  EXPECT_LT(
      RelativeDifference(information->mag_reduced + information->acc_reduced,
                         information->reduced),
      kExactTolerance);
  EXPECT_NEAR(information->mag_attitude_share + information->acc_attitude_share,
              3.0 * sim.attitude.size(), kExactTolerance * sim.attitude.size());
  // The quieter accelerometer takes the larger share of the attitudes.
  EXPECT_GT(information->acc_attitude_share, information->mag_attitude_share);
}

// Several chunks of poses on one thread and on three: the same sums, bit
// for bit.
TEST(ComputeLatentInformation, SameOnAnyNumberOfThreads) {
  const Simulation sim = NoiseFree(40000, 16);
  const PoseCounts counts = *CountPoses(int(sim.attitude.size()), nullptr);
  StatusOr<LatentInformation> one =
      ComputeLatentInformation(sim.truth, sim.attitude, counts, 0.02, 0.005, 1);
  StatusOr<LatentInformation> three =
      ComputeLatentInformation(sim.truth, sim.attitude, counts, 0.02, 0.005, 3);
  ASSERT_TRUE(one.ok() && three.ok());
  EXPECT_TRUE(one->reduced == three->reduced);
  EXPECT_TRUE(one->attitude_bias == three->attitude_bias);
  EXPECT_EQ(one->mag_attitude_share, three->mag_attitude_share);
}

// An attitude seen by one sensor only: eliminating its two determined
// directions gives the limit of the other sensor's reading becoming
// worthless (its noise to infinity), and that sensor's share of the
// attitude parameters is 2.
TEST(ComputeLatentInformation, OneSensorAttitudeIsTheLimitOfAWorthlessOther) {
  constexpr double kLimitTolerance = 1e-6;  // relative; the limit's 1/noise^2
  const Simulation sim = NoiseFree(100, 15);
  const int n = static_cast<int>(sim.attitude.size());
  PoseCounts counts = *CountPoses(n, nullptr);
  PoseCounts both = counts;  // the first ten without their accelerometer
  std::vector<Eigen::Quaterniond> first(sim.attitude.begin(),
                                        sim.attitude.begin() + 10);
  for (int p = 0; p < 10; ++p) counts.acc[p] = 0;
  StatusOr<LatentInformation> one =
      ComputeLatentInformation(sim.truth, sim.attitude, counts, 0.02, 0.005, 1);
  ASSERT_TRUE(one.ok()) << one.status().message();
  // The same readings, the ten accelerometer readings at noise 1e3: their
  // own information in a separate problem, subtracted.
  const PoseCounts ten = *CountPoses(10, nullptr);
  StatusOr<LatentInformation> rest_both =
      ComputeLatentInformation(sim.truth, sim.attitude, both, 0.02, 0.005, 1);
  StatusOr<LatentInformation> ten_clean =
      ComputeLatentInformation(sim.truth, first, ten, 0.02, 0.005, 1);
  StatusOr<LatentInformation> ten_worthless =
      ComputeLatentInformation(sim.truth, first, ten, 0.02, 1e3, 1);
  ASSERT_TRUE(rest_both.ok() && ten_clean.ok() && ten_worthless.ok());
  const Eigen::MatrixXd limit =
      rest_both->reduced - ten_clean->reduced + ten_worthless->reduced;
  EXPECT_LT(RelativeDifference(one->reduced, limit), kLimitTolerance);
  EXPECT_NEAR(one->mag_attitude_share + one->acc_attitude_share,
              3.0 * n - 10, kExactTolerance * n);
  // A one-sensor attitude's two parameters come out of that sensor.
  StatusOr<LatentInformation> only_mag = ComputeLatentInformation(
      sim.truth, first, PoseCounts{ten.mag, std::vector<int>(10, 0)}, 0.02,
      0.005, 1);
  ASSERT_TRUE(only_mag.ok()) << only_mag.status().message();
  EXPECT_NEAR(only_mag->mag_attitude_share, 20.0, kExactTolerance * 20);
  EXPECT_EQ(only_mag->acc_attitude_share, 0.0);
  EXPECT_EQ(only_mag->acc_reduced.norm(), 0.0);
}

TEST(CramerRaoBound, NamesWeakParametersOfPlanarRotation) {
  SimulationOptions options;
  options.tilt_limit_deg = 0.0;  // yaw only
  const Simulation sim = Simulate(options);
  for (Gauge gauge : kGauges) {
    StatusOr<Uncertainty> bound =
        CramerRaoBound(sim.truth, sim.attitude, kSigma, kSigma, gauge);
    ASSERT_FALSE(bound.ok()) << GaugeName(gauge);
    EXPECT_EQ(bound.status().code(), StatusCode::kDegenerate);
    EXPECT_NE(bound.status().message().find("cannot determine"),
              std::string::npos)
        << bound.status().message();
    EXPECT_NE(bound.status().message().find(".K22"), std::string::npos)
        << bound.status().message();
  }
}

TEST(CramerRaoBound, RefusesTooFewAttitudes) {
  const Simulation sim = NoiseFree(5, 11);  // 30 readings, 15 + 22 unknowns
  StatusOr<Uncertainty> bound =
      CramerRaoBound(sim.truth, sim.attitude, kSigma, kSigma, Gauge::kMagUpper);
  ASSERT_FALSE(bound.ok());
  EXPECT_EQ(bound.status().code(), StatusCode::kDegenerate);
}

TEST(CramerRaoBound, RefusesFieldParallelToGravity) {
  SimulationOptions options;
  options.angle_deg = 0.0;
  options.samples = 50;
  const Simulation sim = Simulate(options);
  StatusOr<Uncertainty> bound =
      CramerRaoBound(sim.truth, sim.attitude, kSigma, kSigma, Gauge::kMagUpper);
  ASSERT_FALSE(bound.ok());
  EXPECT_EQ(bound.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(bound.status().message().find("parallel"), std::string::npos)
      << bound.status().message();
}

TEST(CramerRaoBound, RefusesBadInput) {
  const Simulation sim = NoiseFree(50, 12);
  EXPECT_EQ(
      CramerRaoBound(sim.truth, sim.attitude, 0.0, kSigma, Gauge::kMagUpper)
          .status()
          .code(),
      StatusCode::kInvalidInput);
  EXPECT_EQ(CramerRaoBound(sim.truth, {}, kSigma, kSigma, Gauge::kMagUpper)
                .status()
                .code(),
            StatusCode::kInvalidInput);
  const std::vector<int> pose(10, 50);  // beyond the 50 attitudes
  EXPECT_EQ(CramerRaoBound(sim.truth, sim.attitude, pose, kSigma, kSigma,
                           Gauge::kMagUpper)
                .status()
                .code(),
            StatusCode::kInvalidInput);
  Calibration singular = sim.truth;
  singular.acc.K.row(2).setZero();
  EXPECT_EQ(ComputeLatentInformation(
                singular, sim.attitude,
                *CountPoses(int(sim.attitude.size()), nullptr), kSigma, kSigma,
                1)
                .status()
                .code(),
            StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace fieldcal
