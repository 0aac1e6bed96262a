// The paper's baseline: an extended Kalman filter on the planar pose of a rigid
// marker cluster (--mode=ekf).
//
// - State: truck (Px, Py, yaw) driven by the delayed commands through the linear
//   actuator models, or unicycle (x, y, yaw, v, w) with random-walk accelerations
//   (state indices: planar_kinematics.h). P is the body origin of the RigidBody.
// - Tick: as in the paper, only the NEWEST frame of each tick is used (decimation:
//   the capture runs at 100 Hz, the filter at the tick rate); the controls of every
//   frame are recorded. The prediction runs from the state time to that frame's
//   time in steps of at most max_prediction_step_s.
// - Observation: the world positions of the markers seen, predicted marker
//   z_i = R(yaw) b_i + P. Each is gated alone by its squared Mahalanobis distance
//   against gate_chi2 (2 dof); rejected markers are counted and not fused.
// - Missing (or rejected) markers, the paper's reconstruction: from each marker
//   used this tick, its known distance and direction (heading + fixed body angle),
//   averaged over the markers used (eqs. 21-22; with one marker used, eqs. 23-24);
//   with none used, from the predicted pose. Every marker is output, tagged.
// - Status: uninitialized until a frame with >= 2 markers seen (initialised by
//   FitPlanarPose); tracking when a marker was fused; predicted when none; lost
//   when none for longer than lost_timeout_s (the prediction continues; the next
//   frame with >= 2 markers re-initialises).
// - Speed: the tick allocates nothing on the heap for its matrices: the hot path
//   uses Eigen types bounded by the largest state (5; stack storage), and the
//   markers of a frame are fused one after the other (see UpdateWithFrame), which
//   equals the batch update over all of them.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/estimation/estimator.h"
#include "mocap/model/control_history.h"
#include "mocap/model/process_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct EkfOptions {
  PlanarModelOptions model;
  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Gate: squared Mahalanobis distance of one marker's innovation (2 dof);
  // 13.8 is the 0.999 quantile of chi-square(2).
  double gate_chi2 = 13.8;
  // After this many consecutive ticks in which >= 2 markers were seen and all
  // were rejected, the filter re-initialises from the markers (the model lost them).
  int reinit_after_rejected_ticks = 3;
  // No marker fused for longer than this: status lost.
  double lost_timeout_s = 5.0;
  // Longest single prediction step, s.
  double max_prediction_step_s = 0.1;
  // Use only the newest frame of each tick (the paper); false fuses them all in order.
  bool newest_frame_only = true;
  // Initial standard deviations (initialisation from the pose fit).
  double init_position_stddev_m = 0.003;
  double init_yaw_stddev_rad = 0.03;
  double init_speed_stddev_mps = 0.5;       // unicycle
  double init_yaw_rate_stddev_radps = 0.5;  // unicycle

  bool IsValid(std::string* error) const;
};

class EkfEstimator : public Estimator {
 public:
  // Fixed-capacity (stack) types of the hot path: at most the unicycle's 5 states.
  static constexpr int kMaxStateSize = kUnicycleStateSize;
  using StateVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxStateSize, 1>;
  using StateMatrix =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxStateSize, kMaxStateSize>;
  using MarkerJacobian = Eigen::Matrix<double, 2, Eigen::Dynamic, 0, 2, kMaxStateSize>;
  using GainMatrix = Eigen::Matrix<double, Eigen::Dynamic, 2, 0, kMaxStateSize, 2>;

  // Checks the options (and that a truck model has nonzero gains); nullptr with *error.
  static std::unique_ptr<EkfEstimator> Create(const EkfOptions& options, const RigidBody& body,
                                              std::string* error);

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::string name() const override { return "ekf"; }

  // Model pieces, public for the Jacobian tests. x is the state (3 or 5 entries).
  int state_size() const;
  // One prediction step of dt_s from time_s: next state, F = d next / d x and the
  // process noise Q of the step. Truck: the commands in effect at time_s minus the delays.
  void PredictStep(const Eigen::VectorXd& x, double time_s, double dt_s, Eigen::VectorXd* next,
                   Eigen::MatrixXd* F, Eigen::MatrixXd* Q) const;
  // The same on the fixed-capacity types (no heap allocation; x has state_size() entries).
  void PredictStep(const double* x, double time_s, double dt_s, StateVector* next, StateMatrix* F,
                   StateMatrix* Q) const;
  // Predicted world position (x, y) of `marker` and its Jacobian (2 x state).
  void ObserveMarker(const Eigen::VectorXd& x, int marker, Eigen::Vector2d* z,
                     Eigen::MatrixXd* H) const;
  void ObserveMarker(const double* x, int marker, Eigen::Vector2d* z, MarkerJacobian* H) const;
  void AddControls(double time_s, const Controls& controls) { controls_.Add(time_s, controls); }

  const Eigen::VectorXd& state() const { return x_; }
  const Eigen::MatrixXd& covariance() const { return P_; }
  bool initialized() const { return initialized_; }
  int total_markers_rejected() const { return total_rejected_; }

 private:
  EkfEstimator(const EkfOptions& options, const RigidBody& body);
  void Initialize(const Frame& frame, const PlanarPose& pose);
  void PredictTo(double time_s);
  // Fuses the frame's gated markers; fills used[i] and returns how many were rejected.
  int UpdateWithFrame(const Frame& frame, std::vector<bool>* used, int* seen);
  // Marks the markers seen in `frame` as used (after an initialisation from it).
  void MarkSeenAsUsed(const Frame& frame);
  Estimate MakeEstimate(double time_s, const Frame* frame, const std::vector<bool>& used) const;

  EkfOptions options_;
  RigidBody body_;
  ControlHistory controls_;
  bool initialized_ = false;
  // Sized once (state_size()); the tick assigns them without reallocating.
  Eigen::VectorXd x_;
  Eigen::MatrixXd P_;
  // Per-tick work lists, reused (no allocation once grown).
  std::vector<bool> used_;
  std::vector<int> accepted_;
  double state_time_s_ = 0.0;
  double last_fused_time_s_ = 0.0;
  int consecutive_rejected_ticks_ = 0;
  int total_rejected_ = 0;
  bool lost_ = false;
};

}  // namespace mocap
