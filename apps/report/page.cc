#include "apps/report/page.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>
#include <optional>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/derived.h"
#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/survey.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/plot/svg.h"

namespace fieldcal::apps::report {
namespace {

// Everything the page shows.
struct ReportInput {
  std::string calibration_path;
  std::string input_path;
  nlohmann::json file;  // the calibration file as read
  Calibration calibration;
  std::optional<Uncertainty> uncertainty;
  // Sigmas the data do not support (the file's uncertainty.without_sigma).
  std::vector<std::string> without_sigma;
  // Raw-noise stddev per axis used to normalise the residuals.
  double mag_noise = 0.0;
  double acc_noise = 0.0;
  bool noise_from_file = false;  // else estimated here from the residuals
  const io::Recording* recording = nullptr;
  const SampleSelection* selection = nullptr;
  Diagnosis diagnosis;
  std::optional<SurveyOptions> survey;  // the file's pointing axis
};

// Points drawn per scatter plot and per time series, at most: enough to
// see the shape, small enough for a light page.
constexpr int kMaxPoints = 1500;
constexpr int kMaxSeries = 2500;
// Histogram of normalised residuals: range and bin width, in sigmas.
constexpr double kHistogramLimit = 5.0;
constexpr double kBinWidth = 0.25;

const char* const kRaw = "#8c8c8c";
const char* const kCalibrated = "#1f77b4";
const char* const kStill = "#ff7f0e";
const char* const kFit = "#d62728";

// printf of one value; "n/a" for a value without data (NaN).
std::string Format(const char* format, double v) {
  if (std::isnan(v)) return "n/a";
  char text[64];
  std::snprintf(text, sizeof text, format, v);
  return text;
}

// Every k-th index so that at most `limit` remain.
std::vector<int> Decimate(int n, int limit) {
  const int step = std::max(1, (n + limit - 1) / limit);
  std::vector<int> out;
  for (int i = 0; i < n; i += step) out.push_back(i);
  return out;
}

std::string Section(const std::string& id, const std::string& title,
                    const std::string& body) {
  return "<section id=\"" + id + "\"><h2>" + Escape(title) + "</h2>\n" + body +
         "</section>\n";
}

std::string List(const std::vector<std::string>& items) {
  if (items.empty()) return "<p>none</p>\n";
  std::string s = "<ul>";
  for (const std::string& item : items) s += "<li>" + Escape(item) + "</li>";
  return s + "</ul>\n";
}

// One projection of raw or calibrated readings with the fitted outline:
// the shadow of the ellipsoid |K (u - b)| = norm on the plane (i, j), i.e.
// P b + norm * L (cos t, sin t) with L L^T = P K^-1 K^-T P^T.
std::string ProjectionPlot(const Samples3& points,
                           const std::vector<bool>* highlight,
                           const SensorCalibration& sensor, double norm,
                           bool calibrated, int i, int j,
                           const std::string& title, const std::string& unit) {
  const char* axes = "xyz";
  Eigen::Matrix<double, 2, 3> P = Eigen::Matrix<double, 2, 3>::Zero();
  P(0, i) = 1;
  P(1, j) = 1;
  const Eigen::Matrix3d S = calibrated ? Eigen::Matrix3d::Identity()
                                       : Eigen::Matrix3d(sensor.K.inverse());
  const Eigen::Vector2d centre =
      calibrated ? Eigen::Vector2d::Zero() : Eigen::Vector2d(P * sensor.b);
  const Eigen::Matrix2d shape = P * S * S.transpose() * P.transpose();
  const Eigen::Matrix2d L = Eigen::LLT<Eigen::Matrix2d>(shape).matrixL();
  std::vector<Eigen::Vector2d> outline;
  for (int k = 0; k <= 180; ++k) {
    const double t = 2 * M_PI * k / 180;
    outline.push_back(centre +
                      norm * L * Eigen::Vector2d(std::cos(t), std::sin(t)));
  }
  std::vector<double> xs, ys;
  for (const Eigen::Vector2d& p : outline) {
    xs.push_back(p.x());
    ys.push_back(p.y());
  }
  std::vector<Eigen::Vector2d> plain, marked;
  for (int k : Decimate(static_cast<int>(points.cols()), kMaxPoints)) {
    const Eigen::Vector2d p(points(i, k), points(j, k));
    xs.push_back(p.x());
    ys.push_back(p.y());
    (highlight != nullptr && (*highlight)[k] ? marked : plain).push_back(p);
  }
  Plot plot(360, 320, RangeOf(xs), RangeOf(ys), /*equal_aspect=*/true);
  plot.Title(title);
  plot.Labels(std::string(1, axes[i]) + " (" + unit + ")",
              std::string(1, axes[j]) + " (" + unit + ")");
  plot.Points(plain, calibrated ? kCalibrated : kRaw);
  if (!marked.empty()) plot.Points(marked, kStill);
  plot.Line(outline, kFit, 1.5);
  if (highlight != nullptr) {
    plot.Legend("still", kStill);
    plot.Legend("moving", calibrated ? kCalibrated : kRaw);
  }
  return plot.Svg();
}

std::string SensorPoints(const std::string& name, const Samples3& raw,
                         const std::vector<bool>* highlight,
                         const SensorCalibration& sensor, double norm) {
  const int planes[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  const Samples3 calibrated = sensor.Apply(raw);
  std::string s = "<h3>" + Escape(name) + "</h3><div class=\"row\">";
  for (const auto& p : planes) {
    s += ProjectionPlot(raw, highlight, sensor, norm, false, p[0], p[1],
                        name + " raw, with the fitted ellipsoid", "raw");
  }
  s += "</div><div class=\"row\">";
  for (const auto& p : planes) {
    s += ProjectionPlot(
        calibrated, highlight, sensor, norm, true, p[0], p[1],
        name + " calibrated, with |v| = " + Format("%.4g", norm), "out");
  }
  return s + "</div>\n";
}

std::string Histogram(const std::vector<double>& values,
                      const std::string& title) {
  const int bins = static_cast<int>(2 * kHistogramLimit / kBinWidth);
  std::vector<int> counts(bins, 0);
  int beyond = 0;
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    // The bin as a double: a residual of 1e300 sigmas has no int bin.
    const double b = std::floor((v + kHistogramLimit) / kBinWidth);
    if (b < 0 || b >= bins) {
      ++beyond;
    } else {
      ++counts[static_cast<int>(b)];
    }
  }
  const double n = std::max<size_t>(1, values.size());
  double top = 0.45;  // above the normal density's peak
  for (int c : counts) top = std::max(top, c / n / kBinWidth);
  Plot plot(360, 260, {-kHistogramLimit, kHistogramLimit}, {0, 1.08 * top});
  plot.Title(title);
  plot.Labels("normalised residual (sigmas)", "density");
  for (int b = 0; b < bins; ++b) {
    const double x0 = -kHistogramLimit + b * kBinWidth;
    plot.Rect(x0, 0, x0 + kBinWidth, counts[b] / n / kBinWidth, kCalibrated,
              "#fff");
  }
  std::vector<Eigen::Vector2d> normal;
  for (double x = -kHistogramLimit; x <= kHistogramLimit; x += 0.05) {
    normal.emplace_back(x, std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI));
  }
  plot.Line(normal, kFit, 1.5);
  plot.Legend("N(0, 1)", kFit);
  plot.Text(-kHistogramLimit + 0.2, 1.0 * top,
            std::to_string(values.size()) + " samples, " +
                std::to_string(beyond) + " beyond 5",
            "start");
  return plot.Svg();
}

std::string ResidualsSection(const ReportInput& in) {
  const SelectedSamples& fit = in.selection->fit;
  const NoiseModel noise{in.mag_noise, in.acc_noise, in.calibration.field_norm,
                         in.calibration.gravity_norm};
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(fit.mag, fit.acc, in.calibration, noise);
  std::vector<double> families[3];
  for (int i = 0; i < r.cols(); ++i) {
    families[kFieldNorm].push_back(r(kFieldNorm, i));
    if (!fit.acc_used[i]) continue;
    families[kGravityNorm].push_back(r(kGravityNorm, i));
    families[kDotProduct].push_back(r(kDotProduct, i));
  }
  std::string s =
      "<p>Each residual divided by its own first-order standard "
      "deviation (Sampson distance) with noise levels magnetometer " +
      Format("%.4g", in.mag_noise) + ", accelerometer " +
      Format("%.4g", in.acc_noise) + " raw units (" +
      (in.noise_from_file ? "from the calibration file"
                          : "estimated here, robustly") +
      "). Gravity norm and dot product: still samples only.</p>"
      "<div class=\"row\">";
  s += Histogram(families[kFieldNorm], "field norm");
  s += Histogram(families[kGravityNorm], "gravity norm");
  s += Histogram(families[kDotProduct], "dot product");
  return s + "</div>\n";
}

std::string TimeSection(const ReportInput& in) {
  const SelectedSamples& fit = in.selection->fit;
  const Eigen::VectorXd& time = in.recording->time;
  const bool has_time = time.size() > 0;
  const Samples3 v_m = in.calibration.mag.Apply(fit.mag);
  const Samples3 v_a = in.calibration.acc.Apply(fit.acc);
  const double raw_mean = fit.mag.colwise().norm().mean();
  std::vector<Eigen::Vector2d> raw_norm, cal_norm, raw_angle, cal_angle,
      still_angle;
  std::vector<double> ts, norms, angles;
  const auto angle = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return AngleRad(a, b) * kRadToDeg;
  };
  for (int k : Decimate(static_cast<int>(fit.mag.cols()), kMaxSeries)) {
    const double t = has_time ? time[fit.source[k]] : fit.source[k];
    const double raw_dev = 100 * (fit.mag.col(k).norm() / raw_mean - 1);
    const double cal_dev =
        100 * (v_m.col(k).norm() / in.calibration.field_norm - 1);
    raw_norm.emplace_back(t, raw_dev);
    cal_norm.emplace_back(t, cal_dev);
    raw_angle.emplace_back(t, angle(fit.mag.col(k), fit.acc.col(k)));
    (fit.acc_used[k] ? still_angle : cal_angle)
        .emplace_back(t, angle(v_m.col(k), v_a.col(k)));
    ts.push_back(t);
    norms.insert(norms.end(), {raw_dev, cal_dev});
    angles.push_back(raw_angle.back().y());
  }
  angles.push_back(0);
  angles.push_back(180);
  const std::string x_label = has_time ? "time (s)" : "sample";
  Plot norm_plot(1100, 260, RangeOf(ts, 0.01), RangeOf(norms));
  norm_plot.Title(
      "field norm, relative to its mean (raw) or to H (calibrated)");
  norm_plot.Labels(x_label, "deviation (%)");
  norm_plot.Line(raw_norm, kRaw, 1.0);
  norm_plot.Line(cal_norm, kCalibrated, 1.2);
  norm_plot.Legend("raw", kRaw);
  norm_plot.Legend("calibrated", kCalibrated);
  Plot angle_plot(1100, 260, RangeOf(ts, 0.01), RangeOf(angles, 0.0));
  angle_plot.Title("angle between field and specific force");
  angle_plot.Labels(x_label, "angle (deg)");
  angle_plot.Points(raw_angle, kRaw, 1.0, 0.5);
  angle_plot.Points(cal_angle, kCalibrated, 1.0, 0.5);
  angle_plot.Points(still_angle, kStill, 1.4, 0.9);
  angle_plot.Legend("raw", kRaw);
  angle_plot.Legend("calibrated, moving", kCalibrated);
  angle_plot.Legend("calibrated, still", kStill);
  return norm_plot.Svg() + angle_plot.Svg();
}

