#include "mocap/io/marker_csv.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

#include "mocap/io/c3d.h"
#include "mocap/io/recording_file.h"

namespace mocap {
namespace {

bool ReadText(const std::string& text, Recording* recording, std::string* error) {
  std::istringstream in(text);
  return ReadMarkerCsvFromStream(in, "test.csv", recording, error);
}

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/marker_csv_test_" + std::to_string(::getpid()) + "_" + name;
}

std::string ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::string SharedDataDir() {
  const char* env = std::getenv("MOCAP_SHARED_DATA_DIR");
  return env != nullptr ? env : MOCAP_SHARED_DATA_DIR;
}

bool FileExists(const std::string& path) { return std::ifstream(path).good(); }

// Exact equality of everything the CSV carries.
void ExpectSameRecording(const Recording& a, const Recording& b) {
  ASSERT_EQ(a.labels(), b.labels());
  ASSERT_EQ(a.num_frames(), b.num_frames());
  EXPECT_EQ(a.rate_hz(), b.rate_hz());
  EXPECT_EQ(a.planar, b.planar);
  EXPECT_EQ(a.has_controls(), b.has_controls());
  for (int f = 0; f < a.num_frames(); ++f) {
    ASSERT_EQ(a.time_s(f), b.time_s(f)) << "frame " << f;
    for (int m = 0; m < a.num_markers(); ++m) {
      ASSERT_EQ(a.IsSeen(f, m), b.IsSeen(f, m)) << "frame " << f << " marker " << m;
      if (a.IsSeen(f, m)) {
        ASSERT_EQ(a.Position(f, m), b.Position(f, m)) << "frame " << f << " marker " << m;
      }
    }
    ASSERT_EQ(a.controls(f).has_value(), b.controls(f).has_value()) << "frame " << f;
    if (a.controls(f)) {
      EXPECT_EQ(a.controls(f)->u_throttle, b.controls(f)->u_throttle);
      EXPECT_EQ(a.controls(f)->u_steering, b.controls(f)->u_steering);
    }
  }
}

TEST(MarkerCsvTest, ReadsLabelsPositionsMissingCellsAndControls) {
  const std::string text =
      "time_s,WheelchairL:Marker1_x_m,WheelchairL:Marker1_y_m,WheelchairL:Marker1_z_m,"
      "\"my marker, 2_x_m\",\"my marker, 2_y_m\",\"my marker, 2_z_m\",u_throttle,u_steering\n"
      "0.00,1.5,-2.25,3,4,5,6,80,61\n"
      "0.01,,,,4.5, 5.5 ,+6.5,,\n"
      "0.02,nan,NaN,-nan,1e-3,2E2,-0,81.5,60\n";
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText(text, &recording, &error)) << error;
  ASSERT_EQ(recording.labels(),
            (std::vector<std::string>{"WheelchairL:Marker1", "my marker, 2"}));
  ASSERT_EQ(recording.num_frames(), 3);
  EXPECT_FALSE(recording.planar);
  EXPECT_EQ(recording.source_units, "m");
  EXPECT_DOUBLE_EQ(recording.rate_hz(), 100.0);
  EXPECT_EQ(recording.time_s(1), 0.01);
  EXPECT_EQ(recording.Position(0, 0), Eigen::Vector3d(1.5, -2.25, 3.0));
  EXPECT_EQ(recording.Position(1, 1), Eigen::Vector3d(4.5, 5.5, 6.5));
  EXPECT_EQ(recording.Position(2, 1), Eigen::Vector3d(1e-3, 200.0, 0.0));
  EXPECT_TRUE(std::signbit(recording.Position(2, 1).z()));
  EXPECT_FALSE(recording.IsSeen(1, 0));
  EXPECT_FALSE(recording.IsSeen(2, 0));
  ASSERT_TRUE(recording.has_controls());
  ASSERT_TRUE(recording.controls(0).has_value());
  EXPECT_EQ(recording.controls(0)->u_throttle, 80.0);
  EXPECT_EQ(recording.controls(0)->u_steering, 61.0);
  EXPECT_FALSE(recording.controls(1).has_value());
  EXPECT_EQ(recording.controls(2)->u_throttle, 81.5);
}

