#include "mocap/eval/fault_study.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <sstream>

#include "mocap/estimation/offline_run.h"
#include "mocap/eval/evaluation_report.h"
#include "mocap/eval/paper_cases.h"
#include "mocap/io/recording_file.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// The window's tick budget offline, so that results do not depend on the
// machine's load (as evaluation_report.cc's).
constexpr double kOfflineBudgetMs = 1000.0;

// An integer in [0, n) from the raw engine output (rejection sampling).
uint64_t Draw(std::mt19937_64* engine, uint64_t n) {
  const uint64_t limit = std::numeric_limits<uint64_t>::max() - std::numeric_limits<uint64_t>::max() % n;
  uint64_t value;
  do {
    value = (*engine)();
  } while (value >= limit);
  return value % n;
}

double Rmse(double sum_sq, int64_t count) {
  return count > 0 ? std::sqrt(sum_sq / static_cast<double>(count)) : kNaN;
}

EstimatorConfig MethodConfig(const EstimatorConfig& base, const std::string& method) {
  EstimatorConfig config = base;
  const std::string mode = MethodWithoutLag(method, &config.lag_ticks);
  config.mode = mode;
  for (WindowOptions* window : {&config.window, &config.window_3d}) {
    window->window_ticks = std::max(window->window_ticks, config.lag_ticks + 1);
  }
  return config;
}

bool RunMethod(const Recording& recording, const RigidBody& body, const EstimatorConfig& config,
               std::vector<Estimate>* estimates, std::string* error) {
  std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, error);
  if (estimator == nullptr) return false;
  OfflineRunOptions run_options;
  run_options.rate_hz = config.rate_hz;
  estimates->clear();
  return RunOffline(recording, run_options, estimator.get(), estimates, error);
}

// The markers seen in every frame of [first, end).
std::vector<int> MarkersSeenThroughout(const Recording& recording, int first, int end) {
  std::vector<int> markers;
  for (int i = 0; i < recording.num_markers(); ++i) {
    bool seen = true;
    for (int f = first; f < end && seen; ++f) seen = recording.IsSeen(f, i);
    if (seen) markers.push_back(i);
  }
  return markers;
}

// Scores one faulted run against the unfaulted one into the cell.
void Score(const std::vector<Estimate>& unfaulted, const std::vector<Estimate>& faulted,
           const Recording& recording, const FrameSpan& span, const FaultStudyOptions& options,
           FaultCell* cell) {
  const double first_s = recording.time_s(span.first_frame);
  const double last_s = recording.time_s(span.end_frame - 1);
  const size_t n = std::min(unfaulted.size(), faulted.size());
  std::vector<double> marker_error_m(n, kNaN);
  for (size_t k = 0; k < n; ++k) {
    const Estimate& a = unfaulted[k];
    const Estimate& b = faulted[k];
    if (!HasPose(a.status) || !HasPose(b.status)) continue;
    double sq = 0.0;
    int count = 0;
    for (size_t i = 0; i < a.marker_world_m.size() && i < b.marker_world_m.size(); ++i) {
      const double d2 = (b.marker_world_m[i] - a.marker_world_m[i]).squaredNorm();
      if (!std::isfinite(d2)) continue;
      sq += d2;
      ++count;
    }
    const double position_sq = (b.position_world_m - a.position_world_m).squaredNorm();
    if (count > 0) marker_error_m[k] = std::sqrt(sq / count);
    const double t = b.time_s;
    if (t >= first_s - 1e-9 && t <= last_s + 1e-9) {
      cell->marker_sq_during += sq;
      cell->marker_samples_during += count;
      cell->position_sq_during += position_sq;
      ++cell->ticks_during;
      cell->rejected += b.markers_rejected;
      cell->rejected_unfaulted += a.markers_rejected;
    } else if (t > last_s + 1e-9 && t <= last_s + options.after_s + 1e-9) {
      cell->marker_sq_after += sq;
      cell->marker_samples_after += count;
      cell->position_sq_after += position_sq;
      ++cell->ticks_after;
      cell->rejected += b.markers_rejected;
      cell->rejected_unfaulted += a.markers_rejected;
    }
  }
  // Recovery: from the first tick after the fault, the first from which the
  // error stays below the threshold (a tick without an error breaks the run).
  size_t first_after = n;
  for (size_t k = 0; k < n; ++k) {
    if (faulted[k].time_s > last_s + 1e-9) {
      first_after = k;
      break;
    }
  }
  if (first_after == n) return;
  size_t recovered_at = n;
  for (size_t k = n; k-- > first_after;) {
    if (!(marker_error_m[k] < options.recovery_threshold_m)) break;
    recovered_at = k;
  }
  if (recovered_at == n) return;  // not recovered
  const int ticks = static_cast<int>(recovered_at - first_after);
  ++cell->recovered;
  cell->recovery_ticks_sum += ticks;
  cell->recovery_ticks_max = std::max(cell->recovery_ticks_max, ticks);
}

