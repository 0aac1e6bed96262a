// UDP endpoints and the frame sources (UDP, file descriptor lines, istream lines).
#include "mocap/io/udp.h"

#include <chrono>
#include <sstream>
#include <string>
#include <vector>

#include <fcntl.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include "mocap/io/frame_source.h"
#include "mocap/io/wire_format.h"

namespace mocap {
namespace {

TEST(UdpUrlTest, ParsesHostAndPort) {
  UdpEndpoint endpoint;
  std::string error;
  ASSERT_TRUE(ParseUdpUrl("udp://127.0.0.1:9000", &endpoint, &error)) << error;
  EXPECT_EQ(endpoint.host, "127.0.0.1");
  EXPECT_EQ(endpoint.port, 9000);
  ASSERT_TRUE(ParseUdpUrl("udp://localhost:0", &endpoint, &error)) << error;
  EXPECT_EQ(endpoint.host, "localhost");
  EXPECT_EQ(endpoint.port, 0);
  ASSERT_TRUE(ParseUdpUrl("udp://[::1]:65535", &endpoint, &error)) << error;
  EXPECT_EQ(endpoint.host, "::1");
  EXPECT_EQ(endpoint.port, 65535);
  EXPECT_TRUE(IsUdpUrl("udp://x:1"));
  EXPECT_FALSE(IsUdpUrl("-"));
  EXPECT_FALSE(IsUdpUrl("data/run.csv"));
}

TEST(UdpUrlTest, RejectsBadAddressesNamingThePart) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"tcp://127.0.0.1:9000", "not a UDP address"},
      {"udp://127.0.0.1", "missing ':PORT'"},
      {"udp://:9000", "empty host"},
      {"udp://127.0.0.1:", "port ''"},
      {"udp://127.0.0.1:90a0", "port '90a0'"},
      {"udp://127.0.0.1:-1", "port '-1'"},
      {"udp://127.0.0.1:65536", "larger than 65535"},
      {"udp://127.0.0.1:1234567", "port '1234567'"},
      {"udp://::1:9000", "brackets"},
      {"udp://[::1]9000", "[ADDRESS]:PORT"},
      {"udp://a/b:9000", "contains '/'"},
  };
  for (const auto& [url, part] : cases) {
    UdpEndpoint endpoint;
    std::string error;
    EXPECT_FALSE(ParseUdpUrl(url, &endpoint, &error)) << url;
    EXPECT_NE(error.find(part), std::string::npos) << url << " -> " << error;
  }
}

TEST(UdpTest, UnresolvableHostIsAnError) {
  UdpReceiver receiver;
  std::string error;
  EXPECT_FALSE(receiver.Bind({"no-such-host.invalid", 0}, &error));
  EXPECT_NE(error.find("no-such-host.invalid"), std::string::npos) << error;
  UdpSender sender;
  EXPECT_FALSE(sender.Open({"127.0.0.1", 0}, &error));
  EXPECT_NE(error.find("1..65535"), std::string::npos) << error;
}

TEST(UdpTest, LoopbackSendReceive) {
  UdpReceiver receiver;
  std::string error;
  ASSERT_TRUE(receiver.Bind({"127.0.0.1", 0}, &error)) << error;
  ASSERT_GT(receiver.port(), 0);

  // Nothing sent yet: a short wait times out.
  std::string datagram;
  bool received = true;
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(receiver.Receive(0.05, &datagram, &received, &error)) << error;
  EXPECT_FALSE(received);
  EXPECT_GE(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
            0.04);

  UdpSender sender;
  ASSERT_TRUE(sender.Open({"127.0.0.1", receiver.port()}, &error)) << error;
  const std::vector<std::string> sent = {"one", "", std::string(60000, 'x'), "four"};
  for (const std::string& payload : sent) ASSERT_TRUE(sender.Send(payload, &error)) << error;
  std::vector<std::string> got;
  for (int i = 0; i < 100 && got.size() < sent.size(); ++i) {
    ASSERT_TRUE(receiver.Receive(1.0, &datagram, &received, &error)) << error;
    if (received) got.push_back(datagram);
  }
  EXPECT_EQ(got, sent);  // loopback keeps order and loses nothing at this rate
  EXPECT_EQ(receiver.truncated(), 0);

  // Too large for a datagram: an error, not a crash.
  EXPECT_FALSE(sender.Send(std::string(70000, 'y'), &error));
  EXPECT_NE(error.find("70000 bytes"), std::string::npos) << error;

  // A second receiver on the same port is refused.
  UdpReceiver second;
  EXPECT_FALSE(second.Bind({"127.0.0.1", receiver.port()}, &error));
  EXPECT_NE(error.find("cannot bind"), std::string::npos) << error;
}

