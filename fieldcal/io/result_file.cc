#include "fieldcal/io/result_file.h"

#include <cmath>
#include <string>

#include "fieldcal/io/calibration_file.h"

namespace fieldcal::io {
namespace {

nlohmann::json CoverageToJson(const Coverage& c) {
  const Eigen::Vector3d& d = c.largest_gap_direction;
  return {{"fraction", c.fraction},
          {"samples", c.samples},
          {"largest_gap_deg", c.largest_gap_deg},
          {"largest_gap_direction", {d.x(), d.y(), d.z()}}};
}

nlohmann::json RangesToJson(const std::vector<SampleRange>& ranges) {
  nlohmann::json out = nlohmann::json::array();
  for (const SampleRange& r : ranges) {
    nlohmann::json range = {
        {"first", r.first}, {"last", r.last}, {"count", r.count}};
    if (!std::isnan(r.first_time)) {
      range["t_first"] = r.first_time;
      range["t_last"] = r.last_time;
    }
    out.push_back(range);
  }
  return out;
}

nlohmann::json ChoiceToJson(const ModelChoice& choice) {
  nlohmann::json candidates = nlohmann::json::array();
  for (const ModelCandidate& c : choice.candidates) {
    nlohmann::json entry = {{"mag", SensorModelName(c.mag_model)},
                            {"acc", SensorModelName(c.acc_model)},
                            {"fitted", c.fitted},
                            {"determined", c.determined}};
    if (c.fitted) {
      entry["parameters"] = c.parameters;
      entry["residuals"] = c.residuals;
      entry["cost"] = c.cost;
      entry["bic"] = c.bic;
      entry["weakest"] = c.weakest;
      entry["weakest_relative_stddev"] = c.weakest_relative_stddev;
    }
    if (!c.note.empty()) entry["note"] = c.note;
    candidates.push_back(entry);
  }
  const ModelCandidate& chosen = choice.candidates[choice.chosen];
  return {{"mag", SensorModelName(chosen.mag_model)},
          {"acc", SensorModelName(chosen.acc_model)},
          {"rule", "least BIC among the fits whose parameters are all "
                   "determined to the bound (one sigma relative to scale)"},
          {"bound_relative_stddev", choice.max_relative_stddev},
          {"reference_noise",
           {{"mag", choice.mag_noise}, {"acc", choice.acc_noise}}},
          {"candidates", candidates}};
}

nlohmann::json RmsToJson(const ResidualRms& rms) {
  return {{"field_norm", rms.field_norm},
          {"gravity_norm", rms.gravity_norm},
          {"angle_deg", rms.angle_deg}};
}

// Iterations and solves: the estimate's (top level) and each refinement's.
nlohmann::json SolverToJson(const CalibrationResult& result) {
  const RefinementResult& final_stage = *result.refinement();
  nlohmann::json out = {{"iterations", final_stage.iterations},
                        {"solves", final_stage.solves}};
  const auto stage = [](const RefinementResult& r) -> nlohmann::json {
    return {{"iterations", r.iterations}, {"solves", r.solves}};
  };
  if (result.joint) out["joint"] = stage(*result.joint);
  if (result.ml) out["ml"] = stage(*result.ml);
  if (result.gyro) out["gyro"] = stage(*result.gyro);
  return out;
}

nlohmann::json PullToJson(const NormPull& pull) {
  return {{"statistic", pull.statistic},
          {"dof", pull.dof},
          {"significant", pull.significant}};
}

}  // namespace

nlohmann::json DiagnosisToJson(const Diagnosis& d) {
  nlohmann::json weakest = nlohmann::json::array();
  for (const ParameterDetermination& p : d.weakest) {
    weakest.push_back({{"name", p.name},
                       {"value", p.value},
                       {"stddev", p.stddev},
                       {"relative_stddev", p.relative_stddev},
                       {"advice", p.advice}});
  }
  const Consistency& c = d.consistency;
  return {{"verdict", VerdictName(d.verdict)},
          {"reasons", d.reasons},
          {"advice", d.advice},
          {"coverage",
           {{"mag", CoverageToJson(d.mag_coverage)},
            {"acc", CoverageToJson(d.acc_coverage)},
            {"grid", {d.mag_coverage.bands, d.mag_coverage.sectors}}}},
          {"weakest", weakest},
          {"consistency",
           {{"field_norm_spread", c.field_norm_spread},
            {"gravity_norm_spread", c.gravity_norm_spread},
            {"angle_mean_deg", c.angle_mean_deg},
            {"angle_spread_deg", c.angle_spread_deg}}},
          {"norm_pull",
           {{"mag", PullToJson(d.mag_pull)}, {"acc", PullToJson(d.acc_pull)}}},
          {"outlier_fraction", d.outlier_fraction},
          {"samples", d.samples},
          {"acc_samples", d.acc_samples}};
}

// A finite number, or null.
nlohmann::json Number(double value) {
  return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json();
}

nlohmann::json SurveyToJson(const Survey& survey,
                            const std::vector<std::string>& group_names) {
  nlohmann::json shots = nlohmann::json::array();
  for (const SurveyShot& s : survey.shots) {
    shots.push_back({{"sample", s.sample},
                     {"group", s.group < 0 ? nlohmann::json()
                                           : nlohmann::json(group_names[s.group])},
                     {"azimuth_deg", s.azimuth_deg},
                     {"inclination_deg", s.inclination_deg},
                     {"azimuth_sigma_deg", Number(s.azimuth_sigma_deg)},
                     {"inclination_sigma_deg", Number(s.inclination_sigma_deg)}});
  }
  nlohmann::json groups = nlohmann::json::array();
  for (const SurveyGroup& g : survey.groups) {
    groups.push_back({{"name", g.name},
                      {"shots", g.shots},
                      {"spread_deg", Number(g.spread_deg)},
                      {"held_out_spread_deg", Number(g.held_out_spread_deg)}});
  }
  const Eigen::Vector3d& p = survey.pointing_axis;
  const Eigen::Vector3d& a = survey.named_axis;
  return {{"named_axis", {a[0], a[1], a[2]}},
          {"pointing_axis", {p[0], p[1], p[2]}},
          {"axis_tilt_deg", {Number(survey.tilt_deg[0]), Number(survey.tilt_deg[1])}},
          {"axis_tilt_sigma_deg",
           {Number(survey.tilt_sigma_deg[0]), Number(survey.tilt_sigma_deg[1])}},
          {"acc_reads_gravity", survey.reads_gravity},
          {"groups_fitted", survey.groups_fitted},
          {"spread_deg", Number(survey.spread_deg)},
          {"held_out_spread_deg", Number(survey.held_out_spread_deg)},
          {"group_misfit", Number(survey.group_misfit)},
          {"groups", groups},
          {"shots", shots}};
}

nlohmann::json ResultToJson(const CalibrationResult& result,
                            const CalibrationOptions& options) {
  nlohmann::json out = CalibrationToJson(result.calibration);
  out["method"] = MethodName(result.method);
  const SampleSelection& selection = result.selection;
  out["samples"] = {
      {"used", selection.num_used()},
      {"rejected", result.rejected.size()},
      {"still", selection.num_still},
      {"saturated", selection.num_saturated},
      {"static_intervals", selection.intervals.size()},
      {"init_rejected", result.num_init_rejected},
      {"rejected_ranges", RangesToJson(result.rejected_ranges)},
      {"init_rejected_ranges", RangesToJson(result.init_rejected_ranges)}};
  if (result.first_num_still) {
    out["samples"]["still_by_raw_norms"] = *result.first_num_still;
  }
  if (!result.full_models_failed.empty()) {
    out["full_models_failed"] = result.full_models_failed;
  }
  if (const std::optional<Decoupling>& d = result.decoupling) {
    out["decoupling"] = {
        {d->magnetometer_held ? "magnetometer" : "accelerometer", "own norm"},
        {"coupled_norm_pull", d->acc_pull.statistic}};
  }
  if (result.model_choice) {
    out["model_choice"] = ChoiceToJson(*result.model_choice);
  }
  if (result.survey) {
    std::vector<std::string> names;
    for (const SurveyGroup& g : result.survey->groups) names.push_back(g.name);
    out["survey"] = SurveyToJson(*result.survey, names);
  }
  out["initialisation"] = result.initialisation.reason;
  if (options.summarize) {
    out["diagnosis"] = DiagnosisToJson(result.diagnosis);
    out["residual_rms"] = {{"two_step", RmsToJson(result.before)},
                           {"final", RmsToJson(result.after)}};
  }
  if (const Uncertainty* uncertainty = result.uncertainty()) {
    out["uncertainty"] = UncertaintyToJson(*uncertainty);
    out["uncertainty"]["reliable"] = result.uncertainty_reliable();
    out["uncertainty"]["without_sigma"] = result.NamesWithoutSigma();
  }
  if (result.ml) {
    out["misfit"] = {{"correlation",
                      {{"magnetometer", result.ml->correlation[0]},
                       {"accelerometer", result.ml->correlation[1]}}}};
  }
  if (result.gyro) {
    const GyroResult& g = *result.gyro;
    const Eigen::Vector3d sigma = g.gyro_bias_covariance.diagonal().cwiseSqrt();
    out["gyroscope"] = {
        {"bias", {g.gyro_bias[0], g.gyro_bias[1], g.gyro_bias[2]}},
        {"bias_stddev", {sigma[0], sigma[1], sigma[2]}},
        {"units", "rad/s, in the accelerometer's frame"},
        {"noise", g.gyro_noise},
        {"time_offset_s", g.time_offset},
        {"time_offset_stddev_s", g.time_offset_stddev},
        {"acc_shift_s", g.acc_shift},
        {"pairing_note", g.pairing_note},
        {"links", g.links},
        {"clipped_readings", g.clipped_readings},
        {"link_scale", g.link_scale},
        {"bias_walk", g.bias_walk},
        {"knot_spacing_s", g.knot_spacing},
        {"bias_track", nlohmann::json::array()}};
    for (const Eigen::Vector3d& b : g.bias_track) {
      out["gyroscope"]["bias_track"].push_back({b[0], b[1], b[2]});
    }
    out["gyroscope"]["model"] = SensorModelName(g.gyro_model);
    if (g.gyro_model == SensorModel::kFull) {
      const Eigen::Matrix<double, 9, 1> sd =
          g.gyro_matrix_covariance.diagonal().cwiseSqrt();
      out["gyroscope"]["matrix"] = nlohmann::json::array();
      out["gyroscope"]["matrix_stddev"] = nlohmann::json::array();
      for (int r = 0; r < 3; ++r) {
        out["gyroscope"]["matrix"].push_back(
            {g.gyro_matrix(r, 0), g.gyro_matrix(r, 1), g.gyro_matrix(r, 2)});
        out["gyroscope"]["matrix_stddev"].push_back(
            {sd[3 * r], sd[3 * r + 1], sd[3 * r + 2]});
      }
    }
  }
  if (result.joint && result.refinement() == &*result.joint) {
    const ResidualMisfit& m = result.joint->misfit;
    out["misfit"] = {{"field_norm", m.spread[0]},
                     {"gravity_norm", m.spread[1]},
                     {"dot_product", m.spread[2]},
                     {"correlation",
                      {{"field_norm", m.correlation[0]},
                       {"gravity_norm", m.correlation[1]},
                       {"dot_product", m.correlation[2]}}},
                     {"covariance_widened", m.covariance_widened}};
    if (std::isfinite(m.group_spread)) {
      out["misfit"]["survey_groups"] = m.group_spread;
    }
  }
  if (const RefinementResult* r = result.refinement()) {
    out["noise"] = {{"mag", r->mag_noise},
                    {"acc", r->acc_noise},
                    {"estimated", r->noise_estimated}};
    out["loss"] = {{"type", LossName(options.refinement.loss)},
                   {"scale", options.refinement.loss_scale}};
    out["solver"] = SolverToJson(result);
  }
  nlohmann::json derived = nlohmann::json::object();
  for (const DerivedQuantity& q : result.derived) {
    derived[q.name] = {{"value", q.value}};
    const double stddev = result.ReportedStddev(q.name, q.stddev);
    if (!std::isnan(stddev)) derived[q.name]["stddev"] = stddev;
  }
  out["derived"] = derived;
  return out;
}

void AddReadingNotes(const Recording& recording, nlohmann::json* file) {
  nlohmann::json& samples = (*file)["samples"];
  samples["dropped_outside_overlap"] = recording.dropped_outside_overlap;
  samples["dropped_time_order"] = recording.dropped_time_order;
  if (!recording.time_order_note.empty()) {
    samples["time_order_note"] = recording.time_order_note;
  }
}

}  // namespace fieldcal::io
