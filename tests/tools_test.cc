// Runs the built mocap_inspect and mocap_convert as subprocesses (from
// MOCAP_TOOLS_DIR): exit codes, key output lines and error messages.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "c3d_test_util.h"
#include "mocap/io/c3d.h"
#include "mocap/io/marker_csv.h"

namespace mocap {
namespace {

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

std::string ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

bool FileExists(const std::string& path) { return std::ifstream(path).good(); }

// Unique per process: ctest runs the tests of this file in parallel processes.
std::string Temp(const std::string& name) {
  return ::testing::TempDir() + "/tools_test_" + std::to_string(::getpid()) + "_" + name;
}

std::string ToolPath(const std::string& tool) { return std::string(MOCAP_TOOLS_DIR) + "/" + tool; }

// Runs `tool args` with stdout and stderr captured in files.
RunResult RunTool(const std::string& tool, const std::string& args) {
  RunResult result;
  const std::string out_path = Temp("stdout.txt");
  const std::string err_path = Temp("stderr.txt");
  const std::string command =
      "'" + ToolPath(tool) + "' " + args + " >'" + out_path + "' 2>'" + err_path + "'";
  const int status = std::system(command.c_str());
  if (status != -1 && WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  result.out = ReadWholeFile(out_path);
  result.err = ReadWholeFile(err_path);
  std::remove(out_path.c_str());
  std::remove(err_path.c_str());
  return result;
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

class ToolsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const char* tool : {"mocap_inspect", "mocap_convert"}) {
      ASSERT_TRUE(FileExists(ToolPath(tool)))
          << ToolPath(tool) << " is not built; build the targets mocap_inspect and mocap_convert";
    }
    // car:M1 misses frame 2, car:M2 frames 0-2, other is complete.
    csv_ = Temp("input.csv");
    std::ofstream out(csv_);
    out << "time_s,car:M1_x_m,car:M1_y_m,car:M1_z_m,car:M2_x_m,car:M2_y_m,car:M2_z_m,"
           "other_x_m,other_y_m,other_z_m\n"
           "0,1,2,3,,,,1,1,1\n"
           "0.01,1,2,3,,,,1,1,1\n"
           "0.02,,,,,,,1,1,1\n"
           "0.03,1,2,3,4,5,6,1,1,1\n";
  }
  void TearDown() override { std::remove(csv_.c_str()); }

  std::string csv_;
};

TEST_F(ToolsTest, InspectPrintsTheSummary) {
  const RunResult r = RunTool("mocap_inspect", "'" + csv_ + "'");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "markers   3\n")) << r.out;
  EXPECT_TRUE(Contains(r.out, "frames    4 (frames 1..4)\n")) << r.out;
  EXPECT_TRUE(Contains(r.out, "rate      100 Hz\n")) << r.out;
  EXPECT_TRUE(Contains(r.out, "car:M2         3      75.00      1              3          0.030\n"))
      << r.out;
  EXPECT_FALSE(Contains(r.out, "frames by number of markers missing")) << r.out;
}

TEST_F(ToolsTest, InspectBodyPrefixAddsTheHistogram) {
  const RunResult r = RunTool("mocap_inspect", "'" + csv_ + "' --body_prefix=car");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "markers   2 (body car)\n")) << r.out;
  EXPECT_FALSE(Contains(r.out, "\nother ")) << r.out;
  EXPECT_TRUE(Contains(r.out, "frames by number of markers missing (body car, 2 markers):"))
      << r.out;
  // Frame 3: none missing; frames 0, 1: one; frame 2: both.
  EXPECT_TRUE(Contains(r.out, "        0         1\n        1         2\n        2         1\n"))
      << r.out;
}

TEST_F(ToolsTest, InspectMarkerList) {
  const RunResult r = RunTool("mocap_inspect", "'" + csv_ + "' --markers=other,car:M1");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "markers   2 (body other,car:M1)\n")) << r.out;
  EXPECT_LT(r.out.find("\nother "), r.out.find("\ncar:M1 ")) << r.out;
}

TEST_F(ToolsTest, InspectUnknownLabelListsTheLabels) {
  RunResult r = RunTool("mocap_inspect", "'" + csv_ + "' --markers=car:M1,car:M9");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "unknown marker label 'car:M9'; 3 labels exist: 'car:M1' 'car:M2' "
                              "'other'"))
      << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  r = RunTool("mocap_inspect", "'" + csv_ + "' --body_prefix=truck");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "no marker label starts with 'truck:'; 3 labels exist")) << r.err;
  r = RunTool("mocap_inspect", "'" + csv_ + "' --body_prefix=car --markers=other");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "not both")) << r.err;
}

