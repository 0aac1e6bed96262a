#include "mocap/eval/evaluation_report.h"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/estimation/batch_smoother.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/two_filter_smoother.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/eval/gap_protocol.h"
#include "mocap/eval/metrics.h"
#include "mocap/eval/paper_cases.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/eval/svg_plot.h"
#include "mocap/io/recording_file.h"
#include "mocap/model/rigid_fit.h"

namespace mocap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Tick budget of the window in offline evaluation, ms (iterations bound it).
constexpr double kOfflineBudgetMs = 1000.0;

// --window_solve and --active_ticks onto the windows' options.
bool ApplyWindowSolve(const EvaluationRequest& request, const std::vector<WindowOptions*>& windows,
                      std::string* error) {
  WindowSolve solve = WindowSolve::kFull;
  if (!request.window_solve.empty() && !ParseWindowSolve(request.window_solve, &solve, error)) {
    *error = "--window_solve: " + *error;
    return false;
  }
  if (request.active_ticks < 0 || request.active_ticks == 1) {
    *error = "--active_ticks must be >= 2 (0: the default), got " + std::to_string(request.active_ticks);
    return false;
  }
  for (WindowOptions* window : windows) {
    if (!request.window_solve.empty()) window->window_solve = solve;
    if (request.active_ticks > 0) window->active_ticks = request.active_ticks;
  }
  return true;
}

bool Fail(int code, const std::string& message, int* exit_code, std::string* error) {
  *exit_code = code;
  *error = message;
  return false;
}

bool ParseDoubleList(const std::string& text, std::vector<double>* values, std::string* error) {
  values->clear();
  for (const std::string& item : SplitCommaList(text)) {
    char* end = nullptr;
    const double value = std::strtod(item.c_str(), &end);
    if (end == item.c_str() || *end != '\0' || !std::isfinite(value) || value <= 0.0) {
      *error = "'" + item + "' is not a positive number";
      return false;
    }
    values->push_back(value);
  }
  if (values->empty()) {
    *error = "the list is empty";
    return false;
  }
  return true;
}

bool MakeDirectory(const std::string& dir, std::string* error) {
  if (::mkdir(dir.c_str(), 0755) == 0 || errno == EEXIST) return true;
  *error = "cannot create folder '" + dir + "': " + std::strerror(errno);
  return false;
}

// A method as the tables and figures show it; the CSV has the plain name and a
// column offline.
std::string MethodLabel(const std::string& method, bool offline) {
  return offline ? method + " (offline)" : method;
}

// ---------------------------------------------------------------- paper cases

void PrintPaperTable(const std::vector<PaperCaseResult>& results, std::FILE* out) {
  std::fprintf(out,
               "Paper cases (simulated truck, Table IV layout). Errors = estimate - truth, m and "
               "rad; solve time per tick, us.\n");
  std::fprintf(out, "%-4s %-20s %10s %10s %10s %9s %9s %9s %9s %11s %9s %8s\n", "case",
               "method", "ME_x", "ME_y", "ME_yaw", "MAE_x", "MAE_y", "MAE_yaw", "RMSE_pos",
               "hidden_RMSE", "p99_us", "overruns");
  for (const PaperCaseResult& result : results) {
    for (const PaperMethodRun& run : result.runs) {
      const PaperCaseMetrics& m = run.metrics;
      std::fprintf(out, "%-4d %-20s %+10.5f %+10.5f %+10.5f %9.5f %9.5f %9.5f %9.5f %11.5f %9.1f %8d\n",
                   result.case_number, MethodLabel(run.method, run.offline).c_str(),
                   m.mean_err_x_m, m.mean_err_y_m, m.mean_err_yaw_rad, m.mean_abs_err_x_m,
                   m.mean_abs_err_y_m, m.mean_abs_err_yaw_rad, m.rmse_pos_m,
                   m.hidden_marker_rmse_m, m.p99_solve_us, run.overruns);
    }
  }
}

std::vector<SvgSpan> Spans(const PaperCaseResult& result) {
  std::vector<SvgSpan> spans;
  for (const auto& span : result.occluded_spans_s) spans.push_back({span.first, span.second});
  return spans;
}

