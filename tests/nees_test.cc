// Consistency of the estimators' pose covariance on the paper cases over 20
// seeds (mocap/eval/nees_study.h). Asserted: with every marker seen, both
// modes' ANEES is inside the chi-square 95% band for 20 runs x 3 dof at (about)
// 95% of the ticks. Not asserted, because it does not hold (measured and
// reported instead, nees_study.h): the ANEES while markers are hidden (case 4,
// all three hidden for 15 s: about 0.13 EKF and 0.04 window, the covariance
// far too large; case 6, two hidden: about 2.0, at the band's lower edge).
// With the level fitted online (PoseNeesWithTheLevelFittedOnline) case 6 is
// inside the band in both modes, case 4 in the window's.
#include "mocap/eval/nees_study.h"

#include <string>

#include <gtest/gtest.h>

#include "mocap/model/actuator_fit.h"
#include "mocap/model/process_noise_fit.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

TEST(NeesTest, ChiSquareQuantilesAndBand) {
  // Tabulated values.
  EXPECT_NEAR(ChiSquareQuantile(0.025, 3), 0.2158, 1e-4);
  EXPECT_NEAR(ChiSquareQuantile(0.975, 3), 9.3484, 1e-4);
  EXPECT_NEAR(ChiSquareQuantile(0.5, 1), 0.4549, 1e-4);
  EXPECT_NEAR(ChiSquareQuantile(0.025, 60), 40.482, 1e-3);
  EXPECT_NEAR(ChiSquareQuantile(0.975, 60), 83.298, 1e-3);
  double low = 0.0, high = 0.0;
  AneesBand95(3, 20, &low, &high);
  EXPECT_NEAR(low, 40.482 / 20, 1e-4);
  EXPECT_NEAR(high, 83.298 / 20, 1e-4);
}

TEST(NeesTest, OptionsAreChecked) {
  NeesStudyOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.seeds = 0;
  EXPECT_FALSE(options.IsValid(&error));
  options = NeesStudyOptions();
  options.cases = {8};
  EXPECT_FALSE(options.IsValid(&error));
  options = NeesStudyOptions();
  options.methods = {"spline"};
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("estimator methods only"), std::string::npos) << error;
}

// One row of a study on stdout, prefixed by `label`.
void PrintRow(const char* label, const NeesStudyRow& row) {
  std::printf("%scase %d %-6s seen: ANEES %.3f in band %.0f%%; hidden: ANEES %.3f in band %.0f%%\n",
              label, row.case_number, row.method.c_str(), row.seen.mean_anees,
              100.0 * row.seen.fraction_in_band, row.hidden.mean_anees,
              100.0 * row.hidden.fraction_in_band);
}

// A split's mean ANEES inside the study's band.
void ExpectMeanInBand(const NeesSplit& split, const NeesStudyResult& result) {
  EXPECT_GT(split.mean_anees, result.band_low);
  EXPECT_LT(split.mean_anees, result.band_high);
}

TEST(NeesTest, PoseNeesInsideTheBandWithMarkersSeenBothModes) {
  NeesStudyOptions options;  // cases 1, 4, 6; seeds 1..20
  // Both modes, the window solved incrementally (the default: its covariance
  // from the active part and the summary of the stored states) and in full.
  options.methods = {"ekf", "ekf_actuator", "window", "window_full"};
  options.paper.estimator.window.max_solve_ms = 1000.0;  // bounded by iterations, not load
  NeesStudyResult result;
  std::string error;
  ASSERT_TRUE(RunNeesStudy(options, &result, &error)) << error;
  ASSERT_EQ(result.rows.size(), 12u);
  for (const NeesStudyRow& row : result.rows) {
    SCOPED_TRACE("case " + std::to_string(row.case_number) + " " + row.method);
    PrintRow("", row);
    ASSERT_GT(row.seen.ticks, 400);
    ExpectMeanInBand(row.seen, result);
    // 95% of the ticks expected in the band; ticks are correlated, so a margin.
    EXPECT_GE(row.seen.fraction_in_band, 0.90);
  }
}

// Both modes with the process noise's level fitted online on their own dead
// reckoning (--nees=adaptive; dead_reckoning_level.h), seeds 1..20. Asserted:
// with markers seen, the ANEES in the band at 85% of the ticks (88-92%
// measured; the level moves, so fewer than with the fixed noise); in case 6
// (two markers hidden 2 s, three times) inside the band for every method
// (2.71 EKF, 2.73 EKF with the actuator, 2.47 window; about 1.98 at the
// model's noise, below it); in case 4 (all hidden 15 s) the estimators with
// the actuator model in their state inside the band: the window (2.78, 97% of
// the ticks) and ekf_actuator (3.12, 98%); 0.04 at the model's noise. Not
// asserted: the paper's EKF in case 4 (8.1, over-confident; its actuator
// model is fixed, so its dead reckoning drifts with the actuator's error on
// the circle, which no level of white noise follows over 15 s;
// docs/formulation.md).
TEST(NeesTest, PoseNeesWithTheLevelFittedOnline) {
  NeesStudyOptions options;
  options.cases = {4, 6};
  options.adapt_process_noise = true;
  options.paper.estimator.window.max_solve_ms = 1000.0;  // bounded by iterations, not load
  NeesStudyResult result;
  std::string error;
  ASSERT_TRUE(RunNeesStudy(options, &result, &error)) << error;
  ASSERT_EQ(result.rows.size(), 6u);
  for (const NeesStudyRow& row : result.rows) {
    SCOPED_TRACE("case " + std::to_string(row.case_number) + " " + row.method);
    PrintRow("adaptive: ", row);
    ExpectMeanInBand(row.seen, result);
    EXPECT_GE(row.seen.fraction_in_band, 0.85);
    if (row.case_number == 6) ExpectMeanInBand(row.hidden, result);
    if (row.case_number == 4 && row.method != "ekf") {
      ExpectMeanInBand(row.hidden, result);
      EXPECT_GE(row.hidden.fraction_in_band, 0.85);
    }
  }
}

TEST(NeesTest, ProcessNoiseFitOnTheCalibrationDrive) {
  // The fit's own claim, on the drive it is fitted on: the mean dead-reckoning
  // NEES over the horizons is near 3 (a compromise: the truth's model error is
  // not white, so short horizons read lower and long ones higher).
  TruckSimulation calibration;
  std::string error;
  ASSERT_TRUE(SimulateCalibrationDrive(100, 60.0, &calibration, &error)) << error;
  ActuatorFitResult actuator;
  ASSERT_TRUE(FitTruckActuatorModel(calibration.markers, calibration.body, ActuatorFitOptions(),
                                    &actuator, &error))
      << error;
  TruckModelOptions model;
  model.actuator = actuator.model;
  ProcessNoiseFitOptions options;
  ProcessNoiseFitResult fit;
  ASSERT_TRUE(FitTruckProcessNoise(calibration.markers, calibration.body, model, options, &fit,
                                   &error))
      << error;
  EXPECT_GT(fit.samples, 300);
  double mean = 0.0;
  for (double nees : fit.horizon_mean_nees) mean += nees;
  mean /= fit.horizon_mean_nees.size();
  EXPECT_GT(mean, 2.0);
  EXPECT_LT(mean, 4.5);
  EXPECT_GT(fit.speed_noise_m_per_sqrt_s, 0.0);
  EXPECT_GT(fit.yaw_rate_noise_rad_per_sqrt_s, 0.0);
  options.horizons_s = {0.0};
  EXPECT_FALSE(FitTruckProcessNoise(calibration.markers, calibration.body, model, options, &fit,
                                    &error));
}

}  // namespace
}  // namespace mocap
