#include "mocap/estimation/window_smoother_3d.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include <ceres/ceres.h>
#include <glog/logging.h>

#include "cost_functions/marginalization_prior.h"
#include "cost_functions/spatial_marginalization_prior.h"
#include "cost_functions/spatial_marker_distance_factor.h"
#include "cost_functions/spatial_marker_observation_factor.h"
#include "cost_functions/spatial_process_factor.h"
#include "cost_functions/whitening.h"
#include "mocap/estimation/ekf_3d.h"

namespace mocap {

namespace {

constexpr double kMinStepS = 1e-6;  // ticks closer than this add no state
constexpr int kTangentStateSize = 12;  // p, q (3), v, w

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

bool Positive(double value) { return std::isfinite(value) && value > 0.0; }

// Tangent offsets of the parameter blocks of a dense Gauss-Newton system.
class TangentLayout {
 public:
  void Add(const double* block, int tangent_size) {
    entries_.push_back({block, dim_});
    dim_ += tangent_size;
  }
  int dim() const { return dim_; }
  int Offset(const double* block) const {
    for (const auto& [b, offset] : entries_) {
      if (b == block) return offset;
    }
    return -1;
  }

 private:
  std::vector<std::pair<const double*, int>> entries_;
  int dim_ = 0;
};

// Adds J^T J (and J^T r) of one residual block, in the tangent spaces of its
// parameter blocks (J_ambient * PlusJacobian for manifold blocks), linearised at
// the current values. A robust loss enters with its IRLS weight sqrt(rho').
void AccumulateTangent(const ceres::Problem& problem, ceres::ResidualBlockId id,
                       const TangentLayout& layout, Eigen::MatrixXd* information,
                       Eigen::VectorXd* gradient) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const ceres::CostFunction* cost = problem.GetCostFunctionForResidualBlock(id);
  const ceres::LossFunction* loss = problem.GetLossFunctionForResidualBlock(id);
  std::vector<double*> blocks;
  problem.GetParameterBlocksForResidualBlock(id, &blocks);
  const int num_residuals = cost->num_residuals();
  const std::vector<int32_t>& sizes = cost->parameter_block_sizes();
  std::vector<RowMajor> ambient(blocks.size());
  std::vector<double*> ptrs(blocks.size());
  for (size_t b = 0; b < blocks.size(); ++b) {
    ambient[b].resize(num_residuals, sizes[b]);
    ptrs[b] = ambient[b].data();
  }
  Eigen::VectorXd residuals(num_residuals);
  CHECK(cost->Evaluate(blocks.data(), residuals.data(), ptrs.data()))
      << "a 3D window factor failed to evaluate";
  double weight = 1.0;
  if (loss != nullptr) {
    double rho[3];
    loss->Evaluate(residuals.squaredNorm(), rho);
    weight = std::sqrt(std::max(rho[1], 0.0));
  }
  residuals *= weight;
  std::vector<Eigen::MatrixXd> tangent(blocks.size());
  std::vector<int> offsets(blocks.size(), -1);
  for (size_t b = 0; b < blocks.size(); ++b) {
    if (problem.IsParameterBlockConstant(blocks[b])) continue;
    offsets[b] = layout.Offset(blocks[b]);
    CHECK_GE(offsets[b], 0) << "residual block reaches a parameter block outside the system";
    const ceres::Manifold* manifold = problem.GetManifold(blocks[b]);
    if (manifold == nullptr) {
      tangent[b] = weight * ambient[b];
    } else {
      RowMajor plus_jacobian(manifold->AmbientSize(), manifold->TangentSize());
      CHECK(manifold->PlusJacobian(blocks[b], plus_jacobian.data()));
      tangent[b] = weight * ambient[b] * plus_jacobian;
    }
  }
  for (size_t a = 0; a < blocks.size(); ++a) {
    if (offsets[a] < 0) continue;
    const int size_a = static_cast<int>(tangent[a].cols());
    if (gradient != nullptr) {
      gradient->segment(offsets[a], size_a) += tangent[a].transpose() * residuals;
    }
    for (size_t b = 0; b < blocks.size(); ++b) {
      if (offsets[b] < 0) continue;
      information->block(offsets[a], offsets[b], size_a, tangent[b].cols()) +=
          tangent[a].transpose() * tangent[b];
    }
  }
}

Eigen::MatrixXd InverseSpd(const Eigen::MatrixXd& matrix) {
  const Eigen::LLT<Eigen::MatrixXd> llt(matrix);
  if (llt.info() == Eigen::Success) {
    return llt.solve(Eigen::MatrixXd::Identity(matrix.rows(), matrix.cols()));
  }
  return SymmetricPseudoInverse(matrix);
}

}  // namespace

