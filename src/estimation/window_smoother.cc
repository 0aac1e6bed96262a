#include "mocap/estimation/window_smoother.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include <ceres/ceres.h>
#include <glog/logging.h>

#include "cost_functions/linearized_factor.h"
#include "cost_functions/marginalization_prior.h"
#include "cost_functions/marker_distance_factor.h"
#include "cost_functions/marker_observation_factor.h"
#include "cost_functions/process_factor.h"
#include "cost_functions/state_manifold.h"
#include "cost_functions/whitening.h"
#include "mocap/core/math.h"
#include "mocap/model/tangent_linearization.h"
#include "model_checks.h"

namespace mocap {

namespace {

constexpr double kMinStepS = 1e-6;  // ticks closer than this add no state

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

ceres::CostFunction* Linearized(ceres::CostFunction* factor) { return new LinearizedFactor(factor); }

// The IRLS weight squared, rho'(|r|^2), of a residual block under its loss
// (1 without one): a robust loss enters the Gauss-Newton system with its
// first-order weight.
double LossWeight2(const ceres::LossFunction* loss, double squared_norm) {
  if (loss == nullptr) return 1.0;
  double rho[3];
  loss->Evaluate(squared_norm, rho);
  return std::max(rho[1], 0.0);
}

// Where the parameter blocks of a small dense Gauss-Newton system start, in
// tangent coordinates: the state s_k at 0, optionally s_k+1 at n, and the
// global blocks (layout, model parameters) from global_offset on. States
// carry their PlusJacobian (ambient x tangent, row-major) unless the chart is
// Euclidean.
struct SystemLayout {
  struct Global {
    const double* block;
    int offset;  // within the globals
    int size;
  };
  const double* state = nullptr;
  const double* next_state = nullptr;
  const RowMajorMatrix* state_plus_jacobian = nullptr;
  const RowMajorMatrix* next_plus_jacobian = nullptr;
  int state_size = 0;  // tangent
  int global_offset = 0;
  const std::vector<Global>* globals = nullptr;

