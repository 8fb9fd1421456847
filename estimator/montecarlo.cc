#include "estimator/montecarlo.h"

#include <time.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <optional>

#include "estimator/bound.h"
#include "estimator/linear.h"
#include "estimator/ml.h"
#include "estimator/parallel.h"
#include "estimator/parameters.h"
#include "estimator/robust.h"
#include "estimator/timing.h"

namespace fieldcal {
namespace {

// Failure messages kept per method for the report.
constexpr int kFailureExamples = 3;

SimulationOptions SeedPaper() { return SimulationOptions(); }

Scenario Make(const std::string& name, const std::string& description,
              const std::function<void(SimulationOptions*)>& change) {
  Scenario scenario{name, description, SeedPaper()};
  change(&scenario.simulation);
  return scenario;
}

// CPU seconds used by the calling thread so far.
double ThreadCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

// Wall and thread CPU time since construction, added to an estimate.
class Stopwatch {
 public:
  Stopwatch()
      : wall_(std::chrono::steady_clock::now()), cpu_(ThreadCpuSeconds()) {}
  void AddTo(Estimate* estimate) const {
    estimate->seconds += Seconds(wall_);
    estimate->cpu_seconds += ThreadCpuSeconds() - cpu_;
  }

 private:
  const std::chrono::steady_clock::time_point wall_;
  const double cpu_;
};

// Mean over the samples of the angle between the two readings as they are
// (the angle a calibration without one would report).
double MeanAngle(const Samples3& v_m, const Samples3& v_a) {
  double sum = 0.0;
  for (int i = 0; i < v_m.cols(); ++i) {
    sum += AngleRad(v_m.col(i), v_a.col(i));
  }
  return sum / static_cast<double>(v_m.cols());
}

// The methods of one data set, each computed at most once, each starting
// from the one before it in two_step -> joint -> ml.
class MethodChain {
 public:
  MethodChain(const Simulation& simulation, const MethodOptions& options,
              bool joint_covariance)
      : sim_(simulation),
        options_(options),
        joint_covariance_(joint_covariance) {}

  Estimate Run(Method method) {
    switch (method) {
      case Method::kNone:
        return Timed([this]() { return Uncalibrated(); });
      case Method::kSeparate:
        return Timed([this]() { return Separate(); });
      case Method::kTwoStep:
        return TwoStep();
      case Method::kJoint:
        return Joint();
      case Method::kMl:
        return Ml();
    }
    return Estimate();
  }

 private:
  template <typename F>
  static Estimate Timed(const F& f) {
    const Stopwatch stopwatch;
    StatusOr<Calibration> calibration = f();
    Estimate estimate;
    stopwatch.AddTo(&estimate);
    if (!calibration.ok()) {
      estimate.status = calibration.status();
    } else {
      estimate.calibration = *calibration;
    }
    return estimate;
  }

  StatusOr<Calibration> Uncalibrated() const {
    if (Status s = CheckSamples(sim_.mag, sim_.acc); !s.ok()) return s;
    Calibration c;
    c.field_norm = sim_.truth.field_norm;
    c.gravity_norm = sim_.truth.gravity_norm;
    c.angle_rad = MeanAngle(sim_.mag, sim_.acc);
    c.gauge = options_.gauge;  // K = I is in every gauge's form
    return c;
  }

  // Each sensor by its own ellipsoid fit, K upper triangular in its own
  // frame: the misalignment between the two frames is left in.
  StatusOr<Calibration> Separate() const {
    if (Status s = CheckSamples(sim_.mag, sim_.acc); !s.ok()) return s;
    StatusOr<SensorCalibration> mag =
        FitEllipsoid(sim_.mag, sim_.truth.field_norm);
    if (!mag.ok()) return mag.status();
    StatusOr<SensorCalibration> acc =
        FitEllipsoid(sim_.acc, sim_.truth.gravity_norm);
    if (!acc.ok()) return acc.status();
    Calibration c;
    c.mag = *mag;
    c.acc = *acc;
    c.field_norm = sim_.truth.field_norm;
    c.gravity_norm = sim_.truth.gravity_norm;
    c.angle_rad = MeanAngle(c.mag.Apply(sim_.mag), c.acc.Apply(sim_.acc));
    c.gauge = Gauge::kMagUpper;
    return ToGauge(c, options_.gauge);
  }

  const Estimate& TwoStep() {
    if (!two_step_) {
      TwoStepOptions two_step;
      two_step.field_norm = sim_.truth.field_norm;
      two_step.gravity_norm = sim_.truth.gravity_norm;
      two_step.gauge = options_.gauge;
      two_step_ = Timed(
          [&]() { return CalibrateTwoStep(sim_.mag, sim_.acc, two_step); });
    }
    return *two_step_;
  }

