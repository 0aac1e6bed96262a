// The live loop with a fake estimator and scripted sources. Timing on a loaded
// machine is not exact, so the tests assert on counts and on the order of
// statuses, with the scripts spaced far apart relative to the tick period.
#include "mocap/app/live_runner.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/lagged_ticks.h"
#include "mocap/estimation/layout_bootstrap.h"

#include "mocap/io/frame_source.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"

namespace mocap {
namespace {

const std::vector<std::string> kLabels = {"M1", "M2", "M3"};

double SteadySeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Releases scripted messages at given wall times (seconds after the first Poll).
class ScriptedSource : public FrameSource {
 public:
  struct Item {
    double release_s;
    std::string text;
  };
  ScriptedSource(std::vector<Item> items, bool end_when_done)
      : FrameSource(Options()), items_(std::move(items)), end_when_done_(end_when_done) {
    std::stable_sort(items_.begin(), items_.end(),
                     [](const Item& a, const Item& b) { return a.release_s < b.release_s; });
  }
  bool AtEnd() const override { return end_when_done_ && next_ == items_.size(); }
  std::string name() const override { return "script"; }

 protected:
  bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                    std::string* error) override {
    if (start_s_ < 0.0) start_s_ = SteadySeconds();
    const double now_s = SteadySeconds() - start_s_;
    if (next_ < items_.size() && items_[next_].release_s > now_s) {
      const double wait_s = std::min(timeout_s, items_[next_].release_s - now_s);
      if (wait_s > 0.0) std::this_thread::sleep_for(std::chrono::duration<double>(wait_s));
    } else if (next_ == items_.size() && timeout_s > 0.0) {
      std::this_thread::sleep_for(std::chrono::duration<double>(timeout_s));
    }
    const double then_s = SteadySeconds() - start_s_;
    while (next_ < items_.size() && items_[next_].release_s <= then_s) {
      messages->push_back(items_[next_++].text);
    }
    return true;
  }

 private:
  static FrameSourceOptions Options() {
    FrameSourceOptions options;
    options.labels = kLabels;
    return options;
  }
  std::vector<Item> items_;
  size_t next_ = 0;
  bool end_when_done_;
  double start_s_ = -1.0;
};

// Records what it is given; tracking when a frame with a marker arrives.
class FakeEstimator : public Estimator {
 public:
  explicit FakeEstimator(double sleep_s = 0.0) : sleep_s_(sleep_s) {}
  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override {
    if (sleep_s_ > 0.0) std::this_thread::sleep_for(std::chrono::duration<double>(sleep_s_));
    ++calls;
    for (const Frame& frame : frames) {
      if (have_time && frame.time_s <= last_time_s) ++order_violations;
      have_time = true;
      last_time_s = frame.time_s;
      used_times_s.push_back(frame.time_s);
    }
    // Before the first frame the runner asks at the wall time (no state yet);
    // from the first frame on, capture time never goes back.
    if (have_time) {
      if (tick_time_s < last_time_s) ++order_violations;
      last_time_s = std::max(last_time_s, tick_time_s);
    }
    tick_times_s.push_back(tick_time_s);
    frames_per_call.push_back(static_cast<int>(frames.size()));

    bool seen_now = false;
    for (const Frame& frame : frames) seen_now = seen_now || frame.NumSeen() > 0;
    seen_ever = seen_ever || seen_now;
    Estimate estimate;
    estimate.time_s = frames.empty() ? tick_time_s : frames.back().time_s;
    estimate.status = seen_now    ? EstimateStatus::kTracking
                      : seen_ever ? EstimateStatus::kPredicted
                                  : EstimateStatus::kUninitialized;
    estimate.marker_world_m.assign(kLabels.size(), Eigen::Vector3d::Zero());
    estimate.marker_source.assign(kLabels.size(), MarkerSource::kPredicted);
    estimate.solve_us = static_cast<double>(calls);  // 1, 2, 3, ...: known percentiles
    return estimate;
  }
  std::string name() const override { return "fake"; }

  int calls = 0;
  int order_violations = 0;
  bool have_time = false;
  bool seen_ever = false;
  double last_time_s = 0.0;
  std::vector<double> used_times_s;
  std::vector<double> tick_times_s;
  std::vector<int> frames_per_call;