  int dim() const {
    if (globals->empty()) return global_offset;
    return global_offset + globals->back().offset + globals->back().size;
  }
  // Offset of `block` and its PlusJacobian (nullptr: identity), or -1.
  int Offset(const double* block, const RowMajorMatrix** plus_jacobian) const {
    *plus_jacobian = nullptr;
    if (block == state) {
      *plus_jacobian = state_plus_jacobian;
      return 0;
    }
    if (block == next_state) {
      *plus_jacobian = next_plus_jacobian;
      return state_size;
    }
    for (const Global& g : *globals) {
      if (g.block == block) return global_offset + g.offset;
    }
    return -1;
  }
};

// a b a^T for the small fixed-size blocks of the gate and the covariance
// (3 to 12 rows), by coefficient-based products: at these sizes the blocked
// product that Eigen takes once the three dimensions sum to more than 20
// spends more on packing than on arithmetic (measured: BM_WindowTickSolve,
// cv3d; bench/README.md).
template <class A, class B>
auto Congruence(const A& a, const B& b) {
  const auto ab = a.lazyProduct(b).eval();
  return ab.lazyProduct(a.transpose()).eval();
}

// H P H^T for a marker Jacobian H (kMarkerDim x kTangentSize): the marker map
// depends on the pose only (state_model.h), so H's columns past the pose are
// zero and the pose block of P is all that enters.
template <class Model, class MarkerJacobian, class Covariance>
auto MarkerCongruence(const MarkerJacobian& H, const Covariance& P) {
  constexpr int kPose = Model::kPoseTangentSize;
  return Congruence(H.template leftCols<kPose>(), P.template topLeftCorner<kPose, kPose>());
}

// Adds J^T J (and J^T r when gradient != nullptr) of one residual block to the
// dense system, from the block's linearisation (re-evaluated first when
// `relinearize`), in tangent coordinates. Constant parameter blocks are
// skipped; every other block must be in the layout.
void AccumulateResidualBlock(const ceres::Problem& problem, ceres::ResidualBlockId id,
                             const SystemLayout& layout, bool relinearize,
                             Eigen::MatrixXd* information, Eigen::VectorXd* gradient,
                             std::vector<double*>* blocks) {
  const auto* factor =
      static_cast<const LinearizedFactor*>(problem.GetCostFunctionForResidualBlock(id));
  problem.GetParameterBlocksForResidualBlock(id, blocks);
  if (relinearize) CHECK(factor->Relinearize(blocks->data())) << "a window factor failed to evaluate";
  const int num_blocks = static_cast<int>(blocks->size());
  const int num_residuals = factor->num_residuals();
  const std::vector<int32_t>& sizes = factor->parameter_block_sizes();
  const Eigen::Map<const Eigen::VectorXd> r(factor->residuals(), num_residuals);
  // The IRLS weight enters both Jacobians of every product: weight^2 once.
  const double weight2 = LossWeight2(problem.GetLossFunctionForResidualBlock(id), r.squaredNorm());
  constexpr int kMaxBlocks = 16;
  CHECK_LE(num_blocks, kMaxBlocks);
  int offsets[kMaxBlocks];
  RowMajorMatrix tangent[kMaxBlocks];
  for (int b = 0; b < num_blocks; ++b) {
    const RowMajorMatrix* plus_jacobian = nullptr;
    offsets[b] = layout.Offset((*blocks)[b], &plus_jacobian);
    if (offsets[b] < 0) {
      CHECK(problem.IsParameterBlockConstant((*blocks)[b]))
          << "residual block reaches a parameter block outside the system";
      continue;
    }
    const Eigen::Map<const RowMajorMatrix> ambient(factor->jacobian(b), num_residuals, sizes[b]);
    tangent[b] = plus_jacobian == nullptr ? RowMajorMatrix(ambient) : ambient * *plus_jacobian;
  }
  for (int a = 0; a < num_blocks; ++a) {
    if (offsets[a] < 0) continue;
    const RowMajorMatrix& ja = tangent[a];
    if (gradient != nullptr) {
      gradient->segment(offsets[a], ja.cols()).noalias() += weight2 * ja.transpose() * r;
    }
    for (int b = a; b < num_blocks; ++b) {
      if (offsets[b] < 0) continue;
      const RowMajorMatrix& jb = tangent[b];
      information->block(offsets[a], offsets[b], ja.cols(), jb.cols()).noalias() +=
          weight2 * ja.transpose() * jb;
      if (b != a) {
        information->block(offsets[b], offsets[a], jb.cols(), ja.cols()).noalias() +=
            weight2 * jb.transpose() * ja;
      }
    }
  }
}

// Inverse of a small symmetric positive (semi-)definite block: Cholesky, or the
// pseudo-inverse when it is singular.
template <typename Matrix>
Matrix InverseSpd(const Matrix& matrix) {
  const Eigen::LLT<Matrix> llt(matrix);
  if (llt.info() == Eigen::Success) {
    return llt.solve(Matrix::Identity(matrix.rows(), matrix.cols()));
  }
  return SymmetricPseudoInverse(matrix);
}

// Ends a solve after a successful iteration that shows the solve converged
// (WindowOptions::converged_step_norm, converged_relative_decrease): its step
// was at most max_step_norm, or its actual cost decrease was at least
// min_relative_decrease of the decrease its linearisation predicted (then the
// cost is quadratic where the step went, and the step, a Gauss-Newton step of
// that quadratic, landed at its minimum). Ceres' own function tolerance would
// need one or two more linear solves that only confirm the convergence.
class ConvergedStepCallback : public ceres::IterationCallback {
 public:
  ConvergedStepCallback(double max_step_norm, double min_relative_decrease)
      : max_step_norm_(max_step_norm), min_relative_decrease_(min_relative_decrease) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (summary.iteration == 0 || !summary.step_is_successful) return ceres::SOLVER_CONTINUE;
    if (summary.step_norm <= max_step_norm_) return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    if (min_relative_decrease_ > 0.0 && summary.relative_decrease >= min_relative_decrease_) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const double max_step_norm_;
  const double min_relative_decrease_;
};

}  // namespace

namespace {

// The flag names of an option's values, in one table per enum: ToString and
// the parse with its message both read it.
template <class Enum>
struct NamedValue {
  const char* name;
  Enum value;
};
constexpr NamedValue<RobustLossType> kRobustLossNames[] = {{"huber", RobustLossType::kHuber},
                                                          {"cauchy", RobustLossType::kCauchy}};
constexpr NamedValue<WindowSolve> kWindowSolveNames[] = {{"full", WindowSolve::kFull},
                                                        {"incremental", WindowSolve::kIncremental}};

template <class Enum, size_t N>
const char* NameOf(const NamedValue<Enum> (&names)[N], Enum value) {
  for (const NamedValue<Enum>& named : names) {
    if (named.value == value) return named.name;
  }
  return "unknown";
}

// "unknown <what> '<text>' (expected a, b or c)" when text names no value.
template <class Enum, size_t N>
bool ParseNamed(const NamedValue<Enum> (&names)[N], const char* what, const std::string& text,
                Enum* value, std::string* error) {
  std::string expected;
  for (size_t i = 0; i < N; ++i) {
    if (text == names[i].name) {
      *value = names[i].value;
      return true;
    }
    expected += std::string(i == 0 ? "" : (i + 1 == N ? " or " : ", ")) + names[i].name;
  }
  *error = std::string("unknown ") + what + " '" + text + "' (expected " + expected + ")";
  return false;
}

}  // namespace

const char* ToString(RobustLossType type) { return NameOf(kRobustLossNames, type); }

bool ParseRobustLossType(const std::string& text, RobustLossType* type, std::string* error) {
  return ParseNamed(kRobustLossNames, "robust loss", text, type, error);
}

const char* ToString(WindowSolve solve) { return NameOf(kWindowSolveNames, solve); }

bool ParseWindowSolve(const std::string& text, WindowSolve* solve, std::string* error) {
  return ParseNamed(kWindowSolveNames, "window solve", text, solve, error);
}

template <>
WindowOptions DefaultWindowOptions<TruckModel>() {
  return WindowOptions();
}
template <>
WindowOptions DefaultWindowOptions<UnicycleModel>() {
  return WindowOptions();
}
template <>
WindowOptions DefaultWindowOptions<ConstantVelocity3dModel>() {
  WindowOptions options;
  options.max_solve_ms = 10.0;
  options.refine_layout = false;
  options.init = ConstantVelocity3dModel::DefaultInitialUncertainty();
  options.reanchor_distance_m = 0.02;
  options.converged_relative_decrease = 0.99;
  options.gate_chi2 = 16.27;  // 3 dof, as the spatial EKF's
  return options;
}

template <>
WindowOptions DefaultWindowOptions<ConstantAcceleration3dModel>() {
  return DefaultWindowOptions<ConstantVelocity3dModel>();
}

bool WindowOptions::IsValid(std::string* error) const {
  if (window_ticks < 2) {
    *error = "window_ticks must be >= 2, got " + std::to_string(window_ticks);
    return false;
  }
  if (lag_ticks < 0 || lag_ticks >= window_ticks) {
    *error = "lag_ticks must be in [0, window_ticks - 1] = [0, " + std::to_string(window_ticks - 1) +
             "], got " + std::to_string(lag_ticks);
    return false;
  }
  if (window_solve == WindowSolve::kIncremental) {
    if (active_ticks < 2) {
      *error = "active_ticks must be >= 2, got " + std::to_string(active_ticks);
      return false;
    }
    if (!(resolve_step_m > 0.0) || !std::isfinite(resolve_step_m)) {
      *error = "resolve_step_m must be > 0, got " + std::to_string(resolve_step_m);
      return false;
    }
    if (!(resolve_uncertainty_ratio > 0.0) || !std::isfinite(resolve_uncertainty_ratio)) {
      *error = "resolve_uncertainty_ratio must be > 0, got " + std::to_string(resolve_uncertainty_ratio);
      return false;
    }
    if (shrink_ticks_per_tick < 1) {
      *error = "shrink_ticks_per_tick must be >= 1, got " + std::to_string(shrink_ticks_per_tick);
      return false;
    }
    if (resolve_max_ticks < 1) {
      *error = "resolve_max_ticks must be >= 1, got " + std::to_string(resolve_max_ticks);
      return false;
    }
    if (!use_prior) {
      *error = "the incremental window summarizes its stored states by the marginalization "
               "prior: it needs use_prior";
      return false;
    }
  }
  if (!std::isfinite(converged_step_norm) || converged_step_norm < 0.0) {
    *error = "converged_step_norm must be >= 0, got " + std::to_string(converged_step_norm);
    return false;
  }
  if (!(converged_relative_decrease >= 0.0 && converged_relative_decrease <= 1.0)) {
    *error = "converged_relative_decrease must be in [0, 1], got " +
             std::to_string(converged_relative_decrease);
    return false;
  }
  if (max_iterations < 1) {
    *error = "max_iterations must be >= 1, got " + std::to_string(max_iterations);
    return false;
  }
  const bool positive = CheckAllPositive(
      {
          {"max_solve_ms", max_solve_ms},
          {"marker_noise_stddev_m", marker_noise_stddev_m},
          {"loss_scale_m", loss_scale_m},
          {"outlier_gate_m", outlier_gate_m},
          {"distance_stddev_m", distance_stddev_m},
          {"layout_gauge_stddev_m", layout_gauge_stddev_m},
          {"reanchor_distance_m", reanchor_distance_m},
          {"lost_timeout_s", lost_timeout_s},
          {"gate_chi2", gate_chi2},
          {"gate_agree_fit_rms_m", gate_agree_fit_rms_m},
      },
      "", error);
  if (!positive) return false;
  if (gate_readmit_after_ticks < 1) {
    *error = "gate_readmit_after_ticks must be >= 1, got " + std::to_string(gate_readmit_after_ticks);
    return false;
  }
  if (!(layout_random_walk_m_per_sqrt_s >= 0.0) || !std::isfinite(layout_random_walk_m_per_sqrt_s)) {
    *error = "layout_random_walk_m_per_sqrt_s must be >= 0, got " +
             std::to_string(layout_random_walk_m_per_sqrt_s);
    return false;
  }
  if (!process_noise_level.IsValid(error)) return false;
  return init.IsValid(error);
}

// The data of a MarginalizationPrior over [state, globals] (the initial prior:
// no globals), kept to build it again.
template <class Model>
struct WindowSmoother<Model>::EntryPrior {
  double x0_state[kStateSize] = {};
  std::vector<int> extra_sizes;
  std::vector<double*> extra_blocks;
  Eigen::VectorXd x0_extra;
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd r0;
};

template <class Model>
struct WindowSmoother<Model>::State {
  double time_s = 0.0;
  double x[kStateSize] = {};
  double predicted[kStateSize] = {};  // the warm start
  std::vector<ceres::ResidualBlockId> observation_ids;
  std::vector<int> observed_markers;
  std::vector<int> gated_markers;  // seen but kept out of the problem by the gate
  ceres::ResidualBlockId process_to_next = nullptr;
  // The process factor's input and step (to put a stored state back).
  typename Model::StepInput input_to_next;
  double dt_to_next_s = 0.0;
  double process_level = 1.0;  // the factor on the factor's covariance
  // kIncremental: the prior this state had as the oldest state of the problem.
  std::unique_ptr<EntryPrior> entry_prior;
  bool has_frame = false;
  Frame frame;
  // The state of a tick's newest frame (every state with newest_frame_only);
  // the others are the states of the earlier frames of a tick.
  bool ends_tick = false;
  double last_used_before_s = 0.0;  // the newest time a marker was used before this state
};

template <class Model>
struct WindowSmoother<Model>::Linearization {
  // The global blocks in the system (the refined layout, then the estimated
  // model parameters) and their offsets within the globals of a dense system;
  // layout_offset[i] is marker i's (-1 when the layout is held constant).
  std::vector<typename SystemLayout::Global> globals;
  std::vector<int> layout_offset;
  int num_global = 0;
  int param_offset = -1;  // of the model parameters within the globals (-1: not estimated)
  // False when the factors' copies may not be the linearisation at the current
  // values (after a failed solve): they are then evaluated again on use.
  bool current = false;
  // Work matrices of the marginalization and the covariance, reused (no
  // allocation once sized): a dense system, and the state-globals and
  // globals-globals blocks of the covariance's elimination.
  Eigen::MatrixXd information;
  Eigen::VectorXd gradient;
  Eigen::MatrixXd state_global, next_state_global, gain_global, global_global;
  Eigen::MatrixXd back_state_global;  // the backward pass of a lagged state's covariance
  std::vector<double*> blocks;
  // PlusJacobians of the states, when the chart is not Euclidean.
  RowMajorMatrix plus_jacobian, next_plus_jacobian;

  // The factor of `id` with its linearisation at the current values.
  const LinearizedFactor& Linearized(const ceres::Problem& problem, ceres::ResidualBlockId id) {
    const auto* factor =
        static_cast<const LinearizedFactor*>(problem.GetCostFunctionForResidualBlock(id));
    if (!current) {
      problem.GetParameterBlocksForResidualBlock(id, &blocks);
      CHECK(factor->Relinearize(blocks.data())) << "a window factor failed to evaluate";
    }
    return *factor;
  }