FaultCell* CellFor(std::vector<FaultCell>* cells, const std::string& fault,
                   const std::string& method) {
  for (FaultCell& cell : *cells) {
    if (cell.fault == fault && cell.method == method) return &cell;
  }
  cells->push_back(FaultCell());
  cells->back().fault = fault;
  cells->back().method = method;
  return &cells->back();
}

std::string FormatMm(double value_m) {
  if (!std::isfinite(value_m)) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f", 1e3 * value_m);
  return text;
}

std::string Format(double value, const char* format) {
  if (!std::isfinite(value)) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), format, value);
  return text;
}

}  // namespace

bool FaultStudyOptions::IsValid(std::string* error) const {
  if (faults.empty()) {
    *error = "fault study: no fault given";
    return false;
  }
  if (methods.empty()) {
    *error = "fault study: no method given";
    return false;
  }
  for (const std::string& method : methods) {
    std::string base;
    int lag = 0;
    if (!ParseLaggedMethod(method, &base, &lag, error)) return false;
    if (base != "ekf" && base != "window") {
      *error = "fault study: unknown method '" + method + "' (expected ekf, window, ekf@L, window@L)";
      return false;
    }
  }
  if (trials < 1) {
    *error = "fault study: trials must be >= 1, got " + std::to_string(trials);
    return false;
  }
  for (double value : {after_s, recovery_threshold_m}) {
    if (!(std::isfinite(value) && value > 0.0)) {
      *error = "fault study: after_s and recovery_threshold_m must be > 0";
      return false;
    }
  }
  if (!(margin_before_s >= 0.0 && margin_after_s >= 0.0)) {
    *error = "fault study: the margins must be >= 0 s";
    return false;
  }
  return true;
}

double FaultCell::MarkerRmseDuringM() const { return Rmse(marker_sq_during, marker_samples_during); }
double FaultCell::MarkerRmseAfterM() const { return Rmse(marker_sq_after, marker_samples_after); }
double FaultCell::PositionRmseDuringM() const { return Rmse(position_sq_during, ticks_during); }
double FaultCell::PositionRmseAfterM() const { return Rmse(position_sq_after, ticks_after); }
double FaultCell::MeanRecoveryTicks() const {
  return recovered > 0 ? static_cast<double>(recovery_ticks_sum) / recovered : kNaN;
}
double FaultCell::RejectedPerTrial() const {
  return trials > 0 ? static_cast<double>(rejected) / trials : kNaN;
}
double FaultCell::RejectedUnfaultedPerTrial() const {
  return trials > 0 ? static_cast<double>(rejected_unfaulted) / trials : kNaN;
}