TEST(MarkerCsvTest, PlanarFileHasZeroZ) {
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText("time_s,a_x_m,a_y_m,b_y_m,b_x_m\n0,1,2,3,4\n0.1,5,6,,\n", &recording,
                       &error))
      << error;
  EXPECT_TRUE(recording.planar);
  ASSERT_EQ(recording.labels(), (std::vector<std::string>{"a", "b"}));
  // Columns may come in any order; b's x is the fifth column.
  EXPECT_EQ(recording.Position(0, 1), Eigen::Vector3d(4.0, 3.0, 0.0));
  EXPECT_EQ(recording.Position(1, 0), Eigen::Vector3d(5.0, 6.0, 0.0));
  EXPECT_FALSE(recording.IsSeen(1, 1));
  EXPECT_FALSE(recording.has_controls());
  EXPECT_DOUBLE_EQ(recording.rate_hz(), 10.0);
}

TEST(MarkerCsvTest, RateIsTheMedianStep) {
  // Steps 0.01, 0.01, 0.05 (a dropped stretch), 0.01: the median is 0.01 s.
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText("time_s,a_x_m,a_y_m\n0,,\n0.01,,\n0.02,,\n0.07,,\n0.08,,\n", &recording,
                       &error))
      << error;
  EXPECT_EQ(recording.rate_hz(), 100.0);
  // An even number of steps takes the mean of the two middle ones: (0.02 + 0.04) / 2.
  ASSERT_TRUE(ReadText("time_s\n0\n0.02\n0.06\n", &recording, &error)) << error;
  EXPECT_NEAR(recording.rate_hz(), 1.0 / 0.03, 1e-9);
  EXPECT_EQ(recording.num_markers(), 0);
}

TEST(MarkerCsvTest, RateOfTimesWrittenAsFrameOverRateIsExact) {
  // 69.99 Hz (kinematics_racing_propulsion.c3d): frame / rate has round-off in every step.
  std::string text = "time_s\n";
  for (int f = 0; f < 700; ++f) {
    char line[64];
    std::snprintf(line, sizeof(line), "%.17g\n", f / 69.99);
    text += line;
  }
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText(text, &recording, &error)) << error;
  EXPECT_EQ(recording.rate_hz(), 69.99);
}

TEST(MarkerCsvTest, OneRowHasUnknownRate) {
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText("time_s,a_x_m,a_y_m,a_z_m\n2.5,1,2,3\n", &recording, &error)) << error;
  EXPECT_EQ(recording.num_frames(), 1);
  EXPECT_EQ(recording.rate_hz(), 0.0);
  EXPECT_EQ(recording.time_s(0), 2.5);
}

TEST(MarkerCsvTest, AcceptsCrLfByteOrderMarkAndBlankLines) {
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText("\xEF\xBB\xBFtime_s,a_x_m,a_y_m,a_z_m\r\n\r\n0,1,2,3\r\n0.5,4,5,6\r\n\r\n",
                       &recording, &error))
      << error;
  EXPECT_EQ(recording.labels(), (std::vector<std::string>{"a"}));
  EXPECT_EQ(recording.num_frames(), 2);
  EXPECT_EQ(recording.Position(1, 0), Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(recording.rate_hz(), 2.0);
}

TEST(MarkerCsvTest, ControlColumnsWithNoValuesGiveNoControls) {
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadText("time_s,u_throttle,u_steering\n0,,\n1,nan,nan\n", &recording, &error))
      << error;
  EXPECT_FALSE(recording.has_controls());
}

struct MalformedCase {
  const char* name;
  const char* text;
  const char* expected;  // substring of the error
};

class MalformedCsvTest : public ::testing::TestWithParam<MalformedCase> {};

TEST_P(MalformedCsvTest, IsRejectedWithFileLineAndColumn) {
  const MalformedCase& c = GetParam();
  Recording recording;
  std::string error;
  EXPECT_FALSE(ReadText(c.text, &recording, &error)) << c.name;
  EXPECT_NE(error.find(c.expected), std::string::npos)
      << c.name << ": expected '" << c.expected << "' in: " << error;
  EXPECT_EQ(error.rfind("test.csv", 0), 0u) << "the message must start with the file name: "
                                             << error;
}