bool WritePaperPlots(const PaperCaseResult& result, const std::string& dir, std::string* error) {
  const std::string prefix = dir + "/case" + std::to_string(result.case_number);
  const TruckSimulation& sim = result.simulation;

  // Trajectory: truth, then each estimator; hidden truth samples marked.
  SvgPlot trajectory;
  trajectory.title = "Case " + std::to_string(result.case_number) +
                     ": trajectory of the body point (truth and estimates)";
  trajectory.x_label = "x (m)";
  trajectory.y_label = "y (m)";
  trajectory.equal_aspect = true;
  SvgSeries truth{"truth", {}, {}, "#000000", 1.0};
  SvgSeries occluded{"truth while occluded", {}, {}, "#d62728", 0.0};
  occluded.markers = true;
  for (int f = 0; f < sim.markers.num_frames(); f += 10) {
    truth.x.push_back(sim.T_world_body[f].x_m);
    truth.y.push_back(sim.T_world_body[f].y_m);
    if (sim.markers.FrameAt(f).NumSeen() < sim.markers.num_markers()) {
      occluded.x.push_back(sim.T_world_body[f].x_m);
      occluded.y.push_back(sim.T_world_body[f].y_m);
    }
  }
  trajectory.series.push_back(truth);
  for (const PaperMethodRun& run : result.runs) {
    if (run.method != "ekf" && run.method != "window") continue;
    SvgSeries series{run.method, {}, {}, run.method == "ekf" ? "#1f77b4" : "#2ca02c", 1.2};
    series.dashed = run.method == "ekf";
    for (const PlanarPose& pose : run.estimate) {
      series.x.push_back(pose.x_m);
      series.y.push_back(pose.y_m);
    }
    trajectory.series.push_back(series);
  }
  if (!occluded.x.empty()) trajectory.series.push_back(occluded);
  if (!WriteSvgPlot(trajectory, prefix + "_trajectory.svg", error)) return false;

  // Errors over time with the 3-sigma band, one figure per quantity.
  struct Quantity {
    const char* file;
    const char* label;
    std::function<double(const PaperMethodRun&, size_t)> error;
    std::function<double(const PaperMethodRun&, size_t)> stddev;
  };
  const std::vector<Quantity> quantities = {
      {"_error_x.svg", "x error (m)",
       [](const PaperMethodRun& r, size_t i) { return r.estimate[i].x_m - r.truth[i].x_m; },
       [](const PaperMethodRun& r, size_t i) { return r.stddev_x_m[i]; }},
      {"_error_y.svg", "y error (m)",
       [](const PaperMethodRun& r, size_t i) { return r.estimate[i].y_m - r.truth[i].y_m; },
       [](const PaperMethodRun& r, size_t i) { return r.stddev_y_m[i]; }},
      {"_error_yaw.svg", "yaw error (rad)",
       [](const PaperMethodRun& r, size_t i) {
         return WrapAngleRad(r.estimate[i].yaw_rad - r.truth[i].yaw_rad);
       },
       [](const PaperMethodRun& r, size_t i) { return r.stddev_yaw_rad[i]; }},
  };
  for (const Quantity& quantity : quantities) {
    SvgPlot plot;
    plot.title = "Case " + std::to_string(result.case_number) + ": " + quantity.label +
                 " over time, with the 3-sigma band of each estimator's covariance";
    plot.x_label = "time (s)";
    plot.y_label = quantity.label;
    plot.spans = Spans(result);
    plot.span_label = "markers occluded";
    for (const PaperMethodRun& run : result.runs) {
      if (run.method != "ekf" && run.method != "window") continue;
      const std::string color = run.method == "ekf" ? "#1f77b4" : "#2ca02c";
      SvgSeries series{run.method, run.time_s, {}, color, 1.2};
      SvgBand band{run.method + " 3-sigma", run.time_s, {}, {}, color, 0.15};
      for (size_t i = 0; i < run.time_s.size(); ++i) {
        series.y.push_back(quantity.error(run, i));
        const double sigma = quantity.stddev(run, i);
        band.lower.push_back(-3.0 * sigma);
        band.upper.push_back(3.0 * sigma);
      }
      plot.series.push_back(series);
      plot.bands.push_back(band);
    }
    if (!WriteSvgPlot(plot, prefix + quantity.file, error)) return false;
  }
  return true;
}

bool RunPaperLagStudy(const EvaluationRequest& request, const std::vector<int>& cases,
                      const PaperCaseOptions& base_options, std::FILE* out, int* exit_code,
                      std::string* error);