 private:
  double sleep_s_;
};

std::string FrameText(int frame, double time_s) {
  Frame f;
  f.frame_index = frame;
  f.time_s = time_s;
  f.marker_world_m = {Eigen::Vector3d(time_s, 1.0, 0.0), std::nullopt,
                      Eigen::Vector3d(time_s, 2.0, 0.0)};
  return FrameToWireJson(f, kLabels, /*planar=*/true);
}

struct Collected {
  std::vector<Estimate> estimates;
  std::vector<LiveTick> ticks;
};

EstimateSink CollectInto(Collected* collected) {
  return [collected](const Estimate& estimate, const LiveTick& tick, std::string*) {
    collected->estimates.push_back(estimate);
    collected->ticks.push_back(tick);
    return true;
  };
}

// Statuses with runs collapsed: tracking, tracking, predicted -> tracking, predicted.
std::vector<EstimateStatus> Runs(const std::vector<Estimate>& estimates) {
  std::vector<EstimateStatus> runs;
  for (const Estimate& e : estimates) {
    if (runs.empty() || runs.back() != e.status) runs.push_back(e.status);
  }
  return runs;
}

TEST(LiveRunnerOptionsTest, IsValid) {
  LiveRunnerOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.rate_hz = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("rate_hz"), std::string::npos);
  options = LiveRunnerOptions();
  options.lost_after_s = -1.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("lost_after_s"), std::string::npos);
  options = LiveRunnerOptions();
  options.stats_every_s = std::nan("");
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("stats_every_s"), std::string::npos);
  options = LiveRunnerOptions();
  options.max_ticks = -2;
  EXPECT_FALSE(options.IsValid(&error));
}

