// The Monte Carlo harness: presets, the comparison in one gauge, the TRIAD
// attitude error, determinism over thread counts, sane numbers against the
// Cramer-Rao bound; and the crlb subcommand against the library's bound.
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/parallel.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

namespace fs = std::filesystem;

constexpr double kNoiseFreeTolerance = 1e-9;
// Sane ranges for 20 runs at N = 300: the Monte Carlo RMSE has a relative
// spread of several percent, the estimators are within 10-40 % of the bound.
constexpr double kLowestRatio = 0.7;
constexpr double kJointHighestRatio = 1.4;
constexpr double kTwoStepHighestRatio = 3.0;
constexpr double kLowestNeesPerDof = 0.6;
constexpr double kHighestNeesPerDof = 1.6;

MonteCarloOptions Tiny(int runs, int samples) {
  MonteCarloOptions options;
  options.simulation = FindScenario("seed_paper")->simulation;
  options.simulation.samples = samples;
  options.runs = runs;
  options.seed = 7;
  options.methods = {Method::kTwoStep, Method::kJoint};
  return options;
}

TEST(Scenarios, EveryPresetIsFoundAndSimulates) {
  std::set<std::string> names;
  for (const Scenario& s : Scenarios()) {
    names.insert(s.name);
    StatusOr<Scenario> found = FindScenario(s.name);
    ASSERT_TRUE(found.ok()) << s.name;
    SimulationOptions options = found->simulation;
    options.samples = 50;
    const Simulation sim = Simulate(options);
    EXPECT_TRUE(sim.mag.allFinite() && sim.acc.allFinite()) << s.name;
  }
  for (const char* name :
       {"seed_paper", "tilt45", "tilt20", "noise05", "noise10", "outliers",
        "equator", "raw_units", "static_poses"}) {
    EXPECT_EQ(names.count(name), 1u) << name;
  }
  const StatusOr<Scenario> unknown = FindScenario("moon");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(unknown.status().message().find("tilt45"), std::string::npos)
      << unknown.status().message();
}

TEST(Scenarios, RawUnitsHasTheAskedHardIron) {
  SimulationOptions options = FindScenario("raw_units")->simulation;
  EXPECT_NEAR(Simulate(options).truth.mag.b.norm(), 40.0, kNoiseFreeTolerance);
}

