// The fixed-lag sliding-window smoother (--mode=window), written once for every
// state model (mocap/model/state_model.h: TruckModel, UnicycleModel,
// ConstantVelocity3dModel, ConstantAcceleration3dModel): a factor graph over the states of the last
// window_ticks ticks, solved with Ceres at every tick. The formulation (states,
// factors, gauge, marginalization, covariance, real-time policy) is written down
// with its math in docs/formulation.md (planar) and docs/formulation_3d.md.
//
// Parameter blocks: one state per tick (the model's kStateSize parameters on
// its StateManifold), the body-frame layout (one kMarkerDim block per marker;
// refined online with refine_layout, else held constant at the calibration)
// and the model's persistent parameters (the truck's actuator model h, m, k, n,
// refined online with a prior at the fitted values). Factors: the model's
// process factor between consecutive states (process_factor.h), marker
// observations with a robust loss (marker_observation_factor.h), inter-marker
// distances and the layout gauge (marker_distance_factor.h), the parameter prior, and the
// marginalization prior of the states that left the window
// (marginalization_prior.h).
//
// Real time: each tick adds one state (warm-started from the prediction, or at
// the pose fit when the markers reappear far from it), slides the window
// (marginalizing the oldest state) and runs at most max_iterations
// Levenberg-Marquardt iterations within max_solve_ms, ending early once a step
// is below converged_step_norm. When the solve fails or the tick overruns its
// budget, the estimate is the prediction, flagged kOverrun, and counted. The
// covariance of the newest state comes from an O(N) block elimination of the
// window's Gauss-Newton system (no ceres::Covariance), built from the Jacobians
// Ceres already evaluated at the solution (every factor keeps a copy of its
// last linearisation), as is the marginalization of the next tick.
#pragma once

#include <algorithm>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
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

enum class RobustLossType { kHuber, kCauchy };
const char* ToString(RobustLossType type);
bool ParseRobustLossType(const std::string& text, RobustLossType* type, std::string* error);

// How a tick solves the window (--window_solve; docs/formulation.md,
// "Incremental window"). kFull: every state of the window is in the Ceres
// problem and re-solved at every tick. kIncremental (the default): only the
// newest WindowOptions::ActiveTicks() ticks are; the older states of the window are held outside
// the problem as the linear summary (the marginalization prior) of the
// active part, with their observations kept, and put back for a full
// re-solve only when it pays.
enum class WindowSolve { kFull, kIncremental };
const char* ToString(WindowSolve solve);
bool ParseWindowSolve(const std::string& text, WindowSolve* solve, std::string* error);

