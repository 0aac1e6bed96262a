// Offline gap filling as one Ceres problem over the whole capture
// (--mode=batch), written once for every state model (state_model.h:
// TruckModel, UnicycleModel, ConstantVelocity3dModel, ConstantAcceleration3dModel). The math is in
// docs/formulation_batch.md.
//
// One state per frame (every frame of the capture, no decimation) on the
// model's StateManifold; factors, all existing ones:
//   - the model's process factor between consecutive frames
//     (ProcessFactor<Model>: white-noise acceleration on the model's manifold
//     for the unicycle and constant_velocity_3d models, white-noise jerk for
//     constant_acceleration_3d, the truck's command-driven pose random walk), its whitening scaled per tangent
//     component by an intensity estimated from the seen frames (below);
//   - a marker observation for every seen marker (MarkerObservationFactor<Model>)
//     with a robust loss (Huber or Cauchy, scale in metres);
//   - a weak prior on the first state of each chunk (MarginalizationPrior's
//     Initial form, at the initialisation) so that a chunk without markers
//     stays well posed.
// The layout (one kMarkerDim block per marker) starts at the calibration the
// tracking job made or the body definition it was given, and is refined with
// refine_layout, as the window refines it: the markers of every frame, a distance factor per marker
// pair at the calibrated distance (distance_stddev_m) and the layout gauge that
// holds the body frame to the calibration (marker_distance_factor.h). With one
// chunk it is refined in every solve; with several, in each pass but the last,
// after which it is set to the mean of the chunks' layouts (each marker weighted
// by its seen samples per chunk) and held in the last pass, so that every chunk
// of the output uses the same layout and the seams do not show (several chunks
// and noise_passes = 0: held at the calibration). A 3D layout that cannot hold
// the gauge (collinear markers) is held at the calibration. The truck's
// actuator model is held at its fit.
//
// Process intensity: a first solve with the model's configured noise; then,
// over the steps between two frames where every marker is seen (if there are
// none, where at least kMinMarkersForFit are), the mean of e_i^2 / C_ii per
// tangent component i (e the unwhitened process residual at the solution, C
// the model's ProcessCovariance over the step) gives a scale s_i; the
// covariance becomes D C D with D = diag(sqrt(s_i)) (S' = S D^-1). The marker
// noise is re-estimated from the same frames (the residual sum of squares over
// its degrees of freedom, observations less kPoseTangentSize per frame; with a
// layout refined over several chunks, each chunk's residuals under the layout
// that chunk was solved with). The
// moments of smoothed residuals are biased low (E[e e^T] = C - Cov(e | data):
// with dense, accurate markers most of a step's process noise is explained
// away), so with intensity_by_likelihood the scale is then multiplied by the
// factor lambda that maximises the likelihood of the seen markers: a Kalman
// filter over the model linearised at the solution (the prediction-error
// decomposition; exact for the linearised model, no solve per lambda), on the
// frames of the first likelihood_s of the capture (or ten spans spread over
// it), searched over lambda in [1e-2, 1e4] (log10 lambda in [-2, 4]; lambda = 1 where
// the seen markers do not depend on it). With intensity_bandwidth_s > 0 (the
// default) each step then gets its own level, from the same filter passes:
// the level of the grid (refined by a parabola) that maximises the seen
// markers' likelihood terms of the frames near it, weighted by a Gaussian
// kernel in time (a local likelihood), one level through each stretch of
// frames with nothing seen (the level at its middle). Then the
// problem is solved again (noise_passes times). Nothing is tuned to a capture.
//
// Initialisation: the model's pose fit (FitPose) of every frame where at least
// kMinMarkersForFit markers are seen, interpolated on the manifold
// (x_a [+] alpha (x_b [-] x_a)) through the frames without one; held before the
// first and after the last fit.
//
// Long captures: overlapping chunks of chunk_s with overlap_s; each chunk is
// its own problem (bounded memory: the solver holds one chunk, each chunk's
// initialisation is made from the pose fits of its own frames, the passes
// before the last gather the re-estimation's statistics frame by frame, and the
// last pass hands each chunk's estimates to the caller's sink; no state per
// frame of the capture is kept), and a frame in an overlap takes the estimate
// of the chunk whose boundary is farther from it (the cut at the overlap's
// midpoint), so each output frame is at least overlap_s / 2 from a
// chunk end. The intensity is estimated once over the whole capture (first
// pass over every chunk) so that every chunk uses the same prior.
//
// Output: one Estimate per frame as the other modes give (pose, velocity,
// every marker with its source: seen markers measured and unchanged, the
// others predicted from the state) and the pose's covariance given every
// marker of its chunk (compute_covariance: the Rauch-Tung-Striebel pass over
// the model linearised at the chunk's solution, the marginals of the solve's
// block-tridiagonal Gauss-Newton system).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/estimate.h"
#include "mocap/core/recording.h"
#include "mocap/estimation/window_smoother.h"  // RobustLossType
#include "mocap/model/constant_acceleration_3d_model.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/rigid_body.h"
#include "mocap/model/state_model.h"
#include "mocap/model/truck_model.h"
#include "mocap/model/unicycle_model.h"

