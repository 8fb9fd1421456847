#include "fieldcal/io/montecarlo_file.h"

#include <cmath>

namespace fieldcal::io {
namespace {

using nlohmann::json;

// A JSON number, or null for NaN (JSON has no NaN).
json Number(double value) {
  return std::isfinite(value) ? json(value) : json();
}

json SummaryToJson(const MethodSummary& s) {
  json parameters = json::array();
  for (const ParameterSummary& p : s.parameters) {
    parameters.push_back({{"name", p.name},
                          {"rmse", Number(p.rmse)},
                          {"bound", Number(p.bound)},
                          {"rmse_over_bound", Number(p.rmse / p.bound)},
                          {"bias", Number(p.bias)},
                          {"bias_over_bound", Number(p.bias / p.bound)}});
  }
  return {{"method", MethodName(s.method)},
          {"runs_ok", s.runs_ok},
          {"failures", s.failures},
          {"failure_messages", s.failure_messages},
          {"total_rmse", Number(s.total_rmse)},
          {"total_bound", Number(s.total_bound)},
          {"total_rmse_over_bound", Number(s.total_ratio)},
          {"mean_parameter_rmse_over_bound", Number(s.mean_parameter_ratio)},
          {"max_parameter_rmse_over_bound", Number(s.max_parameter_ratio)},
          {"nees_per_dof", Number(s.nees_per_dof)},
          {"nees_median_per_dof", Number(s.nees_median_per_dof)},
          {"reported_nees_per_dof", Number(s.reported_nees_per_dof)},
          {"reported_nees_median_per_dof",
           Number(s.reported_nees_median_per_dof)},
          {"runs_withholding_sigma", s.runs_withholding_sigma},
          {"triad_attitude_error_deg", Number(s.attitude_error_deg)},
          {"seconds_per_run", Number(s.seconds_per_run)},
          {"cpu_seconds_per_run", Number(s.cpu_seconds_per_run)},
          {"parameters", parameters}};
}

json SimulationToJson(const SimulationOptions& o) {
  return {{"samples", o.samples},
          {"mag_noise", o.mag_noise},
          {"acc_noise", o.acc_noise},
          {"field_norm", o.field_norm},
          {"gravity_norm", o.gravity_norm},
          {"angle_deg", o.angle_deg},
          {"tilt_limit_deg", o.tilt_limit_deg},
          {"static_poses", o.static_poses},
          {"disturbance_fraction", o.disturbance_fraction},
          {"motion_fraction", o.motion_fraction},
          {"outlier_magnitude", o.outlier_magnitude},
          {"mag_bias_norm", o.mag_bias_norm},
          {"random_truth", o.random_truth}};
}

}  // namespace

json MonteCarloToJson(const Scenario& scenario,
                      const MonteCarloOptions& options,
                      const MonteCarloResult& result) {
  json methods = json::array();
  for (const MethodSummary& s : result.methods) {
    methods.push_back(SummaryToJson(s));
  }
  return {{"scenario", scenario.name},
          {"description", scenario.description},
          {"simulation", SimulationToJson(options.simulation)},
          {"runs", options.runs},
          {"seed", options.seed},
          {"gauge", GaugeName(options.method.gauge)},
          {"loss",
           {{"type", LossName(options.method.loss)},
            {"scale", options.method.loss_scale}}},
          {"noise", options.method.known_noise ? "given" : "estimated"},
          {"bound",
           {{"computed", options.compute_bound},
            {"failures", result.bound_failures},
            {"failure_message", result.bound_failure_message},
            {"seconds_per_run", result.bound_seconds_per_run}}},
          {"names", result.names},
          {"threads", options.num_threads},
          {"wall_seconds", result.wall_seconds},
          {"methods", methods}};
}


}  // namespace fieldcal::io
