// Restricted sensor models, priors and the robust initialisation.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <sstream>

#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/models.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/sample_ranges.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

using testing::kChiSquare16Quantile999;
using testing::kChiSquare22Quantile999;
using testing::Nees;
using testing::Sim;
using testing::TwoStep;
using testing::TwoStepAndJoint;
using testing::TwoStepFor;

// The truth in the frame a held accelerometer calibration fixes: its own.
Calibration TruthWithAccModel(const Simulation& sim, SensorModel acc_model) {
  Calibration truth = sim.truth;
  truth.acc_model = acc_model;
  truth.gauge = Gauge::kAccFrame;
  return truth;
}

// Tilt within 20 degrees: the accelerometer sees gravity only near +z.
Simulation TiltLimited(uint64_t seed) {
  return Simulate(Sim().Seed(seed).Samples(600).TiltLimit(20.0));
}

// NEES of an estimate with the accelerometer matrix held at the truth's.
double NeesWithHeldAccMatrix(const JointResult& result, const Simulation& sim) {
  const Eigen::VectorXd error =
      CalibrationBlocks::FromCalibration(result.calibration).Pack() -
      CalibrationBlocks::FromCalibration(
          TruthWithAccModel(sim, SensorModel::kBias))
          .Pack();
  return Nees(error, result.uncertainty);
}

TEST(Models, LayoutCountsFreeParameters) {
  struct Case {
    SensorModel mag, acc;
    int free;
  };
  const Case cases[] = {
      {SensorModel::kFull, SensorModel::kFull, 22},
      {SensorModel::kFull, SensorModel::kBias, 9 + 3 + 3 + 1},
      {SensorModel::kFull, SensorModel::kFixed, 9 + 3 + 1},
      {SensorModel::kDiagonal, SensorModel::kFull, 3 + 3 + 9 + 3 + 1},
      {SensorModel::kSphere, SensorModel::kFull, 1 + 3 + 9 + 3 + 1},
      {SensorModel::kSymmetric, SensorModel::kFull, 22},
      {SensorModel::kDiagonal, SensorModel::kBias, 3 + 3 + 3 + 1},
      {SensorModel::kFull, SensorModel::kDiagonal, 9 + 3 + 3 + 3 + 1},
  };
  for (const Case& c : cases) {
    CalibrationBlocks blocks;
    LayoutBlocks(Gauge::kMagUpper, c.mag, c.acc, &blocks);
    EXPECT_EQ(blocks.NumFree(), c.free)
        << SensorModelName(c.mag) << "/" << SensorModelName(c.acc);
    EXPECT_EQ(blocks.Names().size(), size_t(c.free));
    // Packing a calibration keeps the layout (a diagonal form once wrote
    // its off-diagonal entries before its block).
    Calibration calibration = DefaultTruth(1.0, 1.0, 1.0);
    calibration.mag_model = c.mag;
    calibration.acc_model = c.acc;
    calibration.gauge = ModelGauge(Gauge::kMagUpper, c.mag, c.acc);
    EXPECT_EQ(CalibrationBlocks::FromCalibration(calibration).NumFree(), c.free)
        << SensorModelName(c.mag) << "/" << SensorModelName(c.acc);
  }
}

// Tilt limited to 20 degrees: the accelerometer sees gravity only near one
// direction. Holding its (factory) matrix and fitting its bias gives an
// estimate consistent with its own covariance.
TEST(Models, HeldAccelerometerMatrixUnderLimitedTilt) {
  const Simulation sim = TiltLimited(4);
  StatusOr<Calibration> two_step = TwoStep(sim);
  ASSERT_TRUE(two_step.ok()) << two_step.status().message();
  ModelOptions models;
  models.acc_model = SensorModel::kBias;
  models.acc_given = sim.truth.acc;  // the factory's matrix
  StatusOr<Calibration> start =
      InitializeModels(*two_step, sim.mag, sim.acc, {}, {}, models);
  ASSERT_TRUE(start.ok()) << start.status().message();
  EXPECT_EQ(start->gauge, Gauge::kAccFrame);
  JointOptions joint;
  joint.loss = LossType::kNone;
  StatusOr<JointResult> result = CalibrateJoint(sim.mag, sim.acc, *start, joint);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->uncertainty.names.size(), 16u);
  EXPECT_EQ(result->calibration.acc.K, sim.truth.acc.K);  // held
  EXPECT_LT(NeesWithHeldAccMatrix(*result, sim), kChiSquare16Quantile999);
}

