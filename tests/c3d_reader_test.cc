// C3D reader: the three shared real captures (facts of ../shared/data/README.md)
// and hand-built byte images for the three processor types, so the reader is
// not only checked against this project's own writer.

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "c3d_test_util.h"
#include "mocap/io/c3d.h"

namespace mocap {
namespace {

using namespace c3d_test_util;  // NOLINT(build/namespaces): the shared test helpers

// ---------------------------------------------------------------------------
// Shared real captures.

TEST(C3dReaderSharedTest, ViconNexus) {
  Recording r;
  C3dFileInfo info;
  LOAD_SHARED_OR_SKIP("Vicon.c3d", &r, &info);
  EXPECT_EQ(r.num_markers(), 51);
  EXPECT_EQ(r.num_frames(), 580);
  EXPECT_EQ(r.first_frame_number, 1);
  EXPECT_DOUBLE_EQ(r.rate_hz(), 100.0);
  EXPECT_EQ(r.source_units, "mm");
  EXPECT_NE(r.manufacturer.find("Vicon"), std::string::npos) << r.manufacturer;
  EXPECT_EQ(info.processor, C3dProcessor::kIntel);
  EXPECT_TRUE(info.float_storage);
  EXPECT_NEAR(info.point_scale, -0.01, 1e-7);
  EXPECT_EQ(info.analog_channels, 38);
  EXPECT_DOUBLE_EQ(info.analog_rate_hz, 2000.0);
  EXPECT_EQ(info.analog_samples_per_frame, 20);
  const std::vector<std::string> box = {
      "boite:gauche_ext",   "boite:gauche_int",  "boite:droite_int",    "boite:droite_ext",
      "boite:avant_gauche", "boite:avant_droit", "boite:arriere_droit", "boite:arriere_gauche"};
  for (size_t i = 0; i < box.size(); ++i) EXPECT_EQ(r.labels()[i], box[i]);
  for (const char* label : {"Daphnee:ASISr", "Daphnee:ASISl", "Daphnee:PSISr", "Daphnee:PSISl"}) {
    ASSERT_GE(r.FindLabel(label), 0) << label;
    EXPECT_EQ(CountMissing(r, r.FindLabel(label)), 0) << label;
  }
  ExpectPosition(r, 0, "boite:gauche_ext", 0.0441628, -0.2768619, 0.6756968);
  ExpectPosition(r, 0, "Daphnee:ASISr", 0.6671199, 0.3057993, 0.1752091);
  ExpectPosition(r, 100, "Daphnee:ASISr", 0.6657731, 0.2965500, 0.1742349);  // frame 101
  EXPECT_EQ(CountMissing(r, 0), 6);
  // Natural gaps on four box markers, all between frames 206 and 227 (the README counts
  // these from 0: they are frame indices, frame numbers 207-228), in runs of 1 to 6
  // frames; the other four markers are complete.
  for (int m = 0; m < 8; ++m) {
    const int missing = CountMissing(r, m);
    if (m < 4) {
      EXPECT_GT(missing, 0) << box[m];
    } else {
      EXPECT_EQ(missing, 0) << box[m];
    }
    int run = 0;
    for (int f = 0; f < r.num_frames(); ++f) {
      if (!r.IsSeen(f, m)) {
        EXPECT_GE(f, 206) << box[m];
        EXPECT_LE(f, 227) << box[m];
        ++run;
        EXPECT_LE(run, 6) << box[m];
      } else {
        run = 0;
      }
    }
  }
  EXPECT_DOUBLE_EQ(r.time_s(0), 0.0);
  EXPECT_NEAR(r.time_s(579), 5.79, 1e-12);
}

TEST(C3dReaderSharedTest, QualisysTrackManager) {
  Recording r;
  C3dFileInfo info;
  LOAD_SHARED_OR_SKIP("Qualisys.c3d", &r, &info);
  EXPECT_EQ(r.num_markers(), 55);
  EXPECT_EQ(r.num_frames(), 340);
  EXPECT_EQ(r.first_frame_number, 705);
  EXPECT_EQ(info.header_last_frame, 1044);
  EXPECT_DOUBLE_EQ(r.rate_hz(), 200.0);
  EXPECT_EQ(r.source_units, "mm");
  EXPECT_NE(r.manufacturer.find("Qualisys"), std::string::npos) << r.manufacturer;
  EXPECT_EQ(info.analog_channels, 69);
  EXPECT_EQ(info.analog_samples_per_frame, 10);
  ExpectPosition(r, 0, "L_HDF", -0.1650246, 0.2306246, 1.4415514);
  ExpectPosition(r, 805 - 705, "R_IAS", 0.5192834, 0.1087457, 0.8568853);
  for (int m = 0; m < r.num_markers(); ++m) EXPECT_EQ(CountMissing(r, m), 0) << r.labels()[m];
  for (const char* label : {"L_HDF", "L_HDB", "R_HDB", "R_HDF", "L_IAS", "L_IPS", "R_IPS", "R_IAS"}) {
    EXPECT_GE(r.FindLabel(label), 0) << label;
  }
}

TEST(C3dReaderSharedTest, KineticsToolkitRacingPropulsion) {
  Recording r;
  C3dFileInfo info;
  LOAD_SHARED_OR_SKIP("kinematics_racing_propulsion.c3d", &r, &info);
  EXPECT_EQ(r.num_markers(), 41);
  EXPECT_EQ(r.num_frames(), 700);
  EXPECT_EQ(r.first_frame_number, 1);
  EXPECT_NEAR(r.rate_hz(), 69.99261474609375, 1e-9);
  EXPECT_EQ(r.source_units, "m");
  EXPECT_DOUBLE_EQ(info.point_scale, -1.0);
  EXPECT_EQ(info.analog_channels, 0);
  ExpectPosition(r, 0, "Head1", -0.1231701, 1.0474473, -0.1456212);
  EXPECT_EQ(CountMissing(r, r.FindLabel("ScapulaL1")), 73);
  for (int i = 1; i <= 6; ++i) {
    const int m = r.FindLabel("Probe" + std::to_string(i));
    ASSERT_GE(m, 0);
    EXPECT_EQ(CountMissing(r, m), 700);
  }
  for (const char* cluster : {"Head", "ArmR", "ForearmR"}) {
    for (int i = 1; i <= 3; ++i) {
      const std::string label = cluster + std::to_string(i);
      ASSERT_GE(r.FindLabel(label), 0) << label;
      EXPECT_EQ(CountMissing(r, r.FindLabel(label)), 0) << label;
    }
  }
}

// ---------------------------------------------------------------------------
// Hand-built byte images (independent of the writer).

// A two-marker, three-frame float file for `processor`, with 2 analog channels
// at 2x the point rate interleaved (4 analog floats per frame), marker B missing
// in frame 1 (residual -1) and NaN in frame 2.
std::vector<uint8_t> TwoMarkerFloatFile(int processor) {
  C3dBuilder b(processor);
  b.Group(1, "POINT");
  b.Int16(1, "USED", {2});
  b.Float(1, "SCALE", -0.1f);
  b.Float(1, "RATE", 50.0f);
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  b.Int16(1, "FRAMES", {3});
  b.Strings(1, "LABELS", {"A", "B  "}, 4);
  b.Strings(1, "UNITS", {"mm"}, 2);
  b.Group(2, "ANALOG");
  b.Int16(2, "USED", {2});
  b.Float(2, "RATE", 100.0f);
  b.Group(3, "MANUFACTURER");
  b.Strings(3, "COMPANY", {"Acme"}, 4);
  std::vector<uint8_t> frames;
  for (int f = 0; f < 3; ++f) {
    // A = (100 + f, -200.5, 1000) mm, residual 2.0.
    for (float v : {100.0f + f, -200.5f, 1000.0f, 2.0f}) b.enc.F32(v, &frames);
    const std::vector<float> marker_b = f == 0   ? std::vector<float>{0.5f, 1.0f, -1.0f, 0.0f}
                                        : f == 1 ? std::vector<float>{7.0f, 8.0f, 9.0f, -1.0f}
                                                 : std::vector<float>{0.0f, 8.0f, 9.0f, 0.0f};
    for (size_t k = 0; k < marker_b.size(); ++k) {
      if (f == 2 && k == 0) {
        // Not a number: IEEE quiet NaN; for DEC the VAX "reserved operand" (sign 1, exponent 0).
        if (processor == 85) {
          frames.insert(frames.end(), {0x00, 0x80, 0x00, 0x00});
        } else {
          b.enc.F32(std::nanf(""), &frames);
        }
      } else {
        b.enc.F32(marker_b[k], &frames);
      }
    }
    for (int a = 0; a < 4; ++a) b.enc.F32(12345.0f, &frames);  // analog: must be skipped
  }
  return b.Build(frames, 2, 10, 12, -0.1f, 50.0f, 4);
}

class C3dReaderProcessorTest : public ::testing::TestWithParam<int> {};

TEST_P(C3dReaderProcessorTest, HandBuiltFloatFile) {
  const std::vector<uint8_t> bytes = TwoMarkerFloatFile(GetParam());
  Recording r;
  C3dFileInfo info;
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(bytes.data(), bytes.size(), "hand.c3d", &r, &info, &error))
      << error;
  EXPECT_EQ(static_cast<int>(info.processor), GetParam());
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"A", "B"}));
  EXPECT_EQ(r.num_frames(), 3);
  EXPECT_EQ(r.first_frame_number, 10);
  EXPECT_DOUBLE_EQ(r.rate_hz(), 50.0);
  EXPECT_EQ(r.manufacturer, "Acme");
  EXPECT_EQ(info.analog_samples_per_frame, 2);
  for (int f = 0; f < 3; ++f) {
    ASSERT_TRUE(r.IsSeen(f, 0));
    EXPECT_NEAR(r.Position(f, 0).x(), 0.100 + 0.001 * f, 1e-9);
    EXPECT_NEAR(r.Position(f, 0).y(), -0.2005, 1e-9);
    EXPECT_NEAR(r.Position(f, 0).z(), 1.0, 1e-9);
    EXPECT_NEAR(r.time_s(f), f / 50.0, 1e-12);
  }
  ASSERT_TRUE(r.IsSeen(0, 1));
  EXPECT_NEAR(r.Position(0, 1).x(), 0.0005, 1e-12);
  EXPECT_NEAR(r.Position(0, 1).z(), -0.001, 1e-12);
  EXPECT_FALSE(r.IsSeen(1, 1));  // residual -1
  EXPECT_FALSE(r.IsSeen(2, 1));  // NaN coordinate
}

