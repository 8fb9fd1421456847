// The joint estimator: derivatives, residual normalisation, round trips,
// agreement of errors with the reported covariance, robustness, and the
// message for data that cannot determine the calibration.
#include "fieldcal/estimator/joint.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <memory>
#include <random>

#include "fieldcal/estimator/compressed_cost.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

constexpr double kNoiseFreeTolerance = 1e-9;
constexpr double kGradientTolerance = 1e-7;

const Gauge kGauges[] = {Gauge::kMagUpper, Gauge::kAccUpper,
                         Gauge::kMagSymmetric};

using testing::kChiSquare22Quantile999;
using testing::Nees;
using testing::Perturbed;
using testing::Sim;
using testing::StackedJacobian;
using testing::TwoStepAndJoint;

// The readings' noise the batch-cost tests normalise by.
const NoiseModel kBatchNoise{0.01, 0.02, 1.0, 1.0};

// The blocks of `calibration` moved by Perturbed(calibration, size, seed).
CalibrationBlocks PerturbedBlocks(const Calibration& calibration, double size,
                                  uint64_t seed) {
  return CalibrationBlocks::FromCalibration(Perturbed(calibration, size, seed));
}

// Central differences with an absolute step: ceres::GradientChecker's step
// is relative to |x|, too small for the near-zero off-diagonal entries.
TEST(SampleBatchCost, JacobianMatchesCentralDifferences) {
  constexpr double kStep = 1e-6;
  const Simulation sim = Simulate(Sim().Samples(20));
  ceres::CauchyLoss cauchy(1.0);
  for (Gauge gauge : kGauges) {
    for (const ceres::LossFunction* loss :
         {static_cast<const ceres::LossFunction*>(nullptr),
          static_cast<const ceres::LossFunction*>(&cauchy)}) {
      CalibrationBlocks blocks =
          PerturbedBlocks(ToGauge(sim.truth, gauge), 0.01, 5);
      // With the second-order offsets, constants of the problem.
      const Eigen::Matrix<double, 3, Eigen::Dynamic> offsets = ResidualOffsets(
          sim.mag, sim.acc, ToGauge(sim.truth, gauge), kBatchNoise);
      const SampleBatchCost cost(sim.mag, sim.acc, 3, 17, blocks.mag_form,
                                 blocks.acc_form, kBatchNoise, loss, nullptr,
                                 &offsets);
      const std::vector<int> sizes = blocks.Sizes();
      std::vector<double*> x = blocks.Pointers();
      Eigen::VectorXd r, plus(cost.num_residuals()),
          minus(cost.num_residuals());
      const Eigen::MatrixXd J = StackedJacobian(cost, x, sizes, &r);
      for (size_t b = 0, column = 0; b < sizes.size(); column += sizes[b++]) {
        for (int k = 0; k < sizes[b]; ++k) {
          const double saved = x[b][k];
          x[b][k] = saved + kStep;
          ASSERT_TRUE(cost.Evaluate(x.data(), plus.data(), nullptr));
          x[b][k] = saved - kStep;
          ASSERT_TRUE(cost.Evaluate(x.data(), minus.data(), nullptr));
          x[b][k] = saved;
          const Eigen::VectorXd numeric = (plus - minus) / (2 * kStep);
          const Eigen::VectorXd analytic = J.col(column + k);
          EXPECT_LT((numeric - analytic).norm(),
                    kGradientTolerance * std::max(1.0, analytic.norm()))
              << GaugeName(gauge) << (loss ? " cauchy" : "") << " block " << b
              << " parameter " << k;
        }
      }
    }
  }
}

