// mocap_estimator: tracks one rigid body through a capture file and writes the
// estimate CSV (one row per tick). With no arguments it runs the main job on the
// bundled data/truck_markers.csv and prints a summary. See --help.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <iostream>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "flag_check.h"

#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/live_runner.h"
#include "mocap/io/frame_source.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"
#include "mocap/estimation/offline_run.h"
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
              "live: FILE.csv, - (one JSON estimate per tick and line) or udp://HOST:PORT");
DEFINE_double(lost_after_s, 1.0, "live: status lost after this long without a frame, s");
DEFINE_double(stats_every_s, 0.0, "live: also print the statistics to stderr this often, s "
              "(0: only at exit)");
DEFINE_string(body_prefix, "", "body selection: the markers labelled NAME:* (file order)");
DEFINE_string(markers, "", "body selection: comma-separated marker labels, in this order");
DEFINE_string(model, "truck", "process model: truck (the paper's; needs u_throttle,u_steering in "
              "the input), unicycle (planar, control-free: x, y, yaw, v, w) or "
              "constant_velocity_3d (spatial bodies: position, orientation, linear and angular "
              "velocity)");
DEFINE_double(rate_hz, 10.0, "tick rate, Hz (the paper's 10; 0 = every frame); the newest frame "
              "of each tick is used");
DEFINE_string(layout_from, "", "capture to calibrate the marker layout from (default: the input; "
              "frames where every body marker is seen)");
DEFINE_string(actuator_from, "", "truck: capture with controls to fit h, m, k, n from (default: "
              "the input's frames with >= 2 markers seen)");
DEFINE_string(actuator_hmkn, "", "truck: the actuator models as 'h,m,k,n' (v = h u_throttle + m "
              "m/s, w = k u_steering + n rad/s) instead of a fit");
DEFINE_int32(throttle_delay_ticks, 4, "truck: throttle transport delay, 10 Hz ticks");
DEFINE_int32(steering_delay_ticks, 2, "truck: steering transport delay, 10 Hz ticks");
DEFINE_double(marker_noise_m, 0.001, "marker noise, standard deviation per axis, m");
DEFINE_double(gate_chi2, 13.8, "gate: squared Mahalanobis distance of a marker (2 dof) above "
              "which it is rejected");
DEFINE_double(lost_timeout_s, 5.0, "status lost after this long without a fused marker, s");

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

// The body's markers of a recording, by the selection flags.
bool SelectBody(const mocap::Recording& recording, const std::string& file, std::vector<int>* indices,
                std::string* body_name, std::string* error) {
  if (!FLAGS_markers.empty()) {
    if (!mocap::SelectMarkersByName(recording.labels(), mocap::SplitCommaList(FLAGS_markers), indices,
                                    error)) {
      *error = file + ": " + *error;
      return false;
    }
    *body_name = FLAGS_body_prefix.empty() ? "body" : FLAGS_body_prefix;
    return true;
  }
  std::string prefix = FLAGS_body_prefix;
  if (prefix.empty()) {
    // One body in the file: every label shares the prefix before ':'.
    for (const std::string& label : recording.labels()) {
      const std::string p = label.substr(0, label.find(':'));
      if (label.find(':') == std::string::npos || (!prefix.empty() && p != prefix)) {
        *error = file + ": the labels are not one body; choose one with --body_prefix or --markers";
        return false;
      }
      prefix = p;
    }
  }
  if (!mocap::SelectMarkersByPrefix(recording.labels(), prefix, indices, error)) {
    *error = file + ": " + *error;
    return false;
  }
  if (!prefix.empty() && prefix.back() == ':') prefix.pop_back();
  *body_name = prefix;
  return true;
}