INSTANTIATE_TEST_SUITE_P(AllProcessors, C3dReaderProcessorTest, ::testing::Values(84, 85, 86),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return info.param == 84 ? std::string("Intel")
                                  : info.param == 85 ? std::string("Dec")
                                                     : std::string("Mips");
                         });

TEST(C3dReaderTest, DecFloatBytesAreVaxF) {
  // Hand-computed VAX F bytes: 1.0 = 80 40 00 00, -1.0 = 80 C0 00 00, 100.0 = C8 43 00 00,
  // 0.5 = 00 40 00 00.
  std::vector<uint8_t> bytes;
  Encoder dec{85};
  dec.F32(1.0f, &bytes);
  dec.F32(-1.0f, &bytes);
  dec.F32(100.0f, &bytes);
  dec.F32(0.5f, &bytes);
  EXPECT_EQ(bytes, (std::vector<uint8_t>{0x80, 0x40, 0, 0, 0x80, 0xC0, 0, 0, 0xC8, 0x43, 0, 0,
                                         0x00, 0x40, 0, 0}));
  // The reader decodes a literal DEC file whose POINT:RATE bytes are C8 43 00 00 (100 Hz).
  C3dBuilder b(85);
  b.Group(1, "POINT");
  b.Int16(1, "USED", {0});
  b.Param(1, "SCALE", 4, {}, {0x80, 0xC0, 0, 0});  // -1.0
  b.Param(1, "RATE", 4, {}, {0xC8, 0x43, 0, 0});   // 100.0
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  b.Int16(1, "FRAMES", {0});
  const std::vector<uint8_t> file = b.Build({}, 0, 1, 0, -1.0f, 100.0f);
  Recording r;
  C3dFileInfo info;
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(file.data(), file.size(), "dec.c3d", &r, &info, &error)) << error;
  EXPECT_DOUBLE_EQ(r.rate_hz(), 100.0);
  EXPECT_DOUBLE_EQ(info.point_scale, -1.0);
  EXPECT_EQ(r.num_frames(), 0);
}

