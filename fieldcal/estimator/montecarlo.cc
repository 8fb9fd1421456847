#include "fieldcal/estimator/montecarlo.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <map>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/ml.h"
#include "fieldcal/estimator/parallel.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/timing.h"

namespace fieldcal {
namespace {

// Failure messages kept per method for the report.
constexpr int kFailureExamples = 3;

SimulationOptions SeedPaper() { return SimulationOptions(); }

Scenario Make(const std::string& name, const std::string& description,
              const std::function<void(SimulationOptions*)>& change,
              bool calibrate_defaults = false) {
  Scenario scenario{name, description, SeedPaper(), calibrate_defaults};
  change(&scenario.simulation);
  return scenario;
}

// A minute of hand-held motion at 50 Hz, 13 % held still, the still test
// as calibrate runs it by default, without the gyroscope.
Scenario Handheld() {
  return Make("handheld",
              "hand-held motion: one minute of smooth rotation (0.87 rad/s "
              "RMS) at 50 Hz, 13 % of it held still in holds of 0.5 s, "
              "linear acceleration 0.06 G per axis while moving; still "
              "samples selected as calibrate does by default",
              [](SimulationOptions* o) {
                o->trajectory = Trajectory::kHandheld;
                o->samples = 3000;
              },
              /*calibrate_defaults=*/true);
}

Scenario HandheldGyro() {
  Scenario s = Handheld();
  s.name = "handheld_gyro";
  s.description += "; the still test also sees the gyroscope (rate below "
                   "0.1 rad/s)";
  s.with_gyro = true;
  return s;
}

// handheld_gyro with a gyroscope whose scales are 1 % off and whose axes
// are 1 deg from the accelerometer's: what --gyro_model full is for.
Scenario HandheldGyroMatrix() {
  Scenario s = HandheldGyro();
  s.name = "handheld_gyro_matrix";
  s.description += "; the gyroscope's scales 1.01, 0.99, 1.005 and its axes "
                   "turned 1 deg (about (1, 1, 1)) from the accelerometer's";
  s.simulation.gyro_matrix =
      Eigen::AngleAxisd(M_PI / 180, Eigen::Vector3d::Ones().normalized())
          .toRotationMatrix() *
      Eigen::Vector3d(1.01, 0.99, 1.005).asDiagonal();
  return s;
}

bool InChain(Method method) {
  return method == Method::kTwoStep || method == Method::kJoint ||
         method == Method::kMl;
}

// What Calibrate() is asked for one simulated recording, as a user would:
// every sample used, the plain two-step start, full models.
CalibrationOptions PipelineOptions(const Simulation& simulation,
                                   const MethodOptions& options,
                                   const std::vector<Method>& methods) {
  CalibrationOptions o;
  o.two_step.field_norm = simulation.truth.field_norm;
  o.two_step.gravity_norm = simulation.truth.gravity_norm;
  o.two_step.gauge = options.gauge;
  if (!options.calibrate_defaults) {
    o.selection.select_static = false;
    o.selection.saturation_repeats = 0;
    o.robust.mode = RobustInit::kNever;
  }
  o.refinement.loss = options.loss;
  o.refinement.loss_scale = options.loss_scale;
  if (options.known_noise) {
    o.refinement.mag_noise = simulation.mag_noise;
    o.refinement.acc_noise = simulation.acc_noise;
  }
  o.refinement.correct_bias = options.correct_bias;
  o.refinement.num_threads = options.num_threads;
  o.refinement.compute_covariance = options.compute_covariance;
  o.gyro_model = options.gyro_model;
  o.covariance_of_every_stage =
      std::find(methods.begin(), methods.end(), Method::kJoint) !=
      methods.end();
  if (!simulation.group.empty()) {
    o.survey.pointing_axis = simulation.named_axis;
    o.survey.hold_out = false;
  }
  // The diagnosis decides which sigmas calibrate reports (the reported
  // NEES); it runs after the methods' timed stages.
  o.summarize = options.compute_covariance;
  return o;
}

// One method's estimate from a pipeline result that reached it; its times
// are those of every stage up to and including its own.
Estimate EstimateOf(const CalibrationResult& result, Method method) {
  Estimate estimate;
  const char* last = method == Method::kTwoStep ? "two_step" : MethodName(method);
  for (const StageTime& t : result.timings) {
    estimate.seconds += t.seconds;
    estimate.cpu_seconds += t.cpu_seconds;
    if (t.stage == last) break;
  }
  estimate.calibration = result.start;
  if (method == Method::kJoint) {
    estimate.calibration = result.joint->calibration;
    estimate.uncertainty = result.joint->uncertainty;
  } else if (method == Method::kMl) {
    estimate.calibration = result.ml->calibration;
    estimate.uncertainty = result.ml->uncertainty;
  } else if (method == Method::kGyro) {
    estimate.calibration = result.gyro->calibration;
    estimate.uncertainty = result.gyro->uncertainty;
  } else if (!InChain(method)) {
    estimate.calibration = result.calibration;
  }
  // The diagnosis, and so what calibrate withholds, is the chain's last
  // estimate's.
  if (method == Method::kMl || method == Method::kGyro ||
      (method == Method::kJoint && !result.ml)) {
    estimate.without_sigma = result.NamesWithoutSigma();
  }
  return estimate;
}

// The chain's estimates by method: run to `deepest`; where that fails, the
// failure is that method's and the chain is run again one method shorter.
std::map<Method, Estimate> RunChain(const Recording& recording,
                                    CalibrationOptions options, Method deepest) {
  std::map<Method, Estimate> out;
  for (Method m = deepest;; m = static_cast<Method>(static_cast<int>(m) - 1)) {
    options.method = m;
    StatusOr<CalibrationResult> result = Calibrate(recording, options);
    if (result.ok()) {
      for (Method done = Method::kTwoStep; done <= m;
           done = static_cast<Method>(static_cast<int>(done) + 1)) {
        out[done] = EstimateOf(*result, done);
      }
      return out;
    }
    out[m].status = result.status();
    if (m == Method::kTwoStep) return out;
  }
}

// The bound's variances for the simulation's true attitudes, in `gauge`:
// of the samples that are what the model says (an estimator that knew the
// outliers could do no better), of hand-held motion's accelerometer readings
// only those held still, and with the survey groups' constraint.
StatusOr<Eigen::VectorXd> BoundVariance(const Simulation& sim, Gauge gauge) {
  if (!sim.still.empty()) {
    StatusOr<Uncertainty> bound = CramerRaoBound(
        sim.truth, sim.attitude, sim.still, sim.mag_noise, sim.acc_noise, gauge);
    if (!bound.ok()) return bound.status();
    return Eigen::VectorXd(bound->covariance.diagonal());
  }
  if (!sim.group.empty()) {
    StatusOr<SurveyBound> bound =
        SurveyCramerRaoBound(sim.truth, sim.attitude, sim.group, sim.named_axis,
                             sim.pointing_tilt, sim.mag_noise, sim.acc_noise);
    if (!bound.ok()) return bound.status();
    return Eigen::VectorXd(bound->calibration.covariance.diagonal());
  }
  std::vector<Eigen::Quaterniond> inliers;
  for (size_t i = 0; i < sim.attitude.size(); ++i) {
    if (!sim.outlier[i]) inliers.push_back(sim.attitude[i]);
  }
  StatusOr<Uncertainty> bound =
      CramerRaoBound(sim.truth, inliers, sim.mag_noise, sim.acc_noise, gauge);
  if (!bound.ok()) return bound.status();
  return Eigen::VectorXd(bound->covariance.diagonal());
}

RunRecord RunOne(const MonteCarloOptions& options, int run) {
  const Gauge gauge = options.method.gauge;
  SimulationOptions simulation = options.simulation;
  simulation.seed = options.seed + static_cast<uint64_t>(run);
  const Simulation sim = Simulate(simulation);
  RunRecord record;
  record.seed = simulation.seed;
  record.truth = ToGauge(sim.truth, gauge);
  if (options.compute_bound) {
    const auto start = std::chrono::steady_clock::now();
    StatusOr<Eigen::VectorXd> variance = BoundVariance(sim, gauge);
    record.bound_seconds = Seconds(start);
    if (variance.ok()) {
      record.bound_variance = *variance;
    } else {
      record.bound_status = variance.status();
    }
  }
  std::vector<Estimate> estimates =
      RunMethods(sim, options.methods, options.method);
  for (Estimate& estimate : estimates) {
    MethodRun method_run;
    if (estimate.status.ok()) {
      method_run.error =
          ParameterError(estimate.calibration, sim.truth, gauge);
      method_run.nees_per_dof =
          NeesPerDof(estimate.calibration, sim.truth, estimate.uncertainty);
      method_run.reported_nees_per_dof =
          NeesPerDof(estimate.calibration, sim.truth, estimate.uncertainty,
                     estimate.without_sigma);
      method_run.attitude_error_deg =
          TriadAttitudeErrorDeg(estimate.calibration, sim);
    }
    // The covariance has given its NEES; 10^4 runs need not keep it.
    estimate.uncertainty = Uncertainty();
    method_run.estimate = std::move(estimate);
    record.methods.push_back(std::move(method_run));
  }
  return record;
}

}  // namespace

const std::vector<Scenario>& Scenarios() {
  static const std::vector<Scenario> kScenarios = {
      Make("seed_paper",
           "the seed paper's simulation: h = (0.8, 0, 0.6), g = (0, 0, 1), "
           "sigma 0.01, uniform attitudes",
           [](SimulationOptions*) {}),
      Make("tilt45", "attitudes within 45 degrees of level",
           [](SimulationOptions* o) { o->tilt_limit_deg = 45.0; }),
      Make("tilt20", "attitudes within 20 degrees of level",
           [](SimulationOptions* o) { o->tilt_limit_deg = 20.0; }),
      Make("noise05", "sigma 0.05 on both sensors",
           [](SimulationOptions* o) { o->mag_noise = o->acc_noise = 0.05; }),
      Make("noise10", "sigma 0.1 on both sensors",
           [](SimulationOptions* o) { o->mag_noise = o->acc_noise = 0.1; }),
      Make("outliers",
           "5 % magnetic disturbances and 5 % motion, 0.3 H or G each",
           [](SimulationOptions* o) {
             o->disturbance_fraction = 0.05;
             o->motion_fraction = 0.05;
           }),
      Make("equator", "field horizontal: theta = 90 deg, cos(theta) = 0",
           [](SimulationOptions* o) { o->angle_deg = 90.0; }),
      Make("raw_units",
           "uT and m/s^2: H = 48.5 uT with 40 uT hard iron, G = 9.80665, "
           "sigma 0.5 uT and 0.1 m/s^2",
           [](SimulationOptions* o) {
             o->field_norm = 48.5;
             o->gravity_norm = 9.80665;
             o->mag_bias_norm = 40.0;
             o->mag_noise = 0.5;
             o->acc_noise = 0.1;
           }),
      Make("static_poses", "30 static poses, 10 samples at each",
           [](SimulationOptions* o) { o->static_poses = 30; }),
      // The case the re-selection exists for: the raw norms of these poses
      // are 0.8-1.2 G, and calibrate's still test judges them.
      Make("static_poses_scale20",
           "30 static poses of 50 samples, accelerometer scales off by +20, "
           "-20 and +20 %, still samples selected as calibrate does by "
           "default",
           [](SimulationOptions* o) {
             o->samples = 1500;  // the still test's window is 11 samples
             o->static_poses = 30;
             o->acc_scale_error = Eigen::Vector3d(0.20, -0.20, 0.20);
           },
           /*calibrate_defaults=*/true),
      // Noise as the joint estimates it on data/sap6 without the groups
      // (0.09-0.16 % of the field, 0.26-0.52 % of gravity), a laser as far
      // off the accelerometer's axis as theirs (1.5-3.2 deg) and the dip of
      // Britain's field (67 deg).
      Make("survey",
           "a survey instrument's protocol: 8 free shots, then 2 groups of 8 "
           "shots rolled about the pointing axis (-x of the accelerometer, "
           "tilted 2.5 deg), sigma 0.0013 H and 0.0035 G, dip 67 deg; gauge "
           "acc_upper",
           [](SimulationOptions* o) {
             o->samples = 8;
             o->survey_groups = 2;
             o->pointing_tilt_deg = Eigen::Vector2d(0.5, -2.5);
             o->mag_noise = 0.0013;
             o->acc_noise = 0.0035;
             o->angle_deg = 157.0;
           }),
      Handheld(),
      HandheldGyro(),
      HandheldGyroMatrix(),
  };
  return kScenarios;
}

StatusOr<Scenario> FindScenario(const std::string& name) {
  std::string names;
  for (const Scenario& s : Scenarios()) {
    if (s.name == name) return s;
    names += (names.empty() ? "" : ", ") + s.name;
  }
  return InvalidInput("unknown scenario '" + name + "' (" + names + ")");
}

std::vector<Estimate> RunMethods(const Simulation& simulation,
                                 const std::vector<Method>& methods,
                                 const MethodOptions& options) {
  const Recording recording = RecordingOf(simulation, options.with_gyro);
  CalibrationOptions pipeline = PipelineOptions(simulation, options, methods);
  Method deepest = Method::kNone;
  for (Method m : methods) {
    if (InChain(m)) deepest = std::max(deepest, m);
  }
  std::map<Method, Estimate> chain;
  if (deepest != Method::kNone) chain = RunChain(recording, pipeline, deepest);
  // Each method's estimate is what `calibrate --method M` gives. A chain
  // that goes on differs before its end: the joint decouples the
  // accelerometer only as the last stage, and where the full joint fails,
  // the model choice that takes over replaces the two-step's start with its
  // chosen models'. So every method asked for short of the deepest runs its
  // own chain.
  for (Method m : methods) {
    if (InChain(m) && m < deepest) {
      chain[m] = RunChain(recording, pipeline, m).at(m);
    }
  }
  std::vector<Estimate> estimates;
  for (Method method : methods) {
    if (InChain(method)) {
      estimates.push_back(chain[method]);
      continue;
    }
    pipeline.method = method;
    StatusOr<CalibrationResult> result = Calibrate(recording, pipeline);
    estimates.push_back(result.ok() ? EstimateOf(*result, method) : Estimate());
    if (!result.ok()) estimates.back().status = result.status();
  }
  return estimates;
}

double NeesPerDof(const Calibration& estimate, const Calibration& truth,
                  const Uncertainty& uncertainty,
                  const std::vector<std::string>& left_out) {
  Gauge gauge = estimate.gauge;
  if (gauge == Gauge::kMagFrame && estimate.mag_model == SensorModel::kSymmetric)
    gauge = Gauge::kMagSymmetric;
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(estimate);
  if (gauge == Gauge::kMagFrame || gauge == Gauge::kAccFrame ||
      uncertainty.names.empty() || blocks.Names() != uncertainty.names) {
    return NAN;
  }
  Calibration truth_seen = ToGauge(truth, gauge);
  truth_seen.gauge = estimate.gauge;
  truth_seen.mag_model = estimate.mag_model;
  truth_seen.acc_model = estimate.acc_model;
  const Eigen::VectorXd error =
      blocks.Pack() - CalibrationBlocks::FromCalibration(truth_seen).Pack();
  const std::vector<int> kept = IndicesNotIn(uncertainty.names, left_out);
  if (kept.empty()) return NAN;
  const Eigen::VectorXd e = error(kept);
  return e.dot(uncertainty.covariance(kept, kept).ldlt().solve(e)) / e.size();
}

double TriadAttitudeErrorDeg(const Calibration& calibration,
                             const Simulation& simulation) {
  const Calibration& truth = simulation.truth;
  const int n = static_cast<int>(simulation.attitude.size());
  Samples3 mag(3, n), acc(3, n);
  const Eigen::Vector3d h_w = WorldField(truth);
  const Eigen::Vector3d g_w = WorldGravity(truth);
  for (int i = 0; i < n; ++i) {
    const Eigen::Quaterniond& q = simulation.attitude[i];
    mag.col(i) = truth.mag.Invert(q.conjugate() * h_w);
    acc.col(i) = truth.acc.Invert(q.conjugate() * g_w);
  }
  const std::vector<Eigen::Quaterniond> triad =
      TriadAttitudes(ToGauge(calibration, truth.gauge), mag, acc);
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    const double angle = triad[i].angularDistance(simulation.attitude[i]);
    sum += angle * angle;
  }
  return kRadToDeg * std::sqrt(sum / n);
}

