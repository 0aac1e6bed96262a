// BM_NaiveRebuildTick: the in-run yardstick of BM_WindowTick (issue 11,
// "Speed"). The same recorded tick sequence, arguments, occlusion and warm-up
// as BM_WindowTick, but each tick builds a FRESH ceres::Problem over the last
// `window` ticks' stored frames and solves it from scratch, as a smoother that
// keeps nothing but the previous solution would:
//
// - parameter blocks: one state per tick (Model::kStateSize on
//   StateManifold<Model>), the body-frame layout (one kMarkerDim block per
//   marker) and the model's parameter block (the truck's actuator model),
//   refined or held constant exactly as DefaultWindowOptions<Model> says
//   (planar: layout refined, actuator refined; cv3d: layout held at the
//   calibration, no parameters);
// - factors, the same types the window uses (cost_functions/):
//   ProcessFactor<Model> between consecutive states (the step input of the
//   truck's delayed commands and dt fixed when the state was added, as the
//   window does), MarkerObservationFactor<Model> for every seen marker of the
//   tick's newest frame under the window's robust loss (Huber, scale
//   loss_scale_m / marker_noise_stddev_m in whitened units), and, with a
//   refined layout, the MarkerDistanceFactorOf<D> of every marker pair and the
//   layout gauge at the calibrated layout; with estimated parameters the
//   ParameterPriorFactor at the fitted values;
// - the prior of the oldest state: the window marginalizes the states that
//   leave; a rebuild has nothing to marginalize into, so it puts
//   MarginalizationPrior<Model>::Initial on the oldest state of the window at
//   its previous solution, with the window's initial standard deviations
//   (Model::InitialStddev(options.init), the prior of a first state). It is a
//   weaker anchor than the window's marginalization prior (no velocity or
//   layout coupling), so the two solutions differ slightly (mean_diff_mm);
// - warm start: every kept block at the previous tick's solution, the new
//   state at Model::Predict from the previous newest state (no re-anchoring
//   at a pose fit: the timed ticks never see markers reappear);
// - solver: the window's options (SPARSE_NORMAL_CHOLESKY, SUITE_SPARSE,
//   jacobi_scaling false, one thread, silent) but Ceres' DEFAULT tolerances
//   and max_num_iterations (50), no time limit and no early-stop callback.
//
// Timed per tick (manual timing): adding the new state (prediction), dropping
// the oldest, building the problem and solving it. The naive tick computes no
// covariance; BM_WindowTick's time includes the window's newest-state
// covariance (its cov_us counter): compare median_us with BM_WindowTick's
// median_us, and with BM_WindowTick's median_us - cov_us for the solve alone.
//
// Counters: median_us, p90_us, p99_us, max_us, margin_10hz, margin_100hz
// (bench_util.h), iterations (Ceres iterations per tick), overruns (ticks
// whose solve was not usable: there is no budget), preprocess_us, linear_us,
// eval_us (Ceres' split, means per tick), build_us (problem construction, mean
// per tick), and the sanity check against the window: mean_diff_mm and
// max_diff_mm, the distance between the naive and the window's newest-state
// positions over the timed ticks, with the window (BM_WindowTick's estimator,
// MakeEstimator) run on the same ticks outside the timing. The reference run
// costs a window run of 610 ticks, so it is skipped (both read -1) for cv3d
// windows above 50 ticks.
//
//   build-bench/bench/mocap_bench --benchmark_filter=BM_NaiveRebuildTick
#include <benchmark/benchmark.h>
#include <ceres/ceres.h>
#include <glog/logging.h>

#include <algorithm>
#include <chrono>
#include <deque>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "bench_util.h"
#include "cost_functions/marginalization_prior.h"
#include "cost_functions/marker_distance_factor.h"
#include "cost_functions/marker_observation_factor.h"
#include "cost_functions/process_factor.h"
#include "cost_functions/state_manifold.h"
#include "cost_functions/whitening.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/window_smoother.h"

