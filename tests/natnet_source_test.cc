// NatNet over loopback: the emulator's server (NatNetServer) and the client
// (NatNetFrameSource) in one process, and the natnet:// address parser.
#include "mocap/io/natnet_source.h"

#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include "protocol_test_util.h"

namespace mocap {
namespace {

TEST(NatNetUrlTest, ParsesServerPortAndOptions) {
  NatNetAddress address;
  std::string error;
  ASSERT_TRUE(ParseNatNetUrl("natnet://192.168.1.20", &address, &error)) << error;
  EXPECT_EQ(address.host, "192.168.1.20");
  EXPECT_EQ(address.command_port, 1510);
  EXPECT_TRUE(address.multicast_group.empty());
  EXPECT_EQ(address.data_port, 0);
  ASSERT_TRUE(ParseNatNetUrl("natnet://localhost:4000?multicast=239.255.42.99", &address, &error))
      << error;
  EXPECT_EQ(address.command_port, 4000);
  EXPECT_EQ(address.multicast_group, "239.255.42.99");
  EXPECT_EQ(address.data_port, 1511);
  ASSERT_TRUE(ParseNatNetUrl("natnet://h:1?data_port=1600&multicast=224.0.0.1", &address, &error));
  EXPECT_EQ(address.data_port, 1600);
  EXPECT_TRUE(IsNatNetUrl("natnet://x"));
  EXPECT_FALSE(IsNatNetUrl("udp://x:1"));
}

TEST(NatNetUrlTest, RejectsBadAddressesNamingThePart) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"udp://127.0.0.1:9000", "not a NatNet address"},
      {"natnet://", "host is empty"},
      {"natnet://:1510", "host is empty"},
      {"natnet://h:0", "command port 0: give a port in 1..65535"},
      {"natnet://h:65536", "command port 65536 is larger than 65535"},
      {"natnet://h:15x", "command port '15x'"},
      {"natnet://h?multicast=10.0.0.1", "not an IPv4 multicast address"},
      {"natnet://h?data_port=-3", "data_port '-3'"},
      {"natnet://h?multicast=239.255.42.99&interface=eth0", "interface 'eth0' is not an IPv4 address"},
      {"natnet://h?speed=2", "unknown option 'speed'"},
  };
  for (const auto& [url, part] : cases) {
    NatNetAddress address;
    std::string error;
    EXPECT_FALSE(ParseNatNetUrl(url, &address, &error)) << url;
    EXPECT_NE(error.find(part), std::string::npos) << url << " -> " << error;
  }
}

TEST(NatNetMarkerSetsTest, LabelsBecomeMarkerSets) {
  natnet::ModelDefinitions definitions;
  std::vector<std::pair<int, int>> set_and_index;
  std::string error;
  ASSERT_TRUE(MarkerSetsFromLabels({"truck:M1", "cone:A", "truck:M2"}, &definitions,
                                   &set_and_index, &error))
      << error;
  ASSERT_EQ(definitions.marker_sets.size(), 2u);
  EXPECT_EQ(definitions.marker_sets[0].name, "truck");
  EXPECT_EQ(definitions.marker_sets[0].marker_names, (std::vector<std::string>{"M1", "M2"}));
  EXPECT_EQ(set_and_index, (std::vector<std::pair<int, int>>{{0, 0}, {1, 0}, {0, 1}}));
  EXPECT_FALSE(MarkerSetsFromLabels({"truck:M1", "loose"}, &definitions, &set_and_index, &error));
  EXPECT_NE(error.find("'loose' is not SET:MARKER"), std::string::npos) << error;
}

using protocol_test::ProtocolErrors;
using protocol_test::TwoBodies;

struct Loopback {
  std::unique_ptr<NatNetServer> server;
  std::unique_ptr<NatNetFrameSource> source;
  std::ostringstream log;
  natnet::ModelDefinitions definitions;
  std::vector<std::pair<int, int>> set_and_index;

  // A server of `version` on 127.0.0.1:port (0: any free port).
  void StartServer(const natnet::Version& version, int port) {
    std::string error;
    server = std::make_unique<NatNetServer>(version, definitions);
    NatNetAddress address;
    address.host = "127.0.0.1";
    address.command_port = port;
    ASSERT_TRUE(server->Bind(address, &error)) << error;
  }

  // Serves and polls until the client knows the definitions or counts a fault
  // (at most about 3 s); no frame may arrive meanwhile.
  void Handshake() {
    std::string error;
    std::vector<Frame> frames;
    for (int i = 0; i < 300 && !(source->definitions_known() || source->stats().protocol_errors_total > 0); ++i) {
      ASSERT_TRUE(server->Serve(0.005, &error)) << error;
      ASSERT_TRUE(source->Poll(0.005, &frames, &error)) << error;
    }
    EXPECT_TRUE(frames.empty());
  }