const MalformedCase kMalformedCases[] = {
    {"EmptyFile", "", "test.csv: empty file"},
    {"OnlyBlankLines", "\n\r\n\n", "test.csv: empty file"},
    {"HeaderOnly", "time_s,a_x_m,a_y_m,a_z_m\n", "no data rows"},
    {"FirstColumnNotTime", "t,a_x_m,a_y_m\n0,1,2\n", "test.csv:1:1: the first header column"},
    {"UnknownColumn", "time_s,a_x_m,a_y_m,speed\n0,1,2,3\n",
     "test.csv:1:4: header column 'speed' is not"},
    {"UnitlessCoordinate", "time_s,a_x,a_y\n0,1,2\n", "test.csv:1:2: header column 'a_x'"},
    {"DuplicateLabel", "time_s,a_x_m,a_y_m,a_z_m,a_x_m\n0,1,2,3,4\n",
     "test.csv:1:5: duplicate column 'a_x_m'"},
    {"DuplicateTime", "time_s,time_s\n0,1\n", "test.csv:1:2: column 'time_s' appears twice"},
    {"DuplicateControl", "time_s,u_throttle,u_steering,u_throttle\n0,1,2,3\n",
     "test.csv:1:4: column 'u_throttle' appears twice"},
    {"EmptyLabel", "time_s,_x_m,_y_m\n0,1,2\n", "empty marker label"},
    {"MarkerWithoutY", "time_s,a_x_m,a_z_m\n0,1,2\n", "marker 'a' has no column 'a_y_m'"},
    {"ZOnSomeMarkersOnly", "time_s,a_x_m,a_y_m,a_z_m,b_x_m,b_y_m\n0,1,2,3,4,5\n",
     "marker 'b' has no column 'b_z_m'"},
    {"ThrottleWithoutSteering", "time_s,u_throttle\n0,1\n", "u_throttle but no u_steering"},
    {"UnclosedQuote", "time_s,\"a_x_m,a_y_m\n0,1\n", "test.csv:1:2: quoted field has no closing"},
    {"TextAfterQuote", "time_s,\"a\"_x_m,a_y_m\n0,1,2\n", "test.csv:1:2: unexpected character"},
    {"RaggedShortRow", "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,3\n0.1,1,2\n",
     "test.csv:3: ragged row: 3 cells, the header has 4 columns"},
    {"RaggedLongRow", "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,3,\n",
     "test.csv:2: ragged row: 5 cells, the header has 4 columns"},
    {"NonNumericCell", "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,3\n0.1,1,two,3\n",
     "test.csv:3:3: column 'a_y_m': not a number: 'two'"},
    {"NumberWithTrailingText", "time_s,a_x_m,a_y_m,a_z_m\n0,1m,2,3\n",
     "test.csv:2:2: column 'a_x_m': not a number: '1m'"},
    {"HexNumber", "time_s,a_x_m,a_y_m,a_z_m\n0,0x10,2,3\n", "test.csv:2:2: column 'a_x_m'"},
    {"PartialCoordinates", "time_s,a_x_m,a_y_m,a_z_m\n0,1,,3\n",
     "test.csv:2:3: column 'a_y_m': empty while 'a_x_m'"},
    {"PartialPlanarCoordinates", "time_s,a_x_m,a_y_m\n0,nan,2\n",
     "test.csv:2:2: column 'a_x_m': empty while 'a_y_m'"},
    {"PartialControls", "time_s,u_throttle,u_steering\n0,80,\n",
     "test.csv:2:3: column 'u_steering': empty while 'u_throttle'"},
    {"InfiniteCoordinate", "time_s,a_x_m,a_y_m,a_z_m\n0,1,inf,3\n",
     "test.csv:2:3: column 'a_y_m': infinite value 'inf'"},
    {"OverflowingCoordinate", "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,1e999\n",
     "test.csv:2:4: column 'a_z_m': infinite value"},
    {"TimeNotIncreasing", "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,3\n0.2,1,2,3\n0.1,1,2,3\n",
     "test.csv:4:1: column 'time_s': time 0.10000000000000001 s is not after"},
    {"TimeRepeated", "time_s\n0\n0\n", "test.csv:3:1: column 'time_s': time 0 s is not after"},
    {"NanTime", "time_s,a_x_m,a_y_m\nnan,1,2\n", "test.csv:2:1: column 'time_s': time is missing"},
    {"EmptyTime", "time_s,a_x_m,a_y_m\n0,1,2\n,1,2\n",
     "test.csv:3:1: column 'time_s': time is missing"},
    {"InfiniteTime", "time_s\n0\n-inf\n", "test.csv:3:1: column 'time_s': time is infinite"},
    {"NonNumericTime", "time_s\n12:00:01\n", "test.csv:2:1: column 'time_s': not a number"},
    {"TimeStepUnderflowsRate", "time_s\n0\n4e-324\n", "gives no finite capture rate"},
};

