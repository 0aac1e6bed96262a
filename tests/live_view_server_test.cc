// The live view's server alone (no estimator): the page, the event stream,
// the statistics, the bounded per-client queues and the address flag.
#include "mocap/serve/live_view_server.h"

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "sse_test_util.h"

namespace mocap {
namespace {

using testing_util::SseReader;
using testing_util::StalledClient;
using testing_util::WaitFor;

LiveViewOptions Loopback() {
  LiveViewOptions options;
  options.host = "127.0.0.1";
  options.port = 0;  // any free port
  return options;
}

TEST(LiveViewServerTest, ServesAPageThatLoadsNothingFromElsewhere) {
  LiveViewServer server;
  std::string error;
  ASSERT_TRUE(server.Start(Loopback(), &error)) << error;
  ASSERT_GT(server.port(), 0);
  EXPECT_EQ(server.url(), "http://127.0.0.1:" + std::to_string(server.port()) + "/");
  httplib::Client client("127.0.0.1", server.port());
  const httplib::Result page = client.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  const std::string& html = page->body;
  // The script is inlined, the tick counter is in the DOM, and nothing is
  // fetched from another origin (no CDN).
  EXPECT_NE(html.find("id=\"tick-count\""), std::string::npos);
  EXPECT_NE(html.find("new EventSource('events')"), std::string::npos);
  EXPECT_EQ(html.find("<script src"), std::string::npos);
  EXPECT_EQ(html.find("src=\"http"), std::string::npos);
  EXPECT_EQ(html.find("href=\"http"), std::string::npos);
  EXPECT_EQ(html.find("import "), std::string::npos);
  EXPECT_EQ(client.Get("/no_such_page")->status, 404);
}

TEST(LiveViewServerTest, StreamsEveryEstimateThenTheEndToSeveralClients) {
  LiveViewServer server;
  std::string error;
  ASSERT_TRUE(server.Start(Loopback(), &error)) << error;
  SseReader first(server.port()), second(server.port());
  ASSERT_TRUE(WaitFor([&] { return server.counters().clients.size() == 2; }, 10.0));
  constexpr int kEstimates = 50;
  for (int k = 0; k < kEstimates; ++k) server.PublishEstimate("{\"tick\":" + std::to_string(k) + "}");
  server.PublishStats({{"ticks", kEstimates}});
  server.Stop();
  first.Join();
  second.Join();
  for (const SseReader* reader : {&first, &second}) {
    EXPECT_EQ(reader->status(), 200);
    const std::vector<std::string> estimates = reader->Data("");
    ASSERT_EQ(estimates.size(), static_cast<size_t>(kEstimates));
    for (int k = 0; k < kEstimates; ++k) EXPECT_EQ(estimates[k], "{\"tick\":" + std::to_string(k) + "}");
    const std::vector<std::string> stats = reader->Data("stats");
    ASSERT_EQ(stats.size(), 1u);
    const nlohmann::json json = nlohmann::json::parse(stats[0]);
    EXPECT_EQ(json["ticks"], kEstimates);
    EXPECT_EQ(json["serve"]["estimates_published"], kEstimates);
    EXPECT_EQ(json["serve"]["messages_dropped"], 0);
    EXPECT_EQ(reader->Data("end").size(), 1u);
    EXPECT_EQ(reader->events().back().name, "end");
  }
}

TEST(LiveViewServerTest, StatsEndpointAddsTheServerCounters) {
  LiveViewServer server;
  std::string error;
  ASSERT_TRUE(server.Start(Loopback(), &error)) << error;
  httplib::Client client("127.0.0.1", server.port());
  httplib::Result before = client.Get("/stats");
  ASSERT_TRUE(before);
  EXPECT_EQ(before->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(nlohmann::json::parse(before->body)["serve"]["estimates_published"], 0);
  server.PublishEstimate("{}");
  server.PublishStats({{"run", "file"}, {"ticks", 1}});
  const nlohmann::json after = nlohmann::json::parse(client.Get("/stats")->body);
  EXPECT_EQ(after["run"], "file");
  EXPECT_EQ(after["ticks"], 1);
  EXPECT_EQ(after["serve"]["estimates_published"], 1);
  EXPECT_TRUE(after["serve"]["clients"].is_array());
}

TEST(LiveViewServerTest, AClientThatNeverReadsLosesItsOldestMessagesAndBlocksNoPublish) {
  LiveViewOptions options = Loopback();
  options.queue_messages = 16;
  options.write_timeout_s = 30.0;  // keeps the stalled client connected through the test
  LiveViewServer server;
  std::string error;
  ASSERT_TRUE(server.Start(options, &error)) << error;
  auto stalled = std::make_unique<StalledClient>(server.port());
  const int stalled_port = stalled->local_port();
  ASSERT_GT(stalled_port, 0);
  SseReader reader(server.port());
  ASSERT_TRUE(WaitFor([&] { return server.counters().clients.size() == 2; }, 10.0));
  // 20000 messages of 1 kB: far more than the stalled socket's buffers hold.
  const std::string payload(1000, 'x');
  double slowest_publish_s = 0.0;
  constexpr int kEstimates = 20000;
  for (int k = 0; k < kEstimates; ++k) {
    const auto start = std::chrono::steady_clock::now();
    server.PublishEstimate("\"" + payload + "\"");
    slowest_publish_s = std::max(
        slowest_publish_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    // A pause now and then, as between ticks.
    if (k % 100 == 99) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const LiveViewCounters counters = server.counters();
  const LiveViewClientCounters* stalled_counters = nullptr;
  const LiveViewClientCounters* reader_counters = nullptr;
  for (const LiveViewClientCounters& client : counters.clients) {
    const bool is_stalled = client.remote == "127.0.0.1:" + std::to_string(stalled_port);
    (is_stalled ? stalled_counters : reader_counters) = &client;
  }
  ASSERT_NE(stalled_counters, nullptr);
  ASSERT_NE(reader_counters, nullptr);
  // Every message is accounted for: sent, waiting, or dropped (oldest first).
  // The retry line at the stream's start is one message more.
  EXPECT_GT(stalled_counters->dropped, kEstimates / 2);
  // Held: its full queue, and the batch its thread is stuck writing.
  EXPECT_LE(stalled_counters->queued, 2 * options.queue_messages);
  EXPECT_EQ(stalled_counters->sent + stalled_counters->queued + stalled_counters->dropped, kEstimates + 1);
  EXPECT_EQ(counters.messages_dropped, stalled_counters->dropped + reader_counters->dropped);
  // A publish only touches the queues: never anything near the write timeout.
  EXPECT_LT(slowest_publish_s, 0.5);
  // The stalled browser goes away, so that Stop need not wait out its write timeout.
  stalled.reset();
  server.Stop();
  reader.Join();
  // The reader got what its own queue kept (all, unless the machine starved
  // its thread).
  EXPECT_GT(reader.Data("").size(), 0u);
  EXPECT_LE(reader.Data("").size(), static_cast<size_t>(kEstimates));
}

TEST(LiveViewServerTest, RefusesStreamsOverTheLimitAndEndsStreamsOpenedAfterTheRun) {
  LiveViewOptions options = Loopback();
  options.max_clients = 1;
  LiveViewServer server;
  std::string error;
  ASSERT_TRUE(server.Start(options, &error)) << error;
  SseReader first(server.port());
  ASSERT_TRUE(WaitFor([&] { return server.counters().clients.size() == 1; }, 10.0));
  httplib::Client client("127.0.0.1", server.port());
  const httplib::Result refused = client.Get("/events");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 503);
  EXPECT_NE(refused->body.find("at most 1"), std::string::npos) << refused->body;
  EXPECT_EQ(server.counters().clients_refused, 1);
  server.Finish();
  first.Join();
  EXPECT_EQ(first.Data("end").size(), 1u);
  // The run is over: a browser that comes now is told so at once.
  SseReader late(server.port());
  late.Join();
  EXPECT_EQ(late.status(), 200);
  EXPECT_EQ(late.Data("end").size(), 1u);
  EXPECT_TRUE(late.Data("").empty());
}

TEST(LiveViewServerTest, AnAddressInUseIsAClearError) {
  LiveViewServer first;
  std::string error;
  ASSERT_TRUE(first.Start(Loopback(), &error)) << error;
  LiveViewOptions same = Loopback();
  same.port = first.port();
  LiveViewServer second;
  EXPECT_FALSE(second.Start(same, &error));
  EXPECT_NE(error.find("cannot listen on 127.0.0.1:" + std::to_string(first.port())), std::string::npos)
      << error;
}

TEST(LiveViewServerTest, ParsesTheServeFlag) {
  LiveViewOptions options;
  std::string error;
  ASSERT_TRUE(ParseServeAddress("8080", &options, &error)) << error;
  EXPECT_EQ(options.host, "127.0.0.1");
  EXPECT_EQ(options.port, 8080);
  ASSERT_TRUE(ParseServeAddress("0.0.0.0:0", &options, &error)) << error;
  EXPECT_EQ(options.host, "0.0.0.0");
  EXPECT_EQ(options.port, 0);
  ASSERT_TRUE(ParseServeAddress("[::1]:9000", &options, &error)) << error;
  EXPECT_EQ(options.host, "::1");
  EXPECT_EQ(options.port, 9000);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"", "missing ':PORT'"},          {"localhost", "missing ':PORT'"},
      {":8080", "empty host"},          {"localhost:", "port ''"},
      {"localhost:http", "port 'http'"}, {"127.0.0.1:70000", "larger than 65535"},
      {"::1:80", "in brackets"},        {"999999", "missing ':PORT'"}};
  for (const auto& [text, part] : bad) {
    EXPECT_FALSE(ParseServeAddress(text, &options, &error)) << text;
    EXPECT_NE(error.find(part), std::string::npos) << text << " -> " << error;
  }
  EXPECT_TRUE(IsLoopbackHost("127.0.0.1"));
  EXPECT_TRUE(IsLoopbackHost("localhost"));
  EXPECT_TRUE(IsLoopbackHost("::1"));
  EXPECT_FALSE(IsLoopbackHost("0.0.0.0"));
}

}  // namespace
}  // namespace mocap
