// C3D files as labs have them: the quirks that widely used readers tolerate.
// The four shared sample files of ../shared/data/c3d_quirks (facts of its README,
// sample values from an independent read), then one small hand-built file per
// kind of quirk, so the behaviour is tested without the shared data:
// - several points with one label: unique names (RTHI_2) and a warning;
// - a record whose offset to the next record points past the parameter section
//   (read on up to the data start; stopped where it would reach the data);
// - a parameter whose data size runs past its record (ignored, the walk goes on);
// - a parameter header that gives 0 blocks (the section ends at the data start);
// - a damaged parameter section whose point parameters can still be had (from
//   the records before the damage, or from the header);
// - header and parameters that disagree (the parameters are used, with a warning).
// Every fixture is also a seed of the C3D fuzzer (tests/fuzz/corpus/c3d/quirk_*).

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include "c3d_test_util.h"
#include "mocap/io/c3d.h"
#include "mocap/io/recording_file.h"
#include "mocap/io/recording_summary.h"

namespace mocap {
namespace {

using namespace c3d_test_util;  // NOLINT(build/namespaces): the shared test helpers

// The number of warnings that contain every one of `parts`.
int CountWarnings(const Recording& recording, const std::vector<std::string>& parts) {
  int count = 0;
  for (const std::string& warning : recording.read_warnings) {
    bool all = true;
    for (const std::string& part : parts) all = all && warning.find(part) != std::string::npos;
    count += all ? 1 : 0;
  }
  return count;
}

std::string AllWarnings(const Recording& recording) {
  std::string text;
  for (const std::string& warning : recording.read_warnings) text += "\n  " + warning;
  return text;
}

// Expects exactly one warning with all of `parts`, and that it names the file.
#define EXPECT_WARNING(recording, name, ...)                                          \
  do {                                                                                \
    const std::vector<std::string> parts = {__VA_ARGS__};                             \
    EXPECT_EQ(CountWarnings(recording, parts), 1) << AllWarnings(recording);          \
    for (const std::string& w : (recording).read_warnings) {                          \
      EXPECT_EQ(w.rfind(std::string(name) + ": ", 0), 0u) << "does not name the file: " << w; \
    }                                                                                 \
  } while (0)

// ---------------------------------------------------------------------------
// The shared sample files.

// What a shared file must read as: its README's facts, labels and sample values
// from an independent read, and the warnings (each given by parts of its text).
struct SharedFileFacts {
  const char* file;  // in ../shared/data/c3d_quirks
  int frames;
  int points;
  double rate_hz;
  int missing;  // samples not seen, all points
  std::vector<std::pair<int, std::string>> labels;  // point index, label as read
  struct Sample {
    int frame;
    const char* label;
    double x_m, y_m, z_m;
  };
  std::vector<Sample> samples;
  std::vector<std::vector<std::string>> warnings;
  std::function<void(const Recording&, const C3dFileInfo&)> more;  // file-specific checks
};

class C3dQuirksSharedTest : public ::testing::TestWithParam<SharedFileFacts> {};

TEST_P(C3dQuirksSharedTest, ReadsAsTheReadmeAndAnIndependentReadSay) {
  const SharedFileFacts& facts = GetParam();
  Recording r;
  C3dFileInfo info;
  LOAD_SHARED_OR_SKIP(std::string("c3d_quirks/") + facts.file, &r, &info);
  EXPECT_EQ(r.num_frames(), facts.frames);
  EXPECT_EQ(r.num_markers(), facts.points);
  EXPECT_NEAR(r.rate_hz(), facts.rate_hz, 1e-5);
  int missing = 0;
  for (int m = 0; m < r.num_markers(); ++m) missing += CountMissing(r, m);
  EXPECT_EQ(missing, facts.missing);
  for (const auto& [index, label] : facts.labels) {
    ASSERT_LT(index, r.num_markers());
    EXPECT_EQ(r.labels()[index], label);
  }
  for (const SharedFileFacts::Sample& s : facts.samples) {
    ExpectPosition(r, s.frame, s.label, s.x_m, s.y_m, s.z_m);
  }
  EXPECT_EQ(r.read_warnings.size(), facts.warnings.size()) << AllWarnings(r);
  for (const std::vector<std::string>& parts : facts.warnings) {
    EXPECT_EQ(CountWarnings(r, parts), 1) << parts.front() << AllWarnings(r);
  }
  if (facts.more) facts.more(r, info);
}

INSTANTIATE_TEST_SUITE_P(
    Samples, C3dQuirksSharedTest,
    ::testing::Values(
        // c3d.org sample 10: DEC, int16 data; RANK, RKNE, LANK, LKNE twice (points
        // 22-25, model outputs that are never seen). Values: int16 counts times
        // POINT:SCALE (0.0584628 mm).
        SharedFileFacts{"sample10_type-2a.c3d", 360, 25, 60.0, 6270,
                        {{8, "RANK"}, {21, "RANK_2"}, {22, "RKNE_2"}, {23, "LANK_2"},
                         {24, "LKNE_2"}},
                        {{66, "RWRI", -0.4738410128, -0.0758262546, 0.8216362238},
                         {180, "RASI", 1.5884343391, 0.2440821997, 0.8508676250},
                         {66, "RANK", -0.8547846327, 0.0635490661, 0.1425323121}},
                        {{"point 22", "'RANK'", "point 9", "'RANK_2'"},
                         {"point 23", "'RKNE'", "point 11", "'RKNE_2'"},
                         {"point 24", "'LANK'", "point 19", "'LANK_2'"},
                         {"point 25", "'LKNE'", "point 17", "'LKNE_2'"}},
                        [](const Recording& r, const C3dFileInfo& info) {
                          EXPECT_EQ(info.processor, C3dProcessor::kDec);
                          EXPECT_FALSE(info.float_storage);
                          for (int m = 21; m < 25; ++m) EXPECT_EQ(CountMissing(r, m), 360);
                        }},
        // c3d.org sample 13: 3 parameter blocks by the header, records up to offset
        // 3135, the data at block 8; POINT:DATA_START = 0, POINT:FRAMES = 500 for 499.
        SharedFileFacts{"sample13_Dance.c3d", 499, 40, 65.0533447, 0,
                        {{0, "Channel101"}, {39, "Channel164"}},
                        {{0, "Channel101", 1.7215463867, -0.3585250854, -0.1959984436},
                         {498, "Channel164", 1.2472918701, -0.0468878899, 0.1506946716}},
                        {{"POINT:LABELS at offset 655", "reaches offset 2670",
                          "ending at offset 2048", "data section at offset 3584"},
                         {"POINT:DATA_START = block 0", "header word 9 = block 8"},
                         {"POINT:FRAMES gives 500 frames", "the 499 frames"}},
                        [](const Recording&, const C3dFileInfo& info) {
                          EXPECT_EQ(info.data_start_block, 8);
                          EXPECT_EQ(info.analog_channels, 8);  // past the block count
                          EXPECT_EQ(info.analog_samples_per_frame, 1);
                        }},
        // c3d.org sample 20 (PhaseSpace): 0 parameter blocks and no records.
        SharedFileFacts{"sample20_phasespace_sample.c3d", 701, 40, 30.0, 1281,
                        {{0, "point1"}, {39, "point40"}},
                        {{0, "point1", 0.1605208740, -0.1352082825, 1.2966801758},
                         {350, "point21", -0.3278376465, -0.0672590714, 0.9318891602}},
                        {{"0 parameter blocks", "block 3, offset 1024"},
                         {"POINT:USED (header word 2 = 40)", "read from the header"},
                         {"names 0 points of 40"}},
                        nullptr},
        // BTK others/badParameterOffset.c3d: ANALOG:UNITS states 4 x 32 characters in
        // a record of 17 bytes; the records after it are read.
        SharedFileFacts{"badParameterOffset.c3d", 111, 41, 250.0, 222,
                        {{0, "Point    1"}, {40, "Point   41"}},
                        {{0, "Point    1", 0.1680930023, 1.2042921143, 1.6353580322},
                         {55, "Point   21", 0.2015090026, 0.1195230026, 1.0580789795}},
                        {{"ANALOG:UNITS at offset 1281", "128 data bytes", "offset 1298",
                          "ignored"}},
                        [](const Recording&, const C3dFileInfo& info) {
                          // 19 parameter records, ANALOG:UNITS left out.
                          EXPECT_EQ(info.num_parameters, 18);
                        }}),
    [](const ::testing::TestParamInfo<SharedFileFacts>& info) {
      std::string name = info.param.file;
      name = name.substr(0, name.find('.'));
      for (char& c : name) c = std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
      return name;
    });

// ---------------------------------------------------------------------------
// Hand-built files, one per kind of quirk.

// Float point data: point p of frame f at (100 (p + 1) + f, 10 p - f, 1000 + p) mm,
// residual 0; then `analog` analog floats per frame (skipped by the reader).
std::vector<uint8_t> FloatFrames(const Encoder& enc, int points, int frames, int analog = 0) {
  std::vector<uint8_t> bytes;
  for (int f = 0; f < frames; ++f) {
    for (int p = 0; p < points; ++p) {
      for (float v : {100.0f * (p + 1) + f, 10.0f * p - f, 1000.0f + p, 0.0f}) enc.F32(v, &bytes);
    }
    for (int a = 0; a < analog; ++a) enc.F32(-777.0f, &bytes);
  }
  return bytes;
}

void ExpectFloatFrames(const Recording& r, int points, int frames) {
  ASSERT_EQ(r.num_markers(), points);
  ASSERT_EQ(r.num_frames(), frames);
  for (int f = 0; f < frames; ++f) {
    for (int p = 0; p < points; ++p) {
      ASSERT_TRUE(r.IsSeen(f, p)) << "frame " << f << " point " << p;
      EXPECT_NEAR(r.Position(f, p).x(), (100.0 * (p + 1) + f) * 1e-3, 1e-9);
      EXPECT_NEAR(r.Position(f, p).y(), (10.0 * p - f) * 1e-3, 1e-9);
      EXPECT_NEAR(r.Position(f, p).z(), (1000.0 + p) * 1e-3, 1e-9);
    }
  }
}

// POINT:USED, SCALE (-1: float data), RATE and FRAMES; DATA_START unless `data_start` is false.
void PointBasics(C3dBuilder* b, int points, int frames, float rate = 100.0f,
                 bool data_start = true) {
  b->Group(1, "POINT");
  b->Int16(1, "USED", {points});
  b->Float(1, "SCALE", -1.0f);
  b->Float(1, "RATE", rate);
  if (data_start) b->Int16(1, "DATA_START", {b->DataStartBlock()});
  b->Int16(1, "FRAMES", {frames});
}

// A hand-built file and the file offset of the record that holds its quirk (0: none).
struct Fixture {
  std::vector<uint8_t> bytes;
  size_t record = 0;
};

constexpr char kName[] = "quirk.c3d";

// Reads `bytes`; fails the test (and returns false) when the reader refuses them.
bool Read(const std::vector<uint8_t>& bytes, Recording* r, C3dFileInfo* info = nullptr) {
  std::string error;
  const bool read = ReadC3dFromMemory(bytes.data(), bytes.size(), kName, r, info, &error);
  EXPECT_TRUE(read) << error;
  return read;
}

std::string At(size_t offset) { return "at offset " + std::to_string(offset); }

Fixture RepeatedLabels(int processor) {
  C3dBuilder b(processor);
  PointBasics(&b, 6, 2);
  b.Strings(1, "LABELS", {"body:M", "body:N", "body:M", "RTHI", "RTHI", "RTHI_2"}, 6);
  return {b.Build(FloatFrames(b.enc, 6, 2), 6, 1, 2, -1.0f, 100.0f),
          C3dBuilder::FileOffset(b.last_record)};
}

TEST(C3dQuirksTest, RepeatedLabelsGetUniqueNamesOnEveryProcessor) {
  for (int processor : {84, 85, 86}) {
    Recording r;
    if (!Read(RepeatedLabels(processor).bytes, &r)) continue;
    // The first point with a label keeps it; RTHI_2 is a label of the file, so the
    // second RTHI becomes RTHI_3.
    EXPECT_EQ(r.labels(), (std::vector<std::string>{"body:M", "body:N", "body:M_2", "RTHI",
                                                    "RTHI_3", "RTHI_2"}))
        << processor;
    ExpectFloatFrames(r, 6, 2);  // every point read, in file order
    EXPECT_EQ(r.read_warnings.size(), 2u) << AllWarnings(r);
    EXPECT_WARNING(r, kName, "point 3", "'body:M'", "point 1", "'body:M_2'");
    EXPECT_WARNING(r, kName, "point 5", "'RTHI'", "point 4", "'RTHI_3'");
  }
}

TEST(C3dQuirksTest, ManyRepeatsOfOneLabelAreNumberedInOrder) {
  C3dBuilder b(84);
  PointBasics(&b, 4, 1);
  b.Strings(1, "LABELS", {"X", "X", "X", "X"}, 1);
  Recording r;
  ASSERT_TRUE(Read(b.Build(FloatFrames(b.enc, 4, 1), 4, 1, 1, -1.0f, 100.0f), &r));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"X", "X_2", "X_3", "X_4"}));
  EXPECT_EQ(r.read_warnings.size(), 3u) << AllWarnings(r);
}