INSTANTIATE_TEST_SUITE_P(AllCases, MalformedCsvTest, ::testing::ValuesIn(kMalformedCases),
                         [](const ::testing::TestParamInfo<MalformedCase>& info) {
                           return std::string(info.param.name);
                         });

TEST(MarkerCsvTest, LongBadCellIsShortenedInTheMessage) {
  Recording recording;
  std::string error;
  const std::string junk(100000, 'q');
  EXPECT_FALSE(ReadText("time_s,a_x_m,a_y_m\n0,1," + junk + "\n", &recording, &error));
  EXPECT_NE(error.find("test.csv:2:3: column 'a_y_m': not a number: 'qqq"), std::string::npos)
      << error.substr(0, 200);
  EXPECT_NE(error.find("...' (100000 bytes)"), std::string::npos) << error.substr(0, 200);
  EXPECT_LT(error.size(), 200u);
}

TEST(MarkerCsvTest, MissingFileIsAnError) {
  Recording recording;
  std::string error;
  EXPECT_FALSE(ReadMarkerCsv("/nonexistent/dir/markers.csv", &recording, &error));
  EXPECT_NE(error.find("cannot open '/nonexistent/dir/markers.csv'"), std::string::npos) << error;
}

// A recording with awkward labels, missing samples and sparse controls.
Recording MakeRandomRecording(uint32_t seed, bool planar, bool with_controls,
                              bool extreme_values = true) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> position(-5.0, 5.0);
  std::bernoulli_distribution missing(0.2);
  Recording recording({"car:M1", "Wheelchair L:Marker 2", "odd,\"label\"", "x_m"}, 120.0);
  recording.planar = planar;
  for (int f = 0; f < 200; ++f) {
    recording.AddFrame(f / 120.0 + 3.0);
    for (int m = 0; m < recording.num_markers(); ++m) {
      if (missing(rng)) continue;
      recording.SetPosition(
          f, m, Eigen::Vector3d(position(rng), position(rng), planar ? 0.0 : position(rng)));
    }
    if (with_controls && f % 3 != 0) recording.SetControls(f, Controls{position(rng), f * 0.1});
  }
  if (!extreme_values) return recording;
  // Values that a short decimal form would not round-trip, and extremes.
  recording.SetPosition(1, 0, Eigen::Vector3d(0.1, 1.0 / 3.0, planar ? 0.0 : -1e-310));
  recording.SetPosition(2, 0, Eigen::Vector3d(1e300, -0.0, planar ? 0.0 : 6.02214076e23));
  return recording;
}

TEST(MarkerCsvTest, RoundTripIsExact) {
  for (const bool planar : {false, true}) {
    for (const bool with_controls : {false, true}) {
      SCOPED_TRACE(::testing::Message() << "planar " << planar << " controls " << with_controls);
      const Recording original = MakeRandomRecording(42, planar, with_controls);
      const std::string path = TempPath("round_trip.csv");
      std::string error;
      ASSERT_TRUE(WriteMarkerCsv(original, path, &error)) << error;
      Recording read;
      ASSERT_TRUE(ReadMarkerCsv(path, &read, &error)) << error;
      ExpectSameRecording(original, read);
      // Writing what was read gives the same bytes.
      const std::string first = ReadWholeFile(path);
      ASSERT_TRUE(WriteMarkerCsv(read, path, &error)) << error;
      EXPECT_EQ(ReadWholeFile(path), first);
      std::remove(path.c_str());
    }
  }
}