// The options every model's window shares. The defaults are the planar
// models'; WindowSmootherOptions of a spatial model (ConstantVelocity3dModel,
// ConstantAcceleration3dModel) starts from the spatial defaults
// (DefaultWindowOptions).
struct WindowOptions {
  // Window length in ticks (the states of this many ticks are kept, in the
  // problem or, with kIncremental, partly stored outside it). 20, measured
  // (RESULTS.md, "Window length"): at lags 0 and 10 windows of 20, 50 and 100
  // ticks tie on every paper case, and 20 costs a quarter of 100 per tick in
  // the full window; a lag of L needs at least L + 1.
  int window_ticks = 20;
  // Fixed-lag output (--lag_ticks): each tick returns the estimate of the
  // state lag_ticks ticks back, smoothed with the newer ticks (pose, its
  // covariance from the window's system, markers filled from it); 0 = the
  // newest state. At most window_ticks - 1 (estimator.h: the first lag_ticks
  // ticks return pending estimates, Flush the last ones).
  int lag_ticks = 0;
  // Full or incremental solving (WindowSolve above). With kIncremental the
  // problem holds the newest ActiveTicks() ticks (active_ticks, grown to
  // lag_ticks + 1 to hold the lagged state, at most window_ticks); the
  // window's older ticks (window_ticks - ActiveTicks() of them) are stored
  // with their observations and the prior each had when it left, and the
  // whole window is put back into the problem and solved (a full re-solve)
  // when
  //   - a marker is admitted that no active state observed (it reappears
  //     after an occlusion longer than the active part);
  //   - the gate's revisit takes a marker out (a fault found late: the stored
  //     states may hold it too; the revisit then judges them as well);
  //   - the oldest active state moved from the point where its prior was
  //     linearized by more than resolve_step_m (position step plus the
  //     body's radius times the rotation step): the summary's linearization
  //     error;
  //   - the newest state is not settled: the largest predicted standard
  //     deviation of a marker from its covariance (the square root of the
  //     trace of H P H^T) exceeds resolve_uncertainty_ratio times
  //     marker_noise_stddev_m (markers hidden, or too few seen to pin the
  //     pose down). The older states then still move with every tick, and
  //     only re-linearizing them finds where (the whole window is solved at
  //     every such tick, as the full window does, and kept whole until the
  //     spread is below half that).
  // A re-solve keeps the whole window in the problem for the next ticks
  // until its solve converges (at most resolve_max_ticks ticks: max_iterations
  // per tick may not reach the minimum after a long occlusion); the tick after
  // marginalizes the window back down to the active part, at that solution,
  // shrink_ticks_per_tick ticks per tick (the marginalizations spread over
  // ticks, so that a tick stays within its budget).
  // The default is measured (docs/RESULTS.md, "Incremental window"): the
  // incremental window ties the full one on every accuracy table and costs a
  // window of active_ticks where the pose is settled.
  WindowSolve window_solve = WindowSolve::kIncremental;
  int active_ticks = 10;
  double resolve_step_m = 0.01;
  double resolve_uncertainty_ratio = 3.0;
  int resolve_max_ticks = 5;
  int shrink_ticks_per_tick = 10;
  // The frames of a tick the window uses (--frames). true (newest, the
  // default): one state per tick at its newest frame, the others dropped (the
  // paper's decimation). false (all): one state per frame captured since the
  // last tick, joined by the process factors, solved once per tick (states at
  // capture rate, solved at the tick rate; docs/formulation.md, "Every
  // frame"); window_ticks and lag_ticks still count ticks. The default is
  // measured (RESULTS.md, "Every frame"): every frame lowers the error where
  // markers are seen by a few percent and with one marker hidden by a quarter,
  // but costs about ten times per tick, and a window short enough for that
  // cost loses on long total occlusions.
  bool newest_frame_only = true;
  // Budget of a whole tick (sliding, solve and covariance), ms, and the
  // Levenberg-Marquardt iterations per tick (the solver is interruptible only
  // between iterations, so both bound a tick).
  double max_solve_ms = 5.0;
  int max_iterations = 4;
  // A solve also ends after an iteration whose step (2-norm over all the
  // window's parameters in their tangent units: m, rad, m/s, layout m,
  // actuator units) is at most this. From the warm start the iterations
  // converge quadratically: the next step is about 0.1..0.5 x the square of
  // this one (about 1e-5 for a step of 0.01), far below the marker noise, so
  // further linear solves only confirm the convergence. 0: Ceres' own
  // tolerances only.
  double converged_step_norm = 0.01;
  // A solve also ends after an iteration whose actual cost decrease is at
  // least this fraction of the decrease predicted by its linearisation (Ceres'
  // relative_decrease): the cost was quadratic over the step, so the step
  // reached the minimum up to the small curvature it measured. Unitless, so it
  // also serves states whose steps mix units (the spatial velocities, whose
  // per-tick corrections exceed converged_step_norm while the poses barely
  // move). 0: off (the planar default: its steps are in few units, and with
  // LM's damping the ratio stays near 1 also on steps cut short along weakly
  // determined directions, measured on the planar distance ablation); 0.99
  // for spatial bodies (DefaultWindowOptions; WindowSmoother3dTest
  // .EarlyStopMatchesAFullyConvergedSolve checks it through a two-marker gap).
  double converged_relative_decrease = 0.0;

  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Robust loss on the marker observations; its scale is a marker error in metres.
  RobustLossType loss_type = RobustLossType::kHuber;
  double loss_scale_m = 0.005;
  // A seen marker whose residual after the solve exceeds this is reported as
  // rejected (markers_rejected) and its position as predicted, m.
  double outlier_gate_m = 0.02;