// The renamed labels select markers (--markers, --body_prefix) and survive the writer.
class C3dQuirksFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/c3d_quirks_" + std::to_string(::getpid());
    ASSERT_EQ(std::system(("mkdir -p '" + dir_ + "'").c_str()), 0);
    input_ = dir_ + "/repeated.c3d";
    const std::vector<uint8_t> bytes = RepeatedLabels(84).bytes;
    std::ofstream(input_, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()),
               static_cast<std::streamsize>(bytes.size()));
  }
  void TearDown() override { EXPECT_EQ(std::system(("rm -rf '" + dir_ + "'").c_str()), 0); }

  std::string dir_;
  std::string input_;
};

TEST_F(C3dQuirksFileTest, MarkersAndBodyPrefixSelectTheNamesAsRead) {
  BodySelection markers;
  markers.marker_list = "RTHI_3,body:M_2";
  const std::string csv = dir_ + "/two.csv";
  std::string summary;
  std::vector<std::string> warnings;
  std::string error;
  ASSERT_TRUE(ConvertRecordingFile(input_, csv, markers, &summary, &warnings, &error)) << error;
  EXPECT_EQ(warnings.size(), 2u);
  Recording two;
  ASSERT_TRUE(ReadRecording(csv, &two, &error)) << error;
  EXPECT_EQ(two.labels(), (std::vector<std::string>{"RTHI_3", "body:M_2"}));
  ASSERT_TRUE(two.IsSeen(1, 0));
  EXPECT_NEAR(two.Position(1, 0).x(), 0.501, 1e-9);  // point 5 of the file, frame 1
  EXPECT_NEAR(two.Position(1, 1).x(), 0.301, 1e-9);  // point 3

  BodySelection body;
  body.body_prefix = "body";
  std::string report;
  ASSERT_TRUE(InspectRecordingFile(input_, body, &report, &error)) << error;
  EXPECT_NE(report.find("markers   3 (body body)"), std::string::npos) << report;
  EXPECT_NE(report.find("body:M_2"), std::string::npos) << report;
  EXPECT_NE(report.find("warnings  2"), std::string::npos) << report;
  EXPECT_NE(report.find(input_ + ": point 5 repeats the label 'RTHI'"), std::string::npos)
      << report;
}

