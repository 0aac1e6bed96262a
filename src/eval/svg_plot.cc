#include "mocap/eval/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "mocap/io/atomic_file.h"
#include "mocap/io/xml_text.h"

namespace mocap {
namespace {

const char* const kPalette[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e",
                                "#9467bd", "#8c564b", "#e377c2", "#17becf"};

std::string Escape(const std::string& text) { return XmlEscape(text); }

std::string Num(double value) {
  std::ostringstream out;
  out.precision(6);
  out << value;
  return out.str();
}

std::string TickLabel(double value, double step) {
  if (std::abs(value) < 1e-12 * std::max(1.0, std::abs(step))) value = 0.0;
  std::ostringstream out;
  out.precision(std::abs(value) >= 1e5 || (value != 0.0 && std::abs(value) < 1e-3) ? 3 : 6);
  out << value;
  return out.str();
}

struct Range {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void Add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool valid() const { return lo <= hi; }
};

}  // namespace

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!std::isfinite(lo) || !std::isfinite(hi) || hi < lo) return ticks;
  if (hi == lo) return {lo};
  const double raw = (hi - lo) / std::max(1, target);
  const int exponent = static_cast<int>(std::floor(std::log10(raw)));
  const double magnitude = std::pow(10.0, std::abs(exponent));
  // value(k) = k * factor * 10^exponent, computed so that 0.6 is 6 / 10 exactly.
  auto value = [exponent, magnitude](long long k_times_factor) {
    return exponent < 0 ? k_times_factor / magnitude : k_times_factor * magnitude;
  };
  double step = 0.0;
  long long factor = 1;
  for (long long f : {1LL, 2LL, 5LL, 10LL}) {
    factor = f;
    step = value(f);
    if (step >= raw) break;
  }
  for (long long k = static_cast<long long>(std::ceil(lo / step - 1e-9));
       value(k * factor) <= hi + 1e-9 * step; ++k) {
    ticks.push_back(value(k * factor));
  }
  return ticks;
}

