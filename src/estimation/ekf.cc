#include "mocap/estimation/ekf.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/core/math.h"
#include "mocap/model/tangent_linearization.h"
#include "model_checks.h"

namespace mocap {
namespace {

// Prediction steps shorter than this are skipped (times are sums of floats).
constexpr double kMinStepS = 1e-9;

bool AnyTrue(const std::vector<bool>& flags) {
  return std::find(flags.begin(), flags.end(), true) != flags.end();
}

}  // namespace

template <>
EkfOptions DefaultEkfOptions<TruckModel>() {
  return EkfOptions();
}
template <>
EkfOptions DefaultEkfOptions<UnicycleModel>() {
  return EkfOptions();
}
template <>
EkfOptions DefaultEkfOptions<ConstantVelocity3dModel>() {
  EkfOptions options;
  options.gate_chi2 = 16.27;
  options.max_prediction_step_s = 0.02;
  options.newest_frame_only = false;
  options.init = ConstantVelocity3dModel::DefaultInitialUncertainty();
  options.fill_from_used_markers = false;
  options.reanchor = true;
  return options;
}

template <>
EkfOptions DefaultEkfOptions<ConstantAcceleration3dModel>() {
  return DefaultEkfOptions<ConstantVelocity3dModel>();
}

bool EkfOptions::IsValid(std::string* error) const {
  const bool positive = CheckAllPositive(
      {
          {"marker_noise_stddev_m", marker_noise_stddev_m},
          {"gate_chi2", gate_chi2},
          {"reanchor_fit_rms_m", reanchor_fit_rms_m},
          {"lost_timeout_s", lost_timeout_s},
          {"max_prediction_step_s", max_prediction_step_s},
      },
      "ekf: ", error);
  if (!positive || !init.IsValid(error)) return false;
  if (!process_noise_level.IsValid(error)) return false;
  if (lag_ticks < 0 || lag_ticks > kMaxLagTicks) {
    *error = "ekf: lag_ticks must be in [0, " + std::to_string(kMaxLagTicks) + "], got " +
             std::to_string(lag_ticks);
    return false;
  }
  if (reinit_after_rejected_ticks < 1) {
    *error = "ekf: reinit_after_rejected_ticks must be >= 1, got " +
             std::to_string(reinit_after_rejected_ticks);
    return false;
  }
  return true;
}

template <class Model>
std::unique_ptr<EkfEstimator<Model>> EkfEstimator<Model>::Create(const Options& options,
                                                                 const RigidBody& body,
                                                                 std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (!CheckBodyAndModel<Model>("ekf", body, options.model, error)) return nullptr;
  if (options.estimate_model_params && Model::kParamSize == 0) {
    *error = std::string("ekf: estimate_model_params: the ") + Model::kName +
             " model has no parameters to estimate (the truck's actuator model has)";
    return nullptr;
  }
  if constexpr (Model::kParamSize > 0) {
    if (options.estimate_model_params && !Model::EstimateParams(options.model)) {
      *error = std::string("ekf: estimate_model_params with the ") + Model::kName +
               " model's own switch off (actuator_prior.estimate): turn one on, or both off";
      return nullptr;
    }
  }
  return std::unique_ptr<EkfEstimator>(new EkfEstimator(options, body));
}

template <class Model>
EkfEstimator<Model>::EkfEstimator(const Options& options, const RigidBody& body)
    : options_(options), body_(body), level_(options.process_noise_level),
      lagged_(options.lag_ticks) {
  params_.setZero();
  params_variance_rate_.setZero();
  x_.setZero();
  P_.setZero();
  P_.template topLeftCorner<kTangentSize, kTangentSize>().setIdentity();
  if constexpr (kParamSize > 0) {
    Model::InitialParams(options_.model, params_.data());
    estimate_params_ = options_.estimate_model_params && Model::EstimateParams(options_.model);
    if (estimate_params_) {
      P_.template bottomRightCorner<kParamSize, kParamSize>().diagonal() =
          Model::ParamsPriorStddev(options_.model).array().square();
      params_variance_rate_ = Model::ParamsRandomWalk(options_.model).array().square();
    }
  }
  initial_variance_ = Model::InitialStddev(options_.init).array().square();
}

template <class Model>
void EkfEstimator<Model>::PredictStep(const StateVector& x, double time_s, double dt_s,
                                      StateVector* next, TangentMatrix* F,
                                      TangentMatrix* Q) const {
  TangentLinearization<Model>::Step(x.data(), params_.data(),
                                    Model::InputAt(controls_, options_.model, time_s),
                                    options_.model, dt_s, next->data(), F, Q);
}

template <class Model>
void EkfEstimator<Model>::PredictErrorStep(const StateVector& x, const ParamVector& params,
                                           double time_s, double dt_s, StateVector* next,
                                           ErrorMatrix* F, ErrorMatrix* Q) const {
  using Linearization = TangentLinearization<Model>;
  TangentMatrix F_x, Q_x;
  typename Linearization::ParamJacobian F_p;
  Linearization::Step(x.data(), params.data(), Model::InputAt(controls_, options_.model, time_s),
                      options_.model, dt_s, next->data(), &F_x, &Q_x,
                      estimate_params_ ? &F_p : nullptr);
  F->setIdentity();
  F->template topLeftCorner<kTangentSize, kTangentSize>() = F_x;
  Q->setZero();
  Q->template topLeftCorner<kTangentSize, kTangentSize>() = Q_x;
  if constexpr (kParamSize > 0) {
    if (estimate_params_) {
      F->template topRightCorner<kTangentSize, kParamSize>() = F_p;
      Q->template bottomRightCorner<kParamSize, kParamSize>().diagonal() =
          params_variance_rate_ * dt_s;
    }
  }
}

template <class Model>
void EkfEstimator<Model>::ObserveMarker(const StateVector& x, int marker, MarkerVector* z,
                                        MarkerJacobian* H) const {
  const MarkerVector marker_body_m = body_.marker_body_m(marker).template head<kMarkerDim>();
  TangentLinearization<Model>::Marker(x.data(), marker_body_m.data(), z, H);
}

template <class Model>
Eigen::Vector3d EkfEstimator<Model>::MarkerWorld(const StateVector& x, int marker) const {
  const MarkerVector marker_body_m = body_.marker_body_m(marker).template head<kMarkerDim>();
  Eigen::Vector3d world = body_.marker_body_m(marker);  // planar: the height stays the body's
  Model::MarkerWorld(x.data(), marker_body_m.data(), world.data());
  return world;
}

template <class Model>
bool EkfEstimator<Model>::TryInitialize(const Frame& frame) {
  StateVector fitted;
  std::string error;
  if (!Model::FitPose(body_, frame, fitted.data(), nullptr, &error)) return false;
  // A re-initialisation is one step of the fixed-lag smoother as a
  // re-anchoring is: the prediction to the frame, then the fit in place of
  // the update (the smoother passes back across it; docs/formulation.md).
  if (initialized_ && options_.lag_ticks > 0) {
    if (frame.time_s > state_time_s_) {
      PredictTo(frame.time_s);
    } else {
      EndStep();
      BeginStep(true, ErrorMatrix::Identity());
    }
  }
  const bool first = !initialized_;
  x_ = fitted;
  ResetStateCovariance();
  state_time_s_ = frame.time_s;
  if (first) BeginStep(false, ErrorMatrix::Identity());
  last_fused_time_s_ = frame.time_s;
  initialized_ = true;
  lost_ = false;
  consecutive_rejected_ticks_ = 0;
  return true;
}

template <class Model>
void EkfEstimator<Model>::ResetPoseCovariance() {
  constexpr int kPose = Model::kPoseTangentSize;
  P_.template topRows<kPose>().setZero();
  P_.template leftCols<kPose>().setZero();
  P_.template topLeftCorner<kPose, kPose>().diagonal() = initial_variance_.template head<kPose>();
}

template <class Model>
void EkfEstimator<Model>::ResetStateCovariance() {
  P_.template topRows<kTangentSize>().setZero();
  P_.template leftCols<kTangentSize>().setZero();
  P_.template topLeftCorner<kTangentSize, kTangentSize>().diagonal() = initial_variance_;
}

template <class Model>
bool EkfEstimator<Model>::TryReanchor(const Frame& frame) {
  StateVector fitted;
  double rms_m = 0.0;
  std::string error;
  if (!Model::FitPose(body_, frame, fitted.data(), &rms_m, &error) ||
      !(rms_m < options_.reanchor_fit_rms_m)) {
    return false;
  }
  Model::SetPose(fitted.data(), x_.data());
  ResetPoseCovariance();
  ++total_reanchors_;
  return true;
}

template <class Model>
bool EkfEstimator<Model>::TryReanchorFewMarkers(const Frame& frame) {
  // The tangent's pose part: position (the first kMarkerDim entries, as are the
  // position's parameters), then the rotation.
  constexpr int kRotation = Model::kPoseTangentSize - kMarkerDim;
  constexpr int kRotationOffset = kMarkerDim;
  seen_markers_.clear();
  for (int i = 0; i < body_.num_markers(); ++i) {
    if (frame.marker_world_m[i] && frame.marker_world_m[i]->allFinite()) seen_markers_.push_back(i);
  }
  if (seen_markers_.empty()) return false;
  StateVector x = x_;
  KeptRotation<kRotation> kept;
  if (seen_markers_.size() >= 2) {
    double rms_m = 0.0;
    std::string error;
    if (!Model::AlignPoseToSeenMarkers(body_, frame, x.data(), &kept, &rms_m, &error) ||
        !(rms_m < options_.reanchor_fit_rms_m)) {
      return false;
    }
  } else {
    // One marker: the position only; the rotation stays the prediction's.
    const int i = seen_markers_[0];
    x.template head<kMarkerDim>() +=
        frame.marker_world_m[i]->template head<kMarkerDim>() - MarkerWorld(x_, i).template head<kMarkerDim>();
    kept.setIdentity(kRotation, kRotation);
  }
  // The rotation directions the markers leave undetermined keep their variance
  // (no less than the initial one); the others, the position and the
  // velocities (which led the prediction away from the markers) go back to the
  // initial uncertainty, all correlations dropped.
  using RotationMatrix = Eigen::Matrix<double, kRotation, kRotation>;
  const double init_rotation_variance = initial_variance_(kRotationOffset);
  const RotationMatrix predicted =
      P_.template block<kRotation, kRotation>(kRotationOffset, kRotationOffset);
  RotationMatrix rotation_covariance = init_rotation_variance * RotationMatrix::Identity();
  if (kept.cols() > 0) {
    const Eigen::MatrixXd kept_covariance = kept.transpose() * predicted * kept;
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(kept_covariance);
    const Eigen::MatrixXd floored =
        eigen.eigenvectors() *
        eigen.eigenvalues().cwiseMax(init_rotation_variance).asDiagonal() *
        eigen.eigenvectors().transpose();
    rotation_covariance += kept * (floored - init_rotation_variance *
                                                 Eigen::MatrixXd::Identity(kept.cols(), kept.cols())) *
                           kept.transpose();
  }
  x_ = x;
  ResetStateCovariance();
  P_.template block<kRotation, kRotation>(kRotationOffset, kRotationOffset) =
      0.5 * (rotation_covariance + rotation_covariance.transpose());
  ++total_reanchors_;
  return true;
}

template <class Model>
void EkfEstimator<Model>::PredictTo(double time_s) {
  StateVector next;
  ErrorMatrix F, Q;
  ErrorMatrix F_total = ErrorMatrix::Identity();
  const bool steps = time_s - state_time_s_ > kMinStepS;
  if (steps) EndStep();
  while (time_s - state_time_s_ > kMinStepS) {
    const double dt_s = std::min(options_.max_prediction_step_s, time_s - state_time_s_);
    if (options_.process_noise_level.enabled) {
      // The open-loop predictions carry their own parameters (those of their
      // start) where the filter estimates them.
      if constexpr (kParamSize > 0) {
        level_.Predict(state_time_s_, dt_s,
                       [this](const StateVector& x, const ParamVector& params, double t_s,
                              double step_s, StateVector* x_next, ErrorMatrix* F_step,
                              ErrorMatrix* Q_step) {
                         PredictErrorStep(x, params, t_s, step_s, x_next, F_step, Q_step);
                       });
      } else {
        level_.Predict(state_time_s_, dt_s,
                       [this](const StateVector& x, double t_s, double step_s, StateVector* x_next,
                              ErrorMatrix* F_step, ErrorMatrix* Q_step) {
                         PredictErrorStep(x, params_, t_s, step_s, x_next, F_step, Q_step);
                       });
      }
    }
    if (estimate_params_) {
      PredictErrorStep(x_, params_, state_time_s_, dt_s, &next, &F, &Q);
      P_ = F * P_ * F.transpose() + level_.level() * Q;
      F_total = F * F_total;
    } else {
      // The model state's block only (the parameters' is zero and stays so).
      constexpr int kT = kTangentSize;
      TangentMatrix F_x, Q_x;
      PredictStep(x_, state_time_s_, dt_s, &next, &F_x, &Q_x);
      P_.template topLeftCorner<kT, kT>() =
          (F_x * P_.template topLeftCorner<kT, kT>() * F_x.transpose() + level_.level() * Q_x)
              .eval();
      F_total.template topLeftCorner<kT, kT>() =
          (F_x * F_total.template topLeftCorner<kT, kT>()).eval();
    }
    x_ = next;
    state_time_s_ += dt_s;
  }
  P_ = 0.5 * (P_ + P_.transpose()).eval();
  if (steps) BeginStep(true, F_total);
  controls_.DropBefore(state_time_s_ - Model::ControlHorizonS(options_.model) -
                       options_.max_prediction_step_s);
}

template <class Model>
int EkfEstimator<Model>::UpdateWithFrame(const Frame& frame, int* seen) {
  const int num_markers = body_.num_markers();
  used_.assign(num_markers, false);
  *seen = 0;
  const double r = options_.marker_noise_stddev_m * options_.marker_noise_stddev_m;
  using InnovationMatrix = Eigen::Matrix<double, kMarkerDim, kMarkerDim>;
  const InnovationMatrix R = r * InnovationMatrix::Identity();
  accepted_.clear();
  int rejected = 0;
  MarkerVector z_pred;
  MarkerJacobian H;
  for (int i = 0; i < num_markers; ++i) {
    const std::optional<Eigen::Vector3d>& z = frame.marker_world_m[i];
    if (!z || !z->allFinite()) continue;
    ++*seen;
    ObserveMarker(x_, i, &z_pred, &H);
    const MarkerVector innovation = z->template head<kMarkerDim>() - z_pred;
    const InnovationMatrix S =
        H * P_.template topLeftCorner<kTangentSize, kTangentSize>() * H.transpose() + R;
    const double d2 = innovation.dot(S.ldlt().solve(innovation));
    if (!(d2 <= options_.gate_chi2)) {
      ++rejected;
      continue;
    }
    accepted_.push_back(i);
  }
  if (options_.reanchor && rejected > 0 && *seen >= Model::kMinMarkersForFit &&
      TryReanchor(frame)) {
    // The markers agree with each other: fuse them all at the re-anchored pose.
    rejected = 0;
    accepted_.clear();
    for (int i = 0; i < num_markers; ++i) {
      if (frame.marker_world_m[i] && frame.marker_world_m[i]->allFinite()) accepted_.push_back(i);
    }
  }
  if (accepted_.empty()) return rejected;
  // The batch update over all accepted markers (stacked H, block-diagonal R),
  // done as one kMarkerDim-row update per marker: with every H_i and predicted
  // z_i taken at the prior state x0 and the innovation of marker i corrected by
  // the updates before it (nu_i - H_i dx), the sequence equals the batch Kalman
  // update exactly (independent measurement blocks). Joseph form. On the
  // whole error state where the parameters are estimated, else on the model
  // state's block (the parameters' block is zero and stays so).
  ErrorVector dx = ErrorVector::Zero();
  constexpr int kT = kTangentSize;
  if (estimate_params_) {
    FuseAccepted<kErrorSize>(frame, &P_, &dx);
  } else {
    TangentMatrix P_x = P_.template topLeftCorner<kT, kT>();
    TangentVector dx_x = TangentVector::Zero();
    FuseAccepted<kT>(frame, &P_x, &dx_x);
    P_.template topLeftCorner<kT, kT>() = P_x;
    dx.template head<kT>() = dx_x;
  }
  // Inject the correction; the error is now about the corrected state (the
  // parameters' chart is Euclidean: G is the identity on them).
  const TangentVector dx_state = dx.template head<kT>();
  const TangentMatrix G_x = TangentLinearization<Model>::ResetJacobian(x_.data(), dx_state);
  StateVector corrected;
  Model::Plus(x_.data(), dx_state.data(), corrected.data());
  x_ = corrected;
  if (estimate_params_) {
    if constexpr (kParamSize > 0) params_ += dx.template tail<kParamSize>();
    ErrorMatrix G = ErrorMatrix::Identity();
    G.template topLeftCorner<kTangentSize, kTangentSize>() = G_x;
    const ErrorMatrix P = G * P_ * G.transpose();
    P_ = 0.5 * (P + P.transpose());
  } else {
    const TangentMatrix P =
        G_x * P_.template topLeftCorner<kTangentSize, kTangentSize>() * G_x.transpose();
    P_.template topLeftCorner<kTangentSize, kTangentSize>() = 0.5 * (P + P.transpose());
  }
  return rejected;
}

template <class Model>
template <int kN>
void EkfEstimator<Model>::FuseAccepted(const Frame& frame, Eigen::Matrix<double, kN, kN>* P,
                                       Eigen::Matrix<double, kN, 1>* dx) {
  using InnovationMatrix = Eigen::Matrix<double, kMarkerDim, kMarkerDim>;
  const double r = options_.marker_noise_stddev_m * options_.marker_noise_stddev_m;
  const InnovationMatrix R = r * InnovationMatrix::Identity();
  // The markers' Jacobian in the first kN entries of the error state is
  // [H 0]: they do not depend on the model's parameters.
  Eigen::Matrix<double, kMarkerDim, kN> H_error = Eigen::Matrix<double, kMarkerDim, kN>::Zero();
  MarkerVector z_pred;
  MarkerJacobian H;
  for (int i : accepted_) {
    ObserveMarker(x_, i, &z_pred, &H);
    H_error.template leftCols<kTangentSize>() = H;
    const MarkerVector innovation = frame.marker_world_m[i]->template head<kMarkerDim>() - z_pred -
                                    H * dx->template head<kTangentSize>();
    const Eigen::Matrix<double, kN, kMarkerDim> PHt =
        P->template leftCols<kTangentSize>() * H.transpose();
    const InnovationMatrix S = H * PHt.template topRows<kTangentSize>() + R;
    // K = P H^T S^-1, as (S^-1 (H P))^T with S and P symmetric.
    const Eigen::Matrix<double, kN, kMarkerDim> K = S.ldlt().solve(PHt.transpose()).transpose();
    *dx += K * innovation;
    using Square = Eigen::Matrix<double, kN, kN>;
    const Square I_KH = Square::Identity() - K * H_error;
    *P = (I_KH * *P * I_KH.transpose() + r * K * K.transpose()).eval();  // K R K^T, R = r I
    used_[i] = true;
  }
}

template <class Model>
void EkfEstimator<Model>::MarkSeenAsUsed(const Frame& frame) {
  used_.assign(body_.num_markers(), false);
  for (int i = 0; i < body_.num_markers(); ++i) used_[i] = frame.marker_world_m[i].has_value();
}

template <class Model>
Estimate EkfEstimator<Model>::MakeEstimate(double time_s, const Frame* frame, const StateVector& x,
                                           const ParamVector& params, const ErrorMatrix& P,
                                           double state_time_s,
                                           const std::vector<bool>& used) const {
  Estimate e;
  e.time_s = time_s;
  const int num_markers = body_.num_markers();
  e.marker_world_m.assign(num_markers,
                          Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  e.marker_source.assign(num_markers, MarkerSource::kPredicted);
  if (!initialized_) {
    for (int i = 0; i < num_markers && frame != nullptr; ++i) {
      if (frame->marker_world_m[i]) {
        e.marker_world_m[i] = *frame->marker_world_m[i];
        e.marker_source[i] = MarkerSource::kMeasured;
      }
    }
    return e;
  }
  Model::FillPose(x.data(), params.data(), Model::InputAt(controls_, options_.model, state_time_s),
                  &e.position_world_m, &e.yaw_rad, &e.q_world_body, &e.velocity_world_mps);
  constexpr int kPose = Model::kPoseTangentSize;
  e.pose_covariance = P.template topLeftCorner<kPose, kPose>();
  e.covariance_valid = true;
  if constexpr (kTangentSize > kPose) {
    // The whole state, for the two-filter smoother: the motion (the tangent
    // entries after the pose) is the state's trailing parameters.
    e.motion = x.template tail<kTangentSize - kPose>();
    e.state_covariance = P.template topLeftCorner<kTangentSize, kTangentSize>();
  }
  const bool any_used = frame != nullptr && AnyTrue(used);
  for (int j = 0; j < num_markers; ++j) {
    if (any_used && used[j]) {
      e.marker_world_m[j] = *frame->marker_world_m[j];
      e.marker_source[j] = MarkerSource::kMeasured;
      continue;
    }
    e.marker_world_m[j] = MarkerWorld(x, j);
    if (!options_.fill_from_used_markers || !any_used) continue;
    // The paper's reconstruction (eqs. 21-24): from every marker used this
    // tick, its layout offset to marker j in the world (distance and body
    // angle), averaged.
    MarkerVector sum = MarkerVector::Zero();
    int count = 0;
    for (int i = 0; i < num_markers; ++i) {
      if (!used[i]) continue;
      sum += frame->marker_world_m[i]->template head<kMarkerDim>() +
             (e.marker_world_m[j] - MarkerWorld(x, i)).template head<kMarkerDim>();
      ++count;
    }
    e.marker_world_m[j].template head<kMarkerDim>() = sum / count;
  }
  return e;
}

template <class Model>
void EkfEstimator<Model>::BeginStep(bool chained, const ErrorMatrix& F) {
  if (options_.lag_ticks == 0) return;
  Step step;
  step.id = next_step_id_++;
  step.x_prior = x_;
  step.params_prior = params_;
  step.params_posterior = params_;
  step.P_prior = P_;
  step.x_posterior = x_;
  step.P_posterior = P_;
  step.F = F;
  step.chained = chained;
  step.state_time_s = state_time_s_;
  steps_.push_back(step);
}

template <class Model>
void EkfEstimator<Model>::EndStep() {
  if (options_.lag_ticks == 0 || steps_.empty() || !initialized_) return;
  steps_.back().x_posterior = x_;
  steps_.back().params_posterior = params_;
  steps_.back().P_posterior = P_;
}

template <class Model>
Estimate EkfEstimator<Model>::MakeLaggedEstimate(const LaggedTick& tick) const {
  if (tick.step_id < 0 || steps_.empty()) return tick.newest;
  // The Rauch-Tung-Striebel pass from the newest posterior back to the
  // tick's step k, in the tangent (docs/formulation.md, "Lagged estimates"):
  //   C_k = P_k F_k+1^T (P_k+1^-)^-1,
  //   x_k^s = x_k [+] C_k (x_k+1^s [-] x_k+1^-),
  //   P_k^s = P_k + C_k (P_k+1^s - P_k+1^-) C_k^T,
  // on the whole error state where the parameters are estimated (else on the
  // model state's block: the parameters' block is zero, and stays so).
  constexpr int kT = kTangentSize;
  const int64_t first_id = steps_.front().id;
  const int index = static_cast<int>(tick.step_id - first_id);
  CHECK(index >= 0 && index < static_cast<int>(steps_.size()));
  StateVector x = steps_.back().x_posterior;
  ParamVector params = steps_.back().params_posterior;
  ErrorMatrix P = steps_.back().P_posterior;
  for (int j = static_cast<int>(steps_.size()) - 1; j > index; --j) {
    const Step& next = steps_[j];
    const Step& step = steps_[j - 1];
    if (!next.chained) {
      x = step.x_posterior;
      params = step.params_posterior;
      P = step.P_posterior;
      continue;
    }
    // C = P F^T (P^-)^-1, as ((P^-)^-1 F P)^T with both covariances symmetric.
    ErrorMatrix C = ErrorMatrix::Zero();
    if (estimate_params_) {
      C = next.P_prior.ldlt().solve(next.F * step.P_posterior).transpose();
    } else {
      C.template topLeftCorner<kT, kT>() =
          next.P_prior.template topLeftCorner<kT, kT>()
              .ldlt()
              .solve(next.F.template topLeftCorner<kT, kT>() *
                     step.P_posterior.template topLeftCorner<kT, kT>())
              .transpose();
    }
    ErrorVector delta;
    Model::Minus(x.data(), next.x_prior.data(), delta.data());
    if constexpr (kParamSize > 0) {
      delta.template tail<kParamSize>() = params - next.params_prior;
    }
    const ErrorVector correction = C * delta;
    const TangentVector correction_state = correction.template head<kT>();
    StateVector smoothed;
    Model::Plus(step.x_posterior.data(), correction_state.data(), smoothed.data());
    x = smoothed;
    params = step.params_posterior;
    if constexpr (kParamSize > 0) params += correction.template tail<kParamSize>();
    P = step.P_posterior + C * (P - next.P_prior) * C.transpose();
    P = 0.5 * (P + P.transpose()).eval();
  }
  Estimate e = MakeEstimate(tick.newest.time_s, tick.has_frame ? &tick.frame : nullptr, x, params,
                            P, steps_[index].state_time_s, tick.used);
  e.status = tick.newest.status;
  e.markers_rejected = tick.newest.markers_rejected;
  return e;
}

template <class Model>
std::vector<Estimate> EkfEstimator<Model>::Flush() {
  return lagged_.Flush([this](const LaggedTick& tick, int) { return MakeLaggedEstimate(tick); });
}

template <class Model>
Estimate EkfEstimator<Model>::Update(const std::vector<Frame>& frames, double tick_time_s) {
  const auto start = std::chrono::steady_clock::now();
  for (const Frame& frame : frames) {
    CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), body_.num_markers())
        << "frame " << frame.frame_index << " does not hold the body's markers";
    if (frame.controls) controls_.Add(frame.time_s, *frame.controls);
  }
  // The frames to fuse: the newest only (the paper), or all in order.
  const size_t first_fused =
      options_.newest_frame_only && !frames.empty() ? frames.size() - 1 : 0;
  used_.clear();
  const Frame* last_frame = nullptr;
  int rejected_this_tick = 0;
  for (size_t f = first_fused; f < frames.size(); ++f) {
    const Frame& frame = frames[f];
    last_frame = &frame;
    if (!initialized_ || lost_) {
      if (TryInitialize(frame)) {
        MarkSeenAsUsed(frame);
        continue;
      }
      if (!initialized_) {
        used_.clear();
        continue;
      }
    }
    if (frame.time_s > state_time_s_) PredictTo(frame.time_s);
    int seen = 0;
    const int rejected = UpdateWithFrame(frame, &seen);
    rejected_this_tick += rejected;
    total_rejected_ += rejected;
    if (AnyTrue(used_)) {
      last_fused_time_s_ = frame.time_s;
      consecutive_rejected_ticks_ = 0;
      continue;
    }
    if (seen == 0 || rejected < seen) continue;
    // Every seen marker rejected.
    if (++consecutive_rejected_ticks_ < options_.reinit_after_rejected_ticks) continue;
    if (TryInitialize(frame)) {
      MarkSeenAsUsed(frame);
    } else if (options_.reanchor && TryReanchorFewMarkers(frame)) {
      // One marker, or markers on one line (TryInitialize refuses those).
      consecutive_rejected_ticks_ = 0;
      const int rejected_again = UpdateWithFrame(frame, &seen);
      rejected_this_tick += rejected_again - rejected;
      total_rejected_ += rejected_again - rejected;
      if (AnyTrue(used_)) last_fused_time_s_ = frame.time_s;
    }
  }
  if (options_.process_noise_level.enabled && initialized_ && last_frame != nullptr &&
      std::abs(last_frame->time_s - state_time_s_) < kMinStepS) {
    // Every posterior with markers fused scores and starts predictions, also
    // one re-anchored or re-initialised in this tick (each prediction carries
    // its own state, so the ones under way go on across the jump).
    if constexpr (kParamSize > 0) {
      level_.Posterior(state_time_s_, x_, params_, P_, AnyTrue(used_));
    } else {
      level_.Posterior(state_time_s_, x_, P_, AnyTrue(used_));
    }
  }
  double estimate_time_s = last_frame != nullptr ? last_frame->time_s : tick_time_s;
  if (initialized_ && last_frame == nullptr && tick_time_s > state_time_s_) PredictTo(tick_time_s);
  if (initialized_) estimate_time_s = std::max(estimate_time_s, state_time_s_);
  Estimate e = MakeEstimate(estimate_time_s, last_frame, x_, params_, P_, state_time_s_, used_);
  if (initialized_) {
    e.status = InitializedStatus(AnyTrue(used_), estimate_time_s - last_fused_time_s_,
                                 options_.lost_timeout_s);
    if (e.status == EstimateStatus::kLost) lost_ = true;
  }
  e.markers_rejected = rejected_this_tick;
  if (options_.lag_ticks > 0) {
    EndStep();
    LaggedTick tick;
    tick.newest = e;
    if (initialized_ && !steps_.empty()) tick.step_id = steps_.back().id;
    if (last_frame != nullptr) {
      tick.has_frame = true;
      tick.frame = *last_frame;
    }
    tick.used = used_;
    e = lagged_.PushAndTakeDue(std::move(tick), e,
                               [this](const LaggedTick& t, int) { return MakeLaggedEstimate(t); });
    // The steps before the oldest owed tick's are no longer needed.
    int64_t keep_from = next_step_id_;
    for (const LaggedTick& owed : lagged_.ticks()) {
      if (owed.step_id >= 0) {
        keep_from = owed.step_id;
        break;
      }
    }
    while (!steps_.empty() && steps_.front().id < keep_from) steps_.pop_front();
  }
  e.solve_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
  return e;
}

template class EkfEstimator<TruckModel>;
template class EkfEstimator<UnicycleModel>;
template class EkfEstimator<ConstantVelocity3dModel>;
template class EkfEstimator<ConstantAcceleration3dModel>;

}  // namespace mocap
