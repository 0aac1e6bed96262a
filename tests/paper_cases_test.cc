#include "mocap/eval/paper_cases.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

#include "mocap/eval/evaluation_report.h"

namespace mocap {
namespace {

const TruckActuatorModel& Actuator() {
  static const TruckActuatorModel model = [] {
    TruckActuatorModel fitted;
    std::string error;
    EXPECT_TRUE(FitPaperActuatorModel(PaperCaseOptions(), &fitted, &error)) << error;
    return fitted;
  }();
  return model;
}

TEST(PaperCasesTest, CaseOneHasNoHiddenSamplesAndMillimetreErrors) {
  PaperCaseResult result;
  std::string error;
  ASSERT_TRUE(RunPaperCase(1, PaperCaseOptions(), Actuator(), {"ekf", "hold"}, &result, &error))
      << error;
  ASSERT_EQ(result.runs.size(), 2u);
  EXPECT_TRUE(result.occluded_spans_s.empty());
  for (const PaperMethodRun& run : result.runs) {
    EXPECT_EQ(run.metrics.num_hidden_samples, 0) << run.method;
    EXPECT_TRUE(std::isnan(run.metrics.hidden_marker_rmse_m)) << run.method;
    EXPECT_LT(run.metrics.rmse_pos_m, 0.002) << run.method;  // 1 mm marker noise
    EXPECT_GT(run.metrics.num_pose_samples, 590) << run.method;  // 60 s at 10 Hz
  }
  // The estimators are timed, the reference fills are not.
  EXPECT_GT(result.runs[0].metrics.p99_solve_us, 0.0);
  EXPECT_TRUE(std::isnan(result.runs[1].metrics.p99_solve_us));
}

TEST(PaperCasesTest, TotalOcclusionIsScoredOnEveryHiddenMarker) {
  PaperCaseResult result;
  std::string error;
  ASSERT_TRUE(RunPaperCase(4, PaperCaseOptions(), Actuator(), {"hold", "ekf"}, &result, &error))
      << error;
  // Case 4: all three markers hidden for 150 ticks; one span of 15 s.
  ASSERT_EQ(result.occluded_spans_s.size(), 1u);
  EXPECT_NEAR(result.occluded_spans_s[0].second - result.occluded_spans_s[0].first, 15.0, 0.02);
  for (const PaperMethodRun& run : result.runs) {
    EXPECT_EQ(run.metrics.num_hidden_samples, 3 * 150) << run.method;
  }
  // Holding the last seen markers through 15 s of driving is far worse than
  // dead reckoning with the fitted actuator model.
  EXPECT_GT(result.runs[0].metrics.hidden_marker_rmse_m,
            5.0 * result.runs[1].metrics.hidden_marker_rmse_m);
}

TEST(PaperCasesTest, RejectsUnknownMethodsAndCases) {
  PaperCaseResult result;
  std::string error;
  EXPECT_FALSE(RunPaperCase(1, PaperCaseOptions(), Actuator(), {"kalman"}, &result, &error));
  EXPECT_NE(error.find("unknown method 'kalman'"), std::string::npos) << error;
  EXPECT_FALSE(RunPaperCase(8, PaperCaseOptions(), Actuator(), {"ekf"}, &result, &error));
}

// RunEvaluation's output for `request`; empty (and a failed test) when it fails.
std::string Evaluate(const EvaluationRequest& request) {
  char* buffer = nullptr;
  size_t size = 0;
  std::FILE* out = open_memstream(&buffer, &size);
  EXPECT_NE(out, nullptr);
  if (out == nullptr) return "";
  int exit_code = -1;
  std::string error;
  EXPECT_TRUE(RunEvaluation(request, out, &exit_code, &error)) << error;
  std::fclose(out);
  const std::string text(buffer, size);
  std::free(buffer);
  EXPECT_EQ(exit_code, 0);
  return text;
}

// The CSV names a method by its plain name with offline 0/1 (easy to filter);
// the table keeps "spline (offline)".
TEST(EvaluationReportTest, CsvMethodsArePlainTokensWithAnOfflineColumn) {
  EvaluationRequest request;
  request.cases = "1";
  request.methods = "hold,spline";
  request.format = "csv";
  request.progress = false;
  const std::string csv = Evaluate(request);
  EXPECT_EQ(csv.rfind(std::string(kPaperCaseCsvHeader) + "\n1,hold,0,", 0), 0u) << csv;
  EXPECT_NE(csv.find("\n1,spline,1,"), std::string::npos) << csv;
  EXPECT_EQ(csv.find("offline)"), std::string::npos) << csv;
  request.format = "table";
  const std::string table = Evaluate(request);
  EXPECT_NE(table.find("\n1    spline (offline) "), std::string::npos) << table;
  EXPECT_NE(table.find("\n1    hold "), std::string::npos) << table;
}

// Requests that cannot run are refused with exit code 2.
TEST(EvaluationReportTest, BadRequests) {
  EvaluationRequest request;
  request.methods = "hold";
  request.progress = false;
  int exit_code = -1;
  std::string error;
  request.cases = "9";
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  request.cases = "1";
  request.format = "xml";
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  request.input = "x.c3d";  // both --cases and --input
  request.format = "csv";
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
}

}  // namespace
}  // namespace mocap
