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

// Every factor of the window is wrapped in a LinearizedFactor: it forwards to
// the factor and keeps a copy of the residuals and Jacobians of its last
// evaluation with Jacobians. Ceres evaluates the Jacobians of every residual
// block at the start of a solve and again at every accepted point, and the
// solution it returns is the last accepted point, so after a usable solve the
// copies are the linearisation at the solution: the newest-state covariance
// and the next tick's marginalization reuse them instead of evaluating every
// factor again. (After a failed solve the smoother restores the warm start and
// marks the copies stale; they are then re-evaluated on use.)
class LinearizedFactor : public ceres::CostFunction {
 public:
  explicit LinearizedFactor(ceres::CostFunction* factor) : factor_(factor) {
    set_num_residuals(factor_->num_residuals());
    *mutable_parameter_block_sizes() = factor_->parameter_block_sizes();
    int total = num_residuals();
    for (int32_t size : parameter_block_sizes()) {
      jacobian_offsets_.push_back(total);
      total += num_residuals() * size;
    }
    values_.assign(total, 0.0);
    jacobian_ptrs_.resize(jacobian_offsets_.size());
    for (size_t b = 0; b < jacobian_offsets_.size(); ++b) {
      jacobian_ptrs_[b] = values_.data() + jacobian_offsets_[b];
    }
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    if (!factor_->Evaluate(parameters, residuals, jacobians)) return false;
    if (jacobians == nullptr) return true;
    const int num_residuals = this->num_residuals();
    std::copy(residuals, residuals + num_residuals, values_.begin());
    for (size_t b = 0; b < jacobian_offsets_.size(); ++b) {
      if (jacobians[b] == nullptr) continue;  // a constant block
      const int size = num_residuals * parameter_block_sizes()[b];
      std::copy(jacobians[b], jacobians[b] + size, values_.begin() + jacobian_offsets_[b]);
    }
    return true;
  }

  // Evaluates again at `parameters` (all Jacobians) into the copies.
  bool Relinearize(double const* const* parameters) const {
    return factor_->Evaluate(parameters, values_.data(), jacobian_ptrs_.data());
  }
  const double* residuals() const { return values_.data(); }
  const double* jacobian(int block) const { return values_.data() + jacobian_offsets_[block]; }

 private:
  std::unique_ptr<ceres::CostFunction> factor_;
  std::vector<int> jacobian_offsets_;
  mutable std::vector<double> values_;  // residuals, then each block's row-major Jacobian
  mutable std::vector<double*> jacobian_ptrs_;
};

ceres::CostFunction* Linearized(ceres::CostFunction* factor) { return new LinearizedFactor(factor); }

// Where the parameter blocks of a small dense Gauss-Newton system start: the
// state s_k at 0, optionally s_k+1 at n, and the global blocks (layout,
// actuator) from global_offset on.
struct SystemLayout {
  struct Global {
    const double* block;
    int offset;  // within the globals
    int size;
  };
  const double* state = nullptr;
  const double* next_state = nullptr;
  int state_size = 0;
  int global_offset = 0;
  const std::vector<Global>* globals = nullptr;

  int dim() const {
    if (globals->empty()) return global_offset;
    return global_offset + globals->back().offset + globals->back().size;
  }
  // Offset of `block`, or -1 when it is not in the system.
  int Offset(const double* block) const {
    if (block == state) return 0;
    if (block == next_state) return state_size;
    for (const Global& g : *globals) {
      if (g.block == block) return global_offset + g.offset;
    }
    return -1;
  }
};