// An ideal accelerometer apart from its bias, tilts within 20 degrees, where
// the two-step's own bias is poorly determined: the bias model is accepted
// (its units check passes) and the magnetometer comes out consistent with
// the truth, on 20 seeds.
TEST(Models, BiasModelUnderLimitedTilt) {
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    Simulation sim = TiltLimited(seed);
    Calibration truth = sim.truth;  // mag_upper: K_a = I aligns the frames
    truth.acc.K.setIdentity();
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> noise(0.0, sim.acc_noise);
    const Eigen::Vector3d g_w = WorldGravity(truth);
    for (int i = 0; i < sim.acc.cols(); ++i) {
      const Eigen::Vector3d n(noise(rng), noise(rng), noise(rng));
      sim.acc.col(i) = truth.acc.Invert(sim.attitude[i].conjugate() * g_w) + n;
    }
    StatusOr<Calibration> two_step =
        CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim));
    ASSERT_TRUE(two_step.ok()) << two_step.status().message();
    ModelOptions models;
    models.acc_model = SensorModel::kBias;
    StatusOr<Calibration> start =
        InitializeModels(*two_step, sim.mag, sim.acc, {}, {}, models);
    ASSERT_TRUE(start.ok()) << start.status().message();
    StatusOr<JointResult> result =
        CalibrateJoint(sim.mag, sim.acc, *start, JointOptions());
    ASSERT_TRUE(result.ok()) << result.status().message();
    truth.acc_model = SensorModel::kBias;
    truth.gauge = Gauge::kAccFrame;
    const Eigen::VectorXd error =
        CalibrationBlocks::FromCalibration(result->calibration).Pack() -
        CalibrationBlocks::FromCalibration(truth).Pack();
    const Eigen::VectorXd sigma = result->uncertainty.Stddev();
    for (int k = 0; k < error.size(); ++k) {
      if (result->uncertainty.names[k].rfind("mag.", 0) != 0) continue;
      EXPECT_LT(std::abs(error[k]), 4.0 * sigma[k])
          << result->uncertainty.names[k];
    }
  }
}

TEST(Models, HeldIdentityInWrongUnitsIsRefused) {
  SimulationOptions options;
  options.gravity_norm = 9.80665;  // raw readings near 9.8 ...
  const Simulation sim = Simulate(options);
  TwoStepOptions two_step_options = TwoStepFor(sim);
  StatusOr<Calibration> two_step =
      CalibrateTwoStep(sim.mag, sim.acc, two_step_options);
  ASSERT_TRUE(two_step.ok());
  Calibration unit_output = *two_step;
  unit_output.gravity_norm = 1.0;  // ... but output asked in g
  ModelOptions models;
  models.acc_model = SensorModel::kFixed;
  StatusOr<Calibration> start =
      InitializeModels(unit_output, sim.mag, sim.acc, {}, {}, models);
  ASSERT_FALSE(start.ok());
  EXPECT_NE(start.status().message().find("units"), std::string::npos)
      << start.status().message();
}

// A prior on the accelerometer matrix (mag_upper names), centred on `mean`.
ParameterPrior AccMatrixPrior(const Calibration& mean, double sigma) {
  ParameterPrior prior;
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(mean);
  const std::vector<std::string> names = blocks.Names();
  const Eigen::VectorXd values = blocks.Pack();
  std::vector<double> means;
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i].rfind("acc.K", 0) == 0) {
      prior.names.push_back(names[i]);
      means.push_back(values[i]);
    }
  }
  prior.mean = Eigen::Map<Eigen::VectorXd>(means.data(), means.size());
  prior.covariance =
      Eigen::MatrixXd::Identity(means.size(), means.size()) * sigma * sigma;
  return prior;
}

