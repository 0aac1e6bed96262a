#include "mocap/estimation/ekf.h"

#include <cmath>
#include <random>
#include <type_traits>

#include <Eigen/Dense>
#include <glog/logging.h>
#include <gtest/gtest.h>

#include "mocap/core/math.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/model/tangent_linearization.h"
#include "mocap/sim/truck_simulator.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace {

// The actuator models fitted once on a calibration drive, as the paper did.
const TruckActuatorModel& FittedActuator() {
  static const TruckActuatorModel model = [] {
    TruckSimulation calibration;
    std::string error;
    CHECK(SimulateCalibrationDrive(100, 60.0, &calibration, &error)) << error;
    ActuatorFitResult fit;
    CHECK(FitTruckActuatorModel(calibration.markers, calibration.body, ActuatorFitOptions(), &fit, &error))
        << error;
    return fit.model;
  }();
  return model;
}

TruckEkf::Options TruckOptions() {
  TruckEkf::Options options;
  options.model.actuator = FittedActuator();
  return options;
}

struct SimRun {
  TruckSimulation sim;
  std::vector<Estimate> estimates;
};

template <class Model>
SimRun Simulate(TruckSimulatorOptions sim_options, const EkfEstimatorOptions<Model>& ekf_options,
                void (*tamper)(Recording*) = nullptr) {
  SimRun run;
  std::string error;
  EXPECT_TRUE(SimulateTruck(sim_options, &run.sim, &error)) << error;
  if (tamper != nullptr) tamper(&run.sim.markers);
  std::unique_ptr<EkfEstimator<Model>> ekf =
      EkfEstimator<Model>::Create(ekf_options, run.sim.body, &error);
  EXPECT_TRUE(ekf != nullptr) << error;
  EXPECT_TRUE(RunOffline(run.sim.markers, OfflineRunOptions(), ekf.get(), &run.estimates, &error)) << error;
  return run;
}

template <class Model = TruckModel>
SimRun SimulateCase(int case_number, DrivePath path = DrivePath::kCircle, uint64_t seed = 1,
                    const EkfEstimatorOptions<Model>& options = TruckOptions()) {
  TruckSimulatorOptions sim_options;
  sim_options.seed = seed;
  sim_options.path = path;
  std::string error;
  EXPECT_TRUE(OcclusionCase(case_number, &sim_options.occlusions, &error));
  return Simulate(sim_options, options);
}

template <class Model>
std::unique_ptr<EkfEstimator<Model>> MakeEkf() {
  EkfEstimatorOptions<Model> options;
  if constexpr (std::is_same_v<Model, TruckModel>) options.model.actuator = FittedActuator();
  std::string error;
  std::unique_ptr<EkfEstimator<Model>> ekf =
      EkfEstimator<Model>::Create(options, SimulatedTruckBody(), &error);
  CHECK(ekf != nullptr) << error;
  ekf->AddControls(0.0, Controls{80.0, 60.0});
  ekf->AddControls(0.5, Controls{83.0, 75.0});
  return ekf;
}

// Central differences of a vector function of the planar state (the yaw
// difference of the outputs wrapped when `wrap_yaw_row`).
template <int kRows, int kSize, typename Function>
Eigen::Matrix<double, kRows, kSize> NumericJacobian(const Eigen::Matrix<double, kSize, 1>& x,
                                                    bool wrap_yaw_row, Function f) {
  constexpr double kStep = 1e-6;
  Eigen::Matrix<double, kRows, kSize> J;
  for (int c = 0; c < kSize; ++c) {
    Eigen::Matrix<double, kSize, 1> plus = x, minus = x;
    plus(c) += kStep;
    minus(c) -= kStep;
    Eigen::Matrix<double, kRows, 1> difference = f(plus) - f(minus);
    if (wrap_yaw_row) difference(kTruckYaw) = WrapAngleDiff(difference(kTruckYaw));
    J.col(c) = difference / (2.0 * kStep);
  }
  return J;
}

