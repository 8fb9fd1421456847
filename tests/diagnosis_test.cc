// Diagnosis: coverage of directions, ranking of the weakest parameters with
// advice, and the verdict on full-sphere against limited-tilt data.
#include "fieldcal/estimator/diagnosis.h"

#include <gtest/gtest.h>

#include <random>
#include <string>

#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

constexpr double kNoise = 0.005;
constexpr int kSamples = 400;

struct Fitted {
  Simulation sim;
  JointResult joint;
  Diagnosis diagnosis;
};

Fitted FitAndDiagnose(double tilt_limit_deg, uint64_t seed) {
  SimulationOptions options;
  options.samples = kSamples;
  options.seed = seed;
  options.mag_noise = kNoise;
  options.acc_noise = kNoise;
  options.tilt_limit_deg = tilt_limit_deg;
  Fitted f;
  f.sim = Simulate(options);
  TwoStepOptions two_step;
  StatusOr<Calibration> initial =
      CalibrateTwoStep(f.sim.mag, f.sim.acc, two_step);
  EXPECT_TRUE(initial.ok()) << initial.status().message();
  StatusOr<JointResult> joint =
      CalibrateJoint(f.sim.mag, f.sim.acc, *initial, JointOptions());
  EXPECT_TRUE(joint.ok()) << joint.status().message();
  f.joint = *joint;
  f.diagnosis = Diagnose(
      f.sim.mag, f.sim.acc, {}, joint->calibration, &joint->uncertainty,
      static_cast<int>(joint->rejected.size()), DiagnosisOptions());
  return f;
}

std::string Reasons(const Diagnosis& d) {
  std::string out;
  for (const std::string& r : d.reasons) out += "\n  " + r;
  return out;
}

TEST(Coverage, UniformSphereIsCoveredAndOneDirectionIsNot) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> normal;
  Samples3 sphere(3, 3000);
  for (int i = 0; i < sphere.cols(); ++i) {
    sphere.col(i) = Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  }
  const Coverage full = ComputeCoverage(sphere, DiagnosisOptions());
  EXPECT_DOUBLE_EQ(full.fraction, 1.0);
  EXPECT_LT(full.largest_gap_deg, DiagnosisOptions().coverage_radius_deg);
  EXPECT_EQ(full.samples, 3000);

  // The upper hemisphere only: about half (a little more, by the radius),
  // the gap straight down.
  Samples3 upper = sphere;
  upper.row(2) = upper.row(2).cwiseAbs();
  const Coverage half = ComputeCoverage(upper, DiagnosisOptions());
  EXPECT_GT(half.fraction, 0.5);
  EXPECT_LT(half.fraction, 0.75);
  EXPECT_LT(half.largest_gap_direction.z(), -0.9);
  // Measured at cell centres: the lowest band's centres are 24 deg from -z.
  EXPECT_GT(half.largest_gap_deg, 60.0);
  EXPECT_LT(half.largest_gap_deg, 90.0);

  const Coverage one = ComputeCoverage(
      Samples3(Eigen::Vector3d::UnitX().replicate(1, 50)), DiagnosisOptions());
  EXPECT_LT(one.fraction, 0.05);
  EXPECT_GT(one.largest_gap_deg, 170.0);
}

TEST(Coverage, CellsHaveTheirCentresInside) {
  const DiagnosisOptions options;
  Coverage c;
  c.bands = options.coverage_bands;
  c.sectors = options.coverage_sectors;
  for (int band = 0; band < c.bands; ++band) {
    for (int sector = 0; sector < c.sectors; ++sector) {
      const Coverage one =
          ComputeCoverage(Samples3(c.CellCentre(band, sector)), options);
      EXPECT_EQ(one.counts[band * c.sectors + sector], 1)
          << "band " << band << " sector " << sector;
    }
  }
}