TEST(C3dReaderTest, Int16DataScaledWithResidualWord) {
  for (int processor : {84, 85, 86}) {
    C3dBuilder b(processor);
    b.Group(1, "POINT");
    b.Int16(1, "USED", {2});
    b.Float(1, "SCALE", 0.5f);
    b.Float(1, "RATE", 10.0f);
    b.Int16(1, "DATA_START", {b.DataStartBlock()});
    b.Int16(1, "FRAMES", {2});
    b.Strings(1, "LABELS", {"P", "Q"}, 1);
    b.Strings(1, "UNITS", {"cm"}, 2);
    b.Group(2, "ANALOG");
    b.Int16(2, "USED", {1});
    b.Float(2, "RATE", 30.0f);  // 3 int16 analog samples per frame, skipped
    std::vector<uint8_t> frames;
    for (int f = 0; f < 2; ++f) {
      for (int v : {100, -3000, 32767, 0x0305}) b.enc.U16(v, &frames);  // residual word positive
      const std::vector<int> q = f == 0 ? std::vector<int>{0, 0, 0, 0}      // all zero: not seen
                                        : std::vector<int>{1, 2, 3, -1};    // negative: not seen
      for (int v : q) b.enc.U16(v, &frames);
      for (int a = 0; a < 3; ++a) b.enc.U16(-7, &frames);
    }
    const std::vector<uint8_t> file = b.Build(frames, 2, 1, 2, 0.5f, 10.0f, 3);
    Recording r;
    std::string error;
    ASSERT_TRUE(ReadC3dFromMemory(file.data(), file.size(), "int16.c3d", &r, &error)) << error;
    ASSERT_EQ(r.num_frames(), 2);
    for (int f = 0; f < 2; ++f) {
      ASSERT_TRUE(r.IsSeen(f, 0)) << processor;
      EXPECT_NEAR(r.Position(f, 0).x(), 100 * 0.5 * 0.01, 1e-12) << processor;
      EXPECT_NEAR(r.Position(f, 0).y(), -3000 * 0.5 * 0.01, 1e-12) << processor;
      EXPECT_NEAR(r.Position(f, 0).z(), 32767 * 0.5 * 0.01, 1e-12) << processor;
      EXPECT_FALSE(r.IsSeen(f, 1)) << processor;
    }
    EXPECT_EQ(r.source_units, "cm");
  }
}

