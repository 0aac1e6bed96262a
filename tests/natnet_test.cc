// The NatNet packet codec (mocap/io/natnet.h).
//
// Source of the bytes in the decode tests: no captured Motive packet that we
// could cite (from the vendor's documentation or an open project's test data)
// was found, so the packets below are built by hand, field by field, in this
// file, from the layout that the NatNet SDK's PacketClient sample documents
// (NatNet 3.1 PacketClient.cpp, as republished in the open project
// vkotaru/NatNetSDKCrossplatform, src/PacketClientHelper.cpp: frame of data
// and data descriptions, with the version conditions of each field). The
// builder below writes little-endian integers and floats one by one; it does
// not call the encoder, so that a misreading shared by the encoder and the
// decoder would show here as a failure.
#include "mocap/io/natnet.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace mocap {
namespace natnet {
namespace {

// Little-endian bytes, one field at a time.
class Bytes {
 public:
  Bytes& U8(uint8_t v) {
    s_.push_back(static_cast<char>(v));
    return *this;
  }
  Bytes& U16(uint16_t v) { return U8(v & 0xff).U8(v >> 8); }
  Bytes& U32(uint32_t v) { return U16(v & 0xffff).U16(v >> 16); }
  Bytes& U64(uint64_t v) { return U32(static_cast<uint32_t>(v)).U32(static_cast<uint32_t>(v >> 32)); }
  Bytes& I32(int32_t v) { return U32(static_cast<uint32_t>(v)); }
  Bytes& F32(float v) {
    uint32_t raw;
    std::memcpy(&raw, &v, 4);
    return U32(raw);
  }
  Bytes& F64(double v) {
    uint64_t raw;
    std::memcpy(&raw, &v, 8);
    return U64(raw);
  }
  Bytes& Str(const std::string& text) {
    s_.append(text);
    return U8(0);
  }
  const std::string& str() const { return s_; }