Eigen::Matrix<double, 6, 6> PoseCovarianceFromQuaternionTangent(
    const Eigen::Matrix<double, 6, 6>& tangent_covariance, const Eigen::Quaterniond& q_world_body) {
  Eigen::Matrix<double, 6, 6> T = Eigen::Matrix<double, 6, 6>::Identity();
  T.bottomRightCorner<3, 3>() = 2.0 * q_world_body.toRotationMatrix().transpose();
  return T * tangent_covariance * T.transpose();
}

bool WindowSmoother3dOptions::IsValid(std::string* error) const {
  if (window_ticks < 2) {
    *error = "window 3d: window_ticks must be >= 2, got " + std::to_string(window_ticks);
    return false;
  }
  if (max_iterations < 1) {
    *error = "window 3d: max_iterations must be >= 1, got " + std::to_string(max_iterations);
    return false;
  }
  const std::pair<const char*, double> positives[] = {
      {"max_solve_ms", max_solve_ms},
      {"marker_noise_stddev_m", marker_noise_stddev_m},
      {"loss_scale_m", loss_scale_m},
      {"outlier_gate_m", outlier_gate_m},
      {"init_position_stddev_m", init_position_stddev_m},
      {"init_rotation_stddev_rad", init_rotation_stddev_rad},
      {"init_velocity_stddev_mps", init_velocity_stddev_mps},
      {"init_angular_velocity_stddev_radps", init_angular_velocity_stddev_radps},
      {"reanchor_distance_m", reanchor_distance_m},
      {"lost_timeout_s", lost_timeout_s},
      {"distance_stddev_m", distance_stddev_m},
      {"layout_gauge_stddev_m", layout_gauge_stddev_m},
  };
  for (const auto& [name, value] : positives) {
    if (!Positive(value)) {
      *error = std::string("window 3d: ") + name + " must be > 0, got " + std::to_string(value);
      return false;
    }
  }
  return model.IsValid(error);
}

struct WindowSmoother3d::State {
  double time_s = 0.0;
  double p[3] = {0.0, 0.0, 0.0};
  double q[4] = {0.0, 0.0, 0.0, 1.0};  // x, y, z, w
  double v[3] = {0.0, 0.0, 0.0};
  double w[3] = {0.0, 0.0, 0.0};
  SpatialState predicted;  // the warm start
  std::vector<ceres::ResidualBlockId> observation_ids;
  ceres::ResidualBlockId process_to_next = nullptr;
  bool has_frame = false;
  Frame frame;

  SpatialState Get() const {
    SpatialState s;
    s.position_world_m = Eigen::Map<const Eigen::Vector3d>(p);
    s.q_world_body = Eigen::Map<const Eigen::Quaterniond>(q).normalized();
    s.velocity_world_mps = Eigen::Map<const Eigen::Vector3d>(v);
    s.angular_velocity_body_radps = Eigen::Map<const Eigen::Vector3d>(w);
    return s;
  }
  void Set(const SpatialState& s) {
    const Eigen::Quaterniond unit = s.q_world_body.normalized();
    std::copy(s.position_world_m.data(), s.position_world_m.data() + 3, p);
    std::copy(unit.coeffs().data(), unit.coeffs().data() + 4, q);
    std::copy(s.velocity_world_mps.data(), s.velocity_world_mps.data() + 3, v);
    std::copy(s.angular_velocity_body_radps.data(), s.angular_velocity_body_radps.data() + 3, w);
  }
  std::vector<double*> Blocks() { return {p, q, v, w}; }
};

