#include "apps/summary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <thread>

#include "apps/diagnosis_output.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/estimator/derived.h"
#include "fieldcal/estimator/parameters.h"

namespace fieldcal::apps {
namespace {

// Stretches of rejected samples named in the summary; the file has all.
constexpr int kRangesListed = 4;

const Uncertainty* UncertaintyOf(const CalibrationReport& report) {
  if (!report.joint || report.joint->uncertainty.names.empty()) return nullptr;
  return &report.joint->uncertainty;
}

std::string Format(const char* format, double a, double b = 0.0) {
  char buffer[128];
  std::snprintf(buffer, sizeof buffer, format, a, b);
  return buffer;
}

std::string ValueWithSigma(double value, double sigma) {
  if (std::isnan(sigma)) return Format("%12.6g", value);
  return Format("%12.6g +- %-10.3g", value, sigma);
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

std::string PairName(SensorModel mag, SensorModel acc) {
  return std::string(SensorModelName(mag)) + "/" + SensorModelName(acc);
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

void PrintChoice(const ModelChoice& choice, std::ostream& out) {
  const ModelCandidate& chosen = choice.candidates[choice.chosen];
  out << "\nmodels chosen (auto): magnetometer "
      << SensorModelName(chosen.mag_model) << ", accelerometer "
      << SensorModelName(chosen.acc_model)
      << Format(": the least BIC among the fits with every parameter "
                "determined to %.0f %% (one sigma relative to scale)",
                100 * choice.max_relative_stddev)
      << "; each fit weighed at noise " << choice.mag_noise << ", "
      << choice.acc_noise << " (raw units)\n";
  out << "  mag/acc             params          BIC   weakest parameter\n";
  for (size_t k = 0; k < choice.candidates.size(); ++k) {
    const ModelCandidate& c = choice.candidates[k];
    char line[160];
    std::snprintf(line, sizeof line, "%s %-19s", k == size_t(choice.chosen) ? "*" : " ",
                  PairName(c.mag_model, c.acc_model).c_str());
    out << " " << line;
    if (c.fitted) {
      std::snprintf(line, sizeof line, "%6d %12.1f   %-10s %.2g %%", c.parameters,
                    c.bic, c.weakest.c_str(), 100 * c.weakest_relative_stddev);
      out << line << (c.determined ? "" : "  undetermined");
    } else {
      // The note's first clause; the file has all of it.
      const size_t skip = c.note.rfind("not tried: ", 0) == 0 ? 11 : 0;
      out << "     -            -   "
          << c.note.substr(0, std::min({c.note.find(" (", skip),
                                        c.note.find(", ", skip),
                                        c.note.find(": ", skip)}));
    }
    out << "\n";
  }
}

}  // namespace

int ThreadCount(int flag) {
  if (flag > 0) return flag;
  return std::max(1u, std::thread::hardware_concurrency());
}

nlohmann::json ReportToJson(const CalibrationReport& report) {
  nlohmann::json out = io::CalibrationToJson(report.calibration);
  out["method"] = report.method;
  const int rejected =
      report.joint ? static_cast<int>(report.joint->rejected.size()) : 0;
  out["samples"] = {{"used", report.samples_used},
                    {"rejected", rejected},
                    {"still", report.samples_still},
                    {"saturated", report.samples_saturated},
                    {"static_intervals", report.static_intervals},
                    {"init_rejected", report.init_rejected},
                    {"rejected_ranges", RangesToJson(report.rejected_ranges)},
                    {"init_rejected_ranges",
                     RangesToJson(report.init_rejected_ranges)}};
  if (report.model_choice) {
    out["model_choice"] = ChoiceToJson(*report.model_choice);
  }
  out["initialisation"] = report.init_note;
  if (report.diagnosis) out["diagnosis"] = DiagnosisToJson(*report.diagnosis);
  out["residual_rms"] = {
      {"two_step", {{"field_norm", report.before.field_norm},
                    {"gravity_norm", report.before.gravity_norm},
                    {"angle_deg", report.before.angle_deg}}},
      {"final", {{"field_norm", report.after.field_norm},
                 {"gravity_norm", report.after.gravity_norm},
                 {"angle_deg", report.after.angle_deg}}}};
  const Uncertainty* uncertainty = UncertaintyOf(report);
  if (uncertainty != nullptr) {
    out["uncertainty"] = io::UncertaintyToJson(*uncertainty);
  }
  if (report.joint) {
    out["noise"] = {{"mag", report.joint->mag_noise},
                    {"acc", report.joint->acc_noise},
                    {"estimated", report.joint->noise_estimated}};
    out["loss"] = {{"type", report.loss}, {"scale", report.loss_scale}};
    out["solver"] = {{"iterations", report.joint->iterations},
                     {"solves", report.joint->solves}};
  }
  nlohmann::json derived = nlohmann::json::object();
  for (const DerivedQuantity& q :
       DeriveQuantities(report.calibration, uncertainty)) {
    derived[q.name] = {{"value", q.value}};
    if (!std::isnan(q.stddev)) derived[q.name]["stddev"] = q.stddev;
  }
  out["derived"] = derived;
  return out;
}

void PrintSummary(const CalibrationReport& report, std::ostream& out) {
  const Calibration& c = report.calibration;
  const Uncertainty* uncertainty = UncertaintyOf(report);
  out << "fieldcal calibration  method " << report.method << "  gauge "
      << GaugeName(c.gauge) << "  samples " << report.samples_used;
  if (report.joint) out << " (" << report.joint->rejected.size() << " rejected)";
  out << "\nsamples: " << report.samples_still << " still in "
      << report.static_intervals << " intervals, "
      << report.samples_saturated << " with clipped readings\n";
  if (!report.selection_note.empty()) out << report.selection_note << "\n";
  out << "\n";
  out << "v = K (u - b); field norm " << c.field_norm << ", gravity norm "
      << c.gravity_norm << "\n";
  const std::vector<std::string> names =
      CalibrationBlocks::FromCalibration(c).Names();
  const Eigen::VectorXd values = CalibrationBlocks::FromCalibration(c).Pack();
  const Eigen::VectorXd stddev =
      uncertainty ? uncertainty->Stddev()
                  : Eigen::VectorXd::Constant(values.size(), NAN);
  out << "\nparameters (free in this gauge, +- one sigma):\n";
  for (int i = 0; i < values.size(); ++i) {
    char line[64];
    std::snprintf(line, sizeof line, "  %-10s", names[i].c_str());
    out << line << ValueWithSigma(values[i], stddev[i]) << "\n";
  }
  out << "\nmagnetometer K:\n" << c.mag.K << "\nmagnetometer b: "
      << c.mag.b.transpose() << "\naccelerometer K:\n" << c.acc.K
      << "\naccelerometer b: " << c.acc.b.transpose() << "\n";
  out << "\nderived:\n";
  for (const DerivedQuantity& q : DeriveQuantities(c, uncertainty)) {
    char line[64];
    std::snprintf(line, sizeof line, "  %-30s", q.name.c_str());
    out << line << ValueWithSigma(q.value, q.stddev) << "\n";
  }
  out << "\nresidual RMS          field norm   gravity norm   angle (deg)\n";
  out << "  two-step        " << Format("%12.5g   %12.5g", report.before.field_norm,
                                        report.before.gravity_norm)
      << Format("   %11.5g\n", report.before.angle_deg);
  out << "  " << report.method << (report.method == "joint" ? "           " : "        ")
      << Format("%12.5g   %12.5g", report.after.field_norm,
                report.after.gravity_norm)
      << Format("   %11.5g\n", report.after.angle_deg);
  if (report.joint) {
    const JointResult& j = *report.joint;
    out << "\ninitialisation: " << report.init_note;
    if (report.init_rejected > 0) {
      out << "\n  " << report.init_rejected
          << " magnetometer readings left out: "
          << DescribeRanges(report.init_rejected_ranges, kRangesListed);
    }
    if (!j.rejected.empty()) {
      out << "\nrejected by the loss: " << j.rejected.size() << " samples: "
          << DescribeRanges(report.rejected_ranges, kRangesListed);
    }
    out << "\nnoise (" << (j.noise_estimated ? "estimated" : "given")
        << ", raw units): magnetometer " << j.mag_noise << ", accelerometer "
        << j.acc_noise << "\n";
    out << "loss " << report.loss << " at " << report.loss_scale
        << " sigma; solver: " << j.iterations << " iterations in " << j.solves
        << " solves, " << Format("%.3f s", j.solve_seconds)
        << Format(" (covariance %.3f s)\n", j.covariance_seconds);
  }
  if (report.model_choice) PrintChoice(*report.model_choice, out);
  if (report.diagnosis) PrintDiagnosis(*report.diagnosis, out);
}

}  // namespace fieldcal::apps