std::string CoverageMap(const Coverage& c, const std::string& title) {
  Plot plot(540, 300, {0, 360}, {-1, 1});
  plot.Title(title + Format(": %.0f %% of directions seen", 100 * c.fraction));
  plot.Labels("azimuth (deg, from +x towards +y)", "z (sine of elevation)");
  int most = 1;
  for (int n : c.counts) most = std::max(most, n);
  for (int band = 0; band < c.bands; ++band) {
    for (int sector = 0; sector < c.sectors; ++sector) {
      const int cell = band * c.sectors + sector;
      std::string fill = c.seen[cell] ? "#dcebdc" : "#f2c4c4";
      if (c.counts[cell] > 0) {
        // Darker blue for more samples (square root: a long tail).
        const double f = std::sqrt(double(c.counts[cell]) / most);
        const int level = static_cast<int>(200 - 150 * f);
        char color[16];
        std::snprintf(color, sizeof color, "#%02x%02xff", level, level + 30);
        fill = color;
      }
      plot.Rect(360.0 * sector / c.sectors, -1 + 2.0 * band / c.bands,
                360.0 * (sector + 1) / c.sectors,
                -1 + 2.0 * (band + 1) / c.bands, fill, "#ffffff");
    }
  }
  plot.Legend("samples", "#3250ff");
  plot.Legend("near a sample", "#dcebdc");
  plot.Legend("never seen", "#f2c4c4");
  return plot.Svg();
}