TEST(C3dReaderTest, LabelsContinueInLabels2AndUnitsAreTrimmed) {
  C3dBuilder b(84);
  b.Group(1, "POINT");
  b.Int16(1, "USED", {3});
  b.Float(1, "SCALE", -1.0f);
  b.Float(1, "RATE", 100.0f);
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  b.Int16(1, "FRAMES", {1});
  b.Strings(1, "LABELS", {"one", "two"}, 3);
  b.Strings(1, "LABELS2", {"three", "extra"}, 5);  // more labels than POINT:USED: ignored
  b.Strings(1, "UNITS", {" m  "}, 4);
  std::vector<uint8_t> frames;
  for (int m = 0; m < 3; ++m) {
    for (float v : {1.0f * m + 1, 2.0f, 3.0f, 0.0f}) b.enc.F32(v, &frames);
  }
  const std::vector<uint8_t> file = b.Build(frames, 3, 1, 1, -1.0f, 100.0f);
  Recording r;
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(file.data(), file.size(), "labels2.c3d", &r, &error)) << error;
  EXPECT_EQ(r.labels(), (std::vector<std::string>{"one", "two", "three"}));
  EXPECT_EQ(r.source_units, "m");
  EXPECT_NEAR(r.Position(0, 2).x(), 3.0, 1e-12);  // metres, no scaling of float data
}

