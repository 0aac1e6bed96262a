#include "mocap/app/tracking_job.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <optional>
#include <thread>

#include <nlohmann/json.hpp>

#include "mocap/app/gap_fill.h"
#include "mocap/app/live_job.h"
#include "mocap/app/run_summary.h"
#include "mocap/app/worker_pool.h"
#include "mocap/estimation/batch_smoother.h"
#include "mocap/estimation/layout_bootstrap.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/two_filter_smoother.h"
#include "mocap/io/body_definition.h"
#include "mocap/io/estimate_csv.h"
#include "mocap/io/natnet_source.h"
#include "mocap/io/qtm_source.h"
#include "mocap/io/recording_file.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"
#include "mocap/model/rigid_body.h"

namespace mocap {
namespace {

bool FileExists(const std::string& path) { return std::ifstream(path).good(); }

bool IsBatch(const TrackingJobOptions& options) { return options.config.mode == "batch"; }

// One body of an offline run.
struct BodyRun {
  BodySelection selection;  // its name and its markers in the input recording
  Recording recording;      // only its markers
  RigidBody body;
  EstimatorConfig config;
  std::unique_ptr<Estimator> estimator;
  // --layout_from=online: the estimator that learns the layout (estimator is then null).
  std::unique_ptr<LayoutBootstrapEstimator> bootstrap;
  Estimator* active() const { return bootstrap ? bootstrap.get() : estimator.get(); }
  std::vector<Estimate> estimates;
  // A streamed run (keep_estimates false, see StreamedFill): the estimates
  // went into the fills and the summary as the batch made them; `estimates`
  // stays empty.
  bool streamed = false;
  std::vector<C3dSampleFill> fills;
  std::optional<BodyRunSummarizer> streamed_summary;
  // Set by the body's own task of the parallel run.
  bool ran = false;
  std::string run_error;
  int64_t num_estimates() const {
    return streamed ? streamed_summary->ticks() : static_cast<int64_t>(estimates.size());
  }
};

// A batch to a gap-filled C3D that keeps no estimates: the frame each
// tick's estimate describes.
struct StreamedFill {
  std::vector<int> estimate_frames;
};

// The body's batch: its estimates in run->estimates, or (stream not null)
// each one turned into its fills and counted in the summary as it comes.
bool RunBatch(const BatchProgress& progress, const StreamedFill* stream, BodyRun* run) {
  if (stream == nullptr) {
    return SmoothBatch(run->recording, run->config, run->body, &run->estimates, &run->run_error, progress);
  }
  // The fills and the summary use no covariance: not computed.
  EstimatorConfig config = run->config;
  config.batch.compute_covariance = false;
  run->streamed = true;
  run->fills.clear();
  run->streamed_summary.emplace(run->recording.num_markers());
  size_t k = 0;
  const BatchEstimateSink sink = [stream, run, &k](Estimate&& e) {
    const int frame = k < stream->estimate_frames.size() ? stream->estimate_frames[k] : -1;
    CollectGapFills(run->recording, run->selection.indices, frame, e, &run->fills);
    run->streamed_summary->Add(e);
    ++k;
  };
  return SmoothBatch(run->recording, config, run->body, sink, &run->run_error, progress);
}

// --smooth or --mode=batch: the body's estimates of every frame at once, the
// batch with its progress (pass, chunk) on the log or to on_batch_progress
// (body `index` of `num_bodies`), streamed into its fills where stream is set.
bool RunWholeCapture(const TrackingJobOptions& options, int index, int num_bodies, const StreamedFill* stream,
                     BodyRun* run) {
  if (!IsBatch(options)) return SmoothOffline(run->recording, run->config, run->body, &run->estimates, &run->run_error);
  if (options.on_batch_progress) {
    const auto& report = options.on_batch_progress;
    const BatchProgress progress = [&report, index, num_bodies](int pass, int passes, int chunk, int chunks) {
      report(index, num_bodies, static_cast<double>((pass - 1) * chunks + chunk - 1) / (passes * chunks));
    };
    return RunBatch(progress, stream, run);
  }
  const std::string name = run->selection.name;
  FILE* log = options.log;
  const BatchProgress progress = [log, name](int pass, int passes, int chunk, int chunks) {
    std::fprintf(log, "mocap_estimator: batch: body '%s': pass %d of %d, chunk %d of %d\n", name.c_str(), pass,
                 passes, chunk, chunks);
    std::fflush(log);
  };
  return RunBatch(progress, stream, run);
}

// The recordings a job reads besides the input.
struct AuxiliaryCaptures {
  Recording layout;
  Recording actuator;
  BodyDefinition body_definition;  // --body_def, when given
};

// The layout of a body from --body_def: every marker of the body must be defined.
bool BodyFromDefinition(const BodyDefinition& definition, const std::string& path,
                        const std::vector<std::string>& labels, RigidBody* body, std::string* error) {
  std::vector<Eigen::Vector3d> markers_body_m;
  for (const std::string& label : labels) {
    size_t i = 0;
    while (i < definition.labels.size() && definition.labels[i] != label) ++i;
    if (i == definition.labels.size()) {
      *error = path + ": body '" + definition.name + "' has no marker '" + label + "'";
      return false;
    }
    markers_body_m.push_back(definition.markers_body_m[i]);
  }
  if (!RigidBody::FromLayout(labels, markers_body_m, body, error)) {
    *error = path + ": " + *error;
    return false;
  }
  return true;
}

// Truck: the actuator models of a body, from actuator_hmkn or a fit on
// actuator_from (already read into captures.actuator) or on the body's own frames.
bool SetUpTruckActuator(const TrackingJobOptions& options, const BodyRun& run,
                        const std::string& body_file, const AuxiliaryCaptures& captures,
                        EstimatorConfig* config, int* exit_code, std::string* error) {
  TruckActuatorModel& actuator = config->model.truck.actuator;
  actuator.throttle_delay_ticks = options.throttle_delay_ticks;
  actuator.steering_delay_ticks = options.steering_delay_ticks;
  *exit_code = kExitUsage;
  if (!run.recording.has_controls()) {
    *error = body_file + ": --model=truck needs the controls u_throttle,u_steering in the input, "
                         "which has none; use --model=unicycle";
    return false;
  }
  if (!options.actuator_hmkn.empty()) return ParseActuatorHmkn(options.actuator_hmkn, &actuator, error);
  *exit_code = kExitFailure;
  Recording fit_recording;
  if (!options.actuator_from.empty() &&
      !SelectByLabels(captures.actuator, options.actuator_from, run.recording.labels(), &fit_recording,
                      error)) {
    return false;
  }
  const Recording& fit_source = options.actuator_from.empty() ? run.recording : fit_recording;
  ActuatorFitOptions fit_options;
  fit_options.throttle_delay_ticks = options.throttle_delay_ticks;
  fit_options.steering_delay_ticks = options.steering_delay_ticks;
  fit_options.allow_constant_command = true;
  ActuatorFitResult fit;
  if (!FitTruckActuatorModel(fit_source, run.body, fit_options, &fit, error)) {
    *error = (options.actuator_from.empty() ? body_file : options.actuator_from) + ": " + *error +
             " (or give --actuator_hmkn)";
    return false;
  }
  actuator = fit.model;
  if (!fit.throttle_gain_observable || !fit.steering_gain_observable) {
    std::fprintf(options.log, "warning: %s is constant in the fit data: its gain is fixed at 0 and "
                 "its offset is the mean rate (give --actuator_from=CALIBRATION_DRIVE or "
                 "--actuator_hmkn to model other commands)\n",
                 !fit.throttle_gain_observable ? "u_throttle" : "u_steering");
  }
  std::fprintf(options.log, "actuator fit: h=%.5g m=%.5g k=%.5g n=%.5g (%d samples)\n",
               actuator.throttle_gain_mps_per_unit, actuator.throttle_offset_mps,
               actuator.steering_gain_radps_per_unit, actuator.steering_offset_radps, fit.samples);
  return true;
}

// The per-body lines of the summary: ticks, markers predicted, gate, solve time.
void PrintBodySummary(FILE* summary, const BodyRun& run, const char* indent) {
  const BodyRunSummary s = run.streamed
                               ? run.streamed_summary->Summary()
                               : SummarizeBodyRun(run.estimates.data(), run.estimates.size(),
                                                  run.recording.num_markers());
  std::fprintf(summary, "%sticks: %lld (%lld uninitialized, %lld lost, %lld over the --max_solve_ms budget)\n",
               indent, static_cast<long long>(s.ticks), static_cast<long long>(s.uninitialized),
               static_cast<long long>(s.lost), static_cast<long long>(s.overruns));
  for (size_t k = 0; k < s.ticks_by_predicted.size(); ++k) {
    std::fprintf(summary, "%s  ticks with %zu marker(s) predicted: %lld\n", indent, k,
                 static_cast<long long>(s.ticks_by_predicted[k]));
  }
  std::fprintf(summary, "%smarkers rejected by the gate: %lld\n", indent,
               static_cast<long long>(s.markers_rejected));
  std::fprintf(summary, "%ssolve time per tick: mean %.1f us, p99 %.1f us\n", indent, s.solve_us_mean,
               s.solve_us_p99);
}

// The notes of --bodies=all on the labels it leaves out.
void NoteLeftOutLabels(FILE* log, const std::vector<std::string>& left_out) {
  if (left_out.empty()) return;
  std::string names;
  for (size_t i = 0; i < left_out.size() && i < 5; ++i) names += (i ? ", " : "") + left_out[i];
  if (left_out.size() > 5) names += ", ...";
  std::fprintf(log, "mocap_estimator: note: --bodies=all leaves out %zu label(s) without a "
               "'BODY:' prefix (%s)\n", left_out.size(), names.c_str());
}

// Each selected body: its markers, layout, actuator models and estimator. A
// body that cannot be calibrated is skipped (with a warning) under
// --bodies=all, else an error.
int SetUpBodies(const TrackingJobOptions& options, const Recording& recording,
                const std::string& body_file, const std::vector<BodySelection>& selections,
                const AuxiliaryCaptures& captures, std::vector<BodyRun>* runs, std::string* error) {
  const EstimatorConfig& config = options.config;
  const bool online_layout = options.layout_from == "online";
  const bool truck = !config.spatial && config.model.kind == ProcessModelKind::kTruck;
  for (const BodySelection& selection : selections) {
    BodyRun run;
    run.selection = selection;
    run.recording = recording.SelectMarkers(selection.indices);
    run.config = config;
    if (online_layout) {
      LayoutBootstrapOptions bootstrap;
      bootstrap.config = config;
      run.bootstrap = LayoutBootstrapEstimator::Create(bootstrap, run.recording.labels(), error);
      if (run.bootstrap == nullptr) return kExitUsage;
      runs->push_back(std::move(run));
      continue;
    }
    Recording layout_recording;
    if (!options.layout_from.empty() &&
        !SelectByLabels(captures.layout, options.layout_from, run.recording.labels(), &layout_recording,
                        error)) {
      return kExitFailure;
    }
    const Recording& layout_source = options.layout_from.empty() ? run.recording : layout_recording;
    RigidBodyCalibrationOptions calibration;
    if (config.spatial) {
      calibration.planar = false;
      calibration.align_x_with_motion = false;
    }
    if (!options.body_def.empty()) {
      if (!BodyFromDefinition(captures.body_definition, options.body_def, run.recording.labels(),
                              &run.body, error)) {
        return kExitFailure;
      }
    } else if (!RigidBody::Calibrate(layout_source, calibration, &run.body, error)) {
      const std::string message = (options.layout_from.empty() ? body_file : options.layout_from) +
                                  ": body '" + selection.name + "': " + *error;
      if (options.selection.all()) {
        std::fprintf(options.log, "mocap_estimator: warning: skipped (--bodies=all): %s\n", message.c_str());
        continue;
      }
      *error = message;
      return kExitFailure;
    }
    if (!ApplyOriginWeights(options.selection.origin_weights, !run.config.spatial, &run.body, error)) {
      *error = body_file + ": body '" + selection.name + "': --origin_weights: " + *error;
      return kExitUsage;
    }
    if (truck) {
      int code = 0;
      if (!SetUpTruckActuator(options, run, body_file, captures, &run.config, &code, error)) return code;
    }
    // The batch refines the layout only when it was not calibrated from this
    // capture (a body definition, or --layout_from another capture): a
    // calibration from this capture has already used its frames
    // (docs/formulation_batch.md, "refine_layout").
    run.config.batch.refine_layout = !options.body_def.empty() || !options.layout_from.empty();
    if (IsBatch(options)) {  // SmoothBatch at run time: no per-tick estimator
      runs->push_back(std::move(run));
      continue;
    }
    run.estimator = CreateEstimator(run.config, run.body, error);
    if (!run.estimator) return kExitUsage;
    runs->push_back(std::move(run));
  }
  if (runs->empty()) {
    *error = body_file + ": no body could be calibrated";
    return kExitFailure;
  }
  return 0;
}

// How a paced file run (--speed, --serve) went.
struct PacedRun {
  bool paced = false;
  double elapsed_s = 0.0;
  double lag_max_s = 0.0;  // the most a tick started behind its place on the replay clock
};

// The statistics of a file run after `ticks_done` ticks, for the live view.
nlohmann::json FileRunStatsJson(const TrackingJobOptions& options, const std::vector<BodyRun>& runs,
                                size_t ticks_done, size_t num_ticks, int64_t frames, double capture_time_s,
                                double elapsed_s, double lag_s, double lag_max_s) {
  nlohmann::json bodies = nlohmann::json::array();
  for (const BodyRun& run : runs) {
    nlohmann::json body =
        SummarizeBodyRun(run.estimates.data(), std::min(ticks_done, run.estimates.size()),
                         run.recording.num_markers())
            .ToJson();
    body["name"] = run.selection.name;
    body["markers"] = run.recording.num_markers();
    bodies.push_back(std::move(body));
  }
  // A file has no transport: every frame read is used, none is late,
  // duplicated or malformed.
  return {{"run", "file"},
          {"input", options.input},
          {"speed", options.speed},
          {"ticks", ticks_done},
          {"ticks_total", num_ticks},
          {"capture_time_s", capture_time_s},
          {"elapsed_s", elapsed_s},
          {"lag_s", lag_s},
          {"lag_max_s", lag_max_s},
          {"frames", {{"received", frames}, {"used", frames}, {"late", 0}, {"duplicate", 0}, {"malformed", 0}}},
          {"bodies", std::move(bodies)}};
}

// A file run tick by tick, every body's tick before the next (the bodies of a
// tick in parallel), each tick at its place on the capture clock divided by
// options.speed (> 0; 0: no waiting), and every estimate published to the
// live view (view may be null). The estimates are those of RunOffline. With
// --smooth they need the whole capture: they are made first, then replayed.
void RunBodiesPaced(const TrackingJobOptions& options, const std::string& mode_name,
                    const std::vector<std::vector<int>>& ticks, const std::vector<double>& tick_time_s,
                    LiveViewServer* view, std::vector<BodyRun>* runs, PacedRun* paced) {
  if (ticks.empty()) {
    for (BodyRun& run : *runs) run.run_error = "offline run: the recording has no frames";
    if (view != nullptr) view->Finish();
    return;
  }
  const bool whole_capture = options.smooth || IsBatch(options);
  if (whole_capture) {
    ParallelFor(static_cast<int>(runs->size()), options.threads, [&](int b) {
      BodyRun& run = (*runs)[b];
      run.ran = RunWholeCapture(options, b, static_cast<int>(runs->size()), /*stream=*/nullptr, &run);
    });
    for (const BodyRun& run : *runs) {
      if (!run.ran) return;
    }
  } else {
    for (BodyRun& run : *runs) {
      run.estimates.clear();
      run.estimates.reserve(ticks.size());
      run.ran = true;
    }
  }
  std::vector<EstimateWireContext> contexts;
  for (const BodyRun& run : *runs) {
    EstimateWireContext context;
    context.body = run.selection.name;
    context.mode = mode_name;
    context.labels = run.recording.labels();
    context.planar = run.recording.planar;
    contexts.push_back(context);
  }
  std::vector<std::vector<Frame>> scratch(runs->size());
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  auto wall_s = [&start] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  paced->paced = true;
  int64_t frames = 0;
  double next_stats_s = 0.0;
  double lag_s = 0.0;
  for (size_t k = 0; k < ticks.size(); ++k) {
    const double slot_s = options.speed > 0.0 ? (tick_time_s[k] - tick_time_s[0]) / options.speed : 0.0;
    if (wall_s() < slot_s) std::this_thread::sleep_for(std::chrono::duration<double>(slot_s - wall_s()));
    lag_s = std::max(0.0, wall_s() - slot_s);
    paced->lag_max_s = std::max(paced->lag_max_s, lag_s);
    // With --lag_ticks, the first ticks owe no estimate (pending) and the
    // last ones come from Flush at the end: a tick publishes what it added.
    std::vector<size_t> published(runs->size());
    for (size_t b = 0; b < runs->size(); ++b) published[b] = (*runs)[b].estimates.size();
    const bool last_tick = k + 1 == ticks.size();
    if (!whole_capture) {
      ParallelFor(static_cast<int>(runs->size()), options.threads, [&](int b) {
        BodyRun& run = (*runs)[b];
        Estimate e = UpdateOnTick(run.recording, ticks[k], tick_time_s[k], run.active(), &scratch[b]);
        if (!e.pending) run.estimates.push_back(std::move(e));
        if (last_tick) {
          for (Estimate& owed : run.active()->Flush()) run.estimates.push_back(std::move(owed));
        }
      });
    }
    frames += static_cast<int64_t>(ticks[k].size());
    if (view == nullptr) continue;
    for (size_t b = 0; b < runs->size(); ++b) {
      contexts[b].tick = static_cast<int64_t>(k);
      contexts[b].frames_used = static_cast<int>(ticks[k].size());
      const std::vector<Estimate>& estimates = (*runs)[b].estimates;
      const size_t first = whole_capture ? k : published[b];
      const size_t end = whole_capture ? k + 1 : estimates.size();
      for (size_t i = first; i < end; ++i) view->PublishEstimate(EstimateToWireJson(estimates[i], contexts[b]));
    }
    if (wall_s() >= next_stats_s || k + 1 == ticks.size()) {
      view->PublishStats(FileRunStatsJson(options, *runs, k + 1, ticks.size(), frames, tick_time_s[k], wall_s(),
                                          lag_s, paced->lag_max_s));
      next_stats_s = wall_s() + kLiveViewStatsPeriodS;
    }
  }
  paced->elapsed_s = wall_s();
  if (view != nullptr) view->Finish();
}

// Starts the live view (--serve) with the statistics of the run before its
// first tick (GET /stats has the run's fields from the start), says where it
// listens, and calls options.on_serving. False with *error when it cannot listen.
bool StartLiveView(const TrackingJobOptions& options, const nlohmann::json& initial_stats,
                   std::unique_ptr<LiveViewServer>* view, std::string* error) {
  *view = std::make_unique<LiveViewServer>();
  if (!(*view)->Start(options.view, error)) {
    *error = "--serve: " + *error;
    return false;
  }
  (*view)->PublishStats(initial_stats);
  if (!IsLoopbackHost(options.view.host)) {
    std::fprintf(options.log, "mocap_estimator: warning: the live view listens on %s, not on loopback: "
                 "anyone who can reach it sees the estimates (it has no authentication)\n",
                 options.view.host.c_str());
  }
  std::fprintf(options.log, "mocap_estimator: live view on %s\n", (*view)->url().c_str());
  std::fflush(options.log);
  if (options.on_serving) options.on_serving(**view);
  return true;
}

// Every body through the whole recording, the bodies in parallel (a batch
// streamed into its fills where stream is set).
void RunBodies(const TrackingJobOptions& options, const StreamedFill* stream, std::vector<BodyRun>* runs) {
  OfflineRunOptions run_options;
  run_options.rate_hz = options.config.rate_hz;
  ParallelFor(static_cast<int>(runs->size()), options.threads, [&](int b) {
    BodyRun& run = (*runs)[b];
    run.ran = options.smooth || IsBatch(options)
                  ? RunWholeCapture(options, b, static_cast<int>(runs->size()), stream, &run)
                  : RunOffline(run.recording, run_options, run.active(), &run.estimates, &run.run_error);
  });
}

// The checks and messages after the bodies ran, in body order, as if they had
// run one after another.
int CheckBodyRuns(const TrackingJobOptions& options, size_t num_ticks, const std::vector<BodyRun>& runs,
                  std::string* error) {
  const bool truck = !options.config.spatial && options.config.model.kind == ProcessModelKind::kTruck;
  for (const BodyRun& run : runs) {
    const std::string body = options.input + ": body '" + run.selection.name + "': ";
    if (!run.ran) {
      *error = body + run.run_error;
      return options.smooth && truck ? kExitUsage : kExitFailure;
    }
    if (run.bootstrap && !run.bootstrap->calibrated()) {
      *error = body + "--layout_from=online: no layout could be learned from the capture: " +
               run.bootstrap->last_calibration_error();
      return kExitFailure;
    }
    if (run.bootstrap) {
      std::fprintf(options.log, "mocap_estimator: body '%s': layout learned online from %d frames, by %.3f s\n",
                   run.selection.name.c_str(), run.bootstrap->calibration_frames(),
                   run.bootstrap->calibration_time_s());
    }
    if (run.num_estimates() != static_cast<int64_t>(num_ticks)) {
      *error = body + std::to_string(run.num_estimates()) + " estimates for " +
               std::to_string(num_ticks) + " ticks";
      return kExitFailure;
    }
  }
  return 0;
}

// The estimate CSV: per tick one row per body, in body order.
bool WriteEstimateCsv(const std::string& path, const std::string& mode_name,
                      const std::vector<BodyRun>& runs, size_t num_ticks, std::string* error) {
  std::vector<EstimateCsvBody> columns;
  for (const BodyRun& run : runs) columns.push_back({run.selection.name, run.recording.labels()});
  EstimateCsvWriter writer;
  if (!writer.Open(path, columns, mode_name, error)) return false;
  for (size_t k = 0; k < num_ticks; ++k) {
    for (size_t b = 0; b < runs.size(); ++b) {
      if (!writer.Write(static_cast<int>(b), runs[b].estimates[k], error)) return false;
    }
  }
  return writer.Close(error);
}

void PrintSummary(const TrackingJobOptions& options, const std::string& mode_name,
                  const std::vector<BodyRun>& runs, const PacedRun& paced, const GapFillSummary* gap_fill) {
  FILE* summary = options.summary != nullptr ? options.summary
                  : options.output == "-"    ? stderr
                                             : stdout;
  const double rate_hz = options.config.rate_hz;
  char ticks_text[64];
  if (rate_hz > 0.0) {
    std::snprintf(ticks_text, sizeof(ticks_text), "%.4g Hz ticks", rate_hz);
  } else {
    std::snprintf(ticks_text, sizeof(ticks_text), "a tick per frame");
  }
  const char* input = options.input.c_str();
  const char* model = options.model_name.c_str();
  // The estimator's solve beside its name (window_smoothed, too: both its
  // passes solve as the body's estimator does).
  std::string mode_text = mode_name;
  const Estimator* estimator = runs.empty() ? nullptr : runs[0].active();
  const std::string solve = estimator != nullptr ? estimator->SolveDescription() : std::string();
  if (!solve.empty()) mode_text += " (" + solve + ")";
  if (runs.size() == 1) {
    std::fprintf(summary, "mocap_estimator: %s, body '%s' (%d markers), mode %s, model %s, %s\n", input,
                 runs[0].selection.name.c_str(), runs[0].recording.num_markers(), mode_text.c_str(),
                 model, ticks_text);
    PrintBodySummary(summary, runs[0], "");
  } else {
    std::fprintf(summary, "mocap_estimator: %s, %zu bodies, mode %s, model %s, %s\n", input,
                 runs.size(), mode_text.c_str(), model, ticks_text);
    for (const BodyRun& run : runs) {
      std::fprintf(summary, "body '%s' (%d markers):\n", run.selection.name.c_str(),
                   run.recording.num_markers());
      PrintBodySummary(summary, run, "  ");
    }
  }
  if (paced.paced && options.speed > 0.0) {
    std::fprintf(summary, "replayed at %.4gx the capture rate in %.1f s; the ticks started at most %.1f ms "
                 "behind the replay clock\n", options.speed, paced.elapsed_s, paced.lag_max_s * 1e3);
  }
  if (gap_fill != nullptr) {
    for (size_t b = 0; b < runs.size(); ++b) {
      std::fprintf(summary, "body '%s': %d of %d missing samples filled\n", runs[b].selection.name.c_str(),
                   gap_fill->filled_per_body[b], gap_fill->missing_per_body[b]);
    }
    std::fprintf(summary, "gap-filled C3D written to %s (%d samples filled, residual word %d)\n",
                 options.output.c_str(), gap_fill->file.filled, kC3dFilledResidualWord);
  } else if (!options.output.empty() && options.output != "-") {
    std::fprintf(summary, "estimates written to %s\n", options.output.c_str());
  }
}

// The live job's options from the tracking job's, and the live view (--serve)
// started. False with *error when the view cannot listen.
bool SetUpLiveJob(const TrackingJobOptions& options, LiveJobOptions* live_options,
                  std::unique_ptr<LiveViewServer>* view, std::string* error) {
  live_options->input = options.input;
  live_options->output = options.output;
  live_options->runner.rate_hz = options.live_rate_hz;
  live_options->runner.lost_after_s = options.lost_after_s;
  live_options->runner.stats_every_s = options.stats_every_s;
  LiveStats before_first_tick;
  before_first_tick.period_s = 1.0 / options.live_rate_hz;
  if (options.serve && !StartLiveView(options, LiveStatsToJson(before_first_tick), view, error)) return false;
  live_options->view = view->get();
  return true;
}

// --save_body_def: the body's layout to options.save_body_def, with a note.
bool SaveBodyDefinition(const TrackingJobOptions& options, const std::string& name, const RigidBody& body,
                        std::string* error) {
  BodyDefinition definition;
  definition.name = name;
  definition.labels = body.labels();
  definition.markers_body_m = body.markers_body_m();
  if (!WriteBodyDefinition(options.save_body_def, definition, error)) return false;
  std::fprintf(options.log, "mocap_estimator: body '%s' (%zu markers) written to %s\n",
               definition.name.c_str(), definition.labels.size(), options.save_body_def.c_str());
  std::fflush(options.log);
  return true;
}

// Live input with the layout calibrated online: one body, named by
// --body_prefix (its markers "NAME:*" of the stream) or --markers.
int RunLiveCalibration(const TrackingJobOptions& options, std::string* error) {
  const BodySelectionOptions& selection = options.selection;
  const std::string how = options.layout_from.empty()
                              ? "--input=" + options.input + " (live) with no --body_def or --layout_from"
                              : std::string("--layout_from=online with live input");
  if (selection.all()) {
    *error = how + " calibrates one body online: not with --bodies=all";
    return kExitUsage;
  }
  if (selection.body_prefix.find(',') != std::string::npos || selection.markers.find('/') != std::string::npos) {
    *error = "live mode tracks one body; --body_prefix/--markers name several (several bodies: offline, from a file)";
    return kExitUsage;
  }
  if (selection.body_prefix.empty() && selection.markers.empty()) {
    *error = how + " learns the body's layout from the stream: name its markers with --body_prefix=NAME "
             "(the labels NAME:*) or --markers=A,B,C (or give --body_def=FILE.json or --layout_from=CAPTURE)";
    return kExitUsage;
  }
  const std::string body_name = selection.body_prefix.empty() ? "body" : selection.body_prefix;
  LiveCalibrationOptions calibration;
  calibration.body_prefix = selection.body_prefix;
  if (!selection.markers.empty()) calibration.labels = SplitCommaList(selection.markers);
  calibration.bootstrap.config = options.config;
  {
    // Checked before listening, not only once the stream names the body.
    std::string bootstrap_error;
    if (!calibration.bootstrap.IsValid(&bootstrap_error)) {
      *error = bootstrap_error;
      return kExitUsage;
    }
  }
  if (!options.save_body_def.empty()) {
    const TrackingJobOptions* job = &options;
    calibration.on_calibrated = [job, body_name](const RigidBody& body, std::string* save_error) {
      return SaveBodyDefinition(*job, body_name, body, save_error);
    };
  }
  LiveJobOptions live_options;
  std::unique_ptr<LiveViewServer> view;
  if (!SetUpLiveJob(options, &live_options, &view, error)) return kExitFailure;
  return RunLiveCalibrationJob(live_options, body_name, calibration, error);
}

}  // namespace

bool ParseActuatorHmkn(const std::string& text, TruckActuatorModel* model, std::string* error) {
  const std::vector<std::string> items = SplitCommaList(text);
  double values[4];
  if (items.size() != 4) {
    *error = "--actuator_hmkn='" + text + "': expected four numbers h,m,k,n";
    return false;
  }
  for (int i = 0; i < 4; ++i) {
    char* end = nullptr;
    values[i] = std::strtod(items[i].c_str(), &end);
    if (*end != '\0' || !std::isfinite(values[i])) {
      *error = "--actuator_hmkn: item " + std::to_string(i + 1) + " '" + items[i] + "' is not a number";
      return false;
    }
  }
  model->throttle_gain_mps_per_unit = values[0];
  model->throttle_offset_mps = values[1];
  model->steering_gain_radps_per_unit = values[2];
  model->steering_offset_radps = values[3];
  return true;
}

bool IsLiveInput(const std::string& input) {
  return input == "-" || IsUdpUrl(input) || IsNatNetUrl(input) || IsQtmUrl(input);
}

bool IsC3dPath(const std::string& path) {
  if (path.size() < 4) return false;
  std::string extension = path.substr(path.size() - 4);
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return extension == ".c3d";
}

std::string FindBundledDataset(const char* argv0, const std::string& name) {
  std::vector<std::string> candidates = {"data/" + name, "../data/" + name};
  std::string exe = argv0;
  char buffer[4096];
  const ssize_t length = ::readlink("/proc/self/exe", buffer, sizeof(buffer) - 1);
  if (length > 0) exe.assign(buffer, static_cast<size_t>(length));
  const size_t slash = exe.find_last_of('/');
  if (slash != std::string::npos) {
    const std::string dir = exe.substr(0, slash);
    candidates.push_back(dir + "/../data/" + name);
    candidates.push_back(dir + "/data/" + name);
  }
  for (const std::string& candidate : candidates) {
    if (FileExists(candidate)) return candidate;
  }
  return "";
}

int RunTrackingJob(const TrackingJobOptions& options, TrackingJobResult* result, std::string* error) {
  if (options.threads < 1) {
    *error = "--threads=" + std::to_string(options.threads) +
             ": must be >= 1 (the bodies estimated in parallel; default: the number of cores)";
    return kExitUsage;
  }
  const std::string& input = options.input;
  const bool to_c3d = IsC3dPath(options.output);
  // Live mode: the body (labels, layout, actuator fit) comes from layout_from.
  const bool live = IsLiveInput(input);
  if (to_c3d && (live || !IsC3dPath(input))) {
    *error = "--output=" + options.output + " writes a gap-filled copy of a C3D file; --input=" + input +
             " is not .c3d (mocap_convert turns a marker CSV into C3D)";
    return kExitUsage;
  }
  if (!std::isfinite(options.speed) || options.speed < 0.0) {
    *error = "--speed=" + std::to_string(options.speed) + ": must be >= 0 (1: the capture's own rate; 0: as "
             "fast as it goes)";
    return kExitUsage;
  }
  if (live && options.speed > 0.0) {
    *error = "--speed paces the replay of a capture file; live input (--input=" + input +
             ") comes at the sender's pace";
    return kExitUsage;
  }
  if (options.serve && !options.view.IsValid(error)) {
    *error = "--serve: " + *error;
    return kExitUsage;
  }
  // Live input with neither a body file nor a layout capture calibrates online.
  const bool online_by_default = live && options.layout_from.empty() && options.body_def.empty();
  const bool online_layout = options.layout_from == "online" || online_by_default;
  if (IsBatch(options)) {
    if (live) {
      *error = "--mode=batch solves the whole capture as one problem: offline input only (--input=" + input +
               " is live; use --mode=window)";
      return kExitUsage;
    }
    if (options.smooth) {
      *error = "--mode=batch already uses the whole capture: leave --smooth out";
      return kExitUsage;
    }
    if (online_layout) {
      *error = "--mode=batch calibrates the layout from the whole capture: not with --layout_from=online";
      return kExitUsage;
    }
    if (options.config.rate_hz != 0.0) {
      *error = "--mode=batch gives one estimate per frame: leave --rate_hz out (or 0)";
      return kExitUsage;
    }
    if (options.config.lag_ticks != 0) {
      *error = "--mode=batch uses the whole capture for every frame: leave --lag_ticks out";
      return kExitUsage;
    }
    if (!options.config.IsValid(error)) return kExitUsage;
  }
  if (online_layout && options.smooth && !live) {
    *error = "--layout_from=online learns the layout from the first frames, causally: not with --smooth";
    return kExitUsage;
  }
  if (online_layout && !options.body_def.empty()) {
    *error = "--layout_from=online learns the layout while running: not with --body_def (which gives it)";
    return kExitUsage;
  }
  AuxiliaryCaptures captures;
  if (!options.body_def.empty() &&
      !ReadBodyDefinition(options.body_def, &captures.body_definition, error)) {
    return kExitFailure;
  }
  if (live && !(options.live_rate_hz > 0.0)) {
    *error = "live mode needs --rate_hz > 0";
    return kExitUsage;
  }
  if (live && options.smooth) {
    *error = "--smooth needs the whole capture: offline input only";
    return kExitUsage;
  }
  const EstimatorConfig& config = options.config;
  const bool truck = !config.spatial && config.model.kind == ProcessModelKind::kTruck;
  if (truck && online_layout) {
    *error = online_by_default
                 ? "--input=" + input + " (live) with no --body_def or --layout_from calibrates the layout "
                   "online, and the truck model's actuator fit needs the layout first; use "
                   "--model=unicycle (or a spatial model), --body_def=FILE.json or "
                   "--layout_from=CAPTURE"
                 : "--layout_from=online: the truck model's actuator fit needs the layout first; use "
                   "--model=unicycle or a layout capture";
    return kExitUsage;
  }
  if (online_layout && !options.selection.origin_weights.empty()) {
    *error = "--origin_weights needs the layout before the run (a capture, --layout_from=FILE or "
             "--body_def), not a layout calibrated online";
    return kExitUsage;
  }
  if (live && online_layout) return RunLiveCalibration(options, error);
  // Live with only a body definition: its labels stand for the capture.
  const bool from_definition = live && options.layout_from.empty();
  const std::string body_file = !live ? input : from_definition ? options.body_def : options.layout_from;
  Recording recording;
  if (from_definition) {
    const BodyDefinition& definition = captures.body_definition;
    recording = Recording(definition.labels, 1.0);
    recording.planar = true;
    for (const Eigen::Vector3d& p : definition.markers_body_m) recording.planar &= p.z() == 0.0;
  } else if (!ReadRecording(body_file, &recording, error)) {
    return kExitFailure;
  }
  PrintReadWarnings(recording.read_warnings, "mocap_estimator", options.log);
  std::vector<BodySelection> selections;
  std::vector<std::string> left_out;
  const bool selected = SelectBodies(recording, body_file, options.selection, &selections, &left_out, error);
  NoteLeftOutLabels(options.log, left_out);
  if (!selected) return kExitUsage;
  if (live && selections.size() != 1) {
    *error = "live mode tracks one body; " + std::to_string(selections.size()) +
             " are selected (several bodies: offline, from a file)";
    return kExitUsage;
  }
  if (!options.layout_from.empty() && !online_layout && options.layout_from != body_file) {
    if (!ReadRecording(options.layout_from, &captures.layout, error)) return kExitFailure;
    PrintReadWarnings(captures.layout.read_warnings, "mocap_estimator", options.log);
  } else if (!options.layout_from.empty() && !online_layout) {
    captures.layout = recording;  // the live body file, read (and warned about) above
  }
  if (truck && options.actuator_hmkn.empty() && !options.actuator_from.empty()) {
    if (!ReadRecording(options.actuator_from, &captures.actuator, error)) return kExitFailure;
    PrintReadWarnings(captures.actuator.read_warnings, "mocap_estimator", options.log);
  }

  std::vector<BodyRun> runs;
  const int set_up = SetUpBodies(options, recording, body_file, selections, captures, &runs, error);
  if (set_up != 0) return set_up;
  captures = AuxiliaryCaptures();  // the layouts and actuator models are the bodies' now
  if (!options.save_body_def.empty()) {
    if (runs.size() != 1) {
      *error = "--save_body_def writes one body; " + std::to_string(runs.size()) +
               " are selected (choose one with --body_prefix or --markers)";
      return kExitUsage;
    }
    // --layout_from=online: written after the run, once calibrated.
    if (!online_layout && !SaveBodyDefinition(options, runs.front().selection.name, runs.front().body, error)) {
      return kExitFailure;
    }
  }
  std::unique_ptr<LiveViewServer> view;
  if (live) {
    BodyRun& run = runs.front();
    LiveJobOptions live_options;
    if (!SetUpLiveJob(options, &live_options, &view, error)) return kExitFailure;
    return RunLiveJob(live_options, run.selection.name, run.body.labels(), run.recording.planar,
                      run.estimator.get(), error);
  }

  // The mode as the output names it: the estimator's, marked when smoothed.
  const std::string mode_name =
      IsBatch(options) ? "batch" : runs.front().active()->name() + (options.smooth ? "_smoothed" : "");
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks = GroupFramesIntoTicks(recording, config.rate_hz, &tick_time_s);
  // Each body holds its own markers; the file's points are not needed again
  // (the gap fill reads the file anew).
  const int num_frames = recording.num_frames();
  recording = Recording();
  if (options.serve && !StartLiveView(options,
                                      FileRunStatsJson(options, runs, 0, ticks.size(), 0,
                                                       tick_time_s.empty() ? 0.0 : tick_time_s[0], 0.0, 0.0, 0.0),
                                      &view, error)) {
    return kExitFailure;
  }
  PacedRun paced;
  if (options.speed > 0.0 || view != nullptr) {
    RunBodiesPaced(options, mode_name, ticks, tick_time_s, view.get(), &runs, &paced);
  } else if (to_c3d && IsBatch(options) && !options.keep_estimates) {
    StreamedFill stream;
    stream.estimate_frames = EstimateFrames(ticks);
    RunBodies(options, &stream, &runs);
  } else {
    RunBodies(options, /*stream=*/nullptr, &runs);
  }
  const int checked = CheckBodyRuns(options, ticks.size(), runs, error);
  if (checked != 0) return checked;
  if (online_layout && !options.save_body_def.empty() &&
      !SaveBodyDefinition(options, runs.front().selection.name, runs.front().bootstrap->initial_body(), error)) {
    return kExitFailure;
  }

  GapFillSummary gap_fill;
  if (to_c3d) {
    std::vector<GapFillBody> bodies;
    std::vector<const std::vector<Estimate>*> estimates;
    std::vector<std::vector<C3dSampleFill>> fills;
    for (BodyRun& run : runs) {
      bodies.push_back({&run.selection, &run.recording});
      estimates.push_back(&run.estimates);
      fills.push_back(std::move(run.fills));
    }
    const bool written = runs.front().streamed
                             ? WriteGapFilledCapture(input, bodies, fills, options.output, &gap_fill, error)
                             : WriteGapFilledCapture(input, ticks, bodies, estimates, options.output, &gap_fill,
                                                     error);
    if (!written) return kExitFailure;
    if (gap_fill.file.not_representable > 0) {
      std::fprintf(options.log, "mocap_estimator: warning: %d estimated sample(s) cannot be stored in %s "
                   "(outside its int16/VAX range or at (0, 0, 0)) and stay missing (the per-body counts "
                   "below include them)\n",
                   gap_fill.file.not_representable, options.output.c_str());
    }
  } else if (!options.output.empty() &&
             !WriteEstimateCsv(options.output, mode_name, runs, ticks.size(), error)) {
    return kExitFailure;
  }
  PrintSummary(options, mode_name, runs, paced, to_c3d ? &gap_fill : nullptr);
  if (result != nullptr) {
    result->mode_name = mode_name;
    result->frames = num_frames;
    result->gap_fill = to_c3d ? gap_fill : GapFillSummary();
    result->bodies.clear();
    result->estimates.clear();
    for (BodyRun& run : runs) {
      result->bodies.push_back(run.selection);
      result->estimates.push_back(std::move(run.estimates));
    }
  }
  return 0;
}

}  // namespace mocap
