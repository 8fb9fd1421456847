// Helpers the tests share: simulation options in one expression, the
// two-step options for a simulation, perturbed starting points, NEES,
// chi-square quantiles, stacked Jacobians, temporary directories and the
// pipeline on a simulation.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <ceres/cost_function.h>
#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal::testing {

/// 99.9 % quantiles of chi-square (16 and 22 degrees of freedom): what a
/// single run's NEES stays below when the covariance is right.
constexpr double kChiSquare16Quantile999 = 39.25;
constexpr double kChiSquare22Quantile999 = 48.27;

/// Simulate's defaults with the named changes, set in one expression:
/// `Simulate(Sim().Samples(500).Seed(21).Outliers(0.10, 0.05))`.
struct Sim : SimulationOptions {
  Sim& Samples(int n) { return Set(&Sim::samples, n); }
  Sim& Seed(uint64_t s) { return Set(&Sim::seed, s); }
  Sim& Noise(double mag, double acc) {
    return Set(&Sim::mag_noise, mag).Set(&Sim::acc_noise, acc);
  }
  Sim& NoiseFree() { return Noise(0.0, 0.0); }
  Sim& TiltLimit(double deg) { return Set(&Sim::tilt_limit_deg, deg); }
  Sim& Angle(double deg) { return Set(&Sim::angle_deg, deg); }
  Sim& StaticPoses(int n) { return Set(&Sim::static_poses, n); }
  /// Magnetometer samples disturbed, accelerometer samples in motion.
  Sim& Outliers(double disturbed, double moving) {
    return Set(&Sim::disturbance_fraction, disturbed)
        .Set(&Sim::motion_fraction, moving);
  }
  Sim& RandomTruth() { return Set(&Sim::random_truth, true); }

 private:
  template <typename T, typename V>
  Sim& Set(T SimulationOptions::*field, V value) {
    this->*field = value;
    return *this;
  }
};

/// A hand-held trajectory of `samples` pairs (attitudes that change slowly
/// from sample to sample) without linear acceleration, its accelerometer
/// readings carrying an extra AR(1) error per axis: `rho` from sample to
/// sample, `sigma` stationary. Consecutive gravity residuals then move
/// together, about (1 + rho) / (1 - rho) of them as one.
Simulation HandheldWithCorrelatedAccError(uint64_t seed, int samples,
                                          double rho, double sigma);

/// `raw` (magnetometer readings of `truth`) with the field's direction
/// turned by `degrees` about (1, 1, 0) in its first `count` readings, the
/// norm kept: a disturbance the magnetometer's own norm cannot see.
void TurnFieldDirection(const SensorCalibration& truth, double degrees,
                        int count, Samples3* raw);

/// The two-step options with the truth's norms, the result in `gauge`.
TwoStepOptions TwoStepFor(const Calibration& truth,
                          Gauge gauge = Gauge::kMagUpper);
TwoStepOptions TwoStepFor(const Simulation& sim,
                          Gauge gauge = Gauge::kMagUpper);

/// The two-step calibration of a simulation (TwoStepFor's options).
StatusOr<Calibration> TwoStep(const Simulation& sim);

/// The two-step calibration of `sim` and the joint estimate started from it
/// with `loss`; either failing is a fatal test failure (call it within
/// ASSERT_NO_FATAL_FAILURE).
void TwoStepAndJoint(const Simulation& sim, LossType loss,
                     Calibration* two_step, JointResult* joint);

/// `calibration` with every free parameter (in its own gauge and models)
/// moved by `size` times a seeded standard normal draw.
Calibration Perturbed(const Calibration& calibration, double size,
                      uint64_t seed);

/// e^T C^-1 e: the normalised estimation error squared.
double Nees(const Eigen::VectorXd& error, const Uncertainty& uncertainty);

/// The residuals of `cost` at x and its Jacobian over all parameter blocks
/// side by side (`sizes`: the blocks' sizes); a failed evaluation is a test
/// failure.
Eigen::MatrixXd StackedJacobian(const ceres::CostFunction& cost,
                                const std::vector<double*>& x,
                                const std::vector<int>& sizes,
                                Eigen::VectorXd* residuals);

/// A new empty directory prefix.XXXXXX under the system's temporary one
/// (CHECK that it could be made); the caller removes it.
std::filesystem::path MakeTempDir(const std::string& prefix);

/// The pipeline with its defaults on a recording of norms 1 (a simulation's).
StatusOr<CalibrationResult> CalibrateUnitNorms(const Recording& recording);

}  // namespace fieldcal::testing