TEST(UdpTest, SendingToNobodyIsNotAnError) {
  int port = 0;
  {
    UdpReceiver receiver;
    std::string error;
    ASSERT_TRUE(receiver.Bind({"127.0.0.1", 0}, &error)) << error;
    port = receiver.port();
  }  // closed: nobody listens on `port` now
  UdpSender sender;
  std::string error;
  ASSERT_TRUE(sender.Open({"127.0.0.1", port}, &error)) << error;
  for (int i = 0; i < 5; ++i) EXPECT_TRUE(sender.Send("hello", &error)) << error;
}

std::string FrameText(int frame, double time_s) {
  return R"({"frame": )" + std::to_string(frame) + R"(, "time_s": )" + std::to_string(time_s) +
         R"(, "markers": {"car:M1": [1, 2, 3], "car:M2": null, "car:M3": [4, 5, 6]}})";
}

TEST(FrameSourceTest, UdpSourceCountsMalformedByKindAndLogsOnce) {
  std::ostringstream log;
  FrameSourceOptions options;
  options.labels = {"car:M1", "car:M2", "car:M3"};
  options.log = &log;
  UdpFrameSource source(options);
  std::string error;
  ASSERT_TRUE(source.Bind({"127.0.0.1", 0}, &error)) << error;
  UdpSender sender;
  ASSERT_TRUE(sender.Open({"127.0.0.1", source.port()}, &error)) << error;
  const std::vector<std::string> messages = {
      FrameText(1, 0.01), "garbage", FrameText(2, 0.02), "more garbage",
      R"({"frame": 3, "markers": {}})", FrameText(4, 0.04), "[1]", "garbage again"};
  for (const std::string& m : messages) ASSERT_TRUE(sender.Send(m, &error)) << error;

  std::vector<Frame> frames;
  for (int i = 0; i < 100 && source.stats().messages < 8; ++i) {
    ASSERT_TRUE(source.Poll(0.5, &frames, &error)) << error;
  }
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[0].frame_index, 1);
  EXPECT_EQ(frames[2].frame_index, 4);
  EXPECT_EQ(frames[1].NumSeen(), 2);
  EXPECT_FALSE(source.AtEnd());
  const FrameSourceStats& stats = source.stats();
  EXPECT_EQ(stats.messages, 8);
  EXPECT_EQ(stats.frames, 3);
  EXPECT_EQ(stats.malformed, 5);
  EXPECT_EQ(stats.malformed_by_kind[static_cast<int>(WireErrorKind::kNotJson)], 3);
  EXPECT_EQ(stats.malformed_by_kind[static_cast<int>(WireErrorKind::kBadTime)], 1);
  EXPECT_EQ(stats.malformed_by_kind[static_cast<int>(WireErrorKind::kNotObject)], 1);
  // Logged once per kind: three kinds, three lines, naming the field.
  const std::string text = log.str();
  int lines = 0;
  for (char c : text) lines += c == '\n' ? 1 : 0;
  EXPECT_EQ(lines, 3) << text;
  EXPECT_NE(text.find("(not_json)"), std::string::npos) << text;
  EXPECT_NE(text.find("time_s: missing"), std::string::npos) << text;
  EXPECT_NE(text.find(source.name()), std::string::npos) << text;
}