TEST_F(C3dQuirksFileTest, WrittenBackTheNamesAreUniqueAndReadWithoutWarnings) {
  Recording read;
  std::string error;
  ASSERT_TRUE(ReadRecording(input_, &read, &error)) << error;
  const std::string output = dir_ + "/written.c3d";
  ASSERT_TRUE(WriteC3d(read, output, C3dWriteOptions(), &error)) << error;
  Recording again;
  ASSERT_TRUE(ReadC3d(output, &again, &error)) << error;
  EXPECT_EQ(again.labels(), read.labels());
  EXPECT_TRUE(again.read_warnings.empty()) << AllWarnings(again);
  ExpectFloatFrames(again, 6, 2);
}

// The header says 1 parameter block; the records take 2 (DESCRIPTIONS crosses
// offset 1024) and the data start at block 4. ANALOG (1 channel at twice the
// point rate) lies wholly past the block count: the frame size needs it.
Fixture NextRecordPastTheSection() {
  C3dBuilder b(84);
  b.header_block_count = 1;
  PointBasics(&b, 2, 3);
  b.Strings(1, "DESCRIPTIONS", {std::string(250, 'd'), std::string(250, 'e')}, 250);
  const size_t crossing = C3dBuilder::FileOffset(b.last_record);
  b.Strings(1, "LABELS", {"A", "B"}, 1);
  b.Strings(1, "UNITS", {"mm"}, 2);
  b.Group(2, "ANALOG");
  b.Int16(2, "USED", {1});
  b.Float(2, "RATE", 200.0f);
  return {b.Build(FloatFrames(b.enc, 2, 3, 2), 2, 1, 3, -1.0f, 100.0f, 2), crossing};
}