namespace {

// NaN for no values.
void MeanAndMedian(const std::vector<double>& values, double* mean,
                   double* median) {
  *mean = *median = NAN;
  if (values.empty()) return;
  *mean = std::accumulate(values.begin(), values.end(), 0.0) / values.size();
  *median = Median(Eigen::Map<const Eigen::VectorXd>(
      values.data(), static_cast<Eigen::Index>(values.size())));
}

}  // namespace

MethodSummary Summarize(const std::vector<RunRecord>& runs, int method_index,
                        Method method, const std::vector<std::string>& names) {
  const int p = static_cast<int>(names.size());
  MethodSummary summary;
  summary.method = method;
  Eigen::VectorXd squared = Eigen::VectorXd::Zero(p);
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(p);
  Eigen::VectorXd variance = Eigen::VectorXd::Zero(p);
  bool bound = true;
  double seconds = 0.0, cpu_seconds = 0.0, attitude = 0.0;
  std::vector<double> nees, reported_nees;
  for (const RunRecord& run : runs) {
    const MethodRun& m = run.methods[method_index];
    if (!m.estimate.status.ok()) {
      ++summary.failures;
      const std::string& message = m.estimate.status.message();
      std::vector<std::string>& seen = summary.failure_messages;
      if (static_cast<int>(seen.size()) < kFailureExamples &&
          std::find(seen.begin(), seen.end(), message) == seen.end()) {
        seen.push_back(message);
      }
      continue;
    }
    if (!run.bound_status.ok()) continue;  // counted as a bound failure
    ++summary.runs_ok;
    squared += m.error.cwiseAbs2();
    sum += m.error;
    if (run.bound_variance.size() == p) {
      variance += run.bound_variance;
    } else {
      bound = false;
    }
    if (std::isfinite(m.nees_per_dof)) nees.push_back(m.nees_per_dof);
    if (std::isfinite(m.reported_nees_per_dof)) {
      reported_nees.push_back(m.reported_nees_per_dof);
    }
    summary.runs_withholding_sigma += !m.estimate.without_sigma.empty();
    seconds += m.estimate.seconds;
    cpu_seconds += m.estimate.cpu_seconds;
    attitude += m.attitude_error_deg;
  }
  const double n = summary.runs_ok;
  if (n == 0) {
    summary.total_rmse = summary.total_bound = summary.total_ratio = NAN;
    summary.mean_parameter_ratio = summary.max_parameter_ratio = NAN;
    summary.nees_per_dof = summary.nees_median_per_dof = NAN;
    summary.attitude_error_deg = NAN;
    summary.seconds_per_run = summary.cpu_seconds_per_run = NAN;
    return summary;
  }
  if (!bound) variance.setConstant(NAN);
  summary.total_rmse = std::sqrt(squared.sum() / n);
  summary.total_bound = std::sqrt(variance.sum() / n);
  summary.total_ratio = summary.total_rmse / summary.total_bound;
  const Eigen::VectorXd ratio =
      (squared.array() / variance.array()).sqrt().matrix();
  summary.mean_parameter_ratio = ratio.mean();
  summary.max_parameter_ratio = bound ? ratio.maxCoeff() : NAN;
  MeanAndMedian(nees, &summary.nees_per_dof, &summary.nees_median_per_dof);
  MeanAndMedian(reported_nees, &summary.reported_nees_per_dof,
                &summary.reported_nees_median_per_dof);
  summary.attitude_error_deg = attitude / n;
  summary.seconds_per_run = seconds / n;
  summary.cpu_seconds_per_run = cpu_seconds / n;
  for (int k = 0; k < p; ++k) {
    summary.parameters.push_back({names[k], std::sqrt(squared[k] / n),
                                  std::sqrt(variance[k] / n), sum[k] / n});
  }
  return summary;
}

