#include "apps/summary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "apps/diagnosis_output.h"
#include "fieldcal/estimator/parameters.h"

namespace fieldcal::apps {
namespace {

// Stretches of rejected samples named in the summary; the file has all.
constexpr int kRangesListed = 4;

std::string Format(const char* format, double a, double b = 0.0) {
  char buffer[128];
  std::snprintf(buffer, sizeof buffer, format, a, b);
  return buffer;
}

std::string ValueWithSigma(double value, double sigma) {
  if (std::isnan(sigma)) return Format("%12.6g", value);
  return Format("%12.6g +- %-10.3g", value, sigma);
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
                  ModelPairName(c.mag_model, c.acc_model).c_str());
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

// The calibration's parameters with one sigma (none where the diagnosis
// finds errors the covariance omits), its matrices and the derived
// quantities.
void PrintParameters(const CalibrationResult& result, std::ostream& out) {
  const Calibration& c = result.calibration;
  out << "v = K (u - b); field norm " << c.field_norm << ", gravity norm "
      << c.gravity_norm << "\n";
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(c);
  const std::vector<std::string> names = blocks.Names();
  const Eigen::VectorXd values = blocks.Pack();
  const Uncertainty* uncertainty = result.uncertainty();
  const Eigen::VectorXd stddev =
      uncertainty ? uncertainty->Stddev()
                  : Eigen::VectorXd::Constant(values.size(), NAN);
  out << "\nparameters (free in this gauge, +- one sigma";
  if (uncertainty && !result.uncertainty_reliable()) {
    out << "; none where the diagnosis finds errors the covariance omits";
  }
  out << "):\n";
  for (int i = 0; i < values.size(); ++i) {
    char line[64];
    std::snprintf(line, sizeof line, "  %-10s", names[i].c_str());
    out << line << ValueWithSigma(values[i],
                                  result.ReportedStddev(names[i], stddev[i]))
        << "\n";
  }
  out << "\nmagnetometer K:\n" << c.mag.K << "\nmagnetometer b: "
      << c.mag.b.transpose() << "\naccelerometer K:\n" << c.acc.K
      << "\naccelerometer b: " << c.acc.b.transpose() << "\n";
  out << "\nderived:\n";
  for (const DerivedQuantity& q : result.derived) {
    char line[64];
    std::snprintf(line, sizeof line, "  %-30s", q.name.c_str());
    out << line
        << ValueWithSigma(q.value, result.ReportedStddev(q.name, q.stddev))
        << "\n";
  }
}

void PrintResiduals(const CalibrationResult& result, std::ostream& out) {
  const std::string method = MethodName(result.method);
  out << "\nresidual RMS          field norm   gravity norm   angle (deg)\n";
  out << "  two-step        " << Format("%12.5g   %12.5g", result.before.field_norm,
                                        result.before.gravity_norm)
      << Format("   %11.5g\n", result.before.angle_deg);
  out << "  " << method
      << std::string(std::max<size_t>(1, 14 - method.size()), ' ')
      << Format("%12.5g   %12.5g", result.after.field_norm,
                result.after.gravity_norm)
      << Format("   %11.5g\n", result.after.angle_deg);
}

// The gyroscope-aided fit's gyroscope: its bias, its noise and its links.
void PrintGyroscope(const GyroResult& gyro, std::ostream& out) {
  const Eigen::Vector3d sigma = gyro.gyro_bias_covariance.diagonal().cwiseSqrt();
  out << (gyro.bias_track.size() > 1 ? "gyroscope: mean bias"
                                     : "gyroscope: bias");
  for (int k = 0; k < 3; ++k) {
    out << Format(" %.5f", gyro.gyro_bias[k]) << Format(" +- %.5f", sigma[k]);
  }
  out << " rad/s";
  if (gyro.bias_track.size() > 1) {
    out << Format(" (walking by %.3g rad/s per root second, ", gyro.bias_walk)
        << gyro.bias_track.size()
        << Format(" knots %.3g s apart)", gyro.knot_spacing);
  }
  out << "; noise " << Format("%.4g", gyro.gyro_noise) << " rad/s; "
      << gyro.links << " links between consecutive samples";
  if (gyro.clipped_readings > 0) {
    out << " (" << gyro.clipped_readings
        << " readings at the limit of its range: their intervals unlinked)";
  }
  if (gyro.time_offset_stddev > 0) {
    out << Format("; time offset %+.2f", 1e3 * gyro.time_offset)
        << Format(" +- %.2f ms (added to its stamps, as --acc_time_offset "
                  "adds to the accelerometer's)",
                  1e3 * gyro.time_offset_stddev);
    if (gyro.acc_shift != 0) {
      out << Format("; the accelerometer, on its chip, paired again with "
                    "its stamps shifted %+.2f ms too, and everything fitted "
                    "again",
                    1e3 * gyro.acc_shift);
    }
  }
  if (!gyro.pairing_note.empty()) out << "; " << gyro.pairing_note;
  if (gyro.link_scale > 1) {
    out << Format("; their sigma widened %.2f x for their misfit",
                  gyro.link_scale);
  }
  out << "\n";
}

// The start, the rejections, the noise and the solver of a refinement.
void PrintRefinement(const CalibrationResult& result,
                     const CalibrationOptions& options, std::ostream& out) {
  const RefinementResult& r = *result.refinement();
  out << "\ninitialisation: " << result.initialisation.reason;
  if (result.num_init_rejected > 0) {
    out << "\n  " << result.num_init_rejected
        << " magnetometer readings left out: "
        << DescribeRanges(result.init_rejected_ranges, kRangesListed);
  }
  if (!r.rejected.empty()) {
    out << "\nrejected by the loss: " << r.rejected.size() << " samples: "
        << DescribeRanges(result.rejected_ranges, kRangesListed);
  }
  out << "\nnoise (" << (r.noise_estimated ? "estimated" : "given")
      << ", raw units): magnetometer " << r.mag_noise << ", accelerometer "
      << r.acc_noise << "\n";
  if (result.joint && result.refinement() == &*result.joint &&
      result.joint->misfit.covariance_widened) {
    const ResidualMisfit& m = result.joint->misfit;
    out << Format("misfit: residuals spread %.2f, %.2f", m.spread[0],
                  m.spread[1])
        << Format(", %.2f", m.spread[2])
        << (std::isfinite(m.group_spread)
                ? Format(", %.2f x their noise (field norm, gravity norm, dot "
                         "product, survey groups)",
                         m.group_spread)
                : std::string(" x their noise (field norm, gravity norm, dot "
                              "product)"))
        << "; the covariance is widened for it\n";
    if (*std::max_element(m.correlation.begin(), m.correlation.end()) > 1) {
      out << Format("  residuals correlated over %.1f, %.1f", m.correlation[0],
                    m.correlation[1])
          << Format(", %.1f samples", m.correlation[2])
          << " (field norm, gravity norm, dot product: each that many count "
             "as one)\n";
    }
  }
  if (result.ml && std::max(result.ml->correlation[0],
                            result.ml->correlation[1]) > 1) {
    out << Format("misfit: residuals correlated over %.1f, %.1f samples",
                  result.ml->correlation[0], result.ml->correlation[1])
        << " (magnetometer, accelerometer: each that many count as one); "
           "the covariance is widened for it\n";
  }
  if (result.gyro) PrintGyroscope(*result.gyro, out);
  int iterations = 0, solves = 0;
  double seconds = 0.0;
  const auto add = [&](const RefinementResult& stage) {
    iterations += stage.iterations;
    solves += stage.solves;
    seconds += stage.solve_seconds;
  };
  if (result.joint) add(*result.joint);
  if (result.ml) add(*result.ml);
  if (result.gyro) add(*result.gyro);
  out << "loss " << LossName(options.refinement.loss) << " at "
      << options.refinement.loss_scale << " sigma; solver: " << iterations
      << " iterations in " << solves << " solves, " << Format("%.3f s", seconds)
      << Format(" (covariance %.3f s)\n", r.covariance_seconds);
}

// The groups' spreads, the figure survey instruments are judged by.
void PrintSurvey(const Survey& survey, std::ostream& out) {
  out << "survey: within-group spread (deg; norm of the per-axis std of the "
         "pointing direction), groups "
      << (survey.groups_fitted ? "fitted" : "scored only") << "\n";
  if (std::isfinite(survey.tilt_deg[0])) {
    const Eigen::Vector3d& p = survey.pointing_axis;
    out << "  pointing axis (accelerometer frame): " << Format("%.5f", p[0])
        << " " << Format("%.5f", p[1]) << " " << Format("%.5f", p[2])
        << ", tilted from the named axis by "
        << Format("%.3f +- %.3f", survey.tilt_deg[0], survey.tilt_sigma_deg[0])
        << " and "
        << Format("%.3f +- %.3f", survey.tilt_deg[1], survey.tilt_sigma_deg[1])
        << " deg\n";
  }
  const auto figure = [](double v) {
    return std::isfinite(v) ? Format("%.3f", v) : std::string("-");
  };
  for (const SurveyGroup& g : survey.groups) {
    out << "  " << g.name << " (" << g.shots << " shots): "
        << figure(g.spread_deg) << ", held out " << figure(g.held_out_spread_deg)
        << "\n";
  }
  out << "  mean: " << figure(survey.spread_deg) << ", held out "
      << figure(survey.held_out_spread_deg);
  if (std::isfinite(survey.group_misfit)) {
    out << "; group residuals spread "
        << Format("%.3g", std::sqrt(survey.group_misfit))
        << " x their noise (sum of squares per degree of freedom "
        << Format("%.3g", survey.group_misfit) << ")";
  }
  out << "\n\n";
}

}  // namespace

void PrintSummary(const CalibrationResult& result,
                  const CalibrationOptions& options, std::ostream& out) {
  const SampleSelection& selection = result.selection;
  out << "fieldcal calibration  method " << MethodName(result.method)
      << "  gauge " << GaugeName(result.calibration.gauge) << "  samples "
      << selection.num_used();
  if (result.refinement()) out << " (" << result.rejected.size() << " rejected)";
  if (result.survey) {
    int grouped = 0;
    for (const SurveyGroup& g : result.survey->groups) grouped += g.shots;
    out << "\nsamples: " << result.survey->shots.size()
        << " survey shots, each one still reading: "
        << result.survey->shots.size() - grouped << " free, " << grouped
        << " in " << result.survey->groups.size() << " groups\n";
  } else {
    out << "\nsamples: " << selection.num_still << " still in "
        << selection.intervals.size() << " intervals, "
        << selection.num_saturated << " with clipped readings\n";
  }
  if (result.first_num_still) {
    out << "  (judged through the accelerometer's own ellipsoid fit; its raw "
           "norms found "
        << *result.first_num_still << " still)\n";
  }
  if (!selection.note.empty()) out << selection.note << "\n";
  if (!result.full_models_failed.empty()) {
    out << "models chosen (as --model auto): with the full models "
        << result.full_models_failed << "\n";
  }
  if (const std::optional<Decoupling>& d = result.decoupling) {
    const char* held = d->magnetometer_held ? "magnetometer" : "accelerometer";
    out << "decoupled: the " << held
        << " from its own norm (the joint's dot products pulled "
        << (d->magnetometer_held ? "the accelerometer" : "it")
        << ": norm pull " << Format("%.3g", d->acc_pull.statistic)
        << (d->magnetometer_held
                ? ", while the magnetometer fits its own: motion taken as "
                  "still, most likely), the accelerometer"
                : "), the magnetometer")
        << " and the angle refitted with it held";
    if (result.calibration.gauge != options.two_step.gauge) {
      out << "; gauge " << GaugeName(result.calibration.gauge) << ", not "
          << GaugeName(options.two_step.gauge) << ": the " << held
          << "'s own fit is upper triangular";
    }
    out << "\n";
  }
  out << "\n";
  PrintParameters(result, out);
  PrintResiduals(result, out);
  if (result.refinement()) PrintRefinement(result, options, out);
  if (result.model_choice) PrintChoice(*result.model_choice, out);
  if (result.survey) PrintSurvey(*result.survey, out);
  PrintDiagnosis(result.diagnosis, out);
}

}  // namespace fieldcal::apps