// F = d Predict / d x (the planar chart is Euclidean), H = d MarkerWorld / d x,
// Q symmetric positive semi-definite, at random states.
template <class Model>
void CheckJacobians(std::mt19937_64* rng) {
  using Ekf = EkfEstimator<Model>;
  using State = typename Ekf::StateVector;
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const std::unique_ptr<Ekf> ekf = MakeEkf<Model>();
  for (int trial = 0; trial < 20; ++trial) {
    State x;
    for (int i = 0; i < x.size(); ++i) x(i) = 3.0 * uniform(*rng);
    const double time_s = 0.3 + 0.5 * (trial % 3);
    const double dt_s = 0.1;
    State next;
    typename Ekf::TangentMatrix F, Q;
    ekf->PredictStep(x, time_s, dt_s, &next, &F, &Q);
    const auto F_numeric = NumericJacobian<Ekf::kTangentSize>(x, true, [&](const State& v) {
      State n;
      typename Ekf::TangentMatrix f, q;
      ekf->PredictStep(v, time_s, dt_s, &n, &f, &q);
      return n;
    });
    EXPECT_LT((F - F_numeric).cwiseAbs().maxCoeff(), 1e-7) << Model::kName << "\n" << F << "\n" << F_numeric;
    EXPECT_LT((Q - Q.transpose()).norm(), 1e-15);
    EXPECT_GE(Eigen::SelfAdjointEigenSolver<typename Ekf::TangentMatrix>(Q).eigenvalues().minCoeff(), -1e-15);
    for (int marker = 0; marker < 3; ++marker) {
      Eigen::Vector2d z;
      typename Ekf::MarkerJacobian H;
      ekf->ObserveMarker(x, marker, &z, &H);
      const auto H_numeric = NumericJacobian<2>(x, false, [&](const State& v) {
        Eigen::Vector2d zz;
        typename Ekf::MarkerJacobian hh;
        ekf->ObserveMarker(v, marker, &zz, &hh);
        return zz;
      });
      EXPECT_LT((H - H_numeric).cwiseAbs().maxCoeff(), 1e-8) << Model::kName;
    }
  }
}

TEST(EkfTest, ProcessAndObservationJacobiansMatchNumericDifferentiation) {
  std::mt19937_64 rng(11);
  CheckJacobians<TruckModel>(&rng);
  CheckJacobians<UnicycleModel>(&rng);
}

// The step's transition of a parameter error (estimate_model_params):
// F_p = -B^-1 C equals d Predict / d params (the truck's chart is Euclidean),
// with the state's F and Q as without it; at random states, commands and
// actuator models.
TEST(EkfTest, ParameterJacobianOfTheStepMatchesNumericDifferentiation) {
  using Linearization = TangentLinearization<TruckModel>;
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const TruckModelOptions options = TruckOptions().model;
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::Vector3d x(3.0 * uniform(rng), 3.0 * uniform(rng), 3.0 * uniform(rng));
    Eigen::Vector4d params(0.02 + 0.01 * uniform(rng), 0.1 * uniform(rng),
                           0.01 + 0.005 * uniform(rng), 0.1 * uniform(rng));
    const TruckModel::StepInput input(Controls{80.0 + 10.0 * uniform(rng), 60.0 + 10.0 * uniform(rng)});
    const double dt_s = 0.1;
    Eigen::Vector3d next, next_without;
    Linearization::TangentMatrix F, Q, F_without, Q_without;
    Linearization::ParamJacobian F_p;
    Linearization::Step(x.data(), params.data(), input, options, dt_s, next.data(), &F, &Q, &F_p);
    Linearization::Step(x.data(), params.data(), input, options, dt_s, next_without.data(),
                        &F_without, &Q_without);
    EXPECT_EQ(next, next_without);
    EXPECT_LT((F - F_without).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LT((Q - Q_without).cwiseAbs().maxCoeff(), 1e-15);
    Linearization::ParamJacobian F_p_numeric;
    for (int j = 0; j < 4; ++j) {
      const double h = 1e-6;
      Eigen::Vector4d plus = params, minus = params;
      plus(j) += h;
      minus(j) -= h;
      Eigen::Vector3d n_plus, n_minus;
      TruckModel::Predict(x.data(), plus.data(), input, dt_s, n_plus.data());
      TruckModel::Predict(x.data(), minus.data(), input, dt_s, n_minus.data());
      Eigen::Vector3d d;
      TruckModel::Minus(n_plus.data(), n_minus.data(), d.data());
      F_p_numeric.col(j) = d / (2.0 * h);
    }
    EXPECT_LT((F_p - F_p_numeric).cwiseAbs().maxCoeff(), 1e-6 * (1.0 + F_p.cwiseAbs().maxCoeff()))
        << F_p << "\n" << F_p_numeric;
  }
}

