// The error-state extended Kalman filter (--mode=ekf), written once for every
// state model (mocap/model/state_model.h: TruckModel, the paper's baseline;
// UnicycleModel; ConstantVelocity3dModel, ConstantAcceleration3dModel).
//
// - State: the model's state x (kStateSize parameters) and the covariance P of
//   the error e in its tangent (x_true = x [+] e; kTangentSize). Planar models:
//   (x, y, yaw[, v, w]) of the body point; spatial: p, q_world_body, v, w with
//   the body-frame rotation error.
// - Prediction: the model's mean step in steps of at most
//   max_prediction_step_s, with F and Q from the model's own process residual
//   and covariance (tangent_linearization.h: the window's process factor and
//   this step are one definition). The truck's step uses the commands in effect
//   after the transport delays (recorded from every frame).
// - Frames: with newest_frame_only (the paper's decimation: the capture runs at
//   100 Hz, the planar filter at the tick rate) only the newest frame of each
//   tick is fused, else all in order.
// - Observation: the world positions of the seen markers, predicted
//   z_i = MarkerWorld(x, marker_body_i) with H_i its tangent Jacobian. Each is
//   gated alone by its squared Mahalanobis distance against gate_chi2
//   (kMarkerDim dof); the accepted ones are fused as one batch update (done as
//   one kMarkerDim-row Joseph update per marker with H and z taken at the prior
//   state, which equals the batch), the correction injected x = x [+] dx and P
//   transported by the reset Jacobian G.
// - Missing (or rejected) markers: with fill_from_used_markers, the paper's
//   reconstruction (eqs. 21-24): each from every marker used this tick plus the
//   layout offset between them, averaged; otherwise (and with none used) from
//   the pose. Every marker is output, tagged.
// - Status: uninitialized until a frame whose seen markers FitPose accepts
//   (planar: >= 2; spatial: >= 3 not on one line); tracking when a marker was
//   fused; predicted when none; lost after lost_timeout_s without (the
//   prediction continues, the next fitting frame re-initialises). After
//   reinit_after_rejected_ticks consecutive frames in which every seen marker
//   was rejected, the filter re-initialises from them.
// - Re-anchoring (reanchor; the spatial default): when some seen markers fail
//   the gate but their rigid fit has an RMS residual below reanchor_fit_rms_m,
//   the markers agree with each other but not with the state (the pose drifted
//   in a gap, typically about an unobserved axis): the pose is reset to the fit
//   (its covariance to the initial one) and all are fused. When every seen
//   marker was rejected for reinit_after_rejected_ticks frames and they do not
//   determine a pose (one marker; markers on one line), the pose is moved onto
//   them as far as they determine it (AlignPoseToSeenMarkers; one marker: the
//   position), the undetermined rotation kept with its variance.
// - Fixed lag (lag_ticks = L > 0): each tick returns the estimate of the tick
//   L ticks back from the fixed-lag Rauch-Tung-Striebel smoother over the
//   filter's steps since then (docs/formulation.md, "Lagged estimates"): each
//   step keeps its prior, posterior and tangent transition F; the pass runs
//   back from the newest posterior. A re-initialisation or a re-anchoring is
//   taken as the step's update (its posterior the fit), so the pass goes on
//   across it; only the first initialisation starts the chain.
// - Model parameters (estimate_model_params; the truck's actuator model
//   (h, m, k, n)): the error state is the model's tangent followed by the
//   parameter block, with the window's prior (Model::ParamsPriorStddev) and
//   random walk (Model::ParamsRandomWalk, variance rate q^2 per s): the
//   process step's transition of a parameter error is F_p = -B^-1 C
//   (tangent_linearization.h), the markers do not depend on the block, and
//   the update corrects it through its correlation with the pose. Off (the
//   paper's filter; and for models without parameters) the block stays at its
//   calibration with zero variance, and every number is the state-only
//   filter's up to rounding.
// - Speed: fixed-size matrices of the model's sizes (no heap allocation in the
//   tick once its work lists have grown).
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/estimation/dead_reckoning_level.h"
#include "mocap/estimation/estimator.h"
#include "mocap/estimation/lagged_ticks.h"
#include "mocap/estimation/model_options.h"
#include "mocap/model/constant_acceleration_3d_model.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/control_history.h"
#include "mocap/model/rigid_body.h"
#include "mocap/model/state_model.h"
#include "mocap/model/truck_model.h"
#include "mocap/model/unicycle_model.h"

