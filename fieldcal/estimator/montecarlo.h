// Monte Carlo accuracy of the estimators against the Cramer-Rao bound
// (docs/DESIGN.md §5): M seeded simulations of a scenario; for each, every method
// is run, its error is taken against the truth in one gauge, and the bound is
// computed for that run's true attitudes. The summary per method is
//
//   total RMSE / RMSE at the bound = sqrt(mean_runs |e|^2) /
//                                     sqrt(mean_runs trace(C_bound))
//
// (the 22 parameters summed, so mixed units weigh as they are: use it on
// data in the seed paper's units), the same per parameter, the bias, the
// NEES per degree of freedom of the method's own covariance, the TRIAD
// attitude error with the estimate on noise-free readings, and the time.
//
// Runs execute in parallel, each with its own seed (seed + run index) and a
// single-threaded solver, and are summed in run order: the results do not
// depend on the number of threads.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

/// A named simulation setting.
struct Scenario {
  std::string name;         ///< e.g. "seed_paper"
  std::string description;  ///< one line
  SimulationOptions simulation;
  /// MethodOptions::calibrate_defaults and with_gyro for this scenario.
  bool calibrate_defaults = false;
  bool with_gyro = false;
};

/// The presets: seed_paper, tilt45, tilt20, noise05, noise10, outliers,
/// equator, raw_units, static_poses, static_poses_scale20, survey,
/// handheld, handheld_gyro.
const std::vector<Scenario>& Scenarios();
/// The preset called `name`; InvalidInput listing the names otherwise.
StatusOr<Scenario> FindScenario(const std::string& name);


struct MethodOptions {
  Gauge gauge = Gauge::kMagUpper;    ///< estimates and errors in this gauge
  LossType loss = LossType::kHuber;  ///< joint and ml
  double loss_scale = 3.0;           ///< in sigmas
  /// true: joint and ml are given the simulated noise levels; false: they
  /// estimate them, as a user would.
  bool known_noise = false;
  /// RefinementOptions::correct_bias of joint and ml (false: the
  /// uncorrected estimators, for comparison).
  bool correct_bias = true;
  /// Whether joint and ml compute their covariance (needed for the NEES).
  bool compute_covariance = true;
  /// true: the still-sample selection, the clipping check and the robust
  /// start run as `calibrate` runs them by default; false: every simulated
  /// sample is fitted, with no robust start (only poses held still give the
  /// selection anything to find).
  bool calibrate_defaults = false;
  /// A hand-held simulation's gyroscope readings reach the still test.
  bool with_gyro = false;
  /// CalibrationOptions::gyro_model of method gyro.
  SensorModel gyro_model = SensorModel::kBias;
  int num_threads = 1;  ///< the joint's solver threads within one estimate
};

/// One method's result on one data set.
struct Estimate {
  Status status;            ///< not ok: the method failed, the rest unset
  /// In MethodOptions::gauge, or in the gauge the pipeline chose
  /// (acc_upper for a decoupled accelerometer, a frame gauge where the model
  /// choice took over); `uncertainty` is in the same.
  Calibration calibration;
  Uncertainty uncertainty;  ///< empty names without a covariance
  /// The names it gives no sigma for, as calibrate reports it
  /// (CalibrationResult::NamesWithoutSigma): the diagnosis finds errors the
  /// covariance omits.
  std::vector<std::string> without_sigma;
  /// Wall time including the methods it starts from (joint: two-step +
  /// joint; ml: two-step + joint + ml).
  double seconds = 0.0;
  /// The same as CPU time of the calling thread: robust to a loaded
  /// machine, but without the solver's own threads when num_threads > 1.
  double cpu_seconds = 0.0;
};

/// Runs `methods` on the simulation's readings through Calibrate(): the
/// chain two_step -> joint -> ml once, to the deepest method asked (a failed
/// method is re-run one short of it, so those before it still count), and
/// each baseline on its own. Results in the order of `methods`.
std::vector<Estimate> RunMethods(const Simulation& simulation,
                                 const std::vector<Method>& methods,
                                 const MethodOptions& options);

/// The estimate's error against `truth`, error^T C^-1 error per parameter,
/// in the estimate's own gauge and parameters, where its covariance is (a
/// decoupled accelerometer's estimate is in acc_upper; where the full models
/// fail, the model choice's holds some parameters): the truth is seen
/// through the same gauge and models. NaN without a covariance, or where
/// the truth has no place in that gauge (a frame gauge other than a
/// symmetric magnetometer's).
/// With `left_out`, over the other parameters (the covariance's marginal);
/// NaN when none is left.
double NeesPerDof(const Calibration& estimate, const Calibration& truth,
                  const Uncertainty& uncertainty,
                  const std::vector<std::string>& left_out = {});

