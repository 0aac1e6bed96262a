// The QTM RT packet codec (mocap/io/qtm.h).
//
// Bytes from public sources (tests/data/qtm/README.md names them): a data
// packet payload that the open Go client mlveggo/qualisys-go builds in its
// tests, and the GetParameters 3D XML of Qualisys' C++ SDK's test data. The
// other packets here are built by hand, field by field (Bytes below writes
// integers and floats one at a time; it does not call the encoder), from the
// layout the protocol documents and the SDKs read (qualisys_cpp_sdk
// RTPacket.cpp, qualisys_python_sdk qtm_rt/packet.py), so that a misreading
// shared by the encoder and the decoder shows as a failure.
#include "mocap/io/qtm.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace mocap {
namespace qtm {
namespace {

const std::string kDataDir = std::string(MOCAP_SOURCE_DIR) + "/tests/data/qtm/";

// Bytes one field at a time, in either byte order.
class Bytes {
 public:
  explicit Bytes(bool big_endian = false) : big_(big_endian) {}
  Bytes& U(uint64_t v, int size) {
    for (int i = 0; i < size; ++i) {
      const int shift = big_ ? 8 * (size - 1 - i) : 8 * i;
      s_.push_back(static_cast<char>((v >> shift) & 0xff));
    }
    return *this;
  }
  Bytes& U16(uint16_t v) { return U(v, 2); }
  Bytes& U32(uint32_t v) { return U(v, 4); }
  Bytes& I64(int64_t v) { return U(static_cast<uint64_t>(v), 8); }
  Bytes& F32(float v) {
    uint32_t raw;
    std::memcpy(&raw, &v, 4);
    return U32(raw);
  }
  Bytes& Raw(const std::string& text) {
    s_ += text;
    return *this;
  }
  const std::string& str() const { return s_; }
  size_t size() const { return s_.size(); }

