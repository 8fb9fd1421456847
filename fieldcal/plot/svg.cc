#include "fieldcal/plot/svg.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace fieldcal::apps::report {
namespace {

// Frame margins in pixels: left for the y ticks, bottom for the x ticks.
constexpr double kLeft = 52, kRight = 10, kTop = 22, kBottom = 34;
// The largest coordinate a frame shows, far beyond any reading or time, so
// that spans, centres and pixel positions computed from one stay finite; its
// inverse is the narrowest frame.
constexpr double kLargest = 1e300;
// Pixel positions this far outside the frame are drawn there (clipped).
constexpr double kFarPixels = 1e6;

// `r` as a frame can show it: within +-kLargest, and at least a millionth
// of its size wide, so that its ticks and the positions in it are distinct
// numbers. NaN ends give the default range.
Range Drawable(Range r) {
  if (std::isnan(r.min) || std::isnan(r.max)) return Range{};
  r.min = std::clamp(r.min, -kLargest, kLargest);
  r.max = std::clamp(r.max, -kLargest, kLargest);
  const double size = std::max(std::abs(r.min), std::abs(r.max));
  const double least = std::max(1e-6 * size, 1 / kLargest);
  if (!(r.max - r.min >= least)) {
    const double centre = r.min / 2 + r.max / 2;
    r = {centre - least / 2, centre + least / 2};
  }
  return r;
}

std::string Number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f", v);
  return text;
}

// "Nice" tick step for a range: 1, 2 or 5 times a power of ten.
double TickStep(double span, int target) {
  const double raw = span / std::max(1, target);
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (m * power >= raw) return m * power;
  }
  return 10 * power;
}

std::string TickLabel(double v, double step) {
  char text[32];
  const int decimals = std::max(0, -int(std::floor(std::log10(step) + 1e-9)));
  std::snprintf(text, sizeof text, "%.*f", decimals,
                std::abs(v) < 1e-12 * step ? 0.0 : v);
  return text;
}

}  // namespace

std::string Escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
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

Range RangeOf(const std::vector<double>& values, double margin) {
  Range r{INFINITY, -INFINITY};
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    r.min = std::min(r.min, v);
    r.max = std::max(r.max, v);
  }
  if (!(r.max >= r.min)) return Range{0.0, 1.0};
  double span = r.max - r.min;
  if (span == 0) span = std::max(1.0, std::abs(r.max));
  return Range{r.min - margin * span, r.max + margin * span};
}

Plot::Plot(int width, int height, Range x, Range y, bool equal_aspect)
    : width_(width), height_(height), x_(Drawable(x)), y_(Drawable(y)) {
  if (!equal_aspect) return;
  const double w = width - kLeft - kRight, h = height - kTop - kBottom;
  const double scale =
      std::max((x_.max - x_.min) / w, (y_.max - y_.min) / h);
  const double cx = 0.5 * (x_.min + x_.max), cy = 0.5 * (y_.min + y_.max);
  x_ = {cx - 0.5 * scale * w, cx + 0.5 * scale * w};
  y_ = {cy - 0.5 * scale * h, cy + 0.5 * scale * h};
}

void Plot::LogX() {
  CHECK(body_.empty()) << "LogX() after drawing";
  CHECK_GT(x_.min, 0.0) << "a logarithmic axis needs a positive range";
  log_x_ = true;
}

double Plot::Px(double x) const {
  const double t = log_x_ ? std::log(x / x_.min) / std::log(x_.max / x_.min)
                          : (x - x_.min) / (x_.max - x_.min);
  return std::clamp(kLeft + t * (width_ - kLeft - kRight), -kFarPixels,
                    kFarPixels);
}

double Plot::Py(double y) const {
  return std::clamp(
      height_ - kBottom -
          (y - y_.min) / (y_.max - y_.min) * (height_ - kTop - kBottom),
      -kFarPixels, kFarPixels);
}

void Plot::Labels(const std::string& x_label, const std::string& y_label) {
  x_label_ = x_label;
  y_label_ = y_label;
}