TEST(MarkerCsvTest, WriterUsesContractHeaderAndEmptyCells) {
  Recording recording({"car:M1"}, 10.0);
  recording.AddFrame(0.0);
  recording.AddFrame(0.1);
  recording.SetPosition(0, 0, Eigen::Vector3d(1.0, 2.5, -3.0));
  recording.SetControls(1, Controls{80.0, 61.5});
  const std::string path = TempPath("contract.csv");
  std::string error;
  ASSERT_TRUE(WriteMarkerCsv(recording, path, &error)) << error;
  EXPECT_EQ(ReadWholeFile(path),
            "time_s,car:M1_x_m,car:M1_y_m,car:M1_z_m,u_throttle,u_steering\n"
            "0,1,2.5,-3,,\n"
            "0.1,,,,80,61.5\n");
  recording.planar = true;
  ASSERT_TRUE(WriteMarkerCsv(recording, path, &error)) << error;
  EXPECT_EQ(ReadWholeFile(path),
            "time_s,car:M1_x_m,car:M1_y_m,u_throttle,u_steering\n0,1,2.5,,\n0.1,,,80,61.5\n");
  std::remove(path.c_str());
}

TEST(MarkerCsvTest, WriterRefusesWhatItCouldNotReadBackAndLeavesTheFileAlone) {
  const std::string path = TempPath("refused.csv");
  {
    std::ofstream out(path);
    out << "previous content\n";
  }
  std::string error;
  Recording duplicate({"a", "a"}, 10.0);
  duplicate.AddFrame(0.0);
  EXPECT_FALSE(WriteMarkerCsv(duplicate, path, &error));
  EXPECT_NE(error.find("'a' appears twice"), std::string::npos) << error;

  Recording empty({"a"}, 10.0);
  EXPECT_FALSE(WriteMarkerCsv(empty, path, &error));
  EXPECT_NE(error.find("no frames"), std::string::npos) << error;

  Recording backwards({"a"}, 10.0);
  backwards.AddFrame(1.0);
  backwards.AddFrame(0.5);
  EXPECT_FALSE(WriteMarkerCsv(backwards, path, &error));
  EXPECT_NE(error.find("frame 1"), std::string::npos) << error;

  Recording newline({"a\nb"}, 10.0);
  newline.AddFrame(0.0);
  EXPECT_FALSE(WriteMarkerCsv(newline, path, &error));
  EXPECT_NE(error.find("line break"), std::string::npos) << error;

  Recording bad_controls({"a"}, 10.0);
  bad_controls.AddFrame(0.0);
  bad_controls.SetControls(0, Controls{std::numeric_limits<double>::infinity(), 0.0});
  EXPECT_FALSE(WriteMarkerCsv(bad_controls, path, &error));
  EXPECT_NE(error.find("not finite"), std::string::npos) << error;

  EXPECT_EQ(ReadWholeFile(path), "previous content\n");
  std::remove(path.c_str());

  Recording fine({"a"}, 10.0);
  fine.AddFrame(0.0);
  EXPECT_FALSE(WriteMarkerCsv(fine, "/nonexistent/dir/out.csv", &error));
  EXPECT_NE(error.find("/nonexistent/dir/out.csv"), std::string::npos) << error;
}

TEST(RecordingFileTest, DispatchesByExtensionCaseInsensitively) {
  const Recording original = MakeRandomRecording(7, false, true);
  const std::string path = TempPath("dispatch.CSV");
  std::string error;
  ASSERT_TRUE(WriteRecording(original, path, &error)) << error;
  Recording read;
  ASSERT_TRUE(ReadRecording(path, &read, &error)) << error;
  ExpectSameRecording(original, read);
  std::remove(path.c_str());

  EXPECT_FALSE(ReadRecording(TempPath("markers.txt"), &read, &error));
  EXPECT_NE(error.find("unknown file type '.txt'; expected .c3d"), std::string::npos) << error;
  EXPECT_FALSE(WriteRecording(original, TempPath("markers"), &error));
  EXPECT_NE(error.find("(no extension)"), std::string::npos) << error;
  EXPECT_FALSE(ReadRecording("/tmp.d/markers", &read, &error));
  EXPECT_NE(error.find("(no extension)"), std::string::npos) << error;
  // Missing files get the reader's own error, with the path.
  EXPECT_FALSE(ReadRecording("/nonexistent/x.csv", &read, &error));
  EXPECT_NE(error.find("/nonexistent/x.csv"), std::string::npos) << error;
  EXPECT_FALSE(ReadRecording("/nonexistent/x.C3D", &read, &error));
  EXPECT_NE(error.find("/nonexistent/x.C3D"), std::string::npos) << error;
}

