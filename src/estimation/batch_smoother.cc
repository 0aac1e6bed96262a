#include "mocap/estimation/batch_smoother.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <glog/logging.h>

#include "cost_functions/marginalization_prior.h"
#include "cost_functions/marker_distance_factor.h"
#include "cost_functions/marker_observation_factor.h"
#include "cost_functions/process_factor.h"
#include "cost_functions/state_manifold.h"
#include "mocap/core/math.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/model/tangent_linearization.h"

namespace mocap {

namespace {

// The estimates that `run` hands to its sink, in *estimates (cleared first;
// empty when run fails).
bool CollectEstimates(int num_frames, std::vector<Estimate>* estimates,
                      const std::function<bool(const BatchEstimateSink&)>& run) {
  CHECK(estimates != nullptr);
  estimates->clear();
  estimates->reserve(num_frames);
  const bool ok = run([estimates](Estimate&& e) { estimates->push_back(std::move(e)); });
  if (!ok) estimates->clear();
  return ok;
}

}  // namespace

bool BatchOptions::IsValid(std::string* error) const {
  if (!Positive(chunk_s) || !std::isfinite(overlap_s) || overlap_s < 0.0 || overlap_s >= chunk_s) {
    *error = "batch: chunk_s must be > 0 s and 0 <= overlap_s < chunk_s, got chunk_s " +
             std::to_string(chunk_s) + ", overlap_s " + std::to_string(overlap_s);
    return false;
  }
  if (!Positive(marker_noise_stddev_m) || !Positive(loss_scale_m) || !Positive(outlier_gate_m)) {
    *error = "batch: marker noise, loss scale and outlier gate must be > 0 m";
    return false;
  }
  if (!Positive(distance_stddev_m) || !Positive(layout_gauge_stddev_m)) {
    *error = "batch: distance_stddev_m and layout_gauge_stddev_m must be > 0 m, got " +
             std::to_string(distance_stddev_m) + " and " + std::to_string(layout_gauge_stddev_m);
    return false;
  }
  if (!(intensity_bandwidth_s >= 0.0) || !std::isfinite(intensity_bandwidth_s)) {
    *error = "batch: intensity_bandwidth_s must be >= 0 s, got " + std::to_string(intensity_bandwidth_s);
    return false;
  }
  if (!Positive(likelihood_s)) {
    *error = "batch: likelihood_s must be > 0 s, got " + std::to_string(likelihood_s);
    return false;
  }
  if (noise_passes < 0 || noise_passes > 10) {
    *error = "batch: noise_passes must be in 0..10, got " + std::to_string(noise_passes);
    return false;
  }
  if (max_iterations < 1) {
    *error = "batch: max_iterations must be >= 1, got " + std::to_string(max_iterations);
    return false;
  }
  if (!Positive(first_state_stddev_scale)) {
    *error = "batch: first_state_stddev_scale must be > 0";
    return false;
  }
  return init.IsValid(error);
}

template <class Model>
std::unique_ptr<BatchSmoother<Model>> BatchSmoother<Model>::Create(const Options& options,
                                                                   const RigidBody& body,
                                                                   std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (body.num_markers() < Model::kMinMarkersForFit) {
    *error = "batch: the " + std::string(Model::kName) + " model needs a body of at least " +
             std::to_string(Model::kMinMarkersForFit) + " markers, got " +
             std::to_string(body.num_markers());
    return nullptr;
  }
  return std::unique_ptr<BatchSmoother>(new BatchSmoother(options, body));
}

template <class Model>
BatchSmoother<Model>::BatchSmoother(const Options& options, const RigidBody& body)
    : options_(options), body_(body) {
  for (int i = 0; i < body.num_markers(); ++i) {
    layout_m_.push_back(body.marker_body_m(i).template head<kMarkerDim>());
  }
  params_.setZero();
  if constexpr (kParamSize > 0) Model::InitialParams(options.model, params_.data());
}

template <class Model>
std::vector<typename BatchSmoother<Model>::Chunk> BatchSmoother<Model>::MakeChunks(
    const Recording& recording) const {
  std::vector<Chunk> chunks;
  const int n = recording.num_frames();
  int first = 0;
  while (true) {
    Chunk chunk;
    chunk.first = first;
    chunk.end = first + 1;
    const double end_s = recording.time_s(first) + options_.chunk_s;
    while (chunk.end < n && recording.time_s(chunk.end) < end_s) ++chunk.end;
    // A short remainder joins this chunk rather than making a chunk of its own.
    if (chunk.end < n && recording.time_s(n - 1) - recording.time_s(chunk.end) < options_.overlap_s) {
      chunk.end = n;
    }
    chunks.push_back(chunk);
    if (chunk.end >= n) break;
    int next = chunk.end - 1;
    const double overlap_start_s = recording.time_s(chunk.end - 1) - options_.overlap_s;
    while (next > first + 1 && recording.time_s(next - 1) >= overlap_start_s) --next;
    first = std::max(next, first + 1);
  }
  return chunks;
}

template <class Model>
bool BatchSmoother<Model>::SolveChunk(const Recording& recording, const Chunk& chunk, bool refine_layout,
                                      std::vector<StateVector>* states) {
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  StateManifold<Model> manifold;
  const double loss_scale = options_.loss_scale_m / marker_noise_m_;  // whitened
  std::unique_ptr<ceres::LossFunction> loss;
  if (options_.loss_type == RobustLossType::kHuber) {
    loss = std::make_unique<ceres::HuberLoss>(loss_scale);
  } else {
    loss = std::make_unique<ceres::CauchyLoss>(loss_scale);
  }
  const Eigen::Matrix<double, kMarkerDim, kMarkerDim> marker_sqrt_information =
      Eigen::Matrix<double, kMarkerDim, kMarkerDim>::Identity() / marker_noise_m_;
  const Eigen::Matrix<double, kTangentSize, kTangentSize> unscale =
      noise_scale_.cwiseSqrt().cwiseInverse().asDiagonal();

  for (auto& marker : layout_m_) {
    problem.AddParameterBlock(marker.data(), kMarkerDim);
    if (!refine_layout) problem.SetParameterBlockConstant(marker.data());
  }
  if (refine_layout) {
    const std::vector<Eigen::Matrix<double, kMarkerDim, 1>> layout0 = body_.LayoutHead<kMarkerDim>();
    const int m = static_cast<int>(layout_m_.size());
    for (int i = 0; i < m; ++i) {
      for (int j = i + 1; j < m; ++j) {
        problem.AddResidualBlock(
            MarkerDistanceFactorOf<kMarkerDim>::Create((layout0[i] - layout0[j]).norm(),
                                                       options_.distance_stddev_m),
            nullptr, layout_m_[i].data(), layout_m_[j].data());
      }
    }
    std::vector<double*> blocks;
    for (auto& marker : layout_m_) blocks.push_back(marker.data());
    problem.AddResidualBlock(LayoutGaugeFactorOf<kMarkerDim>::Create(layout0, options_.layout_gauge_stddev_m),
                             nullptr, blocks);
  }
  if constexpr (kParamSize > 0) {
    problem.AddParameterBlock(params_.data(), kParamSize);
    problem.SetParameterBlockConstant(params_.data());
  }
  for (int f = chunk.first; f < chunk.end; ++f) {
    double* x = (*states)[f - chunk.first].data();
    problem.AddParameterBlock(x, kStateSize, &manifold);
    if (f == chunk.first) {
      problem.AddResidualBlock(MarginalizationPrior<Model>::Initial(
                                   x, options_.first_state_stddev_scale * Model::InitialStddev(options_.init)),
                               nullptr, x);
    } else {
      double* previous = (*states)[f - 1 - chunk.first].data();
      const double dt_s = recording.time_s(f) - recording.time_s(f - 1);
      ceres::CostFunction* process = ProcessFactor<Model>::Create(
          Model::InputAt(controls_, options_.model, recording.time_s(f - 1)), dt_s,
          ProcessSqrtInformation<Model>(options_.model, dt_s) * unscale / std::sqrt(StepScale(f)));
      if constexpr (kParamSize > 0) {
        problem.AddResidualBlock(process, nullptr, previous, x, params_.data());
      } else {
        problem.AddResidualBlock(process, nullptr, previous, x);
      }
    }
    for (int m = 0; m < recording.num_markers(); ++m) {
      if (!recording.IsSeen(f, m)) continue;
      const Eigen::Matrix<double, kMarkerDim, 1> z = recording.Position(f, m).template head<kMarkerDim>();
      problem.AddResidualBlock(MarkerObservationFactor<Model>::Create(z, marker_sqrt_information),
                               loss.get(), x, layout_m_[m].data());
    }
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.max_num_iterations = options_.max_iterations;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary solver_summary;
  ceres::Solve(solver_options, &problem, &solver_summary);
  ++summary_.solves;
  summary_.iterations += static_cast<int>(solver_summary.iterations.size());
  summary_.solve_ms += 1e3 * solver_summary.total_time_in_seconds;
  const bool usable = solver_summary.IsSolutionUsable();
  summary_.converged = summary_.converged && usable;
  return usable;
}

template <class Model>
struct BatchSmoother<Model>::Linearized {
  using TangentMatrix = Eigen::Matrix<double, kTangentSize, kTangentSize>;
  using MarkerVector = Eigen::Matrix<double, kMarkerDim, 1>;
  using MarkerJacobian = Eigen::Matrix<double, kMarkerDim, kTangentSize>;
  // The error d_k = x_k [-] xhat_k about the solution. The process residual
  // e(xhat_k [+] a, xhat_k+1 [+] b) ~= ehat + A a + B b = w, w ~ N(0, Sigma),
  // gives d_k+1 = F d_k + g + B^-1 w: F = -B^-1 A, g = -B^-1 ehat, and
  // Q = B^-1 Sigma B^-T at noise_scale_ and the step's StepScale.
  struct Step {
    TangentMatrix F, Q;
    TangentVector g;
  };
  struct Observation {
    MarkerVector y;  // z - M(xhat, l)
    MarkerJacobian H;
  };
  TangentMatrix P0;                  // the first frame's spread
  std::vector<Step> steps;           // into frames first + 1 .. end - 1
  std::vector<int> first_observation;  // per frame, into observations (one past the end last)
  std::vector<Observation> observations;
  double marker_variance_m2 = 0.0;
};

template <class Model>
typename BatchSmoother<Model>::Linearized BatchSmoother<Model>::Linearize(
    const Recording& recording, const std::vector<StateVector>& states, const Chunk& frames) const {
  using Linearization = TangentLinearization<Model>;
  Linearized linearized;
  const TangentVector initial_stddev = options_.first_state_stddev_scale * Model::InitialStddev(options_.init);
  linearized.P0 = initial_stddev.cwiseAbs2().asDiagonal();
  linearized.marker_variance_m2 = marker_noise_m_ * marker_noise_m_;
  const TangentMatrix D = noise_scale_.cwiseSqrt().asDiagonal();
  const double gate2 = options_.outlier_gate_m * options_.outlier_gate_m;
  for (int f = frames.first; f < frames.end; ++f) {
    if (f > frames.first) {
      const double dt_s = recording.time_s(f) - recording.time_s(f - 1);
      const auto input = Model::InputAt(controls_, options_.model, recording.time_s(f - 1));
      TangentVector e;
      const double* x0 = states[f - 1 - frames.first].data();
      const double* x1 = states[f - frames.first].data();
      Model::ProcessError(x0, x1, params_.data(), input, dt_s, e.data());
      TangentMatrix A, B;
      Linearization::ProcessJacobians(x0, x1, params_.data(), input, dt_s, &A, &B);
      const Eigen::PartialPivLU<TangentMatrix> B_lu(B);
      const TangentMatrix B_inverse = B_lu.inverse();
      typename Linearized::Step step;
      step.F = -B_inverse * A;
      step.g = -B_inverse * e;
      step.Q = StepScale(f) * B_inverse * D * Model::ProcessCovariance(options_.model, dt_s) * D *
               B_inverse.transpose();
      step.Q = 0.5 * (step.Q + step.Q.transpose()).eval();
      linearized.steps.push_back(step);
    }
    linearized.first_observation.push_back(static_cast<int>(linearized.observations.size()));
    for (int i = 0; i < recording.num_markers(); ++i) {
      if (!recording.IsSeen(f, i)) continue;
      typename Linearized::Observation observation;
      typename Linearized::MarkerVector z;
      Linearization::Marker(states[f - frames.first].data(), layout_m_[i].data(), &z, &observation.H);
      observation.y = recording.Position(f, i).template head<kMarkerDim>() - z;
      if (observation.y.squaredNorm() > gate2) continue;  // as the marker-noise estimate: an outlier
      linearized.observations.push_back(observation);
    }
  }
  linearized.first_observation.push_back(static_cast<int>(linearized.observations.size()));
  return linearized;
}

template <class Model>
double BatchSmoother<Model>::FilterPass(const Linearized& linearized, double lambda,
                                        std::vector<TangentMatrix>* filtered,
                                        std::vector<TangentMatrix>* predicted,
                                        std::vector<double>* frame_log_likelihood) {
  using MarkerMatrix = Eigen::Matrix<double, kMarkerDim, kMarkerDim>;
  TangentVector m = TangentVector::Zero();
  TangentMatrix P = linearized.P0;
  double log_likelihood = 0.0;
  const int frames = static_cast<int>(linearized.first_observation.size()) - 1;
  CHECK_EQ(filtered == nullptr, predicted == nullptr) << "FilterPass keeps both or neither";
  const bool keep = filtered != nullptr;
  if (keep) {
    filtered->resize(frames);
    predicted->resize(frames);
  }
  if (frame_log_likelihood != nullptr) frame_log_likelihood->assign(frames, 0.0);
  for (int k = 0; k < frames; ++k) {
    if (k > 0) {
      const typename Linearized::Step& step = linearized.steps[k - 1];
      m = step.F * m + step.g;
      // Fixed sizes: lazy products (Eigen's blocked GEMM costs more at 12 x 12).
      const TangentMatrix FP = step.F.lazyProduct(P);
      P = FP.lazyProduct(step.F.transpose()) + lambda * step.Q;
      P = 0.5 * (P + P.transpose()).eval();
      if (keep) (*predicted)[k] = P;
    }
    for (int o = linearized.first_observation[k]; o < linearized.first_observation[k + 1]; ++o) {
      const typename Linearized::Observation& observation = linearized.observations[o];
      const typename Linearized::MarkerVector innovation = observation.y - observation.H * m;
      const Eigen::Matrix<double, kTangentSize, kMarkerDim> PHt = P.lazyProduct(observation.H.transpose());
      const MarkerMatrix S =
          observation.H.lazyProduct(PHt) + linearized.marker_variance_m2 * MarkerMatrix::Identity();
      const Eigen::LLT<MarkerMatrix> S_llt(S);
      if (S_llt.info() != Eigen::Success) return -std::numeric_limits<double>::infinity();
      const typename Linearized::MarkerVector whitened = S_llt.matrixL().solve(innovation);
      const double term = -0.5 * whitened.squaredNorm() - S_llt.matrixLLT().diagonal().array().log().sum();
      log_likelihood += term;
      if (frame_log_likelihood != nullptr) (*frame_log_likelihood)[k] += term;
      const Eigen::Matrix<double, kTangentSize, kMarkerDim> K = S_llt.solve(PHt.transpose()).transpose();
      m += K * innovation;
      // Joseph form (as the EKF): P stays positive definite next to a diffuse start.
      const TangentMatrix I_KH = TangentMatrix::Identity() - K.lazyProduct(observation.H);
      P = (I_KH.lazyProduct(P)).lazyProduct(I_KH.transpose()) +
          linearized.marker_variance_m2 * K.lazyProduct(K.transpose());
      P = 0.5 * (P + P.transpose()).eval();
    }
    if (keep) (*filtered)[k] = P;
  }
  return log_likelihood;
}

template <class Model>
bool BatchSmoother<Model>::SmoothedCovariances(const Linearized& linearized,
                                               std::vector<TangentMatrix>* covariances) {
  std::vector<TangentMatrix> predicted;
  if (!std::isfinite(FilterPass(linearized, 1.0, covariances, &predicted))) return false;
  // Back from the last frame: with the gain C = P_k F^T (P_k+1|k)^-1,
  // P_k|N = P_k + C (P_k+1|N - P_k+1|k) C^T.
  for (int k = static_cast<int>(covariances->size()) - 2; k >= 0; --k) {
    const TangentMatrix& P = (*covariances)[k];
    // P_k+1|k is positive definite (F P F^T + Q with Q > 0): Cholesky, which
    // also tells where it is not.
    const Eigen::LLT<TangentMatrix> predicted_llt(predicted[k + 1]);
    if (predicted_llt.info() != Eigen::Success) return false;
    const TangentMatrix FP = linearized.steps[k].F.lazyProduct(P);
    const TangentMatrix C = predicted_llt.solve(FP).transpose();
    const TangentMatrix smoothed = P + C * ((*covariances)[k + 1] - predicted[k + 1]) * C.transpose();
    (*covariances)[k] = 0.5 * (smoothed + smoothed.transpose());
    // The difference form can lose definiteness to rounding: refused then.
    if (!(*covariances)[k].allFinite() || Eigen::LLT<TangentMatrix>((*covariances)[k]).info() != Eigen::Success) {
      return false;
    }
  }
  return true;
}

template <class Model>
std::vector<typename BatchSmoother<Model>::Chunk> BatchSmoother<Model>::LikelihoodSpans(
    const Recording& recording) const {
  const int n = recording.num_frames();
  const double start_s = recording.time_s(0);
  const double length_s = recording.time_s(n - 1) - start_s;
  if (length_s <= options_.likelihood_s) return {Chunk{0, n}};
  constexpr int kSpans = 10;
  std::vector<Chunk> spans;
  int f = 0;
  for (int i = 0; i < kSpans; ++i) {
    const double from_s = start_s + i * length_s / kSpans;
    const double to_s = from_s + options_.likelihood_s / kSpans;
    while (f < n && recording.time_s(f) < from_s) ++f;
    Chunk span{f, f};
    while (span.end < n && recording.time_s(span.end) < to_s) ++span.end;
    if (span.end > span.first) spans.push_back(span);
    f = span.end;
  }
  return spans;
}

template <class Model>
struct BatchSmoother<Model>::NoiseStatistics {
  // [0]: the steps between frames where every marker is seen and those
  // frames; [1]: the same where at least kMinMarkersForFit are.
  int min_seen[2] = {0, 0};
  TangentVector sum[2] = {TangentVector::Zero(), TangentVector::Zero()};
  int steps[2] = {0, 0};
  double squared_m2[2] = {0.0, 0.0};
  int components[2] = {0, 0};
  int frames[2] = {0, 0};
  // The solution on the likelihood's spans (span_states[s][i]: frame spans[s].first + i).
  std::vector<Chunk> spans;
  std::vector<std::vector<StateVector>> span_states;
  // The last frame added and its state.
  int previous_frame = -1;
  StateVector previous = StateVector::Zero();
};

template <class Model>
typename BatchSmoother<Model>::NoiseStatistics BatchSmoother<Model>::StartNoiseStatistics(
    const Recording& recording) const {
  NoiseStatistics statistics;
  statistics.min_seen[0] = recording.num_markers();
  statistics.min_seen[1] = Model::kMinMarkersForFit;
  if (options_.intensity_by_likelihood) {
    statistics.spans = LikelihoodSpans(recording);
    statistics.span_states.resize(statistics.spans.size());
  }
  return statistics;
}

template <class Model>
void BatchSmoother<Model>::AddToNoiseStatistics(const Recording& recording, int f, const StateVector& x,
                                                NoiseStatistics* statistics) const {
  CHECK_EQ(f, statistics->previous_frame + 1) << "frames in order";
  auto num_seen = [&recording](int frame) {
    int seen = 0;
    for (int m = 0; m < recording.num_markers(); ++m) seen += recording.IsSeen(frame, m) ? 1 : 0;
    return seen;
  };
  const int seen = num_seen(f);
  const int seen_before = f > 0 ? num_seen(f - 1) : 0;
  for (int tier = 0; tier < 2; ++tier) {
    const int min_seen = statistics->min_seen[tier];
    if (f > 0 && seen_before >= min_seen && seen >= min_seen) {
      const double dt_s = recording.time_s(f) - recording.time_s(f - 1);
      TangentVector e;
      Model::ProcessError(statistics->previous.data(), x.data(), params_.data(),
                          Model::InputAt(controls_, options_.model, recording.time_s(f - 1)), dt_s, e.data());
      const TangentVector variance = Model::ProcessCovariance(options_.model, dt_s).diagonal();
      statistics->sum[tier] += e.cwiseAbs2().cwiseQuotient(variance);
      ++statistics->steps[tier];
    }
    if (seen < min_seen || !options_.estimate_marker_noise) continue;
    ++statistics->frames[tier];
    for (int m = 0; m < recording.num_markers(); ++m) {
      if (!recording.IsSeen(f, m)) continue;
      Eigen::Matrix<double, kMarkerDim, 1> world;
      Model::MarkerWorld(x.data(), layout_m_[m].data(), world.data());
      const double r2 = (recording.Position(f, m).template head<kMarkerDim>() - world).squaredNorm();
      if (r2 > options_.outlier_gate_m * options_.outlier_gate_m) continue;
      statistics->squared_m2[tier] += r2;
      statistics->components[tier] += kMarkerDim;
    }
  }
  for (size_t i = 0; i < statistics->spans.size(); ++i) {
    const Chunk& span = statistics->spans[i];
    if (f >= span.first && f < span.end) statistics->span_states[i].push_back(x);
  }
  statistics->previous_frame = f;
  statistics->previous = x;
}

template <class Model>
void BatchSmoother<Model>::EstimateNoiseScale(const Recording& recording, const NoiseStatistics& statistics) {
  CHECK_EQ(statistics.previous_frame + 1, recording.num_frames()) << "every frame added";
  summary_.likelihood_factor = 1.0;
  summary_.likelihood_frames = 0;
  summary_.local_factor_min = summary_.local_factor_max = 1.0;
  step_scale_.clear();  // the likelihood below is taken at the moments' shape, one level
  // The steps between frames where every marker is seen, else where a pose fit is possible.
  for (int tier = 0; tier < 2; ++tier) {
    const int steps = statistics.steps[tier];
    if (steps == 0) continue;
    // Relative to the configured covariance (whatever earlier passes found).
    noise_scale_ = (statistics.sum[tier] / steps).cwiseMax(1e-8).cwiseMin(1e8);
    summary_.noise_steps = steps;
    if (!options_.estimate_marker_noise) break;
    // The marker noise from the residuals of the same frames, less the pose's
    // degrees of freedom of each frame.
    const int dof = statistics.components[tier] - statistics.frames[tier] * Model::kPoseTangentSize;
    if (dof > 0) {
      marker_noise_m_ =
          std::clamp(std::sqrt(statistics.squared_m2[tier] / dof), kMinMarkerNoiseM, kMaxMarkerNoiseM);
    }
    break;
  }
  if (!options_.intensity_by_likelihood || summary_.noise_steps == 0) return;
  // The likelihood's spans, linearised at the solution.
  std::vector<Linearized> spans;
  int likelihood_frames = 0;
  bool informative = false;  // a seen marker after a span's first frame: lambda matters
  for (size_t i = 0; i < statistics.spans.size(); ++i) {
    const Chunk& span = statistics.spans[i];
    CHECK_EQ(static_cast<int>(statistics.span_states[i].size()), span.end - span.first);
    spans.push_back(Linearize(recording, statistics.span_states[i], span));
    likelihood_frames += span.end - span.first;
    const Linearized& added = spans.back();
    informative = informative || (added.first_observation.size() > 2 &&
                                  added.first_observation.back() > added.first_observation[1]);
  }
  if (!informative) return;  // the moment estimate as it is
  // Each span from its own diffuse start: their likelihoods add up. With
  // local levels, each frame's terms at each level of the grid are kept
  // (terms[span][level][frame]).
  const bool local = options_.intensity_bandwidth_s > 0.0;
  std::vector<std::vector<std::vector<double>>> terms(spans.size());
  const auto log_likelihood = [&spans, &terms](double log10_lambda, bool keep_terms) {
    double sum = 0.0;
    for (size_t s = 0; s < spans.size(); ++s) {
      std::vector<double>* frame_terms = keep_terms ? &terms[s].emplace_back() : nullptr;
      sum += FilterPass(spans[s], std::pow(10.0, log10_lambda), nullptr, nullptr, frame_terms);
    }
    return sum;
  };
  // lambda on a grid of half decades, then golden-section search on log
  // lambda between the best point's neighbours (to 0.01 decade).
  constexpr double kLowest = -2.0, kHighest = 4.0, kGridStep = 0.5;
  double best = kLowest, best_value = -std::numeric_limits<double>::infinity();
  double worst_value = std::numeric_limits<double>::infinity();
  std::vector<double> grid;
  for (double x = kLowest; x <= kHighest + 1e-9; x += kGridStep) {
    grid.push_back(x);
    const double value = log_likelihood(x, local);
    if (!std::isfinite(value)) return;  // a failed filter pass: the moment estimate as it is
    worst_value = std::min(worst_value, value);
    if (value > best_value) {
      best_value = value;
      best = x;
    }
  }
  // Flat (lambda makes no difference to the seen markers): the moments as they are.
  if (best_value - worst_value < 1e-9 * std::max(1.0, std::abs(best_value))) return;
  double a = std::max(kLowest, best - kGridStep), b = std::min(kHighest, best + kGridStep);
  const double golden = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - golden * (b - a), d = a + golden * (b - a);
  double fc = log_likelihood(c, false), fd = log_likelihood(d, false);
  for (int iteration = 0; iteration < 10; ++iteration) {
    if (fc > fd) {
      b = d, d = c, fd = fc;
      c = b - golden * (b - a), fc = log_likelihood(c, false);
    } else {
      a = c, c = d, fc = fd;
      d = a + golden * (b - a), fd = log_likelihood(d, false);
    }
  }
  const double refined = fc > fd ? c : d;
  if (std::max(fc, fd) > best_value) best = refined;
  summary_.likelihood_factor = std::pow(10.0, best);
  summary_.likelihood_frames = likelihood_frames;
  summary_.local_factor_min = summary_.local_factor_max = summary_.likelihood_factor;
  if (local) EstimateLocalLevels(recording, statistics.spans, spans, terms, grid, best);
  noise_scale_ = (summary_.likelihood_factor * noise_scale_).cwiseMax(1e-8).cwiseMin(1e8);
}

template <class Model>
void BatchSmoother<Model>::EstimateLocalLevels(const Recording& recording, const std::vector<Chunk>& spans,
                                               const std::vector<Linearized>& linearized,
                                               const std::vector<std::vector<std::vector<double>>>& terms,
                                               const std::vector<double>& log10_levels,
                                               double global_log10_level) {
  const int levels = static_cast<int>(log10_levels.size());
  CHECK_GE(levels, 3);
  CHECK_EQ(spans.size(), linearized.size());
  const double bandwidth_s = options_.intensity_bandwidth_s;
  const double reach_s = 4.0 * bandwidth_s;  // the kernel beyond is below exp(-8)
  std::vector<double> scale(recording.num_frames(), 1.0);
  std::vector<double> score(levels);
  double lowest = std::numeric_limits<double>::infinity(), highest = 0.0;  // of the levels set
  for (size_t s = 0; s < spans.size(); ++s) {
    const Chunk& span = spans[s];
    const int frames = span.end - span.first;
    CHECK_EQ(static_cast<int>(terms[s].size()), levels);
    const std::vector<int>& first_observation = linearized[s].first_observation;
    int low = 0, high = 0;  // the frames within reach of frame k: [low, high)
    for (int k = 0; k < frames; ++k) {
      const double t_s = recording.time_s(span.first + k);
      while (recording.time_s(span.first + low) < t_s - reach_s) ++low;
      while (high < frames && recording.time_s(span.first + high) <= t_s + reach_s) ++high;
      std::fill(score.begin(), score.end(), 0.0);
      double weight = 0.0;  // of the frames with a seen marker
      for (int j = low; j < high; ++j) {
        if (first_observation[j + 1] == first_observation[j]) continue;  // nothing seen
        const double u = (recording.time_s(span.first + j) - t_s) / bandwidth_s;
        const double w = std::exp(-0.5 * u * u);
        weight += w;
        for (int g = 0; g < levels; ++g) score[g] += w * terms[s][g][j];
      }
      // The capture's first frame has no step into it, and a frame whose
      // kernel weights of seen frames sum below 1e-3 (none within about 3.7
      // bandwidths) keeps the one level.
      if (span.first + k == 0 || weight < 1e-3) continue;
      const int best = static_cast<int>(std::max_element(score.begin(), score.end()) - score.begin());
      double log10_level = log10_levels[best];
      if (best > 0 && best + 1 < levels) {
        // The vertex of the parabola through the best level and its neighbours.
        const double a = score[best - 1], b = score[best], c = score[best + 1];
        const double curvature = a - 2.0 * b + c;
        if (curvature < 0.0) {
          const double offset = std::clamp(0.5 * (a - c) / curvature, -0.5, 0.5);
          log10_level += offset * (log10_levels[best + 1] - log10_levels[best]);
        }
      }
      scale[span.first + k] = std::pow(10.0, log10_level - global_log10_level);
    }
    // Through a run of frames with nothing seen, one level: the one at its
    // middle, on every step of the bridge (into its frames and into the first
    // seen frame after it). Nothing in the gap tells how the level changes
    // across it; with one level the bridge is the model's own interpolant (a
    // cubic for white-noise acceleration), not one bent by the kernel's
    // blend of the two ends.
    for (int k = 1; k < frames;) {
      if (first_observation[k + 1] > first_observation[k]) {
        ++k;
        continue;
      }
      int end = k;
      while (end < frames && first_observation[end + 1] == first_observation[end]) ++end;
      const double middle = scale[span.first + (k + end - 1) / 2];
      for (int j = k; j <= std::min(end, frames - 1); ++j) scale[span.first + j] = middle;
      k = end + 1;
    }
    for (int k = span.first == 0 ? 1 : 0; k < frames; ++k) {
      lowest = std::min(lowest, scale[span.first + k]);
      highest = std::max(highest, scale[span.first + k]);
    }
  }
  step_scale_ = std::move(scale);
  if (highest > 0.0) {
    summary_.local_factor_min = summary_.likelihood_factor * lowest;
    summary_.local_factor_max = summary_.likelihood_factor * highest;
  }
}

template <class Model>
Estimate BatchSmoother<Model>::MakeEstimate(const Recording& recording, int frame, const StateVector& x,
                                            const TangentMatrix* covariance) const {
  Estimate e;
  e.time_s = recording.time_s(frame);
  Model::FillPose(x.data(), params_.data(), Model::InputAt(controls_, options_.model, e.time_s),
                  &e.position_world_m, &e.yaw_rad, &e.q_world_body, &e.velocity_world_mps);
  e.covariance_valid = covariance != nullptr;
  if (covariance != nullptr) {
    // The pose block only: an estimate is kept per frame of the capture where
    // the output keeps them, and no consumer of the batch's reads the whole
    // state's (the two-filter smoother fuses the EKF's and the window's).
    constexpr int kPose = Model::kPoseTangentSize;
    e.pose_covariance = covariance->template topLeftCorner<kPose, kPose>();
  }
  const int m = recording.num_markers();
  e.marker_world_m.assign(m, Eigen::Vector3d::Zero());
  e.marker_source.assign(m, MarkerSource::kPredicted);
  bool any_measured = false;
  for (int i = 0; i < m; ++i) {
    Eigen::Vector3d world = body_.marker_body_m(i);  // planar: the height stays the body's
    Model::MarkerWorld(x.data(), layout_m_[i].data(), world.data());
    e.marker_world_m[i] = world;
    if (!recording.IsSeen(frame, i)) continue;
    const Eigen::Vector3d seen = recording.Position(frame, i);
    if ((seen.template head<kMarkerDim>() - world.template head<kMarkerDim>()).norm() >
        options_.outlier_gate_m) {
      ++e.markers_rejected;
      continue;
    }
    e.marker_world_m[i] = seen;
    e.marker_source[i] = MarkerSource::kMeasured;
    any_measured = true;
  }
  e.status = any_measured ? EstimateStatus::kTracking : EstimateStatus::kPredicted;
  return e;
}

template <class Model>
bool BatchSmoother<Model>::FitInitialPose(const Recording& recording, int f, StateVector* x) const {
  const Frame frame = recording.FrameAt(f);
  std::string fit_error;
  double rms_m = 0.0;
  return frame.NumSeen() >= Model::kMinMarkersForFit &&
         Model::FitPose(body_, frame, x->data(), &rms_m, &fit_error) && rms_m < options_.outlier_gate_m;
}

template <class Model>
std::vector<int> BatchSmoother<Model>::FittedFrames(const Recording& recording) const {
  std::vector<int> fitted;
  for (int f = 0; f < recording.num_frames(); ++f) {
    StateVector x = StateVector::Zero();
    if (FitInitialPose(recording, f, &x)) fitted.push_back(f);
  }
  return fitted;
}

template <class Model>
std::vector<typename BatchSmoother<Model>::StateVector> BatchSmoother<Model>::Initialization(
    const Recording& recording, int first, int end) const {
  CHECK(0 <= first && first <= end && end <= recording.num_frames());
  CHECK_EQ(recording.num_markers(), body_.num_markers());
  const std::vector<int> fitted = FittedFrames(recording);
  if (fitted.empty()) return {};
  Chunk frames;
  frames.first = first;
  frames.end = end;
  return InitialStates(recording, fitted, frames);
}

template <class Model>
std::vector<typename BatchSmoother<Model>::StateVector> BatchSmoother<Model>::InitialStates(
    const Recording& recording, const std::vector<int>& fitted, const Chunk& chunk) const {
  CHECK(!fitted.empty());
  auto fit = [this, &recording](int f) {
    StateVector x = StateVector::Zero();
    CHECK(FitInitialPose(recording, f, &x)) << "frame " << f << " was fitted before";
    return x;
  };
  // The knots a (the last fitted frame <= f, -1: none) and b (the first > f, -1: none).
  size_t k = std::upper_bound(fitted.begin(), fitted.end(), chunk.first) - fitted.begin();
  int a = k > 0 ? fitted[k - 1] : -1;
  int b = k < fitted.size() ? fitted[k] : -1;
  StateVector xa = a >= 0 ? fit(a) : StateVector::Zero();
  StateVector xb = b >= 0 ? fit(b) : StateVector::Zero();
  std::vector<StateVector> states(chunk.end - chunk.first);
  for (int f = chunk.first; f < chunk.end; ++f) {
    if (b >= 0 && f >= b) {
      a = b;
      xa = xb;
      ++k;
      b = k < fitted.size() ? fitted[k] : -1;
      if (b >= 0) xb = fit(b);
    }
    StateVector& x = states[f - chunk.first];
    if (a == f || b < 0) {
      x = xa;  // a fit, or held after the last
    } else if (a < 0) {
      x = xb;  // held before the first
    } else {
      TangentVector d;
      Model::Minus(xb.data(), xa.data(), d.data());
      const double alpha =
          (recording.time_s(f) - recording.time_s(a)) / (recording.time_s(b) - recording.time_s(a));
      const TangentVector step = alpha * d;
      Model::Plus(xa.data(), step.data(), x.data());
    }
  }
  return states;
}

template <class Model>
bool BatchSmoother<Model>::Smooth(const Recording& recording, std::vector<Estimate>* estimates,
                                  std::string* error, const BatchProgress& progress) {
  CHECK(error != nullptr);
  return CollectEstimates(recording.num_frames(), estimates,
                          [&](const BatchEstimateSink& sink) { return Smooth(recording, sink, error, progress); });
}

template <class Model>
bool BatchSmoother<Model>::Smooth(const Recording& recording, const BatchEstimateSink& sink, std::string* error,
                                  const BatchProgress& progress) {
  CHECK(sink && error != nullptr);
  summary_ = BatchSummary();
  noise_scale_.setOnes();
  step_scale_.clear();
  marker_noise_m_ = options_.marker_noise_stddev_m;
  layout_m_ = body_.LayoutHead<kMarkerDim>();
  const int n = recording.num_frames();
  if (recording.num_markers() != body_.num_markers()) {
    *error = "batch: the recording has " + std::to_string(recording.num_markers()) +
             " markers, the body " + std::to_string(body_.num_markers());
    return false;
  }
  if (n == 0) {
    *error = "batch: the recording has no frames";
    return false;
  }
  for (int f = 1; f < n; ++f) {
    if (!(recording.time_s(f) > recording.time_s(f - 1))) {
      *error = "batch: frame times must increase: frame " + std::to_string(f) + " at " +
               std::to_string(recording.time_s(f)) + " s after " + std::to_string(recording.time_s(f - 1)) + " s";
      return false;
    }
  }
  controls_ = ControlHistory();
  for (int f = 0; f < n; ++f) {
    if (const auto controls = recording.controls(f)) controls_.Add(recording.time_s(f), *controls);
  }
  if (kParamSize > 0 && controls_.empty()) {
    *error = std::string("batch: the ") + Model::kName + " model needs the controls in the recording";
    return false;
  }

  // Initialisation: pose fits where enough markers are seen, interpolated
  // between (InitialStates, per chunk).
  const std::vector<int> fitted = FittedFrames(recording);
  if (fitted.empty()) {
    *error = "batch: no frame has the " + std::to_string(Model::kMinMarkersForFit) +
             " markers a pose fit needs (a fit within " + std::to_string(options_.outlier_gate_m) + " m)";
    return false;
  }

  const std::vector<Chunk> chunks = MakeChunks(recording);
  summary_.frames = n;
  summary_.chunks = static_cast<int>(chunks.size());
  const int passes = options_.noise_passes + 1;
  const bool can_refine =
      options_.refine_layout && LayoutGaugeFactorOf<kMarkerDim>::CanHold(body_.LayoutHead<kMarkerDim>());
  const bool one_chunk = chunks.size() == 1;
  // The passes before the last gather the statistics of their solution for the
  // re-estimation, frame by frame; the last hands each chunk's frames to the
  // sink as it solves them. Neither keeps a state per frame of the capture.
  double earlier_passes_ms = 0.0;
  double unshared_ms = 0.0;  // the last pass's solve time of chunks that gave no frame
  for (int pass = 1; pass <= passes; ++pass) {
    const bool last_pass = pass == passes;
    NoiseStatistics statistics;
    if (!last_pass) statistics = StartNoiseStatistics(recording);
    // One chunk: refined in every solve. Several: refined in the passes before
    // the last, each chunk from the same layout, then their mean held.
    const bool refine = can_refine && (one_chunk || pass < passes);
    const std::vector<Eigen::Matrix<double, kMarkerDim, 1>> pass_layout = layout_m_;
    std::vector<Eigen::Matrix<double, kMarkerDim, 1>> layout_sum(layout_m_.size(),
                                                                 Eigen::Matrix<double, kMarkerDim, 1>::Zero());
    std::vector<double> layout_weight(layout_m_.size(), 0.0);
    for (size_t c = 0; c < chunks.size(); ++c) {
      if (progress) progress(pass, passes, static_cast<int>(c) + 1, static_cast<int>(chunks.size()));
      // Each chunk from the initialisation.
      std::vector<StateVector> states = InitialStates(recording, fitted, chunks[c]);
      layout_m_ = pass_layout;
      const double solved_ms = summary_.solve_ms;
      if (!SolveChunk(recording, chunks[c], refine, &states)) {
        *error = "batch: the solve of chunk " + std::to_string(c + 1) + " of " + std::to_string(chunks.size()) +
                 " failed";
        return false;
      }
      if (refine && !one_chunk) {
        for (size_t i = 0; i < layout_m_.size(); ++i) {
          int seen = 0;
          for (int f = chunks[c].first; f < chunks[c].end; ++f) seen += recording.IsSeen(f, static_cast<int>(i));
          layout_sum[i] += seen * layout_m_[i];
          layout_weight[i] += seen;
        }
      }
      // Frames of the chunk up to the middle of its overlap with the next.
      const int from = c == 0 ? chunks[c].first : (chunks[c].first + chunks[c - 1].end) / 2;
      const int to = c + 1 == chunks.size() ? chunks[c].end : (chunks[c + 1].first + chunks[c].end) / 2;
      if (!last_pass) {
        for (int f = from; f < to; ++f) {
          AddToNoiseStatistics(recording, f, states[f - chunks[c].first], &statistics);
        }
        continue;
      }
      // In the last pass every chunk has the same layout (held, or refined in
      // the one chunk): these frames are final. The solve time is shared over
      // the frames: the earlier passes' evenly, this chunk's over its frames
      // (the sum over the frames is summary_.solve_ms).
      unshared_ms += summary_.solve_ms - solved_ms;
      if (to <= from) continue;  // a chunk whose frames all went to its neighbours
      // The covariance of the chunk's states, linearised at its solution.
      std::vector<TangentMatrix> covariances;
      bool with_covariance = false;
      if (options_.compute_covariance) {
        const auto covariance_start = std::chrono::steady_clock::now();
        with_covariance = SmoothedCovariances(Linearize(recording, states, chunks[c]), &covariances);
        if (!with_covariance) ++summary_.covariance_failures;
        summary_.covariance_ms +=
            1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - covariance_start).count();
      }
      const double solve_us_per_frame = 1e3 * (earlier_passes_ms / n + unshared_ms / (to - from));
      unshared_ms = 0.0;
      for (int f = from; f < to; ++f) {
        const int i = f - chunks[c].first;
        Estimate e = MakeEstimate(recording, f, states[i], with_covariance ? &covariances[i] : nullptr);
        e.solve_us = solve_us_per_frame;
        sink(std::move(e));
      }
    }
    if (refine && !one_chunk) {
      for (size_t i = 0; i < layout_m_.size(); ++i) {
        layout_m_[i] = layout_weight[i] > 0.0 ? Eigen::Matrix<double, kMarkerDim, 1>(layout_sum[i] / layout_weight[i])
                                              : pass_layout[i];
      }
    }
    summary_.layout_refined = summary_.layout_refined || refine;
    if (!last_pass) {
      EstimateNoiseScale(recording, statistics);
      earlier_passes_ms = summary_.solve_ms;
    }
  }
  summary_.layout_body_m = body_.markers_body_m();
  for (size_t i = 0; i < layout_m_.size(); ++i) {
    summary_.layout_body_m[i].template head<kMarkerDim>() = layout_m_[i];
    summary_.layout_change_m =
        std::max(summary_.layout_change_m,
                 (layout_m_[i] - body_.marker_body_m(static_cast<int>(i)).template head<kMarkerDim>()).norm());
  }
  summary_.process_noise_scale = noise_scale_;
  summary_.marker_noise_m = marker_noise_m_;
  return true;
}

template class BatchSmoother<TruckModel>;
template class BatchSmoother<UnicycleModel>;
template class BatchSmoother<ConstantVelocity3dModel>;
template class BatchSmoother<ConstantAcceleration3dModel>;

namespace {

template <class Model>
bool SmoothBatchWith(const Recording& recording, const EstimatorConfig& config,
                     const typename Model::Options& model, const RigidBody& body, const BatchEstimateSink& sink,
                     std::string* error, const BatchProgress& progress, BatchSummary* summary) {
  BatchSmootherOptions<Model> options;
  static_cast<BatchOptions&>(options) = config.batch;
  options.marker_noise_stddev_m = config.marker_noise_stddev_m;
  options.model = model;
  std::unique_ptr<BatchSmoother<Model>> smoother = BatchSmoother<Model>::Create(options, body, error);
  if (smoother == nullptr) return false;
  const bool ok = smoother->Smooth(recording, sink, error, progress);
  if (summary != nullptr) *summary = smoother->summary();
  return ok;
}

}  // namespace

bool SmoothBatch(const Recording& recording, const EstimatorConfig& config, const RigidBody& body,
                 const BatchEstimateSink& sink, std::string* error, const BatchProgress& progress,
                 BatchSummary* summary) {
  CHECK(sink && error != nullptr);
  if (config.spatial && config.spatial_model == SpatialModelKind::kConstantAcceleration) {
    return SmoothBatchWith<ConstantAcceleration3dModel>(recording, config, config.model_ca_3d, body, sink,
                                                        error, progress, summary);
  }
  if (config.spatial) {
    return SmoothBatchWith<ConstantVelocity3dModel>(recording, config, config.model_3d, body, sink, error,
                                                    progress, summary);
  }
  if (config.model.kind == ProcessModelKind::kTruck) {
    return SmoothBatchWith<TruckModel>(recording, config, config.model.truck, body, sink, error, progress,
                                       summary);
  }
  return SmoothBatchWith<UnicycleModel>(recording, config, config.model.unicycle, body, sink, error, progress,
                                        summary);
}

bool SmoothBatch(const Recording& recording, const EstimatorConfig& config, const RigidBody& body,
                 std::vector<Estimate>* estimates, std::string* error, const BatchProgress& progress,
                 BatchSummary* summary) {
  CHECK(error != nullptr);
  return CollectEstimates(recording.num_frames(), estimates, [&](const BatchEstimateSink& sink) {
    return SmoothBatch(recording, config, body, sink, error, progress, summary);
  });
}

}  // namespace mocap
