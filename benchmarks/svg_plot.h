// The benchmark figures as line plots (drawn by fieldcal/plot/svg.h): axes with
// ticks, several named series, a legend. Output is a self-contained SVG file
// any browser shows.
#pragma once

#include <string>
#include <vector>

#include "fieldcal/plot/svg.h"

namespace fieldcal::benchmarks {

struct Series {
  std::string label;
  std::vector<double> x;
  std::vector<double> y;
  std::string colour;  ///< SVG colour; empty: from the palette
  bool dashed = false;
};

struct Plot {
  std::string title;
  std::string x_label;
  std::string y_label;
  bool log_x = false;
  apps::report::Corner legend = apps::report::Corner::kTopRight;
  std::vector<Series> series;
  int width = 720;   ///< pixels
  int height = 440;  ///< pixels
};

/// Step outline (x, y pairs) of a histogram of `values` over [lo, hi] with
/// `bins` bins, normalised to a probability density; values outside are
/// ignored.
Series HistogramSeries(const std::string& label,
                       const std::vector<double>& values, double lo, double hi,
                       int bins);

/// Empirical cumulative distribution of `values` (sorted, y from 0 to 1),
/// at most `max_points` of its points (evenly spaced in probability).
Series CdfSeries(const std::string& label, std::vector<double> values,
                 int max_points = 500);

/// The plot as an SVG document.
std::string RenderSvg(const Plot& plot);

}  // namespace fieldcal::benchmarks