std::unique_ptr<WindowSmoother3d> WindowSmoother3d::Create(const WindowSmoother3dOptions& options,
                                                           const RigidBody& body,
                                                           std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (body.num_markers() < 3) {
    *error = "window 3d: a spatial rigid body needs at least 3 markers, it has " +
             std::to_string(body.num_markers());
    return nullptr;
  }
  if (options.refine_layout && !SpatialLayoutGaugeFactor::CanHold(body.markers_body_m())) {
    *error = "window 3d: refine_layout needs a layout whose markers are not collinear";
    return nullptr;
  }
  return std::unique_ptr<WindowSmoother3d>(new WindowSmoother3d(options, body));
}

WindowSmoother3d::WindowSmoother3d(const WindowSmoother3dOptions& options, const RigidBody& body)
    : options_(options), body_(body) {
  ceres::Problem::Options problem_options;
  problem_options.enable_fast_removal = true;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_ = std::make_unique<ceres::Problem>(problem_options);
  quaternion_manifold_ = std::make_unique<ceres::EigenQuaternionManifold>();
  const double scale = options_.loss_scale_m / options_.marker_noise_stddev_m;  // whitened units
  if (options_.use_robust_loss) {
    if (options_.loss_type == RobustLossType::kHuber) {
      loss_ = std::make_unique<ceres::HuberLoss>(scale);
    } else {
      loss_ = std::make_unique<ceres::CauchyLoss>(scale);
    }
  }
  if (options_.refine_layout) AddLayoutBlocks();
}

void WindowSmoother3d::AddLayoutBlocks() {
  const int m = body_.num_markers();
  layout_m_ = body_.markers_body_m();  // sized once: the blocks are never reallocated
  for (int i = 0; i < m; ++i) problem_->AddParameterBlock(layout_m_[i].data(), 3);
  if (options_.use_distance_factors) {
    for (int i = 0; i < m; ++i) {
      for (int j = i + 1; j < m; ++j) {
        global_factor_ids_.push_back(problem_->AddResidualBlock(
            SpatialMarkerDistanceFactor::Create(body_.distance_m(i, j), options_.distance_stddev_m),
            nullptr, layout_m_[i].data(), layout_m_[j].data()));
      }
    }
  }
  global_factor_ids_.push_back(problem_->AddResidualBlock(
      SpatialLayoutGaugeFactor::Create(body_.markers_body_m(), options_.layout_gauge_stddev_m), nullptr,
      GlobalBlocks()));
}

std::vector<double*> WindowSmoother3d::GlobalBlocks() const {
  std::vector<double*> blocks;
  for (const Eigen::Vector3d& l : layout_m_) blocks.push_back(const_cast<double*>(l.data()));
  return blocks;
}

Eigen::Vector3d WindowSmoother3d::layout_body_m(int marker) const {
  return options_.refine_layout ? layout_m_.at(marker) : body_.marker_body_m(marker);
}

RigidBody WindowSmoother3d::layout() const {
  if (!options_.refine_layout) return body_;
  RigidBody body;
  std::string error;
  CHECK(RigidBody::FromLayout(body_.labels(), layout_m_, &body, &error)) << error;
  return body;
}

WindowSmoother3d::~WindowSmoother3d() {
  problem_.reset();  // refers to the loss and the manifold (not owned)
}

SpatialState WindowSmoother3d::newest_state() const {
  CHECK(!states_.empty());
  return states_.back()->Get();
}

void WindowSmoother3d::AddInitialPrior(State* state) {
  Eigen::Matrix<double, kTangentStateSize, 1> stddev;
  stddev.segment<3>(0).setConstant(options_.init_position_stddev_m);
  // The quaternion tangent is half the rotation angle.
  stddev.segment<3>(3).setConstant(0.5 * options_.init_rotation_stddev_rad);
  stddev.segment<3>(6).setConstant(options_.init_velocity_stddev_mps);
  stddev.segment<3>(9).setConstant(options_.init_angular_velocity_stddev_radps);
  using Kind = SpatialMarginalizationPrior::BlockKind;
  const std::vector<Kind> kinds = {Kind::kEuclidean3, Kind::kQuaternion, Kind::kEuclidean3,
                                   Kind::kEuclidean3};
  std::vector<Eigen::Vector4d> x0(4, Eigen::Vector4d::Zero());
  for (int i = 0; i < 3; ++i) {
    x0[0][i] = state->p[i];
    x0[2][i] = state->v[i];
    x0[3][i] = state->w[i];
  }
  x0[1] = Eigen::Map<const Eigen::Vector4d>(state->q);
  const Eigen::MatrixXd jacobian = stddev.cwiseInverse().asDiagonal();
  prior_id_ = problem_->AddResidualBlock(
      SpatialMarginalizationPrior::Create(kinds, x0, jacobian,
                                          Eigen::VectorXd::Zero(kTangentStateSize)),
      nullptr, state->Blocks());
}

