// The constant_acceleration_3d model (white-noise jerk): its step, manifold and
// process noise, the --model names, and what it is for: filling a gap where
// every marker is hidden better than the constant-velocity model and the
// spline, in the batch and as a causal estimator.
#include "mocap/model/constant_acceleration_3d.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "cost_functions/process_factor.h"
#include "factor_test_util.h"
#include "mocap/estimation/batch_smoother.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/model/constant_acceleration_3d_model.h"
#include "mocap/model/tangent_linearization.h"
#include "gap_fill_test_util.h"

namespace mocap {
namespace {

using Ca = ConstantAcceleration3dModel;
using State = Eigen::Matrix<double, Ca::kStateSize, 1>;
using Tangent = Eigen::Matrix<double, Ca::kTangentSize, 1>;
using testing_util::HiddenRmseM;
using testing_util::TruthMarkers;

State GenericState() {
  State x;
  x.segment<3>(Ca::kP) = Eigen::Vector3d(0.3, -1.2, 0.9);
  x.segment<4>(Ca::kQ) = QuaternionExp(Eigen::Vector3d(0.4, -0.7, 1.1)).coeffs();
  x.segment<3>(Ca::kV) = Eigen::Vector3d(0.5, 0.2, -0.3);
  x.segment<3>(Ca::kW) = Eigen::Vector3d(1.3, -0.4, 2.2);
  x.segment<3>(Ca::kA) = Eigen::Vector3d(-2.0, 3.0, 0.5);
  x.segment<3>(Ca::kAlpha) = Eigen::Vector3d(4.0, -1.0, 2.0);
  return x;
}
State Predict(const State& x, double dt_s) {
  State next;
  Ca::Predict(x.data(), nullptr, {}, dt_s, next.data());
  return next;
}
Tangent Minus(const State& y, const State& x) {
  Tangent d;
  Ca::Minus(y.data(), x.data(), d.data());
  return d;
}
Eigen::Quaterniond Rotation(const State& x) {
  return Eigen::Quaterniond(Eigen::Vector4d(x.segment<4>(Ca::kQ))).normalized();
}

// The mean step by hand: position and velocity under constant acceleration;
// with the angular velocity and acceleration parallel, the rotation is exact.
TEST(ConstantAcceleration3dTest, StepIsHandCheckable) {
  State x = GenericState();
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 2.0, -2.0).normalized();
  x.segment<3>(Ca::kW) = 1.5 * axis;
  x.segment<3>(Ca::kAlpha) = -4.0 * axis;
  const double dt = 0.2;
  const State next = Predict(x, dt);
  const Eigen::Vector3d p = x.segment<3>(Ca::kP), v = x.segment<3>(Ca::kV), a = x.segment<3>(Ca::kA);
  EXPECT_LT((next.segment<3>(Ca::kP) - (p + v * dt + 0.5 * a * dt * dt)).norm(), 1e-15);
  EXPECT_LT((next.segment<3>(Ca::kV) - (v + a * dt)).norm(), 1e-15);
  EXPECT_EQ(next.segment<3>(Ca::kA), a);
  EXPECT_LT((next.segment<3>(Ca::kW) - (1.5 - 4.0 * dt) * axis).norm(), 1e-15);
  // The angle about the fixed axis: 1.5 dt - 4 dt^2 / 2.
  const Eigen::Quaterniond turned =
      Rotation(x) * Eigen::Quaterniond(Eigen::AngleAxisd(1.5 * dt - 2.0 * dt * dt, axis));
  EXPECT_NEAR(Rotation(next).angularDistance(turned), 0.0, 1e-12);
  // Its own prediction has zero process error.
  Tangent error;
  Ca::ProcessError(x.data(), next.data(), static_cast<const double*>(nullptr), {}, dt, error.data());
  EXPECT_LT(error.norm(), 1e-12);
}

TEST(ConstantAcceleration3dTest, PlusMinusRoundTripInTheBodyFrame) {
  const State a = GenericState();
  Tangent d;
  d << 0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 1, 2, 3, -1, -2, -3, 5, 6, 7, -5, -6, -7;
  State b;
  Ca::Plus(a.data(), d.data(), b.data());
  EXPECT_LT((Minus(b, a) - d).norm(), 1e-12);
  const Eigen::Quaterniond body_turn = Rotation(a) * QuaternionExp(Eigen::Vector3d(0.4, -0.5, 0.6));
  EXPECT_NEAR(Rotation(b).angularDistance(body_turn), 0.0, 1e-12);
  EXPECT_LT((b.segment<3>(Ca::kA) - a.segment<3>(Ca::kA) - Eigen::Vector3d(5, 6, 7)).norm(), 1e-15);
  EXPECT_LT((b.segment<3>(Ca::kAlpha) - a.segment<3>(Ca::kAlpha) - Eigen::Vector3d(-5, -6, -7)).norm(),
            1e-15);
}

// The closed form of the triply integrated white noise against its definition,
// q * integral over [0, dt] of g(t) g(t)^T with g(t) = (t^2 / 2, t, 1), by the
// midpoint rule.
TEST(ConstantAcceleration3dTest, NoiseCovarianceIsTheIntegralOfItsDefinition) {
  const double q = 3.0, dt = 0.13;
  const int n = 20000;
  Eigen::Matrix3d integral = Eigen::Matrix3d::Zero();
  for (int k = 0; k < n; ++k) {
    const double t = (k + 0.5) * dt / n;
    const Eigen::Vector3d g(0.5 * t * t, t, 1.0);
    integral += q * g * g.transpose() * (dt / n);
  }
  const Eigen::Matrix3d Q = TriplyIntegratedWhiteNoiseCovariance(q, dt);
  EXPECT_LT(((Q - integral).array() / integral.array()).abs().maxCoeff(), 1e-6) << Q << "\n" << integral;
}

// The model's process noise against Monte Carlo runs of the continuous model
// (white jerk, 50 sub-steps per step).
TEST(ConstantAcceleration3dTest, ProcessNoiseMatchesMonteCarlo) {
  ConstantAcceleration3dOptions options;
  options.linear_jerk_noise_mps3_sqrt_s = 20.0;
  options.angular_jerk_noise_radps3_sqrt_s = 30.0;
  const double dt = 0.1;
  const int substeps = 50, runs = 4000;
  const double h = dt / substeps;
  std::mt19937_64 engine(11);
  std::normal_distribution<double> normal(0.0, 1.0);
  const State start = GenericState();
  const State predicted = Predict(start, dt);
  Eigen::Matrix<double, Ca::kTangentSize, Ca::kTangentSize> sample;
  sample.setZero();
  for (int r = 0; r < runs; ++r) {
    State x = start;
    for (int k = 0; k < substeps; ++k) {
      // The sub-step's jerk as an impulse at its midpoint (the midpoint rule
      // of the noise integral) between two exact mean half-steps.
      x = Predict(x, 0.5 * h);
      for (int i = 0; i < 3; ++i) {
        x[Ca::kA + i] += normal(engine) * options.linear_jerk_noise_mps3_sqrt_s * std::sqrt(h);
        x[Ca::kAlpha + i] += normal(engine) * options.angular_jerk_noise_radps3_sqrt_s * std::sqrt(h);
      }
      x = Predict(x, 0.5 * h);
    }
    const Tangent e = Minus(x, predicted);
    sample += e * e.transpose();
  }
  sample /= runs;
  const auto Q = ConstantAcceleration3dProcessNoise(options, dt);
  // Each variance within 10 % (4000 runs: about 2.2 % sampling error), the
  // rotation's within 15 % (the noise turns with the body over the step).
  for (int i = 0; i < Ca::kTangentSize; ++i) {
    const double tolerance = (i >= kCaRotation && i < kCaVelocity) ? 0.15 : 0.10;
    EXPECT_NEAR(sample(i, i) / Q(i, i), 1.0, tolerance) << "index " << i;
  }
  EXPECT_NEAR(sample(kCaPosition, kCaAcceleration) / Q(kCaPosition, kCaAcceleration), 1.0, 0.1);
  EXPECT_NEAR(sample(kCaVelocity, kCaAcceleration) / Q(kCaVelocity, kCaAcceleration), 1.0, 0.1);
}

// The analytic process factor (ProcessErrorWithJacobians) against automatic
// differentiation of the templated ProcessError: at the prediction, off it,
// at residual rotations near pi, as -q, off the unit sphere, with a tiny step,
// each Jacobian requested alone and both.
TEST(ConstantAcceleration3dTest, AnalyticProcessFactorEqualsAutoDiff) {
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (const double dt_s : {0.01, 0.05, 1e-6}) {
    const auto S = ProcessSqrtInformation<Ca>(ConstantAcceleration3dOptions{}, dt_s);
    std::unique_ptr<ceres::CostFunction> analytic(ProcessFactor<Ca>::Create({}, dt_s, S));
    std::unique_ptr<ceres::CostFunction> autodiff(ProcessFactor<Ca>::CreateAutoDiff({}, dt_s, S));
    const double tolerance = 1e-13 * S.cwiseAbs().maxCoeff();
    for (int trial = 0; trial < 6; ++trial) {
      State x0 = GenericState();
      for (int i = Ca::kV; i < Ca::kStateSize; ++i) x0[i] = 3.0 * normal(rng);
      x0.segment<4>(Ca::kQ) =
          QuaternionExp(Eigen::Vector3d(normal(rng), normal(rng), normal(rng))).coeffs();
      const State at = Predict(x0, dt_s);
      std::vector<State> cases = {at};
      for (const double angle : {0.3, kPi - 1e-3, kPi + 1e-3}) {
        State x = at;
        x.segment<4>(Ca::kQ) =
            (Rotation(at) * QuaternionExp(Eigen::Vector3d(angle * Eigen::Vector3d(0.6, -0.48, 0.64))))
                .coeffs();
        for (int i = Ca::kV; i < Ca::kStateSize; ++i) x[i] += 0.1 * normal(rng);
        cases.push_back(x);
        x.segment<4>(Ca::kQ) = -x.segment<4>(Ca::kQ);
        cases.push_back(x);
      }
      State scaled = cases[1];
      scaled.segment<4>(Ca::kQ) *= 1.01;
      cases.push_back(scaled);
      for (const State& x1 : cases) {
        const std::vector<const double*> blocks = {x0.data(), x1.data()};
        const testing_util::Evaluation reference = testing_util::EvaluateNanFilled(*autodiff, blocks);
        for (int only : {-1, 0, 1}) {
          testing_util::Evaluation a = testing_util::EvaluateNanFilled(*analytic, blocks);
          if (only >= 0) {  // one Jacobian requested, the other pointer nullptr
            std::vector<double*> jacobians = {nullptr, nullptr};
            std::fill(a.jacobians[only].begin(), a.jacobians[only].end(), std::nan(""));
            std::fill(a.residuals.begin(), a.residuals.end(), std::nan(""));
            jacobians[only] = a.jacobians[only].data();
            ASSERT_TRUE(analytic->Evaluate(blocks.data(), a.residuals.data(), jacobians.data()));
          }
          ASSERT_TRUE(a.ok && reference.ok);
          for (int i = 0; i < Ca::kTangentSize; ++i) {
            EXPECT_NEAR(a.residuals[i], reference.residuals[i], tolerance * (1.0 + std::abs(reference.residuals[i])))
                << "dt " << dt_s << " residual " << i;
          }
          for (int block = 0; block < 2; ++block) {
            if (only >= 0 && block != only) continue;
            double scale = 1.0;
            for (double v : reference.jacobians[block]) scale = std::max(scale, std::abs(v));
            for (size_t i = 0; i < a.jacobians[block].size(); ++i) {
              EXPECT_NEAR(a.jacobians[block][i], reference.jacobians[block][i], 1e-12 * scale)
                  << "dt " << dt_s << " block " << block << " entry " << i;
            }
          }
        }
      }
    }
  }
}

// AmbientToTangent (the structured product the linearisations use) is
// J * PlusJacobianAtZero(x), and PlusJacobianAtZero is the Jets' derivative
// of Plus at zero.
TEST(ConstantAcceleration3dTest, AmbientToTangentIsTheProductWithThePlusJacobian) {
  std::mt19937 rng(43);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    double x[Ca::kStateSize];
    for (double& v : x) v = normal(rng);
    if (trial % 2 == 0) Eigen::Map<Eigen::Quaterniond>(x + Ca::kQ).normalize();
    Eigen::Matrix<double, Ca::kStateSize, Ca::kTangentSize, Eigen::RowMajor> plus, plus_jets;
    Ca::PlusJacobianAtZero(x, plus.data());
    using Jet = ceres::Jet<double, Ca::kTangentSize>;
    Jet x_jet[Ca::kStateSize], delta[Ca::kTangentSize], x_plus[Ca::kStateSize];
    for (int i = 0; i < Ca::kStateSize; ++i) x_jet[i] = Jet(x[i]);
    for (int i = 0; i < Ca::kTangentSize; ++i) delta[i] = Jet(0.0, i);
    Ca::Plus(x_jet, delta, x_plus);
    for (int r = 0; r < Ca::kStateSize; ++r) plus_jets.row(r) = x_plus[r].v.transpose();
    EXPECT_LT((plus - plus_jets).cwiseAbs().maxCoeff(), 1e-14);
    Eigen::Matrix<double, 3, Ca::kStateSize, Eigen::RowMajor> J;
    for (int i = 0; i < J.size(); ++i) J.data()[i] = normal(rng);
    const Eigen::Matrix<double, 3, Ca::kTangentSize> expected = J * plus;
    EXPECT_LT((Ca::AmbientToTangent(x, J) - expected).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_LT((TangentLinearization<Ca>::ToTangent(x, J) - expected).cwiseAbs().maxCoeff(), 1e-14);
  }
}

TEST(ConstantAcceleration3dTest, OptionsAndModelNamesAreChecked) {
  std::string error;
  ConstantAcceleration3dOptions options;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.linear_jerk_noise_mps3_sqrt_s = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("linear_jerk_noise_mps3_sqrt_s"), std::string::npos) << error;
  options = ConstantAcceleration3dOptions();
  options.angular_jerk_noise_radps3_sqrt_s = std::nan("");
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("angular_jerk_noise_radps3_sqrt_s"), std::string::npos) << error;

  for (const std::string& name : ModelNames()) {
    EstimatorConfig config;
    ASSERT_TRUE(SetModelByName(name, &config, &error)) << error;
    EXPECT_EQ(ModelName(config), name);
  }
  EstimatorConfig config;
  ASSERT_TRUE(SetModelByName("constant_acceleration_3d", &config, &error));
  EXPECT_TRUE(config.spatial);
  EXPECT_EQ(config.spatial_model, SpatialModelKind::kConstantAcceleration);
  config.model_ca_3d.linear_jerk_noise_mps3_sqrt_s = -1.0;
  EXPECT_FALSE(config.IsValid(&error));
  EXPECT_NE(error.find("linear_jerk_noise"), std::string::npos) << error;
  EXPECT_FALSE(SetModelByName("constant_jerk_3d", &config, &error));
  EXPECT_NE(error.find("constant_acceleration_3d"), std::string::npos) << error;
  EXPECT_NE(error.find("constant_jerk_3d"), std::string::npos) << error;
}