namespace mocap {

// The options every model's batch shares.
struct BatchOptions {
  // Chunk length and the overlap of consecutive chunks, s (overlap < chunk).
  double chunk_s = 30.0;
  double overlap_s = 2.0;
  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Robust loss on the marker observations; its scale is a marker error, m.
  RobustLossType loss_type = RobustLossType::kHuber;
  double loss_scale_m = 0.005;
  // A seen marker whose residual after the solve exceeds this is reported as
  // rejected (markers_rejected) and its position as predicted, m.
  double outlier_gate_m = 0.02;
  // Re-estimations of the process intensity from the seen frames (0: the
  // model's configured noise as it is).
  int noise_passes = 1;
  // With each re-estimation also estimate the marker noise from the residuals
  // of the seen markers (else marker_noise_stddev_m throughout).
  bool estimate_marker_noise = true;
  // With each re-estimation, scale the moment estimate of the intensity by the
  // factor that maximises the likelihood of the seen markers (the prediction-
  // error decomposition of the model linearised at the solution; see the file
  // comment). False: the moment estimate as it is, which the smoothed
  // residuals bias low.
  bool intensity_by_likelihood = true;
  // The frames that likelihood is taken over: the whole capture up to this
  // length, s; a longer capture gives ten spans of a tenth of it, evenly spread
  // (independent of the chunks, so that a chunked run uses the same prior).
  double likelihood_s = 30.0;
  // With intensity_by_likelihood: 0 gives one level for the capture (the
  // factor above); > 0 gives each step its own level, the one that maximises
  // the likelihood of the seen markers near it, each frame's terms weighted
  // by a Gaussian kernel of this standard deviation in time, s (a local
  // likelihood; docs/formulation_batch.md), and every step through a stretch
  // of frames with nothing seen the level at its middle. A step whose kernel
  // weights of seen frames sum below 1e-3 (no seen frame within about 3.7
  // standard deviations), and every step outside the likelihood's spans of a
  // long capture, keeps the one level. 0.5 s was set
  // before any capture was run with it: wide enough for many seen frames at
  // the rates of optical systems, narrow next to the gaps it bridges.
  double intensity_bandwidth_s = 0.5;
  // Refine the layout (see above); else it is held at the calibration. Off by
  // default: a calibration from the capture being smoothed has used its frames
  // already, and refining it again from them made the fill worse on the shared
  // captures (docs/formulation_batch.md); the tracking job turns it on for a
  // layout from a body definition or another capture.
  bool refine_layout = false;
  // The calibrated inter-marker distances' uncertainty and the gauge's, m.
  double distance_stddev_m = 0.0005;
  double layout_gauge_stddev_m = 1e-5;
  // Levenberg-Marquardt iterations per solve.
  int max_iterations = 50;
  // Prior of each chunk's first state around its initialisation: the model's
  // InitialStddev of these, times first_state_stddev_scale (weak: the markers
  // decide).
  InitialUncertainty init;
  double first_state_stddev_scale = 100.0;
  // Each estimate's pose_covariance: the Rauch-Tung-Striebel smoother of the
  // model linearised at each chunk's solution, with the noise of its solve
  // (the passes' intensity and marker noise, taken as known), given the
  // layout (held or refined: its own error is not in it). The robust loss is
  // not in it either: markers past outlier_gate_m are left out, the rest
  // count in full. About one filter pass per chunk.
  bool compute_covariance = true;