// A hand-held recording is one rotation: consecutive pairs' attitudes differ
// by what the gyroscope (less its bias; in the accelerometer's frame)
// integrates to between them; still
// pairs read gravity alone, moving ones gravity and linear acceleration.
TEST(HandheldSimulation, FollowsOneRotationThatTheGyroscopeMeasures) {
  SimulationOptions options = FindScenario("handheld")->simulation;
  options.mag_noise = options.acc_noise = 0.0;
  options.gyro_noise = options.gyro_bias = 0.0;  // the bias still walks
  options.seed = 5;
  const Simulation sim = Simulate(options);
  const int n = options.samples;
  ASSERT_EQ(sim.inertial.acc.cols(), kHandheldInertialPerMag * n);
  ASSERT_EQ(sim.inertial.gyro.cols(), kHandheldInertialPerMag * n);
  ASSERT_EQ(sim.time.size(), n);
  const double dt = 1 / (kHandheldMagRateHz * kHandheldInertialPerMag);
  // The gyroscope reads in the accelerometer's frame, the attitudes are in
  // the truth's.
  const Eigen::Matrix3d from_acc =
      GaugeRotation(sim.truth, Gauge::kAccUpper).transpose();
  double worst_angle = 0, moving_force = 0, moving_rate = 0;
  int still = 0;
  for (int i = 0; i + 1 < n; ++i) {
    EXPECT_NEAR(sim.time[i], i / kHandheldMagRateHz, 1e-12);
    Eigen::Quaterniond q = sim.attitude[i];
    for (int k = 0; k < kHandheldInertialPerMag; ++k) {
      const Eigen::Vector3d w =
          from_acc * sim.inertial.gyro.col(i * kHandheldInertialPerMag + k);
      if (w.norm() > 0) {
        q = q * Eigen::AngleAxisd(w.norm() * dt, w.normalized());
      }
    }
    worst_angle = std::max(worst_angle, q.angularDistance(sim.attitude[i + 1]));
    const Eigen::Vector3d force = sim.attitude[i] *
                                  sim.truth.acc.Apply(Eigen::Vector3d(sim.acc.col(i))) -
                                  WorldGravity(sim.truth);
    if (sim.still[i]) {
      ++still;
      EXPECT_LT(force.norm(), kNoiseFreeTolerance) << "pair " << i;
    } else {
      moving_force += force.squaredNorm() / 3;
      moving_rate += sim.inertial.gyro.col(i * kHandheldInertialPerMag)
                         .squaredNorm();
    }
  }
  // The bias walks by 1e-4 rad/s per root second: 1e-5 rad over a pair.
  EXPECT_LT(worst_angle, 1e-4);
  EXPECT_GT(still, 0.08 * n);
  EXPECT_LT(still, 0.2 * n);
  // While moving: linear acceleration near 0.06 G per axis and a rate near
  // 0.87 rad/s RMS, lower as the motions rise and fall.
  EXPECT_GT(std::sqrt(moving_force / (n - still)), 0.03);
  EXPECT_LT(std::sqrt(moving_force / (n - still)), 0.08);
  EXPECT_GT(std::sqrt(moving_rate / (n - still)), 0.4);
  EXPECT_LT(std::sqrt(moving_rate / (n - still)), 1.2);
}

// The joint's row is the estimate `calibrate --method joint` gives, the
// same whether the ML is asked for too: with the field's direction turned
// by 4 deg over a third of the static poses the accelerometer is decoupled
// (the estimate then in acc_upper; diagnosis_test's Decoupling), which a
// chain going on to the ML does not do. The two-step's row is likewise its
// own (where the full joint fails, the model choice's fallback changes the
// chain's start: `handheld_gyro` seed 7, too slow to run here).
TEST(RunMethods, JointIsTheJointsOwnChainWithTheMlOrWithout) {
  Simulation sim =
      Simulate(testing::Sim().Samples(1500).StaticPoses(30).Seed(5));
  testing::TurnFieldDirection(sim.truth.mag, 4.0, sim.mag.cols() / 3, &sim.mag);
  MethodOptions method;
  method.calibrate_defaults = true;
  const std::vector<Estimate> alone = RunMethods(sim, {Method::kJoint}, method);
  const std::vector<Estimate> with_ml =
      RunMethods(sim, {Method::kJoint, Method::kMl, Method::kTwoStep}, method);
  const std::vector<Estimate> two_step =
      RunMethods(sim, {Method::kTwoStep}, method);
  EXPECT_EQ(ParameterError(with_ml[2].calibration, two_step[0].calibration,
                           Gauge::kMagUpper)
                .norm(),
            0.0);
  ASSERT_TRUE(alone[0].status.ok()) << alone[0].status.message();
  ASSERT_TRUE(with_ml[0].status.ok()) << with_ml[0].status.message();
  EXPECT_EQ(alone[0].calibration.gauge, Gauge::kAccUpper);  // decoupled
  EXPECT_EQ(with_ml[0].calibration.gauge, Gauge::kAccUpper);
  // As calibrate reports it: no sigma for the magnetometer refitted with
  // the dot products, nor for the rotation between the sensors.
  for (const std::string name : {"mag.b0", "angle_rad"}) {
    EXPECT_EQ(std::count(alone[0].without_sigma.begin(),
                         alone[0].without_sigma.end(), name), 1) << name;
  }
  EXPECT_EQ(ParameterError(with_ml[0].calibration, alone[0].calibration,
                           Gauge::kMagUpper)
                .norm(),
            0.0);
}