TEST(LiveRunnerTest, LossReorderDuplicatesLateAndGarbage) {
  // 100 Hz capture for 1.2 s, released at its capture time, with seeded faults.
  std::mt19937_64 rng(20240607);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<ScriptedSource::Item> items;
  int unique_sent = 0, dropped = 0, duplicates_sent = 0, delayed = 0, garbage = 0,
      reordered = 0;
  const int kFrames = 120;
  bool previous_plain = false;  // the last item is a frame released at its capture time
  for (int i = 0; i < kFrames; ++i) {
    const double time_s = 0.02 + 0.01 * i;
    if (unit(rng) < 0.2) {
      ++dropped;
      continue;
    }
    ++unique_sent;
    const std::string text = FrameText(i, time_s);
    const double u = unit(rng);
    bool plain = false;
    if (u < 0.05 && i > 10) {
      // Delivered 0.4 s late: by then newer frames have been used.
      items.push_back({time_s + 0.4, text});
      ++delayed;
    } else if (u < 0.15 && previous_plain) {
      // Swapped with the previous frame; both released together.
      items.push_back({time_s, text});
      std::swap(items[items.size() - 1].text, items[items.size() - 2].text);
      items[items.size() - 2].release_s = time_s;
      ++reordered;
    } else if (u < 0.25) {
      items.push_back({time_s, text});
      items.push_back({time_s + (unit(rng) < 0.5 ? 0.0 : 0.12), text});  // a duplicate
      ++duplicates_sent;
    } else {
      items.push_back({time_s, text});
      plain = true;
    }
    if (unit(rng) < 0.1) {
      items.push_back({time_s + 0.001, unit(rng) < 0.5 ? "{garbage" : R"({"markers": {}})"});
      ++garbage;
      plain = false;
    }
    previous_plain = plain;
  }
  EXPECT_EQ(unique_sent + dropped, kFrames);
  ASSERT_GT(delayed, 0);
  ASSERT_GT(reordered, 0);
  ASSERT_GT(duplicates_sent, 0);
  ASSERT_GT(garbage, 0);

  ScriptedSource source(items, /*end_when_done=*/true);
  FakeEstimator estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 20.0;
  options.lost_after_s = 2.0;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  EXPECT_EQ(runner.stop_reason(), LiveRunner::StopReason::kEndOfInput);

  const LiveStats stats = runner.stats();
  // Every tick produced exactly one estimate, and each one called the estimator once.
  EXPECT_EQ(stats.ticks, static_cast<int64_t>(collected.estimates.size()));
  EXPECT_EQ(stats.ticks, estimator.calls);
  EXPECT_GE(stats.ticks, 15);  // ~1.6 s at 20 Hz
  for (size_t i = 0; i < collected.ticks.size(); ++i) {
    EXPECT_EQ(collected.ticks[i].index, static_cast<int64_t>(i));
  }
  // Capture order reached the estimator, without repeats.
  EXPECT_EQ(estimator.order_violations, 0);
  // Every well-formed message is used, late or a duplicate.
  EXPECT_EQ(stats.frames_received, unique_sent + duplicates_sent);
  EXPECT_EQ(stats.frames_used + stats.frames_late + stats.frames_duplicate, stats.frames_received);
  EXPECT_EQ(stats.frames_duplicate, duplicates_sent);
  EXPECT_LE(stats.frames_late, delayed);
  EXPECT_GE(stats.frames_late, delayed - 1);  // a stalled machine may hand one over in time
  EXPECT_EQ(stats.frames_used, static_cast<int64_t>(estimator.used_times_s.size()));
  const std::set<double> unique_used(estimator.used_times_s.begin(), estimator.used_times_s.end());
  EXPECT_EQ(unique_used.size(), estimator.used_times_s.size());
  // Garbage is counted by kind and is not fatal.
  EXPECT_EQ(stats.frames_malformed, garbage);
  EXPECT_EQ(stats.malformed_by_kind[static_cast<int>(WireErrorKind::kNotJson)] +
                stats.malformed_by_kind[static_cast<int>(WireErrorKind::kBadTime)],
            garbage);
  // While the sender streams (until 1.21 s), frames arrive in almost every tick;
  // after it, only the delayed frames come (late): predicted ticks.
  int streaming_ticks = 0, streaming_ticks_without_frames = 0;
  for (size_t i = 0; i < collected.ticks.size(); ++i) {
    if (collected.ticks[i].wall_s < 0.1 || collected.ticks[i].wall_s > 1.15) continue;
    ++streaming_ticks;
    if (collected.ticks[i].frames_used == 0) ++streaming_ticks_without_frames;
    EXPECT_EQ(collected.estimates[i].status, collected.ticks[i].frames_used > 0
                                                 ? EstimateStatus::kTracking
                                                 : EstimateStatus::kPredicted);
  }
  EXPECT_GE(streaming_ticks, 15);
  EXPECT_LE(streaming_ticks_without_frames, 2);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kPredicted), 4);  // 1.21 s .. 1.61 s
  EXPECT_EQ(stats.TicksWith(EstimateStatus::kLost), 0);
  int64_t total_by_status = 0;
  for (int64_t n : stats.ticks_by_status) total_by_status += n;
  EXPECT_EQ(total_by_status, stats.ticks);
  // The estimate carries the capture time of the newest frame used.
  for (size_t i = 0; i < collected.estimates.size(); ++i) {
    if (collected.ticks[i].frames_used > 0) {
      EXPECT_EQ(collected.estimates[i].time_s, collected.ticks[i].estimator_time_s);
    }
  }
}

TEST(LiveRunnerTest, PausedSenderIsPredictedThenLostThenReacquired) {
  std::vector<ScriptedSource::Item> items;
  int frame = 0;
  for (double t = 0.01; t < 0.40; t += 0.01) items.push_back({t, FrameText(frame++, t)});
  for (double t = 1.30; t < 1.70; t += 0.01) items.push_back({t, FrameText(frame++, t)});
  ScriptedSource source(items, /*end_when_done=*/true);
  FakeEstimator estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 20.0;
  options.lost_after_s = 0.35;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;

  const LiveStats stats = runner.stats();
  EXPECT_EQ(stats.ticks, static_cast<int64_t>(collected.estimates.size()));
  EXPECT_EQ(Runs(collected.estimates),
            (std::vector<EstimateStatus>{EstimateStatus::kTracking, EstimateStatus::kPredicted,
                                         EstimateStatus::kLost, EstimateStatus::kTracking}));
  // 0.9 s of silence at 20 Hz: ~7 predicted ticks (0.35 s), ~11 lost.
  EXPECT_GE(stats.TicksWith(EstimateStatus::kPredicted), 3);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kLost), 5);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kTracking), 8);
  EXPECT_EQ(stats.frames_used, stats.frames_received);  // nothing lost after the pause
  EXPECT_EQ(stats.frames_late, 0);
  EXPECT_EQ(estimator.order_violations, 0);
  // During the silence the estimator is asked to predict forward in capture time.
  double previous_s = -1.0;
  int predictions = 0;
  for (size_t i = 0; i < collected.ticks.size(); ++i) {
    if (collected.ticks[i].frames_used == 0 && estimator.seen_ever) {
      EXPECT_GE(collected.ticks[i].estimator_time_s, previous_s);
      ++predictions;
    }
    previous_s = collected.ticks[i].estimator_time_s;
  }
  EXPECT_GE(predictions, 8);
  EXPECT_GT(estimator.tick_times_s.back(), 1.3);
}

