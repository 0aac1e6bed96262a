// QTM RT over loopback: the emulator's server (QtmServer) and the client
// (QtmFrameSource) in one process, and the qtm:// address parser. The
// tool-level run (mocap_replay -> mocap_estimator) is in
// tests/live_integration_test.cc.
#include "mocap/io/qtm_source.h"

#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include "protocol_test_util.h"

namespace mocap {
namespace {

TEST(QtmUrlTest, ParsesHostPortAndOptions) {
  QtmAddress address;
  std::string error;
  ASSERT_TRUE(ParseQtmUrl("qtm://192.168.1.20", &address, &error)) << error;
  EXPECT_EQ(address.host, "192.168.1.20");
  EXPECT_EQ(address.port, 22223);
  EXPECT_EQ(address.udp_port, 0);
  EXPECT_EQ(address.components, "3D");
  ASSERT_TRUE(ParseQtmUrl("qtm://localhost:22224?udp=6734&components=3D,6D&byte_order=big",
                          &address, &error))
      << error;
  EXPECT_EQ(address.port, 22224);
  EXPECT_EQ(address.udp_port, 6734);
  EXPECT_EQ(address.components, "3D 6D");
  EXPECT_EQ(address.byte_order, ByteOrder::kBigEndian);
  EXPECT_TRUE(IsQtmUrl("qtm://x"));
  EXPECT_FALSE(IsQtmUrl("natnet://x"));
}

TEST(QtmUrlTest, RejectsBadAddressesNamingThePart) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"udp://127.0.0.1:9000", "not a QTM address"},
      {"qtm://", "host is empty"},
      {"qtm://:22223", "host is empty"},
      {"qtm://h:0", "port 0: give a port in 1..65535"},
      {"qtm://h:70000", "port 70000 is larger than 65535"},
      {"qtm://h?udp=x", "udp 'x'"},
      {"qtm://h?components=3D,2D", "component '2D'"},
      {"qtm://h?components=6D", "must include 3D"},
      {"qtm://h?byte_order=middle", "byte_order 'middle'"},
      {"qtm://h?rate=2", "unknown option 'rate'"},
  };
  for (const auto& [url, part] : cases) {
    QtmAddress address;
    std::string error;
    EXPECT_FALSE(ParseQtmUrl(url, &address, &error)) << url;
    EXPECT_NE(error.find(part), std::string::npos) << url << " -> " << error;
  }
}

using protocol_test::ProtocolErrors;
using protocol_test::TwoBodies;

struct Loopback {
  std::vector<std::string> labels;
  std::unique_ptr<QtmServer> server;
  std::unique_ptr<QtmFrameSource> source;
  std::ostringstream log;
  std::vector<Frame> frames;

  void StartServer(int port, qtm::Version max_version = {1, 25},
                   ByteOrder order = ByteOrder::kLittleEndian) {
    std::string error;
    server = std::make_unique<QtmServer>(max_version, labels, order);
    ASSERT_TRUE(server->Bind("127.0.0.1", port, &error)) << error;
  }

  // Serves and polls for about seconds, or until done() holds.
  template <typename Done>
  void Pump(double seconds, Done done) {
    std::string error;
    for (int i = 0; i < static_cast<int>(seconds / 0.01) && !done(); ++i) {
      if (server) {
        ASSERT_TRUE(server->Serve(0.005, &error)) << error;
      }
      ASSERT_TRUE(source->Poll(0.005, &frames, &error)) << error;
    }
  }

  void Start(const std::vector<std::string>& server_labels, FrameSourceOptions options,
             const std::string& url_options = "", qtm::Version max_version = {1, 25},
             ByteOrder order = ByteOrder::kLittleEndian) {
    labels = server_labels;
    ASSERT_NO_FATAL_FAILURE(StartServer(0, max_version, order));
    QtmAddress address;
    std::string error;
    ASSERT_TRUE(ParseQtmUrl("qtm://127.0.0.1:" + std::to_string(server->port()) + url_options,
                            &address, &error))
        << error;
    options.log = &log;
    source = std::make_unique<QtmFrameSource>(std::move(options));
    ASSERT_TRUE(source->Connect(address, &error)) << error;
    Pump(3.0, [&] { return server->num_streaming_clients() == 1 || source->stats().protocol_errors_total > 0; });
    EXPECT_TRUE(frames.empty());
  }

