// BM_BatchSmoothCapture/capture/method/process: the wall time of what
// `mocap_estimator --mode=batch --model=constant_velocity_3d --output=FILLED.c3d`
// (or constant_acceleration_3d, method 3)
// does for one capture file (issue 15, "Speed": the 5.8 s Vicon capture, body
// boite, within 2 s; a simulated 10-minute 100 Hz capture of 4 bodies of 4
// markers within 60 s on the 2-core machine, with bounded memory).
//
// capture:
//   0  ../shared/data/Vicon.c3d, --body_prefix=boite (8 markers, 580 frames,
//      100 Hz, natural gaps); skipped with an error message when the data folder
//      (MOCAP_SHARED_DATA_DIR at configure time, or the environment variable of
//      that name) has no Vicon.c3d.
//   N  (> 0) a simulated N-minute capture at 100 Hz of 4 bodies of 4 markers
//      (rigid_body_simulator_3d, seeds 4000 + body, 1.5 m apart along x,
//      --bodies=all), with seeded random occlusions per body (on average one
//      every 2 s: 70 % one marker for 0.05-1 s, 25 % two markers for 0.05-0.5 s,
//      5 % all four for 0.1-0.3 s), written once to a temporary C3D (float
//      storage, mm) outside the timing.
// method:
//   0  --mode=batch (SmoothBatch, the chunked Ceres problem of batch_smoother.h)
//   1  --mode=ekf --smooth (the two-filter EKF smoother; the yardstick)
//   2  --mode=window --smooth (the two-filter window smoother; Vicon only, it
//      costs a window solve per frame and direction)
//   3  --mode=batch --model=constant_acceleration_3d (the batch with the
//      white-noise-jerk prior; every other method runs constant_velocity_3d)
// process:
//   0  in this process: RunTrackingJob (the library function the tool's main
//      calls) with the options the tool's flags give; the file is read inside
//      the timing (the job reads it), so read_ms (ReadRecording of the same
//      file, timed once outside the loop) is reported to subtract.
//      rss_growth_mb = VmRSS after the last run - VmRSS before the first;
//      peak_rss_mb = VmHWM of this process after the runs (it includes whatever
//      the benchmarks before it held: the high-water mark cannot be reset).
//   1  a child process, the built mocap_estimator binary with those flags
//      (output to a log file), started through a small launcher (this
//      executable again, MeasureChildMain) that waits for it with wait4: the
//      time (measured by the launcher) includes the tool's process start,
//      reading and writing; peak_rss_mb is the tool's ru_maxrss (the maximum
//      over the iterations), its own peak: a child started directly from this
//      process would inherit this process's high-water mark (Linux keeps it
//      over the exec), the launcher's is about 11 MB, below any tool run's.
//      The tool's main sets its malloc options for the batch
//      (KeepLargeAllocationsInHeap, allocator_tuning.h); the in-process runs
//      keep glibc's defaults, so that the benchmarks after this one in the same
//      process are not changed.
// Every method writes the gap-filled C3D, as the tool does with --output=*.c3d,
// and uses the tool's default --threads (the number of cores; the bodies are
// solved in parallel by its worker pool).
//
// One benchmark iteration is one run of the job, timed by hand (wall time).
// Counters:
//   median_s, max_s    over the iterations of this repetition
//   frames_per_s       capture frames / wall s (median run)
//   body_frames_per_s  frames x bodies / wall s
//   realtime_factor    seconds of capture / wall s
//   peak_rss_mb, rss_growth_mb  as above (MiB)
//   cpu_s              (process 1) the tool's user + system time, median run
//   read_ms            (process 0) ReadRecording of the input
//   solve_s            (process 0, batch) Ceres time summed over the bodies'
//                      solves (more than the wall time when bodies run in
//                      parallel)
//   fill_rms_mm        (simulated captures) RMS distance of the filled samples
//                      of the output C3D from the simulated truth: a sanity
//                      check that the run solved the capture
//   filled             samples filled in the output C3D
//
//   build/bench/mocap_bench --benchmark_filter=BM_BatchSmooth \
//       --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <glog/logging.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mocap/app/tracking_job.h"
#include "mocap/app/worker_pool.h"
#include "mocap/io/c3d.h"
#include "mocap/io/recording_file.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

extern char** environ;