StatusOr<MonteCarloResult> RunMonteCarlo(const MonteCarloOptions& options) {
  if (options.runs < 1) return InvalidInput("at least one run is needed");
  if (options.methods.empty()) return InvalidInput("no methods to run");
  if (options.simulation.survey_groups > 0 &&
      options.method.gauge != Gauge::kAccUpper) {
    return InvalidInput("survey shots are calibrated in the acc_upper gauge");
  }
  if (options.simulation.NumSamples() < kMinSamples) {
    return InvalidInput("at least " + std::to_string(kMinSamples) +
                        " samples per run are needed");
  }
  const auto start = std::chrono::steady_clock::now();
  MonteCarloResult result;
  Calibration like;
  like.gauge = options.method.gauge;
  result.names = CalibrationBlocks::FromCalibration(like).Names();
  result.runs.resize(options.runs);
  ParallelFor(
      options.runs, options.num_threads,
      [&](int r) { result.runs[r] = RunOne(options, r); },
      [&](int done) {
        if (options.progress) options.progress(done, options.runs);
      });
  for (const RunRecord& run : result.runs) {
    if (!run.bound_status.ok() && result.bound_failures++ == 0) {
      result.bound_failure_message = run.bound_status.message();
    }
    result.bound_seconds_per_run += run.bound_seconds / options.runs;
  }
  for (size_t m = 0; m < options.methods.size(); ++m) {
    result.methods.push_back(Summarize(result.runs, static_cast<int>(m),
                                       options.methods[m], result.names));
  }
  result.wall_seconds = Seconds(start);
  return result;
}

}  // namespace fieldcal