// The compressed batch keeps the cost, the gradient J^T r and the normal
// equations J^T J of the batch, for a full and a short batch (fewer rows than
// parameters).
TEST(CompressedCost, KeepsCostGradientAndNormalEquations) {
  constexpr double kTolerance = 1e-10;
  const Simulation sim = Simulate(Sim().Samples(40));
  ceres::CauchyLoss cauchy(1.0);
  CalibrationBlocks blocks = PerturbedBlocks(sim.truth, 0.01, 7);
  const std::vector<double*> x = blocks.Pointers();
  const std::vector<int> sizes = blocks.Sizes();
  for (const int end : {40, 5}) {
    const auto make = [&] {
      return std::make_unique<SampleBatchCost>(
          sim.mag, sim.acc, 0, end, blocks.mag_form, blocks.acc_form,
          kBatchNoise, &cauchy, nullptr, nullptr);
    };
    const std::unique_ptr<SampleBatchCost> batch = make();
    const CompressedCost compressed(make());
    Eigen::VectorXd r, compressed_r;
    const Eigen::MatrixXd J = StackedJacobian(*batch, x, sizes, &r);
    const Eigen::MatrixXd C =
        StackedJacobian(compressed, x, sizes, &compressed_r);
    const double cost = r.squaredNorm();
    const double compressed_cost = compressed_r.squaredNorm();
    EXPECT_NEAR(compressed_cost, cost, kTolerance * cost) << end;
    EXPECT_LT((C.transpose() * compressed_r - J.transpose() * r).norm(),
              kTolerance * (J.transpose() * r).norm())
        << end;
    EXPECT_LT((C.transpose() * C - J.transpose() * J).norm(),
              kTolerance * (J.transpose() * J).norm())
        << end;
    // Without Jacobians: the same cost.
    Eigen::VectorXd plain(compressed.num_residuals());
    ASSERT_TRUE(compressed.Evaluate(x.data(), plain.data(), nullptr));
    EXPECT_NEAR(plain.squaredNorm(), cost, kTolerance * cost) << end;
  }
}

// Asked for some blocks' Jacobians only (the solver asks none of a held
// block), the batch is compressed over those columns, and kept for them: the
// covariance may ask again for those blocks or fewer, not for others.
TEST(CompressedCost, CompressesTheBlocksAskedFor) {
  constexpr double kTolerance = 1e-10;
  const Simulation sim = Simulate(Sim().Samples(40));
  CalibrationBlocks blocks = PerturbedBlocks(sim.truth, 0.01, 7);
  const std::vector<double*> x = blocks.Pointers();
  const std::vector<int> sizes = blocks.Sizes();
  const auto make = [&] {
    return std::make_unique<SampleBatchCost>(sim.mag, sim.acc, 0, 40,
                                             blocks.mag_form, blocks.acc_form,
                                             kBatchNoise, nullptr, nullptr,
                                             nullptr);
  };
  const std::unique_ptr<SampleBatchCost> batch = make();
  const CompressedCost compressed(make());
  Eigen::VectorXd r;
  const Eigen::MatrixXd J = StackedJacobian(*batch, x, sizes, &r);
  using RowMajor =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int rows = compressed.num_residuals();
  // The magnetometer's two blocks, J's first columns.
  const int mag_columns = sizes[kMagMatrix] + sizes[kMagBias];
  const auto evaluate = [&](bool again, const std::vector<int>& asked,
                            Eigen::VectorXd* residuals, Eigen::MatrixXd* C) {
    std::vector<RowMajor> jacobians(sizes.size());
    std::vector<double*> pointers(sizes.size(), nullptr);
    for (int b : asked) {
      jacobians[b].resize(rows, sizes[b]);
      pointers[b] = jacobians[b].data();
    }
    residuals->resize(rows);
    const bool done =
        again ? compressed.EvaluateAgain(x.data(), residuals->data(),
                                         pointers.data())
              : compressed.Evaluate(x.data(), residuals->data(),
                                    pointers.data());
    C->resize(rows, 0);
    for (int b : asked) {
      C->conservativeResize(Eigen::NoChange, C->cols() + sizes[b]);
      C->rightCols(sizes[b]) = jacobians[b];
    }
    return done;
  };
  Eigen::VectorXd z;
  Eigen::MatrixXd C;
  ASSERT_TRUE(evaluate(false, {kMagMatrix, kMagBias}, &z, &C));
  const Eigen::MatrixXd J_mag = J.leftCols(mag_columns);
  EXPECT_NEAR(z.squaredNorm(), r.squaredNorm(), kTolerance * r.squaredNorm());
  EXPECT_LT((C.transpose() * z - J_mag.transpose() * r).norm(),
            kTolerance * (J_mag.transpose() * r).norm());
  EXPECT_LT((C.transpose() * C - J_mag.transpose() * J_mag).norm(),
            kTolerance * (J_mag.transpose() * J_mag).norm());
  // Kept: the bias alone again, its columns of the same compression.
  ASSERT_TRUE(evaluate(true, {kMagBias}, &z, &C));
  const Eigen::MatrixXd J_bias = J.middleCols(sizes[kMagMatrix], 3);
  EXPECT_LT((C.transpose() * C - J_bias.transpose() * J_bias).norm(),
            kTolerance * (J_bias.transpose() * J_bias).norm());
  // Not kept: a block that was not compressed.
  EXPECT_FALSE(evaluate(true, {kMagBias, kAngle}, &z, &C));
}