// Every marker of a simulated 4-marker body (smooth sinusoidal motion, not
// either model's random process) hidden for 0.4 s, five seeds: the batch with
// the jerk prior fills the gap better than with the acceleration prior (by 20 %
// on the mean over the seeds, and no seed worse by 5 %) and than the spline.
TEST(ConstantAcceleration3dTest, BatchBridgesAGapWithEveryMarkerHiddenBetterThanConstantVelocity) {
  const double noise_m = RigidBodySimulator3dOptions().marker_noise_stddev_m;
  double sum_ca = 0.0, sum_cv = 0.0, sum_spline = 0.0;
  const int seeds = 5;
  std::string error;
  for (int seed = 1; seed <= seeds; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const SimulatedBody3d sim = testing_util::SeededBody3d(seed, 4.0);
    HiddenMask hidden(sim.recording.num_frames(), 4);
    for (int m = 0; m < 4; ++m) hidden.HideFrames(m, 200, 240);
    const Recording input = ApplyHiddenMask(sim.recording, hidden);
    const auto truth = TruthMarkers(sim);
    double rmse_m[2];
    for (const SpatialModelKind kind : {SpatialModelKind::kConstantAcceleration, SpatialModelKind::kConstantVelocity}) {
      EstimatorConfig config;
      config.mode = "batch";
      config.spatial = true;
      config.spatial_model = kind;
      config.marker_noise_stddev_m = noise_m;
      std::vector<Estimate> batch;
      ASSERT_TRUE(SmoothBatch(input, config, sim.body, &batch, &error)) << error;
      rmse_m[kind == SpatialModelKind::kConstantVelocity] =
          HiddenRmseM(FillFromEstimates(input, hidden, batch), hidden, truth, 3);
    }
    const double spline_m = HiddenRmseM(FillSpline(input, hidden, ReferenceFillOptions()), hidden, truth, 3);
    std::printf("seed %d, 4 of 4 hidden 0.4 s: batch jerk prior %.3f mm, acceleration prior %.3f mm, spline %.3f mm\n",
                seed, 1e3 * rmse_m[0], 1e3 * rmse_m[1], 1e3 * spline_m);
    EXPECT_LT(rmse_m[0], 1.05 * rmse_m[1]);  // a tie at most
    EXPECT_LT(rmse_m[0], spline_m);
    sum_ca += rmse_m[0];
    sum_cv += rmse_m[1];
    sum_spline += spline_m;
  }
  EXPECT_LT(sum_ca, 0.8 * sum_cv);
  EXPECT_LT(sum_ca, 0.8 * sum_spline);
}