namespace mocap {

// The options every model's EKF shares. The defaults are the planar models';
// DefaultEkfOptions<Model>() gives each model's.
struct EkfOptions {
  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Gate: squared Mahalanobis distance of one marker's innovation (kMarkerDim
  // dof); the 0.999 quantile of chi-square: 13.8 (2 dof), 16.27 (3 dof).
  double gate_chi2 = 13.8;
  // After this many consecutive frames in which every seen marker was
  // rejected, the filter re-initialises from them (the model lost them).
  int reinit_after_rejected_ticks = 3;
  // No marker fused for longer than this: status lost, s.
  double lost_timeout_s = 5.0;
  // Longest single prediction step, s.
  double max_prediction_step_s = 0.1;
  // Use only the newest frame of each tick (the paper); false fuses them all in order.
  bool newest_frame_only = true;
  // Fixed-lag output (--lag_ticks): the estimate of the tick lag_ticks back,
  // from the Rauch-Tung-Striebel pass (file comment); 0: the filter's. At most
  // kMaxLagTicks.
  int lag_ticks = 0;
  static constexpr int kMaxLagTicks = 1000;
  // Prior of a state initialised from a pose fit (at rest).
  InitialUncertainty init;
  // The paper's reconstruction of missing markers from the used ones (eqs. 21-24);
  // false: from the pose.
  bool fill_from_used_markers = true;
  // Re-anchoring on markers that agree with each other but not with the state
  // (see the file comment), and the RMS fit residual under which they agree, m.
  bool reanchor = false;
  double reanchor_fit_rms_m = 0.003;
  // The process noise's level fitted online on the filter's own dead
  // reckoning (dead_reckoning_level.h): every Q is multiplied by it. Off: the
  // model's Q as configured.
  DeadReckoningLevelOptions process_noise_level;
  // Estimate the model's parameter block (the truck's actuator model) as part
  // of the state, as the window does (file comment); needs a model with
  // parameters and the model's own switch on (TruckModelOptions::
  // actuator_prior.estimate). false: the paper's filter, the block fixed.
  bool estimate_model_params = false;

  bool IsValid(std::string* error) const;
};

// The defaults of a model's EKF: the planar ones above (the paper's filter) for
// the planar models; for spatial bodies the 3-dof gate, every frame fused in
// steps of at most 20 ms, a tighter initial pose and looser initial velocities,
// the missing markers from the pose, and re-anchoring.
template <class Model>
EkfOptions DefaultEkfOptions();
template <>
EkfOptions DefaultEkfOptions<TruckModel>();
template <>
EkfOptions DefaultEkfOptions<UnicycleModel>();
template <>
EkfOptions DefaultEkfOptions<ConstantVelocity3dModel>();
template <>
EkfOptions DefaultEkfOptions<ConstantAcceleration3dModel>();  // the same as constant_velocity_3d's

template <class Model>
using EkfEstimatorOptions = ModelEstimatorOptions<EkfOptions, Model, &DefaultEkfOptions<Model>>;

template <class Model>
class EkfEstimator : public Estimator {
 public:
  using Options = EkfEstimatorOptions<Model>;
  static constexpr int kStateSize = Model::kStateSize;
  static constexpr int kTangentSize = Model::kTangentSize;
  static constexpr int kMarkerDim = Model::kMarkerDim;
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using TangentVector = Eigen::Matrix<double, kTangentSize, 1>;
  using TangentMatrix = Eigen::Matrix<double, kTangentSize, kTangentSize>;
  using MarkerVector = Eigen::Matrix<double, kMarkerDim, 1>;
  using MarkerJacobian = Eigen::Matrix<double, kMarkerDim, kTangentSize>;
  // The error state: the model's tangent, then its parameter block (file
  // comment; its variance is 0 unless estimate_model_params).
  static constexpr int kParamSize = Model::kParamSize;
  static constexpr int kErrorSize = kTangentSize + kParamSize;
  using ParamVector = Eigen::Matrix<double, (kParamSize > 0 ? kParamSize : 1), 1>;
  using ErrorVector = Eigen::Matrix<double, kErrorSize, 1>;
  using ErrorMatrix = Eigen::Matrix<double, kErrorSize, kErrorSize>;

  // Checks the options and the body (enough markers for the model's pose fit,
  // no coincident ones, a truck actuator model that is not all zeros;
  // estimate_model_params only for a model with parameters); nullptr with
  // *error.
  static std::unique_ptr<EkfEstimator> Create(const Options& options, const RigidBody& body,
                                              std::string* error);

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::vector<Estimate> Flush() override;
  std::string name() const override { return "ekf"; }

  // Model pieces, public for the tests. One prediction step of dt_s from x at
  // time_s (the truck: the commands in effect at time_s minus the delays): the
  // next state, its tangent transition F and process noise Q.
  void PredictStep(const StateVector& x, double time_s, double dt_s, StateVector* next,
                   TangentMatrix* F, TangentMatrix* Q) const;
  // Predicted world position of `marker` (kMarkerDim) and its tangent Jacobian.
  void ObserveMarker(const StateVector& x, int marker, MarkerVector* z, MarkerJacobian* H) const;
  void AddControls(double time_s, const Controls& controls) { controls_.Add(time_s, controls); }

  const StateVector& state() const { return x_; }
  // The model state's covariance (its tangent), and the whole error state's
  // (with the parameter block).
  TangentMatrix covariance() const {
    return P_.template topLeftCorner<kTangentSize, kTangentSize>();
  }
  const ErrorMatrix& error_covariance() const { return P_; }
  // The model's parameters (meaningful for models with parameters).
  const ParamVector& params() const { return params_; }
  bool estimates_model_params() const { return estimate_params_; }
  bool initialized() const { return initialized_; }
  int total_markers_rejected() const { return total_rejected_; }
  int total_reanchors() const { return total_reanchors_; }
  // The factor on Q (1 unless process_noise_level.enabled).
  double process_noise_level() const { return level_.level(); }