void WindowSmoother3d::AddState(double time_s, const Frame* frame) {
  auto state = std::make_unique<State>();
  state->time_s = time_s;
  if (frame != nullptr) {
    state->has_frame = true;
    state->frame = *frame;
  }
  Eigen::Vector3d fit_p;
  Eigen::Quaterniond fit_q;
  double fit_rms_m = 0.0;
  std::string error;
  const bool fitted = frame != nullptr && frame->NumSeen() >= 3 &&
                      FitSpatialPose(options_.refine_layout ? layout() : body_, *frame, &fit_p, &fit_q,
                                     &fit_rms_m, &error);
  if (states_.empty()) {
    CHECK(fitted) << error;
    SpatialState s;
    s.position_world_m = fit_p;
    s.q_world_body = fit_q;
    state->Set(s);
  } else {
    const State& previous = *states_.back();
    SpatialState predicted = ConstantVelocity3dPredict(previous.Get(), time_s - previous.time_s);
    if (fitted && fit_rms_m < options_.outlier_gate_m &&
        (fit_p - predicted.position_world_m).norm() > options_.reanchor_distance_m) {
      predicted.position_world_m = fit_p;
      predicted.q_world_body = fit_q;
    }
    state->Set(predicted);
  }
  state->predicted = state->Get();
  problem_->AddParameterBlock(state->p, 3);
  problem_->AddParameterBlock(state->q, 4, quaternion_manifold_.get());
  problem_->AddParameterBlock(state->v, 3);
  problem_->AddParameterBlock(state->w, 3);

  if (!states_.empty()) {
    State& previous = *states_.back();
    const double dt_s = time_s - previous.time_s;
    previous.process_to_next = problem_->AddResidualBlock(
        SpatialProcessFactor::Create(
            dt_s, SpatialProcessFactor::ProcessSqrtInformation(options_.model, dt_s)),
        nullptr, {previous.p, previous.q, previous.v, previous.w, state->p, state->q, state->v,
                  state->w});
  }
  if (frame != nullptr) {
    const Eigen::Matrix3d sqrt_information =
        Eigen::Matrix3d::Identity() / options_.marker_noise_stddev_m;
    for (int i = 0; i < body_.num_markers(); ++i) {
      const std::optional<Eigen::Vector3d>& seen = frame->marker_world_m[i];
      if (!seen || !seen->allFinite()) continue;
      if (options_.refine_layout) {
        state->observation_ids.push_back(problem_->AddResidualBlock(
            SpatialMarkerLayoutObservationFactor::Create(*seen, sqrt_information), loss_.get(), state->p,
            state->q, layout_m_[i].data()));
      } else {
        state->observation_ids.push_back(problem_->AddResidualBlock(
            SpatialMarkerObservationFactor::Create(*seen, body_.marker_body_m(i), sqrt_information),
            loss_.get(), state->p, state->q));
      }
    }
  }
  states_.push_back(std::move(state));
  if (states_.size() == 1) AddInitialPrior(states_.back().get());
}