TEST_F(ToolsTest, InspectBadInput) {
  RunResult r = RunTool("mocap_inspect", "/nonexistent/capture.csv");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "cannot open '/nonexistent/capture.csv'")) << r.err;

  r = RunTool("mocap_inspect", "'" + Temp("capture.trc") + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "unknown file type '.trc'")) << r.err;

  const std::string bad = Temp("bad.csv");
  std::ofstream(bad) << "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,3\n0.1,1,two,3\n";
  r = RunTool("mocap_inspect", "'" + bad + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, bad + ":3:3: column 'a_y_m': not a number: 'two'")) << r.err;
  std::remove(bad.c_str());
}

TEST_F(ToolsTest, InspectBadFlagsAndArguments) {
  RunResult r = RunTool("mocap_inspect", "'" + csv_ + "' --body_prefx=car");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_TRUE(Contains(r.err, "unknown command line flag 'body_prefx'")) << r.err;
  r = RunTool("mocap_inspect", "");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "expected exactly one FILE argument, got 0")) << r.err;
  r = RunTool("mocap_inspect", "a.csv b.csv");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "got 2")) << r.err;
}

TEST_F(ToolsTest, HelpExplainsEveryFlag) {
  for (const char* tool : {"mocap_inspect", "mocap_convert"}) {
    const RunResult r = RunTool(tool, "--help");
    EXPECT_EQ(r.exit_code, 0) << tool;
    EXPECT_TRUE(Contains(r.out, std::string("Usage: ") + tool)) << r.out;
    EXPECT_TRUE(Contains(r.out, "-body_prefix (")) << r.out;
    EXPECT_TRUE(Contains(r.out, "-markers (")) << r.out;
    EXPECT_TRUE(Contains(r.out, "Exit status")) << r.out;
  }
}

TEST_F(ToolsTest, ConvertKeepsTheSelectedMarkers) {
  const std::string out = Temp("converted.csv");
  std::remove(out.c_str());
  const RunResult r = RunTool("mocap_convert", "'" + csv_ + "' '" + out + "' --body_prefix=car");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "wrote " + out + ": 2 of 3 markers, 4 frames at 100 Hz (from " + csv_ + ")\n");
  Recording converted;
  std::string error;
  ASSERT_TRUE(ReadMarkerCsv(out, &converted, &error)) << error;
  EXPECT_EQ(converted.labels(), (std::vector<std::string>{"car:M1", "car:M2"}));
  EXPECT_FALSE(converted.IsSeen(2, 0));
  EXPECT_EQ(converted.Position(3, 1), Eigen::Vector3d(4, 5, 6));
  std::remove(out.c_str());
}

TEST_F(ToolsTest, ConvertCsvToC3dAndBack) {
  const std::string c3d = Temp("converted.C3D");
  const std::string back = Temp("back.csv");
  RunResult r = RunTool("mocap_convert", "'" + csv_ + "' '" + c3d + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunTool("mocap_convert", "'" + c3d + "' '" + back + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  Recording original;
  Recording round_trip;
  std::string error;
  ASSERT_TRUE(ReadMarkerCsv(csv_, &original, &error)) << error;
  ASSERT_TRUE(ReadMarkerCsv(back, &round_trip, &error)) << error;
  ASSERT_EQ(round_trip.labels(), original.labels());
  ASSERT_EQ(round_trip.num_frames(), original.num_frames());
  for (int f = 0; f < original.num_frames(); ++f) {
    EXPECT_NEAR(round_trip.time_s(f), original.time_s(f), 1e-9);
    for (int m = 0; m < original.num_markers(); ++m) {
      ASSERT_EQ(round_trip.IsSeen(f, m), original.IsSeen(f, m)) << f << " " << m;
      if (original.IsSeen(f, m)) {
        EXPECT_LE((round_trip.Position(f, m) - original.Position(f, m)).norm(), 1e-6);
      }
    }
  }
  std::remove(c3d.c_str());
  std::remove(back.c_str());
}

TEST_F(ToolsTest, ConvertFailuresLeaveTheOutputAlone) {
  const std::string out = Temp("kept.csv");
  std::ofstream(out) << "previous\n";
  RunResult r = RunTool("mocap_convert", "'" + csv_ + "' '" + out + "' --markers=nope");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "unknown marker label 'nope'")) << r.err;
  const std::string bad = Temp("ragged.csv");
  std::ofstream(bad) << "time_s,a_x_m,a_y_m,a_z_m\n0,1,2,3\n0.1,1,2\n";
  r = RunTool("mocap_convert", "'" + bad + "' '" + out + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, bad + ":3: ragged row: 3 cells, the header has 4 columns")) << r.err;
  EXPECT_EQ(ReadWholeFile(out), "previous\n");
  r = RunTool("mocap_convert", "'" + csv_ + "' '" + Temp("out.json") + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "unknown file type '.json'")) << r.err;
  EXPECT_FALSE(FileExists(Temp("out.json")));
  r = RunTool("mocap_convert", "'" + csv_ + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "expected IN and OUT arguments")) << r.err;
  r = RunTool("mocap_convert", "'" + csv_ + "' '" + out + "' --marker=a");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_TRUE(Contains(r.err, "unknown command line flag 'marker'")) << r.err;
  EXPECT_EQ(ReadWholeFile(out), "previous\n");
  std::remove(bad.c_str());
  std::remove(out.c_str());
}

