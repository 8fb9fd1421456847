// A small SVG plot: data coordinates mapped into a pixel frame with axes,
// ticks, labels and a legend. Enough for the calibration report's scatter
// plots, outlines, histograms, time series and coverage maps, and for the
// benchmark figures (a logarithmic x axis); nothing interactive.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace fieldcal::apps::report {

/// Escapes &, <, >, " for HTML and SVG text.
std::string Escape(const std::string& text);

struct Range {
  double min = 0.0;
  double max = 1.0;
};

/// Range of the values with a relative margin; never empty.
Range RangeOf(const std::vector<double>& values, double margin = 0.05);

/// Where the legend goes inside the frame.
enum class Corner { kTopRight, kTopLeft, kBottomRight, kBottomLeft };

class Plot {
 public:
  /// A plot `width` x `height` pixels showing x in `x`, y in `y`. With
  /// `equal_aspect` one data unit is as long on both axes (the ranges grow
  /// to fill the frame), so spheres look round. A range is first cut to
  /// +-1e300 and widened to a millionth of its size if narrower (NaN:
  /// 0..1), so that any data draw as finite pixel positions; positions far
  /// outside the frame are drawn at a million pixels.
  Plot(int width, int height, Range x, Range y, bool equal_aspect = false);

  /// Makes the x axis logarithmic (ticks at powers of ten); `x` must then be
  /// positive. Call before drawing anything.
  void LogX();

  void Title(const std::string& title) { title_ = title; }
  void Labels(const std::string& x_label, const std::string& y_label);
  /// Small dots.
  void Points(const std::vector<Eigen::Vector2d>& points,
              const std::string& color, double radius = 1.2,
              double opacity = 0.6);
  void Line(const std::vector<Eigen::Vector2d>& points,
            const std::string& color, double width = 1.5,
            const std::string& dash = "");
  /// Axis-aligned rectangle in data coordinates.
  void Rect(double x0, double y0, double x1, double y1, const std::string& fill,
            const std::string& stroke = "none");
  /// A legend entry, listed in the legend's corner (default top right): a
  /// square, or a line sample when `dash` is given (an SVG dash array;
  /// "solid" for none).
  void Legend(const std::string& label, const std::string& color,
              const std::string& dash = "");
  void LegendCorner(Corner corner) { legend_corner_ = corner; }
  /// Text at a data position.
  void Text(double x, double y, const std::string& text,
            const std::string& anchor = "middle");

  /// The SVG element; `standalone` adds the SVG namespace, which a file of
  /// its own needs (inline in HTML it is implied).
  std::string Svg(bool standalone = false) const;

 private:
  double Px(double x) const;
  double Py(double y) const;

  int width_, height_;
  Range x_, y_;
  bool log_x_ = false;
  std::string title_, x_label_, y_label_;
  std::string body_;
  struct LegendEntry {
    std::string label, color, dash;
  };
  std::vector<LegendEntry> legend_;
  Corner legend_corner_ = Corner::kTopRight;
};

}  // namespace fieldcal::apps::report