  void Start(const Recording& recording, const natnet::Version& version,
             FrameSourceOptions options) {
    std::string error;
    ASSERT_TRUE(MarkerSetsFromLabels(recording.labels(), &definitions, &set_and_index, &error));
    ASSERT_NO_FATAL_FAILURE(StartServer(version, 0));
    NatNetAddress address;
    address.host = "127.0.0.1";
    address.command_port = server->port();
    options.log = &log;
    source = std::make_unique<NatNetFrameSource>(std::move(options));
    ASSERT_TRUE(source->Connect(address, &error)) << error;
    Handshake();
  }

  std::vector<Frame> Send(const std::vector<std::string>& packets) {
    std::string error;
    for (const std::string& packet : packets) EXPECT_TRUE(server->Broadcast(packet, &error)) << error;
    std::vector<Frame> frames;
    for (int i = 0; i < 20; ++i) EXPECT_TRUE(source->Poll(0.005, &frames, &error)) << error;
    return frames;
  }

  std::string FramePacket(const Frame& frame, const natnet::Version& version) const {
    return natnet::MakePacket(
        natnet::kFrameOfData,
        natnet::EncodeFrameOfData(ToNatNetFrame(frame, definitions, set_and_index), version));
  }
};

class NatNetLoopbackTest : public ::testing::TestWithParam<natnet::Version> {};

// Every frame arrives with the capture's frame number and time stamp, the body's
// markers in the body's order, seen ones equal to the recording's rounded to
// float32, missing ones missing; the other body's marker set is ignored and counted.
TEST_P(NatNetLoopbackTest, DeliversTheRecordingFramesToTheBody) {
  const natnet::Version version = GetParam();
  const Recording recording = TwoBodies(60);
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  loop.Start(recording, version, options);
  ASSERT_TRUE(loop.source->definitions_known()) << loop.log.str();
  EXPECT_EQ(loop.source->version().major, version.major);
  std::vector<std::string> packets;
  for (int f = 0; f < recording.num_frames(); ++f) {
    Frame frame = recording.FrameAt(f);
    frame.frame_index = 1000 + f;
    packets.push_back(loop.FramePacket(frame, version));
  }
  const std::vector<Frame> got = loop.Send(packets);
  ASSERT_EQ(got.size(), static_cast<size_t>(recording.num_frames())) << loop.log.str();
  EXPECT_EQ(loop.source->labels(), (std::vector<std::string>{"truck:M1", "truck:M2", "truck:M3"}));
  for (int f = 0; f < recording.num_frames(); ++f) {
    SCOPED_TRACE(f);
    EXPECT_EQ(got[f].frame_index, 1000 + f);
    EXPECT_EQ(got[f].time_s, recording.time_s(f));  // a double on the wire (2.7 and later)
    ASSERT_EQ(got[f].marker_world_m.size(), 3u);
    for (int m = 0; m < 3; ++m) {
      ASSERT_EQ(got[f].marker_world_m[m].has_value(), recording.IsSeen(f, m)) << m;
      if (!recording.IsSeen(f, m)) continue;
      // float32 on the wire: each coordinate is the recording's rounded to float, and
      // within float precision of it. (Compared as floats: building the expected
      // Eigen::Vector3d from three floats gave unrounded x and y under GCC 12 -O3.)
      const Eigen::Vector3d& p = recording.Position(f, m);
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(static_cast<float>((*got[f].marker_world_m[m])[k]), static_cast<float>(p[k]))
            << m << "," << k;
        EXPECT_LE(std::abs((*got[f].marker_world_m[m])[k] - p[k]), 6e-8 * std::abs(p[k]))
            << m << "," << k;
      }
    }
  }
  EXPECT_EQ(loop.source->stats().frames, recording.num_frames());
  EXPECT_EQ(loop.source->stats().unknown_labels, recording.num_frames());  // cone:A, each frame
  EXPECT_EQ(loop.source->stats().protocol_errors_total, 0) << loop.log.str();
}

INSTANTIATE_TEST_SUITE_P(Versions, NatNetLoopbackTest,
                         ::testing::Values(natnet::Version{2, 9, 0, 0}, natnet::Version{3, 0, 0, 0},
                                           natnet::Version{3, 1, 0, 0}),
                         [](const ::testing::TestParamInfo<natnet::Version>& info) {
                           return "NatNet" + std::to_string(info.param.major) + "_" +
                                  std::to_string(info.param.minor);
                         });