// Adds J^T J (and J^T r when gradient != nullptr) of one residual block to the
// dense system, from the block's linearisation (re-evaluated first when
// `relinearize`). A robust loss enters with its first-order (IRLS) weight
// sqrt(rho'(|r|^2)). Constant parameter blocks are skipped; every other block
// must be in the layout. blocks is reused between calls.
void AccumulateResidualBlock(const ceres::Problem& problem, ceres::ResidualBlockId id,
                             const SystemLayout& layout, bool relinearize,
                             Eigen::MatrixXd* information, Eigen::VectorXd* gradient,
                             std::vector<double*>* blocks) {
  const auto* factor =
      static_cast<const LinearizedFactor*>(problem.GetCostFunctionForResidualBlock(id));
  const ceres::LossFunction* loss = problem.GetLossFunctionForResidualBlock(id);
  problem.GetParameterBlocksForResidualBlock(id, blocks);
  if (relinearize) CHECK(factor->Relinearize(blocks->data())) << "a window factor failed to evaluate";
  const int num_blocks = static_cast<int>(blocks->size());
  const int num_residuals = factor->num_residuals();
  const std::vector<int32_t>& sizes = factor->parameter_block_sizes();
  using RowMajorMap =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  const Eigen::Map<const Eigen::VectorXd> r(factor->residuals(), num_residuals);
  // The IRLS weight enters both Jacobians of every product: weight^2 once.
  double weight2 = 1.0;
  if (loss != nullptr) {
    double rho[3];
    loss->Evaluate(r.squaredNorm(), rho);
    weight2 = std::max(rho[1], 0.0);
  }
  constexpr int kMaxBlocks = 16;
  CHECK_LE(num_blocks, kMaxBlocks);
  int offsets[kMaxBlocks];
  for (int b = 0; b < num_blocks; ++b) {
    offsets[b] = layout.Offset((*blocks)[b]);
    if (offsets[b] < 0) {
      CHECK(problem.IsParameterBlockConstant((*blocks)[b]))
          << "residual block reaches a parameter block outside the system";
    }
  }
  // Tiny blocks: coefficient-wise (lazy) products, no GEMM set-up, no temporaries.
  for (int a = 0; a < num_blocks; ++a) {
    if (offsets[a] < 0) continue;
    const RowMajorMap ja(factor->jacobian(a), num_residuals, sizes[a]);
    if (gradient != nullptr) {
      gradient->segment(offsets[a], sizes[a]).noalias() += weight2 * ja.transpose().lazyProduct(r);
    }
    for (int b = a; b < num_blocks; ++b) {
      if (offsets[b] < 0) continue;
      const RowMajorMap jb(factor->jacobian(b), num_residuals, sizes[b]);
      auto target = information->block(offsets[a], offsets[b], sizes[a], sizes[b]);
      target.noalias() += weight2 * ja.transpose().lazyProduct(jb);
      if (b != a) {
        information->block(offsets[b], offsets[a], sizes[b], sizes[a]).noalias() +=
            weight2 * jb.transpose().lazyProduct(ja);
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

// Ends a solve after a successful iteration whose step norm is at most
// max_step_norm (WindowSmootherOptions::converged_step_norm). Ceres' own
// function tolerance would need one or two more linear solves that only
// confirm the convergence.
class ConvergedStepCallback : public ceres::IterationCallback {
 public:
  explicit ConvergedStepCallback(double max_step_norm) : max_step_norm_(max_step_norm) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (summary.iteration > 0 && summary.step_is_successful &&
        summary.step_norm <= max_step_norm_) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const double max_step_norm_;
};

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
  if (!std::isfinite(converged_step_norm) || converged_step_norm < 0.0) {
    *error = "converged_step_norm must be >= 0, got " + std::to_string(converged_step_norm);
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

struct WindowSmoother::Linearization {
  // The global blocks (layout, then the actuator when estimated) and their
  // offsets within the globals of a dense system.
  std::vector<SystemLayout::Global> globals;
  int num_global = 0;
  // False when the factors' copies may not be the linearisation at the current
  // values (after a failed solve): they are then evaluated again on use.
  bool current = false;
  int actuator_offset = -1;  // of the actuator within the globals (-1: not estimated)
  // Work matrices of the marginalization and the covariance, reused (no
  // allocation once sized): a dense system, and the state-globals and
  // globals-globals blocks of the covariance's elimination.
  Eigen::MatrixXd information;
  Eigen::VectorXd gradient;
  Eigen::MatrixXd state_global, carry_state_global, next_state_global, gain_global, global_global;
  std::vector<double*> blocks;

  // The factor of `id` with its linearisation at the current values.
  const LinearizedFactor& Linearized(const ceres::Problem& problem,
                                     ceres::ResidualBlockId id) {
    const auto* factor =
        static_cast<const LinearizedFactor*>(problem.GetCostFunctionForResidualBlock(id));
    if (!current) {
      problem.GetParameterBlocksForResidualBlock(id, &blocks);
      CHECK(factor->Relinearize(blocks.data())) << "a window factor failed to evaluate";
    }
    return *factor;
  }

  SystemLayout Layout(const double* state, const double* next_state, int state_size) const {
    SystemLayout layout;
    layout.state = state;
    layout.next_state = next_state;
    layout.state_size = state_size;
    layout.global_offset = next_state != nullptr ? 2 * state_size : state_size;
    layout.globals = &globals;
    return layout;
  }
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
            Linearized(MarkerDistanceFactor::Create(distance_m, options_.distance_stddev_m)), nullptr,
            layout_m_[i].data(), layout_m_[j].data()));
      }
    }
  }
  std::vector<double*> layout_blocks;
  for (int i = 0; i < m; ++i) layout_blocks.push_back(layout_m_[i].data());
  global_factor_ids_.push_back(problem_->AddResidualBlock(
      Linearized(LayoutGaugeFactor::Create(layout0, options_.layout_gauge_stddev_m)), nullptr,
      layout_blocks));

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
          Linearized(ActuatorPriorFactor::Create(actuator_, SqrtInformationFromStddev<4>(stddev))),
          nullptr, actuator_.data()));
    } else {
      problem_->SetParameterBlockConstant(actuator_.data());
    }
  }
  linearization_ = std::make_unique<Linearization>();
  for (double* g : GlobalBlocks()) {
    const int size = problem_->ParameterBlockSize(g);
    if (g == actuator_.data()) linearization_->actuator_offset = linearization_->num_global;
    linearization_->globals.push_back({g, linearization_->num_global, size});
    linearization_->num_global += size;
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
      Linearized(new MarginalizationPriorFactor({n}, Eigen::Map<Eigen::VectorXd>(state->x, n),
                                                is_angle, stddev.cwiseInverse().asDiagonal(),
                                                Eigen::VectorXd::Zero(n))),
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
          Linearized(TruckProcessFactor::Create(c.u_throttle, c.u_steering, dt_s,
                                                SqrtInformationFromStddev<3>(stddev))),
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
          Linearized(UnicycleProcessFactor::Create(dt_s, SqrtInformationFromStddev<5>(stddev))),
          nullptr, previous.x, state->x);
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
          Linearized(MarkerObservationFactor::Create(seen->head<2>(), sqrt_information, n)),
          loss_.get(),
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
  Linearization& lin = *linearization_;
  const SystemLayout layout = lin.Layout(oldest.x, next.x, n);
  const int dim = layout.dim();
  lin.information.setZero(dim, dim);
  lin.gradient.setZero(dim);
  const bool relinearize = !lin.current;
  if (prior_id_ != nullptr) {
    AccumulateResidualBlock(*problem_, prior_id_, layout, relinearize, &lin.information,
                            &lin.gradient, &lin.blocks);
  }
  for (ceres::ResidualBlockId id : oldest.observation_ids) {
    AccumulateResidualBlock(*problem_, id, layout, relinearize, &lin.information, &lin.gradient,
                            &lin.blocks);
  }
  if (oldest.process_to_next != nullptr) {
    AccumulateResidualBlock(*problem_, oldest.process_to_next, layout, relinearize,
                            &lin.information, &lin.gradient, &lin.blocks);
  }
  Eigen::MatrixXd information_kept;
  Eigen::VectorXd gradient_kept;
  SchurComplement(lin.information, lin.gradient, n, &information_kept, &gradient_kept);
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
  for (const SystemLayout::Global& g : lin.globals) {
    sizes.push_back(g.size);
    blocks.push_back(const_cast<double*>(g.block));
    x0.segment(n + g.offset, g.size) = Eigen::Map<const Eigen::VectorXd>(g.block, g.size);
  }
  prior_id_ = problem_->AddResidualBlock(
      Linearized(new MarginalizationPriorFactor(sizes, x0, is_angle, jacobian, r0)), nullptr,
      blocks);
  // The new prior has no linearisation yet: it is evaluated by the next solve.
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
  return state_size() == kTruckStateSize ? NewestCovarianceOfSize<kTruckStateSize>(covariance)
                                         : NewestCovarianceOfSize<kUnicycleStateSize>(covariance);
}