// At the truth, each normalised residual has unit variance: the Sampson
// normalisation is the residual's own first-order standard deviation.
TEST(SampleBatchCost, NormalisedResidualsHaveUnitVariance) {
  const Simulation sim = Simulate(Sim().Samples(20000).Noise(0.003, 0.006));
  const NoiseModel noise{sim.mag_noise, sim.acc_noise, 1.0, 1.0};
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(sim.mag, sim.acc, sim.truth, noise);
  for (int family = 0; family < 3; ++family) {
    const double variance = r.row(family).squaredNorm() / r.cols();
    // Standard error of a variance over 20000 samples: about 1 %.
    EXPECT_NEAR(variance, 1.0, 0.05) << "family " << family;
  }
}

// At the truth the score r grad r of the plain normalised residuals has a
// mean of O(sigma²) (a noisy norm is longer, and the Sampson weights move
// with the noise); with the second-order offsets subtracted it has none
// (docs/DESIGN.md §3). Each parameter's mean score is compared with its
// standard error over the samples.
TEST(ResidualOffsets, CentreTheScoreAtTheTruth) {
  constexpr int kSamples = 100000;
  constexpr int kBatch = 1000;
  constexpr double kChance = 4.5;   // |z| of 22 unbiased means: below this
  constexpr double kBiased = 10.0;  // without the offsets: beyond this
  // The default truth's matrices are near scaled rotations; a random one's
  // are not, so its Sampson weights vary with the attitude.
  for (const bool random_truth : {false, true}) {
    Sim options = Sim().Samples(kSamples).Noise(0.05, 0.05).Seed(3);
    if (random_truth) options.RandomTruth();
    const Simulation sim = Simulate(options);
    const NoiseModel noise{sim.mag_noise, sim.acc_noise, 1.0, 1.0};
    const Eigen::Matrix<double, 3, Eigen::Dynamic> offsets =
        ResidualOffsets(sim.mag, sim.acc, sim.truth, noise);
    CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(sim.truth);
    const std::vector<double*> x = blocks.Pointers();
    const std::vector<int> sizes = blocks.Sizes();
    for (const auto* used :
         {&offsets, static_cast<decltype(&offsets)>(nullptr)}) {
      Eigen::VectorXd score = Eigen::VectorXd::Zero(blocks.NumFree());
      Eigen::VectorXd spread = score;
      for (int begin = 0; begin < kSamples; begin += kBatch) {
        const SampleBatchCost cost(sim.mag, sim.acc, begin, begin + kBatch,
                                   blocks.mag_form, blocks.acc_form, noise,
                                   nullptr, nullptr, used);
        Eigen::VectorXd r;
        const Eigen::MatrixXd J = StackedJacobian(cost, x, sizes, &r);
        // Per sample: its three rows' contribution to the score.
        for (int i = 0; i < kBatch; ++i) {
          const Eigen::VectorXd g =
              J.middleRows(3 * i, 3).transpose() * r.segment(3 * i, 3);
          score += g;
          spread += g.cwiseAbs2();
        }
      }
      const Eigen::VectorXd z =
          score.cwiseQuotient(spread.cwiseSqrt());  // mean / standard error
      if (used != nullptr) {
        EXPECT_LT(z.cwiseAbs().maxCoeff(), kChance)
            << (random_truth ? "random truth " : "") << z.transpose();
      } else {
        EXPECT_GT(z.cwiseAbs().maxCoeff(), kBiased)
            << (random_truth ? "random truth " : "") << z.transpose();
      }
    }
  }
}