bool RunFaultStudyOnRecording(const Recording& body_recording, const RigidBody& body,
                              const EstimatorConfig& config, const FaultStudyOptions& options,
                              std::vector<FaultCell>* cells, std::string* error) {
  if (!options.IsValid(error)) return false;
  if (body_recording.num_frames() < 2 || body_recording.num_markers() < 2) {
    *error = "fault study: the recording needs at least 2 frames and 2 markers";
    return false;
  }
  // The unfaulted run of every method.
  std::vector<std::vector<Estimate>> unfaulted(options.methods.size());
  for (size_t m = 0; m < options.methods.size(); ++m) {
    if (!RunMethod(body_recording, body, MethodConfig(config, options.methods[m]), &unfaulted[m],
                   error)) {
      return false;
    }
  }
  // The frames a fault may start at: the newest frame of each tick.
  std::vector<double> tick_time_s;
  std::vector<int> tick_frames;
  for (const std::vector<int>& tick :
       GroupFramesIntoTicks(body_recording, config.rate_hz, &tick_time_s)) {
    if (!tick.empty()) tick_frames.push_back(tick.back());
  }
  const double t0 = body_recording.time_s(0);
  const double t_end = body_recording.time_s(body_recording.num_frames() - 1);
  const double rate_hz = body_recording.rate_hz();
  for (FaultType type : options.faults) {
    const int span_frames = DefaultFaultFrames(type, rate_hz);
    std::vector<int> starts;
    for (int f : tick_frames) {
      const int end = f + span_frames;
      if (end > body_recording.num_frames()) continue;
      if (body_recording.time_s(f) - t0 < options.margin_before_s) continue;
      if (t_end - body_recording.time_s(end - 1) < options.margin_after_s) continue;
      starts.push_back(f);
    }
    if (starts.empty()) {
      *error = std::string("fault study: the recording is too short for a ") + ToString(type) +
               " fault of " + std::to_string(span_frames) + " frames with its margins";
      return false;
    }
    std::mt19937_64 engine(options.seed * 1000003u + static_cast<uint64_t>(type));
    for (int trial = 0; trial < options.trials; ++trial) {
      // A start with enough markers seen throughout (a bounded number of draws).
      int start = -1;
      std::vector<int> candidates;
      const int needed = type == FaultType::kSwap ? 2 : 1;
      for (int attempt = 0; attempt < 1000 && start < 0; ++attempt) {
        const int f = starts[Draw(&engine, starts.size())];
        candidates = MarkersSeenThroughout(body_recording, f, f + span_frames);
        if (static_cast<int>(candidates.size()) >= needed) start = f;
      }
      if (start < 0) {
        *error = std::string("fault study: no start for a ") + ToString(type) +
                 " fault with its markers seen throughout";
        return false;
      }
      const int a = candidates[Draw(&engine, candidates.size())];
      int b = a;
      if (type == FaultType::kSwap) {
        while (b == a) b = candidates[Draw(&engine, candidates.size())];
      }
      FaultedRecording faulted;
      if (!InjectDefaultFault(body_recording, type, a, b, start, engine(), &faulted, error)) {
        return false;
      }
      for (size_t m = 0; m < options.methods.size(); ++m) {
        std::vector<Estimate> estimates;
        if (!RunMethod(faulted.recording, body, MethodConfig(config, options.methods[m]),
                       &estimates, error)) {
          return false;
        }
        FaultCell* cell = CellFor(cells, ToString(type), options.methods[m]);
        ++cell->trials;
        Score(unfaulted[m], estimates, body_recording, faulted.span, options, cell);
      }
    }
  }
  return true;
}

bool RunSimulatedFaultStudy(const FaultStudyOptions& options, int seeds,
                            std::vector<FaultCell>* cells, std::string* error) {
  if (seeds < 1) {
    *error = "fault study: seeds must be >= 1, got " + std::to_string(seeds);
    return false;
  }
  PaperCaseOptions paper;
  TruckActuatorModel actuator;
  if (!FitPaperActuatorModel(paper, &actuator, error)) return false;
  EstimatorConfig config = paper.estimator;
  config.model.truck.actuator = actuator;
  config.window.max_solve_ms = kOfflineBudgetMs;
  for (int s = 0; s < seeds; ++s) {
    TruckSimulatorOptions sim_options;
    sim_options.seed = options.seed + static_cast<uint64_t>(s);
    TruckSimulation sim;
    if (!SimulateTruck(sim_options, &sim, error)) return false;
    FaultStudyOptions seeded = options;
    seeded.seed = sim_options.seed;
    if (!RunFaultStudyOnRecording(sim.markers, sim.body, config, seeded, cells, error)) {
      return false;
    }
  }
  return true;
}

std::string FaultTableMarkdown(const std::vector<FaultCell>& cells,
                               const FaultStudyOptions& options) {
  std::ostringstream out;
  out << "| fault | method | trials | marker RMSE during / after, mm | position RMSE during / "
         "after, mm | recovery, ticks (mean / max) | not recovered | rejected per trial "
         "(unfaulted) |\n";
  out << "|---|---|---|---|---|---|---|---|\n";
  for (const FaultCell& c : cells) {
    out << "| " << c.fault << " | " << c.method << " | " << c.trials << " | "
        << FormatMm(c.MarkerRmseDuringM()) << " / " << FormatMm(c.MarkerRmseAfterM()) << " | "
        << FormatMm(c.PositionRmseDuringM()) << " / " << FormatMm(c.PositionRmseAfterM())
        << " | " << Format(c.MeanRecoveryTicks(), "%.1f") << " / "
        << (c.recovered > 0 ? std::to_string(c.recovery_ticks_max) : "-") << " | "
        << c.trials - c.recovered << " | " << Format(c.RejectedPerTrial(), "%.1f") << " ("
        << Format(c.RejectedUnfaultedPerTrial(), "%.1f") << ") |\n";
  }
  out << "\nErrors against each method's own run on the unfaulted recording; after: the "
      << options.after_s << " s after the fault; recovered: the marker error stays below "
      << 1e3 * options.recovery_threshold_m << " mm from that tick to the end of the run.\n";
  return out.str();
}