// The joint estimates of `sim` without a loss, started from its two-step:
// from the data alone and with `prior`.
void JointWithoutAndWithPrior(const Simulation& sim,
                              const ParameterPrior& prior,
                              JointResult* data_only, JointResult* with_prior) {
  Calibration two_step;
  ASSERT_NO_FATAL_FAILURE(
      TwoStepAndJoint(sim, LossType::kNone, &two_step, data_only));
  JointOptions joint;
  joint.loss = LossType::kNone;
  joint.prior = prior;
  StatusOr<JointResult> result =
      CalibrateJoint(sim.mag, sim.acc, two_step, joint);
  ASSERT_TRUE(result.ok()) << result.status().message();
  *with_prior = *result;
}

// Where the data is weak (tilt within 20 degrees) a tight prior decides the
// accelerometer matrix, and the result is consistent with the truth.
TEST(Models, PriorDecidesWhereTheDataIsWeak) {
  constexpr double kPriorSigma = 0.0005;
  const Simulation sim = TiltLimited(8);
  JointResult data_only, with_prior;
  ASSERT_NO_FATAL_FAILURE(JointWithoutAndWithPrior(
      sim, AccMatrixPrior(sim.truth, kPriorSigma), &data_only, &with_prior));

  const std::vector<std::string>& names = with_prior.uncertainty.names;
  const Eigen::VectorXd before = data_only.uncertainty.Stddev();
  const Eigen::VectorXd after = with_prior.uncertainty.Stddev();
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i].rfind("acc.K", 0) != 0) continue;
    EXPECT_LE(after[i], kPriorSigma * 1.0001) << names[i];
    EXPECT_GT(before[i], 2 * after[i]) << names[i] << ": data not weak";
  }
  const Eigen::VectorXd error =
      ParameterError(with_prior.calibration, sim.truth, Gauge::kMagUpper);
  EXPECT_LT(Nees(error, with_prior.uncertainty), kChiSquare22Quantile999)
      << error.transpose();
}

// Where the data is strong (uniform attitudes) a loose, off-centre prior
// barely moves the estimate.
TEST(Models, PriorBarelyMovesAWellDeterminedEstimate) {
  constexpr double kPriorSigma = 0.05;
  constexpr double kLargestShiftInSigmas = 0.1;
  const Simulation sim = Simulate(Sim().Seed(9));
  Calibration off_centre = sim.truth;
  off_centre.acc.K += Eigen::Matrix3d::Constant(kPriorSigma);
  JointResult data_only, with_prior;
  ASSERT_NO_FATAL_FAILURE(JointWithoutAndWithPrior(
      sim, AccMatrixPrior(off_centre, kPriorSigma), &data_only, &with_prior));
  const Eigen::VectorXd shift =
      ParameterError(with_prior.calibration, data_only.calibration,
                     Gauge::kMagUpper)
          .cwiseQuotient(data_only.uncertainty.Stddev());
  EXPECT_LT(shift.cwiseAbs().maxCoeff(), kLargestShiftInSigmas)
      << shift.transpose();
}

TEST(Models, PriorInAnotherGaugeIsRefused) {
  SimulationOptions options;
  const Simulation sim = Simulate(options);
  StatusOr<Calibration> two_step = TwoStep(sim);
  ASSERT_TRUE(two_step.ok());
  JointOptions joint;
  joint.prior = ParameterPrior{{"mag.K10"}, Eigen::VectorXd::Zero(1),
                               Eigen::MatrixXd::Identity(1, 1)};
  StatusOr<JointResult> result =
      CalibrateJoint(sim.mag, sim.acc, *two_step, joint);
  ASSERT_FALSE(result.ok());
  EXPECT_NE(result.status().message().find("mag.K10"), std::string::npos)
      << result.status().message();
}