namespace mocap {
namespace bench {
namespace {

// The same sizes as BM_WindowTick (window_tick_bench.cc).
constexpr int kTimedTicks = 300;
constexpr int kMaxWindowTicks = 200;
constexpr int kWarmupExtraTicks = 10;
constexpr int kSequenceTicks = kMaxWindowTicks + kWarmupExtraTicks + kTimedTicks + 5;
// cv3d windows above this get no reference window run (mean_diff_mm = -1).
constexpr int kMaxReferenceWindow3d = 50;

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// The window options that MakeEstimator (bench_util.cc) -> CreateEstimator ->
// CreateWindow give the model's WindowSmoother: the model's window defaults
// with the window length and the 1 s budget, the model options of the
// configuration, and the shared marker noise and lost timeout. (A library
// hook returning these from an EstimatorConfig would remove this mirror.)
template <class Model>
WindowSmootherOptions<Model> BenchWindowOptions(int window_ticks,
                                                const TruckActuatorModel& actuator) {
  const EstimatorConfig config;  // the shared defaults
  WindowSmootherOptions<Model> options;
  static_cast<WindowOptions&>(options) = DefaultWindowOptions<Model>();
  options.window_ticks = window_ticks;
  options.max_solve_ms = 1000.0;
  if constexpr (std::is_same_v<Model, TruckModel>) {
    options.model = config.model.truck;
    options.model.actuator = actuator;
  } else if constexpr (std::is_same_v<Model, UnicycleModel>) {
    options.model = config.model.unicycle;
  } else {
    options.model = config.model_3d;
  }
  options.marker_noise_stddev_m = config.marker_noise_stddev_m;
  options.lost_timeout_s = config.lost_timeout_s;
  return options;
}

// What one naive tick did.
struct NaiveTickStats {
  bool solved = false;  // a usable solve ran (false: uninitialized or failed)
  int iterations = 0;
  double build_s = 0.0;
  double preprocessor_s = 0.0;
  double linear_solver_s = 0.0;
  double evaluation_s = 0.0;
};

// The naive smoother: keeps the last window_ticks ticks' newest frames and the
// previous solution, nothing of Ceres; see the file comment.
template <class Model>
class NaiveRebuildSmoother {
 public:
  static constexpr int kStateSize = Model::kStateSize;
  static constexpr int kMarkerDim = Model::kMarkerDim;
  static constexpr int kParamSize = Model::kParamSize;
  using Options = WindowSmootherOptions<Model>;
  using MarkerVector = Eigen::Matrix<double, kMarkerDim, 1>;
  // At least one entry so that params_.data() is valid for kParamSize == 0.
  using ParamVector = Eigen::Matrix<double, (kParamSize > 0 ? kParamSize : 1), 1>;
  using StepInput = typename Model::StepInput;

  NaiveRebuildSmoother(const Options& options, const RigidBody& body)
      : options_(options), body_(body) {
    if (options_.use_robust_loss) {
      const double scale = options_.loss_scale_m / options_.marker_noise_stddev_m;
      if (options_.loss_type == RobustLossType::kHuber) {
        loss_ = std::make_unique<ceres::HuberLoss>(scale);
      } else {
        loss_ = std::make_unique<ceres::CauchyLoss>(scale);
      }
    }
    for (int i = 0; i < body_.num_markers(); ++i) {
      layout0_.push_back(body_.marker_body_m(i).template head<kMarkerDim>());
    }
    layout_ = layout0_;
    params0_.setZero();
    if constexpr (kParamSize > 0) Model::InitialParams(options_.model, params0_.data());
    params_ = params0_;
  }

  bool initialized() const { return !states_.empty(); }
  const double* newest_state() const { return states_.back().x; }