TEST(Diagnose, FullSphereIsGoodLimitedTiltIsNot) {
  const Fitted full = FitAndDiagnose(180.0, 3);
  const Fitted tilted = FitAndDiagnose(30.0, 3);
  EXPECT_EQ(full.diagnosis.verdict, Verdict::kGood) << Reasons(full.diagnosis);
  EXPECT_NE(tilted.diagnosis.verdict, Verdict::kGood);
  EXPECT_GT(full.diagnosis.acc_coverage.fraction, 0.95);
  EXPECT_LT(tilted.diagnosis.acc_coverage.fraction, 0.4);
  // The accelerometer never pointed its z axis down: the gap is at -z and
  // the advice says to turn the board over.
  EXPECT_LT(tilted.diagnosis.acc_coverage.largest_gap_direction.z(), -0.8);
  bool turn_over = false;
  for (const std::string& a : tilted.diagnosis.advice) {
    turn_over |= a.find("-z") != std::string::npos;
  }
  EXPECT_TRUE(turn_over) << Reasons(tilted.diagnosis);
  // Limited tilt leaves the accelerometer's parameters less determined.
  ASSERT_FALSE(full.diagnosis.weakest.empty());
  ASSERT_FALSE(tilted.diagnosis.weakest.empty());
  EXPECT_GT(tilted.diagnosis.weakest[0].relative_stddev,
            2.0 * full.diagnosis.weakest[0].relative_stddev);
  EXPECT_LT(full.diagnosis.consistency.field_norm_spread, 2 * kNoise);
  EXPECT_LT(full.diagnosis.consistency.angle_spread_deg, 1.0);
}

TEST(Diagnose, TooFewStillSamplesIsPoor) {
  const Fitted full = FitAndDiagnose(180.0, 4);
  std::vector<bool> acc_used(kSamples, false);
  for (int i = 0; i < 5; ++i) acc_used[i] = true;
  const Diagnosis d =
      Diagnose(full.sim.mag, full.sim.acc, acc_used, full.joint.calibration,
               nullptr, 0, DiagnosisOptions());
  EXPECT_EQ(d.verdict, Verdict::kPoor);
  EXPECT_EQ(d.acc_samples, 5);
  EXPECT_TRUE(d.weakest.empty()) << "no covariance, no ranking";
}

// Many noisy samples of an exact model: the ellipsoid fit's O(sigma²) bias,
// which the joint corrects, alone puts the joint's calibration beyond chance
// from it (N sigma² = 10 here), so the diagnosis measures the pull against
// the own-norm fit that shares the correction, and finds none.
TEST(Diagnose, ManyNoisySamplesOfAnExactModelAreNotPulled) {
  const Simulation sim = Simulate(
      testing::Sim().Samples(25000).StaticPoses(100).Noise(0.02, 0.02).Seed(7));
  StatusOr<CalibrationResult> result =
      testing::CalibrateUnitNorms(RecordingOf(sim));
  ASSERT_TRUE(result.ok()) << result.status().message();
  const SelectedSamples& fit = result->selection.fit;
  const Calibration& c = result->calibration;
  EXPECT_TRUE(NormPullReference(fit.mag, {}, 1.0).Of(c.mag).significant);
  EXPECT_TRUE(
      NormPullReference(fit.acc, fit.acc_used, 1.0).Of(c.acc).significant);
  const Diagnosis& d = result->diagnosis;
  EXPECT_FALSE(d.mag_pull.significant) << d.mag_pull.statistic;
  EXPECT_FALSE(d.acc_pull.significant) << d.acc_pull.statistic;
  EXPECT_FALSE(result->decoupling.has_value());
  EXPECT_NE(d.verdict, Verdict::kPoor) << Reasons(d);
}

