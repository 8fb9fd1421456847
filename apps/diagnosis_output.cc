#include "apps/diagnosis_output.h"

#include <cmath>
#include <cstdio>
#include <string>

namespace fieldcal::apps {
namespace {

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