  NaiveTickStats Update(const std::vector<Frame>& frames, double tick_time_s) {
    NaiveTickStats stats;
    for (const Frame& frame : frames) {
      if (frame.controls) controls_.Add(frame.time_s, *frame.controls);
    }
    const Frame* frame = frames.empty() ? nullptr : &frames.back();
    const double time_s = frame != nullptr ? frame->time_s : tick_time_s;
    if (states_.empty()) {
      State first;
      std::string error;
      if (frame == nullptr || frame->NumSeen() < Model::kMinMarkersForFit ||
          !Model::FitPose(body_, *frame, first.x, nullptr, &error)) {
        return stats;
      }
      first.time_s = time_s;
      first.has_frame = true;
      first.frame = *frame;
      states_.push_back(std::move(first));
    } else if (time_s > states_.back().time_s + 1e-6) {
      State& previous = states_.back();
      previous.input_to_next = Model::InputAt(controls_, options_.model, previous.time_s);
      previous.dt_to_next_s = time_s - previous.time_s;
      State next;
      next.time_s = time_s;
      Model::Predict(previous.x, params_.data(), previous.input_to_next, previous.dt_to_next_s,
                     next.x);
      if (frame != nullptr) {
        next.has_frame = true;
        next.frame = *frame;
      }
      states_.push_back(std::move(next));
      while (static_cast<int>(states_.size()) > options_.window_ticks) states_.pop_front();
    }
    controls_.DropBefore(states_.back().time_s - Model::ControlHorizonS(options_.model) - 1e-3);

    const Clock::time_point build_start = Clock::now();
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    BuildProblem(&problem);
    stats.build_s = SecondsSince(build_start);

    // Kept to restore the warm start when the solve is not usable (as the window does).
    std::vector<double> saved;
    saved.reserve(states_.size() * kStateSize);
    for (const State& s : states_) saved.insert(saved.end(), s.x, s.x + kStateSize);
    const std::vector<MarkerVector> saved_layout = layout_;
    const ParamVector saved_params = params_;
    ceres::Solver::Options solver_options;  // Ceres' default tolerances and iterations
    solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    solver_options.jacobi_scaling = false;
    solver_options.num_threads = 1;
    solver_options.minimizer_progress_to_stdout = false;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    stats.iterations = static_cast<int>(summary.iterations.size()) - 1;
    stats.preprocessor_s = summary.preprocessor_time_in_seconds;
    stats.linear_solver_s = summary.linear_solver_time_in_seconds;
    stats.evaluation_s =
        summary.residual_evaluation_time_in_seconds + summary.jacobian_evaluation_time_in_seconds;
    stats.solved = summary.IsSolutionUsable();
    if (!stats.solved) {
      size_t index = 0;
      for (State& s : states_) {
        std::copy(saved.begin() + index, saved.begin() + index + kStateSize, s.x);
        index += kStateSize;
      }
      layout_ = saved_layout;
      params_ = saved_params;
    }
    return stats;
  }

 private:
  struct State {
    double time_s = 0.0;
    double x[kStateSize] = {};
    bool has_frame = false;
    Frame frame;  // the tick's newest frame
    // The step to the next state, fixed when that state was added (the truck's
    // delayed commands then in effect), as the window's process factor.
    StepInput input_to_next{};
    double dt_to_next_s = 0.0;
  };

