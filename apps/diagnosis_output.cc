#include "apps/diagnosis_output.h"

#include <cmath>
#include <cstdio>
#include <string>

namespace fieldcal::apps {
namespace {

nlohmann::json CoverageToJson(const Coverage& c) {
  const Eigen::Vector3d& d = c.largest_gap_direction;
  return {{"fraction", c.fraction},
          {"samples", c.samples},
          {"largest_gap_deg", c.largest_gap_deg},
          {"largest_gap_direction", {d.x(), d.y(), d.z()}}};
}

std::string Percent(double fraction) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f %%", 100 * fraction);
  return text;
}

// Two decimals, or "n/a" for a value without data (NaN).
std::string Fixed(double value) {
  if (std::isnan(value)) return "n/a";
  char text[32];
  std::snprintf(text, sizeof text, "%.2f", value);
  return text;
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
          {"outlier_fraction", d.outlier_fraction},
          {"samples", d.samples},
          {"acc_samples", d.acc_samples}};
}

void PrintDiagnosis(const Diagnosis& d, std::ostream& out) {
  out << "\ndiagnosis: " << VerdictName(d.verdict) << "\n";
  out << "  coverage of directions: magnetometer "
      << Percent(d.mag_coverage.fraction) << ", accelerometer "
      << Percent(d.acc_coverage.fraction) << " (" << d.acc_samples
      << " samples with gravity residuals)\n";
  const Consistency& c = d.consistency;
  char line[64];
  std::snprintf(line, sizeof line, "; outliers %.1f %%\n",
                100 * d.outlier_fraction);
  out << "  consistency: field norm spread "
      << Fixed(100 * c.field_norm_spread) << " %, gravity norm spread "
      << Fixed(100 * c.gravity_norm_spread) << " %, angle "
      << Fixed(c.angle_mean_deg) << " +- " << Fixed(c.angle_spread_deg)
      << " deg" << line;
  if (!d.weakest.empty()) {
    out << "  weakest parameters (one sigma relative to scale):";
    for (const ParameterDetermination& p : d.weakest) {
      out << " " << p.name << " " << Percent(p.relative_stddev);
    }
    out << "\n";
  }
  for (const std::string& reason : d.reasons) out << "  - " << reason << "\n";
  for (const std::string& advice : d.advice)
    out << "  to do: " << advice << "\n";
}

}  // namespace fieldcal::apps
