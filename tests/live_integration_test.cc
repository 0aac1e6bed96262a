// End to end over loopback: mocap_replay plays the bundled recording, with
// faults on, into a live mocap_estimator at 10 Hz, in both modes. Every tick
// must produce an estimate, and the accuracy must stay near the offline run's.
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/io/estimate_csv.h"

namespace {

const std::string kTools = MOCAP_TOOLS_DIR;
const std::string kData = std::string(MOCAP_SOURCE_DIR) + "/data";
// 8 s of the recording: 80 ticks at 10 Hz; occlusion case 5 hides M1 from 10 s,
// so the first 8 s are all markers seen apart from the injected faults.
constexpr int kFrames = 800;

int RunShell(const std::string& command) {
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

struct TruthRow {
  double time_s, x_m, y_m;
};

std::vector<TruthRow> ReadTruth(const std::string& path) {
  std::vector<TruthRow> rows;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header time_s,x_m,y_m,...
  while (std::getline(in, line)) {
    std::istringstream cells(line);
    TruthRow row{};
    char comma = 0;
    cells >> row.time_s >> comma >> row.x_m >> comma >> row.y_m;
    rows.push_back(row);
  }
  return rows;
}

// Mean position error (m) of the rows with markers in use (tracking, or an
// overrun tick's prediction) against the truth (nearest frame).
double MeanPositionError(const std::vector<mocap::EstimateCsvRow>& rows,
                         const std::vector<TruthRow>& truth, int* tracking) {
  double sum = 0.0;
  *tracking = 0;
  for (const mocap::EstimateCsvRow& row : rows) {
    if (row.status != "tracking" && row.status != "overrun") continue;
    const long f = std::lround(row.time_s * 100.0);
    if (f < 0 || f >= static_cast<long>(truth.size())) continue;
    sum += std::hypot(row.x_m - truth[f].x_m, row.y_m - truth[f].y_m);
    ++*tracking;
  }
  return *tracking > 0 ? sum / *tracking : NAN;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// One run: the estimator offline on the first kFrames frames (the reference
// accuracy, with a budget that the machine's load cannot exhaust), then live on
// `input`, fed by mocap_replay to `replay_output` with faults; SIGTERM when the
// replay is done.
struct LiveRun {
  int replay_status = -1;
  bool estimator_exited = false;
  std::string estimator_log, replay_log;
  std::vector<mocap::EstimateCsvRow> offline, live;
};

void RunOfflineAndLive(const std::string& tag, const std::string& body_flags,
                       const std::string& input, const std::string& replay_output,
                       const std::string& replay_flags, LiveRun* run) {
  const std::string offline_input = tag + "_frames.csv";
  ASSERT_EQ(RunShell("head -n " + std::to_string(kFrames + 1) + " " + kData + "/truck_markers.csv > " +
                offline_input),
            0);
  ASSERT_EQ(RunShell(kTools + "/mocap_estimator --input=" + offline_input + body_flags +
                " --max_solve_ms=1000 --output=" + tag + "_offline.csv > /dev/null 2>&1"),
            0);
  // Live: the estimator listens (or connects), the replay sends at the capture rate.
  const std::string estimator = kTools + "/mocap_estimator --input=" + input + body_flags +
                                " --rate_hz=10 --output=" + tag + "_live.csv";
  ASSERT_EQ(RunShell(estimator + " > " + tag + "_estimator.log 2>&1 & echo $! > " + tag + ".pid"), 0);
  // Wait until it runs (it prints "live from" once its socket is open).
  for (int i = 0; i < 300 && RunShell("grep -q 'live from' " + tag + "_estimator.log") != 0; ++i) {
    ::usleep(100 * 1000);
  }
  ASSERT_EQ(RunShell("grep -q 'live from' " + tag + "_estimator.log"), 0) << "estimator not listening";
  run->replay_status = RunShell(kTools + "/mocap_replay --input=" + kData +
                                "/truck_markers.csv --output=" + replay_output + " --max_frames=" +
                                std::to_string(kFrames) + replay_flags + " > " + tag +
                                "_replay.log 2>&1");
  ::usleep(300 * 1000);
  // SIGTERM: the estimator flushes its output, prints the statistics and exits 0.
  ASSERT_EQ(RunShell("kill -TERM $(cat " + tag + ".pid)"), 0);
  for (int i = 0; i < 50 && RunShell("kill -0 $(cat " + tag + ".pid) 2>/dev/null") == 0; ++i) {
    ::usleep(100 * 1000);
  }
  run->estimator_exited = RunShell("kill -0 $(cat " + tag + ".pid) 2>/dev/null") != 0;
  run->estimator_log = ReadText(tag + "_estimator.log");
  run->replay_log = ReadText(tag + "_replay.log");
  std::vector<std::string> labels;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_offline.csv", &labels, &run->offline, &error)) << error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_live.csv", &labels, &run->live, &error)) << error;
}

// One estimate per wall-clock tick (the run lasts about 8.8 s, so 80 to 110 rows;
// a loaded machine may stretch it; skipped tick slots are counted, not written),
// most ticks tracking (with 20% loss a tick of 10 frames almost always has one),
// and the accuracy within 1 mm of the offline run's.
void ExpectLiveTracksLikeOffline(const LiveRun& run, const std::string& test_name) {
  EXPECT_EQ(run.replay_status, 0) << run.replay_log;
  EXPECT_TRUE(run.estimator_exited) << "estimator did not exit";
  EXPECT_GE(run.live.size(), 80u);
  EXPECT_LE(run.live.size(), 130u);
  const std::vector<TruthRow> truth = ReadTruth(kData + "/truck_truth.csv");
  int offline_tracking = 0, live_tracking = 0;
  const double offline_error_m = MeanPositionError(run.offline, truth, &offline_tracking);
  const double live_error_m = MeanPositionError(run.live, truth, &live_tracking);
  ::testing::Test::RecordProperty("offline_mean_error_mm", std::to_string(1000.0 * offline_error_m));
  ::testing::Test::RecordProperty("live_mean_error_mm", std::to_string(1000.0 * live_error_m));
  EXPECT_GE(offline_tracking, 75) << test_name;
  EXPECT_GE(live_tracking, 60) << run.estimator_log;
  EXPECT_LT(live_error_m, offline_error_m + 0.001) << "offline " << offline_error_m;
  EXPECT_LT(offline_error_m, 0.0015);
}

const char kFaultFlags[] = " --drop=0.2 --reorder --duplicate --garbage --jitter_ms=3 --seed=7";

class LiveIntegrationTest : public ::testing::TestWithParam<std::string> {};

TEST_P(LiveIntegrationTest, ReplayWithFaultsIntoTheLiveEstimator) {
  const std::string mode = GetParam();
  const std::string tag = ::testing::TempDir() + "/live_" + mode + "_" + std::to_string(::getpid());
  const int port = 20000 + (::getpid() * 2 + (mode == "ekf" ? 0 : 1)) % 20000;
  const std::string url = "udp://127.0.0.1:" + std::to_string(port);
  const std::string body_flags = " --layout_from=" + kData + "/truck_markers.csv --actuator_from=" +
                                 kData + "/truck_calibration_markers.csv --mode=" + mode;
  LiveRun run;
  ASSERT_NO_FATAL_FAILURE(RunOfflineAndLive(tag, body_flags, url, url, kFaultFlags, &run));
  EXPECT_NE(run.estimator_log.find("malformed"), std::string::npos) << run.estimator_log;
  ExpectLiveTracksLikeOffline(run, "udp");
}

INSTANTIATE_TEST_SUITE_P(BothModes, LiveIntegrationTest, ::testing::Values("ekf", "window"));

// The same over NatNet: mocap_replay serves the recording as an OptiTrack
// NatNet 3.1 server (marker set "truck" with M1, M2, M3) with faults on (loss,
// reordering, duplicates, jitter and malformed packets), the live estimator
// connects to it. NatNet carries no vehicle controls, so the model is the
// control-free unicycle. The estimates must track and stay as accurate as the
// offline run on the CSV; every protocol fault is counted, none is fatal.
// (Equality with the CSV estimates up to float32, on the same ticks, is
// NatNetEstimatesTest in tests/natnet_source_test.cc.)
class NatNetLiveIntegrationTest : public ::testing::TestWithParam<std::string> {};

TEST_P(NatNetLiveIntegrationTest, ReplayServesNatNetWithFaultsIntoTheLiveEstimator) {
  const std::string mode = GetParam();
  const std::string tag = ::testing::TempDir() + "/natnet_" + mode + "_" + std::to_string(::getpid());
  const int port = 40000 + (::getpid() * 2 + (mode == "ekf" ? 0 : 1)) % 20000;
  const std::string url = "natnet://127.0.0.1:" + std::to_string(port);
  const std::string body_flags =
      " --layout_from=" + kData + "/truck_markers.csv --model=unicycle --mode=" + mode;
  LiveRun run;
  ASSERT_NO_FATAL_FAILURE(RunOfflineAndLive(tag, body_flags, url, url,
                                            std::string(kFaultFlags) + " --wait_for_client_s=20",
                                            &run));
  // The handshake, and the malformed packets counted by kind in the exit statistics.
  const std::string& log = run.estimator_log;
  EXPECT_NE(log.find("server 'mocap_replay', NatNet 3.1.0.0"), std::string::npos) << log;
  EXPECT_NE(log.find("1 marker sets: truck (3)"), std::string::npos) << log;
  EXPECT_NE(log.find("protocol faults: truncated"), std::string::npos) << log;
  EXPECT_NE(log.find("unknown_message"), std::string::npos) << log;
  ExpectLiveTracksLikeOffline(run, "natnet");
}

INSTANTIATE_TEST_SUITE_P(BothModes, NatNetLiveIntegrationTest, ::testing::Values("ekf", "window"));

// The same over the Qualisys RT protocol: mocap_replay serves the recording as
// a QTM RT server (TCP, the labels truck:M1 ... as QTM labels, millimetres in
// float32) with faults on (loss, reordering, duplicates, jitter and malformed
// packets), the live estimator connects to it, negotiates the version, reads
// the labels and streams 3D. The estimates must track and stay as accurate as
// the offline run on the CSV; every protocol fault is counted, none is fatal.
// (Equality with the CSV estimates up to float32, on the same ticks, is
// QtmEstimatesTest in tests/qtm_source_test.cc.)
class QtmLiveIntegrationTest : public ::testing::TestWithParam<std::string> {};

TEST_P(QtmLiveIntegrationTest, ReplayServesQtmWithFaultsIntoTheLiveEstimator) {
  const std::string mode = GetParam();
  const std::string tag = ::testing::TempDir() + "/qtm_" + mode + "_" + std::to_string(::getpid());
  const int port = 20000 + (::getpid() * 2 + (mode == "ekf" ? 0 : 1)) % 12000;  // TCP, below the ephemeral ports
  const std::string url = "qtm://127.0.0.1:" + std::to_string(port);
  const std::string body_flags =
      " --layout_from=" + kData + "/truck_markers.csv --model=unicycle --mode=" + mode;
  LiveRun run;
  ASSERT_NO_FATAL_FAILURE(RunOfflineAndLive(tag, body_flags, url, url,
                                            std::string(kFaultFlags) + " --wait_for_client_s=20",
                                            &run));
  const std::string& log = run.estimator_log;
  EXPECT_NE(log.find("RT protocol 1.24, 3 labelled markers: truck:M1 truck:M2 truck:M3"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("protocol faults: "), std::string::npos) << log;
  EXPECT_NE(log.find("truncated"), std::string::npos) << log;
  EXPECT_NE(log.find("unknown_message"), std::string::npos) << log;
  ExpectLiveTracksLikeOffline(run, "qtm");
}

INSTANTIATE_TEST_SUITE_P(BothModes, QtmLiveIntegrationTest, ::testing::Values("ekf", "window"));

}  // namespace