TEST(C3dQuirksTest, RecordsPastTheBlockCountAreReadUpToTheData) {
  const Fixture fixture = NextRecordPastTheSection();
  Recording r;
  C3dFileInfo info;
  ASSERT_TRUE(Read(fixture.bytes, &r, &info));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"A", "B"}));
  ExpectFloatFrames(r, 2, 3);
  EXPECT_EQ(info.analog_samples_per_frame, 2);
  EXPECT_EQ(r.read_warnings.size(), 1u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "POINT:DESCRIPTIONS " + At(fixture.record),
                 "1 blocks, ending at offset 1024", "data section at offset 1536");
}

// A record whose offset to the next record points far past the data start: it is
// read, and the walk ends with it (MANUFACTURER, after it, is not read).
Fixture NextRecordPastTheData() {
  C3dBuilder b(84);
  PointBasics(&b, 2, 2);
  b.Strings(1, "LABELS", {"A", "B"}, 1);
  b.Int16(1, "BROKEN", {7});
  b.records[b.last_offset] = 0x30;  // offset to the next record 0x7530 = 30000
  b.records[b.last_offset + 1] = 0x75;
  const size_t broken = C3dBuilder::FileOffset(b.last_record);
  b.Group(3, "MANUFACTURER");
  b.Strings(3, "COMPANY", {"Lost"}, 4);
  return {b.Build(FloatFrames(b.enc, 2, 2), 2, 1, 2, -1.0f, 100.0f), broken};
}