std::string RenderSvgPlot(const SvgPlot& plot) {
  const double left = 80.0, right = 20.0, top = plot.title.empty() ? 20.0 : 40.0, bottom = 55.0;
  const double plot_w = std::max(10.0, plot.width_px - left - right);
  const double plot_h = std::max(10.0, plot.height_px - top - bottom);
  auto usable_y = [&plot](double y) { return std::isfinite(y) && (!plot.log_y || y > 0.0); };
  auto ty = [&plot](double y) { return plot.log_y ? std::log10(y) : y; };

  // Data ranges (y in log10 units when log_y).
  Range xr, yr;
  for (const auto& s : plot.series) {
    for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (std::isfinite(s.x[i]) && usable_y(s.y[i])) {
        xr.Add(s.x[i]);
        yr.Add(ty(s.y[i]));
      }
    }
  }
  for (const auto& b : plot.bands) {
    for (size_t i = 0; i < b.x.size() && i < b.lower.size() && i < b.upper.size(); ++i) {
      if (!std::isfinite(b.x[i])) continue;
      xr.Add(b.x[i]);
      if (usable_y(b.lower[i])) yr.Add(ty(b.lower[i]));
      if (usable_y(b.upper[i])) yr.Add(ty(b.upper[i]));
    }
  }
  for (const auto& span : plot.spans) {
    xr.Add(span.x_begin);
    xr.Add(span.x_end);
  }
  if (!xr.valid()) xr.lo = 0.0, xr.hi = 1.0;
  if (!yr.valid()) yr.lo = 0.0, yr.hi = 1.0;
  auto widen = [](Range* r, double fraction) {
    const double pad = r->hi > r->lo ? (r->hi - r->lo) * fraction
                                     : std::max(0.5, std::abs(r->lo) * 0.1);
    r->lo -= pad;
    r->hi += pad;
  };
  widen(&xr, plot.equal_aspect ? 0.05 : 0.0);
  widen(&yr, 0.05);
  if (plot.log_y) {
    yr.lo = std::floor(yr.lo);
    yr.hi = std::ceil(yr.hi);
    if (yr.hi == yr.lo) yr.hi += 1.0;
  }
  if (plot.equal_aspect) {
    const double scale = std::max((xr.hi - xr.lo) / plot_w, (yr.hi - yr.lo) / plot_h);
    const double cx = 0.5 * (xr.lo + xr.hi), cy = 0.5 * (yr.lo + yr.hi);
    xr.lo = cx - 0.5 * scale * plot_w, xr.hi = cx + 0.5 * scale * plot_w;
    yr.lo = cy - 0.5 * scale * plot_h, yr.hi = cy + 0.5 * scale * plot_h;
  }
  auto px = [&](double x) { return left + (x - xr.lo) / (xr.hi - xr.lo) * plot_w; };
  auto py = [&](double y_t) { return top + plot_h - (y_t - yr.lo) / (yr.hi - yr.lo) * plot_h; };

  std::ostringstream svg;
  svg << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << Num(plot.width_px)
      << "\" height=\"" << Num(plot.height_px) << "\" viewBox=\"0 0 " << Num(plot.width_px) << ' '
      << Num(plot.height_px) << "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg << "<rect x=\"0\" y=\"0\" width=\"" << Num(plot.width_px) << "\" height=\""
      << Num(plot.height_px) << "\" fill=\"white\"/>\n";
  if (!plot.title.empty()) {
    svg << "<text class=\"title\" x=\"" << Num(plot.width_px / 2) << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">"
        << Escape(plot.title) << "</text>\n";
  }
  svg << "<defs><clipPath id=\"plot-area\"><rect x=\"" << Num(left) << "\" y=\"" << Num(top)
      << "\" width=\"" << Num(plot_w) << "\" height=\"" << Num(plot_h)
      << "\"/></clipPath></defs>\n";

  // Grid and ticks.
  svg << "<g class=\"grid\" stroke=\"#e0e0e0\" stroke-width=\"1\">\n";
  const std::vector<double> x_ticks = NiceTicks(xr.lo, xr.hi, 8);
  std::vector<double> y_ticks;
  if (plot.log_y) {
    for (double e = std::ceil(yr.lo); e <= yr.hi + 1e-9; e += 1.0) y_ticks.push_back(e);
  } else {
    y_ticks = NiceTicks(yr.lo, yr.hi, 6);
  }
  for (double t : x_ticks) {
    svg << "<line x1=\"" << Num(px(t)) << "\" y1=\"" << Num(top) << "\" x2=\"" << Num(px(t))
        << "\" y2=\"" << Num(top + plot_h) << "\"/>\n";
  }
  for (double t : y_ticks) {
    svg << "<line x1=\"" << Num(left) << "\" y1=\"" << Num(py(t)) << "\" x2=\""
        << Num(left + plot_w) << "\" y2=\"" << Num(py(t)) << "\"/>\n";
  }
  svg << "</g>\n";

  svg << "<g class=\"data\" clip-path=\"url(#plot-area)\">\n";
  for (const auto& span : plot.spans) {
    const double x0 = px(std::min(span.x_begin, span.x_end));
    const double x1 = px(std::max(span.x_begin, span.x_end));
    svg << "<rect class=\"span\" x=\"" << Num(x0) << "\" y=\"" << Num(top) << "\" width=\""
        << Num(std::max(x1 - x0, 0.5)) << "\" height=\"" << Num(plot_h) << "\" fill=\""
        << Escape(plot.span_color) << "\" fill-opacity=\"" << Num(plot.span_opacity) << "\"/>\n";
  }
  for (const auto& band : plot.bands) {
    // One polygon per run of usable points: upper forwards, lower backwards.
    const size_t n = std::min({band.x.size(), band.lower.size(), band.upper.size()});
    size_t i = 0;
    while (i < n) {
      std::vector<size_t> run;
      while (i < n && std::isfinite(band.x[i]) && usable_y(band.lower[i]) && usable_y(band.upper[i])) {
        run.push_back(i++);
      }
      if (run.empty()) {
        ++i;
        continue;
      }
      svg << "<polygon class=\"band\" fill=\"" << Escape(band.color) << "\" fill-opacity=\""
          << Num(band.opacity) << "\" stroke=\"none\" points=\"";
      for (size_t k : run) svg << Num(px(band.x[k])) << ',' << Num(py(ty(band.upper[k]))) << ' ';
      for (auto it = run.rbegin(); it != run.rend(); ++it) {
        svg << Num(px(band.x[*it])) << ',' << Num(py(ty(band.lower[*it]))) << ' ';
      }
      svg << "\"/>\n";
    }
  }
  for (size_t s = 0; s < plot.series.size(); ++s) {
    const SvgSeries& series = plot.series[s];
    const std::string color = series.color.empty() ? kPalette[s % 8] : series.color;
    const size_t n = std::min(series.x.size(), series.y.size());
    svg << "<g class=\"series\" data-label=\"" << Escape(series.label) << "\">\n";
    size_t i = 0;
    while (i < n) {
      std::vector<size_t> run;
      while (i < n && std::isfinite(series.x[i]) && usable_y(series.y[i])) run.push_back(i++);
      if (run.empty()) {
        ++i;
        continue;
      }
      svg << "<polyline fill=\"none\" stroke=\"" << Escape(color) << "\" stroke-width=\""
          << Num(series.width_px) << '"' << (series.dashed ? " stroke-dasharray=\"6,4\"" : "")
          << " points=\"";
      for (size_t k : run) svg << Num(px(series.x[k])) << ',' << Num(py(ty(series.y[k]))) << ' ';
      svg << "\"/>\n";
      if (series.markers) {
        for (size_t k : run) {
          svg << "<circle cx=\"" << Num(px(series.x[k])) << "\" cy=\"" << Num(py(ty(series.y[k])))
              << "\" r=\"3\" fill=\"" << Escape(color) << "\"/>\n";
        }
      }
    }
    svg << "</g>\n";
  }
  svg << "</g>\n";

  // Axes, tick labels and axis labels.
  svg << "<g class=\"axes\" stroke=\"black\" stroke-width=\"1\" fill=\"none\">\n"
      << "<rect x=\"" << Num(left) << "\" y=\"" << Num(top) << "\" width=\"" << Num(plot_w)
      << "\" height=\"" << Num(plot_h) << "\"/>\n";
  for (double t : x_ticks) {
    svg << "<line x1=\"" << Num(px(t)) << "\" y1=\"" << Num(top + plot_h) << "\" x2=\""
        << Num(px(t)) << "\" y2=\"" << Num(top + plot_h + 5) << "\"/>\n";
  }
  for (double t : y_ticks) {
    svg << "<line x1=\"" << Num(left - 5) << "\" y1=\"" << Num(py(t)) << "\" x2=\"" << Num(left)
        << "\" y2=\"" << Num(py(t)) << "\"/>\n";
  }
  svg << "</g>\n<g class=\"tick-labels\" fill=\"black\">\n";
  const double x_step = x_ticks.size() > 1 ? x_ticks[1] - x_ticks[0] : 1.0;
  for (double t : x_ticks) {
    svg << "<text x=\"" << Num(px(t)) << "\" y=\"" << Num(top + plot_h + 18)
        << "\" text-anchor=\"middle\">" << Escape(TickLabel(t, x_step)) << "</text>\n";
  }
  const double y_step = y_ticks.size() > 1 ? y_ticks[1] - y_ticks[0] : 1.0;
  for (double t : y_ticks) {
    const std::string label = plot.log_y ? TickLabel(std::pow(10.0, t), std::pow(10.0, t))
                                         : TickLabel(t, y_step);
    svg << "<text x=\"" << Num(left - 8) << "\" y=\"" << Num(py(t) + 4)
        << "\" text-anchor=\"end\">" << Escape(label) << "</text>\n";
  }
  svg << "</g>\n";
  if (!plot.x_label.empty()) {
    svg << "<text class=\"x-label\" x=\"" << Num(left + plot_w / 2) << "\" y=\""
        << Num(plot.height_px - 12) << "\" text-anchor=\"middle\">" << Escape(plot.x_label)
        << "</text>\n";
  }
  if (!plot.y_label.empty()) {
    svg << "<text class=\"y-label\" x=\"16\" y=\"" << Num(top + plot_h / 2)
        << "\" text-anchor=\"middle\" transform=\"rotate(-90 16 " << Num(top + plot_h / 2)
        << ")\">" << Escape(plot.y_label) << "</text>\n";
  }

  // Legend (top right inside the plot area).
  struct Entry { std::string label, color; bool dashed; bool area; double opacity; };
  std::vector<Entry> entries;
  for (size_t s = 0; s < plot.series.size(); ++s) {
    if (plot.series[s].label.empty()) continue;
    entries.push_back({plot.series[s].label,
                       plot.series[s].color.empty() ? kPalette[s % 8] : plot.series[s].color,
                       plot.series[s].dashed, false, 1.0});
  }
  for (const auto& band : plot.bands) {
    if (!band.label.empty()) entries.push_back({band.label, band.color, false, true, band.opacity});
  }
  if (!plot.spans.empty() && !plot.span_label.empty()) {
    entries.push_back({plot.span_label, plot.span_color, false, true, plot.span_opacity});
  }
  if (!entries.empty()) {
    size_t longest = 0;
    for (const auto& e : entries) longest = std::max(longest, e.label.size());
    const double box_w = 40.0 + 7.0 * static_cast<double>(longest);
    const double box_h = 8.0 + 18.0 * entries.size();
    const double bx = left + plot_w - box_w - 8.0, by = top + 8.0;
    svg << "<g class=\"legend\">\n<rect x=\"" << Num(bx) << "\" y=\"" << Num(by)
        << "\" width=\"" << Num(box_w) << "\" height=\"" << Num(box_h)
        << "\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#888888\"/>\n";
    for (size_t i = 0; i < entries.size(); ++i) {
      const double ey = by + 15.0 + 18.0 * i;
      const Entry& e = entries[i];
      if (e.area) {
        svg << "<rect x=\"" << Num(bx + 6) << "\" y=\"" << Num(ey - 6) << "\" width=\"22\" height=\"10\" fill=\""
            << Escape(e.color) << "\" fill-opacity=\"" << Num(std::max(e.opacity, 0.3)) << "\"/>\n";
      } else {
        svg << "<line x1=\"" << Num(bx + 6) << "\" y1=\"" << Num(ey - 1) << "\" x2=\"" << Num(bx + 28)
            << "\" y2=\"" << Num(ey - 1) << "\" stroke=\"" << Escape(e.color) << "\" stroke-width=\"2\""
            << (e.dashed ? " stroke-dasharray=\"6,4\"" : "") << "/>\n";
      }
      svg << "<text x=\"" << Num(bx + 34) << "\" y=\"" << Num(ey + 3) << "\">" << Escape(e.label)
          << "</text>\n";
    }
    svg << "</g>\n";
  }
  svg << "</svg>\n";
  return svg.str();
}

bool WriteSvgPlot(const SvgPlot& plot, const std::string& path, std::string* error) {
  AtomicFileWriter writer(path);
  if (!writer.Open(error)) return false;
  writer.stream() << RenderSvgPlot(plot);
  return writer.Commit(error);
}

}  // namespace mocap