/// RMS over the simulation's true attitudes of the angle (degrees) between
/// the TRIAD attitude from `calibration` applied to noise-free readings and
/// the true attitude, both in the frame of the truth's gauge.
double TriadAttitudeErrorDeg(const Calibration& calibration,
                             const Simulation& simulation);

struct MonteCarloOptions {
  SimulationOptions simulation;  ///< the seed is replaced per run
  int runs = 100;
  uint64_t seed = 1;  ///< run r simulates with seed + r
  std::vector<Method> methods = {Method::kTwoStep, Method::kJoint};
  MethodOptions method;
  bool compute_bound = true;
  int num_threads = 1;  ///< runs in parallel
  /// Called, serialised, after each run with the number of runs done.
  std::function<void(int done, int total)> progress;
};

struct MethodRun {
  Estimate estimate;
  Eigen::VectorXd error;  ///< ParameterError, in the options' gauge
  /// error^T C^-1 error per parameter, in the estimate's own gauge and
  /// parameters (those of its covariance); NaN without a covariance or
  /// where the truth has no place in them.
  double nees_per_dof = NAN;
  /// The same over the parameters whose sigma calibrate reports (the
  /// estimate's without_sigma left out): the promise it makes.
  double reported_nees_per_dof = NAN;
  double attitude_error_deg = 0.0;  ///< TriadAttitudeErrorDeg
};

struct RunRecord {
  uint64_t seed = 0;
  Calibration truth;  ///< in the options' gauge
  Status bound_status;
  /// The bound's variances (diagonal) and trace; empty when not computed
  /// or failed.
  Eigen::VectorXd bound_variance;
  double bound_seconds = 0.0;
  std::vector<MethodRun> methods;  ///< in the order of options.methods
};

struct ParameterSummary {
  std::string name;
  double rmse = 0.0;
  double bound = 0.0;  ///< sqrt(mean bound variance); NaN without the bound
  double bias = 0.0;   ///< mean error
};

struct MethodSummary {
  Method method = Method::kJoint;
  int runs_ok = 0;   ///< runs the method (and the bound, if asked) succeeded
  int failures = 0;  ///< runs the method failed
  /// A few distinct failure messages, for the report.
  std::vector<std::string> failure_messages;
  double total_rmse = 0.0;
  double total_bound = 0.0;  ///< sqrt(mean trace); NaN without the bound
  double total_ratio = 0.0;  ///< total_rmse / total_bound
  /// Mean and largest over the parameters of rmse / bound.
  double mean_parameter_ratio = 0.0;
  double max_parameter_ratio = 0.0;
  /// Mean NEES per dof over runs; NaN when the method has no covariance.
  double nees_per_dof = 0.0;
  /// Median NEES per dof (0.970 for a consistent covariance: the median of
  /// chi-square(22) / 22); far below the mean when a few runs, where the
  /// first-order covariance fails, dominate it.
  double nees_median_per_dof = 0.0;
  /// Mean and median of MethodRun::reported_nees_per_dof, and the runs in
  /// which calibrate withholds some sigma.
  double reported_nees_per_dof = NAN;
  double reported_nees_median_per_dof = NAN;
  int runs_withholding_sigma = 0;
  double attitude_error_deg = 0.0;   ///< mean over runs of the per-run RMS
  double seconds_per_run = 0.0;      ///< wall
  double cpu_seconds_per_run = 0.0;  ///< CPU of the run's thread
  std::vector<ParameterSummary> parameters;
};

struct MonteCarloResult {
  std::vector<std::string> names;  ///< the free parameters, in the gauge
  std::vector<RunRecord> runs;
  std::vector<MethodSummary> methods;  ///< in the order of options.methods
  int bound_failures = 0;
  std::string bound_failure_message;  ///< the first run's, if any failed
  double bound_seconds_per_run = 0.0;
  double wall_seconds = 0.0;
};

/// InvalidInput for a bad option (no runs, no methods, too few samples);
/// failures of single runs are counted, not returned.
StatusOr<MonteCarloResult> RunMonteCarlo(const MonteCarloOptions& options);

/// The summary of one method (index into options.methods) over `runs`.
MethodSummary Summarize(const std::vector<RunRecord>& runs, int method_index,
                        Method method, const std::vector<std::string>& names);

}  // namespace fieldcal