  std::vector<Frame> Send(const std::vector<Frame>& recording_frames) {
    std::string error;
    for (const Frame& frame : recording_frames) {
      EXPECT_TRUE(server->SendFrame(ToQtmData(frame, labels), &error)) << error;
    }
    frames.clear();
    Pump(0.2, [] { return false; });
    return frames;
  }
};

std::vector<Frame> FramesOf(const Recording& recording, int first_number) {
  std::vector<Frame> frames;
  for (int f = 0; f < recording.num_frames(); ++f) {
    frames.push_back(recording.FrameAt(f));
    frames.back().frame_index = first_number + f;
  }
  return frames;
}

// The position the client delivers: the recording's in mm, rounded to float32, back in m.
double OverTheWire(double coordinate_m) {
  return static_cast<double>(static_cast<float>(coordinate_m * 1e3)) * 1e-3;
}

void ExpectDelivered(const Recording& recording, const std::vector<Frame>& got, int first_number) {
  ASSERT_EQ(got.size(), static_cast<size_t>(recording.num_frames()));
  for (int f = 0; f < recording.num_frames(); ++f) {
    SCOPED_TRACE(f);
    EXPECT_EQ(got[f].frame_index, first_number + f);
    EXPECT_NEAR(got[f].time_s, recording.time_s(f), 0.5e-6);  // microseconds on the wire
    ASSERT_EQ(got[f].marker_world_m.size(), 3u);
    for (int m = 0; m < 3; ++m) {
      ASSERT_EQ(got[f].marker_world_m[m].has_value(), recording.IsSeen(f, m)) << m;
      if (!recording.IsSeen(f, m)) continue;
      const Eigen::Vector3d& p = recording.Position(f, m);
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR((*got[f].marker_world_m[m])[k], OverTheWire(p[k]), 1e-15) << m << "," << k;
        EXPECT_LE(std::abs((*got[f].marker_world_m[m])[k] - p[k]), 1.2e-7 * std::abs(p[k]) + 1e-12);
      }
    }
  }
}

class QtmLoopbackTest : public ::testing::TestWithParam<std::string> {};

// Every frame arrives with QTM's frame number and time stamp, the body's
// markers in the body's order, seen ones equal to the recording's in mm
// rounded to float32, missing ones missing; the other body's label is ignored
// and counted. In both byte orders, over TCP and over UDP.
TEST_P(QtmLoopbackTest, DeliversTheRecordingFramesToTheBody) {
  const std::string variant = GetParam();
  const Recording recording = TwoBodies(60);
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  const ByteOrder order = variant == "big_endian" ? ByteOrder::kBigEndian : ByteOrder::kLittleEndian;
  const std::string url_options =
      variant == "udp" ? "?udp=" + std::to_string(30000 + ::getpid() % 20000)
                       : variant == "all_components" ? "?components=3D,3DNoLabels,6D" : "";
  loop.Start(recording.labels(), options, url_options, {1, 25}, order);
  ASSERT_TRUE(loop.source->streaming()) << loop.log.str();
  EXPECT_EQ(loop.source->server_labels(), recording.labels());
  const std::vector<Frame> got = loop.Send(FramesOf(recording, 1000));
  ASSERT_NO_FATAL_FAILURE(ExpectDelivered(recording, got, 1000)) << loop.log.str();
  EXPECT_EQ(loop.source->labels(), (std::vector<std::string>{"truck:M1", "truck:M2", "truck:M3"}));
  EXPECT_EQ(loop.source->stats().frames, recording.num_frames());
  EXPECT_EQ(loop.source->stats().unknown_labels, recording.num_frames());  // cone:A, each frame
  EXPECT_EQ(loop.source->stats().protocol_errors_total, 0) << loop.log.str();
  EXPECT_NE(loop.log.str().find("RT protocol 1.24, 4 labelled markers"), std::string::npos)
      << loop.log.str();
}

INSTANTIATE_TEST_SUITE_P(Variants, QtmLoopbackTest,
                         ::testing::Values("little_endian", "big_endian", "udp", "all_components"));