template <int N>
bool WindowSmoother::NewestCovarianceOfSize(Eigen::MatrixXd* covariance) const {
  // Eliminates s_0, s_1, ... in order on the banded system [s_k, s_k+1, globals]:
  // O(N) small dense steps (docs/formulation.md, "Covariance of the newest pose"),
  // from the linearisation of the last solve. N: the state size (3 truck, 5
  // unicycle), so that the per-state blocks have fixed sizes; the process factor
  // has N residuals and the blocks (s_k, s_k+1[, actuator]).
  using MatrixN = Eigen::Matrix<double, N, N>;
  using StateJacobian = Eigen::Map<const Eigen::Matrix<double, N, N, Eigen::RowMajor>>;
  using ActuatorJacobian =
      Eigen::Map<const Eigen::Matrix<double, N, kActuatorParamSize, Eigen::RowMajor>>;
  using ObservationStateJacobian = Eigen::Map<const Eigen::Matrix<double, 2, N, Eigen::RowMajor>>;
  using ObservationLayoutJacobian = Eigen::Map<const Eigen::Matrix<double, 2, 2, Eigen::RowMajor>>;
  Linearization& lin = *linearization_;
  const int g = lin.num_global;
  const int a = lin.actuator_offset;
  // The information of s_k (h_ss), of s_k with the globals (state_global) and
  // of the globals (global_global), with everything before s_k eliminated.
  MatrixN h_ss = MatrixN::Zero();
  lin.state_global.setZero(N, g);
  lin.global_global.setZero(g, g);
  {
    // The global factors, and below the prior of s_0, through the generic
    // dense accumulation over [s_0, globals] (once per tick).
    const SystemLayout layout = lin.Layout(nullptr, nullptr, N);
    lin.information.setZero(N + g, N + g);
    for (ceres::ResidualBlockId id : global_factor_ids_) {
      AccumulateResidualBlock(*problem_, id, layout, !lin.current, &lin.information, nullptr,
                              &lin.blocks);
    }
    if (prior_id_ != nullptr) {
      AccumulateResidualBlock(*problem_, prior_id_, lin.Layout(states_.front()->x, nullptr, N),
                              !lin.current, &lin.information, nullptr, &lin.blocks);
    }
    h_ss = lin.information.topLeftCorner<N, N>();
    lin.state_global = lin.information.topRightCorner(N, g);
    lin.global_global = lin.information.bottomRightCorner(g, g);
  }
  const int count = static_cast<int>(states_.size());
  for (int k = 0; k < count; ++k) {
    const State& state = *states_[k];
    for (size_t j = 0; j < state.observation_ids.size(); ++j) {
      const ceres::ResidualBlockId id = state.observation_ids[j];
      const LinearizedFactor& factor = lin.Linearized(*problem_, id);
      const ceres::LossFunction* loss = problem_->GetLossFunctionForResidualBlock(id);
      double weight2 = 1.0;  // IRLS weight squared (AccumulateResidualBlock)
      if (loss != nullptr) {
        double rho[3];
        loss->Evaluate(Eigen::Map<const Eigen::Vector2d>(factor.residuals()).squaredNorm(), rho);
        weight2 = std::max(rho[1], 0.0);
      }
      const ObservationStateJacobian j_s(factor.jacobian(0));
      const ObservationLayoutJacobian j_l(factor.jacobian(1));
      const int l = lin.globals[state.observed_markers[j]].offset;
      h_ss.noalias() += weight2 * j_s.transpose() * j_s;
      lin.state_global.template middleCols<2>(l).noalias() += weight2 * j_s.transpose() * j_l;
      lin.global_global.template block<2, 2>(l, l).noalias() += weight2 * j_l.transpose() * j_l;
    }
    if (k == count - 1) break;
    // The process factor to s_k+1.
    const LinearizedFactor& process = lin.Linearized(*problem_, state.process_to_next);
    const StateJacobian j_k(process.jacobian(0));
    const StateJacobian j_k1(process.jacobian(1));
    h_ss.noalias() += j_k.transpose() * j_k;
    const MatrixN h_s_next = j_k.transpose() * j_k1;
    MatrixN h_next = j_k1.transpose() * j_k1;
    lin.next_state_global.setZero(N, g);
    if (a >= 0) {
      const ActuatorJacobian j_a(process.jacobian(2));
      lin.state_global.template middleCols<kActuatorParamSize>(a).noalias() +=
          j_k.transpose() * j_a;
      lin.next_state_global.template middleCols<kActuatorParamSize>(a).noalias() =
          j_k1.transpose() * j_a;
      lin.global_global.template block<kActuatorParamSize, kActuatorParamSize>(a, a).noalias() +=
          j_a.transpose() * j_a;
    }
    // Eliminate s_k: with K = H_ss^-1 [H_s,next, H_s,globals],
    //   H_next        -= H_s,next^T K_next,   H_next,globals -= H_s,next^T K_globals,
    //   H_globals     -= H_s,globals^T K_globals.
    const Eigen::LLT<MatrixN> llt(h_ss);
    MatrixN h_ss_inverse;
    if (llt.info() == Eigen::Success) {
      h_ss_inverse = llt.solve(MatrixN::Identity());
    } else {
      h_ss_inverse = SymmetricPseudoInverse(h_ss);
    }
    const MatrixN gain_next = h_ss_inverse * h_s_next;
    lin.gain_global.noalias() = h_ss_inverse * lin.state_global;
    h_next.noalias() -= h_s_next.transpose() * gain_next;
    lin.next_state_global.noalias() -= h_s_next.transpose() * lin.gain_global;
    lin.global_global.noalias() -= lin.state_global.transpose().lazyProduct(lin.gain_global);
    h_ss = h_next;
    lin.state_global.swap(lin.next_state_global);
  }
  // The newest state: invert the system over [s_newest, globals].
  Eigen::MatrixXd& information = lin.information;
  information.topLeftCorner<N, N>() = h_ss;
  information.topRightCorner(N, g) = lin.state_global;
  information.bottomLeftCorner(g, N) = lin.state_global.transpose();
  information.bottomRightCorner(g, g) = lin.global_global;
  if (!information.allFinite()) return false;
  const Eigen::MatrixXd full = InverseSpd(information);
  *covariance = full.topLeftCorner<N, N>();
  return covariance->allFinite() && covariance->diagonal().minCoeff() > 0.0;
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
  solver_options.jacobi_scaling = false;
  solver_options.function_tolerance = 1e-9;
  solver_options.gradient_tolerance = 1e-12;
  solver_options.parameter_tolerance = 1e-10;
  ConvergedStepCallback converged(options_.converged_step_norm);
  if (options_.converged_step_norm > 0.0) solver_options.callbacks.push_back(&converged);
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
  // A usable solve leaves every factor's copy at the solution (LinearizedFactor).
  linearization_->current = usable;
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
      // The whole unicycle state, for the two-filter smoother.
      if (state_size() == kUnicycleStateSize && covariance.rows() >= kUnicycleStateSize) {
        const double* x = overrun ? newest.predicted : newest.x;
        e.motion = Eigen::Vector2d(x[kUniV], x[kUniW]);
        e.state_covariance = covariance.topLeftCorner<kUnicycleStateSize, kUnicycleStateSize>();
      }
    }
    summary.covariance_ms = MsSince(covariance_start);
  }
  summary.tick_ms = MsSince(start);
  e.solve_us = 1e3 * summary.tick_ms;
  last_summary_ = summary;
  return e;
}

}  // namespace mocap