 private:
  std::string s_;
};

const Version kV31{3, 1, 0, 0};
const Version kV30{3, 0, 0, 0};
const Version kV29{2, 9, 0, 0};
const Version kV25{2, 5, 0, 0};

// A NatNet 3.1 frame: marker set "truck" (M1 seen, M2 occluded = zeros), one
// unlabelled marker, rigid body 7, no skeletons, one labelled marker, no force
// plates or devices, timecode, timestamp, the three clock stamps, params, end.
std::string HandBuiltFrame31() {
  Bytes b;
  b.I32(4242);                                             // frame number
  b.I32(1);                                                // marker set count
  b.Str("truck");                                          // marker set name
  b.I32(2);                                                // its marker count
  b.F32(0.5f).F32(1.25f).F32(0.0625f);                     // M1 x, y, z (m)
  b.F32(0.0f).F32(0.0f).F32(0.0f);                         // M2: occluded
  b.I32(1);                                                // unlabelled marker count
  b.F32(-1.0f).F32(2.0f).F32(3.0f);                        // its position
  b.I32(1);                                                // rigid body count
  b.I32(7);                                                // rigid body id
  b.F32(0.1f).F32(0.2f).F32(0.3f);                         // position
  b.F32(0.0f).F32(0.0f).F32(0.6f).F32(0.8f);               // qx, qy, qz, qw
  b.F32(0.00025f);                                         // mean marker error
  b.U16(0x01);                                             // params: tracking valid
  b.I32(0);                                                // skeleton count
  b.I32(1);                                                // labelled marker count
  b.I32((3 << 16) | 2);                                    // id: model 3, marker 2
  b.F32(0.5f).F32(1.25f).F32(0.0625f);                     // position
  b.F32(0.014f);                                           // size
  b.U16(0x01);                                             // params: occluded
  b.F32(0.0002f);                                          // residual
  b.I32(0);                                                // force plate count
  b.I32(0);                                                // device count
  b.U32(0x01020304).U32(5);                                // timecode, subframe
  b.F64(42.125);                                           // timestamp (s)
  b.U64(111).U64(222).U64(333);                            // mid-exposure, received, transmit
  b.U16(0x02);                                             // frame params: models changed
  b.I32(0);                                                // end of data tag
  return b.str();
}

TEST(NatNetDecodeTest, HandBuiltFrameOfData31) {
  FrameOfData frame;
  ErrorKind kind;
  std::string error;
  ASSERT_TRUE(DecodeFrameOfData(HandBuiltFrame31(), kV31, &frame, &kind, &error)) << error;
  EXPECT_EQ(frame.frame_number, 4242);
  ASSERT_EQ(frame.marker_sets.size(), 1u);
  EXPECT_EQ(frame.marker_sets[0].name, "truck");
  ASSERT_EQ(frame.marker_sets[0].positions_m.size(), 2u);
  EXPECT_EQ(frame.marker_sets[0].positions_m[0].x, 0.5f);
  EXPECT_EQ(frame.marker_sets[0].positions_m[0].y, 1.25f);
  EXPECT_EQ(frame.marker_sets[0].positions_m[0].z, 0.0625f);
  EXPECT_FALSE(IsUnseenMarker(frame.marker_sets[0].positions_m[0]));
  EXPECT_TRUE(IsUnseenMarker(frame.marker_sets[0].positions_m[1]));
  ASSERT_EQ(frame.unlabeled_markers_m.size(), 1u);
  EXPECT_EQ(frame.unlabeled_markers_m[0].x, -1.0f);
  ASSERT_EQ(frame.rigid_bodies.size(), 1u);
  EXPECT_EQ(frame.rigid_bodies[0].id, 7);
  EXPECT_EQ(frame.rigid_bodies[0].position_m.z, 0.3f);
  EXPECT_EQ(frame.rigid_bodies[0].q_xyzw[2], 0.6f);
  EXPECT_EQ(frame.rigid_bodies[0].q_xyzw[3], 0.8f);
  EXPECT_EQ(frame.rigid_bodies[0].mean_error_m, 0.00025f);
  EXPECT_TRUE(frame.rigid_bodies[0].tracking_valid);
  EXPECT_EQ(frame.skeletons, 0);
  ASSERT_EQ(frame.labeled_markers.size(), 1u);
  EXPECT_EQ(frame.labeled_markers[0].id >> 16, 3);
  EXPECT_EQ(frame.labeled_markers[0].id & 0xffff, 2);
  EXPECT_EQ(frame.labeled_markers[0].size_m, 0.014f);
  EXPECT_EQ(frame.labeled_markers[0].params, 1);
  EXPECT_EQ(frame.labeled_markers[0].residual_m, 0.0002f);
  EXPECT_EQ(frame.timecode, 0x01020304u);
  EXPECT_EQ(frame.timecode_subframe, 5u);
  EXPECT_EQ(frame.timestamp_s, 42.125);
  EXPECT_EQ(frame.params, 2);
}

// NatNet 2.9 (Motive 1.9): rigid bodies repeat their markers (positions, ids,
// sizes), a software latency precedes the timecode, no device list (2.11), no
// marker residual and no clock stamps (3.0).
TEST(NatNetDecodeTest, HandBuiltFrameOfData29) {
  Bytes b;
  b.I32(17);                                   // frame number
  b.I32(1).Str("wand").I32(1);                 // one marker set "wand" of one marker
  b.F32(1.0f).F32(2.0f).F32(3.0f);
  b.I32(0);                                    // unlabelled markers
  b.I32(1);                                    // rigid bodies
  b.I32(2);                                    // id
  b.F32(4.0f).F32(5.0f).F32(6.0f);             // position
  b.F32(0.0f).F32(0.0f).F32(0.0f).F32(1.0f);   // orientation
  b.I32(2);                                    // its marker count
  b.F32(1).F32(1).F32(1).F32(2).F32(2).F32(2); // their positions
  b.I32(10).I32(11);                           // their ids
  b.F32(0.01f).F32(0.01f);                     // their sizes
  b.F32(0.001f);                               // mean error
  b.U16(0x00);                                 // params: not tracked
  b.I32(0);                                    // skeletons (2.1)
  b.I32(1);                                    // labelled markers (2.3)
  b.I32(9).F32(7.0f).F32(8.0f).F32(9.0f).F32(0.02f).U16(0);  // id, position, size, params (2.6)
  b.I32(1);                                    // force plates (2.9)
  b.I32(1).I32(2);                             // plate 1, two channels
  b.I32(1).F32(10.0f);                         // channel 0: one sample
  b.I32(2).F32(11.0f).F32(12.0f);              // channel 1: two samples
  b.F32(0.004f);                               // software latency (before 3.0)
  b.U32(0).U32(0);                             // timecode
  b.F64(0.17);                                 // timestamp, double since 2.7
  b.U16(0x01);                                 // params (2.6): recording
  b.I32(0);                                    // end of data
  FrameOfData frame;
  ErrorKind kind;
  std::string error;
  ASSERT_TRUE(DecodeFrameOfData(b.str(), kV29, &frame, &kind, &error)) << error;
  EXPECT_EQ(frame.frame_number, 17);
  ASSERT_EQ(frame.marker_sets.size(), 1u);
  EXPECT_EQ(frame.marker_sets[0].positions_m[0].z, 3.0f);
  ASSERT_EQ(frame.rigid_bodies.size(), 1u);
  EXPECT_FALSE(frame.rigid_bodies[0].tracking_valid);
  EXPECT_EQ(frame.rigid_bodies[0].mean_error_m, 0.001f);
  ASSERT_EQ(frame.labeled_markers.size(), 1u);
  EXPECT_EQ(frame.labeled_markers[0].position_m.y, 8.0f);
  EXPECT_EQ(frame.force_plates, 1);
  EXPECT_EQ(frame.timestamp_s, 0.17);
  EXPECT_EQ(frame.params, 1);
  // The same bytes read as 3.1 are misaligned: an error, not garbage values.
  EXPECT_FALSE(DecodeFrameOfData(b.str(), kV31, &frame, &kind, &error));
}

// NatNet 3.0 data descriptions: a marker set, a rigid body with its markers
// (3.0), a skeleton of one bone, a camera.
TEST(NatNetDecodeTest, HandBuiltModelDefinitions30) {
  Bytes b;
  b.I32(4);                                          // description count
  b.I32(0).Str("truck").I32(3).Str("M1").Str("M2").Str("M3");  // marker set
  b.I32(1).Str("truck").I32(1).I32(-1);              // rigid body: name, id, parent
  b.F32(0).F32(0).F32(0);                            // offset
  b.I32(2);                                          // its markers (3.0)
  b.F32(0.1f).F32(0).F32(0).F32(0).F32(0.1f).F32(0); // positions
  b.I32(0).I32(0);                                   // required active labels
  b.I32(2).Str("walker").I32(5).I32(1);              // skeleton: name, id, one bone
  b.Str("hip").I32(1).I32(0).F32(0).F32(1).F32(0);   // bone: name, id, parent, offset
  b.I32(5).Str("cam1");                              // camera: name
  b.F32(1).F32(2).F32(3).F32(0).F32(0).F32(0).F32(1);  // position, orientation
  ModelDefinitions definitions;
  ErrorKind kind;
  std::string error;
  ASSERT_TRUE(DecodeModelDefinitions(b.str(), kV30, &definitions, &kind, &error)) << error;
  ASSERT_EQ(definitions.marker_sets.size(), 1u);
  EXPECT_EQ(definitions.marker_sets[0].name, "truck");
  EXPECT_EQ(definitions.marker_sets[0].marker_names,
            (std::vector<std::string>{"M1", "M2", "M3"}));
  EXPECT_EQ(definitions.rigid_bodies, 1);
  EXPECT_EQ(definitions.skeletons, 1);
  EXPECT_EQ(definitions.other_descriptions, 1);
}

TEST(NatNetDecodeTest, HandBuiltServerInfo) {
  Bytes b;
  std::string name = "Motive";
  name.resize(kNameBytes, '\0');
  for (char c : name) b.U8(static_cast<uint8_t>(c));  // szName[256]
  b.U8(2).U8(2).U8(0).U8(0);                           // application version 2.2.0.0
  b.U8(3).U8(1).U8(0).U8(0);                           // NatNet version 3.1.0.0
  b.U64(10000000).U16(1511).U8(1).U8(239).U8(255).U8(42).U8(99);  // 3.x connection info
  const std::string packet = Bytes().U16(kServerInfo).U16(static_cast<uint16_t>(b.str().size())).str() + b.str();
  uint16_t id = 0;
  std::string payload, error;
  ErrorKind kind;
  ASSERT_TRUE(SplitPacket(packet, &id, &payload, &kind, &error)) << error;
  EXPECT_EQ(id, kServerInfo);
  ServerInfo info;
  ASSERT_TRUE(DecodeServerInfo(payload, &info, &kind, &error)) << error;
  EXPECT_EQ(info.application, "Motive");
  EXPECT_EQ(info.natnet.major, 3);
  EXPECT_EQ(info.natnet.minor, 1);
  ASSERT_TRUE(info.has_connection_info);
  EXPECT_EQ(info.data_port, 1511);
  EXPECT_TRUE(info.multicast);
  EXPECT_EQ(info.multicast_group[0], 239);
  EXPECT_EQ(info.multicast_group[3], 99);
}

FrameOfData SampleFrame(std::mt19937* rng) {
  std::uniform_real_distribution<float> coordinate(-3.0f, 3.0f);
  FrameOfData frame;
  frame.frame_number = 123456;
  frame.marker_sets.push_back({"truck", {}});
  for (int m = 0; m < 3; ++m) {
    frame.marker_sets[0].positions_m.push_back({coordinate(*rng), coordinate(*rng), coordinate(*rng)});
  }
  frame.marker_sets.push_back({"all", {{coordinate(*rng), 1.0f, 2.0f}}});
  frame.unlabeled_markers_m.push_back({coordinate(*rng), coordinate(*rng), coordinate(*rng)});
  RigidBodyFrame body;
  body.id = 3;
  body.position_m = {coordinate(*rng), coordinate(*rng), coordinate(*rng)};
  body.q_xyzw = {{0.0f, 0.6f, 0.0f, 0.8f}};
  body.mean_error_m = 0.0005f;
  body.tracking_valid = false;
  frame.rigid_bodies.push_back(body);
  LabeledMarkerFrame marker;
  marker.id = (1 << 16) | 3;
  marker.position_m = {coordinate(*rng), coordinate(*rng), coordinate(*rng)};
  marker.size_m = 0.012f;
  marker.params = 4;
  marker.residual_m = 0.0003f;
  frame.labeled_markers.push_back(marker);
  frame.timecode = 77;
  frame.timecode_subframe = 1;
  frame.timestamp_s = 1234.0078125;  // exact in a float as well
  frame.params = 1;
  return frame;
}

TEST(NatNetRoundTripTest, FramesOfEveryLayout) {
  std::mt19937 rng(16);
  const FrameOfData sent = SampleFrame(&rng);
  for (const Version& version : {Version{2, 0, 0, 0}, Version{2, 5, 0, 0}, Version{2, 7, 0, 0},
                                 kV29, Version{2, 11, 0, 0}, kV30, kV31}) {
    SCOPED_TRACE(version.ToString());
    const std::string packet = MakePacket(kFrameOfData, EncodeFrameOfData(sent, version));
    uint16_t id = 0;
    std::string payload, error;
    ErrorKind kind;
    ASSERT_TRUE(SplitPacket(packet, &id, &payload, &kind, &error)) << error;
    EXPECT_EQ(id, kFrameOfData);
    FrameOfData got;
    ASSERT_TRUE(DecodeFrameOfData(payload, version, &got, &kind, &error)) << error;
    EXPECT_EQ(got.frame_number, sent.frame_number);
    ASSERT_EQ(got.marker_sets.size(), 2u);
    for (size_t s = 0; s < 2; ++s) {
      EXPECT_EQ(got.marker_sets[s].name, sent.marker_sets[s].name);
      ASSERT_EQ(got.marker_sets[s].positions_m.size(), sent.marker_sets[s].positions_m.size());
      for (size_t m = 0; m < got.marker_sets[s].positions_m.size(); ++m) {
        EXPECT_EQ(got.marker_sets[s].positions_m[m].x, sent.marker_sets[s].positions_m[m].x);
        EXPECT_EQ(got.marker_sets[s].positions_m[m].y, sent.marker_sets[s].positions_m[m].y);
        EXPECT_EQ(got.marker_sets[s].positions_m[m].z, sent.marker_sets[s].positions_m[m].z);
      }
    }
    ASSERT_EQ(got.unlabeled_markers_m.size(), 1u);
    EXPECT_EQ(got.unlabeled_markers_m[0].y, sent.unlabeled_markers_m[0].y);
    ASSERT_EQ(got.rigid_bodies.size(), 1u);
    EXPECT_EQ(got.rigid_bodies[0].position_m.x, sent.rigid_bodies[0].position_m.x);
    EXPECT_EQ(got.rigid_bodies[0].q_xyzw, sent.rigid_bodies[0].q_xyzw);
    // Fields that older layouts lack keep their defaults.
    EXPECT_EQ(got.rigid_bodies[0].tracking_valid, !version.AtLeast(2, 6));
    EXPECT_EQ(got.labeled_markers.size(), version.AtLeast(2, 3) ? 1u : 0u);
    if (version.AtLeast(2, 3)) {
      EXPECT_EQ(got.labeled_markers[0].id, sent.labeled_markers[0].id);
      EXPECT_EQ(got.labeled_markers[0].position_m.z, sent.labeled_markers[0].position_m.z);
      EXPECT_EQ(got.labeled_markers[0].residual_m, version.major >= 3 ? 0.0003f : 0.0f);
    }
    EXPECT_EQ(got.timecode, sent.timecode);
    EXPECT_EQ(got.timestamp_s, sent.timestamp_s);
    EXPECT_EQ(got.params, version.AtLeast(2, 6) ? 1 : 0);
  }
}

TEST(NatNetRoundTripTest, ModelDefinitionsAndServerInfo) {
  ModelDefinitions sent;
  sent.marker_sets.push_back({"truck", {"M1", "M2", "M3"}});
  sent.marker_sets.push_back({"WheelchairL", {"Marker1"}});
  for (const Version& version : {kV25, kV29, kV30, kV31}) {
    ModelDefinitions got;
    ErrorKind kind;
    std::string error;
    ASSERT_TRUE(DecodeModelDefinitions(EncodeModelDefinitions(sent, version), version, &got, &kind,
                                       &error))
        << error;
    ASSERT_EQ(got.marker_sets.size(), 2u);
    EXPECT_EQ(got.marker_sets[1].name, "WheelchairL");
    EXPECT_EQ(got.marker_sets[0].marker_names, sent.marker_sets[0].marker_names);
  }
  ServerInfo info;
  info.application = "mocap_replay";
  info.natnet = kV30;
  info.has_connection_info = true;
  info.data_port = 1511;
  ServerInfo got;
  ErrorKind kind;
  std::string error;
  const std::string payload = EncodeServerInfo(info);
  EXPECT_EQ(payload.size(), kSenderBytes + 15);
  ASSERT_TRUE(DecodeServerInfo(payload, &got, &kind, &error)) << error;
  EXPECT_EQ(got.application, "mocap_replay");
  EXPECT_EQ(got.natnet.major, 3);
  EXPECT_EQ(got.data_port, 1511);
  // A 2.x sSender alone (264 bytes) has no connection info.
  ASSERT_TRUE(DecodeServerInfo(payload.substr(0, kSenderBytes), &got, &kind, &error)) << error;
  EXPECT_FALSE(got.has_connection_info);
}

TEST(NatNetMalformedTest, EveryTruncationIsATruncatedError) {
  const std::string payload = HandBuiltFrame31();
  for (size_t length = 0; length < payload.size(); ++length) {
    FrameOfData frame;
    ErrorKind kind = ErrorKind::kUnknownMessage;
    std::string error;
    ASSERT_FALSE(DecodeFrameOfData(payload.substr(0, length), kV31, &frame, &kind, &error))
        << length;
    EXPECT_EQ(kind, ErrorKind::kTruncated) << length << ": " << error;
    EXPECT_NE(error.find("at byte"), std::string::npos) << error;
  }
}

TEST(NatNetMalformedTest, BytesAfterTheLastFieldOrTheDeclaredPayload) {
  FrameOfData frame;
  ErrorKind kind;
  std::string error;
  EXPECT_FALSE(DecodeFrameOfData(HandBuiltFrame31() + "xyz", kV31, &frame, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kOversized);
  EXPECT_NE(error.find("3 bytes after the last field"), std::string::npos) << error;

  const std::string packet = MakePacket(kFrameOfData, HandBuiltFrame31());
  uint16_t id;
  std::string payload;
  EXPECT_FALSE(SplitPacket(packet + "!", &id, &payload, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kOversized);
  EXPECT_NE(error.find("header byte count"), std::string::npos) << error;
  EXPECT_FALSE(SplitPacket(packet.substr(0, packet.size() - 1), &id, &payload, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kTruncated);
  EXPECT_FALSE(SplitPacket("\x07", &id, &payload, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kTruncated);
  EXPECT_NE(error.find("header"), std::string::npos) << error;
}

TEST(NatNetMalformedTest, UnsupportedVersionsAreRefusedByName) {
  for (const Version& version : {Version{4, 0, 0, 0}, Version{4, 1, 0, 0}, Version{3, 2, 0, 0},
                                 Version{1, 4, 0, 0}, Version{0, 0, 0, 0}}) {
    FrameOfData frame;
    ModelDefinitions definitions;
    ErrorKind kind = ErrorKind::kTruncated;
    std::string error;
    EXPECT_FALSE(DecodeFrameOfData(HandBuiltFrame31(), version, &frame, &kind, &error));
    EXPECT_EQ(kind, ErrorKind::kUnsupportedVersion);
    EXPECT_NE(error.find("NatNet version " + version.ToString() + " is not supported"),
              std::string::npos)
        << error;
    EXPECT_FALSE(DecodeModelDefinitions("", version, &definitions, &kind, &error));
    EXPECT_EQ(kind, ErrorKind::kUnsupportedVersion);
  }
  std::string error;
  EXPECT_TRUE(IsSupportedVersion(kV25, &error));
  EXPECT_TRUE(IsSupportedVersion(kV31, &error));
}

TEST(NatNetMalformedTest, ImpossibleCountsNamesAndTypes) {
  FrameOfData frame;
  ModelDefinitions definitions;
  ErrorKind kind;
  std::string error;
  // A negative marker set count.
  EXPECT_FALSE(DecodeFrameOfData(Bytes().I32(1).I32(-2).str(), kV31, &frame, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kBadValue);
  EXPECT_NE(error.find("marker set count at byte 4: -2 is negative"), std::string::npos) << error;
  // A count far larger than the packet (no allocation of 2^31 items).
  EXPECT_FALSE(DecodeFrameOfData(Bytes().I32(1).I32(0x7fffffff).str(), kV31, &frame, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kTruncated);
  EXPECT_NE(error.find("do not fit"), std::string::npos) << error;
  // A name without its NUL, and one longer than 255 bytes.
  EXPECT_FALSE(DecodeFrameOfData(Bytes().I32(1).I32(1).Str("").str().substr(0, 8) + "abcdefgh",
                                 kV31, &frame, &kind, &error));
  EXPECT_NE(error.find("marker set name at byte 8: the name has no terminating NUL"),
            std::string::npos)
      << error;
  EXPECT_FALSE(DecodeFrameOfData(Bytes().I32(1).I32(1).Str(std::string(300, 'n')).I32(0).str(),
                                 kV31, &frame, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kBadValue);
  EXPECT_NE(error.find("longer than 255"), std::string::npos) << error;
  // A description type that no version defines.
  EXPECT_FALSE(DecodeModelDefinitions(Bytes().I32(1).I32(42).Str("x").str(), kV31, &definitions,
                                      &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kBadValue);
  EXPECT_NE(error.find("unknown description type 42"), std::string::npos) << error;
  // A non-finite timestamp.
  std::string nan_frame = HandBuiltFrame31();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const size_t timestamp_at = nan_frame.size() - 4 - 2 - 24 - 8;
  std::memcpy(&nan_frame[timestamp_at], &nan, 8);
  EXPECT_FALSE(DecodeFrameOfData(nan_frame, kV31, &frame, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kBadValue);
  EXPECT_NE(error.find("timestamp"), std::string::npos) << error;
}

// Random bytes and random damage to a valid frame: an error or a frame, never
// a crash (the fuzz target tests/fuzz/natnet_fuzz.cc explores far more).
TEST(NatNetMalformedTest, RandomDamageNeverCrashes) {
  std::mt19937 rng(1510);
  const std::string valid = HandBuiltFrame31();
  int rejected = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    std::string bytes = valid;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = static_cast<char>(rng() % 256);
    FrameOfData frame;
    ErrorKind kind;
    std::string error;
    if (!DecodeFrameOfData(bytes, kV31, &frame, &kind, &error)) {
      ++rejected;
      EXPECT_FALSE(error.empty());
    }
  }
  // Flipped counts and names are caught; flipped coordinates are not errors.
  EXPECT_GT(rejected, 100);
  EXPECT_LT(rejected, 2000);
}

}  // namespace
}  // namespace natnet
}  // namespace mocap
