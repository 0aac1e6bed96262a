// Gap filling over many files (mocap_estimator --input=LIST|FOLDER
// --output_dir=DIR --jobs=N): the expansion of --input (folder, list, missing
// file), the output folder, the report's CSV, then the tool over a folder of
// seeded simulated C3D captures with one truncated and one garbage file: every
// good file's output is byte-identical to the single-file run's, the bad files
// are reported failed with their names and get no output, the exit status is 1.

#include "mocap/app/batch_files.h"

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gap_fill_test_util.h"
#include "mocap/io/c3d.h"
#include "two_body_capture.h"

namespace mocap {
namespace {

namespace fs = std::filesystem;

// ctest runs the tests of this file as parallel processes: each test keeps its
// files in a folder of its own.
std::string FreshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/mocap_batch_files_" + std::to_string(::getpid()) + "_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// One CSV line into fields ("..." quoted, "" for a quote inside).
std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted && c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
      fields.back() += '"';
      ++i;
    } else if (c == '"') {
      quoted = !quoted;
    } else if (c == ',' && !quoted) {
      fields.emplace_back();
    } else {
      fields.back() += c;
    }
  }
  return fields;
}

// The report's rows by input, each a map column -> value.
std::map<std::string, std::map<std::string, std::string>> ReadReport(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = SplitCsvLine(line);
  std::map<std::string, std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    const std::vector<std::string> fields = SplitCsvLine(line);
    EXPECT_EQ(fields.size(), header.size()) << line;
    std::map<std::string, std::string> row;
    for (size_t i = 0; i < header.size() && i < fields.size(); ++i) row[header[i]] = fields[i];
    rows[row["input"]] = row;
  }
  return rows;
}

TEST(ExpandCaptureInputsTest, AFolderGivesItsC3dFilesSortedByName) {
  const std::string dir = FreshDir("expand_folder");
  for (const char* name : {"b.c3d", "a.C3D", "c.c3d", "notes.txt", "markers.csv"}) WriteText(dir + "/" + name, "x");
  fs::create_directories(dir + "/sub.c3d");  // a folder is not a capture
  std::vector<std::string> paths;
  std::string error;
  ASSERT_TRUE(ExpandCaptureInputs(dir, &paths, &error)) << error;
  EXPECT_EQ(paths, (std::vector<std::string>{dir + "/a.C3D", dir + "/b.c3d", dir + "/c.c3d"}));
  // A trailing slash names the same folder.
  ASSERT_TRUE(ExpandCaptureInputs(dir + "/", &paths, &error)) << error;
  EXPECT_EQ(paths.size(), 3u);
  EXPECT_EQ(paths.front(), dir + "/a.C3D");
  EXPECT_TRUE(IsManyFilesInput(dir));
}

TEST(ExpandCaptureInputsTest, AListKeepsItsOrderAndMayHoldFolders) {
  const std::string dir = FreshDir("expand_list");
  fs::create_directories(dir + "/more");
  for (const char* name : {"z.c3d", "y.c3d", "more/m2.c3d", "more/m1.c3d"}) WriteText(dir + "/" + name, "x");
  std::vector<std::string> paths;
  std::string error;
  const std::string list = dir + "/z.c3d," + dir + "/y.c3d," + dir + "/more";
  ASSERT_TRUE(ExpandCaptureInputs(list, &paths, &error)) << error;
  EXPECT_EQ(paths, (std::vector<std::string>{dir + "/z.c3d", dir + "/y.c3d", dir + "/more/m1.c3d",
                                             dir + "/more/m2.c3d"}));
  EXPECT_TRUE(IsManyFilesInput(list));
  EXPECT_FALSE(IsManyFilesInput(dir + "/z.c3d"));
  EXPECT_FALSE(IsManyFilesInput("udp://127.0.0.1:9000"));
}