bool ReadBody(const std::string& path, const std::vector<std::string>& labels, mocap::Recording* body,
              std::string* error) {
  mocap::Recording recording;
  if (!mocap::ReadRecording(path, &recording, error)) return false;
  std::vector<int> indices;
  if (!mocap::SelectMarkersByName(recording.labels(), labels, &indices, error)) {
    *error = path + ": " + *error;
    return false;
  }
  *body = recording.SelectMarkers(indices);
  return true;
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
      "tracks one rigid body through a capture and writes one estimate per tick\n"
      "  mocap_estimator --mode=ekf --input=CAPTURE.c3d|.csv --output=ESTIMATES.csv|-\n"
      "                  [--body_prefix=NAME | --markers=A,B,C] [--model=truck|unicycle]\n"
      "                  [--rate_hz=10]\n"
      "  mocap_estimator      (no arguments: the main job on the bundled data/truck_markers.csv)\n"
      "output columns: time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz, the pose covariance\n"
      "cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,cov_yawyaw (m^2, m*rad, rad^2), then per marker\n"
      "<label>_x_m,<label>_y_m,<label>_z_m,<label>_source (measured|predicted)\n"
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
  config.rate_hz = FLAGS_rate_hz;
  config.marker_noise_stddev_m = FLAGS_marker_noise_m;
  config.ekf.gate_chi2 = FLAGS_gate_chi2;
  config.ekf.lost_timeout_s = FLAGS_lost_timeout_s;
  config.window.window_ticks = FLAGS_window;
  config.window.max_solve_ms = FLAGS_max_solve_ms;
  config.window.max_iterations = FLAGS_max_iterations;
  config.window.loss_scale_m = FLAGS_loss_scale_m;
  config.window.lost_timeout_s = FLAGS_lost_timeout_s;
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
  if (live && FLAGS_layout_from.empty()) {
    return Fail(kExitUsage, "--input=" + input + " (live) needs --layout_from=CAPTURE, a capture "
                            "of the body that gives its marker labels and layout");
  }
  if (live && !(FLAGS_rate_hz > 0.0)) return Fail(kExitUsage, "live mode needs --rate_hz > 0");
  const std::string body_file = live ? FLAGS_layout_from : input;
  mocap::Recording recording;
  if (!mocap::ReadRecording(body_file, &recording, &error)) return Fail(kExitFailure, error);
  std::vector<int> indices;
  std::string body_name;
  if (!SelectBody(recording, body_file, &indices, &body_name, &error)) return Fail(kExitUsage, error);
  const mocap::Recording body_recording = recording.SelectMarkers(indices);

  // Layout.
  mocap::Recording layout_recording;
  if (!FLAGS_layout_from.empty()) {
    if (!ReadBody(FLAGS_layout_from, body_recording.labels(), &layout_recording, &error)) {
      return Fail(kExitFailure, error);
    }
  }
  const mocap::Recording& layout_source = FLAGS_layout_from.empty() ? body_recording : layout_recording;
  mocap::RigidBody body;
  mocap::RigidBodyCalibrationOptions calibration;
  if (config.spatial) {
    calibration.planar = false;
    calibration.align_x_with_motion = false;
  }
  if (!mocap::RigidBody::Calibrate(layout_source, calibration, &body, &error)) {
    return Fail(kExitFailure, (FLAGS_layout_from.empty() ? input : FLAGS_layout_from) + ": " + error);
  }

  // Truck actuator models.
  if (!config.spatial && config.model.kind == mocap::ProcessModelKind::kTruck) {
    mocap::TruckActuatorModel& actuator = config.model.truck.actuator;
    actuator.throttle_delay_ticks = FLAGS_throttle_delay_ticks;
    actuator.steering_delay_ticks = FLAGS_steering_delay_ticks;
    if (!body_recording.has_controls()) {
      return Fail(kExitUsage, body_file + ": --model=truck needs the controls u_throttle,u_steering in the "
                              "input, which has none; use --model=unicycle");
    }
    if (!FLAGS_actuator_hmkn.empty()) {
      if (!ParseHmkn(FLAGS_actuator_hmkn, &actuator, &error)) return Fail(kExitUsage, error);
    } else {
      mocap::Recording fit_recording;
      if (!FLAGS_actuator_from.empty() &&
          !ReadBody(FLAGS_actuator_from, body_recording.labels(), &fit_recording, &error)) {
        return Fail(kExitFailure, error);
      }
      const mocap::Recording& fit_source = FLAGS_actuator_from.empty() ? body_recording : fit_recording;
      mocap::ActuatorFitOptions fit_options;
      fit_options.throttle_delay_ticks = FLAGS_throttle_delay_ticks;
      fit_options.steering_delay_ticks = FLAGS_steering_delay_ticks;
      fit_options.allow_constant_command = true;
      mocap::ActuatorFitResult fit;
      if (!mocap::FitTruckActuatorModel(fit_source, body, fit_options, &fit, &error)) {
        return Fail(kExitFailure, (FLAGS_actuator_from.empty() ? body_file : FLAGS_actuator_from) + ": " +
                                      error + " (or give --actuator_hmkn)");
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
    }
  }

  std::unique_ptr<mocap::Estimator> estimator = mocap::CreateEstimator(config, body, &error);
  if (!estimator) return Fail(kExitUsage, error);
  if (live) return RunLive(input, body_name, body.labels(), body_recording.planar, estimator.get());
  std::vector<mocap::Estimate> estimates;
  mocap::OfflineRunOptions run_options;
  run_options.rate_hz = config.rate_hz;
  if (!mocap::RunOffline(body_recording, run_options, estimator.get(), &estimates, &error)) {
    return Fail(kExitFailure, input + ": " + error);
  }

  if (!FLAGS_output.empty()) {
    mocap::EstimateCsvWriter writer;
    if (!writer.Open(FLAGS_output, body_name, estimator->name(), body.labels(), &error)) {
      return Fail(kExitFailure, error);
    }
    for (const mocap::Estimate& e : estimates) {
      if (!writer.Write(e, &error)) return Fail(kExitFailure, error);
    }
    if (!writer.Close(&error)) return Fail(kExitFailure, error);
  }

  // Summary (stderr when the estimates go to stdout).
  FILE* summary = FLAGS_output == "-" ? stderr : stdout;
  std::vector<int> by_predicted(body.num_markers() + 1, 0);
  int rejected = 0, uninitialized = 0, lost = 0, overruns = 0;
  std::vector<double> solve_us;
  for (const mocap::Estimate& e : estimates) {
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
  std::fprintf(summary, "mocap_estimator: %s, body '%s' (%d markers), mode %s, model %s, %.4g Hz ticks\n",
               input.c_str(), body_name.c_str(), body.num_markers(), estimator->name().c_str(),
               FLAGS_model.c_str(), config.rate_hz);
  std::fprintf(summary, "ticks: %zu (%d uninitialized, %d lost, %d over the --max_solve_ms budget)\n",
               estimates.size(), uninitialized, lost, overruns);
  for (int k = 0; k <= body.num_markers(); ++k) {
    std::fprintf(summary, "  ticks with %d marker(s) predicted: %d\n", k, by_predicted[k]);
  }
  std::fprintf(summary, "markers rejected by the gate: %d\n", rejected);
  std::fprintf(summary, "solve time per tick: mean %.1f us, p99 %.1f us\n", mean_us, p99_us);
  if (!FLAGS_output.empty() && FLAGS_output != "-") {
    std::fprintf(summary, "estimates written to %s\n", FLAGS_output.c_str());
  }
  return 0;
}