// The covariance from the 22 x 22 information equals ceres::Covariance's.
TEST(Covariance, MatchesCeresCovariance) {
  constexpr double kRelativeTolerance = 1e-8;
  const Simulation sim = Simulate(Sim().Samples(400));
  const NoiseModel noise{0.01, 0.01, 1.0, 1.0};
  ceres::HuberLoss huber(3.0);
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(sim.truth);
  ceres::Problem problem;
  for (int begin = 0; begin < sim.mag.cols(); begin += 100) {
    problem.AddResidualBlock(
        new SampleBatchCost(sim.mag, sim.acc, begin, begin + 100,
                            blocks.mag_form, blocks.acc_form, noise, &huber,
                            nullptr, nullptr),
        nullptr, blocks.Pointers());
  }
  StatusOr<Uncertainty> ours = ComputeCovariance(&problem, &blocks, 1);
  ASSERT_TRUE(ours.ok()) << ours.status().message();

  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance covariance(covariance_options);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (double* a : blocks.Pointers()) {
    for (double* b : blocks.Pointers()) pairs.emplace_back(a, b);
  }
  ASSERT_TRUE(covariance.Compute(pairs, &problem));
  const std::vector<double*> pointers = blocks.Pointers();
  Eigen::Matrix<double, 22, 22, Eigen::RowMajor> theirs;
  ASSERT_TRUE(covariance.GetCovarianceMatrix(
      std::vector<const double*>(pointers.begin(), pointers.end()),
      theirs.data()));
  EXPECT_LT((ours->covariance - theirs).norm(),
            kRelativeTolerance * theirs.norm());
}