  const Estimate& Joint() {
    if (joint_) return *joint_;
    joint_ = TwoStep();
    if (!joint_->status.ok()) return *joint_;
    JointOptions options;
    options.loss = options_.loss;
    options.loss_scale = options_.loss_scale;
    if (options_.known_noise) {
      options.mag_noise = sim_.mag_noise;
      options.acc_noise = sim_.acc_noise;
    }
    options.num_threads = options_.num_threads;
    options.compute_covariance = joint_covariance_;
    const Stopwatch stopwatch;
    StatusOr<JointResult> result =
        CalibrateJoint(sim_.mag, sim_.acc, joint_->calibration, options);
    stopwatch.AddTo(&*joint_);
    if (!result.ok()) {
      joint_->status = result.status();
    } else {
      joint_->calibration = result->calibration;
      joint_->uncertainty = result->uncertainty;
    }
    return *joint_;
  }

  const Estimate& Ml() {
    if (ml_) return *ml_;
    ml_ = Joint();
    ml_->uncertainty = Uncertainty();
    if (!ml_->status.ok()) return *ml_;
    MlOptions options;
    options.loss = options_.loss;
    options.loss_scale = options_.loss_scale;
    if (options_.known_noise) {
      options.mag_noise = sim_.mag_noise;
      options.acc_noise = sim_.acc_noise;
    }
    options.compute_covariance = options_.compute_covariance;
    const Stopwatch stopwatch;
    StatusOr<MlResult> result =
        CalibrateMl(sim_.mag, sim_.acc, ml_->calibration, options);
    stopwatch.AddTo(&*ml_);
    if (!result.ok()) {
      ml_->status = result.status();
    } else {
      ml_->calibration = result->calibration;
      ml_->uncertainty = result->uncertainty;
    }
    return *ml_;
  }

  const Simulation& sim_;
  const MethodOptions options_;
  const bool joint_covariance_;
  std::optional<Estimate> two_step_;
  std::optional<Estimate> joint_;
  std::optional<Estimate> ml_;
};

RunRecord RunOne(const MonteCarloOptions& options, int run) {
  const Gauge gauge = options.method.gauge;
  SimulationOptions simulation = options.simulation;
  simulation.seed = options.seed + static_cast<uint64_t>(run);
  const Simulation sim = Simulate(simulation);
  RunRecord record;
  record.seed = simulation.seed;
  record.truth = ToGauge(sim.truth, gauge);
  if (options.compute_bound) {
    // The bound of the samples that are what the model says: an estimator
    // that knew the outliers could do no better.
    std::vector<Eigen::Quaterniond> inliers;
    for (size_t i = 0; i < sim.attitude.size(); ++i) {
      if (!sim.outlier[i]) inliers.push_back(sim.attitude[i]);
    }
    const auto start = std::chrono::steady_clock::now();
    StatusOr<Uncertainty> bound =
        CramerRaoBound(sim.truth, inliers, sim.mag_noise, sim.acc_noise, gauge);
    record.bound_seconds = Seconds(start);
    if (bound.ok()) {
      record.bound_variance = bound->covariance.diagonal();
    } else {
      record.bound_status = bound.status();
    }
  }
  std::vector<Estimate> estimates =
      RunMethods(sim, options.methods, options.method);
  for (Estimate& estimate : estimates) {
    MethodRun method_run;
    if (estimate.status.ok()) {
      method_run.error =
          ParameterError(estimate.calibration, sim.truth, gauge);
      const Uncertainty& u = estimate.uncertainty;
      method_run.nees = u.names.empty()
                            ? NAN
                            : method_run.error.dot(
                                  u.covariance.ldlt().solve(method_run.error));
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

const char* MethodName(Method method) {
  switch (method) {
    case Method::kNone:
      return "none";
    case Method::kSeparate:
      return "separate";
    case Method::kTwoStep:
      return "two_step";
    case Method::kJoint:
      return "joint";
    case Method::kMl:
      return "ml";
  }
  return "unknown";
}

bool ParseMethod(const std::string& name, Method* method) {
  for (Method m : {Method::kNone, Method::kSeparate, Method::kTwoStep,
                   Method::kJoint, Method::kMl}) {
    if (name == MethodName(m)) {
      *method = m;
      return true;
    }
  }
  return false;
}

std::vector<Estimate> RunMethods(const Simulation& simulation,
                                 const std::vector<Method>& methods,
                                 const MethodOptions& options) {
  const bool joint_covariance =
      options.compute_covariance && std::find(methods.begin(), methods.end(),
                                              Method::kJoint) != methods.end();
  MethodChain chain(simulation, options, joint_covariance);
  std::vector<Estimate> estimates;
  for (Method method : methods) estimates.push_back(chain.Run(method));
  return estimates;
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
  std::vector<double> nees;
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
    if (std::isfinite(m.nees)) nees.push_back(m.nees / p);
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
  summary.nees_per_dof = summary.nees_median_per_dof = NAN;
  if (!nees.empty()) {
    summary.nees_per_dof =
        std::accumulate(nees.begin(), nees.end(), 0.0) / nees.size();
    summary.nees_median_per_dof = Median(Eigen::Map<const Eigen::VectorXd>(
        nees.data(), static_cast<Eigen::Index>(nees.size())));
  }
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
  if (options.simulation.samples < kMinSamples) {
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