bool ParseLagList(const std::string& text, std::vector<int>* lags, std::string* error);
bool RunPaper(const EvaluationRequest& request, std::FILE* out, int* exit_code,
              std::string* error) {
  std::vector<int> cases;
  if (request.cases == "paper") {
    cases = {1, 2, 3, 4, 5, 6, 7};
  } else {
    for (const std::string& item : SplitCommaList(request.cases)) {
      char* end = nullptr;
      const long value = std::strtol(item.c_str(), &end, 10);
      if (*end != '\0' || value < 1 || value > 7) {
        return Fail(2, "--cases: '" + item + "' is not a case number 1..7 (or use --cases=paper)",
                    exit_code, error);
      }
      cases.push_back(static_cast<int>(value));
    }
    if (cases.empty()) return Fail(2, "--cases is empty", exit_code, error);
  }
  std::vector<std::string> methods = SplitCommaList(request.methods);
  if (!request.lags.empty() && !methods.empty()) {
    return Fail(2, "--lags runs both estimators at each lag: leave --methods out", exit_code, error);
  }
  if (methods.empty()) {
    methods = {"ekf",  "ekf_actuator", "window", "window_no_distance", "window_full",
               "window_no_prior", "hold", "cv", "rigid", "spline"};
  }
  const std::vector<std::string>& known = PaperCaseMethodNames();
  for (const std::string& method : methods) {
    if (std::find(known.begin(), known.end(), method) == known.end()) {
      std::string list;
      for (const std::string& name : known) list += " " + name;
      return Fail(2, "--methods: unknown method '" + method + "'; known:" + list, exit_code,
                  error);
    }
  }
  PaperCaseOptions options;
  options.seed = request.seed;
  if (!ParseDrivePath(request.path, &options.path, error)) {
    return Fail(2, "--path: " + *error, exit_code, error);
  }
  // Offline evaluation: the result must not depend on the machine's load, so
  // each tick is bounded by its iteration count, not by wall time (the solve
  // times are still measured and reported).
  options.estimator.window.max_solve_ms = kOfflineBudgetMs;
  if (request.window_ticks > 0) options.estimator.window.window_ticks = request.window_ticks;
  if (!ApplyWindowSolve(request, {&options.estimator.window}, error)) {
    return Fail(2, *error, exit_code, error);
  }
  if (request.max_solve_ms > 0) options.estimator.window.max_solve_ms = request.max_solve_ms;
  if (request.max_iterations > 0) options.estimator.window.max_iterations = request.max_iterations;
  SetProcessNoiseLevelEnabled(request.adapt_process_noise, &options.estimator);
  if (!request.frames.empty()) {
    bool newest_frame_only = false;
    if (!ParseFramesOption(request.frames, &newest_frame_only, error)) {
      return Fail(2, "--frames=" + request.frames + ": " + *error, exit_code, error);
    }
    options.estimator.newest_frame_only = newest_frame_only;
  }
  if (!request.truth.empty() && !ParseTruthOption(request.truth, &options.truck, error)) {
    return Fail(2, "--truth=" + *error, exit_code, error);
  }
  if (!request.origin_weights.empty() &&
      !ParseOriginWeights(request.origin_weights, SimulatedTruckBody().num_markers(), &options.origin_weights,
                          error)) {
    return Fail(2, "--origin_weights: " + *error, exit_code, error);
  }
  if (request.seeds < 1 || request.seeds > 1000) {
    return Fail(2, "--seeds must be in [1, 1000], got " + std::to_string(request.seeds), exit_code, error);
  }
  if (!options.IsValid(error)) return Fail(2, *error, exit_code, error);
  if (request.format != "table" && request.format != "csv") {
    return Fail(2, "--format='" + request.format + "': expected table or csv", exit_code, error);
  }
  if (!request.plots_dir.empty() && !MakeDirectory(request.plots_dir, error)) {
    return Fail(1, *error, exit_code, error);
  }

  if (!request.lags.empty()) return RunPaperLagStudy(request, cases, options, out, exit_code, error);
  TruckActuatorModel actuator;
  if (!FitPaperActuatorModel(options, &actuator, error)) return Fail(1, *error, exit_code, error);
  if (request.seeds > 1) {
    PaperSeedCallbacks callbacks;
    if (request.progress) {
      callbacks.progress = [&](int done, int total, int case_number, uint64_t seed) {
        std::fprintf(stderr, "\rmocap_evaluate: paper cases, run %d of %d (case %d, seed %llu)", done + 1, total,
                     case_number, static_cast<unsigned long long>(seed));
      };
    }
    if (!request.plots_dir.empty()) {  // the figures of the first drive
      callbacks.on_result = [&](const PaperCaseResult& result, uint64_t seed, std::string* plot_error) {
        return seed != request.seed || WritePaperPlots(result, request.plots_dir, plot_error);
      };
    }
    PaperSeedRuns runs;
    if (!RunPaperCasesOverSeeds(cases, options, request.seeds, actuator, methods, callbacks, &runs, error)) {
      return Fail(1, *error, exit_code, error);
    }
    if (request.progress) std::fprintf(stderr, "\n");
    PrintPaperSeedTable(runs, request.format, out);
    *exit_code = 0;
    return true;
  }
  std::vector<PaperCaseResult> results;
  for (size_t i = 0; i < cases.size(); ++i) {
    if (request.progress) {
      std::fprintf(stderr, "mocap_evaluate: case %d (%zu of %zu), %zu methods...\n", cases[i],
                   i + 1, cases.size(), methods.size());
    }
    PaperCaseResult result;
    if (!RunPaperCase(cases[i], options, actuator, methods, &result, error)) {
      return Fail(1, *error, exit_code, error);
    }
    if (!request.plots_dir.empty() && !WritePaperPlots(result, request.plots_dir, error)) {
      return Fail(1, *error, exit_code, error);
    }
    result.simulation = TruckSimulation();  // release the capture; only the metrics remain
    results.push_back(std::move(result));
  }
  if (request.format == "csv") {
    std::fprintf(out, "%s\n", kPaperCaseCsvHeader);
    for (const PaperCaseResult& result : results) {
      for (const PaperMethodRun& run : result.runs) {
        std::fprintf(out, "%s\n",
                     FormatPaperCaseCsvRow(std::to_string(result.case_number), run.method,
                                           run.offline, run.metrics)
                         .c_str());
      }
    }
  } else {
    PrintPaperTable(results, out);
  }
  *exit_code = 0;
  return true;
}

// ---------------------------------------------------------------- lag study

bool ParseLagList(const std::string& text, std::vector<int>* lags, std::string* error) {
  lags->clear();
  for (const std::string& item : SplitCommaList(text)) {
    char* end = nullptr;
    const long value = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || value < 0 || value > 1000) {
      *error = "--lags: '" + item + "' is not a number of ticks in [0, 1000]";
      return false;
    }
    lags->push_back(static_cast<int>(value));
  }
  if (lags->empty()) {
    *error = "--lags is empty";
    return false;
  }
  return true;
}

std::string FormatInterval(const MeanInterval& value, double scale) {
  char text[64];
  if (!std::isfinite(value.mean)) return "nan";
  if (!std::isfinite(value.half_width_95)) {
    std::snprintf(text, sizeof(text), "%.2f", scale * value.mean);
  } else {
    std::snprintf(text, sizeof(text), "%.2f +- %.2f", scale * value.mean, scale * value.half_width_95);
  }
  return text;
}

}  // namespace