std::string ParameterTable(const ReportInput& in) {
  const CalibrationBlocks blocks =
      CalibrationBlocks::FromCalibration(in.calibration);
  const std::vector<std::string> names = blocks.Names();
  const Eigen::VectorXd values = blocks.Pack();
  const bool has_sigma = in.uncertainty && in.uncertainty->names == names;
  const Eigen::VectorXd sigma =
      has_sigma ? in.uncertainty->Stddev()
                : Eigen::VectorXd::Constant(values.size(), NAN);
  std::string s = "<div class=\"row\"><table><tr><th>parameter (gauge " +
                  std::string(GaugeName(in.calibration.gauge)) +
                  ")</th><th>value</th><th>&plusmn; one sigma</th></tr>";
  const auto row = [&](const std::string& name, double value, double stddev) {
    const bool shown =
        !std::isnan(stddev) && std::count(in.without_sigma.begin(),
                                          in.without_sigma.end(), name) == 0;
    s += "<tr><td>" + Escape(name) + "</td><td>" + Format("%.6g", value) +
         "</td><td>" + (shown ? Format("%.3g", stddev) : "&ndash;") +
         "</td></tr>";
  };
  for (size_t i = 0; i < names.size(); ++i) row(names[i], values[i], sigma[i]);
  s += "</table><table><tr><th>derived</th><th>value</th><th>&plusmn; one "
       "sigma</th></tr>";
  for (const DerivedQuantity& q : DeriveQuantities(
           in.calibration, has_sigma ? &*in.uncertainty : nullptr)) {
    row(q.name, q.value, q.stddev);
  }
  s += "</table></div>";
  if (!has_sigma) {
    s += "<p>No covariance in the calibration file (the two-step method "
         "writes none).</p>";
  } else if (!in.without_sigma.empty()) {
    s += "<p>No sigma where the diagnosis finds errors the covariance omits "
         "(the file's <code>uncertainty.without_sigma</code>).</p>";
  }
  return s + "\n";
}