void Plot::Points(const std::vector<Eigen::Vector2d>& points,
                  const std::string& color, double radius, double opacity) {
  body_ +=
      "<g fill=\"" + color + "\" fill-opacity=\"" + Number(opacity) + "\">";
  for (const Eigen::Vector2d& p : points) {
    if (!p.allFinite()) continue;
    body_ += "<circle cx=\"" + Number(Px(p.x())) + "\" cy=\"" +
             Number(Py(p.y())) + "\" r=\"" + Number(radius) + "\"/>";
  }
  body_ += "</g>\n";
}

void Plot::Line(const std::vector<Eigen::Vector2d>& points,
                const std::string& color, double width,
                const std::string& dash) {
  std::string path;
  bool pen_down = false;
  for (const Eigen::Vector2d& p : points) {
    if (!p.allFinite()) {
      pen_down = false;
      continue;
    }
    path +=
        (pen_down ? "L" : "M") + Number(Px(p.x())) + " " + Number(Py(p.y()));
    pen_down = true;
  }
  body_ += "<path d=\"" + path + "\" fill=\"none\" stroke=\"" + color +
           "\" stroke-width=\"" + Number(width) + "\"" +
           (dash.empty() ? "" : " stroke-dasharray=\"" + dash + "\"") + "/>\n";
}

void Plot::Rect(double x0, double y0, double x1, double y1,
                const std::string& fill, const std::string& stroke) {
  const double left = Px(std::min(x0, x1)), right = Px(std::max(x0, x1));
  const double top = Py(std::max(y0, y1)), bottom = Py(std::min(y0, y1));
  body_ += "<rect x=\"" + Number(left) + "\" y=\"" + Number(top) +
           "\" width=\"" + Number(right - left) + "\" height=\"" +
           Number(bottom - top) + "\" fill=\"" + fill + "\" stroke=\"" +
           stroke + "\" stroke-width=\"0.5\"/>\n";
}

void Plot::Legend(const std::string& label, const std::string& color,
                  const std::string& dash) {
  legend_.push_back({label, color, dash});
}

void Plot::Text(double x, double y, const std::string& text,
                const std::string& anchor) {
  body_ += "<text x=\"" + Number(Px(x)) + "\" y=\"" + Number(Py(y)) +
           "\" text-anchor=\"" + anchor + "\" font-size=\"10\">" +
           Escape(text) + "</text>\n";
}