// The paper table over many drives: each cell the mean and 95% interval over
// the drives (overruns summed); then, per case, the lowest RMSE_pos and
// hidden_RMSE and the methods tied with it (intervals that overlap).
void PrintPaperSeedTable(const PaperSeedRuns& runs, const std::string& format, std::FILE* out) {
  struct Column {
    const char* csv_name;  // without the unit
    const char* csv_unit;
    const char* table_name;
    double table_scale;
    double (*value)(const PaperCaseMetrics&);
  };
  const std::vector<Column> columns = {
      {"mean_err_x", "_m", "ME_x_mm", 1e3, [](const PaperCaseMetrics& m) { return m.mean_err_x_m; }},
      {"mean_err_y", "_m", "ME_y_mm", 1e3, [](const PaperCaseMetrics& m) { return m.mean_err_y_m; }},
      {"mean_err_yaw", "_rad", "ME_yaw_mrad", 1e3, [](const PaperCaseMetrics& m) { return m.mean_err_yaw_rad; }},
      {"mean_abs_err_x", "_m", "MAE_x_mm", 1e3, [](const PaperCaseMetrics& m) { return m.mean_abs_err_x_m; }},
      {"mean_abs_err_y", "_m", "MAE_y_mm", 1e3, [](const PaperCaseMetrics& m) { return m.mean_abs_err_y_m; }},
      {"mean_abs_err_yaw", "_rad", "MAE_yaw_mrad", 1e3,
       [](const PaperCaseMetrics& m) { return m.mean_abs_err_yaw_rad; }},
      {"rmse_pos", "_m", "RMSE_pos_mm", 1e3, [](const PaperCaseMetrics& m) { return m.rmse_pos_m; }},
      {"hidden_marker_rmse", "_m", "hidden_RMSE_mm", 1e3,
       [](const PaperCaseMetrics& m) { return m.hidden_marker_rmse_m; }},
      {"p99_solve", "_us", "p99_us", 1.0, [](const PaperCaseMetrics& m) { return m.p99_solve_us; }},
  };
  auto interval = [&](size_t c, size_t m, const Column& column) {
    std::vector<double> samples;
    for (const PaperCaseMetrics& metrics : runs.metrics[c][m]) samples.push_back(column.value(metrics));
    return MeanWithInterval95(samples);
  };
  auto overruns = [&](size_t c, size_t m) {
    int total = 0;
    for (int n : runs.overruns[c][m]) total += n;
    return total;
  };
  // The incremental window's ticks solved over the whole window, per drive (0 for the others).
  auto resolves = [&](size_t c, size_t m) {
    int total = 0;
    for (int n : runs.full_resolves[c][m]) total += n;
    return static_cast<double>(total) / std::max(1, runs.seeds);
  };
  const unsigned long long first = runs.first_seed, last = runs.first_seed + runs.seeds - 1;
  if (format == "csv") {
    std::fprintf(out, "case,method,offline,seeds");
    for (const Column& column : columns) std::fprintf(out, ",%s%s,%s_ci95%s", column.csv_name, column.csv_unit,
                                                      column.csv_name, column.csv_unit);
    std::fprintf(out, ",overruns,full_resolves_per_drive\n");
    for (size_t c = 0; c < runs.cases.size(); ++c) {
      for (size_t m = 0; m < runs.methods.size(); ++m) {
        std::fprintf(out, "%d,%s,%d,%d", runs.cases[c], runs.methods[m].c_str(), runs.offline[m] ? 1 : 0,
                     runs.seeds);
        for (const Column& column : columns) {
          const MeanInterval value = interval(c, m, column);
          std::fprintf(out, ",%.9g,%.9g", value.mean, value.half_width_95);
        }
        std::fprintf(out, ",%d,%.3f\n", overruns(c, m), resolves(c, m));
      }
    }
    return;
  }
  std::fprintf(out,
               "Paper cases (simulated truck, Table IV layout) over %d drives per case (seeds %llu..%llu): "
               "mean +- 95%% interval over the drives. Errors = estimate - truth, mm and mrad; solve time "
               "per tick, us; overruns summed over the drives; resolves: the incremental window's "
               "ticks solved over the whole window, per drive.\n",
               runs.seeds, first, last);
  // Every cell formatted first: a column is as wide as its widest cell (at
  // least 16; the methods at least 20), so that a long cell (a p99 under
  // load) does not shift the rest of its row out of line with the header.
  std::vector<std::vector<std::string>> cells;  // per row (case, method), per column
  std::vector<int> widths(columns.size(), 16);
  for (size_t c = 0; c < runs.cases.size(); ++c) {
    for (size_t m = 0; m < runs.methods.size(); ++m) {
      cells.emplace_back();
      for (size_t k = 0; k < columns.size(); ++k) {
        cells.back().push_back(FormatInterval(interval(c, m, columns[k]), columns[k].table_scale));
        widths[k] = std::max({widths[k], static_cast<int>(cells.back().back().size()),
                              static_cast<int>(std::strlen(columns[k].table_name))});
      }
    }
  }
  int method_width = 20;
  for (size_t m = 0; m < runs.methods.size(); ++m) {
    method_width = std::max(method_width, static_cast<int>(MethodLabel(runs.methods[m], runs.offline[m]).size()));
  }
  std::fprintf(out, "%-4s %-*s", "case", method_width, "method");
  for (size_t k = 0; k < columns.size(); ++k) std::fprintf(out, " %*s", widths[k], columns[k].table_name);
  std::fprintf(out, " %8s %8s\n", "overruns", "resolves");
  size_t row = 0;
  for (size_t c = 0; c < runs.cases.size(); ++c) {
    for (size_t m = 0; m < runs.methods.size(); ++m, ++row) {
      std::fprintf(out, "%-4d %-*s", runs.cases[c], method_width,
                   MethodLabel(runs.methods[m], runs.offline[m]).c_str());
      for (size_t k = 0; k < columns.size(); ++k) std::fprintf(out, " %*s", widths[k], cells[row][k].c_str());
      std::fprintf(out, " %8d %8.1f\n", overruns(c, m), resolves(c, m));
    }
  }
  std::fprintf(out, "\nLowest mean per case; the methods whose 95%% intervals overlap it are tied with it.\n");
  for (size_t c = 0; c < runs.cases.size(); ++c) {
    std::string line = "case " + std::to_string(runs.cases[c]) + ":";
    for (size_t k : {size_t{6}, size_t{7}}) {  // RMSE_pos, hidden_RMSE
      const Column& column = columns[k];
      int best = -1;
      std::vector<MeanInterval> values;
      for (size_t m = 0; m < runs.methods.size(); ++m) {
        values.push_back(interval(c, m, column));
        if (std::isfinite(values[m].mean) && (best < 0 || values[m].mean < values[best].mean)) {
          best = static_cast<int>(m);
        }
      }
      line += std::string("  ") + column.table_name + " ";
      if (best < 0) {
        line += "nan;";
        continue;
      }
      line += MethodLabel(runs.methods[best], runs.offline[best]) + " " +
              FormatInterval(values[best], column.table_scale);
      std::string ties;
      const double best_high = values[best].mean + (std::isfinite(values[best].half_width_95)
                                                        ? values[best].half_width_95 : 0.0);
      for (size_t m = 0; m < runs.methods.size(); ++m) {
        if (static_cast<int>(m) == best || !std::isfinite(values[m].mean)) continue;
        const double low = values[m].mean - (std::isfinite(values[m].half_width_95) ? values[m].half_width_95 : 0.0);
        if (low <= best_high) ties += (ties.empty() ? "" : ", ") + MethodLabel(runs.methods[m], runs.offline[m]);
      }
      line += ties.empty() ? ";" : " (tie: " + ties + ");";
    }
    line.pop_back();
    std::fprintf(out, "%s\n", line.c_str());
  }
}

