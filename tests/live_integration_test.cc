// End to end over loopback: mocap_replay plays the bundled recording, with
// faults on, into a live mocap_estimator at 10 Hz, in both modes. Every tick
// must produce an estimate, and the accuracy must stay near the offline run's.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/io/body_definition.h"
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
  // The start line names the mode and, for the window, its solve (the default: 10 active of 20 ticks).
  EXPECT_NE(log.find(mode == "window" ? "mode window (incremental solve: 10 active of 20 ticks), 10 Hz ticks"
                                      : "mode ekf, 10 Hz ticks"),
            std::string::npos)
      << log;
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

// No body file and no capture: the live estimator learns the layout from the
// first frames of the stream (status `calibrating` until then, the progress on
// stderr), then tracks. mocap_replay plays the first 8 s of the bundled
// recording as JSON lines into the estimator's stdin (the wire format keeps
// every double), the unicycle EKF with an update per frame. The same file
// offline with --layout_from=online must give the same layout (both written
// with --save_body_def) and, on the frames both estimated, the same estimates.
TEST(LiveCalibrationTest, NoBodyFileNoCaptureCalibratesOnlineThenTracks) {
  const std::string tag = ::testing::TempDir() + "/livecal_" + std::to_string(::getpid());
  const std::string frames = tag + "_frames.csv";
  ASSERT_EQ(RunShell("head -n " + std::to_string(kFrames + 1) + " " + kData + "/truck_markers.csv > " + frames), 0);
  const std::string flags = " --body_prefix=truck --model=unicycle --mode=ekf --frames=all";
  ASSERT_EQ(RunShell(kTools + "/mocap_estimator --input=" + frames + flags + " --layout_from=online --rate_hz=0" +
                     " --output=" + tag + "_offline.csv --save_body_def=" + tag + "_offline.json > " + tag +
                     "_offline.log 2>&1"),
            0)
      << ReadText(tag + "_offline.log");
  // Live: no --layout_from, no --body_def.
  ASSERT_EQ(RunShell(kTools + "/mocap_replay --input=" + frames + " --output=- 2> " + tag + "_replay.log | " +
                     kTools + "/mocap_estimator --input=-" + flags + " --rate_hz=10 --output=" + tag +
                     "_live.csv --save_body_def=" + tag + "_live.json 2> " + tag + "_live.log"),
            0)
      << ReadText(tag + "_live.log");
  const std::string log = ReadText(tag + "_live.log");
  EXPECT_NE(log.find("calibrating the layout online"), std::string::npos) << log;
  EXPECT_NE(log.find("calibrating body 'truck': "), std::string::npos) << log;
  EXPECT_NE(log.find(" of 50 complete frames"), std::string::npos) << log;
  EXPECT_NE(log.find("body 'truck': layout calibrated from 50 frames at 0.490 s"), std::string::npos) << log;
  EXPECT_NE(log.find("written to " + tag + "_live.json"), std::string::npos) << log;

  // The same layout as offline, up to the text of the numbers.
  mocap::BodyDefinition offline_body, live_body;
  std::string error;
  ASSERT_TRUE(mocap::ReadBodyDefinition(tag + "_offline.json", &offline_body, &error)) << error;
  ASSERT_TRUE(mocap::ReadBodyDefinition(tag + "_live.json", &live_body, &error)) << error;
  EXPECT_EQ(live_body.name, "truck");
  ASSERT_EQ(live_body.labels, offline_body.labels);
  ASSERT_EQ(live_body.labels, (std::vector<std::string>{"truck:M1", "truck:M2", "truck:M3"}));
  for (size_t i = 0; i < live_body.labels.size(); ++i) {
    EXPECT_LT((live_body.markers_body_m[i] - offline_body.markers_body_m[i]).norm(), 1e-9) << live_body.labels[i];
  }

  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> offline, live;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_offline.csv", &labels, &offline, &error)) << error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(tag + "_live.csv", &labels, &live, &error)) << error;
  ASSERT_EQ(labels.size(), 3u);
  // Calibrating first (a few ticks: 50 frames are 0.5 s), then tracking to the end.
  ASSERT_GE(live.size(), 70u);
  size_t first_tracking = 0;
  while (first_tracking < live.size() && live[first_tracking].status == "calibrating") ++first_tracking;
  EXPECT_GE(first_tracking, 1u);
  EXPECT_LE(first_tracking, 15u);
  ASSERT_LT(first_tracking, live.size());
  int tracking = 0;
  for (size_t k = first_tracking; k < live.size(); ++k) tracking += live[k].status == "tracking" ? 1 : 0;
  EXPECT_GE(tracking, static_cast<int>(live.size() - first_tracking) - 2);
  // Offline: one row per frame, the first 49 calibrating.
  ASSERT_EQ(offline.size(), static_cast<size_t>(kFrames));
  EXPECT_EQ(offline[48].status, "calibrating");
  EXPECT_EQ(offline[49].status, "tracking");
  // Every live estimate is the offline one of the same frame (an EKF update
  // per frame in both; only the grouping into ticks differs).
  int compared = 0;
  double worst_m = 0.0, worst_yaw_rad = 0.0;
  for (size_t k = first_tracking; k < live.size(); ++k) {
    if (live[k].status != "tracking") continue;
    const long f = std::lround(live[k].time_s * 100.0);
    ASSERT_TRUE(f >= 0 && f < kFrames) << live[k].time_s;
    ASSERT_NEAR(offline[f].time_s, live[k].time_s, 1e-6);
    worst_m = std::max(worst_m, std::hypot(live[k].x_m - offline[f].x_m, live[k].y_m - offline[f].y_m));
    worst_yaw_rad = std::max(worst_yaw_rad, std::abs(std::remainder(live[k].yaw_rad - offline[f].yaw_rad, 2 * M_PI)));
    ++compared;
  }
  ::testing::Test::RecordProperty("worst_position_difference_m", std::to_string(worst_m));
  EXPECT_GE(compared, 60);
  EXPECT_LT(worst_m, 1e-5);
  EXPECT_LT(worst_yaw_rad, 1e-5);
  // And accurate: the mean error against the truth as offline's.
  const std::vector<TruthRow> truth = ReadTruth(kData + "/truck_truth.csv");
  int offline_tracking = 0, live_tracking = 0;
  const double offline_error_m = MeanPositionError(offline, truth, &offline_tracking);
  const double live_error_m = MeanPositionError(live, truth, &live_tracking);
  EXPECT_LT(live_error_m, offline_error_m + 0.0005) << "offline " << offline_error_m;
}

