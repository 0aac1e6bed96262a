#include "mocap/estimation/window_smoother.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include <ceres/ceres.h>
#include <glog/logging.h>

#include "cost_functions/marginalization_prior.h"
#include "cost_functions/marker_distance_factor.h"
#include "cost_functions/marker_observation_factor.h"
#include "cost_functions/planar_pose_manifold.h"
#include "cost_functions/planar_process_factors.h"
#include "cost_functions/whitening.h"

namespace mocap {

namespace {

constexpr double kMinStepS = 1e-6;  // ticks closer than this add no state
constexpr int kMaxStateSize = kUnicycleStateSize;

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

bool Positive(double value) { return std::isfinite(value) && value > 0.0; }

// Where each parameter block of a dense Gauss-Newton system starts.
class DenseLayout {
 public:
  void Add(const double* block, int size) {
    entries_.push_back({block, dim_, size});
    dim_ += size;
  }
  int dim() const { return dim_; }
  // Offset of `block`, or -1 when it is not in the layout.
  int Offset(const double* block) const {
    for (const Entry& e : entries_) {
      if (e.block == block) return e.offset;
    }
    return -1;
  }

 private:
  struct Entry {
    const double* block;
    int offset;
    int size;
  };
  std::vector<Entry> entries_;
  int dim_ = 0;
};

// Adds J^T J (and J^T r when gradient != nullptr) of one residual block,
// linearised at the current parameter values, to the dense system. A robust
// loss enters with its first-order (IRLS) weight sqrt(rho'(|r|^2)). Constant
// parameter blocks are skipped; every other block must be in the layout.
// scratch is reused between calls (no allocation once grown).
void AccumulateResidualBlock(const ceres::Problem& problem, ceres::ResidualBlockId id,
                             const DenseLayout& layout, Eigen::MatrixXd* information,
                             Eigen::VectorXd* gradient, std::vector<double>* scratch,
                             std::vector<double*>* blocks) {
  const ceres::CostFunction* cost = problem.GetCostFunctionForResidualBlock(id);
  const ceres::LossFunction* loss = problem.GetLossFunctionForResidualBlock(id);
  problem.GetParameterBlocksForResidualBlock(id, blocks);
  const int num_blocks = static_cast<int>(blocks->size());
  const int num_residuals = cost->num_residuals();
  const std::vector<int32_t>& sizes = cost->parameter_block_sizes();
  int total = num_residuals;
  for (int b = 0; b < num_blocks; ++b) total += num_residuals * sizes[b];
  if (static_cast<int>(scratch->size()) < total) scratch->resize(total);
  double* residuals = scratch->data();
  double* jacobian_ptrs[16];
  CHECK_LE(num_blocks, 16);
  double* next = residuals + num_residuals;
  for (int b = 0; b < num_blocks; ++b) {
    jacobian_ptrs[b] = next;
    next += num_residuals * sizes[b];
  }
  const bool ok = cost->Evaluate(blocks->data(), residuals, jacobian_ptrs);
  CHECK(ok) << "a window factor failed to evaluate";
  using RowMajorMap =
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  Eigen::Map<Eigen::VectorXd> r(residuals, num_residuals);
  double weight = 1.0;
  if (loss != nullptr) {
    double rho[3];
    loss->Evaluate(r.squaredNorm(), rho);
    weight = std::sqrt(std::max(rho[1], 0.0));
  }
  int offsets[16];
  for (int b = 0; b < num_blocks; ++b) {
    offsets[b] = -1;
    if (problem.IsParameterBlockConstant((*blocks)[b])) continue;
    offsets[b] = layout.Offset((*blocks)[b]);
    CHECK_GE(offsets[b], 0) << "residual block reaches a parameter block outside the system";
  }
  if (weight != 1.0) {
    for (int i = 0; i < total; ++i) residuals[i] *= weight;  // residuals and Jacobians
  }
  // Tiny blocks: coefficient-wise (lazy) products, no GEMM set-up, no temporaries.
  for (int a = 0; a < num_blocks; ++a) {
    if (offsets[a] < 0) continue;
    const RowMajorMap ja(jacobian_ptrs[a], num_residuals, sizes[a]);
    if (gradient != nullptr) {
      gradient->segment(offsets[a], sizes[a]).noalias() += ja.transpose().lazyProduct(r);
    }
    for (int b = a; b < num_blocks; ++b) {
      if (offsets[b] < 0) continue;
      const RowMajorMap jb(jacobian_ptrs[b], num_residuals, sizes[b]);
      auto target = information->block(offsets[a], offsets[b], sizes[a], sizes[b]);
      target.noalias() += ja.transpose().lazyProduct(jb);
      if (b != a) {
        information->block(offsets[b], offsets[a], sizes[b], sizes[a]).noalias() +=
            jb.transpose().lazyProduct(ja);
      }
    }
  }
}

// Inverse of a small symmetric positive (semi-)definite block: Cholesky, or the
// pseudo-inverse when it is singular.
Eigen::MatrixXd InverseSpd(const Eigen::MatrixXd& matrix) {
  const Eigen::LLT<Eigen::MatrixXd> llt(matrix);
  if (llt.info() == Eigen::Success) {
    return llt.solve(Eigen::MatrixXd::Identity(matrix.rows(), matrix.cols()));
  }
  return SymmetricPseudoInverse(matrix);
}

}  // namespace

const char* ToString(RobustLossType type) {
  switch (type) {
    case RobustLossType::kHuber: return "huber";
    case RobustLossType::kCauchy: return "cauchy";
  }
  return "unknown";
}

bool ParseRobustLossType(const std::string& text, RobustLossType* type, std::string* error) {
  if (text == "huber") {
    *type = RobustLossType::kHuber;
    return true;
  }
  if (text == "cauchy") {
    *type = RobustLossType::kCauchy;
    return true;
  }
  *error = "unknown robust loss '" + text + "' (expected huber or cauchy)";
  return false;
}

bool WindowSmootherOptions::IsValid(std::string* error) const {
  if (window_ticks < 2) {
    *error = "window_ticks must be >= 2, got " + std::to_string(window_ticks);
    return false;
  }
  if (!Positive(max_solve_ms)) {
    *error = "max_solve_ms must be > 0 ms, got " + std::to_string(max_solve_ms);
    return false;
  }
  if (max_iterations < 1) {
    *error = "max_iterations must be >= 1, got " + std::to_string(max_iterations);
    return false;
  }
  const std::pair<const char*, double> positives[] = {
      {"marker_noise_stddev_m", marker_noise_stddev_m},
      {"loss_scale_m", loss_scale_m},
      {"outlier_gate_m", outlier_gate_m},
      {"distance_stddev_m", distance_stddev_m},
      {"layout_gauge_stddev_m", layout_gauge_stddev_m},
      {"throttle_gain_stddev", throttle_gain_stddev},
      {"throttle_offset_stddev_mps", throttle_offset_stddev_mps},
      {"steering_gain_stddev", steering_gain_stddev},
      {"steering_offset_stddev_radps", steering_offset_stddev_radps},
      {"init_position_stddev_m", init_position_stddev_m},
      {"init_yaw_stddev_rad", init_yaw_stddev_rad},
      {"init_speed_stddev_mps", init_speed_stddev_mps},
      {"init_yaw_rate_stddev_radps", init_yaw_rate_stddev_radps},
      {"reanchor_distance_m", reanchor_distance_m},
      {"lost_timeout_s", lost_timeout_s},
  };
  for (const auto& [name, value] : positives) {
    if (!Positive(value)) {
      *error = std::string(name) + " must be > 0, got " + std::to_string(value);
      return false;
    }
  }
  return model.IsValid(error);
}

struct WindowSmoother::State {
  double time_s = 0.0;
  double x[kMaxStateSize] = {0.0, 0.0, 0.0, 0.0, 0.0};
  double predicted[kMaxStateSize] = {0.0, 0.0, 0.0, 0.0, 0.0};  // the warm start
  std::vector<ceres::ResidualBlockId> observation_ids;
  std::vector<int> observed_markers;
  ceres::ResidualBlockId process_to_next = nullptr;
  bool has_frame = false;
  Frame frame;
};

std::unique_ptr<WindowSmoother> WindowSmoother::Create(const WindowSmootherOptions& options,
                                                       const RigidBody& body, std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (body.num_markers() < 2) {
    *error = "the window smoother needs a body with at least 2 markers, got " +
             std::to_string(body.num_markers());
    return nullptr;
  }
  for (int i = 0; i < body.num_markers(); ++i) {
    for (int j = i + 1; j < body.num_markers(); ++j) {
      if ((body.marker_body_m(i) - body.marker_body_m(j)).head<2>().norm() < 1e-6) {
        *error = "markers '" + body.labels()[i] + "' and '" + body.labels()[j] +
                 "' coincide in the body layout";
        return nullptr;
      }
    }
  }
  if (options.model.kind == ProcessModelKind::kTruck) {
    const TruckActuatorModel& a = options.model.truck.actuator;
    if (a.throttle_gain_mps_per_unit == 0.0 && a.throttle_offset_mps == 0.0 &&
        a.steering_gain_radps_per_unit == 0.0 && a.steering_offset_radps == 0.0) {
      *error = "window: the truck model needs its actuator models (h, m, k, n are all 0; fit them "
               "first)";
      return nullptr;
    }
  }
  return std::unique_ptr<WindowSmoother>(new WindowSmoother(options, body));
}

WindowSmoother::WindowSmoother(const WindowSmootherOptions& options, const RigidBody& body)
    : options_(options), body_(body) {
  ceres::Problem::Options problem_options;
  problem_options.enable_fast_removal = true;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_ = std::make_unique<ceres::Problem>(problem_options);
  state_manifold_ = std::make_unique<PlanarStateManifold>(state_size());
  const double scale = options_.loss_scale_m / options_.marker_noise_stddev_m;  // whitened units
  if (options_.use_robust_loss) {
    if (options_.loss_type == RobustLossType::kHuber) {
      loss_ = std::make_unique<ceres::HuberLoss>(scale);
    } else {
      loss_ = std::make_unique<ceres::CauchyLoss>(scale);
    }
  }

  // The layout blocks, the distance factors and the gauge.
  const int m = body_.num_markers();
  layout_m_.resize(m);
  std::vector<Eigen::Vector2d> layout0(m);
  for (int i = 0; i < m; ++i) {
    layout0[i] = body_.marker_body_m(i).head<2>();
    layout_m_[i] = layout0[i];
    problem_->AddParameterBlock(layout_m_[i].data(), 2);
  }
  if (options_.use_distance_factors) {
    for (int i = 0; i < m; ++i) {
      for (int j = i + 1; j < m; ++j) {
        const double distance_m = (layout0[i] - layout0[j]).norm();
        global_factor_ids_.push_back(problem_->AddResidualBlock(
            MarkerDistanceFactor::Create(distance_m, options_.distance_stddev_m), nullptr,
            layout_m_[i].data(), layout_m_[j].data()));
      }
    }
  }
  std::vector<double*> layout_blocks;
  for (int i = 0; i < m; ++i) layout_blocks.push_back(layout_m_[i].data());
  global_factor_ids_.push_back(problem_->AddResidualBlock(
      LayoutGaugeFactor::Create(layout0, options_.layout_gauge_stddev_m), nullptr, layout_blocks));

  // The actuator block (truck).
  const TruckActuatorModel& a = options_.model.truck.actuator;
  actuator_ << a.throttle_gain_mps_per_unit, a.throttle_offset_mps, a.steering_gain_radps_per_unit,
      a.steering_offset_radps;
  if (options_.model.kind == ProcessModelKind::kTruck) {
    problem_->AddParameterBlock(actuator_.data(), kActuatorParamSize);
    if (options_.estimate_actuator) {
      const Eigen::Vector4d stddev(options_.throttle_gain_stddev, options_.throttle_offset_stddev_mps,
                                   options_.steering_gain_stddev,
                                   options_.steering_offset_stddev_radps);
      global_factor_ids_.push_back(problem_->AddResidualBlock(
          ActuatorPriorFactor::Create(actuator_, SqrtInformationFromStddev<4>(stddev)), nullptr,
          actuator_.data()));
    } else {
      problem_->SetParameterBlockConstant(actuator_.data());
    }
  }
}

WindowSmoother::~WindowSmoother() {
  // The problem refers to the loss and the manifold (not owned): destroy it first.
  problem_.reset();
}

int WindowSmoother::state_size() const {
  return options_.model.kind == ProcessModelKind::kTruck ? static_cast<int>(kTruckStateSize)
                                                         : static_cast<int>(kUnicycleStateSize);
}

std::vector<double*> WindowSmoother::GlobalBlocks() const {
  std::vector<double*> blocks;
  for (const Eigen::Vector2d& l : layout_m_) blocks.push_back(const_cast<double*>(l.data()));
  if (options_.model.kind == ProcessModelKind::kTruck && options_.estimate_actuator) {
    blocks.push_back(const_cast<double*>(actuator_.data()));
  }
  return blocks;
}

Eigen::Vector2d WindowSmoother::layout_body_m(int marker) const { return layout_m_.at(marker); }

TruckActuatorModel WindowSmoother::actuator() const {
  TruckActuatorModel model = options_.model.truck.actuator;
  model.throttle_gain_mps_per_unit = actuator_[kActThrottleGain];
  model.throttle_offset_mps = actuator_[kActThrottleOffset];
  model.steering_gain_radps_per_unit = actuator_[kActSteeringGain];
  model.steering_offset_radps = actuator_[kActSteeringOffset];
  return model;
}

Eigen::VectorXd WindowSmoother::newest_state() const {
  CHECK(!states_.empty());
  return Eigen::Map<const Eigen::VectorXd>(states_.back()->x, state_size());
}

void WindowSmoother::PredictFrom(const State& from, double time_s, double* next) const {
  const double dt_s = time_s - from.time_s;
  if (options_.model.kind == ProcessModelKind::kTruck) {
    const TruckModelOptions& truck = options_.model.truck;
    const std::optional<Controls> u =
        controls_.Delayed(from.time_s, truck.throttle_delay_s(), truck.steering_delay_s());
    const Controls c = u.value_or(Controls{});
    const double v = actuator_[kActThrottleGain] * c.u_throttle + actuator_[kActThrottleOffset];
    const double w = actuator_[kActSteeringGain] * c.u_steering + actuator_[kActSteeringOffset];
    PlanarKinematicsStep(from.x, v, w, dt_s, next);
  } else {
    UnicycleStep(from.x, dt_s, next);
  }
  next[kTruckYaw] = WrapAngleRad(next[kTruckYaw]);
}

void WindowSmoother::AddInitialPrior(State* state) {
  const int n = state_size();
  Eigen::VectorXd stddev(n);
  stddev.head<3>() << options_.init_position_stddev_m, options_.init_position_stddev_m,
      options_.init_yaw_stddev_rad;
  if (n == kUnicycleStateSize) {
    stddev[kUniV] = options_.init_speed_stddev_mps;
    stddev[kUniW] = options_.init_yaw_rate_stddev_radps;
  }
  std::vector<bool> is_angle(n, false);
  is_angle[kTruckYaw] = true;
  prior_id_ = problem_->AddResidualBlock(
      new MarginalizationPriorFactor({n}, Eigen::Map<Eigen::VectorXd>(state->x, n), is_angle,
                                     stddev.cwiseInverse().asDiagonal(), Eigen::VectorXd::Zero(n)),
      nullptr, state->x);
}

void WindowSmoother::AddState(double time_s, const Frame* frame) {
  const int n = state_size();
  auto state = std::make_unique<State>();
  state->time_s = time_s;
  if (frame != nullptr) {
    state->has_frame = true;
    state->frame = *frame;
  }
  if (states_.empty()) {
    PlanarPose pose;
    std::string error;
    CHECK(frame != nullptr && FitPlanarPose(body_, *frame, &pose, &error)) << error;
    state->x[kTruckX] = pose.x_m;
    state->x[kTruckY] = pose.y_m;
    state->x[kTruckYaw] = pose.yaw_rad;
  } else {
    State& previous = *states_.back();
    PredictFrom(previous, time_s, state->x);
    // Markers back after the prediction drifted away: warm-start at their fit.
    if (frame != nullptr && frame->NumSeen() >= 2) {
      PlanarPose pose;
      std::string error;
      if (FitPlanarPose(body_, *frame, &pose, &error) &&
          PlanarFitRmsM(body_, *frame, pose) < options_.outlier_gate_m) {
        const double jump_m =
            std::hypot(pose.x_m - state->x[kTruckX], pose.y_m - state->x[kTruckY]);
        if (jump_m > options_.reanchor_distance_m) {
          state->x[kTruckX] = pose.x_m;
          state->x[kTruckY] = pose.y_m;
          state->x[kTruckYaw] = pose.yaw_rad;
        }
      }
    }
  }
  std::copy(state->x, state->x + n, state->predicted);
  problem_->AddParameterBlock(state->x, n, state_manifold_.get());

  // Process factor from the previous state.
  if (!states_.empty()) {
    State& previous = *states_.back();
    const double dt_s = time_s - previous.time_s;
    if (options_.model.kind == ProcessModelKind::kTruck) {
      const TruckModelOptions& truck = options_.model.truck;
      const Controls c =
          controls_.Delayed(previous.time_s, truck.throttle_delay_s(), truck.steering_delay_s())
              .value_or(Controls{});
      const Eigen::Vector3d stddev(truck.speed_noise_m_per_sqrt_s * std::sqrt(dt_s),
                                   truck.lateral_noise_m_per_sqrt_s * std::sqrt(dt_s),
                                   truck.yaw_rate_noise_rad_per_sqrt_s * std::sqrt(dt_s));
      previous.process_to_next = problem_->AddResidualBlock(
          TruckProcessFactor::Create(c.u_throttle, c.u_steering, dt_s,
                                     SqrtInformationFromStddev<3>(stddev)),
          nullptr, previous.x, state->x, actuator_.data());
    } else {
      const UnicycleModelOptions& uni = options_.model.unicycle;
      // Diagonal approximation of the integrated random walks over dt: the
      // heading and along-track errors of an acceleration noise q grow as
      // q dt^1.5 / sqrt(3); the lateral slip as a white noise.
      const double integrated = std::pow(dt_s, 1.5) / std::sqrt(3.0);
      Eigen::Matrix<double, 5, 1> stddev;
      stddev << std::hypot(uni.linear_acceleration_noise_mps2_sqrt_s * integrated,
                           uni.lateral_noise_m_per_sqrt_s * std::sqrt(dt_s)),
          uni.lateral_noise_m_per_sqrt_s * std::sqrt(dt_s),
          uni.angular_acceleration_noise_radps2_sqrt_s * integrated,
          uni.linear_acceleration_noise_mps2_sqrt_s * std::sqrt(dt_s),
          uni.angular_acceleration_noise_radps2_sqrt_s * std::sqrt(dt_s);
      previous.process_to_next = problem_->AddResidualBlock(
          UnicycleProcessFactor::Create(dt_s, SqrtInformationFromStddev<5>(stddev)), nullptr,
          previous.x, state->x);
    }
  }

  // Observation factors for the markers seen.
  if (frame != nullptr) {
    const Eigen::Matrix2d sqrt_information =
        Eigen::Matrix2d::Identity() / options_.marker_noise_stddev_m;
    for (int i = 0; i < body_.num_markers(); ++i) {
      const std::optional<Eigen::Vector3d>& seen = frame->marker_world_m[i];
      if (!seen || !seen->allFinite()) continue;
      state->observation_ids.push_back(problem_->AddResidualBlock(
          MarkerObservationFactor::Create(seen->head<2>(), sqrt_information, n), loss_.get(),
          state->x, layout_m_[i].data()));
      state->observed_markers.push_back(i);
    }
  }
  states_.push_back(std::move(state));
  if (states_.size() == 1) AddInitialPrior(states_.back().get());
}

void WindowSmoother::MarginalizeOldest() {
  CHECK_GE(states_.size(), 2u);
  State& oldest = *states_[0];
  State& next = *states_[1];
  const int n = state_size();
  const std::vector<double*> globals = GlobalBlocks();
  DenseLayout layout;
  layout.Add(oldest.x, n);
  layout.Add(next.x, n);
  for (double* g : globals) layout.Add(g, problem_->ParameterBlockSize(g));
  const int dim = layout.dim();
  Eigen::MatrixXd information = Eigen::MatrixXd::Zero(dim, dim);
  Eigen::VectorXd gradient = Eigen::VectorXd::Zero(dim);
  if (prior_id_ != nullptr) {
    AccumulateResidualBlock(*problem_, prior_id_, layout, &information, &gradient, &scratch_, &scratch_blocks_);
  }
  for (ceres::ResidualBlockId id : oldest.observation_ids) {
    AccumulateResidualBlock(*problem_, id, layout, &information, &gradient, &scratch_, &scratch_blocks_);
  }
  if (oldest.process_to_next != nullptr) {
    AccumulateResidualBlock(*problem_, oldest.process_to_next, layout, &information, &gradient, &scratch_, &scratch_blocks_);
  }
  Eigen::MatrixXd information_kept;
  Eigen::VectorXd gradient_kept;
  SchurComplement(information, gradient, n, &information_kept, &gradient_kept);
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd r0;
  // The old prior goes with the oldest state (it depends on it).
  RemoveOldest();
  if (!FactorQuadraticCost(information_kept, gradient_kept, &jacobian, &r0)) return;
  std::vector<int> sizes;
  std::vector<double*> blocks;
  Eigen::VectorXd x0(dim - n);
  std::vector<bool> is_angle(dim - n, false);
  sizes.push_back(n);
  blocks.push_back(next.x);
  x0.head(n) = Eigen::Map<const Eigen::VectorXd>(next.x, n);
  is_angle[kTruckYaw] = true;
  int offset = n;
  for (double* g : globals) {
    const int size = problem_->ParameterBlockSize(g);
    sizes.push_back(size);
    blocks.push_back(g);
    x0.segment(offset, size) = Eigen::Map<const Eigen::VectorXd>(g, size);
    offset += size;
  }
  prior_id_ = problem_->AddResidualBlock(
      new MarginalizationPriorFactor(sizes, x0, is_angle, jacobian, r0), nullptr, blocks);
}

void WindowSmoother::RemoveOldest() {
  CHECK(!states_.empty());
  // Removing the block removes its observations, its process factor and the
  // prior that depends on it.
  problem_->RemoveParameterBlock(states_.front()->x);
  prior_id_ = nullptr;
  states_.pop_front();
}

bool WindowSmoother::ComputeNewestCovariance(Eigen::MatrixXd* covariance) const {
  // Eliminates s_0, s_1, ... in order on the banded system [s_k, s_k+1, globals]:
  // O(N) small dense steps (docs/formulation.md, "Covariance of the newest pose").
  const int n = state_size();
  const std::vector<double*> globals = GlobalBlocks();
  int num_global = 0;
  for (double* g : globals) num_global += problem_->ParameterBlockSize(g);
  Eigen::MatrixXd carry = Eigen::MatrixXd::Zero(n + num_global, n + num_global);
  {
    DenseLayout global_layout;
    for (double* g : globals) global_layout.Add(g, problem_->ParameterBlockSize(g));
    Eigen::MatrixXd global_information = Eigen::MatrixXd::Zero(num_global, num_global);
    for (ceres::ResidualBlockId id : global_factor_ids_) {
      AccumulateResidualBlock(*problem_, id, global_layout, &global_information, nullptr, &scratch_,
                              &scratch_blocks_);
    }
    carry.bottomRightCorner(num_global, num_global) = global_information;
  }
  const int count = static_cast<int>(states_.size());
  for (int k = 0; k < count; ++k) {
    const State& state = *states_[k];
    const bool last = k == count - 1;
    DenseLayout layout;
    layout.Add(state.x, n);
    if (!last) layout.Add(states_[k + 1]->x, n);
    for (double* g : globals) layout.Add(g, problem_->ParameterBlockSize(g));
    const int dim = layout.dim();
    Eigen::MatrixXd information = Eigen::MatrixXd::Zero(dim, dim);
    // The carried marginal information over [s_k, globals].
    const int g0 = last ? n : 2 * n;
    information.topLeftCorner(n, n) += carry.topLeftCorner(n, n);
    information.block(0, g0, n, num_global) += carry.topRightCorner(n, num_global);
    information.block(g0, 0, num_global, n) += carry.bottomLeftCorner(num_global, n);
    information.bottomRightCorner(num_global, num_global) +=
        carry.bottomRightCorner(num_global, num_global);
    if (k == 0 && prior_id_ != nullptr) {
      AccumulateResidualBlock(*problem_, prior_id_, layout, &information, nullptr, &scratch_, &scratch_blocks_);
    }
    for (ceres::ResidualBlockId id : state.observation_ids) {
      AccumulateResidualBlock(*problem_, id, layout, &information, nullptr, &scratch_, &scratch_blocks_);
    }
    if (last) {
      if (!information.allFinite()) return false;
      const Eigen::MatrixXd full = InverseSpd(information);
      *covariance = full.topLeftCorner(n, n);
      return covariance->allFinite() && covariance->diagonal().minCoeff() > 0.0;
    }
    AccumulateResidualBlock(*problem_, state.process_to_next, layout, &information, nullptr, &scratch_, &scratch_blocks_);
    // Eliminate s_k: carry = H_rr - H_rk H_kk^-1 H_kr over [s_k+1, globals].
    const int r = dim - n;
    const Eigen::MatrixXd h_kk_inverse = InverseSpd(information.topLeftCorner(n, n));
    const Eigen::MatrixXd gain = information.bottomLeftCorner(r, n).lazyProduct(h_kk_inverse);
    carry = information.bottomRightCorner(r, r);
    carry.noalias() -= gain.lazyProduct(information.topRightCorner(n, r));
  }
  return false;
}

bool WindowSmoother::NewestCovarianceByCeres(Eigen::MatrixXd* covariance) const {
  if (states_.empty()) return false;
  ceres::Covariance::Options options;
  options.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance ceres_covariance(options);
  const double* newest = states_.back()->x;
  const std::vector<std::pair<const double*, const double*>> blocks = {{newest, newest}};
  if (!ceres_covariance.Compute(blocks, problem_.get())) return false;
  const int n = state_size();
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> block(n, n);
  if (!ceres_covariance.GetCovarianceBlock(newest, newest, block.data())) return false;
  *covariance = block;
  return true;
}

Estimate WindowSmoother::MakeEstimate(const State& state, const double* x, const Frame* frame,
                                      bool overrun) {
  Estimate e;
  e.time_s = state.time_s;
  const int m = body_.num_markers();
  const double yaw = x[kTruckYaw];
  e.position_world_m = Eigen::Vector3d(x[kTruckX], x[kTruckY], 0.0);
  e.yaw_rad = WrapAngleRad(yaw);
  e.q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  double speed_mps = 0.0;
  if (options_.model.kind == ProcessModelKind::kUnicycle) {
    speed_mps = x[kUniV];
  } else {
    const TruckModelOptions& truck = options_.model.truck;
    const std::optional<Controls> u =
        controls_.Delayed(state.time_s, truck.throttle_delay_s(), truck.steering_delay_s());
    if (u) speed_mps = actuator_[kActThrottleGain] * u->u_throttle + actuator_[kActThrottleOffset];
  }
  e.velocity_world_mps = Eigen::Vector3d(speed_mps * std::cos(yaw), speed_mps * std::sin(yaw), 0.0);

  const Eigen::Rotation2Dd rotation(yaw);
  const Eigen::Vector2d position(x[kTruckX], x[kTruckY]);
  e.marker_world_m.resize(m);
  e.marker_source.assign(m, MarkerSource::kPredicted);
  int used = 0;
  for (int i = 0; i < m; ++i) {
    const Eigen::Vector2d predicted = rotation * layout_m_[i] + position;
    e.marker_world_m[i] = Eigen::Vector3d(predicted.x(), predicted.y(), body_.marker_body_m(i).z());
    if (frame == nullptr || !frame->marker_world_m[i]) continue;
    const Eigen::Vector3d& seen = *frame->marker_world_m[i];
    if (!seen.allFinite()) continue;
    if ((seen.head<2>() - predicted).norm() > options_.outlier_gate_m) {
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

Estimate WindowSmoother::Update(const std::vector<Frame>& frames, double tick_time_s) {
  const Clock::time_point start = Clock::now();
  const int m = body_.num_markers();
  for (const Frame& frame : frames) {
    CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), m)
        << "frame " << frame.frame_index << " does not hold the body's markers";
    if (frame.controls) controls_.Add(frame.time_s, *frame.controls);
  }
  const Frame* frame = frames.empty() ? nullptr : &frames.back();
  const double time_s = frame != nullptr ? frame->time_s : tick_time_s;
  WindowTickSummary summary;
  summary.overruns_so_far = total_overruns_;

  if (states_.empty()) {
    PlanarPose pose;
    std::string error;
    if (frame == nullptr || frame->NumSeen() < 2 || !FitPlanarPose(body_, *frame, &pose, &error)) {
      Estimate e;
      e.time_s = time_s;
      e.status = EstimateStatus::kUninitialized;
      SetMarkersSeenOnly(frame, body_.num_markers(), &e);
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
  if (options_.model.kind == ProcessModelKind::kTruck) {
    const TruckModelOptions& truck = options_.model.truck;
    controls_.DropBefore(states_.back()->time_s -
                         std::max(truck.throttle_delay_s(), truck.steering_delay_s()) - 1e-3);
  }
  State& newest = *states_.back();
  const Frame* newest_frame = newest.has_frame ? &newest.frame : nullptr;

  // Solve within the budget, warm-started at the previous solution plus the prediction.
  const int n = state_size();
  std::vector<double> saved;
  saved.reserve(states_.size() * n);
  for (const auto& s : states_) saved.insert(saved.end(), s->x, s->x + n);
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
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
  summary.preprocessor_ms = 1e3 * solver_summary.preprocessor_time_in_seconds;
  summary.linear_solver_ms = 1e3 * solver_summary.linear_solver_time_in_seconds;
  summary.evaluation_ms = 1e3 * (solver_summary.residual_evaluation_time_in_seconds +
                                 solver_summary.jacobian_evaluation_time_in_seconds);
  summary.initial_cost = solver_summary.initial_cost;
  summary.final_cost = solver_summary.final_cost;
  summary.window_states = static_cast<int>(states_.size());
  const bool usable = solver_summary.IsSolutionUsable();
  if (!usable) {
    // Keep the warm start (previous solution plus prediction) for the next tick.
    size_t index = 0;
    for (const auto& s : states_) {
      std::copy(saved.begin() + index, saved.begin() + index + n, s->x);
      index += n;
    }
  }
  const bool overrun = !usable || MsSince(start) > options_.max_solve_ms;
  summary.solved = !overrun;
  summary.overrun = overrun;
  if (overrun) ++total_overruns_;
  summary.overruns_so_far = total_overruns_;

  Estimate e = MakeEstimate(newest, overrun ? newest.predicted : newest.x, newest_frame, overrun);
  if (options_.compute_covariance) {
    const Clock::time_point covariance_start = Clock::now();
    Eigen::MatrixXd covariance;
    if (ComputeNewestCovariance(&covariance)) {
      e.pose_covariance = covariance.topLeftCorner<3, 3>();
      e.covariance_valid = true;
      summary.covariance_ok = true;
    }
    summary.covariance_ms = MsSince(covariance_start);
  }
  summary.tick_ms = MsSince(start);
  e.solve_us = 1e3 * summary.tick_ms;
  last_summary_ = summary;
  return e;
}

}  // namespace mocap
