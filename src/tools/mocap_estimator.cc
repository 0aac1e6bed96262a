// mocap_estimator: tracks one rigid body through a capture file and writes the
// estimate CSV (one row per tick). With no arguments it runs the main job on the
// bundled data/truck_markers.csv and prints a summary. See --help.
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <atomic>
#include <csignal>
#include <iostream>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "flag_check.h"

#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/live_runner.h"
#include "mocap/io/frame_source.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"
#include "mocap/estimation/layout_bootstrap.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/two_filter_smoother.h"
#include "mocap/io/c3d_gap_fill.h"
#include "mocap/io/estimate_csv.h"
#include "mocap/io/recording_file.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/model/rigid_body.h"

DEFINE_string(mode, "window", "estimator: window (the Ceres fixed-lag sliding-window smoother) "
              "or ekf (the paper's extended Kalman filter, the baseline)");
DEFINE_int32(window, 100, "window: length of the fixed-lag window, ticks (>= 2; spatial bodies "
             "default to 20 unless given)");
DEFINE_double(max_solve_ms, 5.0, "window: budget of a whole tick (solve and covariance), ms; a "
              "tick over budget returns the prediction, flagged 'overrun', and is counted");
DEFINE_int32(max_iterations, 4, "window: Levenberg-Marquardt iterations per tick (>= 1)");
DEFINE_double(loss_scale_m, 0.005, "window: scale of the robust (Huber) loss on the marker "
              "observations, m");
DEFINE_string(loss, "huber", "window: robust loss on the marker observations: huber or cauchy");
DEFINE_string(input, "", "capture to read: .c3d or marker .csv (default with no arguments: the "
              "bundled data/truck_markers.csv); live: udp://HOST:PORT (one JSON frame per "
              "datagram) or - (one per line on stdin), see docs/wire_format.md; live needs "
              "--layout_from");
DEFINE_string(output, "", "estimate CSV to write, or - for stdout; empty: only the summary; "
              "FILE.c3d (C3D input only): a copy of the input with every selected body's missing "
              "samples filled by the estimate, residual word 0, all else bit-identical (README "
              "'Gap-filled C3D'); live: FILE.csv, - (one JSON estimate per tick and line) or "
              "udp://HOST:PORT");
DEFINE_double(lost_after_s, 1.0, "live: status lost after this long without a frame, s");
DEFINE_double(stats_every_s, 0.0, "live: also print the statistics to stderr this often, s "
              "(0: only at exit)");
DEFINE_string(body_prefix, "", "body selection: the markers labelled NAME:* (file order); "
              "several bodies: A,B (offline only), one estimator each; with --markers: the body names");
DEFINE_string(bodies, "", "all: every body of the input, the markers grouped by the text before "
              "':' in their labels (labels without ':' are left out, with a note); a body that "
              "cannot be calibrated is skipped with a warning; offline only");
DEFINE_string(markers, "", "body selection: comma-separated marker labels, in this order; "
              "several bodies separated by '/' (A1,A2,A3/B1,B2,B3), named by --body_prefix=A,B "
              "(else body1, body2, ...)");
DEFINE_string(model, "truck", "process model: truck (the paper's; needs u_throttle,u_steering in "
              "the input), unicycle (planar, control-free: x, y, yaw, v, w) or "
              "constant_velocity_3d (spatial bodies: position, orientation, linear and angular "
              "velocity)");
DEFINE_double(rate_hz, 10.0, "tick rate, Hz (the paper's 10; 0 = every frame); the newest frame "
              "of each tick is used; --output=*.c3d defaults to 0 (every frame filled) unless "
              "given");
DEFINE_string(layout_from, "", "capture to calibrate the marker layout from (default: the input; "
              "frames where every body marker is seen, else frames where enough are); online: "
              "learned while running from the first frames (50 complete ones, or 0.5 s of frames "
              "where enough markers are seen), then refined by the window; not with the truck "
              "model, --smooth or live input");
DEFINE_string(actuator_from, "", "truck: capture with controls to fit h, m, k, n from (default: "
              "the input's frames with >= 2 markers seen)");
DEFINE_string(actuator_hmkn, "", "truck: the actuator models as 'h,m,k,n' (v = h u_throttle + m "
              "m/s, w = k u_steering + n rad/s) instead of a fit");
DEFINE_int32(throttle_delay_ticks, 4, "truck: throttle transport delay, 10 Hz ticks");
DEFINE_int32(steering_delay_ticks, 2, "truck: steering transport delay, 10 Hz ticks");
DEFINE_double(marker_noise_m, 0.001, "marker noise, standard deviation per axis, m");
DEFINE_double(gate_chi2, 13.8, "ekf: gate, the squared Mahalanobis distance of a marker above "
              "which it is rejected (planar: 2 dof, default 13.8; spatial: 3 dof, default 16.27 "
              "unless given); refused with --mode=window");