TEST(LiveRunnerTest, SenderStartingAfterTheEstimatorIsNotLate) {
  // Capture clock from 0 s, but the first frame arrives 0.5 s after the start.
  std::vector<ScriptedSource::Item> items;
  for (int i = 0; i < 30; ++i) items.push_back({0.5 + 0.01 * i, FrameText(i, 0.01 * i)});
  ScriptedSource source(items, /*end_when_done=*/true);
  FakeEstimator estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 20.0;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  const LiveStats stats = runner.stats();
  EXPECT_EQ(stats.frames_late, 0);
  EXPECT_EQ(stats.frames_used, 30);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kUninitialized), 5);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kTracking), 3);
  EXPECT_EQ(Runs(collected.estimates),
            (std::vector<EstimateStatus>{EstimateStatus::kUninitialized,
                                         EstimateStatus::kTracking}));
}

TEST(LiveRunnerTest, EndOfInputRunsAFinalTickAndCountsGarbage) {
  std::stringstream in;
  for (int i = 0; i < 50; ++i) in << FrameText(i, 0.01 * i) << "\n";
  in << "this is not json\n" << R"({"time_s": "x", "markers": {}})" << "\n";
  FrameSourceOptions source_options;
  source_options.labels = kLabels;
  std::ostringstream log;
  source_options.log = &log;
  IstreamLineFrameSource source(source_options, &in, "text");
  FakeEstimator estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 50.0;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  EXPECT_EQ(runner.stop_reason(), LiveRunner::StopReason::kEndOfInput);
  const LiveStats stats = runner.stats();
  ASSERT_EQ(stats.ticks, 1);
  EXPECT_EQ(collected.ticks[0].frames_used, 50);
  EXPECT_DOUBLE_EQ(collected.estimates[0].time_s, 0.49);
  EXPECT_EQ(stats.frames_used, 50);
  EXPECT_EQ(stats.frames_malformed, 2);
  EXPECT_NE(log.str().find("not_json"), std::string::npos) << log.str();
  EXPECT_NE(log.str().find("bad_time"), std::string::npos) << log.str();
  const std::string text = stats.ToString();
  EXPECT_NE(text.find("received 50, used 50, late 0, duplicate 0, malformed 2 "
                      "(not_json 1, bad_time 1)"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("tracking 1"), std::string::npos) << text;
}

// --lag_ticks in a live run: the estimator's pending estimates (the first L
// ticks) reach no sink, every later tick sends the estimate of the tick L
// back, and at the end of the input the L owed ones are flushed: one estimate
// per tick, in time order.
TEST(LiveRunnerTest, LaggedEstimatesAreSentLateAndFlushedAtTheEnd) {
  constexpr int kLag = 3;
  class LaggedFake : public Estimator {
   public:
    Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override {
      Estimate newest = inner.Update(frames, tick_time_s);
      return lagged.PushAndTakeDue(newest, newest, [](const Estimate& owed, int) { return owed; });
    }
    std::vector<Estimate> Flush() override {
      return lagged.Flush([](const Estimate& owed, int) { return owed; });
    }
    std::string name() const override { return "lagged fake"; }
    FakeEstimator inner;
    LaggedTicks<Estimate> lagged{kLag};
  };
  std::vector<ScriptedSource::Item> items;
  for (int i = 0; i < 30; ++i) items.push_back({0.01 * (i + 1), FrameText(i, 0.01 * (i + 1))});
  ScriptedSource source(items, /*end_when_done=*/true);
  LaggedFake estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 50.0;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  const LiveStats stats = runner.stats();
  ASSERT_GT(stats.ticks, kLag + 3);
  ASSERT_EQ(static_cast<int64_t>(collected.estimates.size()), stats.ticks);
  int lagged = 0, fewer = 0;
  for (size_t i = 0; i < collected.estimates.size(); ++i) {
    const Estimate& e = collected.estimates[i];
    EXPECT_FALSE(e.pending);
    if (i > 0) {
      EXPECT_GT(e.time_s, collected.estimates[i - 1].time_s) << i;
    }
    lagged += e.lag_ticks == kLag ? 1 : 0;
    fewer += e.lag_ticks < kLag ? 1 : 0;
  }
  EXPECT_EQ(fewer, kLag);  // the flushed ones: 2, 1, 0 newer ticks
  EXPECT_EQ(lagged, stats.ticks - kLag);
  EXPECT_EQ(collected.estimates.back().lag_ticks, 0);
  EXPECT_DOUBLE_EQ(collected.estimates.back().time_s, 0.30);
  int64_t by_status = 0;
  for (int64_t count : stats.ticks_by_status) by_status += count;
  EXPECT_EQ(by_status, stats.ticks);
}

TEST(LiveRunnerTest, StopFlagEndsASilentRunAndEveryTickHasAnEstimate) {
  ScriptedSource source({}, /*end_when_done=*/false);
  FakeEstimator estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 40.0;
  options.lost_after_s = 0.1;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::atomic<bool> stop{false};
  std::thread stopper([&stop] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    stop = true;
  });
  std::string error;
  const double start_s = SteadySeconds();
  const bool ok = runner.Run(&stop, &error);
  const double run_s = SteadySeconds() - start_s;
  stopper.join();
  ASSERT_TRUE(ok) << error;
  EXPECT_EQ(runner.stop_reason(), LiveRunner::StopReason::kStopFlag);
  EXPECT_LT(run_s, 2.0);  // the flag is seen promptly
  const LiveStats stats = runner.stats();
  EXPECT_GE(stats.ticks, 3);
  EXPECT_EQ(stats.ticks, static_cast<int64_t>(collected.estimates.size()));
  // Never seen: uninitialized, never "lost" or "predicted".
  EXPECT_EQ(stats.TicksWith(EstimateStatus::kUninitialized), stats.ticks);
}