// An error Gaussian in the inverse matrices' parameters, with one weak
// entry (the accelerometer's M22 = K22^-1, 8 %) of which the combination
// G M22 + b2, the mean vertical reading, is known 80 times better, as at
// small tilts: in K's parameters the error is curved. Over samples of it,
// the first-order covariance is far too narrow across the curve and the
// second-order one holds it.
TEST(Covariance, SecondOrderHoldsTheCurvedErrorOfTheMatrices) {
  constexpr int kSamples = 20000;
  constexpr double kWeak = 0.08, kTight = 1e-3, kOther = 1e-4;
  const Calibration truth = Simulate(Sim().RandomTruth().Seed(5)).truth;
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(truth);
  const auto inverted = [](Calibration c) {
    c.mag.K = c.mag.K.inverse();
    c.acc.K = c.acc.K.inverse();
    return c;
  };
  // K's parameters from the inverse matrices' (and back: the same map).
  const auto invert = [&](const Eigen::VectorXd& packed) {
    CalibrationBlocks moved = blocks;
    moved.Unpack(packed);
    return CalibrationBlocks::FromCalibration(
               inverted(moved.ToCalibration(truth)))
        .Pack();
  };
  const Eigen::VectorXd inverse = invert(blocks.Pack());
  const std::vector<std::string> names = blocks.Names();
  const int n = static_cast<int>(names.size());
  const auto index = [&](const std::string& name) {
    return static_cast<int>(std::find(names.begin(), names.end(), name) -
                            names.begin());
  };
  const int m22 = index("acc.K22"), b2 = index("acc.b2");
  ASSERT_LT(std::max(m22, b2), n);
  const double weak = kWeak * std::abs(inverse[m22]), g = truth.gravity_norm;
  Eigen::MatrixXd inverse_covariance =
      kOther * kOther * Eigen::MatrixXd::Identity(n, n);
  inverse_covariance(m22, m22) = weak * weak;
  inverse_covariance(b2, b2) = g * g * weak * weak + kTight * kTight;
  inverse_covariance(m22, b2) = inverse_covariance(b2, m22) = -g * weak * weak;
  const Uncertainty first_order{
      names, PropagateCovariance(invert, inverse, inverse_covariance)};
  const Uncertainty second_order =
      SecondOrderUncertainty(first_order, truth);

  const Eigen::MatrixXd root = inverse_covariance.llt().matrixL();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  // And over (K22, b2) alone, where the curve is: its bias (t / 2) is a
  // third of the second moment there.
  const std::vector<std::string> curved = {"acc.K22", "acc.b2"};
  const Uncertainty curved_second{
      curved, second_order.covariance({m22, b2}, {m22, b2})};
  double nees_first = 0.0, nees_second = 0.0, nees_curved = 0.0;
  for (int s = 0; s < kSamples; ++s) {
    Eigen::VectorXd z(n);
    for (int k = 0; k < n; ++k) z[k] = normal(rng);
    const Eigen::VectorXd error = invert(inverse + root * z) - blocks.Pack();
    nees_first += Nees(error, first_order) / (n * kSamples);
    nees_second += Nees(error, second_order) / (n * kSamples);
    nees_curved +=
        Nees(error({m22, b2}), curved_second) / (curved.size() * kSamples);
  }
  EXPECT_GT(nees_first, 3.0);
  EXPECT_NEAR(nees_second, 1.0, 0.05);
  EXPECT_NEAR(nees_curved, 1.0, 0.1);
}

// The two-step and joint (with `loss`) estimates of a simulation and their
// errors against its truth in the mag_upper gauge.
struct Estimates {
  JointResult joint;
  Eigen::VectorXd joint_error, two_step_error;
};

// Either estimate failing is a fatal test failure.
void Estimate(const Simulation& sim, LossType loss, Estimates* out) {
  Calibration two_step;
  ASSERT_NO_FATAL_FAILURE(TwoStepAndJoint(sim, loss, &two_step, &out->joint));
  out->joint_error =
      ParameterError(out->joint.calibration, sim.truth, Gauge::kMagUpper);
  out->two_step_error = ParameterError(two_step, sim.truth, Gauge::kMagUpper);
}

TEST(Joint, NoiseFreeRoundTripInEveryGauge) {
  const Simulation sim = Simulate(Sim().NoiseFree().RandomTruth().Seed(11));
  for (Gauge gauge : kGauges) {
    JointOptions joint;
    joint.loss = LossType::kNone;
    joint.mag_noise = joint.acc_noise = 0.01;
    // The readings have no noise, so no second-order bias; the correction
    // would remove that of noise 0.01 (sigma² = 1e-4 of the scales).
    joint.correct_bias = false;
    joint.compute_covariance = false;
    const Calibration start = Perturbed(ToGauge(sim.truth, gauge), 0.02, 3);
    StatusOr<JointResult> result =
        CalibrateJoint(sim.mag, sim.acc, start, joint);
    ASSERT_TRUE(result.ok()) << result.status().message();
    EXPECT_EQ(result->calibration.gauge, gauge);
    const Eigen::VectorXd error =
        ParameterError(result->calibration, sim.truth, gauge);
    EXPECT_LT(error.cwiseAbs().maxCoeff(), kNoiseFreeTolerance)
        << GaugeName(gauge) << ": " << error.transpose();
  }
}