namespace mocap {
namespace bench {
namespace {

#ifndef MOCAP_ESTIMATOR_PATH
#define MOCAP_ESTIMATOR_PATH ""
#endif

constexpr int kCaptureVicon = 0;
enum MethodArg : int { kMethodBatch = 0, kMethodEkfSmooth = 1, kMethodWindowSmooth = 2, kMethodBatchJerk = 3 };
enum ProcessArg : int { kInProcess = 0, kChildProcess = 1 };

constexpr int kSimBodies = 4;
constexpr int kSimMarkersPerBody = 4;
constexpr double kSimRateHz = 100.0;
constexpr double kSimBodySpacingM = 1.5;
constexpr double kSimOcclusionsPerS = 0.5;
constexpr double kMiB = 1024.0 * 1024.0;

using Clock = std::chrono::steady_clock;

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("mocap_bench_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

// A capture file and the tool's selection of its bodies.
struct CaptureInput {
  bool ok = false;
  std::string error;
  std::string path;
  bool temporary = false;
  std::vector<std::string> selection_flags;  // --body_prefix=... or --bodies=all
  BodySelectionOptions selection;
  int frames = 0;
  int bodies = 0;
  double duration_s = 0.0;
  // Simulated captures: the truth of every point of the file, [frame][point].
  std::vector<std::vector<Eigen::Vector3d>> truth_world_m;

  ~CaptureInput() {
    if (temporary) std::filesystem::remove(path);
  }
};

// Seeded occlusions of one simulated body (see the file comment).
std::vector<Occlusion3d> RandomOcclusions(uint64_t seed, double duration_s) {
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> next_s(kSimOcclusionsPerS);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Occlusion3d> occlusions;
  for (double t = 0.5 + next_s(rng); t < duration_s - 1.0; t += next_s(rng)) {
    std::vector<int> markers(kSimMarkersPerBody);
    for (int m = 0; m < kSimMarkersPerBody; ++m) markers[m] = m;
    std::shuffle(markers.begin(), markers.end(), rng);
    const double kind = unit(rng);
    Occlusion3d occlusion;
    occlusion.start_s = t;
    if (kind < 0.70) {
      markers.resize(1);
      occlusion.length_s = 0.05 + 0.95 * unit(rng);
    } else if (kind < 0.95) {
      markers.resize(2);
      occlusion.length_s = 0.05 + 0.45 * unit(rng);
    } else {
      occlusion.length_s = 0.1 + 0.2 * unit(rng);
    }
    occlusion.markers = markers;
    occlusions.push_back(occlusion);
  }
  return occlusions;
}

std::unique_ptr<CaptureInput> MakeSimulatedCapture(int minutes) {
  auto input = std::make_unique<CaptureInput>();
  const double duration_s = 60.0 * minutes;
  std::vector<std::string> labels;
  std::vector<SimulatedBody3d> sims(kSimBodies);
  for (int b = 0; b < kSimBodies; ++b) {
    RigidBodySimulator3dOptions options;
    options.seed = 4000 + static_cast<uint64_t>(b);
    options.num_markers = kSimMarkersPerBody;
    options.rate_hz = kSimRateHz;
    options.duration_s = duration_s;
    options.occlusions = RandomOcclusions(5000 + static_cast<uint64_t>(b), duration_s);
    CHECK(SimulateRigidBody3d(options, &sims[b], &input->error)) << input->error;
    const std::string name(1, static_cast<char>('A' + b));
    for (int m = 0; m < kSimMarkersPerBody; ++m) labels.push_back(name + ":M" + std::to_string(m + 1));
  }
  Recording recording(labels, kSimRateHz);
  const int frames = sims[0].recording.num_frames();
  input->truth_world_m.reserve(frames);
  for (int f = 0; f < frames; ++f) {
    recording.AddFrame(sims[0].recording.time_s(f));
    std::vector<Eigen::Vector3d> truth;
    truth.reserve(labels.size());
    for (int b = 0; b < kSimBodies; ++b) {
      const Eigen::Vector3d offset_m(kSimBodySpacingM * b, 0.0, 0.0);
      for (int m = 0; m < kSimMarkersPerBody; ++m) {
        const int point = b * kSimMarkersPerBody + m;
        if (sims[b].recording.IsSeen(f, m)) {
          recording.SetPosition(f, point, sims[b].recording.Position(f, m) + offset_m);
        }
        truth.push_back(sims[b].truth[f].marker_world_m[m] + offset_m);
      }
    }
    input->truth_world_m.push_back(std::move(truth));
  }
  input->path = TempPath("sim_" + std::to_string(minutes) + "min.c3d");
  input->temporary = true;
  CHECK(WriteC3d(recording, input->path, C3dWriteOptions(), &input->error)) << input->error;
  input->selection.bodies = "all";
  input->selection_flags = {"--bodies=all"};
  input->frames = frames;
  input->bodies = kSimBodies;
  input->duration_s = duration_s;
  input->ok = true;
  return input;
}

std::unique_ptr<CaptureInput> MakeViconInput() {
  auto input = std::make_unique<CaptureInput>();
  const std::string dir = SharedDataDir();
  input->path = dir + "/Vicon.c3d";
  if (dir.empty() || !std::filesystem::exists(input->path)) {
    input->error = "no real capture: " + input->path + " not found (set MOCAP_SHARED_DATA_DIR)";
    return input;
  }
  Recording recording;
  if (!ReadRecording(input->path, &recording, &input->error)) {
    input->error = input->path + ": " + input->error;
    return input;
  }
  input->selection.body_prefix = "boite";
  input->selection_flags = {"--body_prefix=boite"};
  input->frames = recording.num_frames();
  input->bodies = 1;
  input->duration_s = recording.num_frames() / recording.rate_hz();
  input->ok = true;
  return input;
}

// Built on first use and kept (the simulation is the expensive part of the setup).
const CaptureInput& Capture(int capture) {
  static std::map<int, std::unique_ptr<CaptureInput>> cache;
  std::unique_ptr<CaptureInput>& entry = cache[capture];
  if (!entry) entry = capture == kCaptureVicon ? MakeViconInput() : MakeSimulatedCapture(capture);
  return *entry;
}

std::vector<std::string> ModeFlags(int method) {
  switch (method) {
    case kMethodBatch:
      return {"--mode=batch"};
    case kMethodBatchJerk:
      return {"--mode=batch"};
    case kMethodEkfSmooth:
      return {"--mode=ekf", "--smooth"};
    default:
      return {"--mode=window", "--smooth"};
  }
}

const char* MethodName(int method) {
  switch (method) {
    case kMethodBatch:
      return "batch";
    case kMethodBatchJerk:
      return "batch_jerk";
    case kMethodEkfSmooth:
      return "ekf_smooth";
    default:
      return "window_smooth";
  }
}

// The options mocap_estimator's main makes of
//   --model=constant_velocity_3d (constant_acceleration_3d for method 3) <ModelFlags>
//   <selection> --input=IN --output=OUT.c3d
// (the flags' defaults otherwise: marker noise 1 mm, the window's loss, a tick
// per frame for a gap-filled C3D, --threads = the cores).
TrackingJobOptions JobOptions(const CaptureInput& input, int method, const std::string& output,
                              FILE* log) {
  TrackingJobOptions job;
  EstimatorConfig& config = job.config;
  const bool batch = method == kMethodBatch || method == kMethodBatchJerk;
  config.mode = batch ? "batch" : method == kMethodEkfSmooth ? "ekf" : "window";
  config.rate_hz = 0.0;
  config.spatial = true;
  if (method == kMethodBatchJerk) config.spatial_model = SpatialModelKind::kConstantAcceleration;
  job.smooth = !batch;
  job.model_name = ModelName(config);
  job.input = input.path;
  job.output = output;
  job.selection = input.selection;
  job.threads = DefaultThreadCount();
  job.log = log;
  job.summary = log;
  return job;
}

double ReadProcStatusMiB(const char* field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  const std::string prefix = std::string(field) + ":";
  while (std::getline(status, line)) {
    if (line.compare(0, prefix.size(), prefix) == 0) return std::atof(line.c_str() + prefix.size()) / 1024.0;
  }
  return 0.0;
}

// Spawns argv (argv[0] the program) with stdout and stderr to log_path (null:
// inherited) and waits for it. Returns its exit status (-1 when it did not
// start or exit normally) and its rusage.
int SpawnAndWait(char* const* argv, const char* log_path, struct rusage* usage) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (log_path != nullptr) {
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  }
  pid_t pid = 0;
  const int spawned = posix_spawn(&pid, argv[0], &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  if (::wait4(pid, &status, 0, usage) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// What one run of the tool in a child process took.
struct ChildRun {
  int status = -1;
  double wall_s = 0.0;
  double cpu_s = 0.0;          // user + system
  double max_rss_bytes = 0.0;  // ru_maxrss
};

// Runs the tool with args (argv[0] excluded), stdout and stderr to log_path,
// through a launcher: this executable started again with kMeasureChildFlag
// (MeasureChildMain), which spawns the tool and reports its rusage. The
// launcher is needed because a child's ru_maxrss includes the memory of the
// process that spawned it (Linux carries the parent's high-water mark over
// the exec of a vfork/fork child), and this process holds the simulated
// captures; the launcher is small (its own libraries only, a few MB, less
// than the tool's peak).
ChildRun RunTool(const std::vector<std::string>& args, const std::string& log_path, const std::string& result_path) {
  std::vector<std::string> storage = {"/proc/self/exe", kMeasureChildFlag, result_path, log_path,
                                      MOCAP_ESTIMATOR_PATH};
  storage.insert(storage.end(), args.begin(), args.end());
  char self[4096];
  const ssize_t length = ::readlink("/proc/self/exe", self, sizeof(self) - 1);
  CHECK_GT(length, 0) << "readlink /proc/self/exe";
  storage[0].assign(self, static_cast<size_t>(length));
  std::vector<char*> argv;
  for (std::string& arg : storage) argv.push_back(arg.data());
  argv.push_back(nullptr);
  struct rusage usage {};
  ChildRun run;
  if (SpawnAndWait(argv.data(), nullptr, &usage) != 0) return run;
  std::ifstream result(result_path);
  result >> run.status >> run.wall_s >> run.cpu_s >> run.max_rss_bytes;
  if (!result) run.status = -1;
  return run;
}

// The filled samples of the output C3D against the simulated truth.
void AddFillStatistics(const CaptureInput& input, const std::string& output_path, benchmark::State* state) {
  if (input.truth_world_m.empty()) return;
  Recording in, out;
  std::string error;
  CHECK(ReadRecording(input.path, &in, &error)) << error;
  CHECK(ReadRecording(output_path, &out, &error)) << error;
  double sum_sq_m2 = 0.0;
  int filled = 0;
  for (int f = 0; f < out.num_frames(); ++f) {
    for (int p = 0; p < out.num_markers(); ++p) {
      if (in.IsSeen(f, p) || !out.IsSeen(f, p)) continue;
      sum_sq_m2 += (out.Position(f, p) - input.truth_world_m[f][p]).squaredNorm();
      ++filled;
    }
  }
  state->counters["fill_rms_mm"] = filled > 0 ? 1e3 * std::sqrt(sum_sq_m2 / filled) : 0.0;
  state->counters["filled"] = filled;
}

void BM_BatchSmoothCapture(benchmark::State& state) {
  const int capture = static_cast<int>(state.range(0));
  const int method = static_cast<int>(state.range(1));
  const int process = static_cast<int>(state.range(2));
  const CaptureInput& input = Capture(capture);
  const bool have_tool = std::filesystem::exists(MOCAP_ESTIMATOR_PATH);
  if (!input.ok || (process == kChildProcess && !have_tool)) {
    const std::string error =
        !input.ok ? input.error : std::string("mocap_estimator not found at ") + MOCAP_ESTIMATOR_PATH;
    state.SkipWithError(error.c_str());
    for (auto _ : state) {
    }
    return;
  }
  const std::string tag = std::to_string(capture) + "_" + MethodName(method) + "_" + std::to_string(process);
  const std::string output_path = TempPath("filled_" + tag + ".c3d");
  const std::string log_path = TempPath("log_" + tag + ".txt");
  const std::string result_path = TempPath("rusage_" + tag + ".txt");
  const std::string model =
      method == kMethodBatchJerk ? ConstantAcceleration3dModel::kName : ConstantVelocity3dModel::kName;
  std::vector<std::string> args = {"--model=" + model, "--input=" + input.path, "--output=" + output_path};
  for (const std::string& flag : ModeFlags(method)) args.push_back(flag);
  for (const std::string& flag : input.selection_flags) args.push_back(flag);

  std::string error;
  double read_ms = 0.0;
  if (process == kInProcess) {
    Recording recording;
    const Clock::time_point start = Clock::now();
    CHECK(ReadRecording(input.path, &recording, &error)) << error;
    read_ms = 1e3 * std::chrono::duration<double>(Clock::now() - start).count();
  }
  FILE* log = std::fopen(log_path.c_str(), "w");
  CHECK(log != nullptr) << log_path;
  const double rss_before_mib = ReadProcStatusMiB("VmRSS");
  std::vector<double> run_s, cpu_s;
  ChildRun child;
  double peak_rss_bytes = 0.0;
  double solve_s = 0.0;
  int filled = 0;
  for (auto _ : state) {
    const Clock::time_point start = Clock::now();
    if (process == kInProcess) {
      TrackingJobResult result;
      const int status = RunTrackingJob(JobOptions(input, method, output_path, log), &result, &error);
      CHECK_EQ(status, 0) << error;
      solve_s = 0.0;
      for (const std::vector<Estimate>& estimates : result.estimates) {
        for (const Estimate& e : estimates) solve_s += 1e-6 * e.solve_us;
      }
      filled = result.gap_fill.file.filled;
    } else {
      child = RunTool(args, log_path, result_path);
      CHECK_EQ(child.status, 0) << "mocap_estimator failed (status " << child.status << "), see " << log_path;
      peak_rss_bytes = std::max(peak_rss_bytes, child.max_rss_bytes);
      cpu_s.push_back(child.cpu_s);
    }
    // The child's own wall time (without the launcher's start).
    const double seconds = process == kInProcess ? std::chrono::duration<double>(Clock::now() - start).count()
                                                 : child.wall_s;
    state.SetIterationTime(seconds);
    run_s.push_back(seconds);
  }
  std::fclose(log);
  const double median_s = Percentile(run_s, 0.5);
  state.counters["median_s"] = median_s;
  state.counters["max_s"] = Percentile(run_s, 1.0);
  state.counters["frames_per_s"] = input.frames / median_s;
  state.counters["body_frames_per_s"] = static_cast<double>(input.frames) * input.bodies / median_s;
  state.counters["realtime_factor"] = input.duration_s / median_s;
  if (process == kInProcess) {
    state.counters["peak_rss_mb"] = ReadProcStatusMiB("VmHWM");
    state.counters["rss_growth_mb"] = ReadProcStatusMiB("VmRSS") - rss_before_mib;
    state.counters["read_ms"] = read_ms;
    if (method == kMethodBatch || method == kMethodBatchJerk) state.counters["solve_s"] = solve_s;
    state.counters["filled"] = filled;
  } else {
    state.counters["peak_rss_mb"] = peak_rss_bytes / kMiB;
    state.counters["cpu_s"] = Percentile(cpu_s, 0.5);
  }
  AddFillStatistics(input, output_path, &state);
  state.SetLabel(std::string(capture == kCaptureVicon ? "vicon_boite" : "sim_4x4") + " " + MethodName(method) +
                 (process == kInProcess ? " in-process" : " child"));
  std::filesystem::remove(output_path);
  std::filesystem::remove(log_path);
  std::filesystem::remove(result_path);
}

BENCHMARK(BM_BatchSmoothCapture)
    ->ArgNames({"capture", "method", "process"})
    ->Args({kCaptureVicon, kMethodBatch, kInProcess})
    ->Args({kCaptureVicon, kMethodBatch, kChildProcess})
    ->Args({kCaptureVicon, kMethodEkfSmooth, kChildProcess})
    ->Args({kCaptureVicon, kMethodWindowSmooth, kChildProcess})
    ->Args({kCaptureVicon, kMethodBatchJerk, kChildProcess})
    ->Iterations(5)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// The simulated captures: 1 minute (for the memory at a tenth of the length)
// and 10 minutes, each run once per repetition.
BENCHMARK(BM_BatchSmoothCapture)
    ->ArgNames({"capture", "method", "process"})
    ->Args({1, kMethodBatch, kChildProcess})
    ->Args({1, kMethodBatchJerk, kChildProcess})
    ->Args({10, kMethodBatch, kChildProcess})
    ->Args({10, kMethodEkfSmooth, kChildProcess})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace

int MeasureChildMain(int argc, char** argv) {
  // argv: self kMeasureChildFlag RESULT LOG PROGRAM ARGS...
  if (argc < 5) return 2;
  struct rusage usage {};
  const Clock::time_point start = Clock::now();
  const int status = SpawnAndWait(argv + 4, argv[3], &usage);
  const double wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  const double cpu_s = usage.ru_utime.tv_sec + 1e-6 * usage.ru_utime.tv_usec + usage.ru_stime.tv_sec +
                       1e-6 * usage.ru_stime.tv_usec;
  std::ofstream result(argv[2]);
  // ru_maxrss is in KiB on Linux.
  result << status << " " << wall_s << " " << cpu_s << " " << 1024.0 * static_cast<double>(usage.ru_maxrss)
         << "\n";
  return result ? 0 : 1;
}

}  // namespace bench
}  // namespace mocap