// An estimate's NEES is taken in its own gauge and parameters: a decoupled
// accelerometer's estimate is in acc_upper, and the model choice's, where the
// full models fail, in the magnetometer's frame with fewer parameters (the
// Monte Carlo's NEES used to set a 14-parameter covariance against the 22
// errors of the options' gauge). Each case: the truth seen through the
// estimate's gauge and models, its accelerometer bias off by d, covariance
// s^2 I, so the NEES per parameter is |d|^2 / (s^2 k).
TEST(NeesPerDof, IsTakenInTheEstimatesGaugeAndParameters) {
  const Calibration truth = Simulate(SimulationOptions()).truth;
  const Eigen::Vector3d d(0.003, -0.004, 0.0);
  constexpr double kSigma = 0.01;
  Calibration decoupled = ToGauge(truth, Gauge::kAccUpper);
  Calibration chosen = ToGauge(truth, Gauge::kMagSymmetric);
  chosen.gauge = Gauge::kMagFrame;
  chosen.mag_model = SensorModel::kSymmetric;
  chosen.acc_model = SensorModel::kSphere;
  chosen.acc.K = chosen.acc.K.trace() / 3.0 * Eigen::Matrix3d::Identity();
  for (Calibration* estimate : {&decoupled, &chosen}) {
    estimate->acc.b += d;
    Uncertainty u;
    u.names = CalibrationBlocks::FromCalibration(*estimate).Names();
    const int k = static_cast<int>(u.names.size());
    u.covariance = kSigma * kSigma * Eigen::MatrixXd::Identity(k, k);
    EXPECT_NEAR(NeesPerDof(*estimate, truth, u),
                d.squaredNorm() / (kSigma * kSigma * k), 1e-9)
        << GaugeName(estimate->gauge) << ", " << k << " parameters";
  }
  EXPECT_EQ(CalibrationBlocks::FromCalibration(chosen).Names().size(), 14u);
  // Over the sigmas reported: the marginal of the others.
  Uncertainty u22;
  u22.names = CalibrationBlocks::FromCalibration(decoupled).Names();
  u22.covariance = kSigma * kSigma * Eigen::MatrixXd::Identity(22, 22);
  EXPECT_EQ(NeesPerDof(decoupled, truth, u22, {"acc.b0", "acc.b1"}), 0.0);
  EXPECT_NEAR(NeesPerDof(decoupled, truth, u22, {"acc.b1"}),
              d[0] * d[0] / (kSigma * kSigma * 21), 1e-9);
  EXPECT_TRUE(std::isnan(NeesPerDof(decoupled, truth, u22, u22.names)));
  // A diagonal magnetometer's frame: the truth's soft iron has no place in it.
  chosen.mag_model = SensorModel::kDiagonal;
  Uncertainty u;
  u.names = CalibrationBlocks::FromCalibration(chosen).Names();
  u.covariance = Eigen::MatrixXd::Identity(u.names.size(), u.names.size());
  EXPECT_TRUE(std::isnan(NeesPerDof(chosen, truth, u)));
}

TEST(Methods, NamesRoundTrip) {
  for (Method m : {Method::kNone, Method::kSeparate, Method::kTwoStep,
                   Method::kJoint, Method::kMl}) {
    Method parsed;
    ASSERT_TRUE(ParseMethod(MethodName(m), &parsed)) << MethodName(m);
    EXPECT_EQ(parsed, m);
  }
  Method parsed;
  EXPECT_FALSE(ParseMethod("best", &parsed));
}

TEST(ParameterError, IsZeroForTheTruthInAnotherGauge) {
  const Calibration truth = Simulate(SimulationOptions()).truth;
  for (Gauge gauge :
       {Gauge::kMagUpper, Gauge::kAccUpper, Gauge::kMagSymmetric}) {
    const Eigen::VectorXd e =
        ParameterError(ToGauge(truth, Gauge::kAccUpper), truth, gauge);
    EXPECT_EQ(e.size(), 22);
    EXPECT_LT(e.lpNorm<Eigen::Infinity>(), kNoiseFreeTolerance)
        << GaugeName(gauge);
  }
}