TEST_F(ToolsTest, InspectViconBox) {
  const char* env = std::getenv("MOCAP_SHARED_DATA_DIR");
  const std::string path = std::string(env != nullptr ? env : MOCAP_SHARED_DATA_DIR) + "/Vicon.c3d";
  if (!FileExists(path)) GTEST_SKIP() << path << " not found; set MOCAP_SHARED_DATA_DIR";
  const RunResult r = RunTool("mocap_inspect", "'" + path + "' --body_prefix=boite");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "markers   8 (body boite)\n")) << r.out;
  EXPECT_TRUE(Contains(r.out, "frames    580 (frames 1..580)\n")) << r.out;
  EXPECT_TRUE(Contains(r.out, "rate      100 Hz\n")) << r.out;
  EXPECT_TRUE(Contains(r.out, "units     mm")) << r.out;
  // The README's count: boite:gauche_ext misses 6 frames.
  EXPECT_TRUE(Contains(r.out, "\nboite:gauche_ext             6 ")) << r.out;
  EXPECT_TRUE(Contains(r.out, "\nboite:avant_gauche           0 ")) << r.out;
  EXPECT_TRUE(Contains(r.out, "frames by number of markers missing (body boite, 8 markers):"))
      << r.out;
}

// A C3D file whose header disagrees with its parameters (written by the project's
// writer, then header words 4-5 patched): the report lists one warning per header
// field, and the frames are those of the parameters.
TEST_F(ToolsTest, InspectShowsHeaderDisagreements) {
  Recording recording({"car:M1", "car:M2"}, 100.0);
  recording.first_frame_number = 10;
  for (int f = 0; f < 20; ++f) {
    recording.AddFrame(f / 100.0);
    recording.SetPosition(f, 0, Eigen::Vector3d(1.0 + 0.01 * f, 2.0, 3.0));
    if (f % 4 != 0) recording.SetPosition(f, 1, Eigen::Vector3d(4.0, 5.0 - 0.01 * f, 6.0));
  }
  const std::string path = Temp("header.c3d");
  std::string error;
  ASSERT_TRUE(WriteC3d(recording, path, C3dWriteOptions(), &error)) << error;
  std::vector<uint8_t> bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  c3d_test_util::PatchHeaderWord(84, 4, 12, &bytes);
  c3d_test_util::PatchHeaderWord(84, 5, 31, &bytes);
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
  }
  const RunResult r = RunTool("mocap_inspect", "'" + path + "'");
  std::remove(path.c_str());
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "frames    20 (frames 10..29)\n")) << r.out;
  EXPECT_TRUE(Contains(r.out,
                       "\nwarnings  2 (what the reader recovered from in the file)\n"
                       "  " + path + ": header word 4 (first frame) = 12 disagrees with "
                       "TRIAL:ACTUAL_START_FIELD = 10: TRIAL:ACTUAL_START_FIELD is used\n"
                       "  " + path + ": header word 5 (last frame) = 31 disagrees with "
                       "TRIAL:ACTUAL_END_FIELD = 29: TRIAL:ACTUAL_END_FIELD is used\n"))
      << r.out;
  EXPECT_TRUE(Contains(r.out, "\ncar:M2         5 ")) << r.out;  // frames 0, 4, 8, 12, 16
}