TEST(C3dQuirksTest, ARecordPointingIntoTheDataStopsTheWalk) {
  const Fixture fixture = NextRecordPastTheData();
  Recording r;
  C3dFileInfo info;
  ASSERT_TRUE(Read(fixture.bytes, &r, &info));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"A", "B"}));
  ExpectFloatFrames(r, 2, 2);
  EXPECT_EQ(r.manufacturer, "");
  EXPECT_EQ(info.num_parameters, 7);  // POINT:BROKEN among them
  EXPECT_EQ(r.read_warnings.size(), 1u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "POINT:BROKEN " + At(fixture.record), "(30000)",
                 "outside the parameter section", "ends with this one");
}

// ANALOG:UNITS states 4 x 32 characters in a record that holds 4 (as BTK's
// badParameterOffset.c3d); the POINT records after it are read.
Fixture DataPastItsRecord() {
  C3dBuilder b(84);
  b.Group(2, "ANALOG");
  b.Int16(2, "USED", {0});
  b.Param(2, "UNITS", -1, {4, 32}, {'V', ' ', ' ', ' '});
  const size_t overrun = C3dBuilder::FileOffset(b.last_record);
  PointBasics(&b, 2, 2);
  b.Strings(1, "LABELS", {"A", "B"}, 1);
  return {b.Build(FloatFrames(b.enc, 2, 2), 2, 1, 2, -1.0f, 100.0f), overrun};
}

TEST(C3dQuirksTest, ParameterDataPastItsRecordIsIgnoredAndTheWalkGoesOn) {
  const Fixture fixture = DataPastItsRecord();
  Recording r;
  C3dFileInfo info;
  ASSERT_TRUE(Read(fixture.bytes, &r, &info));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"A", "B"}));
  ExpectFloatFrames(r, 2, 2);
  EXPECT_EQ(info.num_parameters, 7);  // ANALOG:USED and the POINT parameters
  EXPECT_EQ(r.read_warnings.size(), 1u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "ANALOG:UNITS " + At(fixture.record), "states 128 data bytes",
                 "run past the end of its record", "ignored");
}

