#include "benchmarks/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace fieldcal::benchmarks {
namespace {

// Margins of the plotting area, pixels.
constexpr double kLeft = 78, kRight = 20, kTop = 36, kBottom = 56;
constexpr int kTargetTicks = 6;
// Width of a character of the 12 px sans-serif labels, for sizing the legend.
constexpr double kCharWidth = 6.8;
const char* const kPalette[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e",
                                "#9467bd", "#8c564b", "#17becf", "#7f7f7f"};

std::string Escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string Number(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.4g", value);
  return buffer;
}

// "Nice" tick positions covering [lo, hi].
std::vector<double> LinearTicks(double lo, double hi) {
  const double raw = (hi - lo) / kTargetTicks;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (double factor : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    step = factor * magnitude;
    if (step >= raw) break;
  }
  std::vector<double> ticks;
  for (double t = std::ceil(lo / step) * step; t <= hi + 1e-9 * step;
       t += step) {
    ticks.push_back(std::abs(t) < 1e-12 * step ? 0.0 : t);
  }
  return ticks;
}

// Axis range: the data's, a little padded, for linear axes from 0 when the
// data are all positive and start near it.
void Range(const std::vector<double>& values, bool log, bool from_zero,
           double* lo, double* hi) {
  *lo = std::numeric_limits<double>::infinity();
  *hi = -*lo;
  for (double v : values) {
    if (!std::isfinite(v) || (log && v <= 0)) continue;
    *lo = std::min(*lo, v);
    *hi = std::max(*hi, v);
  }
  if (!std::isfinite(*lo)) {
    *lo = log ? 1.0 : 0.0;
    *hi = log ? 10.0 : 1.0;
  }
  if (log) {
    *lo = std::pow(10.0, std::floor(std::log10(*lo)));
    *hi = std::pow(10.0, std::ceil(std::log10(*hi) + 1e-12));
    if (*hi <= *lo) *hi = *lo * 10.0;
    return;
  }
  if (from_zero && *lo >= 0 && *lo < 0.5 * *hi) *lo = 0.0;
  if (*hi <= *lo) *hi = *lo + 1.0;
  const double pad = 0.03 * (*hi - *lo);
  if (*lo != 0.0) *lo -= pad;
  *hi += pad;
}

}  // namespace

Series HistogramSeries(const std::string& label,
                       const std::vector<double>& values, double lo, double hi,
                       int bins) {
  std::vector<double> count(bins, 0.0);
  const double width = (hi - lo) / bins;
  for (double v : values) {
    if (!(v >= lo && v <= hi)) continue;
    count[std::min(bins - 1, static_cast<int>((v - lo) / width))] += 1.0;
  }
  Series series;
  series.label = label;
  const double scale = 1.0 / (std::max<size_t>(1, values.size()) * width);
  series.x.push_back(lo);
  series.y.push_back(0.0);
  for (int b = 0; b < bins; ++b) {
    series.x.push_back(lo + b * width);
    series.y.push_back(count[b] * scale);
    series.x.push_back(lo + (b + 1) * width);
    series.y.push_back(count[b] * scale);
  }
  series.x.push_back(hi);
  series.y.push_back(0.0);
  return series;
}

Series CdfSeries(const std::string& label, std::vector<double> values,
                 int max_points) {
  std::sort(values.begin(), values.end());
  Series series;
  series.label = label;
  const size_t n = values.size();
  const size_t step = std::max<size_t>(1, n / std::max(1, max_points));
  for (size_t i = 0; i < n; i += step) {
    series.x.push_back(values[i]);
    series.y.push_back((i + 1) / static_cast<double>(n));
  }
  if (n > 0 && series.y.back() < 1.0) {
    series.x.push_back(values.back());
    series.y.push_back(1.0);
  }
  return series;
}

