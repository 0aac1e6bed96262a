// The process noise's level fitted online on an estimator's own dead reckoning
// (mocap/estimation/dead_reckoning_level.h, --adapt_process_noise): on bodies
// drawn from constant_velocity_3d with its Q scaled by a known factor, both
// modes find that factor; its options are checked. (The paper cases' NEES
// with the level fitted online is nees_test.cc's.)
#include "mocap/estimation/dead_reckoning_level.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>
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
// 0.12 and 14.3, window 0.12 and 13.1).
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

// The fit on samples of known law: every second a posterior (covariance s^2 I)
// scores the 1 s prediction started at the one before and starts the next;
// the step is F = I, Q = s^2 dt I, so Cov(d) = P_0 + lambda B - P_post =
// lambda s^2 I, and the posteriors are drawn so that d ~ N(0, 0.5 s^2 I).
// The log-likelihood's differences equal their direct evaluation, the score
// its finite difference, and the level is the closed-form maximum-likelihood
// estimate mean(d^2) / s^2 (64 samples x 12 dof: 0.5 within about 0.03).
TEST(DeadReckoningLevelTest, FitsTheLevelOfSamplesOfKnownLaw) {
  using TangentMatrix = DeadReckoningLevel<Model>::TangentMatrix;
  using TangentVector = Eigen::Matrix<double, Model::kTangentSize, 1>;
  using StateVector = Eigen::Matrix<double, Model::kStateSize, 1>;
  constexpr double kLevel = 0.5, kScale = 0.01;
  constexpr int kSamples = 64;
  DeadReckoningLevelOptions options;
  options.enabled = true;
  options.horizons_s = {1.0};
  options.start_spacing_s = 1.0;
  options.max_samples = kSamples;
  DeadReckoningLevel<Model> level(options);
  auto step = [](const auto& from, double, double dt_s, auto* next, auto* F, auto* Q) {
    *next = from;
    F->setIdentity();
    *Q = kScale * kScale * dt_s * TangentMatrix::Identity();
  };
  const TangentMatrix P = kScale * kScale * TangentMatrix::Identity();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  StateVector x = StateVector::Zero();
  x[Model::kQ + 3] = 1.0;  // identity rotation (x, y, z, w)
  std::vector<TangentVector> d_drawn;
  level.Posterior(0.0, x, P, /*fused=*/true);
  for (int k = 1; k <= kSamples; ++k) {
    TangentVector d;
    for (int i = 0; i < Model::kTangentSize; ++i) d[i] = std::sqrt(kLevel) * kScale * normal(rng);
    const TangentVector minus_d = -d;
    StateVector next;
    Model::Plus(x.data(), minus_d.data(), next.data());  // x [-] next = d
    TangentVector check;
    Model::Minus(x.data(), next.data(), check.data());
    ASSERT_LT((check - d).norm(), 1e-9 * d.norm());
    d_drawn.push_back(d);
    x = next;
    level.Predict(k - 1.0, 1.0, step);
    level.Posterior(k, x, P, /*fused=*/true);
    if (k < options.min_samples) {
      EXPECT_EQ(level.level(), 1.0) << k << " samples";
    }
  }
  ASSERT_EQ(level.samples(), kSamples);
  auto direct = [&](double lambda) {
    const double c = lambda * kScale * kScale;
    double sum = 0.0;
    for (const TangentVector& d : d_drawn) {
      sum -= 0.5 * (d.squaredNorm() / c + Model::kTangentSize * std::log(c));
    }
    return sum;
  };
  for (double lambda : {0.2, 2.0}) {
    EXPECT_NEAR(level.LogLikelihood(lambda) - level.LogLikelihood(kLevel),
                direct(lambda) - direct(kLevel), 1e-6 * std::abs(direct(lambda)))
        << lambda;
    const double h = 1e-6 * lambda;
    const double numeric = (level.LogLikelihood(lambda + h) - level.LogLikelihood(lambda - h)) / (2 * h);
    EXPECT_NEAR(level.Score(lambda), numeric, 1e-4 * std::abs(numeric) + 1e-3) << lambda;
  }
  double ml = 0.0;
  for (const TangentVector& d : d_drawn) ml += d.squaredNorm();
  ml /= kSamples * Model::kTangentSize * kScale * kScale;
  std::printf("fitted level %.4f, closed-form ML %.4f, truth %.2f\n", level.level(), ml, kLevel);
  EXPECT_NEAR(level.level(), ml, 1e-3 * ml);
  EXPECT_NEAR(level.level(), kLevel, 0.1);
  // No level below what the posteriors need: minus infinity at a level <= 0
  // would be, the score there +infinity.
  EXPECT_EQ(level.Score(0.0), std::numeric_limits<double>::infinity());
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