  // The chi-square gate, consistent with the EKF's (ekf.h; docs/formulation.md,
  // "Gate"): before a new state's observations enter the problem, each seen
  // marker's innovation against the prediction from the newest solved state
  // is gated by its squared Mahalanobis distance against the predicted marker
  // covariance plus the marker noise, H (F P F^T + Q) H^T + sigma^2 I
  // (kMarkerDim dof, the same value as the EKF's gate_chi2: its 0.999
  // quantile, 13.8 for 2 dof, 16.27 for 3 dof). A gated marker is kept out of
  // the problem, counted in markers_rejected and output as predicted. Like
  // the EKF, all seen markers are admitted when they agree with each other but
  // not with the prediction (the rigid fit of them all has an RMS residual
  // below gate_agree_fit_rms_m, or the state was warm-started at their fit,
  // reanchor_distance_m), and when every seen marker was gated for
  // gate_readmit_after_ticks consecutive ticks (the model lost them).
  // What a smoother adds (gate_revisit): at every tick, before the new state,
  // the gated markers of the window's states are tested again at the current
  // solution and admitted when they now pass, and admitted ones that now fail
  // are taken out (a marker admitted early, judged again with the later
  // states), both against the newest state's covariance.
  bool use_gate = true;
  double gate_chi2 = 13.8;
  double gate_agree_fit_rms_m = 0.003;
  int gate_readmit_after_ticks = 3;
  bool gate_revisit = true;

  // The layout as parameter blocks refined online, anchored by the
  // inter-marker distance factors and held in its frame by the gauge; false
  // holds it at the calibration.
  bool refine_layout = true;
  // Standard deviation of the known inter-marker distances (calibration), m.
  double distance_stddev_m = 0.0005;
  // Gauge of the layout (centroid and rotation held to the calibrated layout), m.
  double layout_gauge_stddev_m = 1e-5;
  // Random walk of the refined layout's markers (each axis), m/sqrt(s): when
  // a state leaves the window the marginalization prior's covariance of the
  // layout grows by this^2 * dt (MarginalizeOldest; docs/formulation.md,
  // "Random walk of the persistent blocks"), so that its information stays
  // bounded over a long run. 0: none (it then grows without bound). The
  // default, stated: a drift of 1 mm in about 3 hours (the body is rigid; the
  // walk only bounds the information). The model's own blocks have theirs in
  // the model options (the truck's ActuatorPriorOptions).
  double layout_random_walk_m_per_sqrt_s = 1e-5;
  // The process noise's level fitted online on the window's own dead
  // reckoning from its newest states (dead_reckoning_level.h): each new
  // process factor's covariance, and the model parameters' random walk, are
  // multiplied by the level of its tick. Off: the model's as configured.
  DeadReckoningLevelOptions process_noise_level;

  // Prior of the first state (initialised from a pose fit, at rest).
  InitialUncertainty init;
  // When enough markers reappear and their pose fit is farther than this from
  // the prediction, the new state is warm-started at the fit instead, m.
  double reanchor_distance_m = 0.05;
  // No marker used for longer than this: status kLost, s.
  double lost_timeout_s = 5.0;

  // Ablations (all on in normal use).
  bool use_distance_factors = true;  // with refine_layout
  bool use_prior = true;             // marginalization prior when a state leaves
  bool use_robust_loss = true;
  bool compute_covariance = true;