// mocap_evaluate --format=csv on a shared capture: the method column holds the
// plain name (as --methods takes it), the column offline says 0 or 1; the table
// keeps the human form "spline (offline)".
TEST_F(ToolsTest, EvaluateCsvHasPlainMethodNamesAndAnOfflineColumn) {
  ASSERT_TRUE(FileExists(ToolPath("mocap_evaluate"))) << "build the target mocap_evaluate";
  const char* env = std::getenv("MOCAP_SHARED_DATA_DIR");
  const std::string path = std::string(env != nullptr ? env : MOCAP_SHARED_DATA_DIR) + "/Vicon.c3d";
  if (!FileExists(path)) GTEST_SKIP() << path << " not found; set MOCAP_SHARED_DATA_DIR";
  const std::string args = "--input='" + path +
                           "' --body_prefix=boite --methods=hold,spline --gaps_s=0.25 "
                           "--max_trials=3 --quiet";
  const RunResult csv = RunTool("mocap_evaluate", args + " --format=csv");
  EXPECT_EQ(csv.exit_code, 0) << csv.err;
  EXPECT_EQ(csv.out.rfind("file,body,hidden,gap_s,method,offline,n,hidden_marker_rmse_m,"
                          "trial_rmse_mean_m,trial_rmse_ci95_m\n",
                          0),
            0u)
      << csv.out;
  for (int hidden = 1; hidden <= 7; ++hidden) {
    const std::string row = "\nVicon.c3d,boite," + std::to_string(hidden) + ",0.25,";
    EXPECT_TRUE(Contains(csv.out, row + "hold,0,3,")) << csv.out;
    EXPECT_TRUE(Contains(csv.out, row + "spline,1,3,")) << csv.out;
  }
  EXPECT_FALSE(Contains(csv.out, "(offline)")) << csv.out;
  const RunResult table = RunTool("mocap_evaluate", args);
  EXPECT_EQ(table.exit_code, 0) << table.err;
  EXPECT_TRUE(Contains(table.out, "spline (offline)")) << table.out;
}

// The shared quirk files (../shared/data/c3d_quirks) are read, each warning on
// stderr (convert) or in the report (inspect), naming the file.
TEST_F(ToolsTest, QuirkFilesAreReadWithTheirWarnings) {
  const char* env = std::getenv("MOCAP_SHARED_DATA_DIR");
  const std::string dir =
      std::string(env != nullptr ? env : MOCAP_SHARED_DATA_DIR) + "/c3d_quirks";
  for (const char* name : {"sample10_type-2a.c3d", "sample13_Dance.c3d",
                           "sample20_phasespace_sample.c3d", "badParameterOffset.c3d"}) {
    const std::string path = dir + "/" + name;
    if (!FileExists(path)) GTEST_SKIP() << path << " not found; set MOCAP_SHARED_DATA_DIR";
    const RunResult inspect = RunTool("mocap_inspect", "'" + path + "'");
    EXPECT_EQ(inspect.exit_code, 0) << inspect.err;
    EXPECT_TRUE(Contains(inspect.out, "\nwarnings  ")) << inspect.out;
    EXPECT_TRUE(Contains(inspect.out, "\n  " + path + ": ")) << inspect.out;
    const std::string csv = Temp("quirk.csv");
    const RunResult convert = RunTool("mocap_convert", "'" + path + "' '" + csv + "'");
    EXPECT_EQ(convert.exit_code, 0) << convert.err;
    EXPECT_EQ(convert.err.rfind("mocap_convert: warning: " + path + ": ", 0), 0u) << convert.err;
    EXPECT_TRUE(FileExists(csv)) << name;
    std::remove(csv.c_str());
  }
  // The repeated labels are selected by the names as read.
  const RunResult selected =
      RunTool("mocap_inspect", "'" + dir + "/sample10_type-2a.c3d' --markers=RANK,RANK_2");
  EXPECT_EQ(selected.exit_code, 0) << selected.err;
  EXPECT_TRUE(Contains(selected.out, "\nRANK_2       360 ")) << selected.out;
}

}  // namespace
}  // namespace mocap