// Seeded Monte Carlo: the errors agree with the reported covariance (NEES per
// degree of freedom near 1) and are smaller than the two-step's.
TEST(Joint, ErrorsAgreeWithReportedCovariance) {
  constexpr int kRuns = 40;
  double nees = 0.0, joint_squared = 0.0, two_step_squared = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    const Simulation sim = Simulate(Sim().Seed(100 + run));
    Estimates e;
    ASSERT_NO_FATAL_FAILURE(Estimate(sim, LossType::kNone, &e));
    nees += Nees(e.joint_error, e.joint.uncertainty) / e.joint_error.size();
    joint_squared += e.joint_error.squaredNorm();
    two_step_squared += e.two_step_error.squaredNorm();
  }
  nees /= kRuns;
  // The mean of 40 x 22 chi-square degrees of freedom has a standard
  // deviation of 0.05 per degree of freedom.
  EXPECT_GT(nees, 0.8);
  EXPECT_LT(nees, 1.25);
  EXPECT_LT(joint_squared, two_step_squared);
}

// Each accelerometer reading turned by a random 3 degrees about a random
// axis: the norms hold, the field-gravity angle scatters beyond the noise
// model. The dot products' spread is measured, and the covariance widened
// for it; on the clean data it is not.
TEST(Joint, CovarianceWidensForTheDotProductsMisfit) {
  const Simulation clean = Simulate(Sim().Seed(7));
  Simulation scattered = clean;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  for (int i = 0; i < scattered.acc.cols(); ++i) {
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Vector3d b = scattered.truth.acc.b;
    scattered.acc.col(i) =
        Eigen::AngleAxisd(3.0 / kRadToDeg, axis) * (scattered.acc.col(i) - b) +
        b;
  }
  Calibration two_step;
  JointResult fit[2];
  ASSERT_NO_FATAL_FAILURE(
      TwoStepAndJoint(clean, LossType::kNone, &two_step, &fit[0]));
  ASSERT_NO_FATAL_FAILURE(
      TwoStepAndJoint(scattered, LossType::kNone, &two_step, &fit[1]));
  EXPECT_FALSE(fit[0].misfit.covariance_widened);
  EXPECT_NEAR(fit[0].misfit.spread[kDotProduct], 1.0, 0.1);
  EXPECT_TRUE(fit[1].misfit.covariance_widened);
  EXPECT_GT(fit[1].misfit.spread[kDotProduct], 2.0);
  // The norms are untouched, their noise estimated: spread 1.
  EXPECT_NEAR(fit[1].misfit.spread[kFieldNorm], 1.0, 0.05);
  EXPECT_NEAR(fit[1].misfit.spread[kGravityNorm], 1.0, 0.05);
  // The angle, which only the dot products determine, is as uncertain as
  // their spread says: its sigma scales with it.
  const auto angle_sigma = [](const JointResult& r) {
    return r.uncertainty.Stddev()[r.uncertainty.names.size() - 1];
  };
  ASSERT_EQ(fit[1].uncertainty.names.back(), "angle_rad");
  EXPECT_GT(angle_sigma(fit[1]),
            0.7 * fit[1].misfit.spread[kDotProduct] * angle_sigma(fit[0]));
}

// Integrated autocorrelation time of an AR(1) series x_k = rho x_k-1 + e_k:
// (1 + rho) / (1 - rho). With every other value missing (NaN), that of the
// values kept; white noise counts each value as one.
TEST(CorrelationTime, OfAutoregressiveSeries) {
  constexpr int kN = 20000;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  for (const double rho : {0.0, 0.5, 0.9}) {
    Eigen::VectorXd x(kN), gaps(kN);
    double state = 0.0;
    for (int k = 0; k < kN; ++k) {
      state = rho * state + normal(rng);
      x[k] = state;
      gaps[k] = k % 2 == 0 ? state : NAN;
    }
    const double tau = (1 + rho) / (1 - rho);
    EXPECT_NEAR(CorrelationTime(x, INFINITY), tau, 0.15 * tau) << rho;
    if (rho > 0) {
      // The kept values are an AR(1) series of rho^2.
      const double kept_tau = (1 + rho * rho) / (1 - rho * rho);
      EXPECT_NEAR(CorrelationTime(gaps, INFINITY), kept_tau, 0.15 * kept_tau)
          << rho;
    }
  }
}