  bool IsValid(std::string* error) const;
  // The ticks the incremental window keeps in the problem (see window_solve).
  int ActiveTicks() const {
    return std::min(std::max(active_ticks, lag_ticks + 1), window_ticks);
  }
};

// The defaults of a model's window: the planar ones above for the planar
// models; for spatial bodies a 10 ms budget, a tighter
// initial position and rotation, looser initial velocities, re-anchoring at
// 2 cm, the relative-decrease stop (converged_relative_decrease 0.99) and the
// layout held at its calibration (a layout calibrated from
// thousands of frames gains nothing from refinement; docs/formulation_3d.md).
template <class Model>
WindowOptions DefaultWindowOptions();
template <>
WindowOptions DefaultWindowOptions<TruckModel>();
template <>
WindowOptions DefaultWindowOptions<UnicycleModel>();
template <>
WindowOptions DefaultWindowOptions<ConstantVelocity3dModel>();
template <>
WindowOptions DefaultWindowOptions<ConstantAcceleration3dModel>();  // constant_velocity_3d's

template <class Model>
using WindowSmootherOptions =
    ModelEstimatorOptions<WindowOptions, Model, &DefaultWindowOptions<Model>>;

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
  // Incremental window: this tick re-solved the whole window, and the states
  // held outside the problem after the tick.
  bool full_resolve = false;
  int stored_states = 0;
};

// What every model's window reports besides its estimates (for benchmarks,
// summaries and tests that do not care about the model).
class WindowEstimator : public Estimator {
 public:
  virtual const WindowTickSummary& last_summary() const = 0;
  virtual int total_overruns() const = 0;
  virtual int num_states() const = 0;
  virtual bool initialized() const = 0;
  // Incremental window: the ticks that solved the whole window so far (0
  // with WindowSolve::kFull).
  virtual int total_full_resolves() const = 0;
  // The layout in use (refined with refine_layout), as a RigidBody.
  virtual RigidBody layout() const = 0;
};

template <class Model>
class WindowSmoother : public WindowEstimator {
 public:
  using Options = WindowSmootherOptions<Model>;
  static constexpr int kStateSize = Model::kStateSize;
  static constexpr int kTangentSize = Model::kTangentSize;
  static constexpr int kMarkerDim = Model::kMarkerDim;
  static constexpr int kParamSize = Model::kParamSize;
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using TangentMatrix = Eigen::Matrix<double, kTangentSize, kTangentSize>;
  using MarkerVector = Eigen::Matrix<double, kMarkerDim, 1>;
  using ParamVector = Eigen::Matrix<double, kParamSize, 1>;

  // Checks the options and the body (enough markers, no coincident ones, a
  // non-collinear layout to refine in 3D, a truck actuator model that is not
  // all zeros); nullptr with *error.
  static std::unique_ptr<WindowSmoother> Create(const Options& options, const RigidBody& body,
                                                std::string* error);
  ~WindowSmoother() override;

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::vector<Estimate> Flush() override;
  std::string name() const override { return "window"; }
  std::string SolveDescription() const override;

  const WindowTickSummary& last_summary() const override { return last_summary_; }
  int total_overruns() const override { return total_overruns_; }
  // The states in the Ceres problem (with kIncremental, the active part,
  // more while the whole window is solved or shrinks back).
  int num_states() const override { return static_cast<int>(states_.size()); }
  int total_full_resolves() const override { return total_full_resolves_; }
  bool initialized() const override { return !states_.empty(); }
  // The newest state (the model's parameters).
  StateVector newest_state() const;
  // The layout in use (refined with refine_layout), marker i in the body frame, m.
  MarkerVector layout_body_m(int marker) const;
  // The same as a RigidBody (labels of the body given to Create; planar layouts
  // keep the calibrated heights).
  RigidBody layout() const override;
  // The model's persistent parameters (the truck's h, m, k, n).
  ParamVector params() const { return params_; }
  // The factor on the process noise (1 unless process_noise_level.enabled).
  double process_noise_level() const { return level_.level(); }
  // The chi-square gate's counts over the run: markers gated when their
  // state was added, gated ones admitted again later (gate_revisit), admitted
  // ones taken out later (gate_revisit), and ticks whose gated markers were
  // all admitted because they agree with each other (or the model lost them).
  int total_markers_gated() const { return total_gated_; }
  int total_markers_readmitted() const { return total_readmitted_; }
  int total_markers_dropped() const { return total_dropped_; }
  int total_gate_reanchors() const { return total_gate_reanchors_; }