void WindowSmoother3d::MarginalizeOldest() {
  CHECK_GE(states_.size(), 2u);
  State& oldest = *states_[0];
  State& next = *states_[1];
  const std::vector<double*> globals = GlobalBlocks();
  TangentLayout layout;
  for (double* block : oldest.Blocks()) layout.Add(block, 3);
  for (double* block : next.Blocks()) layout.Add(block, 3);
  for (double* block : globals) layout.Add(block, 3);
  const int dim = layout.dim();
  Eigen::MatrixXd information = Eigen::MatrixXd::Zero(dim, dim);
  Eigen::VectorXd gradient = Eigen::VectorXd::Zero(dim);
  if (prior_id_ != nullptr) AccumulateTangent(*problem_, prior_id_, layout, &information, &gradient);
  for (ceres::ResidualBlockId id : oldest.observation_ids) {
    AccumulateTangent(*problem_, id, layout, &information, &gradient);
  }
  if (oldest.process_to_next != nullptr) {
    AccumulateTangent(*problem_, oldest.process_to_next, layout, &information, &gradient);
  }
  Eigen::MatrixXd information_kept;
  Eigen::VectorXd gradient_kept;
  SchurComplement(information, gradient, kTangentStateSize, &information_kept, &gradient_kept);
  RemoveOldest();  // the old prior goes with the oldest state
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd r0;
  if (!FactorQuadraticCost(information_kept, gradient_kept, &jacobian, &r0)) return;
  using Kind = SpatialMarginalizationPrior::BlockKind;
  std::vector<Kind> kinds = {Kind::kEuclidean3, Kind::kQuaternion, Kind::kEuclidean3,
                             Kind::kEuclidean3};
  std::vector<Eigen::Vector4d> x0(4, Eigen::Vector4d::Zero());
  for (int i = 0; i < 3; ++i) {
    x0[0][i] = next.p[i];
    x0[2][i] = next.v[i];
    x0[3][i] = next.w[i];
  }
  x0[1] = Eigen::Map<const Eigen::Vector4d>(next.q);
  std::vector<double*> blocks = next.Blocks();
  for (double* block : globals) {  // the layout blocks, with refine_layout
    kinds.push_back(Kind::kEuclidean3);
    x0.push_back(Eigen::Vector4d(block[0], block[1], block[2], 0.0));
    blocks.push_back(block);
  }
  prior_id_ = problem_->AddResidualBlock(
      SpatialMarginalizationPrior::Create(kinds, x0, jacobian, r0), nullptr, blocks);
}

void WindowSmoother3d::RemoveOldest() {
  CHECK(!states_.empty());
  // Removing the blocks removes their observations, the process factor and the prior.
  for (double* block : states_.front()->Blocks()) problem_->RemoveParameterBlock(block);
  prior_id_ = nullptr;
  states_.pop_front();
}

bool WindowSmoother3d::ComputeNewestTangentCovariance(Eigen::MatrixXd* covariance) const {
  // Eliminates s_0, s_1, ... in order on the block-tridiagonal system with the
  // layout border [s_k, s_k+1, l]: O(N) dense (24 + 3M)-square steps
  // (docs/formulation_3d.md).
  const int n = kTangentStateSize;
  const std::vector<double*> globals = GlobalBlocks();
  const int num_global = 3 * static_cast<int>(globals.size());
  Eigen::MatrixXd carry = Eigen::MatrixXd::Zero(n + num_global, n + num_global);
  if (num_global > 0) {
    TangentLayout global_layout;
    for (double* block : globals) global_layout.Add(block, 3);
    Eigen::MatrixXd global_information = Eigen::MatrixXd::Zero(num_global, num_global);
    for (ceres::ResidualBlockId id : global_factor_ids_) {
      AccumulateTangent(*problem_, id, global_layout, &global_information, nullptr);
    }
    carry.bottomRightCorner(num_global, num_global) = global_information;
  }
  const int count = static_cast<int>(states_.size());
  for (int k = 0; k < count; ++k) {
    State& state = *states_[k];
    const bool last = k == count - 1;
    TangentLayout layout;
    for (double* block : state.Blocks()) layout.Add(block, 3);
    if (!last) {
      for (double* block : states_[k + 1]->Blocks()) layout.Add(block, 3);
    }
    for (double* block : globals) layout.Add(block, 3);
    const int dim = layout.dim();
    Eigen::MatrixXd information = Eigen::MatrixXd::Zero(dim, dim);
    // The carried marginal information over [s_k, l].
    const int g0 = last ? n : 2 * n;
    information.topLeftCorner(n, n) = carry.topLeftCorner(n, n);
    information.block(0, g0, n, num_global) = carry.topRightCorner(n, num_global);
    information.block(g0, 0, num_global, n) = carry.bottomLeftCorner(num_global, n);
    information.bottomRightCorner(num_global, num_global) = carry.bottomRightCorner(num_global, num_global);
    if (k == 0 && prior_id_ != nullptr) {
      AccumulateTangent(*problem_, prior_id_, layout, &information, nullptr);
    }
    for (ceres::ResidualBlockId id : state.observation_ids) {
      AccumulateTangent(*problem_, id, layout, &information, nullptr);
    }
    if (last) {
      if (!information.allFinite()) return false;
      *covariance = InverseSpd(information).topLeftCorner(n, n);
      return covariance->allFinite() && covariance->diagonal().minCoeff() > 0.0;
    }
    AccumulateTangent(*problem_, state.process_to_next, layout, &information, nullptr);
    // Eliminate s_k: carry = H_rr - H_rk H_kk^-1 H_kr over [s_k+1, l].
    const int r = dim - n;
    const Eigen::MatrixXd h_kk_inverse = InverseSpd(information.topLeftCorner(n, n));
    const Eigen::MatrixXd h_rk = information.bottomLeftCorner(r, n);
    carry = information.bottomRightCorner(r, r) - h_rk * h_kk_inverse * h_rk.transpose();
  }
  return false;
}