// A hard-iron jump (a magnet fixed to the board) for 30 % of the recording:
// the robust initialiser finds the majority ellipsoid and the jump's samples.
TEST(RobustInit, RecoversTheMajorityAcrossAHardIronJump) {
  const SimulationOptions options = Sim().Seed(12).Samples(600);
  Simulation sim = Simulate(options);
  const int jump_begin = 240, jump_end = 420;  // 30 %
  for (int i = jump_begin; i < jump_end; ++i) {
    sim.mag.col(i) += Eigen::Vector3d(0.5, -0.3, 0.4);
  }
  StatusOr<Calibration> plain_two_step = TwoStep(sim);
  StatusOr<RobustTwoStep> robust = CalibrateTwoStepRobust(
      sim.mag, sim.acc, {}, TwoStepFor(sim), RobustTwoStepOptions());
  ASSERT_TRUE(robust.ok()) << robust.status().message();
  EXPECT_TRUE(robust->robust) << robust->reason;
  int jump_rejected = 0, others_rejected = 0;
  for (int i = 0; i < options.samples; ++i) {
    const bool in_jump = i >= jump_begin && i < jump_end;
    (in_jump ? jump_rejected : others_rejected) += !robust->mag_inlier[i];
  }
  // The two shells intersect: jump samples near the intersection fit the
  // majority ellipsoid too and are rightly kept.
  EXPECT_GT(jump_rejected, 0.85 * (jump_end - jump_begin));
  EXPECT_LT(others_rejected, 0.05 * (options.samples - (jump_end - jump_begin)));

  // The rejections point at the jump's stretch of time.
  constexpr double kRate = 50.0;  // Hz
  constexpr int kSlack = 5;       // samples either side
  std::vector<bool> rejected(options.samples);
  for (int i = 0; i < options.samples; ++i) rejected[i] = !robust->mag_inlier[i];
  SampleOrigin origin;
  origin.time = Eigen::VectorXd::LinSpaced(options.samples, 0.0,
                                           (options.samples - 1) / kRate);
  const std::vector<SampleRange> ranges = FlaggedRanges(rejected, origin);
  const SampleRange& largest = *std::max_element(
      ranges.begin(), ranges.end(),
      [](const SampleRange& a, const SampleRange& b) { return a.count < b.count; });
  EXPECT_NEAR(largest.first_time, jump_begin / kRate, kSlack / kRate)
      << DescribeRanges(ranges, 5);
  EXPECT_NEAR(largest.last_time, (jump_end - 1) / kRate, kSlack / kRate)
      << DescribeRanges(ranges, 5);
  EXPECT_GE(largest.count, 0.85 * (jump_end - jump_begin));

  JointOptions joint;
  joint.loss = LossType::kCauchy;
  joint.mag_used = robust->mag_inlier;
  StatusOr<JointResult> result =
      CalibrateJoint(sim.mag, sim.acc, robust->calibration, joint);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const Eigen::VectorXd error =
      ParameterError(result->calibration, sim.truth, Gauge::kMagUpper);
  EXPECT_LT(Nees(error, result->uncertainty), kChiSquare22Quantile999)
      << error.transpose();
  if (plain_two_step.ok()) {
    EXPECT_LT(error.norm(),
              ParameterError(*plain_two_step, sim.truth, Gauge::kMagUpper).norm());
  }
}