TEST(QtmLoopbackFaultTest, MalformedPacketsAreCountedByKindNeverFatal) {
  const Recording recording = TwoBodies(10);
  Loopback loop;
  FrameSourceOptions options;
  options.labels = {"truck:M1", "truck:M2", "truck:M3"};
  loop.Start(recording.labels(), options);
  ASSERT_TRUE(loop.source->streaming()) << loop.log.str();
  const ByteOrder le = ByteOrder::kLittleEndian;
  const qtm::DataPacket data = ToQtmData(recording.FrameAt(0), recording.labels());
  const std::string payload = qtm::EncodeData(data, le);
  qtm::DataPacket fewer = data;
  fewer.markers_mm.pop_back();
  std::string error;
  for (const std::string& packet : {
           qtm::MakePacket(qtm::kData, payload.substr(0, payload.size() - 6), le),  // truncated
           qtm::MakePacket(qtm::kData, payload + "??", le),                          // oversized
           qtm::MakeTextPacket(77, "what", le),                                      // unknown type
           qtm::MakePacket(qtm::kData, qtm::EncodeData(fewer, le), le),              // unknown model
           qtm::MakeTextPacket(qtm::kError, "QTM is not measuring", le),             // server error
           qtm::MakePacket(qtm::kEvent, std::string(1, '\x03'), le),                 // harmless
       }) {
    ASSERT_TRUE(loop.server->SendRaw(packet, &error)) << error;
  }
  std::vector<Frame> got = loop.Send({recording.FrameAt(1)});
  ASSERT_EQ(got.size(), 1u) << loop.log.str();
  EXPECT_EQ(got[0].time_s, 3.01);
  const FrameSourceStats& stats = loop.source->stats();
  EXPECT_EQ(ProtocolErrors(stats, "truncated"), 1);
  EXPECT_EQ(ProtocolErrors(stats, "oversized"), 1);
  EXPECT_EQ(ProtocolErrors(stats, "unknown_message"), 1);
  EXPECT_EQ(ProtocolErrors(stats, "unknown_model"), 1);
  EXPECT_EQ(ProtocolErrors(stats, "server_error"), 1);
  EXPECT_EQ(stats.protocol_errors_total, 5);
  const std::string log = loop.log.str();
  EXPECT_NE(log.find("3 3D markers, the parameters name 4 labels"), std::string::npos) << log;
  EXPECT_NE(log.find("packet type 77"), std::string::npos) << log;
  EXPECT_NE(log.find("'QTM is not measuring'"), std::string::npos) << log;
  // An impossible header cannot be followed on TCP: counted, connected again, frames resume.
  ASSERT_TRUE(loop.server->SendRaw(std::string("\x04\0\0\0\x03\0\0\0", 8), &error));  // size 4
  loop.Pump(0.5, [&] { return ProtocolErrors(loop.source->stats(), "bad_value") > 0; });
  loop.Pump(2.0, [&] { return loop.server->num_streaming_clients() == 1 && loop.source->streaming(); });
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "bad_value"), 1) << loop.log.str();
  got = loop.Send({recording.FrameAt(2)});
  ASSERT_EQ(got.size(), 1u) << loop.log.str();
  EXPECT_EQ(loop.source->connections(), 2);
}

TEST(QtmLoopbackFaultTest, AnUnsupportedVersionIsRefusedWithAClearMessage) {
  const Recording recording = TwoBodies(5);
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  loop.Start(recording.labels(), options, "", /*max_version=*/{1, 20});
  EXPECT_FALSE(loop.source->streaming());
  EXPECT_EQ(loop.server->num_streaming_clients(), 0u);
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "unsupported_version"), 1);
  EXPECT_NE(loop.log.str().find("the server refused RT protocol version 1.24: 'Version NOT supported'"),
            std::string::npos)
      << loop.log.str();
  // Never fatal: it asks again after the back-off, and is refused again.
  loop.Pump(2.5, [&] { return ProtocolErrors(loop.source->stats(), "unsupported_version") >= 2; });
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "unsupported_version"), 2);
  EXPECT_TRUE(loop.frames.empty());
}