TEST(TriadAttitudeError, ZeroWithTheTruthInAnyGaugeAndLargeWithout) {
  SimulationOptions options;
  options.samples = 50;
  const Simulation sim = Simulate(options);
  for (Gauge gauge :
       {Gauge::kMagUpper, Gauge::kAccUpper, Gauge::kMagSymmetric}) {
    EXPECT_LT(TriadAttitudeErrorDeg(ToGauge(sim.truth, gauge), sim),
              kNoiseFreeTolerance)
        << GaugeName(gauge);
  }
  Calibration uncalibrated = sim.truth;
  uncalibrated.mag = uncalibrated.acc = SensorCalibration();
  EXPECT_GT(TriadAttitudeErrorDeg(uncalibrated, sim), 1.0);
}

TEST(ParallelFor, RunsEachIndexOnce) {
  std::vector<int> hits(101, 0);
  int last_done = 0;
  ParallelFor(
      static_cast<int>(hits.size()), 3, [&](int i) { ++hits[i]; },
      [&](int done) { last_done = done; });
  for (int h : hits) EXPECT_EQ(h, 1);
  EXPECT_EQ(last_done, 101);
}

TEST(RunMonteCarlo, RefusesBadOptions) {
  MonteCarloOptions options = Tiny(0, 100);
  EXPECT_EQ(RunMonteCarlo(options).status().code(), StatusCode::kInvalidInput);
  options = Tiny(2, 5);
  EXPECT_EQ(RunMonteCarlo(options).status().code(), StatusCode::kInvalidInput);
  options = Tiny(2, 100);
  options.methods.clear();
  EXPECT_EQ(RunMonteCarlo(options).status().code(), StatusCode::kInvalidInput);
}

TEST(RunMonteCarlo, TinyScenarioGivesFiniteSaneNumbers) {
  MonteCarloOptions options = Tiny(4, 80);
  options.methods = {Method::kNone, Method::kSeparate, Method::kTwoStep,
                     Method::kJoint, Method::kMl};
  const StatusOr<MonteCarloResult> result = RunMonteCarlo(options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->bound_failures, 0) << result->bound_failure_message;
  ASSERT_EQ(result->methods.size(), options.methods.size());
  ASSERT_EQ(result->names.size(), 22u);
  for (const MethodSummary& s : result->methods) {
    const std::string name = MethodName(s.method);
    EXPECT_EQ(s.runs_ok, 4)
        << name << ": "
        << (s.failure_messages.empty() ? "" : s.failure_messages[0]);
    EXPECT_TRUE(std::isfinite(s.total_rmse) && s.total_rmse > 0) << name;
    EXPECT_TRUE(std::isfinite(s.total_ratio) && s.total_ratio > 0) << name;
    EXPECT_TRUE(std::isfinite(s.attitude_error_deg)) << name;
    EXPECT_GT(s.seconds_per_run, 0.0) << name;
    ASSERT_EQ(s.parameters.size(), 22u) << name;
    for (const ParameterSummary& p : s.parameters) {
      EXPECT_TRUE(std::isfinite(p.rmse) && std::isfinite(p.bias) && p.bound > 0)
          << name << " " << p.name;
    }
  }
  // Only the estimators with a covariance have a NEES.
  EXPECT_TRUE(std::isnan(result->methods[2].nees_per_dof));
  EXPECT_TRUE(std::isfinite(result->methods[3].nees_per_dof));
  EXPECT_TRUE(std::isfinite(result->methods[4].nees_per_dof));
  // No calibration and separate fits are far worse than the joint one.
  EXPECT_GT(result->methods[0].attitude_error_deg,
            10 * result->methods[3].attitude_error_deg);
  EXPECT_GT(result->methods[1].total_ratio, 2 * result->methods[3].total_ratio);
}