std::string RenderSvg(const Plot& plot) {
  std::vector<double> xs, ys;
  for (const Series& s : plot.series) {
    xs.insert(xs.end(), s.x.begin(), s.x.end());
    ys.insert(ys.end(), s.y.begin(), s.y.end());
  }
  double x_lo, x_hi, y_lo, y_hi;
  Range(xs, plot.log_x, /*from_zero=*/true, &x_lo, &x_hi);
  Range(ys, /*log=*/false, /*from_zero=*/true, &y_lo, &y_hi);
  const double w = plot.width - kLeft - kRight;
  const double h = plot.height - kTop - kBottom;
  const auto px = [&](double x) {
    const double t = plot.log_x ? (std::log10(x) - std::log10(x_lo)) /
                                      (std::log10(x_hi) - std::log10(x_lo))
                                : (x - x_lo) / (x_hi - x_lo);
    return kLeft + w * t;
  };
  const auto py = [&](double y) {
    return kTop + h * (1.0 - (y - y_lo) / (y_hi - y_lo));
  };

  std::ostringstream svg;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << plot.width
      << "\" height=\"" << plot.height << "\" viewBox=\"0 0 " << plot.width
      << " " << plot.height
      << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
      << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
      << "<text x=\"" << plot.width / 2
      << "\" y=\"20\" text-anchor=\"middle\""
         " font-size=\"14\">"
      << Escape(plot.title) << "</text>\n";
  // Ticks and grid.
  std::vector<double> x_ticks;
  if (plot.log_x) {
    for (double t = x_lo; t <= x_hi * 1.0001; t *= 10.0) x_ticks.push_back(t);
  } else {
    x_ticks = LinearTicks(x_lo, x_hi);
  }
  for (double t : x_ticks) {
    svg << "<line x1=\"" << px(t) << "\" y1=\"" << kTop << "\" x2=\"" << px(t)
        << "\" y2=\"" << kTop + h << "\" stroke=\"#e0e0e0\"/>\n"
        << "<text x=\"" << px(t) << "\" y=\"" << kTop + h + 16
        << "\" text-anchor=\"middle\">" << Number(t) << "</text>\n";
  }
  for (double t : LinearTicks(y_lo, y_hi)) {
    svg << "<line x1=\"" << kLeft << "\" y1=\"" << py(t) << "\" x2=\""
        << kLeft + w << "\" y2=\"" << py(t) << "\" stroke=\"#e0e0e0\"/>\n"
        << "<text x=\"" << kLeft - 6 << "\" y=\"" << py(t) + 4
        << "\" text-anchor=\"end\">" << Number(t) << "</text>\n";
  }
  svg << "<rect x=\"" << kLeft << "\" y=\"" << kTop << "\" width=\"" << w
      << "\" height=\"" << h << "\" fill=\"none\" stroke=\"black\"/>\n"
      << "<text x=\"" << kLeft + w / 2 << "\" y=\"" << plot.height - 14
      << "\" text-anchor=\"middle\">" << Escape(plot.x_label) << "</text>\n"
      << "<text transform=\"translate(18," << kTop + h / 2
      << ") rotate(-90)\" text-anchor=\"middle\">" << Escape(plot.y_label)
      << "</text>\n";
  // Series, clipped to the plotting area.
  svg << "<clipPath id=\"area\"><rect x=\"" << kLeft << "\" y=\"" << kTop
      << "\" width=\"" << w << "\" height=\"" << h << "\"/></clipPath>\n";
  std::vector<std::string> colours;
  for (size_t k = 0; k < plot.series.size(); ++k) {
    const Series& s = plot.series[k];
    colours.push_back(s.colour.empty() ? kPalette[k % std::size(kPalette)]
                                       : s.colour);
    svg << "<polyline clip-path=\"url(#area)\" fill=\"none\" stroke=\""
        << colours[k] << "\" stroke-width=\"1.6\""
        << (s.dashed ? " stroke-dasharray=\"6,4\"" : "") << " points=\"";
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) ||
          (plot.log_x && s.x[i] <= 0)) {
        continue;
      }
      svg << Number(px(s.x[i])) << "," << Number(py(s.y[i])) << " ";
    }
    svg << "\"/>\n";
  }
  // Legend, top right, on a white box sized by the longest label.
  size_t longest = 0;
  for (const Series& s : plot.series)
    longest = std::max(longest, s.label.size());
  const double legend_width = 44 + kCharWidth * longest;
  const double x0 = kLeft + w - legend_width - 8;
  svg << "<rect x=\"" << x0 << "\" y=\"" << kTop + 6 << "\" width=\""
      << legend_width << "\" height=\"" << 8 + 18 * plot.series.size()
      << "\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#c0c0c0\"/>\n";
  for (size_t k = 0; k < plot.series.size(); ++k) {
    const double y = kTop + 22 + 18 * k;
    svg << "<line x1=\"" << x0 + 8 << "\" y1=\"" << y - 4 << "\" x2=\""
        << x0 + 33 << "\" y2=\"" << y - 4 << "\" stroke=\"" << colours[k]
        << "\" stroke-width=\"2\""
        << (plot.series[k].dashed ? " stroke-dasharray=\"6,4\"" : "")
        << "/>\n<text x=\"" << x0 + 40 << "\" y=\"" << y << "\">"
        << Escape(plot.series[k].label) << "</text>\n";
  }
  svg << "</svg>\n";
  return svg.str();
}

}  // namespace fieldcal::benchmarks