// C3D (float, mm) -> read -> CSV -> read gives the recording that the C3D reader gave.
void ExpectCsvReproducesC3d(const Recording& from_c3d, const std::string& csv_path) {
  std::string error;
  ASSERT_TRUE(WriteMarkerCsv(from_c3d, csv_path, &error)) << error;
  Recording from_csv;
  ASSERT_TRUE(ReadMarkerCsv(csv_path, &from_csv, &error)) << error;
  ASSERT_EQ(from_csv.labels(), from_c3d.labels());
  ASSERT_EQ(from_csv.num_frames(), from_c3d.num_frames());
  EXPECT_NEAR(from_csv.rate_hz(), from_c3d.rate_hz(), 1e-6 * from_c3d.rate_hz());
  int seen = 0;
  for (int f = 0; f < from_c3d.num_frames(); ++f) {
    ASSERT_EQ(from_csv.time_s(f), from_c3d.time_s(f));
    for (int m = 0; m < from_c3d.num_markers(); ++m) {
      ASSERT_EQ(from_csv.IsSeen(f, m), from_c3d.IsSeen(f, m)) << "frame " << f << " marker " << m;
      if (!from_c3d.IsSeen(f, m)) continue;
      ++seen;
      ASSERT_LE((from_csv.Position(f, m) - from_c3d.Position(f, m)).cwiseAbs().maxCoeff(), 1e-9)
          << "frame " << f << " marker " << m;
    }
  }
  EXPECT_GT(seen, 0);
  std::remove(csv_path.c_str());
}

TEST(MarkerCsvC3dTest, InMemoryRecordingThroughC3dAndCsv) {
  const Recording original = MakeRandomRecording(3, false, false, /*extreme_values=*/false);
  const std::string c3d_path = TempPath("through.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(original, c3d_path, C3dWriteOptions(), &error)) << error;
  Recording from_c3d;
  ASSERT_TRUE(ReadC3d(c3d_path, &from_c3d, &error)) << error;
  ASSERT_EQ(from_c3d.labels(), original.labels());
  ASSERT_EQ(from_c3d.num_frames(), original.num_frames());
  // The C3D keeps the seen pattern; positions to float precision (mm, 24-bit mantissa).
  for (int f = 0; f < original.num_frames(); ++f) {
    for (int m = 0; m < original.num_markers(); ++m) {
      ASSERT_EQ(from_c3d.IsSeen(f, m), original.IsSeen(f, m)) << "frame " << f << " marker " << m;
      if (!original.IsSeen(f, m)) continue;
      ASSERT_LE((from_c3d.Position(f, m) - original.Position(f, m)).cwiseAbs().maxCoeff(), 1e-6)
          << "frame " << f << " marker " << m;
    }
  }
  ExpectCsvReproducesC3d(from_c3d, TempPath("through.csv"));
  std::remove(c3d_path.c_str());
}

TEST(MarkerCsvC3dTest, ViconC3dThroughCsv) {
  const std::string path = SharedDataDir() + "/Vicon.c3d";
  if (!FileExists(path)) {
    GTEST_SKIP() << path << " not found; set MOCAP_SHARED_DATA_DIR to the shared data folder";
  }
  Recording from_c3d;
  std::string error;
  ASSERT_TRUE(ReadRecording(path, &from_c3d, &error)) << error;
  EXPECT_EQ(from_c3d.num_markers(), 51);
  EXPECT_EQ(from_c3d.num_frames(), 580);
  ExpectCsvReproducesC3d(from_c3d, TempPath("vicon.csv"));
}

}  // namespace
}  // namespace mocap