// Multicast on the loopback interface: the server sends to the group's data
// port, the client joins the group there (skipped where the system allows no
// multicast on loopback).
TEST(NatNetMulticastTest, FramesReachAClientThatJoinedTheGroup) {
  const Recording recording = TwoBodies(20);
  const natnet::Version version{3, 1, 0, 0};
  natnet::ModelDefinitions definitions;
  std::vector<std::pair<int, int>> set_and_index;
  std::string error;
  ASSERT_TRUE(MarkerSetsFromLabels(recording.labels(), &definitions, &set_and_index, &error));
  NatNetAddress address;
  address.host = "127.0.0.1";
  address.command_port = 0;
  address.multicast_group = "239.255.42.99";
  address.multicast_interface = "127.0.0.1";
  address.data_port = 30000 + ::getpid() % 20000;
  NatNetServer server(version, definitions);
  if (!server.Bind(address, &error)) GTEST_SKIP() << "no multicast on loopback: " << error;
  address.command_port = server.port();
  std::ostringstream log;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  options.log = &log;
  NatNetFrameSource source(options);
  if (!source.Connect(address, &error)) GTEST_SKIP() << "cannot join the group: " << error;
  std::vector<Frame> frames;
  for (int i = 0; i < 300 && !source.definitions_known(); ++i) {
    ASSERT_TRUE(server.Serve(0.005, &error)) << error;
    ASSERT_TRUE(source.Poll(0.005, &frames, &error)) << error;
  }
  ASSERT_TRUE(source.definitions_known()) << log.str();
  EXPECT_EQ(server.num_clients(), 1u);
  for (int f = 0; f < recording.num_frames(); ++f) {
    ASSERT_TRUE(server.Broadcast(
        natnet::MakePacket(natnet::kFrameOfData,
                           natnet::EncodeFrameOfData(
                               ToNatNetFrame(recording.FrameAt(f), definitions, set_and_index),
                               version)),
        &error))
        << error;
  }
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(source.Poll(0.005, &frames, &error)) << error;
  ASSERT_EQ(frames.size(), static_cast<size_t>(recording.num_frames())) << log.str();
  EXPECT_EQ(frames.back().time_s, recording.time_s(recording.num_frames() - 1));
}

TEST(NatNetLoopbackFaultTest, MalformedPacketsAreCountedByKindNeverFatal) {
  const Recording recording = TwoBodies(10);
  const natnet::Version version{3, 1, 0, 0};
  Loopback loop;
  FrameSourceOptions options;
  options.labels = {"truck:M1", "truck:M2", "truck:M3"};
  loop.Start(recording, version, options);
  ASSERT_TRUE(loop.source->definitions_known()) << loop.log.str();
  const std::string valid = loop.FramePacket(recording.FrameAt(0), version);
  natnet::FrameOfData undescribed;
  undescribed.marker_sets.push_back({"ghost", {natnet::Vector3f{1.0f, 2.0f, 3.0f}}});
  const std::vector<Frame> got = loop.Send({
      valid.substr(0, 30),                                             // truncated
      valid + "??",                                                    // oversized
      natnet::MakePacket(natnet::kFrameOfData, valid.substr(4, 40)),   // fields missing: truncated
      natnet::MakePacket(55, ""),                                      // unknown message
      natnet::MakePacket(natnet::kFrameOfData, natnet::EncodeFrameOfData(undescribed, version)),
      loop.FramePacket(recording.FrameAt(1), version),                 // still delivered
  });
  ASSERT_EQ(got.size(), 1u) << loop.log.str();
  EXPECT_EQ(got[0].time_s, recording.time_s(1));
  const FrameSourceStats& stats = loop.source->stats();
  EXPECT_EQ(ProtocolErrors(stats, "truncated"), 2);
  EXPECT_EQ(ProtocolErrors(stats, "oversized"), 1);
  EXPECT_EQ(ProtocolErrors(stats, "unknown_message"), 1);
  EXPECT_EQ(ProtocolErrors(stats, "unknown_model"), 1);
  EXPECT_EQ(stats.protocol_errors_total, 5);
  const std::string log = loop.log.str();
  EXPECT_NE(log.find("marker set 'ghost' with 1 markers is not in the model definitions"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("message id 55"), std::string::npos) << log;
}

// A server that falls silent is counted and connected to again: a new server
// on the same port (a restarted Motive, which has forgotten its clients) gets
// the client back, and its frames arrive.
TEST(NatNetLoopbackFaultTest, ASilentServerIsCountedAndConnectedToAgain) {
  const Recording recording = TwoBodies(10);
  const natnet::Version version{3, 1, 0, 0};
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  loop.Start(recording, version, options);
  ASSERT_TRUE(loop.source->definitions_known()) << loop.log.str();
  ASSERT_EQ(loop.Send({loop.FramePacket(recording.FrameAt(0), version)}).size(), 1u);
  const int port = loop.server->port();
  loop.server.reset();  // the server goes away
  std::vector<Frame> frames;
  std::string error;
  for (int i = 0; i < 50 && loop.source->definitions_known(); ++i) {
    ASSERT_TRUE(loop.source->Poll(0.05, &frames, &error)) << error;
  }
  EXPECT_FALSE(loop.source->definitions_known()) << "silence not noticed";
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "silent_server"), 1) << loop.log.str();
  // The restarted server on the same port. (Not Handshake(): it stops at the
  // first counted fault, and silent_server already is one.)
  ASSERT_NO_FATAL_FAILURE(loop.StartServer(version, port));
  for (int i = 0; i < 400 && !loop.source->definitions_known(); ++i) {
    ASSERT_TRUE(loop.server->Serve(0.005, &error)) << error;
    ASSERT_TRUE(loop.source->Poll(0.005, &frames, &error)) << error;
  }
  ASSERT_TRUE(loop.source->definitions_known()) << loop.log.str();
  const std::vector<Frame> got = loop.Send({loop.FramePacket(recording.FrameAt(1), version)});
  ASSERT_EQ(got.size(), 1u) << loop.log.str();
  EXPECT_EQ(got[0].time_s, recording.time_s(1));
  EXPECT_NE(loop.log.str().find("nothing from the server for"), std::string::npos) << loop.log.str();
}

