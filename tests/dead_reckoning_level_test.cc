// The process noise's level fitted online on an estimator's own dead reckoning
// (mocap/estimation/dead_reckoning_level.h, --adapt_process_noise): on bodies
// drawn from constant_velocity_3d with its Q scaled by a known factor, both
// modes find that factor; its options are checked. (The paper cases' NEES
// with the level fitted online is nees_test.cc's.)
#include "mocap/estimation/dead_reckoning_level.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/ekf.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "model_drawn_capture.h"

namespace mocap {
namespace {

using Model = ConstantVelocity3dModel;
using testing_util::DrawFromTheModel;
using testing_util::FourMarkerBody;
using testing_util::ModelDrawnCapture;

constexpr double kNoiseM = 0.0005;

// The level an estimator ends with on a capture drawn at `intensity` times
// the model's Q, every marker seen, every frame a tick.
template <class Estimator>
double FittedLevel(typename Estimator::Options options, double intensity, uint64_t seed,
                   int frames) {
  std::vector<Eigen::Vector3d> layout_m;
  const RigidBody body = FourMarkerBody(&layout_m);
  options.marker_noise_stddev_m = kNoiseM;
  options.process_noise_level.enabled = true;
  const ModelDrawnCapture capture = DrawFromTheModel(
      body, layout_m, options.model, frames, kNoiseM, seed, [intensity](int) { return intensity; },
      [](int, int) { return false; });
  std::string error;
  auto estimator = Estimator::Create(options, body, &error);
  CHECK(estimator != nullptr) << error;
  OfflineRunOptions run;
  run.rate_hz = 0.0;
  std::vector<Estimate> estimates;
  CHECK(RunOffline(capture.recording, run, estimator.get(), &estimates, &error)) << error;
  return estimator->process_noise_level();
}

// Truth drawn at a tenth and at ten times the model's Q: the fitted level is
// the truth's within a factor 2 (geometric mean over the seeds; measured: EKF
// 0.11 and 13.9, window 0.11 and 12.8).
template <class Estimator>
void ExpectLevelFound(const typename Estimator::Options& options, int seeds, int frames,
                      const char* name) {
  for (double intensity : {0.1, 10.0}) {
    double log_sum = 0.0;
    for (int seed = 1; seed <= seeds; ++seed) {
      const double level = FittedLevel<Estimator>(options, intensity, seed, frames);
      std::printf("%s: truth %.2f x Q, seed %d: fitted level %.3f\n", name, intensity, seed, level);
      log_sum += std::log(level);
    }
    const double level = std::exp(log_sum / seeds);
    EXPECT_GT(level, intensity / 2.0) << name << ", truth " << intensity;
    EXPECT_LT(level, intensity * 2.0) << name << ", truth " << intensity;
  }
}

TEST(DeadReckoningLevelTest, EkfFindsTheLevelOfBodiesDrawnFromTheModel) {
  ExpectLevelFound<EkfEstimator<Model>>(EkfEstimator<Model>::Options(), 4, 2000, "ekf");  // 20 s
}

TEST(DeadReckoningLevelTest, WindowFindsTheLevelOfBodiesDrawnFromTheModel) {
  WindowSmoother<Model>::Options options;
  options.max_solve_ms = 1000.0;  // bounded by iterations, not by the machine's load
  ExpectLevelFound<WindowSmoother<Model>>(options, 2, 1500, "window");  // 15 s
}

// Before min_samples the level is the model's (1); with nothing seen it stays.
TEST(DeadReckoningLevelTest, LevelStaysWithoutSamples) {
  DeadReckoningLevelOptions options;
  options.enabled = true;
  DeadReckoningLevel<Model> level(options);
  EXPECT_EQ(level.level(), 1.0);
  Eigen::Matrix<double, Model::kStateSize, 1> x = Eigen::Matrix<double, Model::kStateSize, 1>::Zero();
  x[Model::kQ + 3] = 1.0;  // identity rotation (x, y, z, w)
  const auto P = DeadReckoningLevel<Model>::TangentMatrix::Identity().eval();
  auto step = [](const auto& from, double, double, auto* next, auto* F, auto* Q) {
    *next = from;
    F->setIdentity();
    Q->setIdentity();
  };
  for (int k = 0; k < 100; ++k) {
    level.Predict(0.1 * k, 0.1, step);
    level.Posterior(0.1 * (k + 1), x, P, /*fused=*/false);
  }
  EXPECT_EQ(level.samples(), 0);
  EXPECT_EQ(level.level(), 1.0);
}

TEST(DeadReckoningLevelTest, OptionsAreChecked) {
  DeadReckoningLevelOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error));
  options.enabled = true;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.horizons_s = {2.0, 1.0};
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("ascending"), std::string::npos) << error;
  options = DeadReckoningLevelOptions();
  options.enabled = true;
  options.min_level = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  // The estimators refuse bad options.
  EkfEstimator<Model>::Options ekf;
  ekf.process_noise_level.enabled = true;
  ekf.process_noise_level.start_spacing_s = -1.0;
  std::vector<Eigen::Vector3d> layout_m;
  const RigidBody body = FourMarkerBody(&layout_m);
  EXPECT_EQ(EkfEstimator<Model>::Create(ekf, body, &error), nullptr);
  EXPECT_NE(error.find("start_spacing_s"), std::string::npos) << error;
  WindowSmoother<Model>::Options window;
  window.process_noise_level.enabled = true;
  window.process_noise_level.max_samples = 0;
  EXPECT_EQ(WindowSmoother<Model>::Create(window, body, &error), nullptr);
  EXPECT_NE(error.find("min_samples"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
