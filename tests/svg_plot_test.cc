#include "mocap/eval/svg_plot.h"

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

namespace mocap {
namespace {

// Minimal XML well-formedness check: every tag closes in order; counts the
// elements by name. Returns false with a message on a mismatch.
bool ParseTags(const std::string& xml, std::map<std::string, int>* counts, std::string* error) {
  std::vector<std::string> stack;
  size_t i = 0;
  while ((i = xml.find('<', i)) != std::string::npos) {
    const size_t end = xml.find('>', i);
    if (end == std::string::npos) {
      *error = "unterminated tag at " + std::to_string(i);
      return false;
    }
    std::string tag = xml.substr(i + 1, end - i - 1);
    i = end + 1;
    if (tag.empty()) return *error = "empty tag", false;
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name) {
        *error = "closing </" + name + "> does not match <" + (stack.empty() ? "" : stack.back()) + ">";
        return false;
      }
      stack.pop_back();
      continue;
    }
    if (tag.find('<') != std::string::npos) return *error = "'<' inside a tag", false;
    const bool self_closing = tag.back() == '/';
    const std::string name = tag.substr(0, tag.find_first_of(" /"));
    ++(*counts)[name];
    if (!self_closing) stack.push_back(name);
  }
  if (!stack.empty()) {
    *error = "unclosed <" + stack.back() + ">";
    return false;
  }
  return true;
}

SvgPlot ExamplePlot() {
  SvgPlot plot;
  plot.title = "Position error <x & y>";
  plot.x_label = "time (s)";
  plot.y_label = "error (m)";
  SvgSeries a;
  a.label = "ekf";
  SvgSeries b;
  b.label = "window";
  b.dashed = true;
  for (int i = 0; i < 50; ++i) {
    a.x.push_back(0.1 * i);
    a.y.push_back(0.01 * std::sin(0.2 * i));
    b.x.push_back(0.1 * i);
    b.y.push_back(i == 25 ? NAN : 0.005 * std::cos(0.2 * i));  // a break
  }
  plot.series = {a, b};
  SvgBand band;
  band.label = "3 sigma";
  band.x = a.x;
  for (double y : a.y) {
    band.lower.push_back(y - 0.003);
    band.upper.push_back(y + 0.003);
  }
  plot.bands = {band};
  plot.spans = {{1.0, 2.0}, {3.5, 4.0}};
  plot.span_label = "occluded";
  return plot;
}

TEST(SvgPlotTest, WellFormedWithSeriesBandSpansAndLegend) {
  const std::string svg = RenderSvgPlot(ExamplePlot());
  std::map<std::string, int> counts;
  std::string error;
  ASSERT_TRUE(ParseTags(svg, &counts, &error)) << error;
  EXPECT_EQ(counts["svg"], 1);
  EXPECT_EQ(counts["polyline"], 3);   // ekf, and window split in two by the NaN
  EXPECT_EQ(counts["polygon"], 1);    // the band
  EXPECT_NE(svg.find("data-label=\"ekf\""), std::string::npos);
  EXPECT_NE(svg.find("data-label=\"window\""), std::string::npos);
  EXPECT_NE(svg.find("stroke-dasharray"), std::string::npos);
  EXPECT_NE(svg.find(">ekf</text>"), std::string::npos);       // legend
  EXPECT_NE(svg.find(">3 sigma</text>"), std::string::npos);
  EXPECT_NE(svg.find(">occluded</text>"), std::string::npos);
  EXPECT_NE(svg.find(">time (s)</text>"), std::string::npos);
  EXPECT_NE(svg.find("Position error &lt;x &amp; y&gt;"), std::string::npos);
  size_t spans = 0;
  for (size_t at = svg.find("class=\"span\""); at != std::string::npos;
       at = svg.find("class=\"span\"", at + 1)) {
    ++spans;
  }
  EXPECT_EQ(spans, 2u);
  // 50 points of ekf in its polyline.
  const size_t ekf = svg.find("data-label=\"ekf\"");
  const size_t points = svg.find("points=\"", ekf) + 8;
  const std::string list = svg.substr(points, svg.find('"', points) - points);
  std::istringstream in(list);
  int n = 0;
  for (std::string pair; in >> pair;) ++n;
  EXPECT_EQ(n, 50);
}

TEST(SvgPlotTest, LogYDropsNonPositiveAndLabelsDecades) {
  SvgPlot plot;
  plot.log_y = true;
  SvgSeries s;
  s.label = "cv";
  s.markers = true;
  s.x = {0.25, 0.5, 1.0, 2.0};
  s.y = {0.05, 0.14, 0.0, 0.65};  // the zero is dropped
  plot.series = {s};
  const std::string svg = RenderSvgPlot(plot);
  std::map<std::string, int> counts;
  std::string error;
  ASSERT_TRUE(ParseTags(svg, &counts, &error)) << error;
  EXPECT_EQ(counts["polyline"], 2);
  EXPECT_EQ(counts["circle"], 3);
  EXPECT_NE(svg.find(">0.01</text>"), std::string::npos);
  EXPECT_NE(svg.find(">0.1</text>"), std::string::npos);
  EXPECT_NE(svg.find(">1</text>"), std::string::npos);
}

TEST(SvgPlotTest, EqualAspectKeepsScale) {
  SvgPlot plot;
  plot.equal_aspect = true;
  plot.width_px = 600;
  plot.height_px = 400;
  SvgSeries s;
  s.x = {0.0, 10.0};
  s.y = {0.0, 1.0};
  plot.series = {s};
  const std::string svg = RenderSvgPlot(plot);
  const size_t at = svg.find("points=\"") + 8;
  double x0, y0, x1, y1;
  char comma;
  std::istringstream in(svg.substr(at));
  in >> x0 >> comma >> y0 >> x1 >> comma >> y1;
  // 10 m in x and 1 m in y: the pixel lengths are in the same ratio.
  EXPECT_NEAR((x1 - x0) / (y0 - y1), 10.0, 1e-3);
}

TEST(SvgPlotTest, NiceTicks) {
  EXPECT_EQ(NiceTicks(0.0, 1.0, 5), (std::vector<double>{0.0, 0.2, 0.4, 0.6, 0.8, 1.0}));
  const std::vector<double> t = NiceTicks(-3.0, 17.0, 4);
  EXPECT_EQ(t, (std::vector<double>{0.0, 5.0, 10.0, 15.0}));
}

TEST(SvgPlotTest, WritesAtomicallyAndReportsErrors) {
  const std::string path = ::testing::TempDir() + "/svg_plot_test_" + std::to_string(::getpid()) + ".svg";
  std::string error;
  ASSERT_TRUE(WriteSvgPlot(ExamplePlot(), path, &error)) << error;
  std::ifstream in(path);
  std::stringstream content;
  content << in.rdbuf();
  EXPECT_EQ(content.str(), RenderSvgPlot(ExamplePlot()));
  std::remove(path.c_str());
  EXPECT_FALSE(WriteSvgPlot(ExamplePlot(), "/nonexistent_dir_for_svg/x.svg", &error));
  EXPECT_NE(error.find("/nonexistent_dir_for_svg/x.svg"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