// What a live calibration cannot serve is refused before listening, naming the way out.
TEST(LiveCalibrationTest, RefusesWhatItCannotCalibrate) {
  const std::string tag = ::testing::TempDir() + "/livecal_refuse_" + std::to_string(::getpid());
  const std::string estimator = kTools + "/mocap_estimator --input=- ";
  // The truck model needs its actuator fit, which needs the layout first.
  EXPECT_EQ(RunShell(estimator + "--body_prefix=truck < /dev/null > " + tag + "_1.log 2>&1"), 2);
  std::string log = ReadText(tag + "_1.log");
  EXPECT_NE(log.find("with no --body_def or --layout_from calibrates the layout online, and the truck model's "
                     "actuator fit needs the layout first; use --model=unicycle"),
            std::string::npos)
      << log;
  // The body must be named: the stream may carry several.
  EXPECT_EQ(RunShell(estimator + "--model=unicycle < /dev/null > " + tag + "_2.log 2>&1"), 2);
  log = ReadText(tag + "_2.log");
  EXPECT_NE(log.find("name its markers with --body_prefix=NAME"), std::string::npos) << log;
  EXPECT_EQ(RunShell(estimator + "--model=unicycle --bodies=all < /dev/null > " + tag + "_3.log 2>&1"), 2);
  log = ReadText(tag + "_3.log");
  EXPECT_NE(log.find("not with --bodies=all"), std::string::npos) << log;
  // A stream that ends before the body appears: an error, not an empty success.
  EXPECT_EQ(RunShell(estimator + "--model=unicycle --body_prefix=truck --output=" + tag +
                     "_never.csv < /dev/null > " + tag + "_4.log 2>&1"),
            1);
  log = ReadText(tag + "_4.log");
  EXPECT_NE(log.find("never named the markers of body 'truck'"), std::string::npos) << log;
}

}  // namespace