namespace {

// Accuracy against lag on the paper cases: per case, mode and lag, the
// position RMSE and the hidden-marker RMSE over `seeds` drives, mean and 95%
// interval; a figure of both against the lag, averaged over the cases with
// hidden markers.
bool RunPaperLagStudy(const EvaluationRequest& request, const std::vector<int>& cases,
                      const PaperCaseOptions& base_options, std::FILE* out, int* exit_code,
                      std::string* error) {
  std::vector<int> lags;
  if (!ParseLagList(request.lags, &lags, error)) return Fail(2, *error, exit_code, error);
  const int max_lag = *std::max_element(lags.begin(), lags.end());
  PaperCaseOptions options = base_options;
  if (options.estimator.window.window_ticks <= max_lag) {
    return Fail(2, "--lags: the window of " + std::to_string(options.estimator.window.window_ticks) +
                       " ticks holds lags up to " + std::to_string(options.estimator.window.window_ticks - 1) +
                       " (give --window)",
                exit_code, error);
  }
  const std::vector<std::string> modes = {"ekf", "window"};
  std::vector<std::string> methods;
  for (const std::string& mode : modes) {
    for (int lag : lags) methods.push_back(mode + "@" + std::to_string(lag));
  }
  TruckActuatorModel actuator;
  if (!FitPaperActuatorModel(options, &actuator, error)) return Fail(1, *error, exit_code, error);
  PaperSeedCallbacks callbacks;
  if (request.progress) {
    callbacks.progress = [](int done, int total, int case_number, uint64_t seed) {
      std::fprintf(stderr, "\rmocap_evaluate: lag study, run %d of %d (case %d, seed %llu)", done + 1, total,
                   case_number, static_cast<unsigned long long>(seed));
    };
  }
  PaperSeedRuns runs;
  if (!RunPaperCasesOverSeeds(cases, options, request.seeds, actuator, methods, callbacks, &runs, error)) {
    return Fail(1, *error, exit_code, error);
  }
  if (request.progress) std::fprintf(stderr, "\n");
  // [case][method] -> per-seed samples.
  std::map<int, std::vector<std::vector<double>>> position, seen, hidden;
  for (size_t ci = 0; ci < cases.size(); ++ci) {
    const int c = cases[ci];
    position[c].assign(methods.size(), {});
    seen[c].assign(methods.size(), {});
    hidden[c].assign(methods.size(), {});
    for (size_t i = 0; i < methods.size(); ++i) {
      for (const PaperCaseMetrics& metrics : runs.metrics[ci][i]) {
        position[c][i].push_back(metrics.rmse_pos_m);
        seen[c][i].push_back(metrics.rmse_pos_seen_m);
        hidden[c][i].push_back(metrics.hidden_marker_rmse_m);
      }
    }
  }
  const double tick_s = 1.0 / options.estimator.rate_hz;
  const std::string frames = request.frames.empty() ? "default" : request.frames;
  if (request.format == "csv") {
    std::fprintf(out, "case,mode,frames,lag_ticks,latency_s,seeds,rmse_pos_m,rmse_pos_ci95_m,rmse_pos_seen_m,"
                      "rmse_pos_seen_ci95_m,hidden_marker_rmse_m,hidden_marker_rmse_ci95_m\n");
  } else {
    std::fprintf(out, "Accuracy against lag: %d seeds per case (seeds %llu..%llu), mean +- 95%% interval, mm. "
                      "latency = lag x %.2f s. frames: %s.\n",
                 request.seeds, static_cast<unsigned long long>(request.seed),
                 static_cast<unsigned long long>(request.seed + request.seeds - 1), tick_s,
                 request.frames.empty() ? "each estimator's default (newest)"
                                        : request.frames.c_str());
    std::fprintf(out, "%-4s %-6s %4s %9s %22s %22s %22s\n", "case", "mode", "lag", "latency_s", "RMSE_pos_mm",
                 "seen_RMSE_pos_mm", "hidden_RMSE_mm");
  }
  for (int c : cases) {
    for (size_t i = 0; i < methods.size(); ++i) {
      int lag = 0;
      const std::string mode = MethodWithoutLag(methods[i], &lag);
      const MeanInterval p = MeanWithInterval95(position[c][i]);
      const MeanInterval v = MeanWithInterval95(seen[c][i]);
      const MeanInterval h = MeanWithInterval95(hidden[c][i]);
      if (request.format == "csv") {
        std::fprintf(out, "%d,%s,%s,%d,%.3f,%d,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", c, mode.c_str(), frames.c_str(),
                     lag, lag * tick_s, p.n, p.mean, p.half_width_95, v.mean, v.half_width_95, h.mean,
                     h.half_width_95);
      } else {
        std::fprintf(out, "%-4d %-6s %4d %9.2f %22s %22s %22s\n", c, mode.c_str(), lag, lag * tick_s,
                     FormatInterval(p, 1e3).c_str(), FormatInterval(v, 1e3).c_str(),
                     FormatInterval(h, 1e3).c_str());
      }
    }
  }
  if (request.plots_dir.empty()) {
    *exit_code = 0;
    return true;
  }
  // Figures: hidden-marker and position RMSE against the lag, the mean over
  // the cases with hidden markers (per seed, then over the seeds), with bands.
  for (const char* quantity : {"hidden", "position"}) {
    SvgPlot plot;
    const bool is_hidden = std::string(quantity) == "hidden";
    plot.title = is_hidden ? "Hidden-marker RMSE against lag (paper cases 2-7, mean over cases)"
                           : "Position RMSE against lag (paper cases 2-7, mean over cases)";
    plot.x_label = "lag, ticks (x " + std::to_string(tick_s).substr(0, 4) + " s of latency)";
    plot.y_label = is_hidden ? "hidden-marker RMSE, mm" : "position RMSE, mm";
    for (size_t m = 0; m < modes.size(); ++m) {
      SvgSeries series;
      series.label = modes[m];
      series.markers = true;
      SvgBand band;
      band.label = modes[m] + " 95% interval";
      band.color = m == 0 ? "#1f77b4" : "#ff7f0e";
      series.color = band.color;
      for (size_t l = 0; l < lags.size(); ++l) {
        const size_t i = m * lags.size() + l;
        std::vector<double> per_seed(request.seeds, 0.0);
        int counted = 0;
        for (int c : cases) {
          if (c == 1) continue;  // nothing hidden
          const std::vector<double>& samples = is_hidden ? hidden[c][i] : position[c][i];
          for (int s = 0; s < request.seeds; ++s) per_seed[s] += samples[s];
          ++counted;
        }
        if (counted == 0) continue;
        for (double& v : per_seed) v = 1e3 * v / counted;
        const MeanInterval value = MeanWithInterval95(per_seed);
        series.x.push_back(lags[l]);
        series.y.push_back(value.mean);
        band.x.push_back(lags[l]);
        const double half = std::isfinite(value.half_width_95) ? value.half_width_95 : 0.0;
        band.lower.push_back(value.mean - half);
        band.upper.push_back(value.mean + half);
      }
      plot.series.push_back(series);
      if (request.seeds > 1) plot.bands.push_back(band);
    }
    const std::string path = request.plots_dir + "/lag_" + quantity + "_rmse.svg";
    if (!WriteSvgPlot(plot, path, error)) return Fail(1, *error, exit_code, error);
  }
  *exit_code = 0;
  return true;
}

// ------------------------------------------------------------ real captures

}  // namespace