bool WindowSmoother3d::NewestPoseCovarianceByCeres(Eigen::Matrix<double, 6, 6>* covariance) const {
  if (states_.empty()) return false;
  ceres::Covariance::Options options;
  options.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance ceres_covariance(options);
  const State& newest = *states_.back();
  const std::vector<std::pair<const double*, const double*>> blocks = {
      {newest.p, newest.p}, {newest.p, newest.q}, {newest.q, newest.q}};
  if (!ceres_covariance.Compute(blocks, problem_.get())) return false;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> pp, pq, qq;
  if (!ceres_covariance.GetCovarianceBlockInTangentSpace(newest.p, newest.p, pp.data()) ||
      !ceres_covariance.GetCovarianceBlockInTangentSpace(newest.p, newest.q, pq.data()) ||
      !ceres_covariance.GetCovarianceBlockInTangentSpace(newest.q, newest.q, qq.data())) {
    return false;
  }
  Eigen::Matrix<double, 6, 6> tangent;
  tangent << pp, pq, pq.transpose(), qq;
  *covariance = PoseCovarianceFromQuaternionTangent(tangent, newest.Get().q_world_body);
  return true;
}

Estimate WindowSmoother3d::MakeEstimate(const State& state, const SpatialState& x,
                                        const Frame* frame, bool overrun) {
  Estimate e;
  e.time_s = state.time_s;
  const int m = body_.num_markers();
  e.position_world_m = x.position_world_m;
  e.q_world_body = x.q_world_body;
  const Eigen::Matrix3d R = x.q_world_body.toRotationMatrix();
  e.yaw_rad = std::atan2(R(1, 0), R(0, 0));
  e.velocity_world_mps = x.velocity_world_mps;
  e.marker_world_m.resize(m);
  e.marker_source.assign(m, MarkerSource::kPredicted);
  int used = 0;
  for (int i = 0; i < m; ++i) {
    const Eigen::Vector3d predicted = R * layout_body_m(i) + x.position_world_m;
    e.marker_world_m[i] = predicted;
    if (frame == nullptr || !frame->marker_world_m[i]) continue;
    const Eigen::Vector3d& seen = *frame->marker_world_m[i];
    if (!seen.allFinite()) continue;
    if ((seen - predicted).norm() > options_.outlier_gate_m) {
      ++e.markers_rejected;
      continue;
    }
    e.marker_world_m[i] = seen;
    e.marker_source[i] = MarkerSource::kMeasured;
    ++used;
  }
  if (used > 0 && !overrun) last_used_time_s_ = state.time_s;
  if (overrun) {
    e.status = EstimateStatus::kOverrun;
  } else {
    e.status = InitializedStatus(used > 0, state.time_s - last_used_time_s_, options_.lost_timeout_s);
  }
  return e;
}