  void BuildProblem(ceres::Problem* problem) {
    const int m = body_.num_markers();
    for (int i = 0; i < m; ++i) {
      problem->AddParameterBlock(layout_[i].data(), kMarkerDim);
      if (!options_.refine_layout) problem->SetParameterBlockConstant(layout_[i].data());
    }
    if (options_.refine_layout) {
      if (options_.use_distance_factors) {
        for (int i = 0; i < m; ++i) {
          for (int j = i + 1; j < m; ++j) {
            problem->AddResidualBlock(
                MarkerDistanceFactorOf<kMarkerDim>::Create((layout0_[i] - layout0_[j]).norm(),
                                                           options_.distance_stddev_m),
                nullptr, layout_[i].data(), layout_[j].data());
          }
        }
      }
      std::vector<double*> layout_blocks;
      for (int i = 0; i < m; ++i) layout_blocks.push_back(layout_[i].data());
      problem->AddResidualBlock(
          LayoutGaugeFactorOf<kMarkerDim>::Create(layout0_, options_.layout_gauge_stddev_m), nullptr,
          layout_blocks);
    }
    if constexpr (kParamSize > 0) {
      problem->AddParameterBlock(params_.data(), kParamSize);
      if (Model::EstimateParams(options_.model)) {
        problem->AddResidualBlock(
            ParameterPriorFactor<kParamSize>::Create(
                params0_, SqrtInformationFromStddev<kParamSize>(
                              Model::ParamsPriorStddev(options_.model))),
            nullptr, params_.data());
      } else {
        problem->SetParameterBlockConstant(params_.data());
      }
    }

    const typename MarkerObservationFactor<Model>::SqrtInformation sqrt_information =
        MarkerObservationFactor<Model>::SqrtInformation::Identity() /
        options_.marker_noise_stddev_m;
    for (size_t k = 0; k < states_.size(); ++k) {
      State& state = states_[k];
      problem->AddParameterBlock(state.x, kStateSize, &manifold_);
      if (k == 0) {
        // The prior of the oldest state: at its previous solution, with the
        // window's initial standard deviations (see the file comment).
        problem->AddResidualBlock(
            MarginalizationPrior<Model>::Initial(state.x, Model::InitialStddev(options_.init)),
            nullptr, state.x);
      } else {
        State& previous = states_[k - 1];
        ceres::CostFunction* process = ProcessFactor<Model>::Create(
            previous.input_to_next, previous.dt_to_next_s,
            ProcessSqrtInformation<Model>(options_.model, previous.dt_to_next_s));
        if constexpr (kParamSize > 0) {
          problem->AddResidualBlock(process, nullptr, previous.x, state.x, params_.data());
        } else {
          problem->AddResidualBlock(process, nullptr, previous.x, state.x);
        }
      }
      if (!state.has_frame) continue;
      for (int i = 0; i < m; ++i) {
        const std::optional<Eigen::Vector3d>& seen = state.frame.marker_world_m[i];
        if (!seen || !seen->allFinite()) continue;
        problem->AddResidualBlock(
            MarkerObservationFactor<Model>::Create(seen->template head<kMarkerDim>(),
                                                   sqrt_information),
            loss_.get(), state.x, layout_[i].data());
      }
    }
  }