TEST(RunMonteCarlo, SameResultsOnOneAndTwoThreads) {
  MonteCarloOptions options = Tiny(6, 60);
  const StatusOr<MonteCarloResult> one = RunMonteCarlo(options);
  options.num_threads = 2;
  const StatusOr<MonteCarloResult> two = RunMonteCarlo(options);
  ASSERT_TRUE(one.ok() && two.ok());
  for (size_t m = 0; m < options.methods.size(); ++m) {
    EXPECT_EQ(one->methods[m].total_rmse, two->methods[m].total_rmse);
    EXPECT_EQ(one->methods[m].total_bound, two->methods[m].total_bound);
    // NaN for the two-step, which has no covariance.
    EXPECT_EQ(std::isnan(one->methods[m].nees_per_dof),
              std::isnan(two->methods[m].nees_per_dof));
    if (!std::isnan(one->methods[m].nees_per_dof)) {
      EXPECT_EQ(one->methods[m].nees_per_dof, two->methods[m].nees_per_dof);
    }
    for (int r = 0; r < options.runs; ++r) {
      EXPECT_EQ(one->runs[r].methods[m].error, two->runs[r].methods[m].error)
          << "run " << r;
    }
  }
}

TEST(RunMonteCarlo, JointNearTheBoundAtSeedPaperSize) {
  MonteCarloOptions options = Tiny(20, 300);
  options.num_threads = 2;
  const StatusOr<MonteCarloResult> result = RunMonteCarlo(options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const MethodSummary& two_step = result->methods[0];
  const MethodSummary& joint = result->methods[1];
  ASSERT_EQ(joint.runs_ok, 20);
  EXPECT_GT(joint.total_ratio, kLowestRatio);
  EXPECT_LT(joint.total_ratio, kJointHighestRatio);
  EXPECT_GT(two_step.total_ratio, kLowestRatio);
  EXPECT_LT(two_step.total_ratio, kTwoStepHighestRatio);
  EXPECT_GT(joint.nees_per_dof, kLowestNeesPerDof);
  EXPECT_LT(joint.nees_per_dof, kHighestNeesPerDof);
}

// --- the crlb subcommand ---

class CrlbCliTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::MakeTempDir("crlb_test"); }
  void TearDown() override { fs::remove_all(dir_); }

  // Runs fieldcal with `args`; returns its exit code.
  int Fieldcal(const std::string& args) {
    const std::string command = std::string(FIELDCAL_BINARY) + " " + args +
                                " >" + (dir_ / "stdout").string() + " 2>" +
                                (dir_ / "stderr").string();
    const int status = std::system(command.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }
  nlohmann::json Json(const std::string& name) const {
    std::ifstream in(Path(name));
    return nlohmann::json::parse(in);
  }
  std::string Stderr() const {
    std::ifstream in(Path("stderr"));
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }

  fs::path dir_;
};

// Relative agreement of the bound written through CSV (17 digits) with the
// library's.
constexpr double kCsvRoundTrip = 1e-6;