Estimate WindowSmoother3d::Update(const std::vector<Frame>& frames, double tick_time_s) {
  const Clock::time_point start = Clock::now();
  const int m = body_.num_markers();
  for (const Frame& frame : frames) {
    CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), m)
        << "frame " << frame.frame_index << " does not hold the body's markers";
  }
  const Frame* frame = frames.empty() ? nullptr : &frames.back();
  const double time_s = frame != nullptr ? frame->time_s : tick_time_s;
  WindowTickSummary summary;
  summary.overruns_so_far = total_overruns_;

  if (states_.empty()) {
    Eigen::Vector3d p;
    Eigen::Quaterniond q;
    std::string error;
    if (frame == nullptr || !FitSpatialPose(body_, *frame, &p, &q, nullptr, &error)) {
      Estimate e;
      e.time_s = time_s;
      e.status = EstimateStatus::kUninitialized;
      SetMarkersSeenOnly(frame, m, &e);
      e.solve_us = 1e3 * MsSince(start);
      last_summary_ = summary;
      return e;
    }
    AddState(time_s, frame);
    last_used_time_s_ = time_s;
  } else if (time_s > states_.back()->time_s + kMinStepS) {
    AddState(time_s, frame);
    while (static_cast<int>(states_.size()) > options_.window_ticks) {
      if (options_.use_prior) {
        MarginalizeOldest();
      } else {
        RemoveOldest();
      }
    }
  }
  State& newest = *states_.back();
  const Frame* newest_frame = newest.has_frame ? &newest.frame : nullptr;

  std::vector<SpatialState> saved;
  saved.reserve(states_.size());
  for (const auto& s : states_) saved.push_back(s->Get());
  const std::vector<Eigen::Vector3d> saved_layout = layout_m_;
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.max_num_iterations = options_.max_iterations;
  solver_options.max_solver_time_in_seconds =
      std::max(1e-6, 1e-3 * (options_.max_solve_ms - MsSince(start)));
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.logging_type = ceres::SILENT;
  solver_options.num_threads = 1;
  solver_options.function_tolerance = 1e-9;
  solver_options.gradient_tolerance = 1e-12;
  solver_options.parameter_tolerance = 1e-10;
  ceres::Solver::Summary solver_summary;
  const Clock::time_point solve_start = Clock::now();
  ceres::Solve(solver_options, problem_.get(), &solver_summary);
  summary.solve_ms = MsSince(solve_start);
  summary.iterations = static_cast<int>(solver_summary.iterations.size()) - 1;
  summary.initial_cost = solver_summary.initial_cost;
  summary.final_cost = solver_summary.final_cost;
  summary.window_states = static_cast<int>(states_.size());
  const bool usable = solver_summary.IsSolutionUsable();
  if (!usable) {
    for (size_t i = 0; i < states_.size(); ++i) states_[i]->Set(saved[i]);
    std::copy(saved_layout.begin(), saved_layout.end(), layout_m_.begin());
  }
  const bool overrun = !usable || MsSince(start) > options_.max_solve_ms;
  summary.solved = !overrun;
  summary.overrun = overrun;
  if (overrun) ++total_overruns_;
  summary.overruns_so_far = total_overruns_;

  Estimate e = MakeEstimate(newest, overrun ? newest.predicted : newest.Get(), newest_frame, overrun);
  if (options_.compute_covariance) {
    Eigen::MatrixXd covariance;
    if (ComputeNewestTangentCovariance(&covariance)) {
      const Eigen::Matrix<double, 6, 6> tangent = covariance.topLeftCorner<6, 6>();
      e.pose_covariance = PoseCovarianceFromQuaternionTangent(tangent, newest.Get().q_world_body);
      e.covariance_valid = true;
      summary.covariance_ok = true;
      // The whole state (for the two-filter smoother): the rotation rows mapped
      // to the body-frame error as above, the velocities as they are.
      if (covariance.rows() >= 12) {
        Eigen::Matrix<double, 12, 12> T = Eigen::Matrix<double, 12, 12>::Identity();
        T.block<3, 3>(3, 3) = 2.0 * newest.Get().q_world_body.toRotationMatrix().transpose();
        e.state_covariance = T * covariance.topLeftCorner<12, 12>() * T.transpose();
        e.motion.resize(6);
        e.motion << e.velocity_world_mps, newest.Get().angular_velocity_body_radps;
      }
    }
  }
  summary.tick_ms = MsSince(start);
  e.solve_us = 1e3 * summary.tick_ms;
  last_summary_ = summary;
  return e;
}

}  // namespace mocap