std::string DiagnosisSection(const ReportInput& in) {
  const Diagnosis& d = in.diagnosis;
  const Consistency& c = d.consistency;
  std::string s = "<p class=\"verdict " + std::string(VerdictName(d.verdict)) +
                  "\">verdict: " + VerdictName(d.verdict) + "</p>";
  s += "<table><tr><th>criterion</th><th>value</th></tr>";
  const auto row = [&](const std::string& name, const std::string& value) {
    s += "<tr><td>" + Escape(name) + "</td><td>" + Escape(value) + "</td></tr>";
  };
  row("magnetometer coverage",
      Format("%.1f %%", 100 * d.mag_coverage.fraction));
  row("accelerometer coverage (still)",
      Format("%.1f %%", 100 * d.acc_coverage.fraction));
  row("samples / with gravity residuals",
      std::to_string(d.samples) + " / " + std::to_string(d.acc_samples));
  row("clipped samples", std::to_string(in.selection->num_saturated));
  row("field norm spread (stddev / mean)",
      Format("%.2f %%", 100 * c.field_norm_spread));
  row("gravity norm spread, still",
      Format("%.2f %%", 100 * c.gravity_norm_spread));
  row("field-gravity angle, still", Format("%.2f", c.angle_mean_deg) + " +- " +
                                        Format("%.2f deg", c.angle_spread_deg));
  row("outliers (robust loss)", Format("%.1f %%", 100 * d.outlier_fraction));
  for (const ParameterDetermination& p : d.weakest) {
    row("weak: " + p.name,
        Format("%.2g %% (one sigma / scale)", 100 * p.relative_stddev));
  }
  s += "</table><h3>Reasons</h3>" + List(d.reasons) + "<h3>What to do</h3>" +
       List(d.advice);
  if (!in.selection->note.empty())
    s += "<p>" + Escape(in.selection->note) + "</p>";
  return s;
}