// A server that restarts: the client counts the lost connection, connects to
// the new server on the same port (with back-off) and its frames arrive.
TEST(QtmLoopbackFaultTest, AServerRestartIsCountedAndConnectedToAgain) {
  const Recording recording = TwoBodies(10);
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  loop.Start(recording.labels(), options);
  ASSERT_EQ(loop.Send({recording.FrameAt(0)}).size(), 1u) << loop.log.str();
  const int port = loop.server->port();
  loop.server.reset();  // QTM goes away
  loop.Pump(1.0, [&] { return ProtocolErrors(loop.source->stats(), "connection_lost") > 0; });
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "connection_lost"), 1) << loop.log.str();
  EXPECT_FALSE(loop.source->streaming());
  ASSERT_NO_FATAL_FAILURE(loop.StartServer(port));  // and comes back on its port
  loop.Pump(5.0, [&] { return loop.server->num_streaming_clients() == 1; });
  ASSERT_EQ(loop.server->num_streaming_clients(), 1u) << loop.log.str();
  const std::vector<Frame> got = loop.Send({recording.FrameAt(1)});
  ASSERT_EQ(got.size(), 1u) << loop.log.str();
  EXPECT_EQ(got[0].time_s, recording.time_s(1));
  EXPECT_EQ(loop.source->connections(), 2);
}

// A server that keeps the connection but falls silent: counted after 2 s,
// connected to again, and the frames that follow arrive.
TEST(QtmLoopbackFaultTest, ASilentServerIsCountedAndConnectedToAgain) {
  const Recording recording = TwoBodies(10);
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  loop.Start(recording.labels(), options);
  ASSERT_EQ(loop.Send({recording.FrameAt(0)}).size(), 1u) << loop.log.str();
  loop.Pump(3.0, [&] { return ProtocolErrors(loop.source->stats(), "silent_server") > 0; });
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "silent_server"), 1) << loop.log.str();
  EXPECT_NE(loop.log.str().find("nothing from the server for 2."), std::string::npos) << loop.log.str();
  loop.Pump(3.0, [&] { return loop.source->streaming() && loop.server->num_streaming_clients() == 1; });
  ASSERT_TRUE(loop.source->streaming()) << loop.log.str();
  const std::vector<Frame> got = loop.Send({recording.FrameAt(1)});
  ASSERT_EQ(got.size(), 1u) << loop.log.str();
  EXPECT_EQ(loop.source->connections(), 2);
}