TEST(ExpandCaptureInputsTest, RefusesMissingFilesOtherFormatsEmptyFoldersAndRepeats) {
  const std::string dir = FreshDir("expand_refusals");
  WriteText(dir + "/a.c3d", "x");
  WriteText(dir + "/markers.csv", "x");
  fs::create_directories(dir + "/empty");
  WriteText(dir + "/empty/readme.txt", "x");
  std::vector<std::string> paths;
  std::string error;
  EXPECT_FALSE(ExpandCaptureInputs(dir + "/a.c3d," + dir + "/missing.c3d", &paths, &error));
  EXPECT_NE(error.find("'" + dir + "/missing.c3d': no such file or folder"), std::string::npos) << error;
  EXPECT_FALSE(ExpandCaptureInputs(dir + "/a.c3d," + dir + "/markers.csv", &paths, &error));
  EXPECT_NE(error.find(dir + "/markers.csv' is not a C3D file"), std::string::npos) << error;
  EXPECT_FALSE(ExpandCaptureInputs(dir + "/empty", &paths, &error));
  EXPECT_NE(error.find("the folder '" + dir + "/empty' has no capture files"), std::string::npos) << error;
  EXPECT_FALSE(ExpandCaptureInputs(dir + "/a.c3d," + dir, &paths, &error));
  EXPECT_NE(error.find("is named twice"), std::string::npos) << error;
  EXPECT_FALSE(ExpandCaptureInputs(",", &paths, &error));
  EXPECT_NE(error.find("names no capture"), std::string::npos) << error;
}

TEST(BatchFilesTest, OutputFolderIsCreatedOneLevelDeepAndOutputsAreNamedAfterTheInputs) {
  const std::string dir = FreshDir("output_dir");
  std::string error;
  EXPECT_TRUE(PrepareOutputDir(dir + "/out/", &error)) << error;
  EXPECT_TRUE(fs::is_directory(dir + "/out"));
  EXPECT_TRUE(PrepareOutputDir(dir + "/out", &error)) << error;  // exists already
  EXPECT_FALSE(PrepareOutputDir(dir + "/no/such/parent", &error));
  EXPECT_NE(error.find("its parent '" + dir + "/no/such' is not a folder"), std::string::npos) << error;
  WriteText(dir + "/plain_file", "x");
  EXPECT_FALSE(PrepareOutputDir(dir + "/plain_file", &error));
  EXPECT_NE(error.find("is not a folder"), std::string::npos) << error;
  EXPECT_EQ(BatchOutputPath(dir + "/out", "/data/walk 01.C3D"), dir + "/out/walk 01.c3d");
}

TEST(BatchFilesTest, ReportQuotesFieldsWithCommasAndQuotes) {
  BatchFileResult ok;
  ok.input = "a.c3d";
  ok.output = "out/a.c3d";
  ok.ok = true;
  ok.frames = 300;
  ok.bodies = 2;
  ok.filled_samples = 40;
  ok.missing_samples = 41;
  ok.seconds = 1.25;
  BatchFileResult bad;
  bad.input = "b,\"1\".c3d";
  bad.error = "b: bad, very bad";
  EXPECT_EQ(BatchReportCsv({ok, bad}),
            "input,output,status,frames,bodies,filled_samples,missing_samples,seconds,error\n"
            "a.c3d,out/a.c3d,ok,300,2,40,41,1.250,\n"
            "\"b,\"\"1\"\".c3d\",,failed,0,0,0,0,0.000,\"b: bad, very bad\"\n");
}

// ---------------------------------------------------------------------------
// The tool over a folder.

const std::string kToolsDir = MOCAP_TOOLS_DIR;