bool SetRealCaptureModel(const std::string& model, EstimatorConfig* config,
                         RigidBodyCalibrationOptions* calibration, std::string* error) {
  if (!SetModelByName(model, config, error) ||
      (!config->spatial && config->model.kind == ProcessModelKind::kTruck)) {
    // Every model but the truck, which needs controls.
    std::string names;
    for (const std::string& name : ModelNames()) {
      if (name == ToString(ProcessModelKind::kTruck)) continue;
      names += (names.empty() ? "" : ", ") + name;
    }
    *error = "--model='" + model + "': expected one of " + names;
    return false;
  }
  calibration->planar = !config->spatial;
  if (config->spatial) calibration->align_x_with_motion = false;
  return config->IsValid(error);
}

namespace {

// The estimator as a fill method: runs on the frames it is given (every frame a
// tick) and fills each hidden sample with the estimate's marker of that frame.
FillMethod EstimatorFill(const EstimatorConfig& config, const RigidBody& body) {
  return [config, body](const Recording& body_with_hidden, const HiddenMask& hidden) {
    std::string error;
    std::vector<Estimate> estimates;
    std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, &error);
    OfflineRunOptions run_options;
    run_options.rate_hz = 0.0;
    if (estimator == nullptr ||
        !RunOffline(body_with_hidden, run_options, estimator.get(), &estimates, &error)) {
      estimates.clear();  // hidden samples stay unfilled (counted)
    }
    return FillFromEstimates(body_with_hidden, hidden, estimates);
  };
}

// An offline smoother of the whole capture as a fill method: the two-filter
// smoother (SmoothOffline) or the batch (SmoothBatch).
using WholeCaptureSmoother = std::function<bool(const Recording&, const EstimatorConfig&, const RigidBody&,
                                                std::vector<Estimate>*, std::string*)>;
FillMethod OfflineFill(const EstimatorConfig& config, const RigidBody& body, WholeCaptureSmoother smoother) {
  return [config, body, smoother](const Recording& body_with_hidden, const HiddenMask& hidden) {
    std::string error;
    std::vector<Estimate> estimates;
    if (!smoother(body_with_hidden, config, body, &estimates, &error)) estimates.clear();
    return FillFromEstimates(body_with_hidden, hidden, estimates);
  };
}

void PrintGapTable(const std::vector<GapResultRow>& rows, const std::vector<std::string>& methods,
                   const std::vector<bool>& offline, std::FILE* out) {
  if (rows.empty()) return;
  std::fprintf(out, "%s body %s: hidden-marker RMSE over the gap, mm\n", rows[0].file.c_str(),
               rows[0].body.c_str());
  std::fprintf(out, "%6s %6s %4s", "hidden", "gap_s", "n");
  for (size_t i = 0; i < methods.size(); ++i) {
    std::fprintf(out, " %12s", MethodLabel(methods[i], offline[i]).c_str());
  }
  std::fprintf(out, "\n");
  std::map<std::pair<int, double>, std::map<std::string, const GapResultRow*>> table;
  for (const GapResultRow& row : rows) table[{row.hidden, row.gap_s}][row.method] = &row;
  for (const auto& entry : table) {
    const GapResultRow* any = entry.second.begin()->second;
    std::fprintf(out, "%6d %6.2f %4d", entry.first.first, entry.first.second, any->n);
    for (const std::string& method : methods) {
      auto it = entry.second.find(method);
      const double rmse_mm = it == entry.second.end() ? kNaN : 1000.0 * it->second->hidden_marker_rmse_m;
      std::fprintf(out, " %12.1f", rmse_mm);
    }
    std::fprintf(out, "\n");
  }
}