const char* const kStyle =
    "body{font-family:sans-serif;margin:16px;color:#222;max-width:1180px}"
    "h1{font-size:22px}h2{font-size:18px;border-bottom:1px solid #ccc;"
    "margin-top:28px}h3{font-size:14px;margin:10px 0 4px}"
    ".row{display:flex;flex-wrap:wrap;gap:8px;align-items:flex-start}"
    "table{border-collapse:collapse;font-size:12px;margin:4px 16px 8px 0}"
    "td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}"
    ".verdict{font-size:18px;font-weight:bold;display:inline-block;"
    "padding:4px 12px;border-radius:4px}.good{background:#c8e6c9}"
    ".usable{background:#ffe0b2}.poor{background:#ffcdd2}"
    "p,li{font-size:13px}";

// Survey groups, one colour each (cycled).
const char* const kGroupColours[] = {"#1f77b4", "#ff7f0e", "#2ca02c",
                                     "#d62728", "#9467bd", "#8c564b"};

// The shots of each group under `calibration` as offsets from the group's
// mean direction, degrees: x the azimuth's offset times the cosine of the
// inclination (an angle across the line of sight), y the inclination's; so
// every group's spread shows on one scale.
std::string GroupPlot(const ReportInput& in, const Calibration& calibration,
                      const std::string& title) {
  const io::Recording& r = *in.recording;
  const std::vector<std::vector<int>> members =
      GroupMembers(r.group, static_cast<int>(r.group_names.size()), {});
  std::vector<std::vector<Eigen::Vector2d>> offsets(members.size());
  std::vector<std::string> labels(members.size());
  std::vector<double> xs, ys;
  for (size_t g = 0; g < members.size(); ++g) {
    std::vector<Eigen::Vector3d> w;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int i : members[g]) {
      w.push_back(ShotDirection(calibration, r.mag.col(i), r.acc.col(i),
                                *in.survey));
      mean += w.back();
    }
    double mean_azimuth, mean_inclination;
    AzimuthInclinationDeg(mean.normalized(), &mean_azimuth, &mean_inclination);
    for (const Eigen::Vector3d& shot : w) {
      double azimuth, inclination;
      AzimuthInclinationDeg(shot, &azimuth, &inclination);
      const Eigen::Vector2d offset(
          std::remainder(azimuth - mean_azimuth, 360.0) *
              std::cos(mean_inclination / kRadToDeg),
          inclination - mean_inclination);
      offsets[g].push_back(offset);
      xs.push_back(offset.x());
      ys.push_back(offset.y());
    }
    labels[g] = r.group_names[g] + ": spread " +
                Format("%.3f", GroupSpreadDeg(w)) + " deg";
  }
  Plot plot(360, 340, RangeOf(xs), RangeOf(ys), /*equal_aspect=*/true);
  plot.Title(title);
  plot.Labels("azimuth offset x cos(inclination) (deg)",
              "inclination offset (deg)");
  for (size_t g = 0; g < members.size(); ++g) {
    const char* colour = kGroupColours[g % std::size(kGroupColours)];
    plot.Points(offsets[g], colour);
    plot.Legend(labels[g], colour);
  }
  return plot.Svg();
}

// The survey groups before (the raw readings) and after the calibration,
// both along the file's pointing axis.
std::string SurveySection(const ReportInput& in) {
  Calibration raw;
  raw.gauge = in.calibration.gauge;
  return "<p>Each group's shots point at one target. Their directions along "
         "the calibration's pointing axis, as offsets from the group's mean "
         "(the spread is the norm of the per-component standard "
         "deviation).</p><div class=\"row\">" +
         GroupPlot(in, raw, "before: the raw readings") +
         GroupPlot(in, in.calibration, "after: calibrated") + "</div>";
}