// The filter's process noise is the window's (one definition): Q = B^-1 Sigma
// B^-T with B = -diag(R(yaw)^T, 1) for the truck, i.e. the body-frame
// along-track and lateral variances rotated into the world, the yaw variance as it is.
TEST(EkfTest, ProcessNoiseIsTheModelsCovarianceInTheWorldFrame) {
  const std::unique_ptr<TruckEkf> ekf = MakeEkf<TruckModel>();
  TruckEkf::StateVector x(0.3, -0.2, 0.7), next;
  TruckEkf::TangentMatrix F, Q;
  ekf->PredictStep(x, 0.3, 0.05, &next, &F, &Q);
  const TruckModelOptions options;
  const Eigen::Matrix3d sigma = TruckModel::ProcessCovariance(options, 0.05);
  const Eigen::Matrix2d R = Rotation2d(0.7);
  const Eigen::Matrix2d expected_xy = R * sigma.topLeftCorner<2, 2>() * R.transpose();
  EXPECT_LT((Q.topLeftCorner<2, 2>() - expected_xy).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_NEAR(Q(2, 2), sigma(2, 2), 1e-15);
  EXPECT_LT((Q.block<2, 1>(0, 2).cwiseAbs().maxCoeff()), 1e-15);
}

TEST(EkfTest, TruckPredictionUsesTheDelayedCommands) {
  const std::unique_ptr<TruckEkf> ekf = MakeEkf<TruckModel>();
  const TruckActuatorModel& a = FittedActuator();
  TruckEkf::StateVector x = TruckEkf::StateVector::Zero(), next;
  TruckEkf::TangentMatrix F, Q;
  // At 0.85 s the throttle in effect is the one sent at 0.45 s (80), the
  // steering the one sent at 0.65 s (75).
  ekf->PredictStep(x, 0.85, 0.1, &next, &F, &Q);
  const double w = a.YawRateRadps(75.0);
  EXPECT_NEAR(next(kTruckYaw), 0.1 * w, 1e-12);
  EXPECT_NEAR(std::hypot(next(kTruckX), next(kTruckY)), 0.1 * a.SpeedMps(80.0), 1e-12);
  ekf->PredictStep(x, 0.95, 0.1, &next, &F, &Q);
  EXPECT_NEAR(std::hypot(next(kTruckX), next(kTruckY)), 0.1 * a.SpeedMps(83.0), 1e-12);
}

// Two-sided 95% bounds of the mean of n_samples chi-square(dof) values
// (Wilson-Hilferty approximation of the chi-square(dof * n) quantiles).
void NeesBounds(int dof, int n_samples, double* lower, double* upper) {
  const double k = static_cast<double>(dof) * n_samples;
  auto quantile = [k](double z) {
    const double a = 2.0 / (9.0 * k);
    return k * std::pow(1.0 - a + z * std::sqrt(a), 3.0);
  };
  *lower = quantile(-1.959964) / n_samples;
  *upper = quantile(1.959964) / n_samples;
}

TEST(EkfTest, NeesOnCase1IsInsideIts95PercentChiSquareBounds) {
  const SimRun run = SimulateCase(1);
  const PoseErrorStats stats = ComputePoseErrors(run.sim, run.estimates);
  ASSERT_EQ(stats.ticks, 601);
  double lower, upper;
  NeesBounds(3, stats.ticks, &lower, &upper);
  EXPECT_GT(stats.mean_nees, lower);
  EXPECT_LT(stats.mean_nees, upper);
  std::printf("case 1 mean NEES %.3f (95%% bounds %.3f .. %.3f over %d ticks)\n", stats.mean_nees, lower,
              upper, stats.ticks);
}

// The noise defaults were chosen on the seed-1 circle of the test above; this
// drive (another seed, the figure-eight path) was not used to choose them.
TEST(EkfTest, NeesOnAHeldOutFigureEightDrive) {
  const SimRun run = SimulateCase(1, DrivePath::kFigureEight, 11);
  const PoseErrorStats stats = ComputePoseErrors(run.sim, run.estimates);
  ASSERT_GT(stats.ticks, 500);
  double lower, upper;
  NeesBounds(3, stats.ticks, &lower, &upper);
  std::printf("held-out figure-eight mean NEES %.3f (95%% bounds %.3f .. %.3f over %d ticks)\n",
              stats.mean_nees, lower, upper, stats.ticks);
  RecordProperty("mean_nees", std::to_string(stats.mean_nees));
  EXPECT_GT(stats.mean_nees, lower);
  EXPECT_LT(stats.mean_nees, upper);
}

struct ReconstructionCase {
  const char* name;
  double steering;       // 70 = straight
  const char* occlusion;  // 50 ticks, one or two markers
  double mean_tolerance_m;
  double max_tolerance_m;
};

TEST(EkfTest, ReconstructsOneAndTwoHiddenMarkersOnStraightAndTurningPaths) {
  const ReconstructionCase cases[] = {
      {"straight, M1 hidden", 70.0, "1:100:50", 0.0025, 0.007},
      {"straight, M1+M2 hidden", 70.0, "1+2:100:50", 0.004, 0.010},
      {"turning, M2 hidden", 55.0, "2:100:50", 0.0025, 0.007},
      {"turning, M2+M3 hidden", 55.0, "2+3:100:50", 0.004, 0.010},
  };
  for (const ReconstructionCase& c : cases) {
    TruckSimulatorOptions sim_options;
    sim_options.circle_steering = c.steering;
    std::string error;
    ASSERT_TRUE(ParseOcclusionSpecs(c.occlusion, 3, &sim_options.occlusions, &error)) << error;
    const SimRun run = Simulate(sim_options, TruckOptions());
    const PoseErrorStats stats = ComputePoseErrors(run.sim, run.estimates, true);
    EXPECT_EQ(stats.ticks, 50) << c.name;
    EXPECT_LT(stats.mean_predicted_marker_error_m, c.mean_tolerance_m) << c.name;
    EXPECT_LT(stats.max_predicted_marker_error_m, c.max_tolerance_m) << c.name;
  }
}

struct CaseErrors {
  double position_m;  // mean absolute error of x plus that of y
  double yaw_rad;
};

TEST(EkfTest, TheSevenCasesErrorGrowsWithOcclusionLengthAndHiddenMarkers) {
  CaseErrors e[8];
  for (int n = 1; n <= 7; ++n) {
    const SimRun run = SimulateCase(n);
    const PoseErrorStats s = ComputePoseErrors(run.sim, run.estimates);
    ASSERT_EQ(s.ticks, 601) << "case " << n;
    e[n] = {s.mean_abs_error_x_m + s.mean_abs_error_y_m, s.mean_abs_error_yaw_rad};
    std::printf("case %d: ME x %+.5f y %+.5f yaw %+.5f | MAE x %.5f y %.5f yaw %.5f\n", n, s.mean_error_x_m,
                s.mean_error_y_m, s.mean_error_yaw_rad, s.mean_abs_error_x_m, s.mean_abs_error_y_m,
                s.mean_abs_error_yaw_rad);
  }
  // Longer occlusion of one marker (50 -> 100 ticks).
  EXPECT_LT(e[2].position_m, e[3].position_m);
  EXPECT_LT(e[2].yaw_rad, e[3].yaw_rad);
  // More hidden markers, 20 ticks three times (1 -> 2 -> 3 markers).
  EXPECT_LT(e[5].position_m, e[6].position_m);
  EXPECT_LT(e[6].position_m, e[7].position_m);
  EXPECT_LT(e[5].yaw_rad, e[6].yaw_rad);
  EXPECT_LT(e[6].yaw_rad, e[7].yaw_rad);
  for (int n = 2; n <= 7; ++n) {
    EXPECT_LE(e[1].position_m, e[n].position_m) << "case " << n;
    if (n != 4) {
      EXPECT_LT(e[n].position_m, e[4].position_m) << "case " << n;
    }
  }
  // Absolute accuracy: 1 mm marker noise; case 4 is 15 s of dead reckoning.
  EXPECT_LT(e[1].position_m, 0.0015);
  EXPECT_LT(e[7].position_m, 0.003);
  EXPECT_LT(e[4].position_m, 0.05);
}

void MislabelM1(Recording* r) {
  // Ticks 200..204: marker M1 reported where M2 is (a label swap).
  for (int f = 2000; f < 2050; ++f) r->SetPosition(f, 0, r->Position(f, 1));
}

TEST(EkfTest, GateRejectsAMislabelledMarker) {
  TruckSimulatorOptions sim_options;
  const SimRun run = Simulate(sim_options, TruckOptions(), &MislabelM1);
  int rejected = 0;
  for (const Estimate& e : run.estimates) {
    rejected += e.markers_rejected;
    if (e.time_s >= 20.0 - 1e-9 && e.time_s < 20.5 - 1e-9) {
      EXPECT_EQ(e.markers_rejected, 1) << e.time_s;
      EXPECT_EQ(e.marker_source[0], MarkerSource::kPredicted);
      EXPECT_EQ(e.status, EstimateStatus::kTracking);
      const int f = TruthFrameAt(run.sim, e.time_s);
      EXPECT_LT((e.marker_world_m[0] - run.sim.marker_world_true_m[f][0]).norm(), 0.005);
    }
  }
  EXPECT_EQ(rejected, 5);
  const PoseErrorStats s = ComputePoseErrors(run.sim, run.estimates);
  EXPECT_LT(s.max_position_error_m, 0.003);
}

TEST(EkfTest, StatusThroughATotalOcclusion) {
  const SimRun run = SimulateCase(4);  // all hidden from 10 s to 25 s; lost after 5 s
  for (const Estimate& e : run.estimates) {
    EstimateStatus expected = EstimateStatus::kTracking;
    if (e.time_s > 10.0 + 1e-6 && e.time_s < 25.0 - 1e-6) {
      expected = e.time_s - 9.9 > 5.0 + 1e-6 ? EstimateStatus::kLost : EstimateStatus::kPredicted;
    }
    if (std::abs(e.time_s - 10.0) < 1e-6) expected = EstimateStatus::kPredicted;
    ASSERT_EQ(ToString(e.status), std::string(ToString(expected))) << "t=" << e.time_s;
    ASSERT_EQ(e.pose_covariance.rows(), 3);
  }
}

// The filter fuses the markers of a frame one 2-row update after another (no
// heap allocation); with every H_i taken at the prior state that equals the
// textbook batch update over the stacked markers. Hand-built batch update
// (K = P H^T S^-1, Joseph form) on a frame at the time of the state, so that no
// prediction runs in between.
TEST(EkfTest, SequentialMarkerUpdateEqualsTheBatchUpdate) {
  const RigidBody body = SimulatedTruckBody();
  const TruckEkf::Options options = TruckOptions();
  std::string error;
  std::unique_ptr<TruckEkf> ekf = TruckEkf::Create(options, body, &error);
  ASSERT_TRUE(ekf != nullptr) << error;
  const PlanarPose truth{1.0, 2.0, 0.3};
  Frame first;
  first.time_s = 0.0;
  for (int i = 0; i < body.num_markers(); ++i) {
    first.marker_world_m.push_back(MarkerWorldPlanar(body, truth, i));
  }
  ekf->Update({first}, 0.0);
  ASSERT_TRUE(ekf->initialized());
  const Eigen::VectorXd x0 = ekf->state();
  const Eigen::MatrixXd P0 = ekf->covariance();
  const TruckEkf::StateVector x0_fixed = ekf->state();
  // The same instant, markers displaced by a few mm (inside the gate).
  Frame second = first;
  second.frame_index = 1;
  const Eigen::Vector3d offsets_m[] = {{0.002, -0.001, 0.0}, {-0.0015, 0.0025, 0.0},
                                       {0.001, 0.002, 0.0}};
  for (int i = 0; i < body.num_markers(); ++i) *second.marker_world_m[i] += offsets_m[i % 3];
  ekf->Update({second}, 0.0);

  const int n = TruckEkf::kTangentSize, m = body.num_markers();
  Eigen::MatrixXd H(2 * m, n);
  Eigen::VectorXd innovation(2 * m);
  for (int i = 0; i < m; ++i) {
    Eigen::Vector2d z;
    TruckEkf::MarkerJacobian H_i;
    ekf->ObserveMarker(x0_fixed, i, &z, &H_i);
    H.middleRows(2 * i, 2) = H_i;
    innovation.segment<2>(2 * i) = second.marker_world_m[i]->head<2>() - z;
  }
  const double r = options.marker_noise_stddev_m * options.marker_noise_stddev_m;
  const Eigen::MatrixXd R = r * Eigen::MatrixXd::Identity(2 * m, 2 * m);
  const Eigen::MatrixXd S = H * P0 * H.transpose() + R;
  const Eigen::MatrixXd K = P0 * H.transpose() * S.inverse();
  const Eigen::VectorXd x_batch = x0 + K * innovation;
  const Eigen::MatrixXd I_KH = Eigen::MatrixXd::Identity(n, n) - K * H;
  const Eigen::MatrixXd P_batch = I_KH * P0 * I_KH.transpose() + K * R * K.transpose();
  EXPECT_LT((ekf->state() - x_batch).norm(), 1e-12) << ekf->state().transpose() << "\n"
                                                     << x_batch.transpose();
  EXPECT_LT((ekf->covariance() - P_batch).norm(), 1e-9 * P_batch.norm());
  EXPECT_GT((x_batch - x0).norm(), 1e-4);  // the update moved the state
}

TEST(EkfTest, UninitializedUntilTwoMarkersAreSeen) {
  Recording recording(SimulatedTruckBody().labels(), 100.0);
  recording.AddFrame(0.0);
  recording.SetPosition(0, 0, Eigen::Vector3d(1.0, 2.0, 0.0));
  recording.SetControls(0, Controls{79.0, 55.0});
  std::string error;
  std::unique_ptr<TruckEkf> ekf = TruckEkf::Create(TruckOptions(), SimulatedTruckBody(), &error);
  ASSERT_TRUE(ekf != nullptr) << error;
  Estimate e = ekf->Update({recording.FrameAt(0)}, 0.0);
  EXPECT_EQ(e.status, EstimateStatus::kUninitialized);
  EXPECT_EQ(e.marker_source[0], MarkerSource::kMeasured);
  e = ekf->Update({}, 0.1);
  EXPECT_EQ(e.status, EstimateStatus::kUninitialized);
}

TEST(EkfTest, UnicycleTracksWithoutControls) {
  const UnicycleEkf::Options options;
  const SimRun case1 = SimulateCase<UnicycleModel>(1, DrivePath::kRandom, 3, options);
  const PoseErrorStats s1 = ComputePoseErrors(case1.sim, case1.estimates);
  EXPECT_LT(s1.mean_abs_error_x_m + s1.mean_abs_error_y_m, 0.0015);
  const SimRun case7 = SimulateCase<UnicycleModel>(7, DrivePath::kRandom, 3, options);
  const PoseErrorStats s7 = ComputePoseErrors(case7.sim, case7.estimates);
  EXPECT_LT(s7.mean_abs_error_x_m + s7.mean_abs_error_y_m, 0.01);
  EXPECT_GT(s7.mean_abs_error_x_m + s7.mean_abs_error_y_m, s1.mean_abs_error_x_m + s1.mean_abs_error_y_m);
}

// The filter and its estimates over one simulated drive.
struct EkfRun {
  TruckSimulation sim;
  std::unique_ptr<TruckEkf> ekf;
  std::vector<Estimate> estimates;
};

EkfRun RunCase(int case_number, const TruckEkf::Options& options, uint64_t seed = 1) {
  EkfRun run;
  TruckSimulatorOptions sim_options;
  sim_options.seed = seed;
  std::string error;
  EXPECT_TRUE(OcclusionCase(case_number, &sim_options.occlusions, &error)) << error;
  EXPECT_TRUE(SimulateTruck(sim_options, &run.sim, &error)) << error;
  run.ekf = TruckEkf::Create(options, run.sim.body, &error);
  EXPECT_TRUE(run.ekf != nullptr) << error;
  EXPECT_TRUE(RunOffline(run.sim.markers, OfflineRunOptions(), run.ekf.get(), &run.estimates, &error))
      << error;
  return run;
}

// A calibration off by half the prior's offsets (0.05 m/s on the speed, 0.05
// rad/s on the yaw rate): with the actuator model in the state, the filter
// learns the yaw rate of the circle while the markers are seen (10 s) and
// dead-reckons the 15 s of case 4 on it; fixed, it turns 0.75 rad off.
TEST(EkfTest, ActuatorModelInTheStateCorrectsAWrongCalibration) {
  TruckEkf::Options options = TruckOptions();
  options.model.actuator.throttle_offset_mps -= 0.05;
  options.model.actuator.steering_offset_radps += 0.05;
  const EkfRun fixed = RunCase(4, options);
  options.estimate_model_params = true;
  const EkfRun estimated = RunCase(4, options);
  ASSERT_FALSE(fixed.ekf->estimates_model_params());
  ASSERT_TRUE(estimated.ekf->estimates_model_params());
  const PoseErrorStats hidden_fixed = ComputePoseErrors(fixed.sim, fixed.estimates, true);
  const PoseErrorStats hidden_estimated = ComputePoseErrors(estimated.sim, estimated.estimates, true);
  std::printf("case 4, calibration off: hidden marker error %.4f m fixed, %.4f m estimated; "
              "yaw MAE %.4f / %.4f rad\n",
              hidden_fixed.mean_predicted_marker_error_m,
              hidden_estimated.mean_predicted_marker_error_m, hidden_fixed.mean_abs_error_yaw_rad,
              hidden_estimated.mean_abs_error_yaw_rad);
  ASSERT_GT(hidden_fixed.ticks, 100);
  EXPECT_LT(hidden_estimated.mean_predicted_marker_error_m,
            0.2 * hidden_fixed.mean_predicted_marker_error_m);
  EXPECT_LT(hidden_estimated.mean_abs_error_yaw_rad, 0.2 * hidden_fixed.mean_abs_error_yaw_rad);
  // Fixed: the parameters as given, no variance. Estimated: the yaw rate at
  // the circle's command back near the fitted model's, the block's variance
  // below its prior and (the random walk) above zero.
  const TruckActuatorModel& fitted = FittedActuator();
  const TruckEkf::ParamVector given(options.model.actuator.throttle_gain_mps_per_unit,
                                    options.model.actuator.throttle_offset_mps,
                                    options.model.actuator.steering_gain_radps_per_unit,
                                    options.model.actuator.steering_offset_radps);
  EXPECT_EQ(fixed.ekf->params(), given);
  EXPECT_EQ((fixed.ekf->error_covariance().bottomRightCorner<4, 4>().norm()), 0.0);
  const TruckEkf::ParamVector& p = estimated.ekf->params();
  const double u_steering = TruckSimulatorOptions().circle_steering;
  const double w_fitted =
      fitted.steering_gain_radps_per_unit * u_steering + fitted.steering_offset_radps;
  const double w_estimated = p(kActSteeringGain) * u_steering + p(kActSteeringOffset);
  std::printf("yaw rate at the circle: fitted %.4f, given %.4f, estimated %.4f rad/s\n", w_fitted,
              w_fitted + 0.05, w_estimated);
  EXPECT_LT(std::abs(w_estimated - w_fitted), 0.01);
  const Eigen::Vector4d variance =
      estimated.ekf->error_covariance().bottomRightCorner<4, 4>().diagonal();
  const Eigen::Vector4d prior =
      TruckModel::ParamsPriorStddev(options.model).array().square().matrix();
  EXPECT_TRUE((variance.array() > 0.0).all()) << variance.transpose();
  EXPECT_TRUE((variance.array() < prior.array()).all()) << variance.transpose();
}

// The parameters in the state cost nothing where the calibration is right:
// case 1 (all seen) and case 6 within 10% of the fixed filter's errors, and
// the lagged output (the Rauch-Tung-Striebel pass over the whole error state)
// no worse than the newest one's in case 6.
TEST(EkfTest, ActuatorModelInTheStateOnARightCalibration) {
  TruckEkf::Options options = TruckOptions();
  for (int case_number : {1, 6}) {
    SCOPED_TRACE("case " + std::to_string(case_number));
    options.estimate_model_params = false;
    const EkfRun fixed_run = RunCase(case_number, options);
    const PoseErrorStats fixed = ComputePoseErrors(fixed_run.sim, fixed_run.estimates);
    options.estimate_model_params = true;
    const EkfRun run = RunCase(case_number, options);
    const PoseErrorStats estimated = ComputePoseErrors(run.sim, run.estimates);
    const double fixed_m = fixed.mean_abs_error_x_m + fixed.mean_abs_error_y_m;
    const double estimated_m = estimated.mean_abs_error_x_m + estimated.mean_abs_error_y_m;
    std::printf("case %d: position MAE %.5f m fixed, %.5f m estimated; NEES %.2f / %.2f\n",
                case_number, fixed_m, estimated_m, fixed.mean_nees, estimated.mean_nees);
    EXPECT_LT(estimated_m, 1.1 * fixed_m);
  }
  options.estimate_model_params = true;
  options.lag_ticks = 10;
  const EkfRun lagged = RunCase(6, options);
  options.lag_ticks = 0;
  const EkfRun newest = RunCase(6, options);
  ASSERT_EQ(lagged.estimates.size(), newest.estimates.size());
  const PoseErrorStats lagged_hidden = ComputePoseErrors(lagged.sim, lagged.estimates, true);
  const PoseErrorStats newest_hidden = ComputePoseErrors(newest.sim, newest.estimates, true);
  std::printf("case 6 hidden marker error: newest %.5f m, lagged 10 ticks %.5f m\n",
              newest_hidden.mean_predicted_marker_error_m,
              lagged_hidden.mean_predicted_marker_error_m);
  EXPECT_LT(lagged_hidden.mean_predicted_marker_error_m,
            newest_hidden.mean_predicted_marker_error_m);
}

TEST(EkfTest, RejectsInvalidOptions) {
  std::string error;
  TruckEkf::Options options;  // truck with h = m = k = n = 0
  EXPECT_EQ(TruckEkf::Create(options, SimulatedTruckBody(), &error), nullptr);
  EXPECT_NE(error.find("fit the actuator models"), std::string::npos) << error;
  options = TruckOptions();
  options.gate_chi2 = -1.0;
  EXPECT_EQ(TruckEkf::Create(options, SimulatedTruckBody(), &error), nullptr);
  EXPECT_NE(error.find("gate_chi2"), std::string::npos) << error;
  options = TruckOptions();
  options.model.speed_noise_m_per_sqrt_s = std::nan("");
  EXPECT_EQ(TruckEkf::Create(options, SimulatedTruckBody(), &error), nullptr);
  // Parameters to estimate only where the model has them.
  UnicycleEkf::Options unicycle;
  unicycle.estimate_model_params = true;
  EXPECT_EQ(UnicycleEkf::Create(unicycle, SimulatedTruckBody(), &error), nullptr);
  EXPECT_NE(error.find("no parameters"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
