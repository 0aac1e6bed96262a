// Body definition files (mocap/io/body_definition.h) and mocap_estimator's
// --save_body_def / --body_def.
#include "mocap/io/body_definition.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace mocap {
namespace {

TEST(BodyDefinitionTest, RoundTripsExactly) {
  BodyDefinition sent;
  sent.name = "truck";
  sent.labels = {"truck:M1", "truck:M2", "truck:M3"};
  sent.markers_body_m = {{0.1265820409341674, 0.023790107370051418, 0.0},
                         {-0.08355642065419887, 0.0630397671057761, 0.0},
                         {-0.043025620279968514, -0.08682987447582755, 1e-300}};
  BodyDefinition got;
  std::string error;
  ASSERT_TRUE(ParseBodyDefinition(BodyDefinitionToJson(sent), "t.json", &got, &error)) << error;
  EXPECT_EQ(got.name, sent.name);
  EXPECT_EQ(got.labels, sent.labels);
  ASSERT_EQ(got.markers_body_m.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(got.markers_body_m[i], sent.markers_body_m[i]) << i;
}

TEST(BodyDefinitionTest, MalformedFilesNameTheField) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"{", "b.json: not JSON"},
      {"[1]", "not a JSON object"},
      {R"({"markers": []})", "\"body\": must be the body's name"},
      {R"({"body": "", "markers": []})", "\"body\": must be the body's name"},
      {R"({"body": "t", "markers": []})", "\"markers\": must be a non-empty array"},
      {R"({"body": "t", "markers": [3]})", "markers[0]: not an object"},
      {R"({"body": "t", "markers": [{"body_m": [0, 0, 0]}]})", "markers[0].label"},
      {R"({"body": "t", "markers": [{"label": "A", "body_m": [0, 0]}]})", "markers[0].body_m: must be [x, y, z]"},
      {R"({"body": "t", "markers": [{"label": "A", "body_m": [0, "x", 0]}]})",
       "markers[0].body_m[1]: \"x\" is not a finite number"},
      {R"({"body": "t", "markers": [{"label": "A", "body_m": [0, 0, 0]}, {"label": "A", "body_m": [1, 0, 0]}]})",
       "markers[1].label: 'A' is named twice"},
  };
  for (const auto& [text, part] : cases) {
    BodyDefinition definition;
    std::string error;
    EXPECT_FALSE(ParseBodyDefinition(text, "b.json", &definition, &error)) << text;
    EXPECT_NE(error.find(part), std::string::npos) << text << " -> " << error;
  }
  BodyDefinition definition;
  std::string error;
  EXPECT_FALSE(ReadBodyDefinition("/nonexistent/b.json", &definition, &error));
  EXPECT_NE(error.find("cannot open"), std::string::npos) << error;
}

int RunShell(const std::string& command) {
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The estimate CSV without its solve_us column (wall time, differs run to run).
std::string WithoutSolveTime(const std::string& csv) {
  std::istringstream in(csv);
  std::string line, out;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::istringstream fields(line);
    std::string cell;
    while (std::getline(fields, cell, ',')) cells.push_back(cell);
    if (cells.size() > 8) cells.erase(cells.begin() + 8);  // time_s,body,mode,status,x,y,z,yaw,solve_us
    for (size_t i = 0; i < cells.size(); ++i) out += (i == 0 ? "" : ",") + cells[i];
    out += "\n";
  }
  return out;
}

// A layout saved from a calibration and given back with --body_def gives the
// same estimates, byte for byte but the solve times (the coordinates round-trip
// exactly), and a body
// definition that lacks a marker of the body is refused naming it.
TEST(BodyDefinitionToolTest, SavedLayoutGivesTheSameEstimates) {
  const std::string tools = MOCAP_TOOLS_DIR;
  const std::string input = std::string(MOCAP_SOURCE_DIR) + "/data/truck_markers.csv";
  const std::string tag = ::testing::TempDir() + "/body_def_" + std::to_string(::getpid());
  const std::string common = tools + "/mocap_estimator --input=" + input +
                             " --model=unicycle --mode=ekf --rate_hz=10";
  ASSERT_EQ(RunShell(common + " --save_body_def=" + tag + ".json --output=" + tag +
                     "_calibrated.csv > /dev/null 2>&1"),
            0);
  BodyDefinition definition;
  std::string error;
  ASSERT_TRUE(ReadBodyDefinition(tag + ".json", &definition, &error)) << error;
  EXPECT_EQ(definition.name, "truck");
  EXPECT_EQ(definition.labels, (std::vector<std::string>{"truck:M1", "truck:M2", "truck:M3"}));
  ASSERT_EQ(RunShell(common + " --body_def=" + tag + ".json --output=" + tag +
                     "_from_file.csv > /dev/null 2>&1"),
            0);
  const std::string calibrated = ReadText(tag + "_calibrated.csv");
  ASSERT_NE(calibrated.find(",solve_us,"), std::string::npos);
  EXPECT_GT(calibrated.size(), 1000u);
  EXPECT_EQ(WithoutSolveTime(ReadText(tag + "_from_file.csv")), WithoutSolveTime(calibrated));

  // Live input with the body definition alone (no capture): two frames on stdin.
  ASSERT_EQ(RunShell("printf '%s\\n%s\\n' "
                     "'{\"time_s\": 0.00, \"markers\": {\"truck:M1\": [0.1255, 0.0237], "
                     "\"truck:M2\": [-0.0838, 0.0627], \"truck:M3\": [-0.0421, -0.0858]}}' "
                     "'{\"time_s\": 0.01, \"markers\": {\"truck:M1\": [0.1257, 0.0237], "
                     "\"truck:M2\": [-0.0836, 0.0627], \"truck:M3\": [-0.0419, -0.0858]}}' | " +
                     tools + "/mocap_estimator --input=- --body_def=" + tag +
                     ".json --model=unicycle --mode=ekf --output=- > " + tag + "_live.jsonl 2> " +
                     tag + "_live.log"),
            0)
      << ReadText(tag + "_live.log");
  EXPECT_NE(ReadText(tag + "_live.jsonl").find("\"status\":\"tracking\""), std::string::npos)
      << ReadText(tag + "_live.jsonl") << ReadText(tag + "_live.log");

  definition.labels[2] = "truck:M9";
  ASSERT_TRUE(WriteBodyDefinition(tag + "_wrong.json", definition, &error)) << error;
  EXPECT_EQ(RunShell(common + " --body_def=" + tag + "_wrong.json --output=/dev/null 2> " + tag +
                     "_wrong.log"),
            1);
  EXPECT_NE(ReadText(tag + "_wrong.log").find("body 'truck' has no marker 'truck:M3'"),
            std::string::npos)
      << ReadText(tag + "_wrong.log");
}

}  // namespace
}  // namespace mocap
