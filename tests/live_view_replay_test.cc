// The live view during a replay of a capture file (RunTrackingJob with
// --serve on a free port and --speed), read with httplib's client: the page,
// the statistics so far, one estimate per tick and body on the event stream,
// and a browser that never reads, which loses messages but delays no tick.
#include <unistd.h>

#include <atomic>
#include <regex>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "mocap/app/tracking_job.h"
#include "mocap/io/marker_csv.h"
#include "mocap/io/wire_format.h"
#include "process_test_util.h"
#include "sse_test_util.h"
#include "tmpfile_test_util.h"
#include "two_body_capture.h"

namespace mocap {
namespace {

using testing_util::SseReader;
using testing_util::StalledClient;
using testing_util::WaitFor;

const std::string kData = std::string(MOCAP_SOURCE_DIR) + "/data";
const std::string kTools = MOCAP_TOOLS_DIR;

using testing_util::ReadBack;

// GET /stats every 50 ms on a thread of its own while the job runs.
class StatsPoller {
 public:
  explicit StatsPoller(int port)
      : thread_([this, port] {
          httplib::Client client("127.0.0.1", port);
          while (!stop_) {
            const httplib::Result result = client.Get("/stats");
            if (result && result->status == 200) {
              std::lock_guard<std::mutex> lock(mutex_);
              snapshots_.push_back(nlohmann::json::parse(result->body));
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
          }
        }) {}
  ~StatsPoller() { Stop(); }
  void Stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::vector<nlohmann::json> snapshots() {
    std::lock_guard<std::mutex> lock(mutex_);
    return snapshots_;
  }

 private:
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  std::vector<nlohmann::json> snapshots_;
  std::thread thread_;
};

class LiveViewReplayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    log_ = std::tmpfile();
    summary_ = std::tmpfile();
    ASSERT_TRUE(log_ != nullptr && summary_ != nullptr);
  }
  void TearDown() override {
    std::fclose(log_);
    std::fclose(summary_);
  }
  TrackingJobOptions ServedOptions(const std::string& input) const {
    TrackingJobOptions options;
    options.input = input;
    options.config.mode = "ekf";
    options.serve = true;
    options.view.host = "127.0.0.1";
    options.view.port = 0;  // a free port: the test learns it in on_serving
    options.log = log_;
    options.summary = summary_;
    return options;
  }
  FILE* log_ = nullptr;
  FILE* summary_ = nullptr;
};

// Two spatial bodies, 6 s at 10 Hz ticks (61 ticks) replayed at 3x: 2 s.
TEST_F(LiveViewReplayTest, EndpointsDuringAReplayOfTwoBodies) {
  const std::string input = ::testing::TempDir() + "/live_view_replay_" + std::to_string(::getpid()) + ".csv";
  std::string error;
  ASSERT_TRUE(WriteMarkerCsv(testing_util::MakeTwoBodyCapture().recording, input, &error)) << error;
  TrackingJobOptions options = ServedOptions(input);
  options.model_name = "constant_velocity_3d";
  options.config.spatial = true;
  options.config.rate_hz = 10.0;
  options.config.marker_noise_stddev_m = testing_util::kNoiseStddevM;
  options.selection.body_prefix = "A,B";
  options.speed = 3.0;
  std::unique_ptr<SseReader> events;
  std::unique_ptr<StatsPoller> poller;
  int port = 0;
  std::string page;
  // Before the first tick: the page, and a stream that sees every tick.
  options.on_serving = [&](const LiveViewServer& server) {
    port = server.port();
    httplib::Client client("127.0.0.1", port);
    const httplib::Result result = client.Get("/");
    if (result) page = result->body;
    events = std::make_unique<SseReader>(port);
    EXPECT_TRUE(WaitFor([&] { return server.counters().clients.size() == 1; }, 10.0));
    poller = std::make_unique<StatsPoller>(port);
  };
  TrackingJobResult result;
  ASSERT_EQ(RunTrackingJob(options, &result, &error), 0) << error;
  poller->Stop();
  events->Join();
  std::remove(input.c_str());

  EXPECT_NE(ReadBack(log_).find("live view on http://127.0.0.1:" + std::to_string(port) + "/"), std::string::npos);
  EXPECT_NE(page.find("id=\"tick-count\""), std::string::npos);
  ASSERT_EQ(result.bodies.size(), 2u);
  const size_t num_ticks = result.estimates[0].size();
  ASSERT_EQ(num_ticks, 61u);

  // One estimate per tick and body, in tick order, body after body; the live
  // JSON of the wire format, with the values of the job's own estimates.
  EXPECT_EQ(events->status(), 200);
  const std::vector<std::string> estimates = events->Data("");
  ASSERT_EQ(estimates.size(), 2 * num_ticks);
  for (size_t i = 0; i < estimates.size(); ++i) {
    const size_t tick = i / 2, body = i % 2;
    Estimate estimate;
    EstimateWireContext context;
    ASSERT_TRUE(ParseWireEstimate(estimates[i], &estimate, &context, &error)) << error << ": " << estimates[i];
    EXPECT_EQ(context.tick, static_cast<int64_t>(tick));
    EXPECT_EQ(context.body, body == 0 ? "A" : "B");
    EXPECT_EQ(context.mode, "ekf");
    EXPECT_EQ(context.labels.size(), 4u);
    const Estimate& expected = result.estimates[body][tick];
    EXPECT_EQ(estimate.time_s, expected.time_s);
    EXPECT_EQ(estimate.status, expected.status);
    if (expected.status != EstimateStatus::kUninitialized) {
      EXPECT_NEAR((estimate.position_world_m - expected.position_world_m).norm(), 0.0, 1e-12) << i;
    }
  }
  EXPECT_EQ(events->Data("end").size(), 1u);
  const std::vector<std::string> stats_events = events->Data("stats");
  ASSERT_FALSE(stats_events.empty());
  const nlohmann::json last = nlohmann::json::parse(stats_events.back());
  EXPECT_EQ(last["ticks"], num_ticks);
  EXPECT_EQ(last["serve"]["messages_dropped"], 0);

  // GET /stats during the replay: the fields of the exit summary, so far.
  const std::vector<nlohmann::json> snapshots = poller->snapshots();
  ASSERT_FALSE(snapshots.empty());
  bool saw_mid_run = false;
  for (nlohmann::json stats : snapshots) {  // a copy: a missing key reads as null
    ASSERT_EQ(stats["run"], "file") << stats.dump();
    ASSERT_TRUE(stats.contains("ticks") && stats.contains("serve")) << stats.dump();
    const int64_t ticks = stats["ticks"];
    saw_mid_run = saw_mid_run || (ticks > 0 && ticks < static_cast<int64_t>(num_ticks));
    EXPECT_EQ(stats["ticks_total"], num_ticks);
    EXPECT_EQ(stats["frames"]["received"], stats["frames"]["used"]);
    EXPECT_EQ(stats["speed"], 3.0);
    for (const char* field : {"received", "used", "late", "duplicate", "malformed"}) {
      EXPECT_TRUE(stats["frames"][field].is_number_integer()) << field;
    }
    EXPECT_EQ(stats["frames"]["late"], 0);
    ASSERT_EQ(stats["bodies"].size(), 2u);
    EXPECT_EQ(stats["bodies"][0]["name"], "A");
    EXPECT_EQ(stats["bodies"][0]["ticks"], ticks);
    EXPECT_EQ(stats["bodies"][1]["ticks_by_predicted"].size(), 5u);  // 0..4 markers predicted
    EXPECT_TRUE(stats["bodies"][1]["solve_us"]["p99"].is_number());
    // The stream, open until the run's end (it closes after `end`).
    if (ticks < static_cast<int64_t>(num_ticks)) {
      EXPECT_EQ(stats["serve"]["clients"].size(), 1u);
    }
  }
  EXPECT_TRUE(saw_mid_run) << "no GET /stats answer fell inside the replay";
  // The replay took its time (61 ticks at 30 Hz) and said so in the summary.
  EXPECT_NE(ReadBack(summary_).find("replayed at 3x the capture rate in"), std::string::npos);
}

// The first 20 s of the bundled truck at a tick per frame (2001 ticks)
// replayed at 10x: 2 s, 1000 estimates a second. One browser reads the
// stream, one never reads.
TEST_F(LiveViewReplayTest, ABrowserThatNeverReadsLosesMessagesAndDelaysNoTick) {
  const std::string input = ::testing::TempDir() + "/live_view_truck_" + std::to_string(::getpid()) + ".csv";
  ASSERT_EQ(std::system(("head -n 2002 " + kData + "/truck_markers.csv > " + input).c_str()), 0);
  TrackingJobOptions options = ServedOptions(input);
  options.model_name = "unicycle";
  options.config.model.kind = ProcessModelKind::kUnicycle;
  options.config.rate_hz = 0.0;
  options.speed = 10.0;
  options.view.queue_messages = 64;
  // The stalled browser stays connected through the run; a tick that waited
  // for it would wait this long.
  options.view.write_timeout_s = 10.0;
  std::unique_ptr<StalledClient> stalled;
  std::unique_ptr<SseReader> reader;
  std::atomic<bool> connected{false};  // both clients made (the pointers are set)
  options.on_serving = [&](const LiveViewServer& server) {
    stalled = std::make_unique<StalledClient>(server.port());
    reader = std::make_unique<SseReader>(server.port());
    EXPECT_TRUE(WaitFor([&] { return server.counters().clients.size() == 2; }, 10.0));
    connected = true;
  };
  std::string error;
  TrackingJobResult result;
  const auto start = std::chrono::steady_clock::now();
  // A stalled client makes the job's end wait for its write timeout: the
  // client goes away (closes its socket) once the last tick is published.
  std::thread closer([&] {
    if (WaitFor([&] { return connected.load(); }, 60.0)) {
      WaitFor([&] { return !reader->Data("end").empty(); }, 60.0);
    }
    stalled.reset();
  });
  ASSERT_EQ(RunTrackingJob(options, &result, &error), 0) << error;
  const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  closer.join();
  reader->Join();
  ASSERT_EQ(result.estimates.size(), 1u);
  const size_t num_ticks = result.estimates[0].size();
  std::remove(input.c_str());
  ASSERT_EQ(num_ticks, 2001u);

  // The last statistics event lists both browsers' counters after the last tick.
  const std::vector<std::string> stats_events = reader->Data("stats");
  ASSERT_FALSE(stats_events.empty());
  const nlohmann::json serve = nlohmann::json::parse(stats_events.back())["serve"];
  ASSERT_EQ(serve["clients"].size(), 2u) << serve.dump();
  EXPECT_GT(serve["messages_dropped"].get<int64_t>(), 0);
  int64_t reader_dropped = -1;
  for (const nlohmann::json& client : serve["clients"]) {
    if (client["sent"].get<int64_t>() > 100) {
      reader_dropped = client["dropped"];
    } else {
      // The stalled one: its socket took some messages, then its queue
      // filled and lost the oldest ones.
      EXPECT_GT(client["dropped"].get<int64_t>(), 0) << client.dump();
      EXPECT_LE(client["queued"].get<int64_t>(), 2 * options.view.queue_messages) << client.dump();
      EXPECT_LT(client["sent"].get<int64_t>(), static_cast<int64_t>(num_ticks)) << client.dump();
    }
  }
  ASSERT_GE(reader_dropped, 0) << serve.dump();
  // The reader got every estimate its queue did not drop (none, unless the
  // machine starved it for half a second).
  const size_t received = reader->Data("").size();
  EXPECT_LE(received, num_ticks);
  EXPECT_GE(received + static_cast<size_t>(reader_dropped), num_ticks);
  // No tick waited for the stalled browser: one that did would have waited
  // its write timeout (10 s). The ticks kept near the replay clock (a slow
  // build, under a sanitizer, falls behind by its own work alone: seconds).
  EXPECT_LT(elapsed_s, 2.0 + options.view.write_timeout_s / 2);
  const std::string summary = ReadBack(summary_);
  const size_t at = summary.find("at most ");
  ASSERT_NE(at, std::string::npos) << summary;
  EXPECT_LT(std::strtod(summary.c_str() + at + 8, nullptr), 1e3 * options.view.write_timeout_s / 2) << summary;
}

// A live run (UDP input) served as it ticks: mocap_replay sends 3 s of the
// truck, with duplicates and malformed messages, into mocap_estimator at 10 Hz
// ticks; /stats has the live statistics and the stream one estimate per tick.
TEST(LiveViewLiveTest, ALiveRunIsServedAsItTicks) {
  const std::string dir = ::testing::TempDir() + "/live_view_live_" + std::to_string(::getpid());
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  const int udp_port = 20000 + (::getpid() * 2 + 1) % 20000;
  const std::string udp = "udp://127.0.0.1:" + std::to_string(udp_port);
  const std::string estimator_log = dir + "/estimator.log";
  const pid_t estimator =
      testing_util::Spawn({kTools + "/mocap_estimator", "--input=" + udp, "--layout_from=" + kData + "/truck_markers.csv",
                           "--model=unicycle", "--mode=ekf", "--serve=127.0.0.1:0"},
                          estimator_log);
  ASSERT_GT(estimator, 0);
  int port = 0;
  const bool serving = WaitFor([&] {
    std::smatch match;
    const std::string log = testing_util::ReadFile(estimator_log);
    if (!std::regex_search(log, match, std::regex("live view on http://127\\.0\\.0\\.1:([0-9]+)/"))) return false;
    port = std::stoi(match[1]);
    return true;
  }, 30.0);
  if (!serving) testing_util::EndProcessGroup(estimator, 5.0);
  ASSERT_TRUE(serving) << testing_util::ReadFile(estimator_log);
  SseReader events(port);
  ASSERT_TRUE(WaitFor([&] { return !events.Data("").empty(); }, 10.0));
  const pid_t replay = testing_util::Spawn({kTools + "/mocap_replay", "--input=" + kData + "/truck_markers.csv",
                                            "--output=" + udp, "--max_frames=300", "--duplicate", "--garbage"},
                                           dir + "/replay.log");
  const int replay_status = testing_util::WaitForExit(replay, 30.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the last frames' tick
  httplib::Client client("127.0.0.1", port);
  const httplib::Result response = client.Get("/stats");
  testing_util::EndProcessGroup(estimator, 10.0);  // SIGTERM: the run ends, the streams close
  events.Join();
  EXPECT_EQ(replay_status, 0) << testing_util::ReadFile(dir + "/replay.log");
  ASSERT_TRUE(response);
  nlohmann::json stats = nlohmann::json::parse(response->body);
  EXPECT_EQ(stats["run"], "live");
  EXPECT_GT(stats["ticks"].get<int64_t>(), 0);
  EXPECT_EQ(stats["period_s"], 0.1);
  EXPECT_GT(stats["frames"]["received"].get<int64_t>(), 250) << stats.dump();
  EXPECT_GT(stats["frames"]["duplicate"].get<int64_t>(), 0) << stats.dump();
  EXPECT_GT(stats["frames"]["malformed"].get<int64_t>(), 0) << stats.dump();
  EXPECT_GT(stats["ticks_by_status"]["tracking"].get<int64_t>(), 0) << stats.dump();
  EXPECT_EQ(stats["serve"]["clients"].size(), 1u);
  // Every tick since the stream opened, in order, then the end.
  const std::vector<std::string> estimates = events.Data("");
  ASSERT_GT(estimates.size(), 20u);
  int64_t previous_tick = -1;
  for (const std::string& text : estimates) {
    Estimate estimate;
    EstimateWireContext context;
    std::string error;
    ASSERT_TRUE(ParseWireEstimate(text, &estimate, &context, &error)) << error;
    EXPECT_EQ(context.body, "truck");
    if (previous_tick >= 0) {
      EXPECT_EQ(context.tick, previous_tick + 1);
    }
    previous_tick = context.tick;
  }
  EXPECT_EQ(events.Data("end").size(), 1u);
  EXPECT_NE(testing_util::ReadFile(estimator_log).find("live statistics after"), std::string::npos);
}

}  // namespace
}  // namespace mocap