TEST(RankParameters, NamesTheLargestRelativeUncertaintyWithAdvice) {
  const Calibration truth = DefaultTruth(48.0, 9.81, 1.0);
  Uncertainty u;
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(truth);
  u.names = blocks.Names();
  const int n = static_cast<int>(u.names.size());
  u.covariance = 1e-8 * Eigen::MatrixXd::Identity(n, n);
  for (int i = 0; i < n; ++i) {
    if (u.names[i] == "acc.K22") u.covariance(i, i) = 0.02 * 0.02;
    if (u.names[i] == "mag.b0") u.covariance(i, i) = 0.48 * 0.48;  // 1 % of H
  }
  const std::vector<ParameterDetermination> ranked = RankParameters(truth, u);
  ASSERT_EQ(ranked.size(), size_t(n));
  EXPECT_EQ(ranked[0].name, "acc.K22");
  EXPECT_NE(ranked[0].advice.find("tilt further from level"), std::string::npos)
      << ranked[0].advice;
  EXPECT_EQ(ranked[1].name, "mag.b0");
  EXPECT_NEAR(ranked[1].relative_stddev,
              0.01 * truth.mag.K.diagonal().cwiseAbs().mean(), 1e-6);
  EXPECT_NE(ranked[1].advice.find("rotate about the y and z axes"),
            std::string::npos)
      << ranked[1].advice;
}

// A sphere model's common scale is a gain like a matrix entry, relative to
// the mean gain, not to the sphere's radius in raw units.
TEST(RankParameters, SphereScaleIsRelativeToTheGain) {
  Calibration c = DefaultTruth(48.0, 9.81, 1.0);
  c.mag.K = 1.25 * Eigen::Matrix3d::Identity();
  c.mag_model = SensorModel::kSphere;
  c.gauge = Gauge::kMagFrame;
  Uncertainty u;
  u.names = CalibrationBlocks::FromCalibration(c).Names();
  const int n = static_cast<int>(u.names.size());
  u.covariance = 1e-12 * Eigen::MatrixXd::Identity(n, n);
  int scale = -1;
  for (int i = 0; i < n; ++i) {
    if (u.names[i] == "mag.scale") scale = i;
  }
  ASSERT_GE(scale, 0);
  u.covariance(scale, scale) = 0.025 * 0.025;  // 2 % of the gain
  const std::vector<ParameterDetermination> ranked = RankParameters(c, u);
  EXPECT_EQ(ranked[0].name, "mag.scale");
  EXPECT_NEAR(ranked[0].relative_stddev, 0.02, 1e-9);
}

// A third of the static poses with the field turned by 4 degrees (a
// disturbance that keeps its norm): the coupled joint's dot products pull
// the accelerometer off its own norm, so the pipeline takes it from its own
// norm. Its nine parameters then lie within their covariance of the truth
// (NEES within the chi-square's 0.1 % point on 9 degrees of freedom), and
// the file is marked unreliable by the concern. Undisturbed, nothing
// changes.
TEST(Decoupling, DisturbedFieldDirectionLeavesTheAccelerometerAlone) {
  SimulationOptions options = testing::Sim().Samples(1500).StaticPoses(30).Seed(5);
  Simulation sim = Simulate(options);
  Recording recording = RecordingOf(sim);
  StatusOr<CalibrationResult> clean = testing::CalibrateUnitNorms(recording);
  ASSERT_TRUE(clean.ok()) << clean.status().message();
  EXPECT_FALSE(clean->decoupling.has_value());

  testing::TurnFieldDirection(sim.truth.mag, 4.0, recording.mag.cols() / 3,
                              &recording.mag);
  StatusOr<CalibrationResult> disturbed = testing::CalibrateUnitNorms(recording);
  ASSERT_TRUE(disturbed.ok()) << disturbed.status().message();
  ASSERT_TRUE(disturbed->decoupling.has_value());
  EXPECT_FALSE(disturbed->decoupling->magnetometer_held);
  EXPECT_TRUE(disturbed->decoupling->acc_pull.significant);
  EXPECT_EQ(disturbed->diagnosis.verdict, Verdict::kPoor);
  const Uncertainty* u = disturbed->uncertainty();
  ASSERT_NE(u, nullptr);
  const Eigen::VectorXd error =
      ParameterError(disturbed->calibration, sim.truth, Gauge::kAccUpper);
  std::vector<int> acc;
  for (size_t i = 0; i < u->names.size(); ++i) {
    if (u->names[i].rfind("acc.", 0) == 0) acc.push_back(static_cast<int>(i));
  }
  ASSERT_EQ(acc.size(), 9u);
  Eigen::VectorXd e(9);
  Eigen::MatrixXd C(9, 9);
  for (int a = 0; a < 9; ++a) {
    e[a] = error[acc[a]];
    for (int b = 0; b < 9; ++b) C(a, b) = u->covariance(acc[a], acc[b]);
  }
  EXPECT_LT(e.dot(C.ldlt().solve(e)), kNormPullThreshold) << e.transpose();
}