  // Covariance of the state of the tick ticks_back ticks before the newest (0: the newest)
  // in the model's tangent by ceres::Covariance over the whole window (slow;
  // for tests of the O(N) elimination). False when Ceres fails or the window
  // holds no such state.
  bool StateCovarianceByCeres(int ticks_back, TangentMatrix* covariance) const;
  // The information of the persistent blocks held by the marginalization
  // prior (the prior's J^T J over the globals, after the random walk of the
  // last marginalization): the refined layout's markers in label order, then
  // the model's parameters; empty before the first marginalization. For the
  // tests that the random walk bounds it.
  const Eigen::MatrixXd& prior_global_information() const { return prior_global_information_; }

 private:
  struct State;
  struct EntryPrior;     // the prior a state had as the oldest of the problem
  struct Linearization;  // the global blocks' layout and the reused work matrices
  // A tick whose estimate is still owed at the lag: the estimate made at that
  // tick (the newest then; final for a tick without a state) and the time of
  // its state.
  struct LaggedTick {
    Estimate newest;
    bool has_state = false;
    double state_time_s = 0.0;
  };
  WindowSmoother(const Options& options, const RigidBody& body);

  void AddLayoutAndParamBlocks();
  void AddState(double time_s, const Frame* frame);
  void AddInitialPrior(State* state);
  // The gate of a new state (WindowOptions::use_gate): the seen markers of
  // `frame` to admit (the others are state->gated_markers), from the
  // prediction state->x off `previous`; `reanchored`: the state was
  // warm-started at the markers' fit. Propagates gate_covariance_ to it.
  std::vector<int> GateMarkers(const State& previous, State* state, const Frame& frame,
                               bool fitted, double fit_rms_m, bool reanchored);
  // Adds the observation factor of marker i of the state's frame.
  void AddObservation(State* state, int marker);
  // The process factor between consecutive states (its input and step stored
  // in `from`, so that a stored state can be put back).
  void AddProcessFactor(State* from, State* to);
  // The same from the input and step stored in `from`.
  void AttachProcessFactor(State* from, State* to);
  // The prior of the oldest state in the problem from its stored entry prior.
  void AddEntryPrior(State* state);
  // kIncremental: the stored states put back into the problem in front of the
  // active part, with their factors and the oldest one's entry prior.
  void ReattachStored();
  // kIncremental: the oldest active state's step from its prior's
  // linearization point, m (resolve_step_m).
  double SummaryStepM() const;
  // kIncremental: the largest predicted standard deviation of a marker of the
  // newest state from gate_covariance_ (resolve_uncertainty_ratio), m.
  double NewestMarkerStddevM() const;
  // gate_revisit: the window's gated markers tested again at the current
  // solution (admitted when they pass), the admitted ones too (taken out when
  // they fail). True when the problem changed.
  bool RevisitGate();
  void MarginalizeOldest();
  void RemoveOldest();
  // The random walk of the persistent blocks over dt_s (layout_random_walk_m_per_sqrt_s,
  // the model's ParamsRandomWalk) applied to the kept system [next state, globals].
  void AddGlobalRandomWalk(double dt_s, double process_level, Eigen::MatrixXd* information,
                           Eigen::VectorXd* gradient) const;
  // The index in states_ of the state of the tick ticks_back ticks before the
  // newest (the newest frame of that tick); -1 when the window holds none.
  int TickStateIndex(int ticks_back) const;
  // The marginal covariance of states_[index] from the window's system.
  bool ComputeStateCovariance(int index, TangentMatrix* covariance) const;
  // The estimate of states_[index] at x (its solution, or the prediction on an
  // overrun): pose, markers (seen ones within the outlier gate as measured,
  // the others from the pose), status, covariance (compute_covariance).
  // summary (may be null) gets the covariance's time and outcome.
  Estimate MakeEstimate(int index, const double* x, bool overrun, bool with_covariance,
                        WindowTickSummary* summary);
  // The estimate of a queued tick at the current solution.
  Estimate MakeLaggedEstimate(const LaggedTick& tick, bool overrun, WindowTickSummary* summary);
  // Marker i in the world for state x: the model's map, planar heights from the body.
  Eigen::Vector3d MarkerWorld(const double* x, int marker) const;