// A parameter header that gives 0 blocks, with records (the section ends at the
// data start, block 3) or without any (as PhaseSpace's: all from the header).
Fixture ZeroBlocks(bool with_records) {
  C3dBuilder b(84);
  b.parameter_blocks = 1;
  b.header_block_count = 0;
  if (with_records) {
    PointBasics(&b, 2, 3);
    b.Strings(1, "LABELS", {"A", "B"}, 1);
  }
  return {b.Build(FloatFrames(b.enc, 2, 3), 2, 1, 3, -1.0f, 100.0f), 512};
}

TEST(C3dQuirksTest, ZeroParameterBlocksEndTheSectionAtTheData) {
  Recording r;
  ASSERT_TRUE(Read(ZeroBlocks(true).bytes, &r));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"A", "B"}));
  ExpectFloatFrames(r, 2, 3);
  EXPECT_EQ(r.read_warnings.size(), 1u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "parameter header " + At(512), "0 parameter blocks",
                 "block 3, offset 1024");
}

TEST(C3dQuirksTest, ZeroParameterBlocksAndNoRecordsReadFromTheHeader) {
  Recording r;
  ASSERT_TRUE(Read(ZeroBlocks(false).bytes, &r));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"point1", "point2"}));
  EXPECT_DOUBLE_EQ(r.rate_hz(), 100.0);
  ExpectFloatFrames(r, 2, 3);
  EXPECT_EQ(r.read_warnings.size(), 3u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "0 parameter blocks");
  EXPECT_WARNING(r, kName, "POINT:USED (header word 2 = 2)", "POINT:SCALE (header words 7-8 = -1)",
                 "POINT:RATE (header words 11-12 = 100 Hz)",
                 "POINT:DATA_START (header word 9 = block 3)", "read from the header");
  EXPECT_WARNING(r, kName, "names 0 points of 2", "point<number>");
}

// A damaged section: a record of group id 0, one of type 3, one whose data
// overrun it and one with a negative dimension count are skipped; then a record
// with a negative offset to the next one ends the walk before POINT:RATE and
// POINT:DATA_START, which the header gives. `header_rate` 0 makes it unreadable.
Fixture DamagedSection(float header_rate) {
  C3dBuilder b(84);
  b.Group(1, "POINT");
  b.Int16(1, "USED", {2});
  b.Float(1, "SCALE", -1.0f);
  b.Int16(1, "FRAMES", {2});
  b.Strings(1, "LABELS", {"A", "B"}, 1);
  b.Int16(0, "JUNK", {1});
  b.Param(1, "ODD", 3, {}, {0, 0, 0});
  b.Param(1, "BIG", 4, {200}, {0, 0, 0, 0});
  b.Param(1, "NEGDIM", 2, {}, {0, 0});
  b.records[b.last_offset + 3] = 0xFE;  // dimension count -2
  b.Int16(1, "CUT", {1});
  b.records[b.last_offset] = 0xFB;  // -5
  b.records[b.last_offset + 1] = 0xFF;
  const size_t cut = C3dBuilder::FileOffset(b.last_record);
  b.Float(1, "RATE", 100.0f);
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  return {b.Build(FloatFrames(b.enc, 2, 2), 2, 1, 2, -1.0f, header_rate), cut};
}

TEST(C3dQuirksTest, DamagedSectionIsReadWhereThePointsCanBeLocated) {
  const Fixture fixture = DamagedSection(100.0f);
  Recording r;
  ASSERT_TRUE(Read(fixture.bytes, &r));
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"A", "B"}));
  EXPECT_DOUBLE_EQ(r.rate_hz(), 100.0);
  ExpectFloatFrames(r, 2, 2);
  EXPECT_EQ(r.read_warnings.size(), 6u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "'JUNK'", "group id 0", "ignored");
  EXPECT_WARNING(r, kName, "POINT:NEGDIM", "invalid dimension count -2", "ignored");
  EXPECT_WARNING(r, kName, "POINT:ODD", "invalid data type 3", "ignored");
  EXPECT_WARNING(r, kName, "POINT:BIG", "states 800 data bytes", "ignored");
  EXPECT_WARNING(r, kName, "POINT:CUT " + At(fixture.record),
                 "invalid offset to the next record (-5", "ends with this one");
  EXPECT_WARNING(r, kName, "POINT:RATE (header words 11-12 = 100 Hz)",
                 "POINT:DATA_START (header word 9 = block 4)",
                 "read only up to offset " + std::to_string(fixture.record));
}