std::string RenderReport(const ReportInput& in) {
  const SelectedSamples& fit = in.selection->fit;
  const std::string method =
      in.file.contains("method") && in.file["method"].is_string()
          ? in.file["method"].get<std::string>()
          : "unknown";
  std::string page =
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
      "<title>fieldcal report</title><style>" +
      std::string(kStyle) +
      "</style></head><body>\n<h1>fieldcal calibration report</h1>\n"
      "<p>calibration <code>" +
      Escape(in.calibration_path) + "</code> (method " + Escape(method) +
      ", gauge " + GaugeName(in.calibration.gauge) + ") on <code>" +
      Escape(in.input_path) + "</code>: " + std::to_string(fit.mag.cols()) +
      " samples, " + std::to_string(in.selection->num_still) + " still in " +
      std::to_string(in.selection->intervals.size()) + " intervals, " +
      std::to_string(in.selection->num_saturated) + " clipped.</p>\n";
  page += Section("diagnosis", "Diagnosis", DiagnosisSection(in));
  page += Section(
      "points", "Raw and calibrated points",
      "<p>Projections on the three coordinate planes. Red: the fitted "
      "ellipsoid's outline (raw) and the sphere of the nominal norm "
      "(calibrated). At most " +
          std::to_string(kMaxPoints) + " points per plot.</p>" +
          SensorPoints("magnetometer", fit.mag, nullptr, in.calibration.mag,
                       in.calibration.field_norm) +
          SensorPoints("accelerometer", fit.acc, &fit.acc_used,
                       in.calibration.acc, in.calibration.gravity_norm));
  page += Section("residuals", "Normalised residuals", ResidualsSection(in));
  page += Section("time", "Field norm and angle along time", TimeSection(in));
  page += Section(
      "coverage", "Coverage of directions",
      "<p>Calibrated directions on an equal-area map (every cell the same "
      "solid angle). Accelerometer: still samples only.</p><div "
      "class=\"row\">" +
          CoverageMap(in.diagnosis.mag_coverage, "magnetometer") +
          CoverageMap(in.diagnosis.acc_coverage, "accelerometer") + "</div>");
  if (in.survey && !in.recording->group.empty()) {
    page += Section("survey", "Survey groups", SurveySection(in));
  }
  page += Section("parameters", "Parameters", ParameterTable(in));
  return page + "</body></html>\n";
}

// MadSigma of the values; 1 when there are none.
double RobustScale(const std::vector<double>& values) {
  if (values.empty()) return 1.0;
  return MadSigma(Eigen::Map<const Eigen::VectorXd>(
      values.data(), static_cast<Eigen::Index>(values.size())));
}

// The number at file.group.key; nullopt when the file has none there.
// InvalidInput naming the key when it is not a finite number.
StatusOr<std::optional<double>> OptionalNumber(const nlohmann::json& file,
                                               const std::string& group,
                                               const std::string& key,
                                               const std::string& path) {
  if (!file.contains(group) || !file.at(group).is_object() ||
      !file.at(group).contains(key)) {
    return std::optional<double>();
  }
  const nlohmann::json& value = file.at(group).at(key);
  if (!value.is_number() || !std::isfinite(value.get<double>())) {
    return InvalidInput(path + ": '" + group + "." + key +
                        "' is not a finite number");
  }
  return std::optional<double>(value.get<double>());
}

// Noise levels from the file (noise.mag and noise.acc, both positive), else
// from the residuals (the normalised residual with unit sigma is in raw
// units).
Status SetNoise(const SelectedSamples& fit, ReportInput* in) {
  StatusOr<std::optional<double>> mag =
      OptionalNumber(in->file, "noise", "mag", in->calibration_path);
  if (!mag.ok()) return mag.status();
  StatusOr<std::optional<double>> acc =
      OptionalNumber(in->file, "noise", "acc", in->calibration_path);
  if (!acc.ok()) return acc.status();
  if (mag->has_value() && acc->has_value()) {
    if (!(**mag > 0) || !(**acc > 0)) {
      return InvalidInput(in->calibration_path +
                          ": noise.mag and noise.acc must be positive");
    }
    in->mag_noise = **mag;
    in->acc_noise = **acc;
    in->noise_from_file = true;
    return Status::Ok();
  }
  const NoiseModel unit{1.0, 1.0, in->calibration.field_norm,
                        in->calibration.gravity_norm};
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(fit.mag, fit.acc, in->calibration, unit);
  std::vector<double> field, gravity;
  for (int i = 0; i < r.cols(); ++i) {
    field.push_back(r(kFieldNorm, i));
    if (fit.acc_used[i]) gravity.push_back(r(kGravityNorm, i));
  }
  in->mag_noise = std::max(1e-12, RobustScale(field));
  in->acc_noise = std::max(1e-12, RobustScale(gravity));
  return Status::Ok();
}

