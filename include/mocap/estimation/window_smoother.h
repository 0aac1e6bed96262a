// The fixed-lag sliding-window smoother (--mode=window): a factor graph over the
// states of the last window_ticks ticks, solved with Ceres at every tick.
// The formulation (states, factors, gauge, marginalization, covariance, real-time
// policy) is written down with its math in docs/formulation.md.
//
// Parameter blocks: one planar state per tick (truck: x_m, y_m, yaw_rad;
// unicycle: + v_mps, w_radps), the body-frame layout (one 2-vector per marker,
// refined online) and, for the truck, the actuator model (h, m, k, n) refined
// online. Factors: process (planar_process_factors.h), marker observations with
// a robust loss (marker_observation_factor.h), inter-marker distances and the
// layout gauge (marker_distance_factor.h), the actuator prior, and the
// marginalization prior of the states that left the window
// (marginalization_prior.h).
//
// Real time: each tick adds one state (warm-started from the prediction), slides
// the window (marginalizing the oldest state) and runs at most max_iterations
// Levenberg-Marquardt iterations within max_solve_ms. When the solve fails or the
// tick overruns its budget, the estimate is the prediction, flagged kOverrun, and
// counted. The covariance of the newest pose comes from an O(N) block
// elimination of the window's Gauss-Newton system (no ceres::Covariance), built
// from the Jacobians Ceres already evaluated at the solution (every factor keeps
// a copy of its last linearisation), as is the marginalization of the next tick.
#pragma once

#include <deque>
#include <memory>
#include <string>
#include <vector>

#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <Eigen/Core>

#include "mocap/estimation/estimator.h"
#include "mocap/model/control_history.h"
#include "mocap/model/process_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

enum class RobustLossType { kHuber, kCauchy };
const char* ToString(RobustLossType type);
bool ParseRobustLossType(const std::string& text, RobustLossType* type, std::string* error);

struct WindowSmootherOptions {
  PlanarModelOptions model;

  // Window length in ticks (states kept in the problem).
  int window_ticks = 100;
  // Budget of a whole tick (sliding, solve and covariance), ms, and the
  // Levenberg-Marquardt iterations per tick (the solver is interruptible only
  // between iterations, so both bound a tick).
  double max_solve_ms = 5.0;
  int max_iterations = 4;
  // A solve also ends after an iteration whose step (2-norm over all the
  // window's parameters, in their units: m, rad, layout m, actuator units) is
  // at most this. From the warm start the iterations converge quadratically:
  // the next step is about 0.1..0.5 x the square of this one (about 1e-5 for a
  // step of 0.01), far below the marker noise, so further linear solves only
  // confirm the convergence. 0: Ceres' own tolerances only.
  double converged_step_norm = 0.01;

  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Robust loss on the marker observations; its scale is a marker error in metres.
  RobustLossType loss_type = RobustLossType::kHuber;
  double loss_scale_m = 0.005;
  // A seen marker whose residual after the solve exceeds this is reported as
  // rejected (markers_rejected) and its position as predicted, m.
  double outlier_gate_m = 0.02;

  // Standard deviation of the known inter-marker distances (calibration), m.
  double distance_stddev_m = 0.0005;
  // Gauge of the layout (centroid and rotation held to the calibrated layout), m.
  double layout_gauge_stddev_m = 1e-5;

  // Truck: the actuator model (h, m, k, n) is a parameter block refined online,
  // with a prior at the fitted model of these standard deviations (units of
  // h: m/s per command unit; m: m/s; k: rad/s per unit; n: rad/s).
  bool estimate_actuator = true;
  double throttle_gain_stddev = 0.002;
  double throttle_offset_stddev_mps = 0.1;
  double steering_gain_stddev = 0.002;
  double steering_offset_stddev_radps = 0.1;

  // Prior of the first state (initialised from a pose fit).
  double init_position_stddev_m = 0.003;
  double init_yaw_stddev_rad = 0.03;
  double init_speed_stddev_mps = 0.5;       // unicycle
  double init_yaw_rate_stddev_radps = 0.5;  // unicycle
  // When >= 2 markers reappear and their pose fit is farther than this from the
  // prediction, the new state is warm-started at the fit instead, m.
  double reanchor_distance_m = 0.05;
  // No marker used for longer than this: status kLost, s.
  double lost_timeout_s = 5.0;