// A hand-held trajectory with accelerometer errors that follow an AR(1)
// process (testing::HandheldWithCorrelatedAccError, rho 0.95, 0.02 per axis
// beside the white 0.01): consecutive gravity residuals move together, so
// the covariance computed as if they were independent is far too small
// (NEES per dof 21-33 here). The correlation is measured and the covariance
// widened for it. The gravity residuals' correlation time is about 31; with
// 1,500 samples, some 50 correlation times, it is measured at 15-25 (the
// tail of the correlation is lost in its noise), so the widened NEES is
// 1.8-2.6, not 1.
TEST(Joint, CovarianceWidensForResidualsCorrelatedInTime) {
  constexpr int kRuns = 8;
  constexpr double kRho = 0.95;
  double nees[2] = {0.0, 0.0};  // widened, not
  for (int run = 0; run < kRuns; ++run) {
    const Simulation sim =
        testing::HandheldWithCorrelatedAccError(40 + run, 1500, kRho, 0.02);
    StatusOr<Calibration> start = testing::TwoStep(sim);
    ASSERT_TRUE(start.ok()) << start.status().message();
    for (const bool widen : {true, false}) {
      JointOptions joint;
      joint.widen_for_correlation = widen;
      StatusOr<JointResult> fit =
          CalibrateJoint(sim.mag, sim.acc, *start, joint);
      ASSERT_TRUE(fit.ok()) << fit.status().message();
      const Eigen::VectorXd error =
          ParameterError(fit->calibration, sim.truth, Gauge::kMagUpper);
      nees[widen ? 0 : 1] += Nees(error, fit->uncertainty) / error.size();
      if (widen) {
        EXPECT_GT(fit->misfit.correlation[kGravityNorm], 5.0) << run;
        EXPECT_TRUE(fit->misfit.covariance_widened) << run;
      } else {
        EXPECT_EQ(fit->misfit.correlation[kGravityNorm], 1.0);
      }
    }
  }
  EXPECT_GT(nees[1] / kRuns, 10.0);
  EXPECT_LT(nees[0] / kRuns, 3.0);
  EXPECT_GT(nees[0] / kRuns, 0.5);
}

TEST(Joint, CauchyLossResistsDisturbancesAndMotion) {
  const Simulation sim =
      Simulate(Sim().Seed(21).Samples(500).Outliers(0.10, 0.05));
  Estimates e;
  ASSERT_NO_FATAL_FAILURE(Estimate(sim, LossType::kCauchy, &e));
  EXPECT_LT(Nees(e.joint_error, e.joint.uncertainty), kChiSquare22Quantile999)
      << e.joint_error.transpose();
  // Most rejected samples are the disturbed ones.
  int true_outliers = 0;
  for (int i : e.joint.rejected) true_outliers += sim.outlier[i];
  EXPECT_GT(true_outliers, 0.8 * e.joint.rejected.size());
  EXPECT_LT(e.joint_error.norm(), e.two_step_error.norm());
}

TEST(Joint, UndeterminedParametersAreNamed) {
  // Six static poses: 18 constraints for 22 parameters.
  const Simulation sim = Simulate(Sim().StaticPoses(6).NoiseFree());
  JointOptions joint;
  joint.loss = LossType::kNone;
  joint.mag_noise = joint.acc_noise = 0.01;
  StatusOr<JointResult> result =
      CalibrateJoint(sim.mag, sim.acc, sim.truth, joint);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(result.status().message().find("cannot determine"),
            std::string::npos)
      << result.status().message();
  EXPECT_NE(result.status().message().find("mag."), std::string::npos)
      << result.status().message();
}

}  // namespace
}  // namespace fieldcal