TEST(NatNetLoopbackFaultTest, AnUnsupportedVersionIsRefusedWithAClearMessage) {
  const Recording recording = TwoBodies(5);
  const natnet::Version announced{4, 1, 0, 0};
  Loopback loop;
  FrameSourceOptions options;
  options.body_prefix = "truck";
  loop.Start(recording, announced, options);
  EXPECT_TRUE(loop.source->version_known());
  EXPECT_FALSE(loop.source->definitions_known());
  const std::vector<Frame> got =
      loop.Send({loop.FramePacket(recording.FrameAt(0), natnet::Version{3, 1, 0, 0})});
  EXPECT_TRUE(got.empty());
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "unsupported_version"), 1);
  EXPECT_EQ(ProtocolErrors(loop.source->stats(), "unknown_model"), 1);  // the frame, dropped
  EXPECT_NE(loop.log.str().find("NatNet version 4.1.0.0 is not supported"), std::string::npos)
      << loop.log.str();
}

// The bundled truck recording's first 400 frames through the emulator's server
// and the client over loopback, then the estimator on the received frames,
// against the same estimator on the frames read from the CSV: the estimates
// are equal up to float32 precision, in both modes. (Offline ticks, so that the
// comparison does not depend on the wall clock: the tool-level run over
// loopback is tests/live_integration_test.cc.)
TEST(NatNetEstimatesTest, EqualTheEstimatesFromTheCsvUpToFloat32) {
  constexpr int kFrames = 400;
  const Recording head = protocol_test::TruckHead(kFrames);
  ASSERT_EQ(head.num_frames(), kFrames);
  const natnet::Version version{3, 1, 0, 0};
  Loopback loop;
  FrameSourceOptions options;
  options.labels = head.labels();
  loop.Start(head, version, options);
  ASSERT_TRUE(loop.source->definitions_known()) << loop.log.str();
  std::vector<Frame> received;
  for (int start = 0; start < kFrames; start += 20) {  // batches that the socket buffer holds
    std::vector<std::string> packets;
    for (int f = start; f < std::min(kFrames, start + 20); ++f) {
      Frame frame = head.FrameAt(f);
      frame.frame_index = f + 1;
      packets.push_back(loop.FramePacket(frame, version));
    }
    const std::vector<Frame> got = loop.Send(packets);
    received.insert(received.end(), got.begin(), got.end());
  }
  ASSERT_EQ(received.size(), static_cast<size_t>(kFrames)) << loop.log.str();
  double max_input_difference_m = 0.0;
  const Recording natnet_recording =
      protocol_test::ReceivedRecording(head, received, &max_input_difference_m);
  // The inputs differ (float32), by at most its rounding of coordinates below 4 m.
  EXPECT_GT(max_input_difference_m, 0.0);
  EXPECT_LT(max_input_difference_m, 4.0 * 1e-7);
  // A double time stamp on the wire (2.7 and later): equal.
  protocol_test::ExpectEstimatesEqualUpToFloat32(head, natnet_recording, 0.0);
}

}  // namespace
}  // namespace mocap
