// fieldcal montecarlo: the estimators' accuracy over seeded simulations of a
// scenario, against the Cramer-Rao bound (estimator/montecarlo.h).
#include "fieldcal/estimator/montecarlo.h"

#include <gflags/gflags.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/estimator/parallel.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/montecarlo_file.h"

namespace fieldcal::apps {
namespace {

// Seconds between progress lines on stderr.
constexpr double kProgressInterval = 1.0;

bool IsDefault(const char* flag) {
  return gflags::GetCommandLineFlagInfoOrDie(flag).is_default;
}

Status ParseMethods(const std::string& list, std::vector<Method>* methods) {
  std::stringstream in(list);
  std::string name;
  while (std::getline(in, name, ',')) {
    Method method;
    if (!ParseMethod(name, &method)) {
      return InvalidInput("unknown method '" + name +
                          "' in --methods (none, separate, two_step, joint, "
                          "ml, gyro)");
    }
    methods->push_back(method);
  }
  if (methods->empty()) return InvalidInput("--methods is empty");
  return Status::Ok();
}

StatusOr<std::pair<Scenario, MonteCarloOptions>> OptionsFromFlags() {
  StatusOr<Scenario> scenario = FindScenario(FLAGS_scenario);
  if (!scenario.ok()) return scenario.status();
  MonteCarloOptions options;
  options.simulation = scenario->simulation;
  options.method.calibrate_defaults = scenario->calibrate_defaults;
  options.method.with_gyro = scenario->with_gyro;
  if (!IsDefault("samples")) options.simulation.samples = FLAGS_samples;
  options.runs = FLAGS_runs;
  options.seed = FLAGS_seed;
  options.methods.clear();
  if (Status s = ParseMethods(FLAGS_methods, &options.methods); !s.ok()) {
    return s;
  }
  if (!ParseGauge(FLAGS_gauge, &options.method.gauge)) {
    return InvalidInput("unknown --gauge '" + FLAGS_gauge +
                        "' (mag_upper, acc_upper, mag_symmetric)");
  }
  // Survey shots' pointing axis is in the accelerometer's frame.
  if (options.simulation.survey_groups > 0 && IsDefault("gauge")) {
    options.method.gauge = Gauge::kAccUpper;
  }
  if (!ParseLoss(FLAGS_loss, &options.method.loss)) {
    return InvalidInput("unknown --loss '" + FLAGS_loss +
                        "' (none, huber, cauchy, soft_l1, arctan)");
  }
  if (!(FLAGS_loss_scale > 0) || !std::isfinite(FLAGS_loss_scale)) {
    return InvalidInput("--loss_scale must be positive");
  }
  options.method.loss_scale = FLAGS_loss_scale;
  options.method.known_noise = FLAGS_known_noise;
  options.method.correct_bias = FLAGS_correct_bias;
  StatusOr<SensorModel> gyro_model = GyroModelFromFlag();
  if (!gyro_model.ok()) return gyro_model.status();
  options.method.gyro_model = *gyro_model;
  options.compute_bound = FLAGS_bound;
  if (FLAGS_num_threads < 0) {
    return InvalidInput("--num_threads must be >= 0 (0: all cores)");
  }
  options.num_threads = ThreadCount(FLAGS_num_threads);
  if (options.runs < 1) return InvalidInput("--runs must be at least 1");
  if (options.simulation.samples < 1 || options.simulation.samples > 10000000) {
    return InvalidInput("--samples must be between 1 and 1e7");
  }
  return std::make_pair(*scenario, options);
}

std::string Format(const char* format, double value) {
  if (std::isnan(value)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, format, value);
  return buffer;
}

std::string ResultToMarkdown(const Scenario& scenario,
                             const MonteCarloOptions& options,
                             const MonteCarloResult& result) {
  std::ostringstream out;
  const SimulationOptions& sim = options.simulation;
  out << "### Monte Carlo: " << scenario.name << "\n\n"
      << scenario.description << ". " << options.runs << " runs (seed "
      << options.seed << "), N = " << sim.NumSamples() << ", sigma "
      << sim.mag_noise << " / " << sim.acc_noise << ", gauge "
      << GaugeName(options.method.gauge) << ", loss "
      << LossName(options.method.loss) << " at " << options.method.loss_scale
      << " sigma, noise "
      << (options.method.known_noise ? "given" : "estimated") << ".\n\n";
  out << "| method | runs ok | failed | total RMSE | RMSE at bound | "
         "RMSE / bound | mean param RMSE / bound | max | NEES / dof | "
         "median NEES / dof | NEES / dof of the sigmas reported (median; "
         "runs withholding some) | TRIAD error (deg) | ms / run | CPU ms / "
         "run |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const MethodSummary& s : result.methods) {
    out << "| " << MethodName(s.method) << " | " << s.runs_ok << " | "
        << s.failures << " | " << Format("%.4g", s.total_rmse) << " | "
        << Format("%.4g", s.total_bound) << " | "
        << Format("%.3f", s.total_ratio) << " | "
        << Format("%.3f", s.mean_parameter_ratio) << " | "
        << Format("%.2f", s.max_parameter_ratio) << " | "
        << Format("%.3f", s.nees_per_dof) << " | "
        << Format("%.3f", s.nees_median_per_dof) << " | "
        << Format("%.3f", s.reported_nees_per_dof) << " ("
        << Format("%.3f", s.reported_nees_median_per_dof) << "; "
        << s.runs_withholding_sigma << ") | "
        << Format("%.4f", s.attitude_error_deg) << " | "
        << Format("%.3f", 1e3 * s.seconds_per_run) << " | "
        << Format("%.3f", 1e3 * s.cpu_seconds_per_run) << " |\n";
  }
  for (const MethodSummary& s : result.methods) {
    for (const std::string& message : s.failure_messages) {
      out << "\n" << MethodName(s.method) << " failed: " << message << "\n";
    }
  }
  if (result.bound_failures > 0) {
    out << "\nThe bound failed in " << result.bound_failures
        << " runs (left out of every method's figures): "
        << result.bound_failure_message << "\n";
  }
  if (result.methods.empty() || result.methods[0].parameters.empty()) {
    return out.str();
  }
  out << "\nPer parameter: RMSE / bound (bias / bound)\n\n| parameter | bound "
         "|";
  for (const MethodSummary& s : result.methods) {
    out << " " << MethodName(s.method) << " |";
  }
  out << "\n|---|---|";
  for (size_t m = 0; m < result.methods.size(); ++m) out << "---|";
  out << "\n";
  for (size_t k = 0; k < result.names.size(); ++k) {
    // The bound is the same for every method when all succeed; show the
    // first method's.
    out << "| " << result.names[k] << " | "
        << Format("%.3g", result.methods[0].parameters[k].bound) << " |";
    for (const MethodSummary& s : result.methods) {
      if (s.parameters.empty()) {
        out << " - |";
        continue;
      }
      const ParameterSummary& p = s.parameters[k];
      out << " " << Format("%.2f", p.rmse / p.bound) << " ("
          << Format("%+.2f", p.bias / p.bound) << ") |";
    }
    out << "\n";
  }
  return out.str();
}

}  // namespace