 private:
  EkfEstimator(const Options& options, const RigidBody& body);
  // PredictStep on the whole error state: F = [F_x F_p; 0 I],
  // Q = diag(Q_x, q^2 dt) (file comment; F_p and q zero unless the
  // parameters are estimated).
  void PredictErrorStep(const StateVector& x, const ParamVector& params, double time_s,
                        double dt_s, StateVector* next, ErrorMatrix* F, ErrorMatrix* Q) const;
  // From the rigid fit of the frame's seen markers; false when FitPose refuses them.
  bool TryInitialize(const Frame& frame);
  // Some markers failed the gate: the pose to their rigid fit when it fits
  // better than reanchor_fit_rms_m; false otherwise.
  bool TryReanchor(const Frame& frame);
  // Every seen marker rejected and they determine no pose: the pose moved onto
  // them (see the file comment); false when they do not fit their layout.
  bool TryReanchorFewMarkers(const Frame& frame);
  void PredictTo(double time_s);
  // Fuses the frame's gated markers; fills used_, *seen; returns the rejected count.
  int UpdateWithFrame(const Frame& frame, int* seen);
  // The Joseph updates of the markers accepted_ of frame on the first kN
  // entries of the error state (kErrorSize: the parameters estimated;
  // kTangentSize: not), all linearised at x_; accumulates the correction *dx.
  template <int kN>
  void FuseAccepted(const Frame& frame, Eigen::Matrix<double, kN, kN>* P,
                    Eigen::Matrix<double, kN, 1>* dx);
  void MarkSeenAsUsed(const Frame& frame);
  // Resets the pose block of P to the initial variances (correlations dropped).
  void ResetPoseCovariance();
  // Resets the model state's block of P to the initial variances, its
  // correlations dropped; the parameters' variance kept.
  void ResetStateCovariance();
  Eigen::Vector3d MarkerWorld(const StateVector& x, int marker) const;
  // The estimate at time_s of state x and parameters params with covariance P
  // (its motion and the truck's inputs at state_time_s), the markers `used`
  // from frame as measured, the others filled (fill_from_used_markers) or
  // from the pose.
  Estimate MakeEstimate(double time_s, const Frame* frame, const StateVector& x,
                        const ParamVector& params, const ErrorMatrix& P, double state_time_s,
                        const std::vector<bool>& used) const;

  // The fixed-lag smoother's record of one filter step (a prediction to
  // time_s and the update there, if any).
  struct Step {
    int64_t id = 0;
    StateVector x_prior, x_posterior;
    ParamVector params_prior, params_posterior;
    ErrorMatrix P_prior, P_posterior;
    ErrorMatrix F;         // from the previous step's posterior to this prior
    bool chained = false;  // false: the first initialisation (nothing before it)
    double state_time_s = 0.0;
  };
  // A tick whose estimate is owed at the lag: the filter's estimate then,
  // and, once initialised, its last step with the frame and markers used.
  struct LaggedTick {
    Estimate newest;
    int64_t step_id = -1;
    bool has_frame = false;
    Frame frame;
    std::vector<bool> used;
  };
  void BeginStep(bool chained, const ErrorMatrix& F);
  void EndStep();
  Estimate MakeLaggedEstimate(const LaggedTick& tick) const;

  Options options_;
  RigidBody body_;
  ControlHistory controls_;
  ParamVector params_;
  bool estimate_params_ = false;  // estimate_model_params on a model with parameters
  ParamVector params_variance_rate_;  // q^2 of the parameters' random walk, per s
  bool initialized_ = false;
  StateVector x_;
  ErrorMatrix P_;
  DeadReckoningLevel<Model, kParamSize> level_;
  TangentVector initial_variance_;
  // Per-tick work lists, reused (no allocation once grown).
  std::vector<bool> used_;
  std::vector<int> accepted_;
  std::vector<int> seen_markers_;
  double state_time_s_ = 0.0;
  double last_fused_time_s_ = 0.0;
  int consecutive_rejected_ticks_ = 0;
  int total_rejected_ = 0;
  int total_reanchors_ = 0;
  bool lost_ = false;
  // The fixed-lag smoother (lag_ticks > 0): the filter's steps back to the
  // oldest owed tick's, and the owed ticks.
  std::deque<Step> steps_;
  int64_t next_step_id_ = 0;
  LaggedTicks<LaggedTick> lagged_;
};

using TruckEkf = EkfEstimator<TruckModel>;
using UnicycleEkf = EkfEstimator<UnicycleModel>;
using SpatialEkf = EkfEstimator<ConstantVelocity3dModel>;

extern template class EkfEstimator<TruckModel>;
extern template class EkfEstimator<UnicycleModel>;
extern template class EkfEstimator<ConstantVelocity3dModel>;
extern template class EkfEstimator<ConstantAcceleration3dModel>;

}  // namespace mocap
