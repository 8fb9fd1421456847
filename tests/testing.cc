#include "tests/testing.h"

#include <stdlib.h>

#include <random>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <glog/logging.h>
#include <gtest/gtest.h>

#include "fieldcal/estimator/parameters.h"

namespace fieldcal::testing {

TwoStepOptions TwoStepFor(const Calibration& truth, Gauge gauge) {
  TwoStepOptions options;
  options.field_norm = truth.field_norm;
  options.gravity_norm = truth.gravity_norm;
  options.gauge = gauge;
  return options;
}

TwoStepOptions TwoStepFor(const Simulation& sim, Gauge gauge) {
  return TwoStepFor(sim.truth, gauge);
}

StatusOr<Calibration> TwoStep(const Simulation& sim) {
  return CalibrateTwoStep(sim.mag, sim.acc, TwoStepFor(sim));
}

void TwoStepAndJoint(const Simulation& sim, LossType loss,
                     Calibration* two_step, JointResult* joint) {
  StatusOr<Calibration> initial = TwoStep(sim);
  ASSERT_TRUE(initial.ok()) << initial.status().message();
  JointOptions options;
  options.loss = loss;
  StatusOr<JointResult> result =
      CalibrateJoint(sim.mag, sim.acc, *initial, options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  *two_step = *initial;
  *joint = *result;
}

Simulation HandheldWithCorrelatedAccError(uint64_t seed, int samples,
                                          double rho, double sigma) {
  SimulationOptions options;
  options.trajectory = Trajectory::kHandheld;
  options.samples = samples;
  options.linear_acceleration = 0.0;
  options.seed = seed;
  Simulation sim = Simulate(options);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::Vector3d error = Eigen::Vector3d::Zero();
  for (int i = 0; i < sim.acc.cols(); ++i) {
    const Eigen::Vector3d e(normal(rng), normal(rng), normal(rng));
    error = rho * error + std::sqrt(1 - rho * rho) * sigma * e;
    sim.acc.col(i) += error;
  }
  return sim;
}

void TurnFieldDirection(const SensorCalibration& truth, double degrees,
                        int count, Samples3* raw) {
  const Eigen::Matrix3d turn =
      Eigen::AngleAxisd(degrees * M_PI / 180.0,
                        Eigen::Vector3d(1, 1, 0).normalized())
          .toRotationMatrix();
  for (int i = 0; i < count; ++i) {
    raw->col(i) =
        truth.Invert(turn * truth.Apply(Eigen::Vector3d(raw->col(i))));
  }
}

Calibration Perturbed(const Calibration& calibration, double size,
                      uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
  Eigen::VectorXd x = blocks.Pack();
  for (int i = 0; i < x.size(); ++i) x[i] += size * normal(rng);
  blocks.Unpack(x);
  return blocks.ToCalibration(calibration);
}

double Nees(const Eigen::VectorXd& error, const Uncertainty& uncertainty) {
  return error.dot(uncertainty.covariance.ldlt().solve(error));
}

Eigen::MatrixXd StackedJacobian(const ceres::CostFunction& cost,
                                const std::vector<double*>& x,
                                const std::vector<int>& sizes,
                                Eigen::VectorXd* residuals) {
  using RowMajor =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int rows = cost.num_residuals();
  std::vector<RowMajor> jacobians;
  std::vector<double*> pointers;
  for (int size : sizes) jacobians.emplace_back(rows, size);
  for (auto& j : jacobians) pointers.push_back(j.data());
  residuals->resize(rows);
  EXPECT_TRUE(cost.Evaluate(x.data(), residuals->data(), pointers.data()));
  Eigen::MatrixXd J(rows, 0);
  for (const RowMajor& j : jacobians) {
    J.conservativeResize(Eigen::NoChange, J.cols() + j.cols());
    J.rightCols(j.cols()) = j;
  }
  return J;
}

std::filesystem::path MakeTempDir(const std::string& prefix) {
  std::string dir =
      (std::filesystem::temp_directory_path() / (prefix + ".XXXXXX")).string();
  CHECK_NE(mkdtemp(dir.data()), nullptr) << dir;
  return dir;
}

StatusOr<CalibrationResult> CalibrateUnitNorms(const Recording& recording) {
  CalibrationOptions options;
  options.two_step.field_norm = options.two_step.gravity_norm = 1.0;
  return Calibrate(recording, options);
}

}  // namespace fieldcal::testing