  Options options_;
  RigidBody body_;
  ControlHistory controls_;

  std::unique_ptr<ceres::Problem> problem_;
  std::unique_ptr<ceres::Manifold> state_manifold_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::deque<std::unique_ptr<State>> states_;
  // kIncremental: the window's states older than the active part (oldest
  // first), out of the problem, and the ticks they end.
  std::deque<std::unique_ptr<State>> stored_;
  int stored_ticks_ = 0;
  bool resolve_next_tick_ = false;   // the summary's step exceeded resolve_step_m
  bool resolve_this_tick_ = false;   // set while the new states are added
  bool keep_whole_ = false;          // a re-solve still converging: the window stays whole
  int whole_ticks_ = 0;              // consecutive ticks of that re-solve
  int total_full_resolves_ = 0;
  std::vector<double> last_observed_time_s_;  // per marker, -inf before the first
  double body_radius_m_ = 0.0;                // of the calibrated layout
  std::vector<MarkerVector> layout_m_;  // parameter blocks, never reallocated
  ParamVector params_;  // parameter block (kParamSize > 0)
  DeadReckoningLevel<Model> level_;  // the process noise's level (process_noise_level)
  ceres::ResidualBlockId prior_id_ = nullptr;  // the current prior (initial or marginalization)
  bool prior_unevaluated_ = false;  // prior_id_ made since the last usable solve
  std::vector<ceres::ResidualBlockId> global_factor_ids_;  // distance, gauge, parameter prior
  Eigen::MatrixXd prior_global_information_;  // see prior_global_information()

  // Reused buffers of the linearisation (marginalization and covariance).
  std::unique_ptr<Linearization> linearization_;

  LaggedTicks<LaggedTick> lagged_;  // with lag_ticks > 0
  int ticks_in_window_ = 0;         // states that end a tick (State::ends_tick)
  double last_used_time_s_ = 0.0;
  int total_overruns_ = 0;
  WindowTickSummary last_summary_;
  // The gate: the covariance of the newest state (the solved one, or its
  // prediction while a tick adds several states) and that state's time.
  TangentMatrix gate_covariance_ = TangentMatrix::Zero();
  bool gate_covariance_valid_ = false;
  double gate_covariance_time_s_ = 0.0;
  int consecutive_all_gated_ticks_ = 0;
  int total_gated_ = 0;
  int total_readmitted_ = 0;
  int total_dropped_ = 0;
  int total_gate_reanchors_ = 0;
};

using TruckWindowSmoother = WindowSmoother<TruckModel>;
using UnicycleWindowSmoother = WindowSmoother<UnicycleModel>;
using SpatialWindowSmoother = WindowSmoother<ConstantVelocity3dModel>;

extern template class WindowSmoother<TruckModel>;
extern template class WindowSmoother<UnicycleModel>;
extern template class WindowSmoother<ConstantVelocity3dModel>;
extern template class WindowSmoother<ConstantAcceleration3dModel>;

}  // namespace mocap