  bool IsValid(std::string* error) const;
};

template <class Model>
using BatchSmootherOptions =
    ModelEstimatorOptions<BatchOptions, Model, &DefaultConstructedOptions<BatchOptions>>;

// What a batch run did.
struct BatchSummary {
  int frames = 0;
  int chunks = 0;
  int solves = 0;
  int iterations = 0;           // over every solve
  double solve_ms = 0.0;        // over every solve
  // The per-component scale of the process covariance (tangent order), from
  // the seen frames; all ones when not estimated.
  Eigen::VectorXd process_noise_scale;
  int noise_steps = 0;          // the steps it was estimated from
  // The factor the likelihood put on the moment estimate (1 when not used),
  // and the frames its likelihood was taken over.
  double likelihood_factor = 1.0;
  int likelihood_frames = 0;
  double marker_noise_m = 0.0;  // the marker noise of the last solve, m
  bool converged = true;        // every solve ended with a usable solution
  bool layout_refined = false;  // the output's layout was refined (see refine_layout)
  // The largest move of a marker of the layout from the calibration, m, and
  // the layout of the output (body frame; planar: the calibration's height).
  double layout_change_m = 0.0;
  std::vector<Eigen::Vector3d> layout_body_m;
  // With local levels (intensity_bandwidth_s > 0): the range of the steps'
  // factors on the moment estimate (both likelihood_factor without).
  double local_factor_min = 1.0;
  double local_factor_max = 1.0;
  // Chunks whose covariance failed (their estimates carry none), and the
  // time spent on the covariance (linearisation and smoother), ms.
  int covariance_failures = 0;
  double covariance_ms = 0.0;
};

// Called before each chunk's solve: pass (1 .. noise_passes + 1), chunk (1 .. chunks).
using BatchProgress = std::function<void(int pass, int passes, int chunk, int chunks)>;

// Receives a batch run's estimates one frame at a time, in frame order, as the
// last pass solves each chunk: a caller that writes them out as they come holds
// a chunk's states and not the capture's estimates.
using BatchEstimateSink = std::function<void(Estimate&& estimate)>;

template <class Model>
class BatchSmoother {
 public:
  using Options = BatchSmootherOptions<Model>;
  static constexpr int kStateSize = Model::kStateSize;
  static constexpr int kTangentSize = Model::kTangentSize;
  static constexpr int kMarkerDim = Model::kMarkerDim;
  static constexpr int kParamSize = Model::kParamSize;
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using TangentVector = Eigen::Matrix<double, kTangentSize, 1>;

  // Checks the options and the body (at least kMinMarkersForFit markers);
  // nullptr with *error.
  static std::unique_ptr<BatchSmoother> Create(const Options& options, const RigidBody& body,
                                               std::string* error);

  // One estimate per frame of body_recording (the body's markers in its label
  // order; controls for the truck). False with *error for a recording whose
  // markers do not match the body, with no frame a pose can be fitted on, or
  // whose times do not increase.
  bool Smooth(const Recording& body_recording, std::vector<Estimate>* estimates, std::string* error,
              const BatchProgress& progress = nullptr);
  // The same estimates, each handed to sink once it is final (every frame once,
  // in order). On failure (false) the sink may have had the frames of the
  // chunks solved before it; the caller discards them.
  bool Smooth(const Recording& body_recording, const BatchEstimateSink& sink, std::string* error,
              const BatchProgress& progress = nullptr);

  const BatchSummary& summary() const { return summary_; }
  // The initialisation of frames [first, end) of body_recording (i: frame
  // first + i) that every chunk's solve starts from (see above), so that each
  // frame's value does not depend on the chunk; empty where no frame has a fit.
  std::vector<StateVector> Initialization(const Recording& body_recording, int first, int end) const;