// Live calibration through the runner: the ticks before the first frame and
// while the layout bootstrap buffers are `calibrating` (kept, not turned into
// predicted or lost by the silence), then the body is tracked; afterwards a
// silence is predicted, then lost, as for any initialised body.
TEST(LiveRunnerTest, CalibratingTicksStayCalibratingThenTrack) {
  // A resting spatial body, 60 frames at 100 Hz released from 0.3 s on as
  // they are captured, then 0.5 s of silence before the input ends.
  std::vector<ScriptedSource::Item> items;
  for (int f = 0; f < 60; ++f) {
    char text[256];
    std::snprintf(text, sizeof(text),
                  R"({"frame": %d, "time_s": %.2f, "markers": {"M1": [1.0, 2.0, 0.5], "M2": [1.2, 2.0, 0.5], )"
                  R"("M3": [1.0, 2.3, 0.6]}})",
                  f, 0.01 * f);
    items.push_back({0.3 + 0.01 * f, text});
  }
  items.push_back({1.4, "not json"});  // keeps the input open through the silence
  ScriptedSource source(std::move(items), /*end_when_done=*/true);
  LayoutBootstrapOptions bootstrap_options;
  bootstrap_options.config.mode = "ekf";
  bootstrap_options.config.spatial = true;
  bootstrap_options.config.rate_hz = 20.0;
  std::string error;
  auto bootstrap = LayoutBootstrapEstimator::Create(bootstrap_options, kLabels, &error);
  ASSERT_NE(bootstrap, nullptr) << error;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 20.0;
  options.lost_after_s = 0.15;
  LiveRunner runner(options, &source, bootstrap.get(), CollectInto(&collected));
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
  EXPECT_EQ(bootstrap->calibration_frames(), 50);
  const std::vector<EstimateStatus> order = [&] {
    std::vector<EstimateStatus> out;
    for (const Estimate& e : collected.estimates) {
      if (out.empty() || out.back() != e.status) out.push_back(e.status);
    }
    return out;
  }();
  ASSERT_GE(order.size(), 3u);
  EXPECT_EQ(order[0], EstimateStatus::kCalibrating);
  EXPECT_EQ(order[1], EstimateStatus::kTracking);
  EXPECT_EQ(order.back(), EstimateStatus::kLost);
  const LiveStats stats = runner.stats();
  // 0.3 s of silence at 20 Hz before the first frame, then 50 frames (0.5 s).
  EXPECT_GE(stats.TicksWith(EstimateStatus::kCalibrating), 8);
  EXPECT_EQ(stats.TicksWith(EstimateStatus::kUninitialized), 0);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kTracking), 1);
  EXPECT_NE(stats.ToString().find("calibrating "), std::string::npos) << stats.ToString();
  // Tracking at the resting pose: every marker where it was seen.
  for (const Estimate& e : collected.estimates) {
    if (e.status != EstimateStatus::kTracking) continue;
    ASSERT_EQ(e.marker_world_m.size(), 3u);
    EXPECT_LT((e.marker_world_m[0] - Eigen::Vector3d(1.0, 2.0, 0.5)).norm(), 1e-3);
  }
}