TEST(C3dQuirksTest, DamagedSectionWithoutARateAnywhereIsRefused) {
  const Fixture fixture = DamagedSection(0.0f);
  Recording r;
  std::string error;
  EXPECT_FALSE(ReadC3dFromMemory(fixture.bytes.data(), fixture.bytes.size(), kName, &r, &error));
  for (const std::string& part :
       {std::string(kName) + ": POINT:RATE is missing",
        "read only up to offset " + std::to_string(fixture.record),
        std::string("header words 11-12 = 0 Hz is not a positive finite frame rate"),
        std::string("cannot be located")}) {
    EXPECT_NE(error.find(part), std::string::npos) << "'" << part << "' not in: " << error;
  }
}

// Header and parameters that disagree: 3 points by the header, 2 by POINT:USED;
// header word 3 gives 4 analog samples, ANALOG:USED 0; POINT:DATA_START = 0
// (the header's block 4 is used); POINT:FRAMES = 3 but the file holds the
// header's 2 frames.
Fixture HeaderDisagrees() {
  C3dBuilder b(84);
  PointBasics(&b, 2, 3, 100.0f, /*data_start=*/false);
  b.Int16(1, "DATA_START", {0});
  b.Strings(1, "LABELS", {"A", "B"}, 1);
  b.Group(2, "ANALOG");
  b.Int16(2, "USED", {0});
  return {b.Build(FloatFrames(b.enc, 2, 2), 3, 1, 2, -1.0f, 100.0f, 4), 0};
}

TEST(C3dQuirksTest, HeaderAndParametersDisagreeTheParametersAreUsed) {
  Recording r;
  C3dFileInfo info;
  ASSERT_TRUE(Read(HeaderDisagrees().bytes, &r, &info));
  ExpectFloatFrames(r, 2, 2);
  EXPECT_EQ(info.data_start_block, 4);
  EXPECT_EQ(r.read_warnings.size(), 4u) << AllWarnings(r);
  EXPECT_WARNING(r, kName, "header word 2 = 3 disagrees with POINT:USED = 2");
  EXPECT_WARNING(r, kName, "POINT:DATA_START = block 0", "header word 9 = block 4 is used");
  EXPECT_WARNING(r, kName, "header word 3 = 4", "ANALOG:USED", "0 are used");
  EXPECT_WARNING(r, kName, "POINT:FRAMES gives 3 frames", "2 frames of header words 4-5");
}

// POINT parameters that cannot be used, and the header's equivalents.
TEST(C3dQuirksTest, PointUsedMissingOrTextIsTheHeaderWord2) {
  for (bool text : {false, true}) {
    C3dBuilder b(84);
    b.Group(1, "POINT");
    if (text) b.Strings(1, "USED", {"2"}, 1);
    b.Float(1, "SCALE", -1.0f);
    b.Float(1, "RATE", 100.0f);
    b.Int16(1, "DATA_START", {b.DataStartBlock()});
    b.Strings(1, "LABELS", {"A", "B"}, 1);
    Recording r;
    ASSERT_TRUE(Read(b.Build(FloatFrames(b.enc, 2, 2), 2, 1, 2, -1.0f, 100.0f), &r));
    ExpectFloatFrames(r, 2, 2);
    ASSERT_EQ(r.read_warnings.size(), 1u) << AllWarnings(r);
    if (text) {
      EXPECT_WARNING(r, kName, "POINT:USED at offset", "character string",
                     "header word 2 = 2 is used instead");
    } else {
      EXPECT_WARNING(r, kName, "no parameter gives POINT:USED (header word 2 = 2)");
    }
  }
}

TEST(C3dQuirksTest, InvalidPointRateIsTheHeaderRate) {
  C3dBuilder b(84);
  PointBasics(&b, 2, 2, 0.0f);
  Recording r;
  ASSERT_TRUE(Read(b.Build(FloatFrames(b.enc, 2, 2), 2, 1, 2, -1.0f, 120.0f), &r));
  EXPECT_DOUBLE_EQ(r.rate_hz(), 120.0);
  ExpectFloatFrames(r, 2, 2);
  EXPECT_WARNING(r, kName, "POINT:RATE = 0 Hz is not a positive finite frame rate",
                 "header words 11-12 = 120 Hz is used instead");
}