// The file's samples.rejected plus samples.init_rejected (0 for one it
// lacks). InvalidInput unless each is a whole number from 0 to INT_MAX and
// so is their sum.
StatusOr<int> RejectedCount(const nlohmann::json& file,
                            const std::string& path) {
  double total = 0;
  for (const std::string key : {"rejected", "init_rejected"}) {
    StatusOr<std::optional<double>> count =
        OptionalNumber(file, "samples", key, path);
    if (!count.ok()) return count.status();
    const double n = count->value_or(0.0);
    if (!(n >= 0 && n <= std::numeric_limits<int>::max()) ||
        n != std::floor(n)) {
      return InvalidInput(path + ": 'samples." + key + "' is not a count");
    }
    total += n;
  }
  if (total > std::numeric_limits<int>::max()) {
    return InvalidInput(path + ": 'samples.rejected' and "
                               "'samples.init_rejected' add up beyond a count");
  }
  return static_cast<int>(total);
}

}  // namespace

StatusOr<std::string> BuildReport(const nlohmann::json& file,
                                  const std::string& calibration_path,
                                  const io::Recording& recording,
                                  const std::string& input_path,
                                  const SelectionOptions& selection_options) {
  StatusOr<Calibration> calibration =
      io::CalibrationFromJson(file, calibration_path);
  if (!calibration.ok()) return calibration.status();
  StatusOr<std::optional<Uncertainty>> uncertainty =
      io::UncertaintyFromJson(file, calibration_path);
  if (!uncertainty.ok()) return uncertainty.status();
  // The page plots the raw readings as well as the calibrated ones.
  if (Status s = io::CheckFiniteReadings(*calibration, recording, input_path);
      !s.ok()) {
    return s;
  }
  StatusOr<SampleSelection> selection =
      SelectFromRecording(recording, selection_options);
  if (!selection.ok()) return selection.status();
  const SelectedSamples& fit = selection->fit;
  if (fit.mag.cols() == 0) return InvalidInput(input_path + ": no samples");

  ReportInput in;
  in.calibration_path = calibration_path;
  in.input_path = input_path;
  in.file = file;
  in.calibration = *calibration;
  in.uncertainty = *uncertainty;
  StatusOr<std::vector<std::string>> without_sigma =
      io::WithoutSigmaFromJson(file, calibration_path);
  if (!without_sigma.ok()) return without_sigma.status();
  in.without_sigma = *without_sigma;
  if (in.uncertainty &&
      in.uncertainty->names !=
          CalibrationBlocks::FromCalibration(in.calibration).Names()) {
    in.uncertainty.reset();  // another gauge's parameters: not shown
  }
  StatusOr<std::optional<SurveyOptions>> survey =
      io::SurveyAxisFromJson(file, calibration_path);
  if (!survey.ok()) return survey.status();
  in.survey = *survey;
  in.recording = &recording;
  in.selection = &*selection;
  if (Status s = SetNoise(fit, &in); !s.ok()) return s;
  const StatusOr<int> rejected = RejectedCount(file, calibration_path);
  if (!rejected.ok()) return rejected.status();
  DiagnosisOptions diagnosis;
  diagnosis.offer_model_choice = !in.survey.has_value();
  in.diagnosis =
      DiagnoseFit(*selection, {}, in.calibration,
                  in.uncertainty ? &*in.uncertainty : nullptr, *rejected,
                  diagnosis);
  return RenderReport(in);
}

}  // namespace fieldcal::apps::report