  // Ablations (all on in normal use).
  bool use_distance_factors = true;
  bool use_prior = true;          // marginalization prior when a state leaves
  bool use_robust_loss = true;

  bool compute_covariance = true;

  bool IsValid(std::string* error) const;
};

// The solver outcome of one tick.
struct WindowTickSummary {
  int window_states = 0;
  int iterations = 0;
  double solve_ms = 0.0;   // Ceres Solve only
  double tick_ms = 0.0;    // the whole tick (as Estimate::solve_us)
  // Parts of the solve (Ceres' own timers) and of the tick, ms.
  double preprocessor_ms = 0.0;
  double linear_solver_ms = 0.0;
  double evaluation_ms = 0.0;  // residuals and Jacobians
  double covariance_ms = 0.0;
  bool solved = false;     // a solve ran and its solution is used
  bool overrun = false;    // budget exceeded or solve failed: the prediction was returned
  int overruns_so_far = 0;
  bool covariance_ok = false;
  double initial_cost = 0.0;
  double final_cost = 0.0;
};

class WindowSmoother : public Estimator {
 public:
  // Checks the options (and that a truck model has an actuator model, not all
  // four of h, m, k, n zero); nullptr with *error.
  static std::unique_ptr<WindowSmoother> Create(const WindowSmootherOptions& options,
                                                const RigidBody& body, std::string* error);
  ~WindowSmoother() override;

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::string name() const override { return "window"; }

  const WindowTickSummary& last_summary() const { return last_summary_; }
  int total_overruns() const { return total_overruns_; }
  int num_states() const { return static_cast<int>(states_.size()); }
  bool initialized() const { return !states_.empty(); }
  // The refined layout, marker i in the body frame (x, y), m.
  Eigen::Vector2d layout_body_m(int marker) const;
  // The refined actuator model (truck).
  TruckActuatorModel actuator() const;
  // The newest state (3 or 5 entries).
  Eigen::VectorXd newest_state() const;

  // Covariance of the newest state by ceres::Covariance over the whole window
  // (slow; for tests of the O(N) elimination). False when Ceres fails.
  bool NewestCovarianceByCeres(Eigen::MatrixXd* covariance) const;

 private:
  struct State;
  struct Linearization;  // the global blocks' layout and the reused work matrices
  WindowSmoother(const WindowSmootherOptions& options, const RigidBody& body);

  int state_size() const;
  void AddState(double time_s, const Frame* frame);
  void PredictFrom(const State& from, double time_s, double* next) const;
  void MarginalizeOldest();
  void RemoveOldest();
  void AddInitialPrior(State* state);
  bool ComputeNewestCovariance(Eigen::MatrixXd* covariance) const;
  template <int N>  // the state size
  bool NewestCovarianceOfSize(Eigen::MatrixXd* covariance) const;
  Estimate MakeEstimate(const State& state, const double* pose, const Frame* frame,
                        bool overrun);
  std::vector<double*> GlobalBlocks() const;

  WindowSmootherOptions options_;
  RigidBody body_;
  ControlHistory controls_;

  std::unique_ptr<ceres::Problem> problem_;
  std::unique_ptr<ceres::Manifold> state_manifold_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::deque<std::unique_ptr<State>> states_;
  std::vector<Eigen::Vector2d> layout_m_;  // parameter blocks, never reallocated
  Eigen::Vector4d actuator_;               // parameter block (truck)
  ceres::ResidualBlockId prior_id_ = nullptr;  // the current prior (initial or marginalization)
  std::vector<ceres::ResidualBlockId> global_factor_ids_;  // distance, gauge, actuator prior

  // Reused buffers of the linearisation (marginalization and covariance).
  std::unique_ptr<Linearization> linearization_;

  double last_used_time_s_ = 0.0;
  int total_overruns_ = 0;
  WindowTickSummary last_summary_;
};

}  // namespace mocap