int RunCapture(const std::string& command, const std::string& log, std::string* output) {
  const int status = std::system((command + " >" + log + " 2>&1").c_str());
  *output = ReadText(log);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

class BatchFilesToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = FreshDir("tool");
    captures_ = dir_ + "/captures";
    fs::create_directories(captures_);
    std::string error;
    // Two single-body captures of different motions and gaps, and the two-body capture.
    const SimulatedBody3d first = testing_util::SeededBody3d(21, 3.0, {{{1}, 1.0, 0.5}, {{0, 2}, 2.0, 0.3}});
    const SimulatedBody3d second = testing_util::SeededBody3d(22, 2.5, {{{3}, 0.5, 1.0}});
    ASSERT_TRUE(WriteC3d(first.recording, captures_ + "/a_first.c3d", C3dWriteOptions(), &error)) << error;
    ASSERT_TRUE(WriteC3d(testing_util::MakeTwoBodyCapture().recording, captures_ + "/b_two_bodies.c3d",
                         C3dWriteOptions(), &error))
        << error;
    ASSERT_TRUE(WriteC3d(second.recording, captures_ + "/d_second.c3d", C3dWriteOptions(), &error)) << error;
    // A capture cut after its parameter section, and one that is not C3D at all.
    const std::string whole = ReadText(captures_ + "/a_first.c3d");
    WriteText(captures_ + "/c_truncated.c3d", whole.substr(0, whole.size() / 3));
    WriteText(captures_ + "/e_garbage.c3d", "this is not a C3D file\n");
    WriteText(captures_ + "/notes.txt", "not a capture");
    good_ = {"a_first", "b_two_bodies", "d_second"};
    bad_ = {"c_truncated", "e_garbage"};
  }

  std::string Estimator(const std::string& flags) const {
    return kToolsDir + "/mocap_estimator --model=constant_velocity_3d --bodies=all --marker_noise_m=" +
           std::to_string(testing_util::kNoiseStddevM) + " " + flags;
  }

  std::string dir_, captures_;
  std::vector<std::string> good_, bad_;
};

TEST_F(BatchFilesToolTest, FolderWithTwoJobsFillsTheGoodFilesAsOneByOneAndReportsTheBadOnes) {
  const std::string out = dir_ + "/filled";
  const std::string single = dir_ + "/single";
  fs::create_directories(single);
  // The single-file runs that the batch must reproduce byte for byte.
  std::map<std::string, std::string> single_log;
  for (const std::string& name : good_) {
    std::string log;
    ASSERT_EQ(RunCapture(Estimator("--input=" + captures_ + "/" + name + ".c3d --output=" + single + "/" + name +
                                   ".c3d"),
                         dir_ + "/single.log", &log),
              0)
        << log;
    single_log[name] = log;
  }
  // A stale copy of a bad file from an earlier run disappears: the folder matches the report.
  fs::create_directories(out);
  WriteText(out + "/c_truncated.c3d", "stale");

  std::string log;
  const int status =
      RunCapture(Estimator("--input=" + captures_ + " --output_dir=" + out + " --jobs=2"), dir_ + "/batch.log", &log);
  EXPECT_EQ(status, 1) << log;
  EXPECT_NE(log.find("3 of 5 file(s) gap-filled, 2 failed; report " + out + "/report.csv"), std::string::npos)
      << log;
  EXPECT_NE(log.find("5/5 files"), std::string::npos) << log;  // the progress, files and frames done
  EXPECT_NE(log.find("frames]"), std::string::npos) << log;

  const auto report = ReadReport(out + "/report.csv");
  ASSERT_EQ(report.size(), 5u) << ReadText(out + "/report.csv");
  for (const std::string& name : good_) {
    const std::string input = captures_ + "/" + name + ".c3d";
    ASSERT_EQ(report.count(input), 1u) << input;
    const auto& row = report.at(input);
    EXPECT_EQ(row.at("status"), "ok") << input;
    EXPECT_EQ(row.at("output"), out + "/" + name + ".c3d");
    EXPECT_EQ(row.at("error"), "");
    EXPECT_EQ(row.at("bodies"), name == "b_two_bodies" ? "2" : "1");
    const std::string filled_bytes = ReadText(out + "/" + name + ".c3d");
    EXPECT_FALSE(filled_bytes.empty()) << name;
    EXPECT_TRUE(filled_bytes == ReadText(single + "/" + name + ".c3d")) << name << ": differs from the single-file run";
    // The report's count is the single-file run's.
    EXPECT_NE(single_log[name].find("(" + row.at("filled_samples") + " samples filled"), std::string::npos)
        << single_log[name];
    EXPECT_GT(std::stoi(row.at("filled_samples")), 0) << name;
    Recording recording;
    std::string error;
    ASSERT_TRUE(ReadC3d(input, &recording, &error)) << error;
    EXPECT_EQ(row.at("frames"), std::to_string(recording.num_frames()));
  }
  for (const std::string& name : bad_) {
    const std::string input = captures_ + "/" + name + ".c3d";
    ASSERT_EQ(report.count(input), 1u) << input;
    const auto& row = report.at(input);
    EXPECT_EQ(row.at("status"), "failed");
    EXPECT_EQ(row.at("output"), "");
    EXPECT_NE(row.at("error").find(input), std::string::npos) << row.at("error");
    EXPECT_FALSE(fs::exists(out + "/" + name + ".c3d")) << name;
    EXPECT_NE(log.find("failed: " + input + ": "), std::string::npos) << log;
  }
  EXPECT_EQ(report.count(captures_ + "/notes.txt"), 0u);
  // No temporary files left behind.
  for (const auto& entry : fs::directory_iterator(out)) {
    EXPECT_EQ(entry.path().string().find(".tmp."), std::string::npos) << entry.path();
  }
}