bool WriteGapPlots(const std::vector<GapResultRow>& rows, const std::vector<std::string>& methods,
                   const std::vector<bool>& offline, const std::string& dir,
                   const std::string& body_name, std::string* error) {
  std::map<int, std::vector<const GapResultRow*>> by_hidden;
  for (const GapResultRow& row : rows) by_hidden[row.hidden].push_back(&row);
  std::string safe_body = body_name;
  for (char& c : safe_body) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  for (const auto& entry : by_hidden) {
    SvgPlot plot;
    plot.title = body_name + ": hidden-marker RMSE against gap length, " +
                 std::to_string(entry.first) + " marker(s) hidden";
    plot.x_label = "gap length (s)";
    plot.y_label = "hidden-marker RMSE (mm, log scale)";
    plot.log_y = true;
    for (size_t i = 0; i < methods.size(); ++i) {
      SvgSeries series{MethodLabel(methods[i], offline[i]), {}, {}, "", 1.5};
      series.markers = true;
      series.dashed = offline[i];
      for (const GapResultRow* row : entry.second) {
        if (row->method != methods[i]) continue;
        series.x.push_back(row->gap_s);
        series.y.push_back(1000.0 * row->hidden_marker_rmse_m);
      }
      plot.series.push_back(series);
    }
    const std::string path =
        dir + "/" + safe_body + "_gap_rmse_hidden" + std::to_string(entry.first) + ".svg";
    if (!WriteSvgPlot(plot, path, error)) return false;
  }
  return true;
}