TEST(FrameSourceTest, FdLineSourceHandlesPartialLinesLongLinesAndEof) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  ASSERT_EQ(::fcntl(fds[1], F_SETFL, O_NONBLOCK), 0);
  FrameSourceOptions options;
  options.labels = {"car:M1", "car:M2", "car:M3"};
  FdLineFrameSource source(options, fds[0], "pipe");
  std::string error;
  std::vector<Frame> frames;

  // Nothing written: Poll returns after the timeout with nothing.
  ASSERT_TRUE(source.Poll(0.02, &frames, &error)) << error;
  EXPECT_TRUE(frames.empty());

  const std::string first = FrameText(1, 0.01) + "\n\n" + FrameText(2, 0.02).substr(0, 20);
  ASSERT_EQ(::write(fds[1], first.data(), first.size()), static_cast<ssize_t>(first.size()));
  ASSERT_TRUE(source.Poll(0.5, &frames, &error)) << error;
  ASSERT_EQ(frames.size(), 1u);  // the second line is not complete yet
  EXPECT_EQ(frames[0].frame_index, 1);

  const std::string rest = FrameText(2, 0.02).substr(20) + "\r\n" +
                           std::string(kMaxWireMessageBytes + 10, 'z') + "\n" +
                           FrameText(3, 0.03);  // the last line has no newline
  size_t written = 0;
  while (written < rest.size()) {
    // The write end is non-blocking: a full pipe is drained by the Poll below.
    const ssize_t n = ::write(fds[1], rest.data() + written, rest.size() - written);
    if (n > 0) written += static_cast<size_t>(n);
    ASSERT_TRUE(source.Poll(0.0, &frames, &error)) << error;
  }
  ::close(fds[1]);
  for (int i = 0; i < 100 && !source.AtEnd(); ++i) {
    ASSERT_TRUE(source.Poll(0.5, &frames, &error)) << error;
  }
  EXPECT_TRUE(source.AtEnd());
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[1].frame_index, 2);
  EXPECT_EQ(frames[2].frame_index, 3);
  EXPECT_EQ(source.stats().malformed, 1);
  EXPECT_EQ(source.stats().malformed_by_kind[static_cast<int>(WireErrorKind::kTooLong)], 1);
  ::close(fds[0]);
}

TEST(FrameSourceTest, PrefixLearnsTheBodyFromTheFirstMessageInSenderOrder) {
  std::istringstream in(
      "not json\n"
      R"({"time_s": 0.0, "markers": {"other:A": [0, 0, 0]}})" "\n"
      R"({"time_s": 0.1, "markers": {"car:Z": [1, 1], "other:A": null, "car:B": null}})" "\n"
      R"({"time_s": 0.2, "markers": {"car:B": [2, 2], "car:Z": [3, 3], "car:Q": [9, 9]}})" "\n");
  std::ostringstream log;
  FrameSourceOptions options;
  options.body_prefix = "car";
  options.log = &log;
  std::string error;
  ASSERT_TRUE(options.IsValid(&error)) << error;
  IstreamLineFrameSource source(options, &in, "text", /*max_lines_per_poll=*/1);
  std::vector<Frame> frames;
  for (int i = 0; i < 10 && !source.AtEnd(); ++i) {
    ASSERT_TRUE(source.Poll(0.0, &frames, &error)) << error;
  }
  ASSERT_TRUE(source.labels_known());
  EXPECT_EQ(source.labels(), (std::vector<std::string>{"car:Z", "car:B"}));
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(*frames[1].marker_world_m[0], Eigen::Vector3d(3, 3, 0));
  EXPECT_EQ(*frames[1].marker_world_m[1], Eigen::Vector3d(2, 2, 0));
  EXPECT_TRUE(source.planar());
  EXPECT_EQ(source.stats().before_body_known, 1);
  EXPECT_EQ(source.stats().malformed, 1);
  EXPECT_EQ(source.stats().unknown_labels, 2);  // other:A, then car:Q
  EXPECT_NE(log.str().find("car:Z car:B"), std::string::npos) << log.str();
}

TEST(FrameSourceTest, OpenFrameSourceValidates) {
  std::unique_ptr<FrameSource> source;
  std::string error;
  FrameSourceOptions options;
  EXPECT_FALSE(OpenFrameSource("-", options, &source, &error));
  EXPECT_NE(error.find("--markers"), std::string::npos) << error;
  options.labels = {"A", "A"};
  EXPECT_FALSE(OpenFrameSource("-", options, &source, &error));
  EXPECT_NE(error.find("twice"), std::string::npos) << error;
  options.labels = {"A", "B"};
  EXPECT_FALSE(OpenFrameSource("file.csv", options, &source, &error));
  EXPECT_NE(error.find("file.csv"), std::string::npos) << error;
  EXPECT_FALSE(OpenFrameSource("udp://127.0.0.1:99999", options, &source, &error));
  EXPECT_NE(error.find("65535"), std::string::npos) << error;
  ASSERT_TRUE(OpenFrameSource("udp://127.0.0.1:0", options, &source, &error)) << error;
  EXPECT_EQ(source->name().rfind("udp://127.0.0.1:", 0), 0u) << source->name();
  ASSERT_TRUE(OpenFrameSource("-", options, &source, &error)) << error;
  EXPECT_EQ(source->name(), "stdin");
}

}  // namespace
}  // namespace mocap