TEST_F(BatchFilesToolTest, AListWithOneJobWritesTheSameBytesAsTwoJobs) {
  const std::string list = captures_ + "/d_second.c3d," + captures_ + "/a_first.c3d";
  std::string log;
  ASSERT_EQ(RunCapture(Estimator("--input=" + list + " --output_dir=" + dir_ + "/one --jobs=1"), dir_ + "/one.log",
                       &log),
            0)
      << log;
  ASSERT_EQ(RunCapture(Estimator("--input=" + list + " --output_dir=" + dir_ + "/two --jobs=2"), dir_ + "/two.log",
                       &log),
            0)
      << log;
  for (const char* name : {"a_first.c3d", "d_second.c3d"}) {
    const std::string one = ReadText(dir_ + "/one/" + name);
    EXPECT_FALSE(one.empty()) << name;
    EXPECT_TRUE(one == ReadText(dir_ + "/two/" + name)) << name;
  }
  // The report keeps the list's order whatever the jobs.
  const std::string report = ReadText(dir_ + "/two/report.csv");
  EXPECT_LT(report.find("d_second.c3d"), report.find("a_first.c3d")) << report;
  EXPECT_NE(log.find("2 of 2 file(s) gap-filled, 0 failed"), std::string::npos) << log;
}

TEST_F(BatchFilesToolTest, RefusesWhatDoesNotFitWithStatusTwoAndAReason) {
  const std::string log_path = dir_ + "/refusal.log";
  struct Refusal {
    std::string flags;
    std::string message;
  };
  fs::create_directories(dir_ + "/empty");
  const std::vector<Refusal> refusals = {
      {"--input=" + captures_ + " --output_dir=" + dir_ + "/o --output=x.c3d", "leave --output=x.c3d out"},
      {"--input=udp://127.0.0.1:9000 --output_dir=" + dir_ + "/o", "is live"},
      {"--input=" + captures_ + " --output_dir=" + dir_ + "/no/such/dir", "is not a folder either"},
      {"--input=" + dir_ + "/empty --output_dir=" + dir_ + "/o", "has no capture files"},
      {"--input=" + captures_ + " --output_dir=" + dir_ + "/o --jobs=0", "--jobs=0: must be 1..64"},
      {"--input=" + captures_ + " --output_dir=" + dir_ + "/o --jobs=65", "--jobs=65: must be 1..64"},
      {"--input=" + captures_ + "/a_first.c3d --jobs=2", "--jobs fills the files of --output_dir"},
      {"--input=" + captures_, "names several captures"},
      {"--input=" + captures_ + " --output_dir=" + captures_, "would replace it"},
      {"--input=" + captures_ + "/a_first.c3d," + captures_ + "/missing.c3d --output_dir=" + dir_ + "/o",
       "missing.c3d': no such file or folder"},
  };
  for (const Refusal& refusal : refusals) {
    std::string log;
    EXPECT_EQ(RunCapture(Estimator(refusal.flags), log_path, &log), 2) << refusal.flags << "\n" << log;
    EXPECT_NE(log.find(refusal.message), std::string::npos) << refusal.flags << "\n" << log;
  }
  // Nothing was written for the refused runs.
  EXPECT_FALSE(fs::exists(dir_ + "/o/report.csv"));
  EXPECT_FALSE(fs::exists(captures_ + "/report.csv"));
}

}  // namespace
}  // namespace mocap