// Labels that cannot be had: the points are named by number.
TEST(C3dQuirksTest, PointsWithoutUsableLabelsAreNamedByNumber) {
  struct Case {
    const char* what;
    std::function<void(C3dBuilder*)> labels;
    std::vector<std::string> expected;
    std::vector<std::string> warning;
  };
  const std::vector<Case> cases = {
      {"fewer labels than points", [](C3dBuilder* b) { b->Strings(1, "LABELS", {"A"}, 1); },
       {"A", "point2"}, {"names 1 points of 2", "points 2 to 2"}},
      {"labels that are not text",
       [](C3dBuilder* b) { b->Param(1, "LABELS", 2, {2}, {1, 0, 2, 0}); },
       {"point1", "point2"}, {"POINT:LABELS at offset", "not a character string"}},
      // Zero-length strings take no bytes: the dimensions alone would ask for
      // 255^4 strings (a fuzzer found the allocation of about 20 GB).
      {"too many empty labels",
       [](C3dBuilder* b) { b->Param(1, "LABELS", -1, {0, 255, 255, 255, 255}, {}); },
       {"point1", "point2"}, {"POINT:LABELS", "more than 65535 strings of length 0"}},
      {"a label that is already point2",
       [](C3dBuilder* b) { b->Strings(1, "LABELS", {"point2", ""}, 6); },
       {"point2", "point2_2"}, {}},
  };
  for (const Case& c : cases) {
    C3dBuilder b(84);
    PointBasics(&b, 2, 1);
    c.labels(&b);
    Recording r;
    ASSERT_TRUE(Read(b.Build(FloatFrames(b.enc, 2, 1), 2, 1, 1, -1.0f, 100.0f), &r)) << c.what;
    EXPECT_EQ(r.labels(), c.expected) << c.what;
    ExpectFloatFrames(r, 2, 1);
    if (!c.warning.empty()) {
      EXPECT_EQ(CountWarnings(r, c.warning), 1) << c.what << AllWarnings(r);
    }
  }
}

// ---------------------------------------------------------------------------
// The fixtures seed the C3D fuzzer (tests/fuzz/corpus/c3d/quirk_<name>.c3d).
// MOCAP_WRITE_FUZZ_SEEDS=1 writes them after a change.

TEST(C3dQuirksTest, FixturesAreInTheFuzzSeedCorpus) {
  const std::vector<std::pair<std::string, std::vector<uint8_t>>> fixtures = {
      {"repeated_labels_intel", RepeatedLabels(84).bytes},
      {"repeated_labels_dec", RepeatedLabels(85).bytes},
      {"next_record_past_section", NextRecordPastTheSection().bytes},
      {"next_record_past_data", NextRecordPastTheData().bytes},
      {"data_past_record", DataPastItsRecord().bytes},
      {"zero_blocks", ZeroBlocks(true).bytes},
      {"zero_blocks_no_records", ZeroBlocks(false).bytes},
      {"damaged_section", DamagedSection(100.0f).bytes},
      {"damaged_section_no_rate", DamagedSection(0.0f).bytes},
      {"header_disagrees", HeaderDisagrees().bytes},
  };
  const bool write = std::getenv("MOCAP_WRITE_FUZZ_SEEDS") != nullptr;
  for (const auto& [name, bytes] : fixtures) {
    const std::string path =
        std::string(MOCAP_SOURCE_DIR) + "/tests/fuzz/corpus/c3d/quirk_" + name + ".c3d";
    if (write) {
      std::ofstream(path, std::ios::binary)
          .write(reinterpret_cast<const char*>(bytes.data()),
                 static_cast<std::streamsize>(bytes.size()));
    }
    std::ifstream in(path, std::ios::binary);
    const std::vector<uint8_t> seed((std::istreambuf_iterator<char>(in)),
                                    std::istreambuf_iterator<char>());
    EXPECT_TRUE(seed == bytes) << path << " is missing or differs from the fixture "
                               << "(MOCAP_WRITE_FUZZ_SEEDS=1 rewrites the seeds)";
  }
}

}  // namespace
}  // namespace mocap