  const Options options_;
  const RigidBody body_;
  ControlHistory controls_;
  StateManifold<Model> manifold_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::deque<State> states_;
  std::vector<MarkerVector> layout0_;  // the calibration (distances and gauge)
  std::vector<MarkerVector> layout_;   // parameter blocks, the previous solution
  ParamVector params0_;                // the fitted model parameters (prior)
  ParamVector params_;                 // parameter block, the previous solution
};

template <class Model>
void RunNaiveRebuild(benchmark::State& state, const TickSequence& sequence, int window_ticks,
                     int hidden, int model) {
  const int warmup_ticks = window_ticks + kWarmupExtraTicks;
  const std::vector<std::vector<Frame>> frames = WithHidden(sequence.frames, warmup_ticks, hidden);
  const int last_tick = std::min(sequence.num_ticks(), warmup_ticks + kTimedTicks);

  // The reference: BM_WindowTick's window on the same ticks, newest states per tick.
  const bool reference = model != kModel3d || window_ticks <= kMaxReferenceWindow3d;
  std::vector<std::vector<double>> window_newest(last_tick);
  if (reference) {
    std::unique_ptr<Estimator> estimator =
        MakeEstimator("window", model, window_ticks, sequence.body, sequence.actuator);
    const auto* window = dynamic_cast<const WindowSmoother<Model>*>(estimator.get());
    CHECK(window != nullptr);
    for (int tick = 0; tick < last_tick; ++tick) {
      estimator->Update(frames[tick], sequence.tick_time_s[tick]);
      if (!window->initialized()) continue;
      const auto x = window->newest_state();
      window_newest[tick].assign(x.data(), x.data() + Model::kStateSize);
    }
  }

  NaiveRebuildSmoother<Model> naive(BenchWindowOptions<Model>(window_ticks, sequence.actuator),
                                    sequence.body);
  int tick = 0;
  for (; tick < warmup_ticks; ++tick) naive.Update(frames[tick], sequence.tick_time_s[tick]);
  CHECK(naive.initialized());

  std::vector<double> tick_us;
  tick_us.reserve(kTimedTicks);
  double iterations = 0.0, build_us = 0.0, preprocessor_us = 0.0, linear_us = 0.0,
         evaluation_us = 0.0;
  double diff_sum_m = 0.0, diff_max_m = 0.0;
  int diff_count = 0, failed = 0;
  for (auto _ : state) {
    CHECK_LT(tick, last_tick);
    const Clock::time_point start = Clock::now();
    const NaiveTickStats stats = naive.Update(frames[tick], sequence.tick_time_s[tick]);
    const double seconds = SecondsSince(start);
    benchmark::DoNotOptimize(naive.newest_state());
    state.SetIterationTime(seconds);
    tick_us.push_back(1e6 * seconds);
    iterations += stats.iterations;
    build_us += 1e6 * stats.build_s;
    preprocessor_us += 1e6 * stats.preprocessor_s;
    linear_us += 1e6 * stats.linear_solver_s;
    evaluation_us += 1e6 * stats.evaluation_s;
    if (!stats.solved) ++failed;
    if (!window_newest[tick].empty()) {
      const double diff_m =
          Model::PositionDistanceM(naive.newest_state(), window_newest[tick].data());
      diff_sum_m += diff_m;
      diff_max_m = std::max(diff_max_m, diff_m);
      ++diff_count;
    }
    ++tick;
  }
  ReportTickStatistics(tick_us, &state);
  const double ticks = static_cast<double>(std::max<size_t>(1, tick_us.size()));
  state.counters["iterations"] = iterations / ticks;
  state.counters["overruns"] = failed;
  state.counters["preprocess_us"] = preprocessor_us / ticks;
  state.counters["linear_us"] = linear_us / ticks;
  state.counters["eval_us"] = evaluation_us / ticks;
  state.counters["build_us"] = build_us / ticks;
  state.counters["mean_diff_mm"] = diff_count > 0 ? 1e3 * diff_sum_m / diff_count : -1.0;
  state.counters["max_diff_mm"] = diff_count > 0 ? 1e3 * diff_max_m : -1.0;
  state.SetLabel(std::string(ModelName(model)) + " " + HiddenName(hidden));
}

void BM_NaiveRebuildTick(benchmark::State& state) {
  const int window_ticks = static_cast<int>(state.range(0));
  const int markers = static_cast<int>(state.range(1));
  const int hidden = static_cast<int>(state.range(2));
  const int model = static_cast<int>(state.range(3));
  const TickSequence& sequence = model == kModel3d ? Spatial3dSequence(markers, kSequenceTicks)
                                                   : PlanarTruckSequence(kSequenceTicks);
  CHECK_EQ(sequence.body.num_markers(), markers);
  switch (model) {
    case kModelTruck:
      RunNaiveRebuild<TruckModel>(state, sequence, window_ticks, hidden, model);
      break;
    case kModelUnicycle:
      RunNaiveRebuild<UnicycleModel>(state, sequence, window_ticks, hidden, model);
      break;
    case kModel3d:
      RunNaiveRebuild<ConstantVelocity3dModel>(state, sequence, window_ticks, hidden, model);
      break;
    default:
      state.SkipWithError("unknown model");
  }
}

BENCHMARK(BM_NaiveRebuildTick)
    ->Apply(WindowSweep)
    ->Apply([](benchmark::internal::Benchmark* b) { AddPercentileStatistics(b); })
    ->Iterations(kTimedTicks)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace bench
}  // namespace mocap
