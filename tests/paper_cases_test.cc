#include "mocap/eval/paper_cases.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <Eigen/Dense>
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

// The weights that put the body point over the rear axle of a simulated body
// (origin = axle): w with sum_i w_i M_i = 0 and sum_i w_i = 1.
Eigen::VectorXd AxleWeights(const RigidBody& body) {
  Eigen::Matrix3d A;
  for (int i = 0; i < 3; ++i) A.col(i) << body.marker_body_m(i).x(), body.marker_body_m(i).y(), 1.0;
  return A.colPivHouseholderQr().solve(Eigen::Vector3d(0.0, 0.0, 1.0));
}

TEST(PaperCasesTest, TruthUnlikeTheModelIsScoredAtTheEstimatedPoint) {
  PaperCaseOptions options;
  options.truck = TruthUnlikeTheModel();
  std::string error;
  TruckActuatorModel actuator;
  ASSERT_TRUE(FitPaperActuatorModel(options, &actuator, &error)) << error;
  PaperCaseResult result;
  ASSERT_TRUE(RunPaperCase(1, options, actuator, {"ekf", "hold"}, &result, &error)) << error;
  // Default body point: the marker centroid, 3 cm ahead of and 1 cm left of the axle.
  ASSERT_EQ(result.T_world_point.size(), result.simulation.T_world_body.size());
  for (size_t f = 0; f < result.T_world_point.size(); f += 997) {
    const PlanarPose& axle = result.simulation.T_world_body[f];
    const PlanarPose& point = result.T_world_point[f];
    EXPECT_NEAR(std::hypot(point.x_m - axle.x_m, point.y_m - axle.y_m), std::hypot(0.03, 0.01), 1e-12);
    EXPECT_EQ(point.yaw_rad, axle.yaw_rad);
  }
  // Scored at that point, the errors are those of the 1.5 mm noise, not of the 3.2 cm lever arm.
  for (const PaperMethodRun& run : result.runs) EXPECT_LT(run.metrics.rmse_pos_m, 0.004) << run.method;
  // Weights that put P over the axle: its truth is the axle's.
  options.origin_weights = AxleWeights(result.simulation.body);
  ASSERT_TRUE(RunPaperCase(1, options, actuator, {"hold"}, &result, &error)) << error;
  for (size_t f = 0; f < result.T_world_point.size(); f += 997) {
    EXPECT_NEAR(result.T_world_point[f].x_m, result.simulation.T_world_body[f].x_m, 1e-12);
    EXPECT_NEAR(result.T_world_point[f].y_m, result.simulation.T_world_body[f].y_m, 1e-12);
  }
  EXPECT_LT(result.runs[0].metrics.rmse_pos_m, 0.004);
  options.origin_weights = Eigen::Vector2d(0.5, 0.5);
  EXPECT_FALSE(RunPaperCase(1, options, actuator, {"hold"}, &result, &error));
  EXPECT_NE(error.find("origin weights"), std::string::npos) << error;
}