TEST(LiveRunnerTest, SolveTimePercentilesPeriodicStatsAndLimits) {
  ScriptedSource source({}, /*end_when_done=*/false);
  FakeEstimator estimator;
  Collected collected;
  std::ostringstream periodic;
  LiveRunnerOptions options;
  options.rate_hz = 100.0;
  options.max_ticks = 40;
  options.stats_every_s = 0.1;
  options.stats_out = &periodic;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  EXPECT_EQ(runner.stop_reason(), LiveRunner::StopReason::kLimit);
  const LiveStats stats = runner.stats();
  ASSERT_EQ(stats.ticks, 40);
  // solve_us is 1, 2, ..., 40: nearest-rank median 20, p99 40, max 40.
  EXPECT_EQ(stats.solve_us_median, 20.0);
  EXPECT_EQ(stats.solve_us_p99, 40.0);
  EXPECT_EQ(stats.solve_us_max, 40.0);
  // 40 ticks at 100 Hz last >= 0.39 s: printed at least twice at 0.1 s intervals.
  const std::string text = periodic.str();
  int prints = 0;
  for (size_t at = text.find("live statistics"); at != std::string::npos;
       at = text.find("live statistics", at + 1)) {
    ++prints;
  }
  EXPECT_GE(prints, 2) << text;
  EXPECT_LE(prints, 5) << text;
}

TEST(LiveRunnerTest, OverrunsAreCountedAndTicksStillProduceEstimates) {
  ScriptedSource source({}, /*end_when_done=*/false);
  FakeEstimator estimator(/*sleep_s=*/0.03);
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 50.0;  // 20 ms period, 30 ms of work
  options.max_ticks = 8;
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  std::string error;
  ASSERT_TRUE(runner.Run(nullptr, &error)) << error;
  const LiveStats stats = runner.stats();
  EXPECT_EQ(stats.ticks, 8);
  EXPECT_EQ(collected.estimates.size(), 8u);
  EXPECT_EQ(stats.tick_overruns, 8);
  EXPECT_GE(stats.skipped_tick_slots, 7);
  EXPECT_GE(stats.tick_work_us_max, 30000.0);
}

TEST(LiveRunnerTest, SinkErrorStopsTheRun) {
  ScriptedSource source({}, /*end_when_done=*/false);
  FakeEstimator estimator;
  LiveRunnerOptions options;
  options.rate_hz = 100.0;
  int calls = 0;
  LiveRunner runner(options, &source, &estimator,
                    [&calls](const Estimate&, const LiveTick&, std::string* error) {
                      if (++calls < 3) return true;
                      *error = "disk full";
                      return false;
                    });
  std::string error;
  EXPECT_FALSE(runner.Run(nullptr, &error));
  EXPECT_EQ(error, "disk full");
  EXPECT_EQ(calls, 3);
  EXPECT_EQ(runner.stats().ticks, 3);
}


