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

class LiveIntegrationTest : public ::testing::TestWithParam<std::string> {};

TEST_P(LiveIntegrationTest, ReplayWithFaultsIntoTheLiveEstimator) {
  const std::string mode = GetParam();
  const std::string dir = ::testing::TempDir();
  const std::string tag = dir + "/live_" + mode + "_" + std::to_string(::getpid());
  const int port = 20000 + (::getpid() * 2 + (mode == "ekf" ? 0 : 1)) % 20000;
  const std::string body_flags = " --layout_from=" + kData + "/truck_markers.csv --actuator_from=" +
                                 kData + "/truck_calibration_markers.csv --mode=" + mode;

  // Offline on the same frames (the first kFrames frames) for the reference
  // accuracy, with a budget that the machine's load cannot exhaust.
  const std::string offline_input = tag + "_frames.csv";
  ASSERT_EQ(RunShell("head -n " + std::to_string(kFrames + 1) + " " + kData + "/truck_markers.csv > " +
                offline_input),
            0);
  ASSERT_EQ(RunShell(kTools + "/mocap_estimator --input=" + offline_input + body_flags +
                " --max_solve_ms=1000 --output=" + tag + "_offline.csv > /dev/null 2>&1"),
            0);

  // Live: the estimator listens, the replay sends at the capture rate.
  const std::string estimator = kTools + "/mocap_estimator --input=udp://127.0.0.1:" +
                                std::to_string(port) + body_flags + " --rate_hz=10 --output=" +
                                tag + "_live.csv";
  ASSERT_EQ(RunShell(estimator + " > " + tag + "_estimator.log 2>&1 & echo $! > " + tag + ".pid"), 0);
  // Wait until it listens (it prints "live from" once its socket is bound).
  for (int i = 0; i < 300 && RunShell("grep -q 'live from' " + tag + "_estimator.log") != 0; ++i) {
    ::usleep(100 * 1000);
  }
  ASSERT_EQ(RunShell("grep -q 'live from' " + tag + "_estimator.log"), 0) << "estimator not listening";
  const int replay = RunShell(kTools + "/mocap_replay --input=" + kData +
                         "/truck_markers.csv --output=udp://127.0.0.1:" + std::to_string(port) +
                         " --max_frames=" + std::to_string(kFrames) +
                         " --drop=0.2 --reorder --duplicate --garbage --jitter_ms=3 --seed=7"
                         " > " + tag + "_replay.log 2>&1");
  ::usleep(300 * 1000);
  // SIGTERM: the estimator flushes its output, prints the statistics and exits 0.
  ASSERT_EQ(RunShell("kill -TERM $(cat " + tag + ".pid)"), 0);
  for (int i = 0; i < 50 && RunShell("kill -0 $(cat " + tag + ".pid) 2>/dev/null") == 0; ++i) {
    ::usleep(100 * 1000);
  }
  EXPECT_EQ(replay, 0);
  EXPECT_NE(RunShell("kill -0 $(cat " + tag + ".pid) 2>/dev/null"), 0) << "estimator did not exit";

  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> offline, live;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_offline.csv", &labels, &offline, &error)) << error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_live.csv", &labels, &live, &error)) << error;

  // One estimate per wall-clock tick: the run lasts about 8.8 s, so 80 to 110 rows
  // (a loaded machine may stretch it; skipped tick slots are counted, not written).
  EXPECT_GE(live.size(), 80u);
  EXPECT_LE(live.size(), 130u);
  std::ifstream log(tag + "_estimator.log");
  const std::string log_text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(log_text.find("malformed"), std::string::npos) << log_text;

  const std::vector<TruthRow> truth = ReadTruth(kData + "/truck_truth.csv");
  int offline_tracking = 0, live_tracking = 0;
  const double offline_error_m = MeanPositionError(offline, truth, &offline_tracking);
  const double live_error_m = MeanPositionError(live, truth, &live_tracking);
  RecordProperty("offline_mean_error_mm", std::to_string(1000.0 * offline_error_m));
  RecordProperty("live_mean_error_mm", std::to_string(1000.0 * live_error_m));
  EXPECT_GE(offline_tracking, 75);
  // Most ticks track; with 20% loss a tick of 10 frames almost always has one.
  EXPECT_GE(live_tracking, 60) << log_text;
  // Accuracy within 1 mm of the offline run (offline is about 0.8 mm).
  EXPECT_LT(live_error_m, offline_error_m + 0.001) << "offline " << offline_error_m;
  EXPECT_LT(offline_error_m, 0.0015);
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
  const std::string dir = ::testing::TempDir();
  const std::string tag = dir + "/natnet_" + mode + "_" + std::to_string(::getpid());
  const int port = 40000 + (::getpid() * 2 + (mode == "ekf" ? 0 : 1)) % 20000;
  const std::string body_flags =
      " --layout_from=" + kData + "/truck_markers.csv --model=unicycle --mode=" + mode;
  const std::string offline_input = tag + "_frames.csv";
  ASSERT_EQ(RunShell("head -n " + std::to_string(kFrames + 1) + " " + kData + "/truck_markers.csv > " +
                offline_input),
            0);
  ASSERT_EQ(RunShell(kTools + "/mocap_estimator --input=" + offline_input + body_flags +
                " --max_solve_ms=1000 --output=" + tag + "_offline.csv > /dev/null 2>&1"),
            0);
  const std::string url = "natnet://127.0.0.1:" + std::to_string(port);
  ASSERT_EQ(RunShell(kTools + "/mocap_estimator --input=" + url + body_flags +
                " --rate_hz=10 --output=" + tag + "_live.csv > " + tag +
                "_estimator.log 2>&1 & echo $! > " + tag + ".pid"),
            0);
  for (int i = 0; i < 300 && RunShell("grep -q 'live from' " + tag + "_estimator.log") != 0; ++i) {
    ::usleep(100 * 1000);
  }
  ASSERT_EQ(RunShell("grep -q 'live from' " + tag + "_estimator.log"), 0) << "estimator not started";
  const int replay = RunShell(kTools + "/mocap_replay --input=" + kData +
                         "/truck_markers.csv --output=" + url + " --max_frames=" +
                         std::to_string(kFrames) +
                         " --drop=0.2 --reorder --duplicate --garbage --jitter_ms=3 --seed=7"
                         " --wait_for_client_s=20 > " + tag + "_replay.log 2>&1");
  ::usleep(300 * 1000);
  ASSERT_EQ(RunShell("kill -TERM $(cat " + tag + ".pid)"), 0);
  for (int i = 0; i < 50 && RunShell("kill -0 $(cat " + tag + ".pid) 2>/dev/null") == 0; ++i) {
    ::usleep(100 * 1000);
  }
  std::ifstream replay_log(tag + "_replay.log");
  const std::string replay_text((std::istreambuf_iterator<char>(replay_log)),
                                std::istreambuf_iterator<char>());
  EXPECT_EQ(replay, 0) << replay_text;
  EXPECT_NE(RunShell("kill -0 $(cat " + tag + ".pid) 2>/dev/null"), 0) << "estimator did not exit";

  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> offline, live;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_offline.csv", &labels, &offline, &error)) << error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_live.csv", &labels, &live, &error)) << error;
  EXPECT_GE(live.size(), 80u);
  EXPECT_LE(live.size(), 130u);
  std::ifstream log(tag + "_estimator.log");
  const std::string log_text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  // The handshake, and the malformed packets counted by kind in the exit statistics.
  EXPECT_NE(log_text.find("server 'mocap_replay', NatNet 3.1.0.0"), std::string::npos) << log_text;
  EXPECT_NE(log_text.find("1 marker sets: truck (3)"), std::string::npos) << log_text;
  EXPECT_NE(log_text.find("protocol faults: truncated"), std::string::npos) << log_text;
  EXPECT_NE(log_text.find("unknown_message"), std::string::npos) << log_text;

  const std::vector<TruthRow> truth = ReadTruth(kData + "/truck_truth.csv");
  int offline_tracking = 0, live_tracking = 0;
  const double offline_error_m = MeanPositionError(offline, truth, &offline_tracking);
  const double live_error_m = MeanPositionError(live, truth, &live_tracking);
  RecordProperty("offline_mean_error_mm", std::to_string(1000.0 * offline_error_m));
  RecordProperty("live_mean_error_mm", std::to_string(1000.0 * live_error_m));
  EXPECT_GE(offline_tracking, 75);
  EXPECT_GE(live_tracking, 60) << log_text;
  EXPECT_LT(live_error_m, offline_error_m + 0.001) << "offline " << offline_error_m;
}

INSTANTIATE_TEST_SUITE_P(BothModes, NatNetLiveIntegrationTest, ::testing::Values("ekf", "window"));

}  // namespace