TEST(C3dReaderTest, Int16FramesAbove32767AreUnsigned) {
  // 40000 frames: POINT:FRAMES stored as int16 0x9C40 (-25536 if read as signed).
  constexpr int kFrames = 40000;
  C3dBuilder b(84);
  b.Group(1, "POINT");
  b.Int16(1, "USED", {1});
  b.Float(1, "SCALE", 1.0f);
  b.Float(1, "RATE", 1000.0f);
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  b.Int16(1, "FRAMES", {kFrames});
  b.Strings(1, "LABELS", {"M"}, 1);
  std::vector<uint8_t> frames;
  for (int f = 0; f < kFrames; ++f) {
    for (int v : {f % 1000 + 1, 2, 3, 0}) b.enc.U16(v, &frames);
  }
  const std::vector<uint8_t> file = b.Build(frames, 1, 1, kFrames, 1.0f, 1000.0f);
  Recording r;
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(file.data(), file.size(), "long.c3d", &r, &error)) << error;
  ASSERT_EQ(r.num_frames(), kFrames);
  EXPECT_NEAR(r.Position(kFrames - 1, 0).x(), ((kFrames - 1) % 1000 + 1) * 1e-3, 1e-12);
}

TEST(C3dReaderTest, TrialFieldsGiveMoreThan65535Frames) {
  // 70000 frames from frame 100000: the 16-bit header words and POINT:FRAMES
  // cannot hold them; TRIAL:ACTUAL_START_FIELD/END_FIELD (low word, high word) can.
  constexpr int kFrames = 70000;
  constexpr int kFirst = 100000;
  constexpr int kLast = kFirst + kFrames - 1;
  C3dBuilder b(86);
  b.Group(1, "POINT");
  b.Int16(1, "USED", {1});
  b.Float(1, "SCALE", 1.0f);
  b.Float(1, "RATE", 100.0f);
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  b.Int16(1, "FRAMES", {65535});
  b.Strings(1, "LABELS", {"M"}, 1);
  b.Group(2, "TRIAL");
  b.Int16(2, "ACTUAL_START_FIELD", {kFirst & 0xFFFF, kFirst >> 16});
  b.Int16(2, "ACTUAL_END_FIELD", {kLast & 0xFFFF, kLast >> 16});
  std::vector<uint8_t> frames;
  for (int f = 0; f < kFrames; ++f) {
    for (int v : {1 + f % 7, 2, 3, 0}) b.enc.U16(v, &frames);
  }
  const std::vector<uint8_t> file = b.Build(frames, 1, 65535, 65535, 1.0f, 100.0f);
  Recording r;
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(file.data(), file.size(), "trial.c3d", &r, &error)) << error;
  EXPECT_EQ(r.num_frames(), kFrames);
  EXPECT_EQ(r.first_frame_number, kFirst);
  EXPECT_NEAR(r.Position(kFrames - 1, 0).x(), (1 + (kFrames - 1) % 7) * 1e-3, 1e-12);
}

TEST(C3dReaderTest, LockedRecordsAndGroupAfterItsParameters) {
  // Negative name lengths mark locked records; a group may follow its parameters.
  C3dBuilder b(84);
  b.Int16(1, "USED", {1});
  b.Float(1, "SCALE", -1.0f);
  b.Float(1, "RATE", 25.0f);
  b.Int16(1, "DATA_START", {b.DataStartBlock()});
  b.Int16(1, "FRAMES", {1});
  b.Strings(1, "LABELS", {"X"}, 1);
  b.Group(1, "POINT");
  b.records[0] = static_cast<uint8_t>(-4);  // lock "USED"
  std::vector<uint8_t> frames;
  for (float v : {1.0f, 2.0f, 3.0f, 0.0f}) b.enc.F32(v, &frames);
  const std::vector<uint8_t> file = b.Build(frames, 1, 1, 1, -1.0f, 25.0f);
  Recording r;
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(file.data(), file.size(), "locked.c3d", &r, &error)) << error;
  EXPECT_EQ(r.num_markers(), 1);
  EXPECT_NEAR(r.Position(0, 0).y(), 0.002, 1e-12);  // no POINT:UNITS: mm
}

TEST(C3dReaderTest, ReadC3dNamesMissingFile) {
  Recording r;
  std::string error;
  EXPECT_FALSE(ReadC3d("/nonexistent/dir/x.c3d", &r, &error));
  EXPECT_NE(error.find("/nonexistent/dir/x.c3d"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