std::string Plot::Svg(bool standalone) const {
  std::string s = std::string("<svg ") +
                  (standalone ? "xmlns=\"http://www.w3.org/2000/svg\" " : "") +
                  "width=\"" + std::to_string(width_) + "\" height=\"" +
                  std::to_string(height_) + "\" viewBox=\"0 0 " +
                  std::to_string(width_) + " " + std::to_string(height_) +
                  "\" font-family=\"sans-serif\">\n";
  const double left = kLeft, right = width_ - kRight;
  const double top = kTop, bottom = height_ - kBottom;
  s += "<rect x=\"" + Number(left) + "\" y=\"" + Number(top) + "\" width=\"" +
       Number(right - left) + "\" height=\"" + Number(bottom - top) +
       "\" fill=\"#fcfcfc\" stroke=\"#999\"/>\n";
  // Ticks and grid.
  std::vector<std::pair<double, std::string>> x_ticks;
  if (log_x_) {
    for (double v = std::pow(10.0, std::ceil(std::log10(x_.min) - 1e-9));
         v <= x_.max * (1 + 1e-9); v *= 10) {
      x_ticks.emplace_back(v, TickLabel(v, v));
    }
  } else {
    const double x_step = TickStep(x_.max - x_.min, 5);
    for (double v = std::ceil(x_.min / x_step) * x_step; v <= x_.max;
         v += x_step) {
      x_ticks.emplace_back(v, TickLabel(v, x_step));
    }
  }
  for (const auto& [v, label] : x_ticks) {
    // A label at the right edge ends there rather than being cut off.
    const bool at_edge = Px(v) + 3.0 * label.size() > width_;
    s += "<line x1=\"" + Number(Px(v)) + "\" y1=\"" + Number(top) + "\" x2=\"" +
         Number(Px(v)) + "\" y2=\"" + Number(bottom) +
         "\" stroke=\"#e4e4e4\"/><text x=\"" + Number(Px(v)) + "\" y=\"" +
         Number(bottom + 12) + "\" text-anchor=\"" +
         (at_edge ? "end" : "middle") + "\" font-size=\"9\">" + label +
         "</text>\n";
  }
  const double y_step = TickStep(y_.max - y_.min, 5);
  for (double v = std::ceil(y_.min / y_step) * y_step; v <= y_.max;
       v += y_step) {
    s += "<line x1=\"" + Number(left) + "\" y1=\"" + Number(Py(v)) +
         "\" x2=\"" + Number(right) + "\" y2=\"" + Number(Py(v)) +
         "\" stroke=\"#e4e4e4\"/><text x=\"" + Number(left - 4) + "\" y=\"" +
         Number(Py(v) + 3) + "\" text-anchor=\"end\" font-size=\"9\">" +
         TickLabel(v, y_step) + "</text>\n";
  }
  // Data, clipped to the frame.
  static int clip_id = 0;  // unique within one process's page
  const std::string id = "c" + std::to_string(clip_id++);
  s += "<clipPath id=\"" + id + "\"><rect x=\"" + Number(left) + "\" y=\"" +
       Number(top) + "\" width=\"" + Number(right - left) + "\" height=\"" +
       Number(bottom - top) + "\"/></clipPath>\n<g clip-path=\"url(#" + id +
       ")\">\n" + body_ + "</g>\n";
  if (!title_.empty()) {
    s += "<text x=\"" + Number(0.5 * (left + right)) +
         "\" y=\"14\" text-anchor=\"middle\" font-size=\"12\" "
         "font-weight=\"bold\">" +
         Escape(title_) + "</text>\n";
  }
  s += "<text x=\"" + Number(0.5 * (left + right)) + "\" y=\"" +
       Number(height_ - 6) + "\" text-anchor=\"middle\" font-size=\"10\">" +
       Escape(x_label_) + "</text>\n";
  s += "<text transform=\"translate(12," + Number(0.5 * (top + bottom)) +
       ") rotate(-90)\" text-anchor=\"middle\" font-size=\"10\">" +
       Escape(y_label_) + "</text>\n";
  // Legend: a box as wide as the longest label (about 6 px a character).
  size_t longest = 0;
  for (const LegendEntry& entry : legend_) {
    longest = std::max(longest, entry.label.size());
  }
  const double box_width = 30 + 6.0 * longest;
  const double box_height = 13.0 * legend_.size() + 4;
  const bool at_left = legend_corner_ == Corner::kTopLeft ||
                       legend_corner_ == Corner::kBottomLeft;
  const bool at_bottom = legend_corner_ == Corner::kBottomRight ||
                         legend_corner_ == Corner::kBottomLeft;
  const double x0 = at_left ? left + 2 : right - box_width - 2;
  const double y0 = at_bottom ? bottom - box_height - 1 : top + 1;
  if (!legend_.empty()) {
    s += "<rect x=\"" + Number(x0) + "\" y=\"" + Number(y0) + "\" width=\"" +
         Number(box_width) + "\" height=\"" + Number(box_height) +
         "\" fill=\"#ffffff\" fill-opacity=\"0.85\"/>\n";
  }
  for (size_t k = 0; k < legend_.size(); ++k) {
    const LegendEntry& entry = legend_[k];
    const double y = y0 + 11 + 13 * k;
    if (entry.dash.empty()) {
      s += "<rect x=\"" + Number(x0 + 8) + "\" y=\"" + Number(y - 8) +
           "\" width=\"9\" height=\"9\" fill=\"" + entry.color + "\"/>";
    } else {
      s +=
          "<line x1=\"" + Number(x0 + 4) + "\" y1=\"" + Number(y - 4) +
          "\" x2=\"" + Number(x0 + 22) + "\" y2=\"" + Number(y - 4) +
          "\" stroke=\"" + entry.color + "\" stroke-width=\"2\"" +
          (entry.dash == "solid" ? ""
                                 : " stroke-dasharray=\"" + entry.dash + "\"") +
          "/>";
    }
    s += "<text x=\"" + Number(x0 + 26) + "\" y=\"" + Number(y) +
         "\" font-size=\"10\">" + Escape(entry.label) + "</text>\n";
  }
  return s + "</svg>\n";
}

}  // namespace fieldcal::apps::report
