// The fixed-lag sliding-window smoother on a spatial rigid body (--mode=window
// --model=constant_velocity_3d): a factor graph over the states of the last
// window_ticks ticks, solved with Ceres at every tick. The formulation is in
// docs/formulation_3d.md.
//
// Parameter blocks per tick k: p_k [3] (position_world_m), q_k [4]
// (q_world_body, Eigen order x, y, z, w, ceres::EigenQuaternionManifold), v_k [3]
// (velocity_world_mps), w_k [3] (angular_velocity_body_radps). The body-frame
// layout is held fixed at the calibration by default; with refine_layout it is
// one persistent block l_i [3] per marker, refined online, anchored by the
// inter-marker distance factors and held in its frame by a 6-dof gauge
// (spatial_marker_distance_factor.h). Factors: spatial process factors between
// consecutive ticks (spatial_process_factor.h), marker observations with a
// robust loss (spatial_marker_observation_factor.h), and the prior of the
// states that left the window (spatial_marginalization_prior.h; the initial
// prior on the first; with refine_layout it also carries the layout).
//
// Real time as in the planar window: one state per tick warm-started from the
// prediction (re-anchored at the rigid fit when >= 3 markers reappear far from
// it), slide (marginalize the oldest), at most max_iterations
// Levenberg-Marquardt iterations within max_solve_ms; on failure or overrun the
// prediction is returned flagged kOverrun and counted. The covariance of the
// newest pose comes from an O(N) block elimination along the chain (6 x 6
// over position m and rotation error rad in the body frame, as Estimate).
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
#include "mocap/estimation/window_smoother.h"  // RobustLossType, WindowTickSummary
#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct WindowSmoother3dOptions {
  ConstantVelocity3dOptions model;

  // Window length in ticks (states kept in the problem).
  int window_ticks = 20;
  // Budget of a whole tick (sliding, solve and covariance), ms, and the
  // Levenberg-Marquardt iterations per tick.
  double max_solve_ms = 10.0;
  int max_iterations = 4;

  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Robust loss on the marker observations; its scale is a marker error in metres.
  RobustLossType loss_type = RobustLossType::kHuber;
  double loss_scale_m = 0.005;
  // A seen marker whose residual after the solve exceeds this is reported as
  // rejected (markers_rejected) and its position as predicted, m.
  double outlier_gate_m = 0.02;

  // Prior of the first state (initialised from the rigid fit, at rest).
  double init_position_stddev_m = 0.002;
  double init_rotation_stddev_rad = 0.02;
  double init_velocity_stddev_mps = 1.0;
  double init_angular_velocity_stddev_radps = 3.0;
  // When >= 3 markers are seen and their rigid fit is farther than this from
  // the prediction, the new state is warm-started at the fit, m.
  double reanchor_distance_m = 0.02;
  // No marker used for longer than this: status kLost, s.
  double lost_timeout_s = 5.0;

  // Online layout refinement: the layout as parameter blocks (see the header
  // comment and docs/formulation_3d.md). Off by default: on the simulated tests
  // a layout calibrated from thousands of frames gains nothing from it (see the
  // formulation for the measured numbers), while a layout calibrated from the
  // first frames only (LayoutBootstrapEstimator) does.
  bool refine_layout = false;
  // Standard deviation of the calibrated inter-marker distances, m.
  double distance_stddev_m = 0.0005;
  // Gauge of the layout (centroid and net rotation held to the calibration), m.
  double layout_gauge_stddev_m = 1e-5;

  // Ablations (all on in normal use).
  bool use_distance_factors = true;  // with refine_layout only
  bool use_prior = true;  // marginalization prior when a state leaves
  bool use_robust_loss = true;
  bool compute_covariance = true;

  bool IsValid(std::string* error) const;
};

class WindowSmoother3d : public Estimator {
 public:
  // Checks the options and that the body has >= 3 markers (not collinear with
  // refine_layout); nullptr with *error.
  static std::unique_ptr<WindowSmoother3d> Create(const WindowSmoother3dOptions& options,
                                                  const RigidBody& body, std::string* error);
  ~WindowSmoother3d() override;

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::string name() const override { return "window"; }

  const WindowTickSummary& last_summary() const { return last_summary_; }
  int total_overruns() const { return total_overruns_; }
  int num_states() const { return static_cast<int>(states_.size()); }
  bool initialized() const { return !states_.empty(); }
  SpatialState newest_state() const;
  // The layout in use (refined when refine_layout), marker i in the body frame, m.
  Eigen::Vector3d layout_body_m(int marker) const;
  // The same as a RigidBody (labels of the body given to Create).
  RigidBody layout() const;

  // Covariance of the newest pose (6 x 6, position m and body-frame rotation
  // rad) by ceres::Covariance over the whole window (slow; for the tests of the
  // O(N) elimination). False when Ceres fails.
  bool NewestPoseCovarianceByCeres(Eigen::Matrix<double, 6, 6>* covariance) const;

 private:
  struct State;
  WindowSmoother3d(const WindowSmoother3dOptions& options, const RigidBody& body);

  // The blocks every window system carries besides the states: the layout
  // blocks with refine_layout, else none.
  std::vector<double*> GlobalBlocks() const;
  void AddLayoutBlocks();
  void AddState(double time_s, const Frame* frame);
  void AddInitialPrior(State* state);
  void MarginalizeOldest();
  void RemoveOldest();
  // Covariance over the newest state's tangent space (p, q as Ceres's
  // quaternion tangent, v, w): 12 x 12.
  bool ComputeNewestTangentCovariance(Eigen::MatrixXd* covariance) const;
  Estimate MakeEstimate(const State& state, const SpatialState& x, const Frame* frame,
                        bool overrun);

  WindowSmoother3dOptions options_;
  RigidBody body_;
  std::unique_ptr<ceres::Problem> problem_;
  std::unique_ptr<ceres::Manifold> quaternion_manifold_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::deque<std::unique_ptr<State>> states_;
  ceres::ResidualBlockId prior_id_ = nullptr;
  // refine_layout: one block per marker (never reallocated), and the distance
  // and gauge factors on them.
  std::vector<Eigen::Vector3d> layout_m_;
  std::vector<ceres::ResidualBlockId> global_factor_ids_;

  double last_used_time_s_ = 0.0;
  int total_overruns_ = 0;
  WindowTickSummary last_summary_;
};

// The 6 x 6 pose covariance in the Estimate convention (position m, rotation
// error rad in the body frame) from one in Ceres's EigenQuaternionManifold
// tangent (position, delta with q = Exp(2 delta) q_hat): the rotation rows are
// mapped by 2 R^T.
Eigen::Matrix<double, 6, 6> PoseCovarianceFromQuaternionTangent(
    const Eigen::Matrix<double, 6, 6>& tangent_covariance, const Eigen::Quaterniond& q_world_body);

}  // namespace mocap