TEST_F(CrlbCliTest, AgreesWithTheLibraryAndScalesWithSigmaSquared) {
  ASSERT_EQ(Fieldcal("simulate --samples 200 --seed 3 --output " +
                     Path("sim.csv") + " --truth_output " + Path("truth.json")),
            0)
      << Stderr();
  ASSERT_EQ(Fieldcal("crlb --truth " + Path("truth.json") + " --input " +
                     Path("sim.csv") + " --output " + Path("bound.json")),
            0)
      << Stderr();
  const nlohmann::json bound = Json("bound.json");
  EXPECT_EQ(bound["attitudes"], "true");
  ASSERT_EQ(bound["names"].size(), 22u);
  ASSERT_EQ(bound["stddev"].size(), 22u);

  SimulationOptions options;
  options.samples = 200;
  options.seed = 3;
  const Simulation sim = Simulate(options);
  const StatusOr<Uncertainty> expected = CramerRaoBound(
      sim.truth, sim.attitude, sim.mag_noise, sim.acc_noise, Gauge::kMagUpper);
  ASSERT_TRUE(expected.ok()) << expected.status().message();
  for (int k = 0; k < 22; ++k) {
    EXPECT_NEAR(bound["stddev"][k].get<double>(), expected->Stddev()[k],
                kCsvRoundTrip * expected->Stddev()[k])
        << bound["names"][k];
  }
  EXPECT_NEAR(bound["total_stddev"].get<double>(),
              std::sqrt(expected->covariance.trace()),
              kCsvRoundTrip * std::sqrt(expected->covariance.trace()));

  // Twice the noise: four times the covariance, twice the stddev.
  ASSERT_EQ(Fieldcal("crlb --truth " + Path("truth.json") + " --input " +
                     Path("sim.csv") + " --output " + Path("bound2.json") +
                     " --mag_noise 0.02 --acc_noise 0.02"),
            0)
      << Stderr();
  EXPECT_NEAR(Json("bound2.json")["total_stddev"].get<double>(),
              2 * bound["total_stddev"].get<double>(),
              kCsvRoundTrip * bound["total_stddev"].get<double>());
}

TEST_F(CrlbCliTest, WithoutAttitudeColumnsUsesTriadAndSaysSo) {
  ASSERT_EQ(Fieldcal("simulate --samples 200 --output " + Path("sim.csv") +
                     " --truth_output " + Path("truth.json")),
            0)
      << Stderr();
  ASSERT_EQ(Fieldcal("crlb --truth " + Path("truth.json") + " --input " +
                     Path("sim.csv") + " --output " + Path("true.json")),
            0);
  // Keep t and the six readings only.
  std::ifstream in(Path("sim.csv"));
  std::ofstream out(Path("readings.csv"));
  for (std::string line; std::getline(in, line);) {
    std::stringstream fields(line);
    std::string field;
    for (int column = 0; column < 7 && std::getline(fields, field, ',');
         ++column) {
      out << (column ? "," : "") << field;
    }
    out << "\n";
  }
  out.close();
  ASSERT_EQ(Fieldcal("crlb --truth " + Path("truth.json") + " --input " +
                     Path("readings.csv") + " --output " + Path("triad.json")),
            0)
      << Stderr();
  const nlohmann::json triad = Json("triad.json");
  EXPECT_EQ(triad["attitudes"], "triad");
  // TRIAD attitudes are off by the noise (~0.5 deg): the bound barely moves.
  const double expected = Json("true.json")["total_stddev"].get<double>();
  EXPECT_NEAR(triad["total_stddev"].get<double>(), expected, 0.05 * expected);
}

TEST_F(CrlbCliTest, RefusesATruthWithoutNoise) {
  std::ofstream(Path("truth.json"))
      << R"({"magnetometer": {"K": [[1,0,0],[0,1,0],[0,0,1]], "b": [0,0,0]},
            "accelerometer": {"K": [[1,0,0],[0,1,0],[0,0,1]], "b": [0,0,0]},
            "field_norm": 1, "gravity_norm": 1, "angle_deg": 60})";
  ASSERT_EQ(Fieldcal("simulate --samples 50 --output " + Path("sim.csv")), 0);
  EXPECT_EQ(Fieldcal("crlb --truth " + Path("truth.json") + " --input " +
                     Path("sim.csv") + " --output " + Path("bound.json")),
            2);
  EXPECT_NE(Stderr().find("--mag_noise"), std::string::npos) << Stderr();
  EXPECT_FALSE(fs::exists(Path("bound.json")));
}

}  // namespace
}  // namespace fieldcal