 private:
  bool big_;
  std::string s_;
};

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string FromHex(const std::string& hex) {
  std::string bytes;
  std::string digits;
  for (char c : hex) {
    if (std::isxdigit(static_cast<unsigned char>(c))) digits.push_back(c);
  }
  for (size_t i = 0; i + 1 < digits.size(); i += 2) {
    bytes.push_back(static_cast<char>(std::stoi(digits.substr(i, 2), nullptr, 16)));
  }
  return bytes;
}

const float kNaN = std::numeric_limits<float>::quiet_NaN();

// A data payload: timestamp, frame, 3 components: 3D (two markers, the second
// not seen), 3DNoLabels (one), 6D (one body).
std::string HandBuiltData(bool big_endian) {
  Bytes b(big_endian);
  b.I64(12345678901LL).U32(777).U32(3);
  b.U32(8 + 8 + 2 * 12).U32(1).U32(2).U16(3).U16(4);  // 3D: size, type, count, drop, out of sync
  b.F32(512.5f).F32(-1204.25f).F32(81.0f);
  b.F32(kNaN).F32(kNaN).F32(kNaN);
  b.U32(8 + 8 + 16).U32(2).U32(1).U16(3).U16(4);      // 3DNoLabels
  b.F32(1.0f).F32(2.0f).F32(3.0f).U32(99);
  b.U32(8 + 8 + 48).U32(5).U32(1).U16(3).U16(4);      // 6D
  b.F32(10.0f).F32(20.0f).F32(30.0f);
  for (int i = 0; i < 9; ++i) b.F32(i % 4 == 0 ? 1.0f : 0.0f);
  return b.str();
}

void ExpectHandBuilt(const DataPacket& p) {
  EXPECT_EQ(p.timestamp_us, 12345678901LL);
  EXPECT_EQ(p.frame_number, 777u);
  ASSERT_TRUE(p.has_3d);
  EXPECT_EQ(p.drop_rate_2d, 3);
  EXPECT_EQ(p.out_of_sync_rate_2d, 4);
  ASSERT_EQ(p.markers_mm.size(), 2u);
  EXPECT_EQ(p.markers_mm[0].x, 512.5f);
  EXPECT_EQ(p.markers_mm[0].y, -1204.25f);
  EXPECT_EQ(p.markers_mm[0].z, 81.0f);
  EXPECT_FALSE(IsUnseenMarker(p.markers_mm[0]));
  EXPECT_TRUE(IsUnseenMarker(p.markers_mm[1]));
  ASSERT_TRUE(p.has_3d_no_labels);
  ASSERT_EQ(p.unlabelled_mm.size(), 1u);
  EXPECT_EQ(p.unlabelled_mm[0].id, 99u);
  EXPECT_EQ(p.unlabelled_mm[0].position_mm.z, 3.0f);
  ASSERT_TRUE(p.has_6d);
  ASSERT_EQ(p.bodies.size(), 1u);
  EXPECT_EQ(p.bodies[0].position_mm.y, 20.0f);
  EXPECT_EQ(p.bodies[0].rotation[0], 1.0f);
  EXPECT_EQ(p.bodies[0].rotation[1], 0.0f);
  EXPECT_EQ(p.bodies[0].rotation[8], 1.0f);
  EXPECT_EQ(p.other_components, 0);
}

TEST(QtmPublicBytesTest, DecodesTheDataPayloadOfTheGoClientsTest) {
  const std::string payload = FromHex(ReadFile(kDataDir + "qualisys_go_data_payload.hex"));
  ASSERT_EQ(payload.size(), 80u);
  DataPacket packet;
  ErrorKind kind;
  std::string error;
  ASSERT_TRUE(DecodeData(payload, ByteOrder::kLittleEndian, &packet, &kind, &error)) << error;
  // What the source's test asserts: timestamp 1234, frame 42, 3 markers, a skeleton component.
  EXPECT_EQ(packet.timestamp_us, 1234);
  EXPECT_EQ(packet.frame_number, 42u);
  ASSERT_TRUE(packet.has_3d);
  ASSERT_EQ(packet.markers_mm.size(), 3u);
  EXPECT_EQ(packet.drop_rate_2d, 1);
  EXPECT_EQ(packet.out_of_sync_rate_2d, 2);
  for (const Vector3f& m : packet.markers_mm) {
    EXPECT_EQ(m.x, 0.0f);
    EXPECT_FALSE(IsUnseenMarker(m));  // 0 is a position; NaN means not seen
  }
  EXPECT_EQ(packet.other_components, 1);  // the skeleton, skipped
  EXPECT_FALSE(packet.has_6d);
  // The encoder writes the same 3D component (the first 68 bytes, count 1 instead of 2).
  DataPacket only_3d = packet;
  const std::string encoded = EncodeData(only_3d, ByteOrder::kLittleEndian);
  std::string expected = payload.substr(0, 68);
  expected[12] = 1;
  EXPECT_EQ(encoded, expected);
}

TEST(QtmPublicBytesTest, ReadsTheLabelsOfTheCppSdksParameters) {
  std::vector<std::string> labels;
  std::string error;
  ASSERT_TRUE(Parse3dLabels(ReadFile(kDataDir + "cpp_sdk_3d_parameters.xml"), &labels, &error))
      << error;
  EXPECT_EQ(labels, (std::vector<std::string>{"VF_LeftShoulder", "VF_Spine", "Table - 4"}));
}

TEST(QtmDecodeTest, HandBuiltDataInBothByteOrders) {
  for (bool big : {false, true}) {
    SCOPED_TRACE(big);
    const ByteOrder order = big ? ByteOrder::kBigEndian : ByteOrder::kLittleEndian;
    DataPacket packet;
    ErrorKind kind;
    std::string error;
    ASSERT_TRUE(DecodeData(HandBuiltData(big), order, &packet, &kind, &error)) << error;
    ExpectHandBuilt(packet);
    // The encoder writes exactly the hand-built bytes (NaN bits aside: both quiet NaN).
    EXPECT_EQ(EncodeData(packet, order), HandBuiltData(big));
  }
}

TEST(QtmDecodeTest, TheGreetingAndItsByteOrder) {
  // size = 8 + text + NUL (the Python SDK's RTCommand "<II%dsc"), type 1 (command).
  const std::string greeting = "QTM RT Interface connected";
  const std::string little = Bytes().U32(8 + 26 + 1).U32(1).Raw(greeting).Raw(std::string(1, '\0')).str();
  const std::string big = Bytes(true).U32(8 + 26 + 1).U32(1).Raw(greeting).Raw(std::string(1, '\0')).str();
  EXPECT_EQ(MakeTextPacket(kCommand, kGreeting, ByteOrder::kLittleEndian), little);
  EXPECT_EQ(MakeTextPacket(kCommand, kGreeting, ByteOrder::kBigEndian), big);
  ByteOrder order = ByteOrder::kBigEndian;
  ASSERT_TRUE(DetectByteOrder(little, &order));
  EXPECT_EQ(order, ByteOrder::kLittleEndian);
  ASSERT_TRUE(DetectByteOrder(big, &order));
  EXPECT_EQ(order, ByteOrder::kBigEndian);
  EXPECT_FALSE(DetectByteOrder("HTTP/1.1 200 OK\r\n", &order));
  uint32_t type = 99;
  std::string payload, error;
  ErrorKind kind;
  ASSERT_TRUE(SplitPacket(big, ByteOrder::kBigEndian, &type, &payload, &kind, &error)) << error;
  EXPECT_EQ(type, kCommand);
  EXPECT_EQ(PayloadText(payload), greeting);
}

TEST(QtmDecodeTest, TakePacketFollowsAStreamByteByByte) {
  const std::string a = MakeTextPacket(kCommand, "Version set to 1.24", ByteOrder::kLittleEndian);
  const std::string b = MakePacket(kData, HandBuiltData(false), ByteOrder::kLittleEndian);
  const std::string stream = a + b;
  std::string buffer;
  std::vector<uint32_t> types;
  for (char c : stream) {
    buffer.push_back(c);
    bool complete = false;
    uint32_t type = 0;
    std::string payload, error;
    ErrorKind kind;
    ASSERT_TRUE(TakePacket(&buffer, ByteOrder::kLittleEndian, &complete, &type, &payload, &kind, &error));
    if (complete) types.push_back(type);
  }
  EXPECT_EQ(types, (std::vector<uint32_t>{kCommand, kData}));
  EXPECT_TRUE(buffer.empty());
  // An impossible header: the stream cannot be followed.
  std::string bad = Bytes().U32(4).U32(1).str();
  bool complete = true;
  uint32_t type = 0;
  std::string payload, error;
  ErrorKind kind = ErrorKind::kTruncated;
  EXPECT_FALSE(TakePacket(&bad, ByteOrder::kLittleEndian, &complete, &type, &payload, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kBadValue);
  std::string huge = Bytes().U32(0x7fffffff).U32(3).str();
  EXPECT_FALSE(TakePacket(&huge, ByteOrder::kLittleEndian, &complete, &type, &payload, &kind, &error));
  EXPECT_EQ(kind, ErrorKind::kOversized);
  EXPECT_NE(error.find("larger than"), std::string::npos) << error;
}

TEST(QtmDecodeTest, EveryTruncationIsAClearError) {
  const std::string payload = HandBuiltData(false);
  for (size_t length = 0; length < payload.size(); ++length) {
    DataPacket packet;
    ErrorKind kind = ErrorKind::kUnknownMessage;
    std::string error;
    EXPECT_FALSE(DecodeData(payload.substr(0, length), ByteOrder::kLittleEndian, &packet, &kind, &error))
        << length;
    EXPECT_TRUE(kind == ErrorKind::kTruncated || kind == ErrorKind::kOversized) << length << ": " << error;
    EXPECT_FALSE(error.empty()) << length;
  }
}

TEST(QtmDecodeTest, MalformedComponentsNameTheFieldAndOffset) {
  struct Case {
    std::string payload;
    ErrorKind kind;
    std::string message;
  };
  const std::vector<Case> cases = {
      {HandBuiltData(false) + "xyz", ErrorKind::kOversized, "data packet: 3 bytes after the last field"},
      {Bytes().I64(1).U32(1).U32(1).U32(4).U32(1).str(), ErrorKind::kBadValue,
       "size 4 is smaller than its 8-byte header"},
      {Bytes().I64(1).U32(1).U32(1).U32(400).U32(1).U32(0).str(), ErrorKind::kTruncated,
       "size 400 is larger than"},
      // 3D component claiming 5 markers, carrying 1: must not read into the next component
      {Bytes().I64(1).U32(1).U32(2).U32(8 + 8 + 12).U32(1).U32(5).U16(0).U16(0).F32(1).F32(2).F32(3)
           .U32(8 + 8).U32(5).U32(0).U16(0).U16(0).str(),
       ErrorKind::kTruncated, "5 items of 12 bytes do not fit in its 12 bytes"},
      // a 3D component with bytes after its markers
      {Bytes().I64(1).U32(1).U32(1).U32(8 + 8 + 16).U32(1).U32(1).U16(0).U16(0).F32(1).F32(2).F32(3)
           .U32(0).str(),
       ErrorKind::kOversized, "3D component: 4 bytes after the last field"},
      {Bytes().I64(1).U32(1).U32(2).U32(16).U32(1).U32(0).U16(0).U16(0).U32(16).U32(1).U32(0).U16(0).U16(0).str(),
       ErrorKind::kBadValue, "a second component of type 1"},
      {Bytes().I64(1).U32(1).U32(1000).str(), ErrorKind::kTruncated, "component count 1000"},
  };
  for (const Case& c : cases) {
    DataPacket packet;
    ErrorKind kind = ErrorKind::kUnknownMessage;
    std::string error;
    EXPECT_FALSE(DecodeData(c.payload, ByteOrder::kLittleEndian, &packet, &kind, &error)) << c.message;
    EXPECT_EQ(kind, c.kind) << c.message << " -> " << error;
    EXPECT_NE(error.find(c.message), std::string::npos) << error;
  }
}

TEST(QtmDecodeTest, UnknownComponentsAreSkippedWhole) {
  const std::string payload = Bytes().I64(5).U32(6).U32(2)
                                  .U32(8 + 5).U32(14).Raw("image").                 // an image component
                                  U32(8 + 8 + 12).U32(1).U32(1).U16(0).U16(0).F32(7).F32(8).F32(9).str();
  DataPacket packet;
  ErrorKind kind;
  std::string error;
  ASSERT_TRUE(DecodeData(payload, ByteOrder::kLittleEndian, &packet, &kind, &error)) << error;
  EXPECT_EQ(packet.other_components, 1);
  ASSERT_EQ(packet.markers_mm.size(), 1u);
  EXPECT_EQ(packet.markers_mm[0].z, 9.0f);
}

TEST(QtmRoundTripTest, RandomPacketsEncodeAndDecodeBitForBit) {
  std::mt19937 rng(16);
  std::uniform_real_distribution<float> coordinate(-5000.0f, 5000.0f);
  for (int trial = 0; trial < 200; ++trial) {
    DataPacket p;
    p.timestamp_us = static_cast<int64_t>(rng()) * 1000 + trial;
    p.frame_number = static_cast<uint32_t>(rng());
    p.has_3d = trial % 2 == 0;
    p.has_3d_no_labels = trial % 3 == 0;
    p.has_6d = trial % 5 == 0;
    p.drop_rate_2d = static_cast<uint16_t>(rng());
    p.out_of_sync_rate_2d = static_cast<uint16_t>(rng());
    if (p.has_3d) {
      for (int m = 0; m < static_cast<int>(rng() % 20); ++m) {
        p.markers_mm.push_back(m % 4 == 3 ? Vector3f{kNaN, kNaN, kNaN}
                                          : Vector3f{coordinate(rng), coordinate(rng), coordinate(rng)});
      }
    }
    if (p.has_3d_no_labels) p.unlabelled_mm.push_back({{coordinate(rng), 1.0f, 2.0f}, static_cast<uint32_t>(rng())});
    if (p.has_6d) p.bodies.push_back({{coordinate(rng), 0.0f, 0.0f}, {1, 0, 0, 0, 1, 0, 0, 0, 1}});
    for (ByteOrder order : {ByteOrder::kLittleEndian, ByteOrder::kBigEndian}) {
      const std::string packet = MakePacket(kData, EncodeData(p, order), order);
      uint32_t type;
      std::string payload, error;
      ErrorKind kind;
      ASSERT_TRUE(SplitPacket(packet, order, &type, &payload, &kind, &error)) << error;
      DataPacket back;
      ASSERT_TRUE(DecodeData(payload, order, &back, &kind, &error)) << error;
      EXPECT_EQ(back.timestamp_us, p.timestamp_us);
      EXPECT_EQ(back.frame_number, p.frame_number);
      ASSERT_EQ(back.markers_mm.size(), p.markers_mm.size());
      for (size_t m = 0; m < p.markers_mm.size(); ++m) {
        EXPECT_EQ(std::memcmp(&back.markers_mm[m], &p.markers_mm[m], sizeof(Vector3f)), 0);
      }
      EXPECT_EQ(EncodeData(back, order), EncodeData(p, order));
    }
  }
}

TEST(QtmParametersTest, LabelsRoundTripWithEscapes) {
  const std::vector<std::string> labels = {"truck:M1", "a<b>&\"c'", "Table - 4"};
  std::vector<std::string> back;
  std::string error;
  ASSERT_TRUE(Parse3dLabels(Make3dParametersXml(labels, {1, 24}), &back, &error)) << error;
  EXPECT_EQ(back, labels);
  EXPECT_NE(Make3dParametersXml(labels, {1, 24}).find("<QTM_Parameters_Ver_1.24>"), std::string::npos);
}

TEST(QtmParametersTest, MalformedParametersAreRefusedWithAMessage) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"<QTM_Parameters_Ver_1.24><General/></QTM_Parameters_Ver_1.24>", "no <The_3D>"},
      {"<The_3D><Label><Name>A</Name></Label></The_3D>", "no <Labels> count"},
      {"<The_3D><Labels>two</Labels></The_3D>", "is not a count"},
      {"<The_3D><Labels>2</Labels><Label><Name>A</Name></Label></The_3D>", "says 2 labels"},
      {"<The_3D><Labels>1</Labels><Label><RGBColor>1</RGBColor></Label></The_3D>", "has no <Name>"},
  };
  for (const auto& [xml, part] : cases) {
    std::vector<std::string> labels;
    std::string error;
    EXPECT_FALSE(Parse3dLabels(xml, &labels, &error)) << xml;
    EXPECT_NE(error.find(part), std::string::npos) << xml << " -> " << error;
  }
}

TEST(QtmVersionTest, ParsesAndRangeChecks) {
  Version v;
  ASSERT_TRUE(ParseVersion("1.24", &v));
  EXPECT_EQ(v.major, 1);
  EXPECT_EQ(v.minor, 24);
  for (const char* bad : {"", "1", "1.", "1.2.3", "a.b", "-1.2", "1.24 "}) {
    EXPECT_FALSE(ParseVersion(bad, &v)) << bad;
  }
  std::string error;
  EXPECT_TRUE(IsSupportedVersion({1, 8}, &error));
  EXPECT_TRUE(IsSupportedVersion({1, 24}, &error));
  EXPECT_FALSE(IsSupportedVersion({1, 7}, &error));
  EXPECT_NE(error.find("1.7 is not supported (supported: 1.8 to 1.26)"), std::string::npos) << error;
  EXPECT_FALSE(IsSupportedVersion({2, 0}, &error));
}

}  // namespace
}  // namespace qtm
}  // namespace mocap