TEST(PaperCasesTest, ManySeedsRepeatTheSingleRuns) {
  PaperCaseOptions options;
  options.seed = 3;
  const std::vector<std::string> methods = {"hold", "ekf"};
  PaperSeedRuns runs;
  std::string error;
  int progress_calls = 0;
  PaperSeedCallbacks callbacks;
  callbacks.progress = [&](int done, int total, int, uint64_t) {
    EXPECT_EQ(done, progress_calls++);
    EXPECT_EQ(total, 4);
  };
  ASSERT_TRUE(RunPaperCasesOverSeeds({1, 2}, options, 2, Actuator(), methods, callbacks, &runs, &error)) << error;
  EXPECT_EQ(progress_calls, 4);
  ASSERT_EQ(runs.metrics.size(), 2u);
  ASSERT_EQ(runs.metrics[1].size(), 2u);
  ASSERT_EQ(runs.metrics[1][1].size(), 2u);
  EXPECT_EQ(runs.first_seed, 3u);
  for (const uint64_t seed : {uint64_t{3}, uint64_t{4}}) {
    options.seed = seed;
    PaperCaseResult single;
    ASSERT_TRUE(RunPaperCase(2, options, Actuator(), methods, &single, &error)) << error;
    EXPECT_EQ(runs.metrics[1][1][seed - 3].rmse_pos_m, single.runs[1].metrics.rmse_pos_m);
    EXPECT_EQ(runs.metrics[1][0][seed - 3].hidden_marker_rmse_m, single.runs[0].metrics.hidden_marker_rmse_m);
  }
  EXPECT_NE(runs.metrics[1][1][0].rmse_pos_m, runs.metrics[1][1][1].rmse_pos_m);
  EXPECT_FALSE(RunPaperCasesOverSeeds({1}, options, 0, Actuator(), methods, callbacks, &runs, &error));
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

// --seeds=N: every cell is a mean +- 95% interval, then the best per case and its ties.
TEST(EvaluationReportTest, ManySeedsGiveIntervalsAndTies) {
  EvaluationRequest request;
  request.cases = "1";
  request.methods = "hold,rigid";  // nothing hidden in case 1: both fit the same markers
  request.seeds = 3;
  request.progress = false;
  const std::string table = Evaluate(request);
  EXPECT_NE(table.find("over 3 drives per case (seeds 1..3)"), std::string::npos) << table;
  EXPECT_NE(table.find("\n1    hold "), std::string::npos) << table;
  EXPECT_NE(table.find(" +- "), std::string::npos) << table;
  EXPECT_NE(table.find("case 1:  RMSE_pos_mm "), std::string::npos) << table;
  EXPECT_NE(table.find("(tie: "), std::string::npos) << table;
  request.format = "csv";
  const std::string csv = Evaluate(request);
  EXPECT_EQ(csv.rfind("case,method,offline,seeds,mean_err_x_m,mean_err_x_ci95_m,", 0), 0u) << csv;
  EXPECT_NE(csv.find(",hidden_marker_rmse_m,hidden_marker_rmse_ci95_m,p99_solve_us,p99_solve_ci95_us,overruns,full_resolves_per_drive\n"),
            std::string::npos)
      << csv;
  EXPECT_NE(csv.find("\n1,hold,0,3,"), std::string::npos) << csv;
}

// The table's columns are as wide as their widest cell: a p99 of tens of
// milliseconds with a wide interval (a loaded machine) stays right-aligned
// under its header instead of shifting the rest of its row, and every line of
// the table has the header's length.
TEST(EvaluationReportTest, SeedTableColumnsHoldTheirWidestCell) {
  PaperSeedRuns runs;
  runs.cases = {4};
  runs.methods = {"window", "hold"};
  runs.offline = {false, false};
  runs.seeds = 3;
  runs.metrics.assign(1, std::vector<std::vector<PaperCaseMetrics>>(2, std::vector<PaperCaseMetrics>(3)));
  runs.overruns.assign(1, std::vector<std::vector<int>>(2, std::vector<int>(3, 0)));
  runs.full_resolves = runs.overruns;
  const double p99_us[3] = {5e3, 4e4, 9e4};
  for (int s = 0; s < 3; ++s) {
    for (int m = 0; m < 2; ++m) {
      PaperCaseMetrics& metrics = runs.metrics[0][m][s];
      metrics.rmse_pos_m = 0.001 * (s + 1);
      metrics.hidden_marker_rmse_m = 0.002 * (s + 1);
      metrics.p99_solve_us = m == 0 ? p99_us[s] : NAN;
    }
  }
  char* buffer = nullptr;
  size_t size = 0;
  std::FILE* out = open_memstream(&buffer, &size);
  ASSERT_NE(out, nullptr);
  PrintPaperSeedTable(runs, "table", out);
  std::fclose(out);
  const std::string text(buffer, size);
  std::free(buffer);
  std::vector<std::string> lines;
  for (size_t begin = 0, end; (end = text.find('\n', begin)) != std::string::npos; begin = end + 1) {
    lines.push_back(text.substr(begin, end - begin));
  }
  ASSERT_GE(lines.size(), 4u) << text;
  const std::string& header = lines[1];
  ASSERT_EQ(header.rfind("case method", 0), 0u) << text;
  // The window's p99 cell: mean 45 ms, its interval over 3 drives wider still.
  const size_t at = lines[2].find(" 45000.00 +- ");
  ASSERT_NE(at, std::string::npos) << text;
  const size_t cell_end = lines[2].find(' ', at + std::strlen(" 45000.00 +- "));
  ASSERT_NE(cell_end, std::string::npos) << text;
  EXPECT_GT(cell_end - at - 1, 16u) << text;  // wider than the default column
  EXPECT_EQ(header.find("p99_us") + std::strlen("p99_us"), cell_end) << text;  // right-aligned
  for (int row : {2, 3}) EXPECT_EQ(lines[row].size(), header.size()) << "line " << row << "\n" << text;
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
  request.input.clear();
  request.seeds = 0;
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  EXPECT_NE(error.find("--seeds"), std::string::npos) << error;
  request.seeds = 1;
  request.truth = "different";
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  EXPECT_NE(error.find("expected model"), std::string::npos) << error;
  request.truth = "unlike";
  request.origin_weights = "0.5,0.5";
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  EXPECT_NE(error.find("--origin_weights"), std::string::npos) << error;
  request.cases.clear();
  request.input = "x.c3d";
  request.origin_weights = "0.2,0.3,0.5";
  EXPECT_FALSE(RunEvaluation(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  EXPECT_NE(error.find("--cases"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