bool RunFaultStudyRequest(const FaultStudyRequest& request, std::FILE* out, int* exit_code,
                          std::string* error) {
  *exit_code = 2;
  FaultStudyOptions options;
  if (!ParseFaultList(request.faults, &options.faults, error)) {
    *error = "--faults: " + *error;
    return false;
  }
  if (!request.methods.empty()) options.methods = SplitCommaList(request.methods);
  options.seed = request.seed;
  options.trials = request.trials;
  if (!options.IsValid(error)) return false;
  std::vector<FaultCell> cells;
  std::string title;
  if (request.input.empty()) {
    if (!request.body_prefix.empty() || !request.markers.empty()) {
      *error = "--body_prefix and --markers select a body of --input";
      return false;
    }
    *exit_code = 1;
    if (request.progress) {
      std::fprintf(stderr, "fault study: simulated paper drive, %d seed(s)\n", request.seeds);
    }
    if (!RunSimulatedFaultStudy(options, request.seeds, &cells, error)) return false;
    char text[160];
    std::snprintf(text, sizeof(text),
                  "Simulated paper drive (truck, 10 Hz ticks), seeds %llu..%llu, %d trials per "
                  "fault and seed",
                  static_cast<unsigned long long>(request.seed),
                  static_cast<unsigned long long>(request.seed + request.seeds - 1), options.trials);
    title = text;
  } else {
    if (request.body_prefix.empty() == request.markers.empty()) {
      *error = "--input needs one of --body_prefix or --markers";
      return false;
    }
    const std::string model = request.model.empty() ? "constant_velocity_3d" : request.model;
    // The model before the capture is read: a bad --model is a usage error.
    EstimatorConfig config;
    RigidBodyCalibrationOptions calibration;
    if (!SetRealCaptureModel(model, &config, &calibration, error)) return false;
    *exit_code = 1;
    Recording recording;
    if (!ReadRecording(request.input, &recording, error)) return false;
    std::vector<int> indices;
    const bool selected =
        request.body_prefix.empty()
            ? SelectMarkersByName(recording.labels(), SplitCommaList(request.markers), &indices,
                                  error)
            : SelectMarkersByPrefix(recording.labels(), request.body_prefix, &indices, error);
    if (!selected) {
      *exit_code = 2;
      *error = request.input + ": " + *error;
      return false;
    }
    const Recording body_recording = recording.SelectMarkers(indices);
    config.rate_hz = 0.0;  // every frame a tick, as the gap protocol
    config.window.max_solve_ms = kOfflineBudgetMs;
    config.window_3d.max_solve_ms = kOfflineBudgetMs;
    RigidBody body;
    if (!RigidBody::Calibrate(body_recording, calibration, &body, error)) {
      *error = request.input + ": layout calibration: " + *error;
      return false;
    }
    if (request.progress) {
      std::fprintf(stderr, "fault study: %s, %d markers, %d frames\n", request.input.c_str(),
                   body_recording.num_markers(), body_recording.num_frames());
    }
    if (!RunFaultStudyOnRecording(body_recording, body, config, options, &cells, error)) {
      *error = request.input + ": " + *error;
      return false;
    }
    const std::string name = request.body_prefix.empty() ? request.markers : request.body_prefix;
    const size_t slash = request.input.find_last_of('/');
    title = (slash == std::string::npos ? request.input : request.input.substr(slash + 1)) +
            ", body " + name + " (" + model + ", every frame a tick), " +
            std::to_string(options.trials) + " trials per fault";
  }
  std::fprintf(out, "%s\n\n%s", title.c_str(), FaultTableMarkdown(cells, options).c_str());
  *exit_code = 0;
  return true;
}

}  // namespace mocap