int RunMonteCarloCommand() {
  StatusOr<std::pair<Scenario, MonteCarloOptions>> parsed = OptionsFromFlags();
  if (!parsed.ok()) return Fail(parsed.status());
  const Scenario& scenario = parsed->first;
  MonteCarloOptions& options = parsed->second;
  const auto start = std::chrono::steady_clock::now();
  auto last = start;
  options.progress = [&](int done, int total) {
    const auto now = std::chrono::steady_clock::now();
    if (done < total &&
        std::chrono::duration<double>(now - last).count() < kProgressInterval) {
      return;
    }
    last = now;
    std::cerr << "montecarlo " << scenario.name << ": " << done << "/" << total
              << " runs, "
              << Format("%.1f",
                        std::chrono::duration<double>(now - start).count())
              << " s\n";
  };
  StatusOr<MonteCarloResult> result = RunMonteCarlo(options);
  if (!result.ok()) return Fail(result.status());
  const std::string markdown = ResultToMarkdown(scenario, options, *result);
  std::vector<io::OutputFile> outputs;
  if (!FLAGS_output.empty()) {
    outputs.push_back(
        {FLAGS_output,
         io::MonteCarloToJson(scenario, options, *result).dump(2) + "\n"});
  }
  if (!FLAGS_markdown.empty()) outputs.push_back({FLAGS_markdown, markdown});
  if (Status s = WriteOutputs(outputs); !s.ok()) return Fail(s);
  std::cout << markdown;
  return 0;
}

}  // namespace fieldcal::apps
