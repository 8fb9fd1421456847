#include "benchmarks/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>

namespace fieldcal::benchmarks {
namespace {

const char* const kPalette[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e",
                                "#9467bd", "#8c564b", "#17becf", "#7f7f7f"};
constexpr char kDash[] = "6,4";

// Axis range of the data: whole decades on a log axis; on a linear one a
// little padded, from 0 when the data are positive and start near it.
apps::report::Range AxisRange(const std::vector<double>& values, bool log) {
  std::vector<double> shown;
  for (double v : values) {
    if (std::isfinite(v) && (!log || v > 0)) shown.push_back(v);
  }
  if (shown.empty())
    return log ? apps::report::Range{1, 10} : apps::report::Range{0, 1};
  const auto [lo, hi] = std::minmax_element(shown.begin(), shown.end());
  if (log) {
    const double a = std::pow(10.0, std::floor(std::log10(*lo)));
    const double b = std::pow(10.0, std::ceil(std::log10(*hi) - 1e-12));
    return {a, std::max(b, 10 * a)};
  }
  apps::report::Range range = apps::report::RangeOf(shown, 0.03);
  if (*lo >= 0 && *lo < 0.5 * *hi) range.min = 0.0;
  return range;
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
  apps::report::Plot svg(plot.width, plot.height, AxisRange(xs, plot.log_x),
                         AxisRange(ys, /*log=*/false));
  if (plot.log_x) svg.LogX();
  svg.LegendCorner(plot.legend);
  svg.Title(plot.title);
  svg.Labels(plot.x_label, plot.y_label);
  for (size_t k = 0; k < plot.series.size(); ++k) {
    const Series& s = plot.series[k];
    const std::string colour =
        s.colour.empty() ? kPalette[k % std::size(kPalette)] : s.colour;
    std::vector<Eigen::Vector2d> points;
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (plot.log_x && !(s.x[i] > 0)) continue;
      points.emplace_back(s.x[i], s.y[i]);
    }
    svg.Line(points, colour, 1.6, s.dashed ? kDash : "");
    svg.Legend(s.label, colour, s.dashed ? kDash : "solid");
  }
  return svg.Svg(/*standalone=*/true);
}

}  // namespace fieldcal::benchmarks
