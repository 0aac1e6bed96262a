// Malformed C3D input: every case must fail with a message that names the file
// and what is wrong (offset, parameter, frame). Cases are made by corrupting a
// valid file from the writer, or built byte by byte. The reader recovers from
// damaged parameter records and from parameters that the header can stand in
// for (tests/c3d_quirks_test.cc); the cases here also take the header's
// equivalent away, so that the points cannot be located.

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include "mocap/io/c3d.h"
#include "c3d_test_util.h"

namespace mocap {
namespace {

constexpr char kName[] = "bad_input.c3d";

// A valid Intel float file from the writer: 3 markers, 4 frames, mm, 100 Hz.
std::vector<uint8_t> ValidFile() {
  Recording r({"a", "b", "c"}, 100.0);
  for (int f = 0; f < 4; ++f) {
    r.AddFrame(f / 100.0);
    for (int m = 0; m < 3; ++m) r.SetPosition(f, m, Eigen::Vector3d(0.1 * m, 0.2, 0.3 + f));
  }
  const std::string path =
      ::testing::TempDir() + "/c3d_malformed_" + std::to_string(::getpid()) + ".c3d";
  std::string error;
  EXPECT_TRUE(WriteC3d(r, path, C3dWriteOptions(), &error)) << error;
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::remove(path.c_str());
  return bytes;
}

// Offset of the record named `name` of the group named `group` (Intel file),
// found by walking the records independently of the reader.
size_t FindRecord(const std::vector<uint8_t>& bytes, const std::string& group,
                  const std::string& name) {
  const size_t begin = (static_cast<size_t>(bytes[0]) - 1) * 512 + 4;
  int group_id = 0;
  for (size_t pos = begin; pos + 4 < bytes.size();) {
    const int length = std::abs(static_cast<int8_t>(bytes[pos]));
    if (length == 0) break;
    const int id = static_cast<int8_t>(bytes[pos + 1]);
    const std::string record(bytes.begin() + pos + 2, bytes.begin() + pos + 2 + length);
    if (id < 0 && record == group) group_id = -id;
    if (id > 0 && id == group_id && record == name) return pos;
    const size_t offset_pos = pos + 2 + length;
    const int next = bytes[offset_pos] | (bytes[offset_pos + 1] << 8);
    if (next == 0) break;
    pos = offset_pos + next;
  }
  ADD_FAILURE() << "no record " << group << ":" << name;
  return 0;
}

// Offset of the first data byte of a parameter record.
size_t DataOffset(const std::vector<uint8_t>& bytes, size_t record) {
  const size_t length = std::abs(static_cast<int8_t>(bytes[record]));
  const size_t body = record + 2 + length + 2;
  return body + 2 + bytes[body + 1];
}

void PutU16(std::vector<uint8_t>* bytes, size_t offset, int value) {
  (*bytes)[offset] = static_cast<uint8_t>(value & 0xFF);
  (*bytes)[offset + 1] = static_cast<uint8_t>((value >> 8) & 0xFF);
}
void PutF32(std::vector<uint8_t>* bytes, size_t offset, float value) {
  std::memcpy(bytes->data() + offset, &value, 4);
}

// File offsets of header fields (Intel): word 5 (last frame), words 7-8 (POINT:SCALE),
// word 9 (data start block), words 11-12 (POINT:RATE).
constexpr size_t kHeaderLastFrame = 8;
constexpr size_t kHeaderScale = 12;
constexpr size_t kHeaderDataStart = 16;
constexpr size_t kHeaderRate = 20;

// Expects the reader to fail with a message naming the file and containing every `part`.
void ExpectRejected(const std::vector<uint8_t>& bytes, const std::vector<std::string>& parts) {
  Recording recording;
  std::string error;
  EXPECT_FALSE(ReadC3dFromMemory(bytes.data(), bytes.size(), kName, &recording, &error));
  EXPECT_EQ(error.rfind(std::string(kName) + ": ", 0), 0u) << error;
  for (const std::string& part : parts) {
    EXPECT_NE(error.find(part), std::string::npos) << "'" << part << "' not in: " << error;
  }
}

// Hand-built Intel file: POINT group with the given parameters (added by the test):
// C3dBuilder (c3d_test_util.h) with the small file these tests corrupt: two
// float points, two frames, the parameters in two blocks from block 2.
class Builder : public c3d_test_util::C3dBuilder {
 public:
  Builder() : C3dBuilder(84) {}
  using C3dBuilder::Int16;
  void Int16(int group, const std::string& name, int value) {
    C3dBuilder::Int16(group, name, std::vector<int>{value});
  }
  // A POINT group that is valid except for what the test changes: `skip` omits a parameter.
  void StandardPoint(const std::string& skip = "") {
    Group(1, "POINT");
    if (skip != "USED") Int16(1, "USED", 2);
    if (skip != "SCALE") Float(1, "SCALE", -1.0f);
    if (skip != "RATE") Float(1, "RATE", 100.0f);
    if (skip != "DATA_START") Int16(1, "DATA_START", 4);
    if (skip != "FRAMES") Int16(1, "FRAMES", 2);
    if (skip != "LABELS") Strings(1, "LABELS", {"L1", "L2"}, 2);
    if (skip != "UNITS") Strings(1, "UNITS", {"mm"}, 2);
  }
  // Header (parameters at block 2, two blocks; header scale and rate 0, so
  // the parameters alone give them), parameters, two frames of two float points.
  std::vector<uint8_t> Build() const {
    std::vector<uint8_t> frames;
    for (int i = 0; i < 2 * 2; ++i) {
      for (float v : {1.0f, 2.0f, 3.0f, 0.0f}) enc.F32(v, &frames);
    }
    std::vector<uint8_t> file = C3dBuilder::Build(frames, 2, 1, 2, 0.0f, 0.0f);
    file.resize(512 * 4, 0);
    return file;
  }
};

TEST(C3dMalformedTest, ValidBaselinesAreAccepted) {
  // The corruptions below start from these; they must be valid to begin with.
  for (const std::vector<uint8_t>& bytes : {ValidFile(), [] {
         Builder b;
         b.StandardPoint();
         return b.Build();
       }()}) {
    Recording recording;
    std::string error;
    EXPECT_TRUE(ReadC3dFromMemory(bytes.data(), bytes.size(), kName, &recording, &error)) << error;
    EXPECT_GE(recording.num_frames(), 2);
  }
}

TEST(C3dMalformedTest, EmptyFile) { ExpectRejected({}, {"empty"}); }

TEST(C3dMalformedTest, TruncatedHeader) {
  std::vector<uint8_t> bytes = ValidFile();
  bytes.resize(300);
  ExpectRejected(bytes, {"truncated header", "300 bytes"});
}

TEST(C3dMalformedTest, WrongKeyByte) {
  std::vector<uint8_t> bytes = ValidFile();
  bytes[1] = 0x51;
  ExpectRejected(bytes, {"offset 1", "0x51", "0x50"});
}

TEST(C3dMalformedTest, ParameterBlockPointerPastEnd) {
  std::vector<uint8_t> bytes = ValidFile();
  bytes[0] = 200;
  ExpectRejected(bytes, {"parameter block pointer", "block 200", "past the end"});
}

TEST(C3dMalformedTest, ParameterBlockZero) {
  std::vector<uint8_t> bytes = ValidFile();
  bytes[0] = 0;
  ExpectRejected(bytes, {"offset 0", "is 0"});
}

TEST(C3dMalformedTest, ParameterSectionTruncated) {
  std::vector<uint8_t> bytes = ValidFile();
  bytes.resize(512 + 200);
  ExpectRejected(bytes, {"POINT:DATA_START = block 4", "header word 9 = block 4",
                         "past the end of the file (712 bytes)", "cannot be located"});
}

TEST(C3dMalformedTest, BadProcessorByte) {
  std::vector<uint8_t> bytes = ValidFile();
  bytes[512 + 3] = 83;
  ExpectRejected(bytes, {"processor type 83", "offset 515"});
}

TEST(C3dMalformedTest, RecordOffsetOutsideSectionAndNoRateInTheHeader) {
  // The walk ends with POINT:USED; the header's rate would stand in for POINT:RATE.
  std::vector<uint8_t> bytes = ValidFile();
  const size_t record = FindRecord(bytes, "POINT", "USED");
  PutU16(&bytes, record + 2 + 4, 30000);
  PutF32(&bytes, kHeaderRate, 0.0f);
  ExpectRejected(bytes, {"POINT:RATE is missing",
                         "read only up to offset " + std::to_string(record),
                         "header words 11-12 = 0 Hz is not a positive finite frame rate"});
}

TEST(C3dMalformedTest, RecordOffsetTooSmallAndNoScaleInTheHeader) {
  std::vector<uint8_t> bytes = ValidFile();
  const size_t record = FindRecord(bytes, "POINT", "USED");
  PutU16(&bytes, record + 2 + 4, 0xFFF0);  // negative
  PutF32(&bytes, kHeaderScale, 0.0f);
  ExpectRejected(bytes, {"POINT:SCALE is missing",
                         "read only up to offset " + std::to_string(record),
                         "header words 7-8 = 0 is invalid"});
}

TEST(C3dMalformedTest, NoPointGroupAndNoDataStartInTheHeader) {
  std::vector<uint8_t> bytes = ValidFile();
  const size_t group = 512 + 4;  // the writer puts the POINT group first
  ASSERT_EQ(std::string(bytes.begin() + group + 2, bytes.begin() + group + 7), "POINT");
  bytes[group + 6] = 'X';
  PutU16(&bytes, kHeaderDataStart, 0);
  ExpectRejected(bytes, {"POINT:DATA_START is missing",
                         "header word 9 = block 0 is not after the parameter section"});
}

TEST(C3dMalformedTest, PointUsedLargerThanTheLabelsAndTheFile) {
  std::vector<uint8_t> bytes = ValidFile();
  PutU16(&bytes, DataOffset(bytes, FindRecord(bytes, "POINT", "USED")), 50);
  ExpectRejected(bytes, {"4 frames of 800 bytes (50 points", "do not fit"});
}

TEST(C3dMalformedTest, EmptyLabelsAreNamedByPointNumber) {
  Builder b;
  b.StandardPoint("LABELS");
  b.Param(1, "LABELS", -1, {0, 2}, {});
  Recording recording;
  std::string error;
  const std::vector<uint8_t> bytes = b.Build();
  ASSERT_TRUE(ReadC3dFromMemory(bytes.data(), bytes.size(), kName, &recording, &error)) << error;
  EXPECT_EQ(recording.labels(), (std::vector<std::string>{"point1", "point2"}));
}

TEST(C3dMalformedTest, ZeroNegativeAndNanRate) {
  for (float rate : {0.0f, -100.0f, std::nanf("")}) {
    std::vector<uint8_t> bytes = ValidFile();
    PutF32(&bytes, DataOffset(bytes, FindRecord(bytes, "POINT", "RATE")), rate);
    PutF32(&bytes, kHeaderRate, rate);
    ExpectRejected(bytes, {"POINT:RATE", "not a positive finite frame rate", "header words 11-12"});
  }
}

TEST(C3dMalformedTest, ZeroScale) {
  std::vector<uint8_t> bytes = ValidFile();
  PutF32(&bytes, DataOffset(bytes, FindRecord(bytes, "POINT", "SCALE")), 0.0f);
  PutF32(&bytes, kHeaderScale, 0.0f);
  ExpectRejected(bytes, {"POINT:SCALE = 0", "header words 7-8 = 0 is invalid"});
}

TEST(C3dMalformedTest, DataStartPastEnd) {
  std::vector<uint8_t> bytes = ValidFile();
  PutU16(&bytes, DataOffset(bytes, FindRecord(bytes, "POINT", "DATA_START")), 900);
  PutU16(&bytes, kHeaderDataStart, 900);
  ExpectRejected(bytes, {"POINT:DATA_START = block 900", "past the end of the file",
                         "header word 9 = block 900"});
}

TEST(C3dMalformedTest, DataStartInsideHeader) {
  std::vector<uint8_t> bytes = ValidFile();
  PutU16(&bytes, DataOffset(bytes, FindRecord(bytes, "POINT", "DATA_START")), 1);
  PutU16(&bytes, kHeaderDataStart, 1);
  ExpectRejected(bytes, {"POINT:DATA_START = block 1", "not after the parameter section",
                         "header word 9 = block 1"});
}

TEST(C3dMalformedTest, FrameCountDoesNotFitFileSize) {
  std::vector<uint8_t> bytes = ValidFile();
  PutU16(&bytes, DataOffset(bytes, FindRecord(bytes, "POINT", "FRAMES")), 1000);
  PutU16(&bytes, kHeaderLastFrame, 1000);  // the header's frames 1..1000 do not fit either
  ExpectRejected(bytes, {"1000 frames of 48 bytes", "do not fit", "POINT:FRAMES"});
}

TEST(C3dMalformedTest, DataSectionTruncated) {
  std::vector<uint8_t> bytes = ValidFile();
  const size_t data_start = bytes[16] | (bytes[17] << 8);
  bytes.resize((data_start - 1) * 512 + 100);  // 4 frames of 48 bytes need 192
  ExpectRejected(bytes, {"4 frames", "do not fit"});
}

TEST(C3dMalformedTest, UnknownUnits) {
  Builder b;
  b.StandardPoint("UNITS");
  b.Strings(1, "UNITS", {"in"}, 2);
  ExpectRejected(b.Build(), {"POINT:UNITS = 'in'", "not a known length unit"});
}

TEST(C3dMalformedTest, ScaleInARecordOfBadDimensionsAndNoneInTheHeader) {
  // An inconsistent record is ignored (the walk goes on); POINT:SCALE in it is lost.
  Builder b;
  b.StandardPoint("SCALE");
  b.Param(1, "SCALE", 4, {}, {0, 0, 0x80, 0xBF});
  // From the end: description length, 4 data bytes, then the dimension count.
  b.records[b.records.size() - 6] = 0xFE;  // dimension count -2
  ExpectRejected(b.Build(), {"POINT:SCALE is missing", "header words 7-8 = 0 is invalid"});
}

TEST(C3dMalformedTest, AnalogRateNotAMultipleOfPointRate) {
  Builder b;
  b.StandardPoint();
  b.Group(2, "ANALOG");
  b.Int16(2, "USED", 1);
  b.Float(2, "RATE", 150.0f);
  ExpectRejected(b.Build(), {"ANALOG:RATE = 150", "POINT:RATE = 100"});
}

TEST(C3dMalformedTest, RecordNameRunsPastSectionAndNoRateInTheHeader) {
  std::vector<uint8_t> bytes = ValidFile();
  const int blocks = bytes[512 + 2];
  // The last bytes of the parameter section: a record whose 100-byte name cannot fit.
  const size_t at = 512 + static_cast<size_t>(blocks) * 512 - 10;
  // Point the record before it here: rewrite the first record's offset to reach `at`.
  const size_t first = 512 + 4;
  const size_t offset_pos = first + 2 + 5;
  PutU16(&bytes, offset_pos, static_cast<int>(at - offset_pos));
  bytes[at] = 100;
  bytes[at + 1] = 1;
  PutF32(&bytes, kHeaderRate, 0.0f);
  ExpectRejected(bytes, {"POINT:RATE is missing", "read only up to offset " + std::to_string(at)});
}

}  // namespace
}  // namespace mocap