TEST(SampleRanges, MergesShortGapsAndNamesTimes) {
  std::vector<bool> flagged(40, false);
  for (int i : {3, 4, 6, 9, 30}) flagged[i] = true;  // gaps 1, 2; then 20
  SampleOrigin origin;
  for (int i = 0; i < 40; ++i) origin.index.push_back(100 + i);
  std::vector<SampleRange> ranges = FlaggedRanges(flagged, origin, 2);
  ASSERT_EQ(ranges.size(), 2u);
  EXPECT_EQ(ranges[0].first, 103);
  EXPECT_EQ(ranges[0].last, 109);
  EXPECT_EQ(ranges[0].count, 4);
  EXPECT_EQ(ranges[1].first, 130);
  EXPECT_EQ(DescribeRanges(ranges, 1), "samples 103-109 (4), and 1 more (1 samples)");
  origin.time = Eigen::VectorXd::LinSpaced(40, 0.0, 3.9);  // 0.1 s apart
  ranges = FlaggedRanges(flagged, origin, 1);
  ASSERT_EQ(ranges.size(), 3u);
  EXPECT_EQ(DescribeRanges(ranges, 5), "t 0.30-0.60 s (3), t 0.90 s, t 3.00 s");
}

const ModelCandidate& Chosen(const ModelChoice& choice) {
  return choice.candidates[choice.chosen];
}

std::string Table(const ModelChoice& choice) {
  std::ostringstream out;
  for (const ModelCandidate& c : choice.candidates) {
    out << SensorModelName(c.mag_model) << "/" << SensorModelName(c.acc_model)
        << " k=" << c.parameters << " bic=" << c.bic << " " << c.weakest << " "
        << c.weakest_relative_stddev << " " << c.note << "\n";
  }
  return out.str();
}

// The two-step solution (into *two_step), then both sensors' models chosen.
StatusOr<ModelChoice> ChooseBoth(const Simulation& sim,
                                 const ModelOptions& models,
                                 Calibration* two_step) {
  StatusOr<Calibration> start = TwoStep(sim);
  if (!start.ok()) return start.status();
  *two_step = *start;
  ModelChoiceOptions choice;
  choice.choose_mag = true;
  choice.choose_acc = true;
  return ChooseModels(sim.mag, sim.acc, *start, models, choice, JointOptions());
}

// Uniform attitudes determine everything: full models for both sensors.
TEST(ModelChoice, UniformAttitudesChooseFullModels) {
  const SimulationOptions options = Sim().Seed(3);
  Calibration two_step;
  StatusOr<ModelChoice> choice =
      ChooseBoth(Simulate(options), ModelOptions(), &two_step);
  ASSERT_TRUE(choice.ok()) << choice.status().message();
  EXPECT_EQ(Chosen(*choice).mag_model, SensorModel::kFull) << Table(*choice);
  EXPECT_EQ(Chosen(*choice).acc_model, SensorModel::kFull) << Table(*choice);
  // 6 x 6 pairs less fixed/fixed and the two full pairs in another gauge.
  EXPECT_EQ(choice->candidates.size(), 33u);
  EXPECT_NEAR(choice->mag_noise, options.mag_noise, 0.2 * options.mag_noise);
}

// Tilt within 20 degrees: the full accelerometer model is undetermined.
// With a factory calibration whose matrix is right and whose bias has
// drifted, auto keeps the matrix and refits the bias, as a person would,
// and the estimate is consistent with that model's covariance.
TEST(ModelChoice, LimitedTiltKeepsTheFactoryMatrix) {
  const Simulation sim = TiltLimited(4);
  ModelOptions models;
  models.acc_given = sim.truth.acc;
  models.acc_given->b += Eigen::Vector3d(0.02, -0.02, 0.02);  // drifted
  Calibration two_step;
  StatusOr<ModelChoice> choice = ChooseBoth(sim, models, &two_step);
  ASSERT_TRUE(choice.ok()) << choice.status().message();
  const ModelCandidate& full = choice->candidates.front();
  ASSERT_EQ(full.acc_model, SensorModel::kFull);
  EXPECT_FALSE(full.determined) << Table(*choice);
  EXPECT_EQ(full.weakest.rfind("acc.", 0), 0u) << Table(*choice);
  EXPECT_EQ(Chosen(*choice).mag_model, SensorModel::kFull) << Table(*choice);
  EXPECT_EQ(Chosen(*choice).acc_model, SensorModel::kBias) << Table(*choice);

  StatusOr<Calibration> start = InitializeModels(
      two_step, sim.mag, sim.acc, {}, {}, choice->models);
  ASSERT_TRUE(start.ok()) << start.status().message();
  StatusOr<JointResult> result =
      CalibrateJoint(sim.mag, sim.acc, *start, JointOptions());
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_LT(NeesWithHeldAccMatrix(*result, sim), kChiSquare16Quantile999);
}