// The emulator's server as a raw TCP client sees it: the greeting, the answers
// to each command, and StreamFrames FrequencyDivisor:2 sending every second frame.
TEST(QtmServerTest, AnswersTheCommandsAndHonoursTheFrequencyDivisor) {
  const Recording recording = TwoBodies(10);
  QtmServer server({1, 25}, recording.labels(), ByteOrder::kLittleEndian);
  std::string error;
  ASSERT_TRUE(server.Bind("127.0.0.1", 0, &error)) << error;
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(server.port()));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)), 0);
  std::string buffer;
  // Serves until `count` packets have arrived (at most 2 s); their types and texts.
  auto receive = [&](size_t count) {
    std::vector<std::pair<uint32_t, std::string>> packets;
    for (int i = 0; i < 200 && packets.size() < count; ++i) {
      EXPECT_TRUE(server.Serve(0.005, &error)) << error;
      char chunk[4096];
      const ssize_t n = ::recv(fd, chunk, sizeof(chunk), MSG_DONTWAIT);
      if (n > 0) buffer.append(chunk, static_cast<size_t>(n));
      while (true) {
        bool complete = false;
        uint32_t type = 0;
        std::string payload;
        qtm::ErrorKind kind;
        EXPECT_TRUE(qtm::TakePacket(&buffer, ByteOrder::kLittleEndian, &complete, &type, &payload,
                                    &kind, &error));
        if (!complete) break;
        packets.emplace_back(type, type == qtm::kData ? payload : qtm::PayloadText(payload));
      }
    }
    return packets;
  };
  auto command = [&](const std::string& text) {
    const std::string packet = qtm::MakeTextPacket(qtm::kCommand, text, ByteOrder::kLittleEndian);
    EXPECT_EQ(::send(fd, packet.data(), packet.size(), 0), static_cast<ssize_t>(packet.size()));
    return receive(1);
  };
  using Answers = std::vector<std::pair<uint32_t, std::string>>;
  EXPECT_EQ(receive(1), (Answers{{qtm::kCommand, "QTM RT Interface connected"}}));
  EXPECT_EQ(command("Version 1.30"), (Answers{{qtm::kError, "Version NOT supported"}}));
  EXPECT_EQ(command("Version 1.7"), (Answers{{qtm::kError, "Version NOT supported"}}));
  EXPECT_EQ(command("Version 1.19"), (Answers{{qtm::kCommand, "Version set to 1.19"}}));
  EXPECT_EQ(command("ByteOrder"), (Answers{{qtm::kCommand, "Byte order is little endian"}}));
  const Answers parameters = command("GetParameters 3D");
  ASSERT_EQ(parameters.size(), 1u);
  EXPECT_EQ(parameters[0].first, qtm::kXml);
  std::vector<std::string> labels;
  ASSERT_TRUE(qtm::Parse3dLabels(parameters[0].second, &labels, &error)) << error;
  EXPECT_EQ(labels, recording.labels());
  EXPECT_EQ(command("StreamFrames FrequencyDivisor:2 Analog")[0].first, qtm::kError);
  EXPECT_EQ(command("Calibrate")[0].first, qtm::kError);
  const std::string start = qtm::MakeTextPacket(qtm::kCommand, "StreamFrames FrequencyDivisor:2 3D 6D",
                                                ByteOrder::kLittleEndian);
  ASSERT_EQ(::send(fd, start.data(), start.size(), 0), static_cast<ssize_t>(start.size()));
  for (int i = 0; i < 20 && server.num_streaming_clients() == 0; ++i) server.Serve(0.01, &error);
  ASSERT_EQ(server.num_streaming_clients(), 1u);
  for (int f = 0; f < 10; ++f) {
    Frame frame = recording.FrameAt(f);
    frame.frame_index = f;
    ASSERT_TRUE(server.SendFrame(ToQtmData(frame, recording.labels()), &error)) << error;
  }
  const Answers data = receive(5);
  ASSERT_EQ(data.size(), 5u);
  for (size_t i = 0; i < data.size(); ++i) {
    ASSERT_EQ(data[i].first, qtm::kData);
    qtm::DataPacket packet;
    qtm::ErrorKind kind;
    ASSERT_TRUE(qtm::DecodeData(data[i].second, ByteOrder::kLittleEndian, &packet, &kind, &error)) << error;
    EXPECT_EQ(packet.frame_number, 2 * i);  // frames 0, 2, 4, 6, 8
    EXPECT_TRUE(packet.has_3d && packet.has_6d && !packet.has_3d_no_labels);
    ASSERT_EQ(packet.bodies.size(), 2u);  // truck and cone
    EXPECT_EQ(packet.markers_mm.size(), 4u);
  }
  const std::string stop = qtm::MakeTextPacket(qtm::kCommand, "StreamFrames Stop", ByteOrder::kLittleEndian);
  ASSERT_EQ(::send(fd, stop.data(), stop.size(), 0), static_cast<ssize_t>(stop.size()));
  for (int i = 0; i < 20 && server.num_streaming_clients() == 1; ++i) server.Serve(0.01, &error);
  EXPECT_EQ(server.num_streaming_clients(), 0u);
  ::close(fd);
}

// The bundled truck recording's first 400 frames through the emulator's server
// and the client over loopback, then the estimator on the received frames,
// against the same estimator on the frames read from the CSV: the estimates
// are equal up to float32 precision (of millimetres), in both modes.
TEST(QtmEstimatesTest, EqualTheEstimatesFromTheCsvUpToFloat32) {
  constexpr int kFrames = 400;
  const Recording head = protocol_test::TruckHead(kFrames);
  ASSERT_EQ(head.num_frames(), kFrames);
  Loopback loop;
  FrameSourceOptions options;
  options.labels = head.labels();
  loop.Start(head.labels(), options);
  ASSERT_TRUE(loop.source->streaming()) << loop.log.str();
  const std::vector<Frame> received = loop.Send(FramesOf(head, 1));
  ASSERT_EQ(received.size(), static_cast<size_t>(kFrames)) << loop.log.str();
  double max_input_difference_m = 0.0;
  const Recording qtm_recording =
      protocol_test::ReceivedRecording(head, received, &max_input_difference_m);
  // float32 of millimetres below 4000 mm: at most 2^-12 mm (and a double rounding) per coordinate.
  EXPECT_GT(max_input_difference_m, 0.0);
  EXPECT_LT(max_input_difference_m, 4.0 * 1e-7);
  // Time stamps in whole microseconds.
  protocol_test::ExpectEstimatesEqualUpToFloat32(head, qtm_recording, 0.5e-6);
}

}  // namespace
}  // namespace mocap