// Hand-held motion without a gyroscope (the `handheld` scenario): moving
// samples pass the still test and the dot products pull the accelerometer
// off its own norm, but the magnetometer fits its own. The accelerometer's
// still samples are then the suspect, not the field, and its own norm is
// no better; its errors would reach the magnetometer through the dot
// products, so the magnetometer is taken from its own norm and held, in
// the gauge asked for. Its nine parameters then lie within their
// covariance of the truth, its sigmas are reported and the accelerometer's
// are not. (Seed 1: accelerometer pull 348, magnetometer 9.0; NEES 14.5.)
TEST(Decoupling, HandHeldMotionHoldsTheMagnetometerAtItsOwnNorm) {
  SimulationOptions options = FindScenario("handheld")->simulation;
  options.seed = 1;
  const Simulation sim = Simulate(options);
  StatusOr<CalibrationResult> result =
      testing::CalibrateUnitNorms(RecordingOf(sim));
  ASSERT_TRUE(result.ok()) << result.status().message();
  ASSERT_TRUE(result->decoupling.has_value());
  EXPECT_TRUE(result->decoupling->magnetometer_held);
  EXPECT_EQ(result->calibration.gauge, Gauge::kMagUpper);
  EXPECT_TRUE(result->SigmaReliable("mag.K00"));
  EXPECT_FALSE(result->SigmaReliable("acc.K00"));
  EXPECT_FALSE(result->SigmaReliable("misalignment_x_deg"));
  const Eigen::VectorXd error =
      ParameterError(result->calibration, sim.truth, Gauge::kMagUpper);
  const Uncertainty* u = result->uncertainty();
  ASSERT_NE(u, nullptr);
  ASSERT_EQ(u->names[0], "mag.K00");
  ASSERT_EQ(u->names[8], "mag.b2");
  const Eigen::VectorXd e = error.head(9);
  const Eigen::MatrixXd C = u->covariance.topLeftCorner(9, 9);
  EXPECT_LT(e.dot(C.ldlt().solve(e)), 21.7) << e.transpose();  // 1 %
}

// Over a part of the sphere (tilts within 30 deg) and with 2 % of the
// samples disturbed, the ellipsoid fit is far from the minimum of the norm
// residuals: against it the joint's magnetometer fits better than the best
// fit would (a pull of -844). A negative pull is no chi-square, so there the
// pull is measured against the own-norm fit too: 2.0, within chance.
TEST(Diagnose, NormPullIsMeasuredAgainstAMinimum) {
  const Simulation sim = Simulate(testing::Sim()
                                      .Samples(3000)
                                      .StaticPoses(60)
                                      .TiltLimit(30.0)
                                      .Outliers(0.02, 0.0)
                                      .Seed(3));
  StatusOr<CalibrationResult> result =
      testing::CalibrateUnitNorms(RecordingOf(sim));
  ASSERT_TRUE(result.ok()) << result.status().message();
  ASSERT_FALSE(result->initialisation.robust);
  EXPECT_LT(NormPullReference(result->selection.fit.mag, {}, 1.0)
                .Of(result->calibration.mag)
                .statistic,
            -kNormPullThreshold);
  const NormPull& pull = result->diagnosis.mag_pull;
  EXPECT_GE(pull.statistic, 0.0);
  EXPECT_FALSE(pull.significant) << pull.statistic;
}

}  // namespace
}  // namespace fieldcal