DEFINE_double(lost_timeout_s, 5.0, "status lost after this long without a fused marker, s");
DEFINE_bool(smooth, false, "offline: smooth the whole capture (the estimator run forward and over "
            "the time-reversed capture, fused frame by frame: docs/smoothing.md); uses frames after "
            "each one, one estimate per frame; not with --model=truck or live input");

namespace {

constexpr int kExitUsage = 2;
constexpr int kExitFailure = 1;


bool FileExists(const std::string& path) { return std::ifstream(path).good(); }

// A bundled dataset: ./data, ../data, then beside the executable (its ../data and data).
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

int Fail(int code, const std::string& message) {
  std::fprintf(stderr, "mocap_estimator: %s\n", message.c_str());
  return code;
}

bool ParseHmkn(const std::string& text, mocap::TruckActuatorModel* model, std::string* error) {
  const std::vector<std::string> items = mocap::SplitCommaList(text);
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

// One selected body: its name and its markers (indices into the input recording).
struct BodySelection {
  std::string name;
  std::vector<int> indices;
};

// The body of each label prefix (the text before ':'), in order of first
// appearance; labels without ':' belong to no body and are left out (noted on stderr).
bool SelectAllBodies(const mocap::Recording& recording, const std::string& file,
                     std::vector<BodySelection>* bodies, std::string* error) {
  std::vector<std::string> left_out;
  for (int i = 0; i < recording.num_markers(); ++i) {
    const std::string& label = recording.labels()[i];
    const size_t colon = label.find(':');
    if (colon == std::string::npos || colon == 0) {
      left_out.push_back(label);
      continue;
    }
    const std::string prefix = label.substr(0, colon);
    auto it = std::find_if(bodies->begin(), bodies->end(),
                           [&](const BodySelection& b) { return b.name == prefix; });
    if (it == bodies->end()) it = bodies->insert(bodies->end(), BodySelection{prefix, {}});
    it->indices.push_back(i);
  }
  if (!left_out.empty()) {
    std::string names;
    for (size_t i = 0; i < left_out.size() && i < 5; ++i) names += (i ? ", " : "") + left_out[i];
    if (left_out.size() > 5) names += ", ...";
    std::fprintf(stderr, "mocap_estimator: note: --bodies=all leaves out %zu label(s) without a "
                 "'BODY:' prefix (%s)\n", left_out.size(), names.c_str());
  }
  if (bodies->empty()) {
    *error = file + ": --bodies=all found no label of the form BODY:MARKER";
    return false;
  }
  return true;
}

// False with *error when two selected bodies share a name or a marker.
bool DistinctBodies(const std::vector<BodySelection>& bodies, const mocap::Recording& recording,
                    std::string* error) {
  std::set<std::string> names;
  std::set<int> markers;
  for (const BodySelection& body : bodies) {
    if (!names.insert(body.name).second) {
      *error = "body '" + body.name + "' is selected twice";
      return false;
    }
    for (int i : body.indices) {
      if (!markers.insert(i).second) {
        *error = "marker '" + recording.labels()[i] + "' is selected in two bodies";
        return false;
      }
    }
  }
  return true;
}

// The bodies of a recording, by the selection flags: --bodies=all, --markers
// (one body), --body_prefix=A[,B...], or the one body every label belongs to.
bool SelectBodies(const mocap::Recording& recording, const std::string& file,
                  std::vector<BodySelection>* bodies, std::string* error) {
  bodies->clear();
  const std::vector<std::string> prefixes = mocap::SplitCommaList(FLAGS_body_prefix);
  if (!FLAGS_bodies.empty()) {
    if (FLAGS_bodies != "all") {
      *error = "--bodies='" + FLAGS_bodies + "': expected all (or name the bodies with --body_prefix=A,B)";
      return false;
    }
    if (!FLAGS_body_prefix.empty() || !FLAGS_markers.empty()) {
      *error = "--bodies=all cannot be combined with --body_prefix or --markers";
      return false;
    }
    return SelectAllBodies(recording, file, bodies, error);
  }
  if (!FLAGS_markers.empty()) {
    // Bodies separated by '/'; named by --body_prefix (one name per body), else body, body1, ...
    std::vector<std::string> groups;
    for (size_t begin = 0;;) {
      const size_t slash = FLAGS_markers.find('/', begin);
      groups.push_back(FLAGS_markers.substr(begin, slash == std::string::npos ? std::string::npos : slash - begin));
      if (slash == std::string::npos) break;
      begin = slash + 1;
    }
    if (!prefixes.empty() && prefixes.size() != groups.size()) {
      *error = "--markers names " + std::to_string(groups.size()) + " body(ies), --body_prefix='" +
               FLAGS_body_prefix + "' " + std::to_string(prefixes.size()) + " name(s)";
      return false;
    }
    for (size_t g = 0; g < groups.size(); ++g) {
      BodySelection body;
      body.name = !prefixes.empty() ? prefixes[g]
                  : groups.size() == 1 ? std::string("body")
                                       : "body" + std::to_string(g + 1);
      if (!mocap::SelectMarkersByName(recording.labels(), mocap::SplitCommaList(groups[g]),
                                      &body.indices, error)) {
        *error = file + ": --markers body " + std::to_string(g + 1) + ": " + *error;
        return false;
      }
      bodies->push_back(body);
    }
    return DistinctBodies(*bodies, recording, error);
  }
  std::vector<std::string> names = prefixes;
  if (names.empty()) {
    // One body in the file: every label shares the prefix before ':'.
    std::string prefix;
    for (const std::string& label : recording.labels()) {
      const std::string p = label.substr(0, label.find(':'));
      if (label.find(':') == std::string::npos || (!prefix.empty() && p != prefix)) {
        *error = file + ": the labels are not one body; choose with --body_prefix, --markers or "
                        "--bodies=all";
        return false;
      }
      prefix = p;
    }
    names.push_back(prefix);
  }
  for (std::string name : names) {
    BodySelection body;
    if (!mocap::SelectMarkersByPrefix(recording.labels(), name, &body.indices, error)) {
      *error = file + ": " + *error;
      return false;
    }
    if (!name.empty() && name.back() == ':') name.pop_back();
    body.name = name;
    bodies->push_back(body);
  }
  return DistinctBodies(*bodies, recording, error);
}

// The given markers of a recording, by label (an error names the file).
bool SelectByLabels(const mocap::Recording& recording, const std::string& path,
                    const std::vector<std::string>& labels, mocap::Recording* body, std::string* error) {
  std::vector<int> indices;
  if (!mocap::SelectMarkersByName(recording.labels(), labels, &indices, error)) {
    *error = path + ": " + *error;
    return false;
  }
  *body = recording.SelectMarkers(indices);
  return true;
}

bool EndsWithC3d(const std::string& path) {
  if (path.size() < 4) return false;
  std::string extension = path.substr(path.size() - 4);
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return extension == ".c3d";
}

// One body of an offline run.
struct BodyRun {
  std::string name;
  std::vector<int> points;    // its markers in the input recording
  mocap::Recording recording;  // only its markers
  mocap::RigidBody body;
  mocap::EstimatorConfig config;
  std::unique_ptr<mocap::Estimator> estimator;
  // --layout_from=online: the estimator that learns the layout (estimator is then null).
  std::unique_ptr<mocap::LayoutBootstrapEstimator> bootstrap;
  mocap::Estimator* active() const { return bootstrap ? bootstrap.get() : estimator.get(); }
  std::vector<mocap::Estimate> estimates;
};

// Truck: the actuator models of a body, from --actuator_hmkn or a fit on
// --actuator_from (already read into actuator_file) or on the body's own frames.
bool SetUpTruckActuator(const BodyRun& run, const std::string& body_file,
                        const mocap::Recording& actuator_file, mocap::EstimatorConfig* config,
                        int* exit_code, std::string* error) {
  mocap::TruckActuatorModel& actuator = config->model.truck.actuator;
  actuator.throttle_delay_ticks = FLAGS_throttle_delay_ticks;
  actuator.steering_delay_ticks = FLAGS_steering_delay_ticks;
  *exit_code = kExitUsage;
  if (!run.recording.has_controls()) {
    *error = body_file + ": --model=truck needs the controls u_throttle,u_steering in the input, "
                         "which has none; use --model=unicycle";
    return false;
  }
  if (!FLAGS_actuator_hmkn.empty()) return ParseHmkn(FLAGS_actuator_hmkn, &actuator, error);
  *exit_code = kExitFailure;
  mocap::Recording fit_recording;
  if (!FLAGS_actuator_from.empty() &&
      !SelectByLabels(actuator_file, FLAGS_actuator_from, run.recording.labels(), &fit_recording, error)) {
    return false;
  }
  const mocap::Recording& fit_source = FLAGS_actuator_from.empty() ? run.recording : fit_recording;
  mocap::ActuatorFitOptions fit_options;
  fit_options.throttle_delay_ticks = FLAGS_throttle_delay_ticks;
  fit_options.steering_delay_ticks = FLAGS_steering_delay_ticks;
  fit_options.allow_constant_command = true;
  mocap::ActuatorFitResult fit;
  if (!mocap::FitTruckActuatorModel(fit_source, run.body, fit_options, &fit, error)) {
    *error = (FLAGS_actuator_from.empty() ? body_file : FLAGS_actuator_from) + ": " + *error +
             " (or give --actuator_hmkn)";
    return false;
  }
  actuator = fit.model;
  if (!fit.throttle_gain_observable || !fit.steering_gain_observable) {
    std::fprintf(stderr, "warning: %s is constant in the fit data: its gain is fixed at 0 and "
                 "its offset is the mean rate (give --actuator_from=CALIBRATION_DRIVE or "
                 "--actuator_hmkn to model other commands)\n",
                 !fit.throttle_gain_observable ? "u_throttle" : "u_steering");
  }
  std::fprintf(stderr, "actuator fit: h=%.5g m=%.5g k=%.5g n=%.5g (%d samples)\n",
               actuator.throttle_gain_mps_per_unit, actuator.throttle_offset_mps,
               actuator.steering_gain_radps_per_unit, actuator.steering_offset_radps, fit.samples);
  return true;
}

// The per-body lines of the summary: ticks, markers predicted, gate, solve time.
void PrintBodySummary(FILE* summary, const BodyRun& run, const char* indent) {
  const int num_markers = run.recording.num_markers();
  std::vector<int> by_predicted(num_markers + 1, 0);
  int rejected = 0, uninitialized = 0, lost = 0, overruns = 0;
  std::vector<double> solve_us;
  for (const mocap::Estimate& e : run.estimates) {
    if (e.status == mocap::EstimateStatus::kUninitialized) {
      ++uninitialized;
    } else {
      ++by_predicted[std::count(e.marker_source.begin(), e.marker_source.end(),
                                mocap::MarkerSource::kPredicted)];
    }
    lost += e.status == mocap::EstimateStatus::kLost ? 1 : 0;
    overruns += e.status == mocap::EstimateStatus::kOverrun ? 1 : 0;
    rejected += e.markers_rejected;
    solve_us.push_back(e.solve_us);
  }
  std::sort(solve_us.begin(), solve_us.end());
  double mean_us = 0.0;
  for (double us : solve_us) mean_us += us;
  mean_us /= std::max<size_t>(1, solve_us.size());
  const double p99_us = solve_us.empty() ? 0.0 : solve_us[std::min(solve_us.size() - 1,
                                                                    static_cast<size_t>(0.99 * solve_us.size()))];
  std::fprintf(summary, "%sticks: %zu (%d uninitialized, %d lost, %d over the --max_solve_ms budget)\n",
               indent, run.estimates.size(), uninitialized, lost, overruns);
  for (int k = 0; k <= num_markers; ++k) {
    std::fprintf(summary, "%s  ticks with %d marker(s) predicted: %d\n", indent, k, by_predicted[k]);
  }
  std::fprintf(summary, "%smarkers rejected by the gate: %d\n", indent, rejected);
  std::fprintf(summary, "%ssolve time per tick: mean %.1f us, p99 %.1f us\n", indent, mean_us, p99_us);
}

std::atomic<bool> g_stop_requested{false};
extern "C" void RequestStop(int /*signal*/) { g_stop_requested = true; }

// Live mode: frames from UDP or stdin, one estimate per wall-clock tick, until
// SIGINT/SIGTERM or the end of stdin; then flushes the output, prints the
// statistics and returns 0.
int RunLive(const std::string& input, const std::string& body_name,
            const std::vector<std::string>& labels, bool planar, mocap::Estimator* estimator) {
  std::string error;
  mocap::LiveRunnerOptions options;
  options.rate_hz = FLAGS_rate_hz;
  options.lost_after_s = FLAGS_lost_after_s;
  options.stats_every_s = FLAGS_stats_every_s;
  options.stats_out = &std::cerr;
  if (!options.IsValid(&error)) return Fail(kExitUsage, "live mode: " + error);
  mocap::FrameSourceOptions source_options;
  source_options.labels = labels;
  source_options.log = &std::cerr;
  std::unique_ptr<mocap::FrameSource> source;
  if (!mocap::OpenFrameSource(input, source_options, &source, &error)) {
    return Fail(kExitUsage, "--input: " + error);
  }
  // Sinks: estimate CSV, JSON lines on stdout, or JSON datagrams.
  mocap::EstimateWireContext context;
  context.body = body_name;
  context.mode = estimator->name();
  context.labels = labels;
  context.planar = planar;  // planar bodies send markers as [x, y]
  mocap::EstimateCsvWriter csv;
  mocap::UdpSender udp;
  const bool to_udp = mocap::IsUdpUrl(FLAGS_output);
  const bool to_stdout = FLAGS_output == "-";
  if (to_udp) {
    mocap::UdpEndpoint endpoint;
    if (!mocap::ParseUdpUrl(FLAGS_output, &endpoint, &error) || !udp.Open(endpoint, &error)) {
      return Fail(kExitUsage, "--output: " + error);
    }
  } else if (!FLAGS_output.empty() && !to_stdout &&
             !csv.Open(FLAGS_output, body_name, estimator->name(), labels, &error)) {
    return Fail(kExitFailure, error);
  }
  mocap::EstimateSink sink = [&](const mocap::Estimate& estimate, const mocap::LiveTick& tick,
                                 std::string* sink_error) {
    if (FLAGS_output.empty()) return true;
    if (!to_udp && !to_stdout) return csv.Write(estimate, sink_error);
    context.tick = tick.index;
    context.frames_used = tick.frames_used;
    const std::string line = mocap::EstimateToWireJson(estimate, context);
    if (to_udp) return udp.Send(line, sink_error);
    std::cout << line << '\n' << std::flush;
    if (!std::cout) *sink_error = "writing to stdout failed";
    return static_cast<bool>(std::cout);
  };
  struct sigaction action {};
  action.sa_handler = RequestStop;  // no SA_RESTART: poll() returns at once
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
  std::fprintf(stderr, "mocap_estimator: live from %s, body '%s' (%zu markers), mode %s, "
               "%.4g Hz ticks; Ctrl-C to stop\n", source->name().c_str(), body_name.c_str(),
               labels.size(), estimator->name().c_str(), options.rate_hz);
  mocap::LiveRunner runner(options, source.get(), estimator, sink);
  const bool ok = runner.Run(&g_stop_requested, &error);
  std::string close_error;
  const bool closed = FLAGS_output.empty() || to_udp || to_stdout || csv.Close(&close_error);
  std::cerr << runner.stats().ToString() << std::flush;
  if (!ok) return Fail(kExitFailure, error);
  if (!closed) return Fail(kExitFailure, close_error);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "tracks rigid bodies through a capture and writes one estimate per tick and body\n"
      "  mocap_estimator --mode=ekf --input=CAPTURE.c3d|.csv --output=ESTIMATES.csv|-\n"
      "                  [--body_prefix=NAME[,NAME...] | --markers=A,B,C[/D,E,F...] | --bodies=all]\n"
      "                  [--model=truck|unicycle|constant_velocity_3d] [--rate_hz=10]\n"
      "  mocap_estimator --input=CAPTURE.c3d --output=FILLED.c3d --model=constant_velocity_3d ...\n"
      "                  (gap-filled copy of the capture; one tick per frame unless --rate_hz)\n"
      "  mocap_estimator      (no arguments: the main job on the bundled data/truck_markers.csv)\n"
      "output columns: time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz, the pose covariance\n"
      "cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,cov_yawyaw (m^2, m*rad, rad^2), then per marker\n"
      "<label>_x_m,<label>_y_m,<label>_z_m,<label>_source (measured|predicted)\n"
      "several bodies (offline): each body has its own layout calibration and estimator; one CSV\n"
      "with the marker columns of every body, body after body; each row is one body's estimate\n"
      "(body column) with the other bodies' marker cells empty; per tick one row per body, in\n"
      "body order. Live input (udp://, -) tracks one body.\n"
      "gap-filled C3D (--output=*.c3d, C3D input): the selected bodies' missing samples get the\n"
      "estimated marker (residual word 0: computed, not measured) from the first initialised\n"
      "tick on; every other byte is copied unchanged. With --rate_hz > 0 only the newest frame\n"
      "of each tick is filled. Add --smooth to fill from the two-filter smoother, which also\n"
      "uses the frames after each gap (docs/smoothing.md; unicycle or constant_velocity_3d).\n"
      "exit status: 0 done, 1 input or output failed, 2 bad flags");
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-help") == 0) {
      gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_estimator.cc");
      return 0;
    }
  }
  const bool no_arguments = argc == 1;
  if (!mocap::AllFlagsKnown("mocap_estimator", argc, argv)) return kExitUsage;
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  if (argc > 1) return Fail(kExitUsage, std::string("unexpected argument '") + argv[1] + "' (see --help)");

  std::string error;
  mocap::EstimatorConfig config;
  config.mode = FLAGS_mode;
  // A gap-filled C3D fills every frame: one tick per frame unless --rate_hz is given.
  const bool to_c3d = EndsWithC3d(FLAGS_output);
  const bool rate_given = !gflags::GetCommandLineFlagInfoOrDie("rate_hz").is_default;
  config.rate_hz = (to_c3d || FLAGS_smooth) && !rate_given ? 0.0 : FLAGS_rate_hz;
  if (FLAGS_smooth && config.rate_hz != 0.0) {
    return Fail(kExitUsage, "--smooth gives one estimate per frame: leave --rate_hz out (or 0)");
  }
  config.marker_noise_stddev_m = FLAGS_marker_noise_m;
  // --gate_chi2 and --lost_timeout_s reach every model (the factory copies them);
  // an unset gate keeps each EKF's own (2 dof planar, 3 dof spatial).
  if (!gflags::GetCommandLineFlagInfoOrDie("gate_chi2").is_default) {
    if (FLAGS_mode == "window") {
      return Fail(kExitUsage, "--gate_chi2 is the EKF's gate (--mode=ekf); the window rejects "
                              "markers by its residual and robust loss");
    }
    config.gate_chi2 = FLAGS_gate_chi2;
  }
  config.lost_timeout_s = FLAGS_lost_timeout_s;
  config.window.window_ticks = FLAGS_window;
  config.window.max_solve_ms = FLAGS_max_solve_ms;
  config.window.max_iterations = FLAGS_max_iterations;
  config.window.loss_scale_m = FLAGS_loss_scale_m;
  if (!mocap::ParseRobustLossType(FLAGS_loss, &config.window.loss_type, &error)) {
    return Fail(kExitUsage, "--loss: " + error);
  }
  if (FLAGS_mode != "ekf" && FLAGS_mode != "window") {
    return Fail(kExitUsage, "--mode='" + FLAGS_mode + "': expected ekf or window");
  }
  config.spatial = FLAGS_model == "constant_velocity_3d";
  if (config.spatial) {
    // The spatial window keeps its own defaults unless the flags are given.
    if (!gflags::GetCommandLineFlagInfoOrDie("window").is_default) {
      config.window_3d.window_ticks = FLAGS_window;
    }
    if (!gflags::GetCommandLineFlagInfoOrDie("max_solve_ms").is_default) {
      config.window_3d.max_solve_ms = FLAGS_max_solve_ms;
    }
    if (!gflags::GetCommandLineFlagInfoOrDie("max_iterations").is_default) {
      config.window_3d.max_iterations = FLAGS_max_iterations;
    }
    config.window_3d.loss_scale_m = FLAGS_loss_scale_m;
    config.window_3d.loss_type = config.window.loss_type;
  } else if (!mocap::ParseProcessModelKind(FLAGS_model, &config.model.kind, &error)) {
    return Fail(kExitUsage, "--model: " + error + " (or constant_velocity_3d for spatial bodies)");
  }
  if (!std::isfinite(FLAGS_rate_hz) || FLAGS_rate_hz < 0.0) {
    return Fail(kExitUsage, "--rate_hz=" + std::to_string(FLAGS_rate_hz) + ": must be >= 0 (0 = every frame)");
  }
  if (!(FLAGS_marker_noise_m > 0.0)) return Fail(kExitUsage, "--marker_noise_m must be > 0");
  if (!(FLAGS_gate_chi2 > 0.0)) return Fail(kExitUsage, "--gate_chi2 must be > 0");
  if (!(FLAGS_lost_timeout_s > 0.0)) return Fail(kExitUsage, "--lost_timeout_s must be > 0");
  if (FLAGS_throttle_delay_ticks < 0 || FLAGS_steering_delay_ticks < 0) {
    return Fail(kExitUsage, "--throttle_delay_ticks and --steering_delay_ticks must be >= 0");
  }
  std::string input = FLAGS_input;
  if (input.empty()) {
    if (!no_arguments) return Fail(kExitUsage, "--input is required (see --help)");
    input = FindBundledDataset(argv[0], "truck_markers.csv");
    // The actuator models are fitted on the bundled calibration drive (varied
    // commands), as the paper fitted them once on separate data.
    FLAGS_actuator_from = FindBundledDataset(argv[0], "truck_calibration_markers.csv");
    if (input.empty() || FLAGS_actuator_from.empty()) {
      return Fail(kExitFailure, "no arguments: the bundled data/truck_markers.csv and "
                                "data/truck_calibration_markers.csv were not found in ./data, "
                                "../data or beside the executable; give --input");
    }
  }

  // Live mode: the body (labels, layout, actuator fit) comes from --layout_from.
  const bool live = input == "-" || mocap::IsUdpUrl(input);
  if (to_c3d && (live || !EndsWithC3d(input))) {
    return Fail(kExitUsage, "--output=" + FLAGS_output + " writes a gap-filled copy of a C3D file; "
                            "--input=" + input + " is not .c3d (mocap_convert turns a marker CSV "
                            "into C3D)");
  }
  const bool online_layout = FLAGS_layout_from == "online";
  if (online_layout && (live || FLAGS_smooth)) {
    return Fail(kExitUsage, std::string("--layout_from=online learns the layout from the first frames of a ") +
                            "capture file: not with " + (live ? "live input (give --layout_from=CAPTURE)" : "--smooth"));
  }
  if (live && FLAGS_layout_from.empty()) {
    return Fail(kExitUsage, "--input=" + input + " (live) needs --layout_from=CAPTURE, a capture "
                            "of the body that gives its marker labels and layout");
  }
  if (live && !(FLAGS_rate_hz > 0.0)) return Fail(kExitUsage, "live mode needs --rate_hz > 0");
  if (live && FLAGS_smooth) return Fail(kExitUsage, "--smooth needs the whole capture: offline input only");
  const std::string body_file = live ? FLAGS_layout_from : input;
  mocap::Recording recording;
  if (!mocap::ReadRecording(body_file, &recording, &error)) return Fail(kExitFailure, error);
  std::vector<BodySelection> selections;
  if (!SelectBodies(recording, body_file, &selections, &error)) return Fail(kExitUsage, error);
  if (live && selections.size() != 1) {
    return Fail(kExitUsage, "live mode tracks one body; " + std::to_string(selections.size()) +
                                " are selected (several bodies: offline, from a file)");
  }
  mocap::Recording layout_file, actuator_file;
  if (!FLAGS_layout_from.empty() && !online_layout &&
      !mocap::ReadRecording(FLAGS_layout_from, &layout_file, &error)) {
    return Fail(kExitFailure, error);
  }
  const bool truck = !config.spatial && config.model.kind == mocap::ProcessModelKind::kTruck;
  if (truck && online_layout) {
    return Fail(kExitUsage, "--layout_from=online: the truck model's actuator fit needs the layout "
                            "first; use --model=unicycle or a layout capture");
  }
  if (truck && FLAGS_actuator_hmkn.empty() && !FLAGS_actuator_from.empty() &&
      !mocap::ReadRecording(FLAGS_actuator_from, &actuator_file, &error)) {
    return Fail(kExitFailure, error);
  }

  // Each body: its markers, layout, actuator models and estimator.
  std::vector<BodyRun> runs;
  for (const BodySelection& selection : selections) {
    BodyRun run;
    run.name = selection.name;
    run.points = selection.indices;
    run.recording = recording.SelectMarkers(selection.indices);
    if (online_layout) {
      mocap::LayoutBootstrapOptions bootstrap;
      bootstrap.config = config;
      run.config = config;
      run.bootstrap = mocap::LayoutBootstrapEstimator::Create(bootstrap, run.recording.labels(), &error);
      if (run.bootstrap == nullptr) return Fail(kExitUsage, error);
      runs.push_back(std::move(run));
      continue;
    }
    mocap::Recording layout_recording;
    if (!FLAGS_layout_from.empty() &&
        !SelectByLabels(layout_file, FLAGS_layout_from, run.recording.labels(), &layout_recording, &error)) {
      return Fail(kExitFailure, error);
    }
    const mocap::Recording& layout_source = FLAGS_layout_from.empty() ? run.recording : layout_recording;
    mocap::RigidBodyCalibrationOptions calibration;
    if (config.spatial) {
      calibration.planar = false;
      calibration.align_x_with_motion = false;
    }
    if (!mocap::RigidBody::Calibrate(layout_source, calibration, &run.body, &error)) {
      const std::string message = (FLAGS_layout_from.empty() ? body_file : FLAGS_layout_from) +
                                  ": body '" + run.name + "': " + error;
      if (FLAGS_bodies == "all") {
        std::fprintf(stderr, "mocap_estimator: warning: skipped (--bodies=all): %s\n", message.c_str());
        continue;
      }
      return Fail(kExitFailure, message);
    }
    run.config = config;
    if (truck) {
      int code = 0;
      if (!SetUpTruckActuator(run, body_file, actuator_file, &run.config, &code, &error)) {
        return Fail(code, error);
      }
    }
    run.estimator = mocap::CreateEstimator(run.config, run.body, &error);
    if (!run.estimator) return Fail(kExitUsage, error);
    runs.push_back(std::move(run));
  }
  if (runs.empty()) return Fail(kExitFailure, body_file + ": no body could be calibrated");
  if (live) {
    BodyRun& run = runs.front();
    return RunLive(input, run.name, run.body.labels(), run.recording.planar, run.estimator.get());
  }

  // The mode as the output names it: the estimator's, marked when smoothed.
  const std::string mode_name = runs.front().active()->name() + (FLAGS_smooth ? "_smoothed" : "");

  // Offline: every body through the whole recording.
  mocap::OfflineRunOptions run_options;
  run_options.rate_hz = config.rate_hz;
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks =
      mocap::GroupFramesIntoTicks(recording, config.rate_hz, &tick_time_s);
  for (BodyRun& run : runs) {
    const bool ran = FLAGS_smooth
                         ? mocap::SmoothOffline(run.recording, run.config, run.body, &run.estimates, &error)
                         : mocap::RunOffline(run.recording, run_options, run.active(), &run.estimates,
                                             &error);
    if (!ran) {
      const int code = FLAGS_smooth && truck ? kExitUsage : kExitFailure;
      return Fail(code, input + ": body '" + run.name + "': " + error);
    }
    if (run.bootstrap && !run.bootstrap->calibrated()) {
      return Fail(kExitFailure, input + ": body '" + run.name + "': --layout_from=online: no layout "
                                "could be learned from the capture: " + run.bootstrap->last_calibration_error());
    }
    if (run.bootstrap) {
      std::fprintf(stderr, "mocap_estimator: body '%s': layout learned online from %d frames, by %.3f s\n",
                   run.name.c_str(), run.bootstrap->calibration_frames(), run.bootstrap->calibration_time_s());
    }
    if (run.estimates.size() != ticks.size()) {
      return Fail(kExitFailure, input + ": body '" + run.name + "': " + std::to_string(run.estimates.size()) +
                                    " estimates for " + std::to_string(ticks.size()) + " ticks");
    }
  }

  mocap::C3dGapFillResult fill_result;
  std::vector<int> filled_per_body(runs.size(), 0), missing_per_body(runs.size(), 0);
  if (to_c3d) {
    // Estimate k describes the newest frame of tick k.
    std::vector<int> estimate_frames;
    for (const std::vector<int>& tick : ticks) estimate_frames.push_back(tick.empty() ? -1 : tick.back());
    std::vector<mocap::C3dSampleFill> fills;
    for (size_t b = 0; b < runs.size(); ++b) {
      const size_t before = fills.size();
      mocap::CollectBodyGapFills(recording, runs[b].points, estimate_frames, runs[b].estimates, &fills);
      filled_per_body[b] = static_cast<int>(fills.size() - before);
      for (int f = 0; f < recording.num_frames(); ++f) {
        for (int point : runs[b].points) missing_per_body[b] += recording.IsSeen(f, point) ? 0 : 1;
      }
    }
    if (!mocap::WriteGapFilledC3d(input, fills, FLAGS_output, &fill_result, &error)) {
      return Fail(kExitFailure, error);
    }
    if (fill_result.not_representable > 0) {
      std::fprintf(stderr, "mocap_estimator: warning: %d estimated sample(s) cannot be stored in %s "
                   "(outside its int16/VAX range or at (0, 0, 0)) and stay missing (the per-body counts "
                   "below include them)\n",
                   fill_result.not_representable, FLAGS_output.c_str());
    }
  } else if (!FLAGS_output.empty()) {
    std::vector<mocap::EstimateCsvBody> columns;
    for (const BodyRun& run : runs) columns.push_back({run.name, run.recording.labels()});
    mocap::EstimateCsvWriter writer;
    if (!writer.Open(FLAGS_output, columns, mode_name, &error)) {
      return Fail(kExitFailure, error);
    }
    for (size_t k = 0; k < ticks.size(); ++k) {
      for (size_t b = 0; b < runs.size(); ++b) {
        if (!writer.Write(static_cast<int>(b), runs[b].estimates[k], &error)) return Fail(kExitFailure, error);
      }
    }
    if (!writer.Close(&error)) return Fail(kExitFailure, error);
  }

  // Summary (stderr when the estimates go to stdout).
  FILE* summary = FLAGS_output == "-" ? stderr : stdout;
  char ticks_text[64];
  if (config.rate_hz > 0.0) {
    std::snprintf(ticks_text, sizeof(ticks_text), "%.4g Hz ticks", config.rate_hz);
  } else {
    std::snprintf(ticks_text, sizeof(ticks_text), "a tick per frame");
  }
  if (runs.size() == 1) {
    std::fprintf(summary, "mocap_estimator: %s, body '%s' (%d markers), mode %s, model %s, %s\n",
                 input.c_str(), runs[0].name.c_str(), runs[0].recording.num_markers(),
                 mode_name.c_str(), FLAGS_model.c_str(), ticks_text);
    PrintBodySummary(summary, runs[0], "");
  } else {
    std::fprintf(summary, "mocap_estimator: %s, %zu bodies, mode %s, model %s, %s\n", input.c_str(),
                 runs.size(), mode_name.c_str(), FLAGS_model.c_str(), ticks_text);
    for (const BodyRun& run : runs) {
      std::fprintf(summary, "body '%s' (%d markers):\n", run.name.c_str(), run.recording.num_markers());
      PrintBodySummary(summary, run, "  ");
    }
  }
  if (to_c3d) {
    for (size_t b = 0; b < runs.size(); ++b) {
      std::fprintf(summary, "body '%s': %d of %d missing samples filled\n", runs[b].name.c_str(),
                   filled_per_body[b], missing_per_body[b]);
    }
    std::fprintf(summary, "gap-filled C3D written to %s (%d samples filled, residual word %d)\n",
                 FLAGS_output.c_str(), fill_result.filled, mocap::kC3dFilledResidualWord);
  } else if (!FLAGS_output.empty() && FLAGS_output != "-") {
    std::fprintf(summary, "estimates written to %s\n", FLAGS_output.c_str());
  }
  return 0;
}
