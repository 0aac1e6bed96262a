// C3D writer: byte layout checked against the specification, and round trips
// through the reader for every processor type, int16 storage, units, many
// labels (POINT:LABELS2...), long recordings and the real captures.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include "mocap/io/c3d.h"

namespace mocap {
namespace {

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/c3d_writer_test_" + std::to_string(::getpid()) + "_" + name;
}

std::vector<uint8_t> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A seeded random walk of `markers` markers; every 7th sample not seen.
Recording MakeRecording(int markers, int frames, double rate_hz, uint32_t seed) {
  std::vector<std::string> labels;
  for (int m = 0; m < markers; ++m) labels.push_back("body:marker_" + std::to_string(m));
  Recording r(labels, rate_hz);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> step(-0.01, 0.01);
  std::vector<Eigen::Vector3d> p(markers);
  for (int m = 0; m < markers; ++m) p[m] = Eigen::Vector3d(0.1 * m - 1.0, 0.5, 1.0 + 0.01 * m);
  for (int f = 0; f < frames; ++f) {
    r.AddFrame(f / rate_hz);
    for (int m = 0; m < markers; ++m) {
      p[m] += Eigen::Vector3d(step(rng), step(rng), step(rng));
      if ((f * markers + m) % 7 != 3) r.SetPosition(f, m, p[m]);
    }
  }
  return r;
}

void ExpectSameRecording(const Recording& a, const Recording& b, double tolerance_m) {
  ASSERT_EQ(a.labels(), b.labels());
  ASSERT_EQ(a.num_frames(), b.num_frames());
  EXPECT_NEAR(a.rate_hz(), b.rate_hz(), 1e-6 * a.rate_hz());
  EXPECT_EQ(a.first_frame_number, b.first_frame_number);
  int compared = 0;
  for (int f = 0; f < a.num_frames(); ++f) {
    EXPECT_NEAR(a.time_s(f), b.time_s(f), 1e-9);
    for (int m = 0; m < a.num_markers(); ++m) {
      ASSERT_EQ(a.IsSeen(f, m), b.IsSeen(f, m)) << "frame " << f << " marker " << m;
      if (!a.IsSeen(f, m)) continue;
      // Plus float rounding: half an ulp of a single float, relative 2^-24.
      const double float_rounding = 6e-8 * a.Position(f, m).cwiseAbs().maxCoeff();
      ASSERT_LE((a.Position(f, m) - b.Position(f, m)).cwiseAbs().maxCoeff(),
                tolerance_m + float_rounding)
          << "frame " << f << " marker " << m;
      ++compared;
    }
  }
  if (a.num_frames() > 0 && a.num_markers() > 0) {
    EXPECT_GT(compared, 0);
  }
}

Recording RoundTrip(const Recording& in, const C3dWriteOptions& options, const std::string& name) {
  const std::string path = TempPath(name);
  std::string error;
  EXPECT_TRUE(WriteC3d(in, path, options, &error)) << error;
  Recording out;
  EXPECT_TRUE(ReadC3d(path, &out, &error)) << error;
  std::remove(path.c_str());
  return out;
}

TEST(C3dWriterTest, HeaderAndParameterLayoutFollowTheSpecification) {
  Recording r = MakeRecording(3, 10, 100.0, 1);
  r.first_frame_number = 42;
  const std::string path = TempPath("layout.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(r, path, C3dWriteOptions(), &error)) << error;
  const std::vector<uint8_t> bytes = ReadBytes(path);
  std::remove(path.c_str());
  ASSERT_GE(bytes.size(), 1024u);
  EXPECT_EQ(bytes.size() % 512, 0u);
  EXPECT_EQ(bytes[0], 2);     // parameter section at block 2
  EXPECT_EQ(bytes[1], 0x50);  // C3D key
  auto word = [&](int w) { return bytes[2 * (w - 1)] | (bytes[2 * (w - 1) + 1] << 8); };
  EXPECT_EQ(word(2), 3);    // points
  EXPECT_EQ(word(4), 42);   // first frame
  EXPECT_EQ(word(5), 51);   // last frame
  float scale, rate;
  std::memcpy(&scale, &bytes[12], 4);
  std::memcpy(&rate, &bytes[20], 4);
  EXPECT_LT(scale, 0.0f);  // float data
  EXPECT_FLOAT_EQ(rate, 100.0f);
  const int data_start = word(9);
  EXPECT_EQ(bytes[512 + 3], 84);  // Intel
  const int parameter_blocks = bytes[512 + 2];
  EXPECT_EQ(data_start, 2 + parameter_blocks);
  EXPECT_EQ(bytes.size(), static_cast<size_t>(data_start - 1) * 512 +
                              ((10 * 3 * 16 + 511) / 512) * 512);
  // The first record is the POINT group: name length 5, negative id.
  EXPECT_EQ(bytes[516], 5);
  EXPECT_LT(static_cast<int8_t>(bytes[517]), 0);
  EXPECT_EQ(std::string(bytes.begin() + 518, bytes.begin() + 523), "POINT");
  // Frame 1, marker 0 is not seen ((1 * 3 + 0) % 7 == 3): zeros and residual -1.
  const size_t sample = static_cast<size_t>(data_start - 1) * 512 + (1 * 3 + 0) * 16;
  float not_seen[4];
  std::memcpy(not_seen, &bytes[sample], 16);
  EXPECT_EQ(not_seen[0], 0.0f);
  EXPECT_EQ(not_seen[1], 0.0f);
  EXPECT_EQ(not_seen[2], 0.0f);
  EXPECT_EQ(not_seen[3], -1.0f);
}

TEST(C3dWriterTest, DecWriterProducesVaxBytes) {
  Recording r({"M"}, 1.0);  // POINT:RATE 1.0 = VAX bytes 80 40 00 00
  r.AddFrame(0.0);
  r.SetPosition(0, 0, Eigen::Vector3d(0.1, -0.001, 0.0005));  // 100, -1, 0.5 mm
  C3dWriteOptions options;
  options.processor = C3dProcessor::kDec;
  const std::string path = TempPath("dec.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(r, path, options, &error)) << error;
  const std::vector<uint8_t> bytes = ReadBytes(path);
  std::remove(path.c_str());
  ASSERT_GE(bytes.size(), 1536u);
  EXPECT_EQ(bytes[512 + 3], 85);
  EXPECT_EQ(std::vector<uint8_t>(bytes.begin() + 20, bytes.begin() + 24),
            (std::vector<uint8_t>{0x80, 0x40, 0x00, 0x00}));  // header rate 1.0
  const size_t data = static_cast<size_t>(bytes[16] | (bytes[17] << 8)) * 512 - 512;
  EXPECT_EQ(std::vector<uint8_t>(bytes.begin() + data, bytes.begin() + data + 16),
            (std::vector<uint8_t>{0xC8, 0x43, 0, 0,     // 100.0
                                  0x80, 0xC0, 0, 0,     // -1.0
                                  0x00, 0x40, 0, 0,     // 0.5
                                  0, 0, 0, 0}));        // residual 0.0
}

class C3dRoundTripTest : public ::testing::TestWithParam<C3dProcessor> {};

TEST_P(C3dRoundTripTest, FloatStorage) {
  Recording in = MakeRecording(5, 200, 120.0, 7);
  in.first_frame_number = 17;
  in.manufacturer = "Test Lab";
  C3dWriteOptions options;
  options.processor = GetParam();
  const Recording out = RoundTrip(in, options, "float.c3d");
  ExpectSameRecording(in, out, 1e-12);  // only float rounding
  EXPECT_EQ(out.manufacturer, "Test Lab");
  EXPECT_EQ(out.source_units, "mm");
}

TEST_P(C3dRoundTripTest, Int16Storage) {
  const Recording in = MakeRecording(4, 100, 60.0, 11);
  C3dWriteOptions options;
  options.processor = GetParam();
  options.int16_storage = true;
  const std::string path = TempPath("int16.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(in, path, options, &error)) << error;
  Recording out;
  C3dFileInfo info;
  const std::vector<uint8_t> bytes = ReadBytes(path);
  std::remove(path.c_str());
  ASSERT_TRUE(ReadC3dFromMemory(bytes.data(), bytes.size(), path, &out, &info, &error)) << error;
  EXPECT_FALSE(info.float_storage);
  EXPECT_GT(info.point_scale, 0.0);
  // Scale = max |coordinate| / 32000: quantization error at most half a count.
  double max_abs_mm = 0.0;
  for (int f = 0; f < in.num_frames(); ++f) {
    for (int m = 0; m < in.num_markers(); ++m) {
      if (in.IsSeen(f, m)) max_abs_mm = std::max(max_abs_mm, 1000 * in.Position(f, m).cwiseAbs().maxCoeff());
    }
  }
  EXPECT_NEAR(info.point_scale, max_abs_mm / 32000.0, 1e-6 * max_abs_mm);
  ExpectSameRecording(in, out, 0.5 * info.point_scale * 1e-3 * (1 + 1e-6));
}

INSTANTIATE_TEST_SUITE_P(AllProcessors, C3dRoundTripTest,
                         ::testing::Values(C3dProcessor::kIntel, C3dProcessor::kDec,
                                           C3dProcessor::kMips),
                         [](const ::testing::TestParamInfo<C3dProcessor>& info) {
                           return info.param == C3dProcessor::kIntel ? std::string("Intel")
                                  : info.param == C3dProcessor::kDec ? std::string("Dec")
                                                                      : std::string("Mips");
                         });

TEST(C3dWriterTest, UnitsMetresAndCentimetres) {
  const Recording in = MakeRecording(2, 30, 100.0, 3);
  for (const char* units : {"m", "cm", "mm"}) {
    C3dWriteOptions options;
    options.units = units;
    const Recording out = RoundTrip(in, options, std::string("units_") + units + ".c3d");
    EXPECT_EQ(out.source_units, units);
    ExpectSameRecording(in, out, 1e-12);
  }
}

TEST(C3dWriterTest, ThreeHundredLabelsUseLabels2) {
  const Recording in = MakeRecording(300, 20, 100.0, 5);
  const std::string path = TempPath("many.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(in, path, C3dWriteOptions(), &error)) << error;
  const std::vector<uint8_t> bytes = ReadBytes(path);
  const std::string text(bytes.begin(), bytes.end());
  EXPECT_NE(text.find("LABELS2"), std::string::npos);
  Recording out;
  ASSERT_TRUE(ReadC3d(path, &out, &error)) << error;
  std::remove(path.c_str());
  ExpectSameRecording(in, out, 1e-12);
}

TEST(C3dWriterTest, LongRecordingsBeyond16BitFrameCounts) {
  // 40000 frames: POINT:FRAMES as float. 70000 frames from frame 70000: TRIAL fields.
  for (int frames : {40000, 70000}) {
    Recording in({"a", "b"}, 1000.0);
    in.first_frame_number = frames;
    for (int f = 0; f < frames; ++f) {
      in.AddFrame(f / 1000.0);
      in.SetPosition(f, 0, Eigen::Vector3d(0.001 * (f % 100), 0.25, -0.5));
      if (f % 3) in.SetPosition(f, 1, Eigen::Vector3d(1.0, 2.0, 3.0));
    }
    C3dWriteOptions options;
    options.int16_storage = frames == 70000;
    options.scale = 0.1;
    const Recording out = RoundTrip(in, options, "long.c3d");
    ExpectSameRecording(in, out, options.int16_storage ? 0.5 * 0.1e-3 + 1e-12 : 1e-12);
  }
}

TEST(C3dWriterTest, RealCapturesRoundTrip) {
  std::string dir = MOCAP_SHARED_DATA_DIR;
  if (const char* env = std::getenv("MOCAP_SHARED_DATA_DIR")) dir = env;
  Recording in;
  std::string error;
  if (!std::ifstream(dir + "/Vicon.c3d")) {
    GTEST_SKIP() << dir << "/Vicon.c3d not found (set MOCAP_SHARED_DATA_DIR to the shared data)";
  }
  for (const char* name : {"Vicon.c3d", "Qualisys.c3d", "kinematics_racing_propulsion.c3d"}) {
    ASSERT_TRUE(ReadC3d(dir + "/" + name, &in, &error)) << error;
    C3dWriteOptions options;
    options.units = in.source_units;
    const Recording out = RoundTrip(in, options, std::string("real_") + name);
    ExpectSameRecording(in, out, 1e-12);  // same units: float -> double -> float is exact
    EXPECT_EQ(out.manufacturer, in.manufacturer);
  }
}

TEST(C3dWriterTest, EmptyRecordingRoundTrips) {
  const Recording in({}, 50.0);
  const Recording out = RoundTrip(in, C3dWriteOptions(), "empty.c3d");
  EXPECT_EQ(out.num_markers(), 0);
  EXPECT_EQ(out.num_frames(), 0);
  EXPECT_DOUBLE_EQ(out.rate_hz(), 50.0);
}

TEST(C3dWriterTest, RejectsBadOptionsAndLeavesNoFile) {
  const Recording in = MakeRecording(2, 5, 100.0, 9);
  const std::string path = TempPath("bad.c3d");
  std::string error;
  C3dWriteOptions options;
  options.units = "furlong";
  EXPECT_FALSE(WriteC3d(in, path, options, &error));
  EXPECT_NE(error.find("furlong"), std::string::npos) << error;
  EXPECT_FALSE(std::ifstream(path).good());

  // int16 with a scale too small for the coordinates: the error names frame and marker.
  options = C3dWriteOptions();
  options.int16_storage = true;
  options.scale = 1e-3;  // 1 um per count: |x| > 32.767 mm overflows
  EXPECT_FALSE(WriteC3d(in, path, options, &error));
  EXPECT_NE(error.find("frame 0"), std::string::npos) << error;
  EXPECT_NE(error.find("body:marker_0"), std::string::npos) << error;
  EXPECT_FALSE(std::ifstream(path).good());  // atomic: nothing left behind

  Recording long_label({std::string(300, 'x')}, 100.0);
  EXPECT_FALSE(WriteC3d(long_label, path, C3dWriteOptions(), &error));
  EXPECT_NE(error.find("255"), std::string::npos) << error;

  EXPECT_FALSE(WriteC3d(in, "/nonexistent/dir/out.c3d", C3dWriteOptions(), &error));
  EXPECT_NE(error.find("/nonexistent/dir/out.c3d"), std::string::npos) << error;
}

// The reader trims labels (C3D pads them with spaces): labels that are the same
// after trimming would read back as one label repeated, so the writer refuses them.
TEST(C3dWriterTest, RefusesLabelsThatWouldNotBeUnique) {
  const std::string path = TempPath("same_labels.c3d");
  for (const std::vector<std::string>& labels :
       {std::vector<std::string>{"a", "b", "a"}, std::vector<std::string>{"RTHI", " RTHI  "}}) {
    Recording in(labels, 100.0);
    in.AddFrame(0.0);
    for (int m = 0; m < in.num_markers(); ++m) in.SetPosition(0, m, Eigen::Vector3d(1, 2, 3 + m));
    std::string error;
    EXPECT_FALSE(WriteC3d(in, path, C3dWriteOptions(), &error));
    EXPECT_EQ(error.rfind(path + ": markers 1 ('" + labels[0] + "') and " +
                              std::to_string(labels.size()) + " ('" + labels.back() + "')",
                          0),
              0u)
        << error;
    EXPECT_NE(error.find("must be unique"), std::string::npos) << error;
    EXPECT_FALSE(std::ifstream(path).good());
  }
  // Labels that differ only in case, or that a reader would name by number, are written.
  Recording distinct({"a", "A", "", " "}, 100.0);
  distinct.AddFrame(0.0);
  const Recording out = RoundTrip(distinct, C3dWriteOptions(), "distinct_labels.c3d");
  EXPECT_EQ(out.labels(), (std::vector<std::string>{"a", "A", "point3", "point4"}));
  EXPECT_TRUE(out.read_warnings.empty());
}

// A VAX F float stops at (1 - 2^-24) * 2^127, about 1.70e38, below the IEEE
// single's 3.40e38: a coordinate between the two is writable on Intel and MIPS
// and refused on DEC with the range error (a fuzzer-made DEC file with int16
// data and a huge POINT:SCALE read such coordinates and failed to write back).
TEST(C3dWriterTest, DecRefusesCoordinatesBeyondTheVaxRange) {
  const double vax_max = std::ldexp(1.0 - std::ldexp(1.0, -24), 127);
  Recording beyond({"M"}, 100.0);
  beyond.AddFrame(0.0);
  beyond.SetPosition(0, 0, Eigen::Vector3d(2e38 * 1e-3, 1e-3, 0.0));  // 2e38 mm
  std::string error;
  C3dWriteOptions options;
  options.processor = C3dProcessor::kDec;
  const std::string path = TempPath("beyond_vax.c3d");
  EXPECT_FALSE(WriteC3d(beyond, path, options, &error));
  EXPECT_NE(error.find("exceeds the range of a C3D float"), std::string::npos) << error;
  EXPECT_FALSE(std::ifstream(path).good());
  for (C3dProcessor ieee : {C3dProcessor::kIntel, C3dProcessor::kMips}) {
    options.processor = ieee;
    const Recording out = RoundTrip(beyond, options, "beyond_vax_ieee.c3d");
    ASSERT_EQ(out.num_frames(), 1);
    EXPECT_NEAR(out.Position(0, 0).x(), 2e35, 2e35 * 1e-7);
  }

  // The largest VAX value itself is written and read back exactly.
  Recording at_limit({"M"}, 100.0);
  at_limit.AddFrame(0.0);
  at_limit.SetPosition(0, 0, Eigen::Vector3d(-vax_max * 1e-3, 1e-3, 0.0));
  options.processor = C3dProcessor::kDec;
  const Recording out = RoundTrip(at_limit, options, "at_vax_limit.c3d");
  ASSERT_EQ(out.num_frames(), 1);
  ASSERT_TRUE(out.IsSeen(0, 0));
  EXPECT_NEAR(out.Position(0, 0).x() * 1e3, -vax_max, vax_max * 1e-12);
}

TEST(C3dWriterTest, OverwritesAtomically) {
  const std::string path = TempPath("overwrite.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(MakeRecording(1, 3, 100.0, 1), path, C3dWriteOptions(), &error)) << error;
  ASSERT_TRUE(WriteC3d(MakeRecording(2, 4, 50.0, 2), path, C3dWriteOptions(), &error)) << error;
  Recording out;
  ASSERT_TRUE(ReadC3d(path, &out, &error)) << error;
  EXPECT_EQ(out.num_markers(), 2);
  EXPECT_EQ(out.num_frames(), 4);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace mocap