 private:
  BatchSmoother(const Options& options, const RigidBody& body);
  struct Chunk {
    int first = 0;  // frames [first, end)
    int end = 0;
  };
  std::vector<Chunk> MakeChunks(const Recording& recording) const;
  // Solves frames [chunk.first, chunk.end) from states (initialisation in,
  // solution out; states[i] is frame chunk.first + i), the layout refined
  // (layout_m_ in and out) or held.
  bool SolveChunk(const Recording& recording, const Chunk& chunk, bool refine_layout,
                  std::vector<StateVector>* states);
  // The pose fit of frame f for the initialisation (enough markers seen, the
  // fit within outlier_gate_m); false where there is none.
  bool FitInitialPose(const Recording& recording, int f, StateVector* x) const;
  // The frames with such a fit, ascending.
  std::vector<int> FittedFrames(const Recording& recording) const;
  // The initialisation of the chunk's frames (states[i]: frame chunk.first +
  // i): the fits of the frames `fitted` (ascending, every frame with a fit),
  // interpolated on the manifold between them, held before the first and
  // after the last.
  std::vector<StateVector> InitialStates(const Recording& recording, const std::vector<int>& fitted,
                                         const Chunk& chunk) const;
  // What the re-estimation of the noise needs from a pass's solution,
  // gathered frame by frame in frame order (AddToNoiseStatistics), so that no
  // pass keeps a state per frame: the moment sums over the seen steps and
  // frames, and the solution on the likelihood's spans.
  struct NoiseStatistics;
  NoiseStatistics StartNoiseStatistics(const Recording& recording) const;
  void AddToNoiseStatistics(const Recording& recording, int f, const StateVector& x,
                            NoiseStatistics* statistics) const;
  void EstimateNoiseScale(const Recording& recording, const NoiseStatistics& statistics);
  // intensity_bandwidth_s > 0: step_scale_ from the local likelihood of the
  // seen markers, from each frame's terms of the filter pass at each level of
  // the grid (terms[span][level][frame]; levels log10_levels, relative to
  // noise_scale_; the capture's one level global_log10_level) over the
  // linearised spans.
  struct Linearized;
  void EstimateLocalLevels(const Recording& recording, const std::vector<Chunk>& spans,
                           const std::vector<Linearized>& linearized,
                           const std::vector<std::vector<std::vector<double>>>& terms,
                           const std::vector<double>& log10_levels, double global_log10_level);
  // The factor on the process covariance of the step into frame f (1 without
  // local levels).
  double StepScale(int f) const { return step_scale_.empty() ? 1.0 : step_scale_[f]; }
  // The spans of frames of likelihood_s (above).
  std::vector<Chunk> LikelihoodSpans(const Recording& recording) const;
  // The model linearised at `states` (states[i]: frame frames.first + i) over
  // frames [frames.first, frames.end): per step its transition and the process
  // covariance at noise_scale_ and StepScale, per seen marker (residual within
  // outlier_gate_m) its residual and Jacobian.
  Linearized Linearize(const Recording& recording, const std::vector<StateVector>& states,
                       const Chunk& frames) const;
  using TangentMatrix = Eigen::Matrix<double, kTangentSize, kTangentSize>;
  // The Kalman filter over `linearized` (the first frame's state diffuse: the
  // chunk prior's spread) with the process covariance times lambda: the
  // log-likelihood of its seen markers (-infinity where an innovation's
  // covariance is not positive definite). With `filtered` and `predicted`,
  // per frame its filtered covariance and (frames after the first; entry 0
  // unused) the predicted one.
  // With `frame_log_likelihood`, per frame the terms of its seen markers.
  static double FilterPass(const Linearized& linearized, double lambda,
                           std::vector<TangentMatrix>* filtered = nullptr,
                           std::vector<TangentMatrix>* predicted = nullptr,
                           std::vector<double>* frame_log_likelihood = nullptr);
  // The covariance of each frame's state error given every seen marker of
  // the frames (a Rauch-Tung-Striebel pass back over FilterPass): the
  // Gauss-Newton posterior of the solve linearised at its solution. False
  // where the filter fails.
  static bool SmoothedCovariances(const Linearized& linearized, std::vector<TangentMatrix>* covariances);
  // The estimate of frame `frame` at state x, with the pose block of the
  // state's covariance where `covariance` is given.
  Estimate MakeEstimate(const Recording& recording, int frame, const StateVector& x,
                        const TangentMatrix* covariance = nullptr) const;

  Options options_;
  RigidBody body_;
  std::vector<Eigen::Matrix<double, kMarkerDim, 1>> layout_m_;
  Eigen::Matrix<double, kParamSize, 1> params_;
  ControlHistory controls_;
  TangentVector noise_scale_ = TangentVector::Ones();
  // Per frame f, the local level of the step into f relative to noise_scale_
  // (intensity_bandwidth_s > 0); empty: 1 throughout.
  std::vector<double> step_scale_;
  // The marker noise in use (estimated within these bounds), m.
  static constexpr double kMinMarkerNoiseM = 1e-5;
  static constexpr double kMaxMarkerNoiseM = 0.05;
  double marker_noise_m_ = 0.001;
  BatchSummary summary_;
};

extern template class BatchSmoother<TruckModel>;
extern template class BatchSmoother<UnicycleModel>;
extern template class BatchSmoother<ConstantVelocity3dModel>;
extern template class BatchSmoother<ConstantAcceleration3dModel>;

struct EstimatorConfig;

// The batch for the model of `config` (the one switch on the model):
// config.batch with the shared marker noise, config's model options. False
// with *error (the truck model without controls, bad options, see Smooth).
bool SmoothBatch(const Recording& body_recording, const EstimatorConfig& config, const RigidBody& body,
                 std::vector<Estimate>* estimates, std::string* error,
                 const BatchProgress& progress = nullptr, BatchSummary* summary = nullptr);
// The same with the estimates handed to sink as they are made (see
// BatchSmoother::Smooth).
bool SmoothBatch(const Recording& body_recording, const EstimatorConfig& config, const RigidBody& body,
                 const BatchEstimateSink& sink, std::string* error, const BatchProgress& progress = nullptr,
                 BatchSummary* summary = nullptr);

}  // namespace mocap