bool RunRealCapture(const EvaluationRequest& request, std::FILE* out, int* exit_code,
                    std::string* error) {
  if (request.body_prefix.empty() == request.markers.empty()) {
    return Fail(2, "--input needs exactly one of --body_prefix or --markers", exit_code, error);
  }
  if (request.format != "table" && request.format != "csv") {
    return Fail(2, "--format='" + request.format + "': expected table or csv", exit_code, error);
  }
  GapProtocolOptions protocol;
  if (!ParseDoubleList(request.gaps_s, &protocol.gap_lengths_s, error)) {
    return Fail(2, "--gaps_s: " + *error, exit_code, error);
  }
  protocol.max_trials = request.max_trials;
  protocol.seed = request.seed;
  if (!protocol.IsValid(error)) return Fail(2, *error, exit_code, error);

  Recording recording;
  if (!ReadRecording(request.input, &recording, error)) return Fail(1, *error, exit_code, error);
  PrintReadWarnings(recording.read_warnings, "mocap_evaluate", stderr);
  std::vector<int> indices;
  const bool selected =
      request.body_prefix.empty()
          ? SelectMarkersByName(recording.labels(), SplitCommaList(request.markers), &indices, error)
          : SelectMarkersByPrefix(recording.labels(), request.body_prefix, &indices, error);
  if (!selected) return Fail(2, request.input + ": " + *error, exit_code, error);
  const Recording body_recording = recording.SelectMarkers(indices);
  const std::string body_name = request.body_prefix.empty() ? request.markers : request.body_prefix;

  MeanLayout layout;
  if (!ComputeMeanLayout(body_recording, MeanLayoutOptions(), &layout, error)) {
    return Fail(1, request.input + ": " + *error, exit_code, error);
  }
  std::vector<NamedFillMethod> all = ReferenceFillMethods(layout.marker_body_m, ReferenceFillOptions());
  std::vector<int> lags;
  std::vector<std::string> lag_methods;
  if (!request.lags.empty()) {
    if (!ParseLagList(request.lags, &lags, error)) return Fail(2, *error, exit_code, error);
    if (!request.methods.empty()) {
      return Fail(2, "--lags runs both estimators at each lag: leave --methods out", exit_code, error);
    }
  }

  // The estimators, on the model chosen for the body.
  std::vector<std::string> wanted = SplitCommaList(request.methods);
  const std::string model = request.model.empty() ? "constant_velocity_3d" : request.model;
  const bool want_estimators =
      wanted.empty() || std::find_if(wanted.begin(), wanted.end(), [](const std::string& m) {
                          return m == "ekf" || m == "batch" || m.rfind("window", 0) == 0;
                        }) != wanted.end();
  if (want_estimators) {
    EstimatorConfig config;
    config.rate_hz = 0.0;
    config.window.max_solve_ms = kOfflineBudgetMs;  // see RunPaper
    config.window_3d.max_solve_ms = kOfflineBudgetMs;
    if (request.window_ticks > 0) {
      config.window.window_ticks = request.window_ticks;
      config.window_3d.window_ticks = request.window_ticks;
    }
    if (!ApplyWindowSolve(request, {&config.window, &config.window_3d}, error)) {
      return Fail(2, *error, exit_code, error);
    }
    if (request.max_solve_ms > 0) {
      config.window.max_solve_ms = request.max_solve_ms;
      config.window_3d.max_solve_ms = request.max_solve_ms;
    }
    if (request.max_iterations > 0) {
      config.window.max_iterations = request.max_iterations;
      config.window_3d.max_iterations = request.max_iterations;
    }
    SetProcessNoiseLevelEnabled(request.adapt_process_noise, &config);
    RigidBody body;
    RigidBodyCalibrationOptions calibration;
    if (!SetRealCaptureModel(model, &config, &calibration, error)) {
      return Fail(2, *error, exit_code, error);
    }
    if (!RigidBody::Calibrate(body_recording, calibration, &body, error)) {
      return Fail(1, request.input + ": layout calibration: " + *error, exit_code, error);
    }
    for (const char* mode : {"ekf", "window"}) {
      EstimatorConfig mode_config = config;
      mode_config.mode = mode;
      all.push_back({mode, false, EstimatorFill(mode_config, body)});
    }
    // A variant of the window: `edit` applied to both model families' options.
    auto add_window_variant = [&](const char* name, const std::function<void(WindowOptions*)>& edit) {
      EstimatorConfig variant = config;
      variant.mode = "window";
      for (WindowOptions* window : {&variant.window, &variant.window_3d}) edit(window);
      all.push_back({name, false, EstimatorFill(variant, body)});
    };
    add_window_variant("window_full", [](WindowOptions* window) {
      window->window_solve = WindowSolve::kFull;
    });
    // The window solved to Ceres' tolerances at every tick (no early stop, up
    // to 50 iterations, whatever --max_iterations says; within the tick budget,
    // 1000 ms unless --max_solve_ms sets a smaller one): what the default's
    // early stop (converged_step_norm, converged_relative_decrease,
    // max_iterations) changes where the pose is weakly determined.
    add_window_variant("window_converged", [](WindowOptions* window) {
      window->max_iterations = 50;
      window->converged_step_norm = 0.0;
      window->converged_relative_decrease = 0.0;
    });
    // The lag study: each estimator at each lag (a lag is a frame here), given
    // as many frames after each window as the longest lag looks ahead.
    for (int lag : lags) {
      for (const char* mode : {"ekf", "window"}) {
        EstimatorConfig mode_config = config;
        mode_config.mode = mode;
        mode_config.lag_ticks = lag;
        // A window holds lags up to its length - 1: longer lags get a longer window.
        for (WindowOptions* window : {&mode_config.window, &mode_config.window_3d}) {
          window->window_ticks = std::max(window->window_ticks, lag + 1);
        }
        all.push_back({std::string(mode) + "@" + std::to_string(lag), false, EstimatorFill(mode_config, body)});
        lag_methods.push_back(all.back().name);
      }
      protocol.extra_frames_after = std::max(protocol.extra_frames_after, lag);
    }
    for (const char* mode : {"ekf", "window"}) {
      EstimatorConfig mode_config = config;
      mode_config.mode = mode;
      all.push_back({std::string(mode) + "_smoothed", true, OfflineFill(mode_config, body, SmoothOffline)});
    }
    EstimatorConfig batch_config = config;
    batch_config.mode = "batch";
    batch_config.batch.compute_covariance = false;  // the fills use none
    if (request.batch_intensity_bandwidth_s >= 0.0) {
      batch_config.batch.intensity_bandwidth_s = request.batch_intensity_bandwidth_s;
    }
    all.push_back({"batch", true,
                   OfflineFill(batch_config, body,
                               [](const Recording& recording, const EstimatorConfig& c, const RigidBody& b,
                                  std::vector<Estimate>* estimates, std::string* error) {
                                 return SmoothBatch(recording, c, b, estimates, error);
                               })});
    protocol.history_s = request.history_s;
  }
  std::vector<NamedFillMethod> methods;
  if (!lags.empty()) {
    for (const NamedFillMethod& method : all) {
      if (std::find(lag_methods.begin(), lag_methods.end(), method.name) != lag_methods.end()) {
        methods.push_back(method);
      }
    }
  } else if (wanted.empty()) {
    for (const NamedFillMethod& method : all) {
      if (method.name.find('@') == std::string::npos) methods.push_back(method);
    }
  } else {
    for (const std::string& name : wanted) {
      auto it = std::find_if(all.begin(), all.end(),
                             [&name](const NamedFillMethod& m) { return m.name == name; });
      if (it == all.end()) {
        return Fail(2, "--methods: unknown method '" + name +
                           "' for a real capture (hold, cv, rigid, spline, ekf, window, window_full, "
                           "window_converged, ekf_smoothed, window_smoothed, batch)",
                    exit_code, error);
      }
      methods.push_back(*it);
    }
  }
  std::vector<std::string> names;
  std::vector<bool> offline;
  for (const NamedFillMethod& method : methods) {
    names.push_back(method.name);
    offline.push_back(method.offline);
  }
  std::vector<GapResultRow> rows;
  GapProgressCallback progress;
  if (request.progress) {
    progress = [](int done, int total) {
      std::fprintf(stderr, "\rmocap_evaluate: %d of %d rows", done, total);
      if (done == total) std::fprintf(stderr, "\n");
    };
  }
  std::string file_name = request.input;
  const size_t slash = file_name.find_last_of('/');
  if (slash != std::string::npos) file_name = file_name.substr(slash + 1);
  if (!RunGapProtocol(body_recording, file_name, body_name, methods, protocol, &rows, error,
                      progress)) {
    return Fail(1, *error, exit_code, error);
  }
  if (request.format == "csv") {
    std::fprintf(out, "%s\n", kGapProtocolCsvHeader);
    for (const GapResultRow& row : rows) std::fprintf(out, "%s\n", FormatGapCsvRow(row).c_str());
  } else {
    PrintGapTable(rows, names, offline, out);
  }
  for (const GapResultRow& row : rows) {
    if (row.unfilled_samples > 0) {
      std::fprintf(stderr, "mocap_evaluate: %s left %d hidden samples unfilled (hidden %d, gap %.2f s)\n",
                   row.method.c_str(), row.unfilled_samples, row.hidden, row.gap_s);
    }
  }
  if (!request.plots_dir.empty()) {
    if (!MakeDirectory(request.plots_dir, error) ||
        !WriteGapPlots(rows, names, offline, request.plots_dir, body_name, error)) {
      return Fail(1, *error, exit_code, error);
    }
  }
  *exit_code = 0;
  return true;
}

}  // namespace

bool RunEvaluation(const EvaluationRequest& request, std::FILE* out, int* exit_code,
                   std::string* error) {
  if (request.cases.empty() == request.input.empty()) {
    return Fail(2, "give exactly one of --cases=paper (simulated truck) or --input=FILE (real "
                   "capture); see --help",
                exit_code, error);
  }
  if (request.cases.empty() && ((!request.truth.empty() && request.truth != "model") ||
                                 !request.origin_weights.empty())) {
    return Fail(2, "--truth and --origin_weights apply to the simulated cases (--cases) only", exit_code, error);
  }
  return request.cases.empty() ? RunRealCapture(request, out, exit_code, error)
                               : RunPaper(request, out, exit_code, error);
}

}  // namespace mocap