// The causal estimators of the model: on a simulated body with one marker
// hidden for 0.6 s, every frame a tick, the hidden marker within 2 mm RMSE and
// the pose within 1 mm of the truth over the run.
TEST(ConstantAcceleration3dTest, EkfAndWindowTrackASimulatedBody) {
  const double noise_m = RigidBodySimulator3dOptions().marker_noise_stddev_m;
  const SimulatedBody3d sim = testing_util::SeededBody3d(3, 4.0);
  HiddenMask hidden(sim.recording.num_frames(), 4);
  hidden.HideFrames(1, 150, 210);
  const Recording input = ApplyHiddenMask(sim.recording, hidden);
  const auto truth = TruthMarkers(sim);
  std::string error;
  for (const char* mode : {"ekf", "window"}) {
    SCOPED_TRACE(mode);
    EstimatorConfig config;
    config.mode = mode;
    ASSERT_TRUE(SetModelByName("constant_acceleration_3d", &config, &error)) << error;
    config.rate_hz = 0.0;
    config.marker_noise_stddev_m = noise_m;
    config.window_3d.max_solve_ms = 1000.0;  // iterations bound the ticks, not the load
    std::unique_ptr<Estimator> estimator = CreateEstimator(config, sim.body, &error);
    ASSERT_NE(estimator, nullptr) << error;
    OfflineRunOptions run;
    run.rate_hz = 0.0;
    std::vector<Estimate> estimates;
    ASSERT_TRUE(RunOffline(input, run, estimator.get(), &estimates, &error)) << error;
    ASSERT_EQ(estimates.size(), sim.truth.size());
    const double hidden_m = HiddenRmseM(FillFromEstimates(input, hidden, estimates), hidden, truth, 3);
    double sum = 0.0;
    for (size_t f = 20; f < estimates.size(); ++f) {
      sum += (estimates[f].position_world_m - sim.truth[f].state.position_world_m).squaredNorm();
    }
    const double position_m = std::sqrt(sum / (estimates.size() - 20));
    std::printf("%s constant_acceleration_3d: hidden marker %.3f mm, position %.3f mm\n", mode,
                1e3 * hidden_m, 1e3 * position_m);
    EXPECT_LT(hidden_m, 0.002);
    EXPECT_LT(position_m, 0.001);
  }
}

}  // namespace
}  // namespace mocap