// Without a factory calibration at 20 degrees of tilt nothing determines the
// accelerometer matrix: auto holds the nominal K = I (the simulated readings
// are in output units) and fits the bias, the magnetometer full. (The held
// matrix is then as good as the nominal one: 2-3 % off here.)
TEST(ModelChoice, LimitedTiltWithoutFactoryCalibration) {
  const Simulation sim = TiltLimited(4);
  Calibration two_step;
  StatusOr<ModelChoice> choice = ChooseBoth(sim, ModelOptions(), &two_step);
  ASSERT_TRUE(choice.ok()) << choice.status().message();
  EXPECT_FALSE(choice->candidates.front().determined) << Table(*choice);
  EXPECT_EQ(Chosen(*choice).mag_model, SensorModel::kFull) << Table(*choice);
  EXPECT_EQ(Chosen(*choice).acc_model, SensorModel::kBias) << Table(*choice);

  // Calibrated with the full model, the diagnosis names the weak
  // accelerometer parameter and suggests fewer parameters.
  StatusOr<JointResult> full =
      CalibrateJoint(sim.mag, sim.acc, two_step, JointOptions());
  ASSERT_TRUE(full.ok()) << full.status().message();
  const Diagnosis diagnosis =
      Diagnose(sim.mag, sim.acc, {}, full->calibration, &full->uncertainty, 0,
               DiagnosisOptions());
  EXPECT_NE(diagnosis.verdict, Verdict::kGood);
  EXPECT_EQ(diagnosis.weakest.front().name.rfind("acc.", 0), 0u)
      << diagnosis.weakest.front().name;
  EXPECT_NE(std::find_if(diagnosis.advice.begin(), diagnosis.advice.end(),
                         [](const std::string& a) {
                           return a.find("--model auto") != std::string::npos;
                         }),
            diagnosis.advice.end());
}

// A board kept within 10 degrees of level: no pair of models is
// determined. The error is one sentence that names the closest pair and
// its weakest parameter and counts the rest, not a list of 33 reasons.
TEST(ModelChoice, NothingDeterminedSaysWhyInOneSentence) {
  const Simulation sim = Simulate(Sim().TiltLimit(10).Samples(500).Seed(3));
  Calibration two_step;
  StatusOr<ModelChoice> choice = ChooseBoth(sim, ModelOptions(), &two_step);
  ASSERT_FALSE(choice.ok());
  EXPECT_EQ(choice.status().code(), StatusCode::kDegenerate);
  const std::string& m = choice.status().message();
  EXPECT_NE(m.find("pairs tried); the closest, "), std::string::npos) << m;
  EXPECT_NE(m.find("determined to"), std::string::npos) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  EXPECT_LT(m.size(), 700u) << m;
}

TEST(RobustInit, KeepsThePlainFitOnCleanData) {
  SimulationOptions options;
  const Simulation sim = Simulate(options);
  StatusOr<RobustTwoStep> robust = CalibrateTwoStepRobust(
      sim.mag, sim.acc, {}, TwoStepFor(sim), RobustTwoStepOptions());
  ASSERT_TRUE(robust.ok()) << robust.status().message();
  EXPECT_FALSE(robust->robust) << robust->reason;
  StatusOr<Calibration> plain = TwoStep(sim);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(ParameterError(robust->calibration, *plain, Gauge::kMagUpper).norm(),
            0.0);
}

}  // namespace
}  // namespace fieldcal