// mocap_replay -> UDP loopback -> UdpFrameSource -> LiveRunner, faults on.
TEST(LiveRunnerTest, ReplayToolOverLoopbackWithFaults) {
  const std::string replay = std::string(MOCAP_TOOLS_DIR) + "/mocap_replay";
  const std::string data = std::string(MOCAP_SOURCE_DIR) + "/data/truck_markers.csv";
  if (!std::ifstream(replay).good()) GTEST_SKIP() << replay << " is not built";
  if (!std::ifstream(data).good()) GTEST_SKIP() << data << " is absent";

  FrameSourceOptions source_options;
  source_options.labels = {"truck:M1", "truck:M2", "truck:M3"};
  UdpFrameSource source(source_options);
  std::string error;
  ASSERT_TRUE(source.Bind({"127.0.0.1", 0}, &error)) << error;
  const std::string log = ::testing::TempDir() + "/replay_loopback.log";
  // 300 frames of 100 Hz at speed 3: 1 s of wall time.
  const std::string command = replay + " --input=" + data + " --output=udp://127.0.0.1:" +
                              std::to_string(source.port()) +
                              " --speed=3 --max_frames=300 --drop=0.2 --reorder --duplicate"
                              " --garbage --fault_rate=0.1 --jitter_ms=2 --seed=5 2>" + log;
  std::atomic<bool> replay_done{false};
  int replay_status = -1;
  std::thread sender([&] {
    replay_status = std::system(command.c_str());
    replay_done = true;
  });
  FakeEstimator estimator;
  Collected collected;
  LiveRunnerOptions options;
  options.rate_hz = 10.0;
  options.max_duration_s = 20.0;  // a safety net only
  std::atomic<bool> stop{false};
  std::thread stopper([&] {
    while (!replay_done) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    std::this_thread::sleep_for(std::chrono::milliseconds(400));  // let the last ticks run
    stop = true;
  });
  LiveRunner runner(options, &source, &estimator, CollectInto(&collected));
  const bool ok = runner.Run(&stop, &error);
  sender.join();
  stopper.join();
  ASSERT_TRUE(ok) << error;
  ASSERT_EQ(replay_status, 0) << command;

  // What the replay says it sent.
  std::ifstream log_in(log);
  std::string summary((std::istreambuf_iterator<char>(log_in)), std::istreambuf_iterator<char>());
  long long messages = 0, frames = 0, dropped = 0, paused = 0, duplicated = 0, reordered = 0,
            garbage = 0;
  const size_t colon = summary.find(": ", summary.find("->"));
  ASSERT_NE(colon, std::string::npos) << summary;
  ASSERT_EQ(std::sscanf(summary.c_str() + colon + 2, "%lld messages", &messages), 1) << summary;
  const size_t sent_at = summary.find("markers; ");
  ASSERT_NE(sent_at, std::string::npos) << summary;
  ASSERT_EQ(std::sscanf(summary.c_str() + sent_at + 9,
                        "%lld frames sent, %lld dropped, %lld paused, %lld duplicated, "
                        "%lld reordered, %lld garbage",
                        &frames, &dropped, &paused, &duplicated, &reordered, &garbage),
            6)
      << summary;
  EXPECT_EQ(frames + dropped, 300);
  EXPECT_GT(dropped, 30);
  EXPECT_GT(duplicated, 0);
  EXPECT_GT(reordered, 0);
  EXPECT_GT(garbage, 0);

  const LiveStats stats = runner.stats();
  // Loopback loses nothing at this rate: every message is accounted for.
  EXPECT_EQ(source.stats().messages, messages);
  EXPECT_EQ(stats.frames_received, frames + duplicated);
  EXPECT_EQ(stats.frames_malformed, garbage);
  EXPECT_EQ(stats.frames_used + stats.frames_late + stats.frames_duplicate, stats.frames_received);
  // Of a frame and its copy one is used at most; the other is a duplicate, or
  // late when the pair came after a newer frame (a swap across a tick).
  // Jitter (< 2 ms) cannot reorder frames 3.3 ms apart.
  EXPECT_LE(stats.frames_duplicate, duplicated);
  EXPECT_GE(stats.frames_duplicate + stats.frames_late, duplicated);
  EXPECT_LE(stats.frames_late, 2 * reordered);
  EXPECT_EQ(estimator.order_violations, 0);
  // Every tick produced an estimate; ~1.4 s at 10 Hz.
  EXPECT_EQ(stats.ticks, static_cast<int64_t>(collected.estimates.size()));
  EXPECT_GE(stats.ticks, 8);
  EXPECT_GE(stats.TicksWith(EstimateStatus::kTracking), 6);
}

}  // namespace
}  // namespace mocap
