// A small SVG writer for the figures of mocap_evaluate: line plots with axes,
// ticks, labels and a legend; shaded x-spans (occlusions); bands (fill between
// a lower and an upper curve, e.g. a 3-sigma band); an equal-aspect mode for
// xy trajectories; a log-y mode (error against gap length).
//
// Non-finite points break a line into pieces; in log-y mode points with y <= 0
// are dropped the same way. Text is XML-escaped. Files are written atomically.
#pragma once

#include <string>
#include <vector>

namespace mocap {

struct SvgSeries {
  std::string label;   // legend entry; empty: not in the legend
  std::vector<double> x;
  std::vector<double> y;
  std::string color;   // CSS colour; empty: from the default palette
  double width_px = 1.5;
  bool dashed = false;
  bool markers = false;  // a small circle at every point
};

struct SvgBand {
  std::string label;
  std::vector<double> x;
  std::vector<double> lower;
  std::vector<double> upper;
  std::string color = "#1f77b4";
  double opacity = 0.2;
};

struct SvgSpan {
  double x_begin = 0.0;
  double x_end = 0.0;
};

struct SvgPlot {
  std::string title;
  std::string x_label;
  std::string y_label;
  double width_px = 800.0;
  double height_px = 500.0;
  bool log_y = false;
  // Same scale on both axes (metres per pixel); the shorter data range is widened.
  bool equal_aspect = false;
  std::vector<SvgSeries> series;
  std::vector<SvgBand> bands;
  std::vector<SvgSpan> spans;        // shaded vertical spans over the full height
  std::string span_label;            // legend entry of the spans ("occluded")
  std::string span_color = "#999999";
  double span_opacity = 0.25;
};

// The SVG document.
std::string RenderSvgPlot(const SvgPlot& plot);
// Writes RenderSvgPlot(plot) to path atomically; false with *error on failure.
bool WriteSvgPlot(const SvgPlot& plot, const std::string& path, std::string* error);

// "Nice" tick positions (1, 2, 5 x 10^k steps) covering [lo, hi], about `target` of them.
std::vector<double> NiceTicks(double lo, double hi, int target);

}  // namespace mocap