  SystemLayout Layout(const double* state, const double* next_state) const {
    SystemLayout layout;
    layout.state = state;
    layout.next_state = next_state;
    layout.state_size = kTangentSize;
    layout.global_offset = next_state != nullptr ? 2 * kTangentSize : kTangentSize;
    layout.globals = &globals;
    if constexpr (!Model::kEuclideanChart) {
      layout.state_plus_jacobian = &plus_jacobian;
      layout.next_plus_jacobian = &next_plus_jacobian;
    }
    return layout;
  }
};

template <class Model>
std::unique_ptr<WindowSmoother<Model>> WindowSmoother<Model>::Create(const Options& options,
                                                                     const RigidBody& body,
                                                                     std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (!CheckBodyAndModel<Model>("the window smoother", body, options.model, error)) {
    return nullptr;
  }
  if (options.refine_layout && !LayoutGaugeFactorOf<kMarkerDim>::CanHold(body.LayoutHead<kMarkerDim>())) {
    *error = kMarkerDim == 3 ? "window: refine_layout needs a layout whose markers are not collinear"
                             : "window: refine_layout needs a layout of distinct markers";
    return nullptr;
  }
  return std::unique_ptr<WindowSmoother>(new WindowSmoother(options, body));
}

template <class Model>
WindowSmoother<Model>::WindowSmoother(const Options& options, const RigidBody& body)
    : options_(options), body_(body), level_(options.process_noise_level),
      lagged_(options.lag_ticks) {
  ceres::Problem::Options problem_options;
  problem_options.enable_fast_removal = true;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_ = std::make_unique<ceres::Problem>(problem_options);
  state_manifold_ = std::make_unique<StateManifold<Model>>();
  const double scale = options_.loss_scale_m / options_.marker_noise_stddev_m;  // whitened units
  if (options_.use_robust_loss) {
    if (options_.loss_type == RobustLossType::kHuber) {
      loss_ = std::make_unique<ceres::HuberLoss>(scale);
    } else {
      loss_ = std::make_unique<ceres::CauchyLoss>(scale);
    }
  }
  AddLayoutAndParamBlocks();
  last_observed_time_s_.assign(body_.num_markers(), -std::numeric_limits<double>::infinity());
  for (int i = 0; i < body_.num_markers(); ++i) {
    body_radius_m_ =
        std::max(body_radius_m_, body_.marker_body_m(i).template head<kMarkerDim>().norm());
  }
}

template <class Model>
void WindowSmoother<Model>::AddLayoutAndParamBlocks() {
  // The layout blocks, with the distance factors and the gauge when refined.
  const int m = body_.num_markers();
  layout_m_.resize(m);  // sized once: the blocks are never reallocated
  for (int i = 0; i < m; ++i) {
    layout_m_[i] = body_.marker_body_m(i).template head<kMarkerDim>();
    problem_->AddParameterBlock(layout_m_[i].data(), kMarkerDim);
    if (!options_.refine_layout) problem_->SetParameterBlockConstant(layout_m_[i].data());
  }
  if (options_.refine_layout) {
    const std::vector<MarkerVector> layout0 = layout_m_;
    if (options_.use_distance_factors) {
      for (int i = 0; i < m; ++i) {
        for (int j = i + 1; j < m; ++j) {
          const double distance_m = (layout0[i] - layout0[j]).norm();
          global_factor_ids_.push_back(problem_->AddResidualBlock(
              Linearized(MarkerDistanceFactorOf<kMarkerDim>::Create(distance_m,
                                                                    options_.distance_stddev_m)),
              nullptr, layout_m_[i].data(), layout_m_[j].data()));
        }
      }
    }
    std::vector<double*> layout_blocks;
    for (int i = 0; i < m; ++i) layout_blocks.push_back(layout_m_[i].data());
    global_factor_ids_.push_back(problem_->AddResidualBlock(
        Linearized(LayoutGaugeFactorOf<kMarkerDim>::Create(layout0, options_.layout_gauge_stddev_m)),
        nullptr, layout_blocks));
  }

  // The model's parameter block (the truck's actuator model).
  if constexpr (kParamSize > 0) {
    Model::InitialParams(options_.model, params_.data());
    problem_->AddParameterBlock(params_.data(), kParamSize);
    if (Model::EstimateParams(options_.model)) {
      global_factor_ids_.push_back(problem_->AddResidualBlock(
          Linearized(ParameterPriorFactor<kParamSize>::Create(
              params_, SqrtInformationFromStddev<kParamSize>(
                           Model::ParamsPriorStddev(options_.model)))),
          nullptr, params_.data()));
    } else {
      problem_->SetParameterBlockConstant(params_.data());
    }
  }

  linearization_ = std::make_unique<Linearization>();
  Linearization& lin = *linearization_;
  lin.layout_offset.assign(m, -1);
  if (options_.refine_layout) {
    for (int i = 0; i < m; ++i) {
      lin.layout_offset[i] = lin.num_global;
      lin.globals.push_back({layout_m_[i].data(), lin.num_global, kMarkerDim});
      lin.num_global += kMarkerDim;
    }
  }
  if constexpr (kParamSize > 0) {
    if (Model::EstimateParams(options_.model)) {
      lin.param_offset = lin.num_global;
      lin.globals.push_back({params_.data(), lin.num_global, kParamSize});
      lin.num_global += kParamSize;
    }
  }
}

template <class Model>
WindowSmoother<Model>::~WindowSmoother() {
  // The problem refers to the loss and the manifold (not owned): destroy it first.
  problem_.reset();
}

template <class Model>
typename WindowSmoother<Model>::StateVector WindowSmoother<Model>::newest_state() const {
  CHECK(!states_.empty());
  return Eigen::Map<const StateVector>(states_.back()->x);
}

template <class Model>
typename WindowSmoother<Model>::MarkerVector WindowSmoother<Model>::layout_body_m(
    int marker) const {
  return layout_m_.at(marker);
}

template <class Model>
RigidBody WindowSmoother<Model>::layout() const {
  if (!options_.refine_layout) return body_;
  std::vector<Eigen::Vector3d> points = body_.markers_body_m();
  for (size_t i = 0; i < points.size(); ++i) points[i].template head<kMarkerDim>() = layout_m_[i];
  RigidBody body;
  std::string error;
  CHECK(RigidBody::FromLayout(body_.labels(), points, &body, &error)) << error;
  return body;
}

template <class Model>
Eigen::Vector3d WindowSmoother<Model>::MarkerWorld(const double* x, int marker) const {
  Eigen::Vector3d world = body_.marker_body_m(marker);  // planar: the height stays the body's
  Model::MarkerWorld(x, layout_m_[marker].data(), world.data());
  return world;
}

template <class Model>
void WindowSmoother<Model>::AddInitialPrior(State* state) {
  if (options_.window_solve == WindowSolve::kIncremental) {
    // The same prior as MarginalizationPrior::Initial, kept.
    auto entry = std::make_unique<EntryPrior>();
    std::copy(state->x, state->x + kStateSize, entry->x0_state);
    entry->jacobian = Model::InitialStddev(options_.init).cwiseInverse().asDiagonal();
    entry->r0 = Eigen::VectorXd::Zero(kTangentSize);
    state->entry_prior = std::move(entry);
    AddEntryPrior(state);
    return;
  }
  prior_id_ = problem_->AddResidualBlock(
      Linearized(MarginalizationPrior<Model>::Initial(state->x,
                                                      Model::InitialStddev(options_.init))),
      nullptr, state->x);
}

template <class Model>
void WindowSmoother<Model>::AddEntryPrior(State* state) {
  const EntryPrior& entry = *state->entry_prior;
  std::vector<double*> blocks = {state->x};
  blocks.insert(blocks.end(), entry.extra_blocks.begin(), entry.extra_blocks.end());
  prior_id_ = problem_->AddResidualBlock(
      Linearized(new MarginalizationPrior<Model>(entry.x0_state, entry.extra_sizes, entry.x0_extra,
                                                 entry.jacobian, entry.r0)),
      nullptr, blocks);
}

template <class Model>
void WindowSmoother<Model>::AddProcessFactor(State* from, State* to) {
  from->input_to_next = Model::InputAt(controls_, options_.model, from->time_s);
  from->dt_to_next_s = to->time_s - from->time_s;
  from->process_level = level_.level();
  if (options_.process_noise_level.enabled) {
    level_.Predict(from->time_s, from->dt_to_next_s,
                   [this](const StateVector& x, double t_s, double dt_s, StateVector* next,
                          TangentMatrix* F, TangentMatrix* Q) {
                     TangentLinearization<Model>::Step(
                         x.data(), params_.data(), Model::InputAt(controls_, options_.model, t_s),
                         options_.model, dt_s, next->data(), F, Q);
                   });
  }
  AttachProcessFactor(from, to);
}

template <class Model>
void WindowSmoother<Model>::AttachProcessFactor(State* from, State* to) {
  const double dt_s = from->dt_to_next_s;
  ceres::CostFunction* process = Linearized(ProcessFactor<Model>::Create(
      from->input_to_next, dt_s,
      ProcessSqrtInformation<Model>(options_.model, dt_s) / std::sqrt(from->process_level)));
  if constexpr (kParamSize > 0) {
    from->process_to_next =
        problem_->AddResidualBlock(process, nullptr, from->x, to->x, params_.data());
  } else {
    from->process_to_next = problem_->AddResidualBlock(process, nullptr, from->x, to->x);
  }
}

template <class Model>
void WindowSmoother<Model>::AddState(double time_s, const Frame* frame) {
  auto state = std::make_unique<State>();
  state->time_s = time_s;
  state->last_used_before_s = states_.empty() ? time_s : last_used_time_s_;
  if (frame != nullptr) {
    state->has_frame = true;
    state->frame = *frame;
  }
  double fit[kStateSize];
  double fit_rms_m = 0.0;
  std::string error;
  const bool fitted = frame != nullptr && frame->NumSeen() >= Model::kMinMarkersForFit &&
                      Model::FitPose(layout(), *frame, fit, &fit_rms_m, &error);
  bool reanchored = false;
  if (states_.empty()) {
    CHECK(fitted) << error;
    std::copy(fit, fit + kStateSize, state->x);
  } else {
    const State& previous = *states_.back();
    Model::Predict(previous.x, params_.data(),
                   Model::InputAt(controls_, options_.model, previous.time_s),
                   time_s - previous.time_s, state->x);
    // Markers back after the prediction drifted away: warm-start at their fit.
    if (fitted && fit_rms_m < options_.outlier_gate_m &&
        Model::PositionDistanceM(fit, state->x) > options_.reanchor_distance_m) {
      Model::SetPose(fit, state->x);
      reanchored = true;
    }
  }
  std::copy(state->x, state->x + kStateSize, state->predicted);
  problem_->AddParameterBlock(state->x, kStateSize, state_manifold_.get());

  // Process factor from the previous state.
  if (!states_.empty()) AddProcessFactor(states_.back().get(), state.get());

  // Observation factors for the markers seen (and admitted by the gate).
  if (frame != nullptr) {
    std::vector<int> admitted;
    if (options_.use_gate && !states_.empty()) {
      admitted = GateMarkers(*states_.back(), state.get(), *frame, fitted, fit_rms_m, reanchored);
    } else {
      for (int i = 0; i < body_.num_markers(); ++i) {
        const std::optional<Eigen::Vector3d>& seen = frame->marker_world_m[i];
        if (seen && seen->allFinite()) admitted.push_back(i);
      }
    }
    // kIncremental: a marker that no active state observed (back after an
    // occlusion longer than the active part): the stored states are solved
    // again with it.
    if (options_.window_solve == WindowSolve::kIncremental && !stored_.empty()) {
      for (int i : admitted) {
        if (last_observed_time_s_[i] < states_.front()->time_s - kMinStepS) resolve_this_tick_ = true;
      }
    }
    for (int i : admitted) AddObservation(state.get(), i);
  }
  states_.push_back(std::move(state));
  if (states_.size() == 1) AddInitialPrior(states_.back().get());
}

template <class Model>
void WindowSmoother<Model>::AddObservation(State* state, int marker) {
  const typename MarkerObservationFactor<Model>::SqrtInformation sqrt_information =
      MarkerObservationFactor<Model>::SqrtInformation::Identity() / options_.marker_noise_stddev_m;
  const Eigen::Vector3d& seen = *state->frame.marker_world_m[marker];
  state->observation_ids.push_back(problem_->AddResidualBlock(
      Linearized(MarkerObservationFactor<Model>::Create(seen.template head<kMarkerDim>(),
                                                        sqrt_information)),
      loss_.get(), state->x, layout_m_[marker].data()));
  state->observed_markers.push_back(marker);
  last_observed_time_s_[marker] = std::max(last_observed_time_s_[marker], state->time_s);
}

template <class Model>
std::vector<int> WindowSmoother<Model>::GateMarkers(const State& previous, State* state,
                                                    const Frame& frame, bool fitted,
                                                    double fit_rms_m, bool reanchored) {
  using MarkerMatrix = Eigen::Matrix<double, kMarkerDim, kMarkerDim>;
  using MarkerJacobian = Eigen::Matrix<double, kMarkerDim, kTangentSize>;
  std::vector<int> seen;
  for (int i = 0; i < body_.num_markers(); ++i) {
    if (frame.marker_world_m[i] && frame.marker_world_m[i]->allFinite()) seen.push_back(i);
  }
  // The predicted covariance of the new state: F P F^T + Q from the previous
  // one's (the same process step as the EKF's and the window's factor).
  const bool have_covariance =
      gate_covariance_valid_ && std::abs(gate_covariance_time_s_ - previous.time_s) < kMinStepS;
  gate_covariance_valid_ = false;
  if (!have_covariance) return seen;  // nothing to gate against: admit all
  const double dt_s = state->time_s - previous.time_s;
  double next[kStateSize];
  TangentMatrix F, Q;
  TangentLinearization<Model>::Step(previous.x, params_.data(),
                                    Model::InputAt(controls_, options_.model, previous.time_s),
                                    options_.model, dt_s, next, &F, &Q);
  TangentMatrix P = Congruence(F, gate_covariance_) + previous.process_level * Q;
  const double r = options_.marker_noise_stddev_m * options_.marker_noise_stddev_m;
  const MarkerMatrix R = r * MarkerMatrix::Identity();
  std::vector<int> admitted;
  // Gated at the prediction without the warm start (`next`: the process model's mean).
  for (int i : seen) {
    MarkerVector z;
    MarkerJacobian H;
    TangentLinearization<Model>::Marker(next, layout_m_[i].data(), &z, &H);
    const MarkerVector innovation = frame.marker_world_m[i]->template head<kMarkerDim>() - z;
    const MarkerMatrix S = MarkerCongruence<Model>(H, P) + R;
    const double d2 = innovation.dot(S.ldlt().solve(innovation));
    if (d2 <= options_.gate_chi2) {
      admitted.push_back(i);
    } else {
      state->gated_markers.push_back(i);
    }
  }
  const bool some_gated = !state->gated_markers.empty();
  const bool all_gated = some_gated && admitted.empty();
  consecutive_all_gated_ticks_ = all_gated ? consecutive_all_gated_ticks_ + 1 : 0;
  // The markers agree with each other but not with the prediction (the state
  // drifted, as the EKF's re-anchoring), or the model lost them: admit all.
  const bool agree = fitted && fit_rms_m < options_.gate_agree_fit_rms_m;
  if (some_gated && (reanchored || agree ||
                     consecutive_all_gated_ticks_ >= options_.gate_readmit_after_ticks)) {
    ++total_gate_reanchors_;
    consecutive_all_gated_ticks_ = 0;
    state->gated_markers.clear();
    admitted = seen;
  }
  total_gated_ += static_cast<int>(state->gated_markers.size());
  // The covariance of the new state after the admitted markers (the filter's
  // update, for a further state of the same tick; a solve replaces it).
  for (int i : admitted) {
    MarkerVector z;
    MarkerJacobian H;
    TangentLinearization<Model>::Marker(next, layout_m_[i].data(), &z, &H);
    const MarkerMatrix S = MarkerCongruence<Model>(H, P) + R;
    const MarkerJacobian HP =
        H.template leftCols<Model::kPoseTangentSize>().lazyProduct(
            P.template topRows<Model::kPoseTangentSize>());
    const Eigen::Matrix<double, kTangentSize, kMarkerDim> K = S.ldlt().solve(HP).transpose();
    P = (P - K.lazyProduct(HP)).eval();
  }
  gate_covariance_ = 0.5 * (P + P.transpose());
  gate_covariance_valid_ = true;
  gate_covariance_time_s_ = state->time_s;
  return admitted;
}

template <class Model>
bool WindowSmoother<Model>::RevisitGate() {
  if (!options_.use_gate || !options_.gate_revisit || !gate_covariance_valid_ ||
      states_.empty() ||
      std::abs(gate_covariance_time_s_ - states_.back()->time_s) >= kMinStepS) {
    return false;
  }
  using MarkerMatrix = Eigen::Matrix<double, kMarkerDim, kMarkerDim>;
  using MarkerJacobian = Eigen::Matrix<double, kMarkerDim, kTangentSize>;
  const double r = options_.marker_noise_stddev_m * options_.marker_noise_stddev_m;
  const MarkerMatrix R = r * MarkerMatrix::Identity();
  // d2 of marker i of `state` at its current solution, against the newest
  // state's covariance, which stands in for each state's own: an
  // approximation (a smoothed state between seen ones has a smaller one, a
  // state next to a gap a larger one).
  auto distance2 = [&](const State& state, int i) {
    MarkerVector z;
    MarkerJacobian H;
    TangentLinearization<Model>::Marker(state.x, layout_m_[i].data(), &z, &H);
    const MarkerVector residual = state.frame.marker_world_m[i]->template head<kMarkerDim>() - z;
    const MarkerMatrix S = MarkerCongruence<Model>(H, gate_covariance_) + R;
    return residual.dot(S.ldlt().solve(residual));
  };
  bool changed = false;
  for (const auto& state_ptr : states_) {
    State& state = *state_ptr;
    // Admitted ones that now fail: out (a state may lose every marker; its
    // process factors then carry it).
    for (size_t j = 0; j < state.observed_markers.size();) {
      if (distance2(state, state.observed_markers[j]) <= options_.gate_chi2) {
        ++j;
        continue;
      }
      problem_->RemoveResidualBlock(state.observation_ids[j]);
      state.gated_markers.push_back(state.observed_markers[j]);
      state.observation_ids.erase(state.observation_ids.begin() + j);
      state.observed_markers.erase(state.observed_markers.begin() + j);
      ++total_dropped_;
      changed = true;
    }
    // Gated ones that now pass: in.
    for (size_t j = 0; j < state.gated_markers.size();) {
      const int i = state.gated_markers[j];
      if (distance2(state, i) > options_.gate_chi2) {
        ++j;
        continue;
      }
      AddObservation(&state, i);
      state.gated_markers.erase(state.gated_markers.begin() + j);
      ++total_readmitted_;
      changed = true;
    }
  }
  return changed;
}

template <class Model>
void WindowSmoother<Model>::MarginalizeOldest() {
  CHECK_GE(states_.size(), 2u);
  State& oldest = *states_[0];
  State& next = *states_[1];
  const int n = kTangentSize;
  Linearization& lin = *linearization_;
  if constexpr (!Model::kEuclideanChart) {
    lin.plus_jacobian.resize(kStateSize, kTangentSize);
    lin.next_plus_jacobian.resize(kStateSize, kTangentSize);
    state_manifold_->PlusJacobian(oldest.x, lin.plus_jacobian.data());
    state_manifold_->PlusJacobian(next.x, lin.next_plus_jacobian.data());
  }
  const SystemLayout layout = lin.Layout(oldest.x, next.x);
  const int dim = layout.dim();
  lin.information.setZero(dim, dim);
  lin.gradient.setZero(dim);
  const bool relinearize = !lin.current;
  if (prior_id_ != nullptr) {
    // A prior made since the last solve (every frame: a tick's states leave
    // one after the other) has no linearisation copy yet: evaluate it.
    AccumulateResidualBlock(*problem_, prior_id_, layout, relinearize || prior_unevaluated_,
                            &lin.information, &lin.gradient, &lin.blocks);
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
  AddGlobalRandomWalk(next.time_s - oldest.time_s, oldest.process_level, &information_kept,
                      &gradient_kept);
  prior_global_information_ = information_kept.bottomRightCorner(lin.num_global, lin.num_global);
  RemoveOldest();  // the old prior goes with the oldest state
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd r0;
  if (!FactorQuadraticCost(information_kept, gradient_kept, &jacobian, &r0)) {
    next.entry_prior.reset();  // no prior (as the full window then goes on)
    return;
  }
  std::vector<int> extra_sizes;
  std::vector<double*> blocks = {next.x};
  Eigen::VectorXd x0_extra(lin.num_global);
  for (const typename SystemLayout::Global& g : lin.globals) {
    extra_sizes.push_back(g.size);
    blocks.push_back(const_cast<double*>(g.block));
    x0_extra.segment(g.offset, g.size) = Eigen::Map<const Eigen::VectorXd>(g.block, g.size);
  }
  if (options_.window_solve == WindowSolve::kIncremental) {
    auto entry = std::make_unique<EntryPrior>();
    std::copy(next.x, next.x + kStateSize, entry->x0_state);
    entry->extra_sizes = extra_sizes;
    entry->extra_blocks.assign(blocks.begin() + 1, blocks.end());
    entry->x0_extra = x0_extra;
    entry->jacobian = jacobian;
    entry->r0 = r0;
    next.entry_prior = std::move(entry);
  }
  prior_id_ = problem_->AddResidualBlock(
      Linearized(new MarginalizationPrior<Model>(next.x, extra_sizes, x0_extra, jacobian, r0)),
      nullptr, blocks);
  // The new prior has no linearisation yet: it is evaluated by the next solve
  // (or by the next marginalization, if that comes first).
  prior_unevaluated_ = true;
}

template <class Model>
void WindowSmoother<Model>::AddGlobalRandomWalk(double dt_s, double process_level,
                                                Eigen::MatrixXd* information,
                                                Eigen::VectorXd* gradient) const {
  // The kept system is over [s, g] (g the globals, at their current values,
  // which are also the new prior's linearisation point). A random walk
  // g' = g + w, w ~ N(0, S), S = diag(q^2) dt, is the factor
  // S^-1/2 (g' - g) with a zero residual there; the old g of the walking
  // coordinates is then eliminated (Schur complement) from
  //   [g_old | s, g'] : [[H_gg + S^-1, (H_g,rest ; -S^-1)], ...],
  // which leaves the covariance of g' = that of g plus S (docs/formulation.md,
  // "Random walk of the persistent blocks").
  const Linearization& lin = *linearization_;
  const int k = static_cast<int>(information->rows());
  const int first_global = k - lin.num_global;
  Eigen::VectorXd variance_rate = Eigen::VectorXd::Zero(k);  // q^2 per kept coordinate
  const double layout_q2 = options_.layout_random_walk_m_per_sqrt_s *
                           options_.layout_random_walk_m_per_sqrt_s;
  for (int offset : lin.layout_offset) {
    if (offset < 0) continue;
    variance_rate.segment(first_global + offset, kMarkerDim).setConstant(layout_q2);
  }
  if constexpr (kParamSize > 0) {
    if (lin.param_offset >= 0) {
      variance_rate.segment(first_global + lin.param_offset, kParamSize) =
          process_level * Model::ParamsRandomWalk(options_.model).array().square().matrix();
    }
  }
  std::vector<int> walking;
  for (int i = 0; i < k; ++i) {
    if (variance_rate[i] > 0.0) walking.push_back(i);
  }
  if (walking.empty() || !(dt_s > 0.0)) return;
  const int r = static_cast<int>(walking.size());
  Eigen::MatrixXd big = Eigen::MatrixXd::Zero(r + k, r + k);
  Eigen::VectorXd big_gradient = Eigen::VectorXd::Zero(r + k);
  // The kept coordinates: the walking ones are now g' (only the walk's
  // information); the others keep theirs.
  big.bottomRightCorner(k, k) = *information;
  big_gradient.tail(k) = *gradient;
  for (int a = 0; a < r; ++a) {
    const int i = walking[a];
    const double inverse_variance = 1.0 / (variance_rate[i] * dt_s);
    big_gradient[a] = (*gradient)[i];
    big_gradient[r + i] = 0.0;
    for (int b = 0; b < r; ++b) big(a, b) = (*information)(i, walking[b]);
    big(a, a) += inverse_variance;
    for (int j = 0; j < k; ++j) {
      big(a, r + j) = big(r + j, a) = (*information)(i, j);
      big(r + i, r + j) = big(r + j, r + i) = 0.0;
    }
  }
  for (int a = 0; a < r; ++a) {
    const int i = walking[a];
    for (int b = 0; b < r; ++b) big(a, r + walking[b]) = big(r + walking[b], a) = 0.0;
    const double inverse_variance = 1.0 / (variance_rate[i] * dt_s);
    big(a, r + i) = big(r + i, a) = -inverse_variance;
    big(r + i, r + i) = inverse_variance;
  }
  SchurComplement(big, big_gradient, r, information, gradient);
}

template <class Model>
void WindowSmoother<Model>::RemoveOldest() {
  CHECK(!states_.empty());
  // Its factors are removed one by one in a fixed order (the prior, the
  // observations in the order they were admitted, the process factor) before
  // the block:
  // RemoveParameterBlock would remove them in the order of Ceres' set of the
  // block's residuals, which follows heap addresses. Ceres removes a residual
  // block by moving the last one into its place, so that order would become
  // the program's residual order, and with it the order of the sums in every
  // later solve: the last bits of the estimates would depend on the heap (on
  // what the process ran before, and so on the thread count of --threads).
  State& oldest_state = *states_.front();
  if (prior_id_ != nullptr) problem_->RemoveResidualBlock(prior_id_);
  prior_id_ = nullptr;
  for (ceres::ResidualBlockId id : oldest_state.observation_ids) problem_->RemoveResidualBlock(id);
  if (oldest_state.process_to_next != nullptr) {
    problem_->RemoveResidualBlock(oldest_state.process_to_next);
  }
  problem_->RemoveParameterBlock(oldest_state.x);
  std::unique_ptr<State> oldest = std::move(states_.front());
  states_.pop_front();
  if (options_.window_solve != WindowSolve::kIncremental) return;
  // kIncremental: stored (its factors rebuilt when it is put back), as long as
  // the window's ticks, the problem's and the stored ones, are at most
  // window_ticks.
  oldest->observation_ids.clear();
  oldest->process_to_next = nullptr;
  if (oldest->ends_tick) ++stored_ticks_;
  stored_.push_back(std::move(oldest));
  const int limit = std::max(0, options_.window_ticks - ticks_in_window_);
  while (stored_ticks_ > limit && !stored_.empty()) {
    if (stored_.front()->ends_tick) --stored_ticks_;
    stored_.pop_front();
  }
}

template <class Model>
void WindowSmoother<Model>::ReattachStored() {
  if (stored_.empty()) return;
  if (prior_id_ != nullptr) problem_->RemoveResidualBlock(prior_id_);
  prior_id_ = nullptr;
  for (const auto& state : stored_) {
    problem_->AddParameterBlock(state->x, kStateSize, state_manifold_.get());
  }
  for (size_t k = 0; k < stored_.size(); ++k) {
    State& state = *stored_[k];
    State& next = k + 1 < stored_.size() ? *stored_[k + 1] : *states_.front();
    // The factor as it was built (its input and step), not from the control
    // history, which no longer reaches back that far.
    AttachProcessFactor(&state, &next);
    std::vector<int> observed;
    observed.swap(state.observed_markers);
    for (int i : observed) AddObservation(&state, i);
  }
  // The oldest stored state's prior (none when its marginalization failed).
  if (stored_.front()->entry_prior != nullptr) AddEntryPrior(stored_.front().get());
  prior_unevaluated_ = true;
  linearization_->current = false;  // the new factors have no linearisation copy
  ticks_in_window_ += stored_ticks_;
  stored_ticks_ = 0;
  while (!stored_.empty()) {
    states_.push_front(std::move(stored_.back()));
    stored_.pop_back();
  }
}

template <class Model>
double WindowSmoother<Model>::NewestMarkerStddevM() const {
  double largest_variance = 0.0;
  for (int i = 0; i < body_.num_markers(); ++i) {
    MarkerVector z;
    Eigen::Matrix<double, kMarkerDim, kTangentSize> H;
    TangentLinearization<Model>::Marker(states_.back()->x, layout_m_[i].data(), &z, &H);
    largest_variance =
        std::max(largest_variance, MarkerCongruence<Model>(H, gate_covariance_).trace());
  }
  return std::sqrt(largest_variance);
}

template <class Model>
double WindowSmoother<Model>::SummaryStepM() const {
  const State& oldest = *states_.front();
  if (oldest.entry_prior == nullptr) return 0.0;
  double delta[kTangentSize];
  Model::Minus(oldest.x, oldest.entry_prior->x0_state, delta);
  constexpr int kPosition = kMarkerDim;  // planar: x, y then yaw; spatial: position then rotation
  constexpr int kRotation = Model::kPoseTangentSize - kPosition;
  const Eigen::Map<const Eigen::Matrix<double, kTangentSize, 1>> d(delta);
  return d.template head<kPosition>().norm() +
         body_radius_m_ * d.template segment<kRotation>(kPosition).norm();
}

template <class Model>
bool WindowSmoother<Model>::ComputeStateCovariance(int index, TangentMatrix* covariance) const {
  // The marginal of s_index on the banded system [s_0 .. s_newest, globals]:
  // the states older than s_index eliminated oldest first onto their newer
  // neighbour, the newer ones newest first onto their older neighbour, then
  // the small system [s_index, globals] inverted (docs/formulation.md,
  // "Covariance of a window state"). O(N) small dense steps, from the
  // linearisation of the last solve, in the states' tangent coordinates
  // (N = kTangentSize, fixed-size per-state blocks). Every factor enters once:
  // the observations of s_k where s_k is eliminated (or at the end, for
  // s_index), the process factor s_k -> s_k+1 in the forward pass when
  // k < index, else in the backward pass.
  constexpr int N = kTangentSize;
  constexpr int D = kMarkerDim;
  constexpr int P = kParamSize > 0 ? kParamSize : 1;  // (unused when 0)
  using MatrixN = Eigen::Matrix<double, N, N>;
  using ProcessJacobian = Eigen::Map<const Eigen::Matrix<double, N, kStateSize, Eigen::RowMajor>>;
  using ParamJacobian = Eigen::Map<const Eigen::Matrix<double, N, P, Eigen::RowMajor>>;
  using ObservationStateJacobian =
      Eigen::Map<const Eigen::Matrix<double, D, kStateSize, Eigen::RowMajor>>;
  using ObservationLayoutJacobian = Eigen::Map<const Eigen::Matrix<double, D, D, Eigen::RowMajor>>;
  Linearization& lin = *linearization_;
  const int g = lin.num_global;
  const int a = lin.param_offset;
  const int count = static_cast<int>(states_.size());
  CHECK(index >= 0 && index < count);
  // The tangent Jacobians of a state: J_ambient * PlusJacobian(x)
  // (TangentLinearization::ToTangent; J itself for Euclidean charts).
  using Tangent = TangentLinearization<Model>;
  // Adds the observations of s_k to its information h_ss, its coupling to the
  // globals and the globals' information.
  auto add_observations = [&](int k, MatrixN* h_ss, Eigen::MatrixXd* state_global) {
    const State& state = *states_[k];
    for (size_t j = 0; j < state.observation_ids.size(); ++j) {
      const ceres::ResidualBlockId id = state.observation_ids[j];
      const LinearizedFactor& factor = lin.Linearized(*problem_, id);
      const double weight2 =
          LossWeight2(problem_->GetLossFunctionForResidualBlock(id),
                      Eigen::Map<const Eigen::Matrix<double, D, 1>>(factor.residuals()).squaredNorm());
      const Eigen::Matrix<double, D, N> j_s =
          Tangent::ToTangent(state.x, ObservationStateJacobian(factor.jacobian(0)));
      h_ss->noalias() += weight2 * j_s.transpose().lazyProduct(j_s);
      const int l = lin.layout_offset[state.observed_markers[j]];
      if (l < 0) continue;  // the layout is held constant
      const ObservationLayoutJacobian j_l(factor.jacobian(1));
      state_global->template middleCols<D>(l).noalias() += weight2 * j_s.transpose().lazyProduct(j_l);
      lin.global_global.template block<D, D>(l, l).noalias() += weight2 * j_l.transpose() * j_l;
    }
  };
  // The process factor s_k -> s_k+1: the information of both states, their
  // coupling (h_k_next = J_k^T J_k+1) and, with estimated model parameters,
  // their coupling to those (added to the globals' information here).
  struct ProcessTerms {
    MatrixN h_k, h_k_next, h_next;
  };
  auto process_terms = [&](int k, Eigen::MatrixXd* k_global, Eigen::MatrixXd* next_global) {
    const LinearizedFactor& process = lin.Linearized(*problem_, states_[k]->process_to_next);
    const MatrixN j_k = Tangent::ToTangent(states_[k]->x, ProcessJacobian(process.jacobian(0)));
    const MatrixN j_next =
        Tangent::ToTangent(states_[k + 1]->x, ProcessJacobian(process.jacobian(1)));
    ProcessTerms terms;
    terms.h_k.noalias() = j_k.transpose().lazyProduct(j_k);
    terms.h_k_next.noalias() = j_k.transpose().lazyProduct(j_next);
    terms.h_next.noalias() = j_next.transpose().lazyProduct(j_next);
    if constexpr (kParamSize > 0) {
      if (a >= 0) {
        const ParamJacobian j_a(process.jacobian(2));
        k_global->template middleCols<P>(a).noalias() += j_k.transpose().lazyProduct(j_a);
        next_global->template middleCols<P>(a).noalias() += j_next.transpose().lazyProduct(j_a);
        lin.global_global.template block<P, P>(a, a).noalias() += j_a.transpose() * j_a;
      }
    }
    return terms;
  };
  // Eliminates a state s (information h_ss, coupling h_s_other to the
  // neighbour that stays, state_global to the globals) onto that neighbour:
  // with K = H_ss^-1 [H_s,other, H_s,globals],
  //   H_other -= H_s,other^T K_other,  H_other,globals -= H_s,other^T K_globals,
  //   H_globals -= H_s,globals^T K_globals.
  // Through the Cholesky factor H_ss = L L^T where it exists: with
  // W = L^-1 [H_s,other, H_s,globals], each update is W_a^T W_b.
  auto eliminate = [&](const MatrixN& h_ss, const MatrixN& h_s_other,
                       const Eigen::MatrixXd& state_global, MatrixN* h_other,
                       Eigen::MatrixXd* other_global) {
    const Eigen::LLT<MatrixN> llt(h_ss);
    if (llt.info() == Eigen::Success) {
      const MatrixN w_other = llt.matrixL().solve(h_s_other);
      h_other->noalias() -= w_other.transpose().lazyProduct(w_other);
      if (g > 0) {
        lin.gain_global = llt.matrixL().solve(state_global);
        other_global->noalias() -= w_other.transpose().lazyProduct(lin.gain_global);
        lin.global_global.noalias() -= lin.gain_global.transpose().lazyProduct(lin.gain_global);
      }
      return;
    }
    const MatrixN h_ss_inverse = SymmetricPseudoInverse(h_ss);
    const MatrixN gain_other = h_ss_inverse.lazyProduct(h_s_other);
    lin.gain_global.noalias() = h_ss_inverse.lazyProduct(state_global);
    h_other->noalias() -= h_s_other.transpose().lazyProduct(gain_other);
    other_global->noalias() -= h_s_other.transpose().lazyProduct(lin.gain_global);
    lin.global_global.noalias() -= state_global.transpose().lazyProduct(lin.gain_global);
  };

  // Forward: the global factors and the prior of s_0 (through the generic
  // dense accumulation over [s_0, globals]), then s_0 .. s_index-1 eliminated.
  MatrixN h_ss = MatrixN::Zero();
  lin.state_global.setZero(N, g);
  lin.global_global.setZero(g, g);
  {
    if constexpr (!Model::kEuclideanChart) {
      lin.plus_jacobian.resize(kStateSize, N);
      state_manifold_->PlusJacobian(states_.front()->x, lin.plus_jacobian.data());
    }
    SystemLayout layout = lin.Layout(nullptr, nullptr);
    lin.information.setZero(N + g, N + g);
    for (ceres::ResidualBlockId id : global_factor_ids_) {
      AccumulateResidualBlock(*problem_, id, layout, !lin.current, &lin.information, nullptr,
                              &lin.blocks);
    }
    if (prior_id_ != nullptr) {
      layout.state = states_.front()->x;
      AccumulateResidualBlock(*problem_, prior_id_, layout, !lin.current, &lin.information,
                              nullptr, &lin.blocks);
    }
    h_ss = lin.information.template topLeftCorner<N, N>();
    lin.state_global = lin.information.topRightCorner(N, g);
    lin.global_global = lin.information.bottomRightCorner(g, g);
  }
  for (int k = 0; k < index; ++k) {
    add_observations(k, &h_ss, &lin.state_global);
    lin.next_state_global.setZero(N, g);
    const ProcessTerms terms = process_terms(k, &lin.state_global, &lin.next_state_global);
    h_ss += terms.h_k;
    MatrixN h_next = terms.h_next;
    eliminate(h_ss, terms.h_k_next, lin.state_global, &h_next, &lin.next_state_global);
    h_ss = h_next;
    lin.state_global.swap(lin.next_state_global);
  }
  // Backward: s_newest .. s_index+1 eliminated onto their older neighbour;
  // what they leave on s_index is added to the forward part.
  if (index < count - 1) {
    MatrixN back_ss = MatrixN::Zero();
    lin.back_state_global.setZero(N, g);
    for (int k = count - 1; k > index; --k) {
      add_observations(k, &back_ss, &lin.back_state_global);
      lin.next_state_global.setZero(N, g);
      const ProcessTerms terms =
          process_terms(k - 1, &lin.next_state_global, &lin.back_state_global);
      back_ss += terms.h_next;
      MatrixN h_previous = terms.h_k;
      const MatrixN h_s_previous = terms.h_k_next.transpose();
      eliminate(back_ss, h_s_previous, lin.back_state_global, &h_previous, &lin.next_state_global);
      back_ss = h_previous;
      lin.back_state_global.swap(lin.next_state_global);
    }
    h_ss += back_ss;
    lin.state_global += lin.back_state_global;
  }
  add_observations(index, &h_ss, &lin.state_global);
  // Invert the system over [s_index, globals].
  Eigen::MatrixXd& information = lin.information;
  information.resize(N + g, N + g);
  information.template topLeftCorner<N, N>() = h_ss;
  information.topRightCorner(N, g) = lin.state_global;
  information.bottomLeftCorner(g, N) = lin.state_global.transpose();
  information.bottomRightCorner(g, g) = lin.global_global;
  if (!information.allFinite()) return false;
  *covariance = InverseSpd(information).template topLeftCorner<N, N>();
  return covariance->allFinite() && covariance->diagonal().minCoeff() > 0.0;
}

template <class Model>
int WindowSmoother<Model>::TickStateIndex(int ticks_back) const {
  if (ticks_back < 0) return -1;
  int ticks = 0;
  for (int index = static_cast<int>(states_.size()) - 1; index >= 0; --index) {
    if (!states_[index]->ends_tick) continue;
    if (ticks == ticks_back) return index;
    ++ticks;
  }
  return -1;
}

template <class Model>
bool WindowSmoother<Model>::StateCovarianceByCeres(int ticks_back, TangentMatrix* covariance) const {
  const int index = TickStateIndex(ticks_back);
  if (index < 0) return false;
  ceres::Covariance::Options options;
  options.algorithm_type = ceres::DENSE_SVD;
  // The window's information spans many decades (the layout gauge at 1e-5 m,
  // states 10 ms apart tied by their process factors, velocities seen only
  // through differences), beyond Ceres' default 1e-14 check on the whole
  // system's reciprocal condition number; the marginal of one state is
  // still well determined (the tests compare it with the elimination).
  options.min_reciprocal_condition_number = 1e-24;
  ceres::Covariance ceres_covariance(options);
  const double* state = states_[index]->x;
  const std::vector<std::pair<const double*, const double*>> blocks = {{state, state}};
  if (!ceres_covariance.Compute(blocks, problem_.get())) return false;
  Eigen::Matrix<double, kTangentSize, kTangentSize, Eigen::RowMajor> block;
  if (!ceres_covariance.GetCovarianceBlockInTangentSpace(state, state, block.data())) {
    return false;
  }
  *covariance = block;
  return true;
}

template <class Model>
Estimate WindowSmoother<Model>::MakeEstimate(int index, const double* x, bool overrun,
                                             bool with_covariance, WindowTickSummary* summary) {
  const State& state = *states_[index];
  const Frame* frame = state.has_frame ? &state.frame : nullptr;
  Estimate e;
  e.time_s = state.time_s;
  Model::FillPose(x, params_.data(), Model::InputAt(controls_, options_.model, state.time_s),
                  &e.position_world_m, &e.yaw_rad, &e.q_world_body, &e.velocity_world_mps);
  const int m = body_.num_markers();
  e.marker_world_m.resize(m);
  e.marker_source.assign(m, MarkerSource::kPredicted);
  int used = 0;
  for (int i = 0; i < m; ++i) {
    const Eigen::Vector3d predicted = MarkerWorld(x, i);
    e.marker_world_m[i] = predicted;
    if (frame == nullptr || !frame->marker_world_m[i]) continue;
    const Eigen::Vector3d& seen = *frame->marker_world_m[i];
    if (!seen.allFinite()) continue;
    if (std::find(state.gated_markers.begin(), state.gated_markers.end(), i) !=
            state.gated_markers.end() ||
        (seen.head<kMarkerDim>() - predicted.head<kMarkerDim>()).norm() >
        options_.outlier_gate_m) {
      ++e.markers_rejected;
      continue;
    }
    e.marker_world_m[i] = seen;
    e.marker_source[i] = MarkerSource::kMeasured;
    ++used;
  }
  const bool newest = index + 1 == static_cast<int>(states_.size());
  if (newest && used > 0 && !overrun) last_used_time_s_ = state.time_s;
  if (overrun) {
    e.status = EstimateStatus::kOverrun;
  } else {
    const double last_used_s = used > 0 ? state.time_s : state.last_used_before_s;
    e.status = InitializedStatus(used > 0, state.time_s - last_used_s, options_.lost_timeout_s);
  }
  if (with_covariance && options_.compute_covariance) {
    const Clock::time_point covariance_start = Clock::now();
    TangentMatrix covariance;
    if (ComputeStateCovariance(index, &covariance)) {
      if (newest) {  // the gate's, for the next state
        gate_covariance_ = covariance;
        gate_covariance_valid_ = true;
        gate_covariance_time_s_ = state.time_s;
      }
      constexpr int kPose = Model::kPoseTangentSize;
      e.pose_covariance = covariance.template topLeftCorner<kPose, kPose>();
      e.covariance_valid = true;
      if (summary != nullptr) summary->covariance_ok = true;
      // The whole state with its motion part, for the two-filter smoother.
      if constexpr (kTangentSize > kPose) {
        constexpr int kMotion = kTangentSize - kPose;
        e.motion = Eigen::Map<const Eigen::Matrix<double, kMotion, 1>>(x + kStateSize - kMotion);
        e.state_covariance = covariance;
      }
    }
    if (summary != nullptr) summary->covariance_ms += MsSince(covariance_start);
  }
  return e;
}

template <class Model>
Estimate WindowSmoother<Model>::MakeLaggedEstimate(const LaggedTick& tick, bool overrun,
                                                   WindowTickSummary* summary) {
  if (!tick.has_state) return tick.newest;
  // The states are in time order; the tick's state is among those of the
  // newest lag_ticks + 1 ticks (lag_ticks < window_ticks).
  for (int index = static_cast<int>(states_.size()) - 1; index >= 0; --index) {
    if (states_[index]->time_s == tick.state_time_s) {
      return MakeEstimate(index, states_[index]->x, overrun, true, summary);
    }
  }
  return tick.newest;
}

template <class Model>
std::vector<Estimate> WindowSmoother<Model>::Flush() {
  const bool overrun = last_summary_.overrun;
  return lagged_.Flush([this, overrun](const LaggedTick& tick, int) {
    return MakeLaggedEstimate(tick, overrun, nullptr);
  });
}

template <class Model>
Estimate WindowSmoother<Model>::Update(const std::vector<Frame>& frames, double tick_time_s) {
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
    double fit[kStateSize];
    std::string error;
    if (frame == nullptr || frame->NumSeen() < Model::kMinMarkersForFit ||
        !Model::FitPose(layout(), *frame, fit, nullptr, &error)) {
      Estimate e;
      e.time_s = time_s;
      e.status = EstimateStatus::kUninitialized;
      SetMarkersSeenOnly(frame, m, &e);
      e.solve_us = 1e3 * MsSince(start);
      last_summary_ = summary;
      if (options_.lag_ticks == 0) return e;
      LaggedTick tick;
      tick.newest = e;
      return lagged_.PushAndTakeDue(std::move(tick), e, [this](const LaggedTick& t, int) {
        return MakeLaggedEstimate(t, false, nullptr);
      });
    }
    AddState(time_s, frame);
    states_.back()->ends_tick = true;
    ticks_in_window_ = 1;
    last_used_time_s_ = time_s;
  } else if (time_s > states_.back()->time_s + kMinStepS) {
    // The gate judged again at the last solution (before the new states are
    // gated against its newest covariance); factors added or taken out have
    // no linearisation copy yet: evaluate on use.
    const bool incremental = options_.window_solve == WindowSolve::kIncremental;
    const int dropped_before = total_dropped_;
    const bool solved = linearization_->current;  // the last solve was usable
    if (solved && RevisitGate()) linearization_->current = false;
    // The newest state not settled (its covariance from the last tick). With
    // hysteresis: a window longer than the active part (whole, or shrinking
    // back) stays whole until the spread is below half the threshold, so that
    // a spread near it does not re-attach and shrink on alternate ticks.
    const bool longer_than_active = ticks_in_window_ > options_.ActiveTicks();
    const bool unsettled =
        incremental && gate_covariance_valid_ &&
        std::abs(gate_covariance_time_s_ - states_.back()->time_s) < kMinStepS &&
        NewestMarkerStddevM() > options_.resolve_uncertainty_ratio *
                                    options_.marker_noise_stddev_m *
                                    (longer_than_active ? 0.5 : 1.0);
    bool resolve = incremental && (keep_whole_ || unsettled);
    if (incremental && !stored_.empty() &&
        (resolve_next_tick_ || unsettled || total_dropped_ > dropped_before)) {
      // A fault found late, or the summary's linearisation off: the stored
      // states back in, judged by the revisit as well.
      ReattachStored();
      if (solved && options_.use_gate && options_.gate_revisit) RevisitGate();
      resolve = true;
    }
    resolve_next_tick_ = false;
    resolve_this_tick_ = false;
    // With every frame: a state per earlier frame of the tick, in time order.
    if (!options_.newest_frame_only) {
      for (size_t f = 0; f + 1 < frames.size(); ++f) {
        const double frame_time_s = frames[f].time_s;
        if (frame_time_s > states_.back()->time_s + kMinStepS &&
            frame_time_s < time_s - kMinStepS) {
          AddState(frame_time_s, &frames[f]);
        }
      }
    }
    AddState(time_s, frame);
    states_.back()->ends_tick = true;
    ++ticks_in_window_;
    if (resolve_this_tick_ && !stored_.empty()) {
      ReattachStored();
      resolve = true;
    }
    summary.full_resolve = resolve;
    if (resolve) ++total_full_resolves_;
    // Slide by whole ticks: the states of the oldest tick leave together
    // (kIncremental: to the stored part, down to the active part, except on
    // a re-solve, which keeps the whole window for this tick).
    const int keep = incremental && !resolve ? options_.ActiveTicks() : options_.window_ticks;
    // kIncremental: back down to the active part by at most
    // shrink_ticks_per_tick ticks per tick (their marginalizations spread).
    // (The tick that just entered leaves one more.)
    const int max_leaving = incremental ? options_.shrink_ticks_per_tick + 1 : options_.window_ticks;
    int leaving = 0;
    while (ticks_in_window_ > keep &&
           (leaving < max_leaving || ticks_in_window_ > options_.window_ticks)) {
      if (states_.front()->ends_tick) {
        --ticks_in_window_;
        ++leaving;
      }
      if (options_.use_prior) {
        MarginalizeOldest();
      } else {
        RemoveOldest();
      }
    }
  }
  controls_.DropBefore(states_.back()->time_s - Model::ControlHorizonS(options_.model) - 1e-3);
  State& newest = *states_.back();

  // Solve within the budget, warm-started at the previous solution plus the prediction.
  std::vector<double> saved;
  saved.reserve(states_.size() * kStateSize + layout_m_.size() * kMarkerDim);
  for (const auto& s : states_) saved.insert(saved.end(), s->x, s->x + kStateSize);
  for (const MarkerVector& l : layout_m_) saved.insert(saved.end(), l.data(), l.data() + kMarkerDim);
  const ParamVector saved_params = params_;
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
  ConvergedStepCallback converged(options_.converged_step_norm,
                                  options_.converged_relative_decrease);
  if (options_.converged_step_norm > 0.0 || options_.converged_relative_decrease > 0.0) {
    solver_options.callbacks.push_back(&converged);
  }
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
  summary.stored_states = static_cast<int>(stored_.size());
  const bool usable = solver_summary.IsSolutionUsable();
  // A usable solve leaves every factor's copy at the solution (LinearizedFactor).
  linearization_->current = usable;
  if (usable) prior_unevaluated_ = false;
  if (options_.window_solve == WindowSolve::kIncremental) {
    if (summary.full_resolve) {
      // Whole until the re-solve converges (the step or decrease test, or
      // Ceres' tolerances), for at most resolve_max_ticks ticks.
      const bool converged = usable && (solver_summary.termination_type == ceres::CONVERGENCE ||
                                        solver_summary.termination_type == ceres::USER_SUCCESS);
      ++whole_ticks_;
      keep_whole_ = !converged && whole_ticks_ < options_.resolve_max_ticks;
      if (!keep_whole_) whole_ticks_ = 0;
    } else if (usable && !stored_.empty() && SummaryStepM() > options_.resolve_step_m) {
      resolve_next_tick_ = true;
    }
  }
  if (!usable) {
    // Keep the warm start (previous solution plus prediction) for the next tick.
    size_t index = 0;
    for (const auto& s : states_) {
      std::copy(saved.begin() + index, saved.begin() + index + kStateSize, s->x);
      index += kStateSize;
    }
    for (MarkerVector& l : layout_m_) {
      std::copy(saved.begin() + index, saved.begin() + index + kMarkerDim, l.data());
      index += kMarkerDim;
    }
    params_ = saved_params;
  }
  const bool overrun = !usable || MsSince(start) > options_.max_solve_ms;
  summary.solved = !overrun;
  summary.overrun = overrun;
  if (overrun) ++total_overruns_;
  summary.overruns_so_far = total_overruns_;

  const double* x = overrun ? newest.predicted : newest.x;
  const int newest_index = static_cast<int>(states_.size()) - 1;
  // The gate's covariance of the newest state, when the estimate does not
  // compute it (MakeEstimate keeps it when it does).
  const bool lagged_output = options_.lag_ticks > 0;
  const bool needs_newest_covariance = options_.use_gate ||
                                       options_.window_solve == WindowSolve::kIncremental ||
                                       options_.process_noise_level.enabled;
  if (needs_newest_covariance && (lagged_output || !options_.compute_covariance)) {
    gate_covariance_valid_ = ComputeStateCovariance(newest_index, &gate_covariance_);
    gate_covariance_time_s_ = newest.time_s;
  }
  // With a lag, the newest estimate is kept (without its covariance) for the
  // output lag_ticks later; the output is the estimate of the tick due.
  const bool lagged = options_.lag_ticks > 0;
  Estimate e = MakeEstimate(newest_index, x, overrun, !lagged, &summary);
  if (options_.process_noise_level.enabled && !overrun && gate_covariance_valid_ &&
      std::abs(gate_covariance_time_s_ - newest.time_s) < kMinStepS) {
    const bool fused = std::any_of(e.marker_source.begin(), e.marker_source.end(),
                                   [](MarkerSource s) { return s == MarkerSource::kMeasured; });
    level_.Posterior(newest.time_s, Eigen::Map<const StateVector>(x), gate_covariance_, fused);
  }
  Estimate output;
  if (!lagged) {
    output = std::move(e);
  } else {
    LaggedTick tick;
    tick.has_state = true;
    tick.state_time_s = newest.time_s;
    tick.newest = e;
    output = lagged_.PushAndTakeDue(std::move(tick), e,
                                    [this, overrun, &summary](const LaggedTick& t, int) {
                                      return MakeLaggedEstimate(t, overrun, &summary);
                                    });
  }
  summary.tick_ms = MsSince(start);
  output.solve_us = 1e3 * summary.tick_ms;
  last_summary_ = summary;
  return output;
}

template <class Model>
std::string WindowSmoother<Model>::SolveDescription() const {
  if (options_.window_solve == WindowSolve::kIncremental) {
    return "incremental solve: " + std::to_string(options_.ActiveTicks()) + " active of " +
           std::to_string(options_.window_ticks) + " ticks";
  }
  return "full solve of " + std::to_string(options_.window_ticks) + " ticks";
}

template class WindowSmoother<TruckModel>;
template class WindowSmoother<UnicycleModel>;
template class WindowSmoother<ConstantVelocity3dModel>;
template class WindowSmoother<ConstantAcceleration3dModel>;

}  // namespace mocap
