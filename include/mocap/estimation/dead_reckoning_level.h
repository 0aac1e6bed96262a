// The level of an estimator's process noise fitted online on its own dead
// reckoning (EkfOptions / WindowOptions::process_noise_level, flag
// --adapt_process_noise; docs/formulation.md, "The process noise's level from
// the estimator's own dead reckoning").
//
// Why: the process noise Q of a model is a white-noise stand-in for what the
// model leaves out. With markers seen its level hardly shows (the markers
// dominate the posterior); during a long occlusion it is all there is, and a
// level set for one kind of motion (a calibration drive full of command
// changes) is far too large for another (a steady circle, whose actuator
// error the estimator has already learnt). The level that matters there is the
// one of multi-second predictions, so it is fitted on them: every
// start_spacing_s a seen posterior x_0 (covariance P_0) starts an open-loop
// prediction with the model's own step; when the prediction reaches a horizon
// h at a tick where markers were fused again, it gives one sample
//   d = x_pred [-] x_post,  Cov(d) = Phi P_0 Phi^T + lambda B - P_post,  B = sum Phi_k Q_k Phi_k^T
// (Phi the transition from the start, Q_k the model's Q of each step at level
// 1, P_post the posterior covariance now; the posterior's error is orthogonal
// to d, a function of the data, hence the minus). The level lambda maximises
// the newest samples' Gaussian likelihood, d ~ N(0, Cov(d)): a sample whose
// start was uncertain (just after an initialisation, the velocity not yet
// known) says little about lambda and weighs little, where a mean-NEES
// criterion would let it pull the level down. Each sample is stored
// diagonalised once (B = L L^T, L^-1 (Phi P_0 Phi^T - P_post) L^-T = V diag(a)
// V^T, w = V^T L^-1 d), so that its log-likelihood is, up to a constant,
// -1/2 sum_i (w_i^2 / (a_i + lambda) + log(a_i + lambda)), n terms per sample
// and level (minus infinity where some a_i + lambda <= 0: a level below what
// the posterior itself needs): a grid in log lambda, refined by bisection on
// the sign of the derivative; at the bounds it is clamped. Until min_samples exist the
// level is 1 (the model's Q); with nothing seen no sample arrives and the
// level stays as it was, so an occlusion is predicted with the level learnt
// before it.
//
// The estimator multiplies every Q by level() (with it the random walk of its
// model parameters, a process noise too: the window's, and the EKF's when it
// estimates them). The criterion is the offline
// fit's on a calibration drive (process_noise_fit.h: the Gaussian likelihood of
// dead-reckoning errors over horizons), applied to the capture itself.
#pragma once

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace mocap {

struct DeadReckoningLevelOptions {
  // Off: the model's Q as configured (level 1).
  bool enabled = false;
  // Prediction horizons scored, s (ascending).
  std::vector<double> horizons_s = {0.5, 1.0, 2.0, 4.0};
  // A new open-loop prediction starts at most this often, s.
  double start_spacing_s = 0.5;
  // The newest samples kept (over all horizons): the fit's memory.
  int max_samples = 64;
  // Samples needed before the level leaves 1.
  int min_samples = 8;
  // Bounds of the level (a factor on Q).
  double min_level = 1e-3;
  double max_level = 1e3;

  bool IsValid(std::string* error) const {
    if (!enabled) return true;
    bool horizons_ok = !horizons_s.empty() && horizons_s.front() > 0.0;
    for (size_t i = 0; i < horizons_s.size() && horizons_ok; ++i) {
      horizons_ok = std::isfinite(horizons_s[i]) && (i == 0 || horizons_s[i] > horizons_s[i - 1]);
    }
    if (!horizons_ok) {
      *error = "dead-reckoning level: horizons_s must be finite, positive and strictly ascending";
      return false;
    }
    if (!(start_spacing_s > 0.0) || !std::isfinite(start_spacing_s) || min_samples < 1 ||
        max_samples < min_samples || !(min_level > 0.0) || !(max_level > min_level) ||
        !std::isfinite(max_level)) {
      *error = "dead-reckoning level: needs a finite start_spacing_s > 0, 1 <= min_samples <= "
               "max_samples, 0 < min_level < max_level finite";
      return false;
    }
    return true;
  }
};

// Model: a state model (mocap/model/state_model.h) for its sizes and Minus.
// kExtraSize: Euclidean entries the estimator carries after the model's
// tangent (the EKF's model parameters, EkfOptions::estimate_model_params):
// the predictions run on the whole error state (covariances of kTangentSize +
// kExtraSize), the samples are the model state's part of d, whose marginal
// Cov(d) is the top-left block of each term (a marginal of a Gaussian).
template <class Model, int kExtraSize = 0>
class DeadReckoningLevel {
 public:
  static constexpr int kStateSize = Model::kStateSize;
  static constexpr int kTangentSize = Model::kTangentSize;
  static constexpr int kErrorSize = kTangentSize + kExtraSize;
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using TangentVector = Eigen::Matrix<double, kTangentSize, 1>;
  using TangentMatrix = Eigen::Matrix<double, kTangentSize, kTangentSize>;
  using ExtraVector = Eigen::Matrix<double, (kExtraSize > 0 ? kExtraSize : 1), 1>;
  using ErrorMatrix = Eigen::Matrix<double, kErrorSize, kErrorSize>;

  explicit DeadReckoningLevel(const DeadReckoningLevelOptions& options) : options_(options) {}

  double level() const { return level_; }
  int samples() const { return static_cast<int>(samples_.size()); }

  // Every prediction step the estimator takes (dt_s from time_s), applied to
  // each open-loop prediction: step(x, time_s, dt_s, &next, &F, &Q) with Q at
  // level 1 (with kExtraSize > 0: step(x, extra, time_s, dt_s, &next, &F, &Q),
  // F and Q of the whole error state; the extra entries stay as they were).
  template <class StepFn>
  void Predict(double time_s, double dt_s, const StepFn& step) {
    StateVector next;
    ErrorMatrix F, Q;
    for (Prediction& p : predictions_) {
      if constexpr (kExtraSize == 0) {
        step(p.x, time_s, dt_s, &next, &F, &Q);
      } else {
        step(p.x, p.extra, time_s, dt_s, &next, &F, &Q);
      }
      p.x = next;
      p.A = F * p.A * F.transpose();
      p.B = F * p.B * F.transpose() + Q;
    }
  }

  // The estimator's posterior at time_s; fused: markers were fused into it.
  // Scores the predictions that reached a horizon, starts a new one, refits.
  // P: the covariance of the whole error state; extra: the extra entries.
  void Posterior(double time_s, const StateVector& x, const ErrorMatrix& P, bool fused) {
    static_assert(kExtraSize == 0, "give the extra entries");
    Posterior(time_s, x, ExtraVector::Zero(), P, fused);
  }
  void Posterior(double time_s, const StateVector& x, const ExtraVector& extra,
                 const ErrorMatrix& P, bool fused) {
    constexpr double kTolS = 1e-6;
    bool added = false;
    for (Prediction& p : predictions_) {
      // Every horizon passed since the last call is done; one sample at most
      // (a call after a pause would otherwise add the same one for each).
      bool passed = false;
      while (p.next_horizon < static_cast<int>(options_.horizons_s.size()) &&
             time_s - p.start_s >= options_.horizons_s[p.next_horizon] - kTolS) {
        passed = true;
        ++p.next_horizon;
      }
      if (passed && fused && AddSample(p, x, P)) added = true;
    }
    const int last = static_cast<int>(options_.horizons_s.size());
    predictions_.erase(std::remove_if(predictions_.begin(), predictions_.end(),
                                      [last](const Prediction& p) { return p.next_horizon >= last; }),
                       predictions_.end());
    while (static_cast<int>(samples_.size()) > options_.max_samples) samples_.pop_front();
    if (fused && (predictions_.empty() ||
                  time_s - predictions_.back().start_s >= options_.start_spacing_s - kTolS)) {
      Prediction p;
      p.start_s = time_s;
      p.x = x;
      p.extra = extra;
      p.A = P;
      p.B.setZero();
      predictions_.push_back(p);
    }
    if (added && static_cast<int>(samples_.size()) >= options_.min_samples) Refit();
  }

  // The kept samples' Gaussian log-likelihood at a level, up to a constant:
  // -1/2 sum (d^T C^-1 d + log det C), C = Cov(d) at that level (file
  // comment); minus infinity where some C is not positive definite.
  double LogLikelihood(double level) const {
    double sum = 0.0;
    for (const Sample& s : samples_) {
      const Eigen::Array<double, kTangentSize, 1> c = s.a.array() + level;
      if (!(c.minCoeff() > 0.0)) return -std::numeric_limits<double>::infinity();
      sum -= 0.5 * (s.w2.array() / c + c.log()).sum();
    }
    return sum;
  }
  // Its derivative in lambda: 1/2 sum (w_i^2 / c_i^2 - 1 / c_i), c_i = a_i + lambda;
  // +infinity below the levels where every C is positive definite (the
  // likelihood rises towards them).
  double Score(double level) const {
    double sum = 0.0;
    for (const Sample& s : samples_) {
      const Eigen::Array<double, kTangentSize, 1> c = s.a.array() + level;
      if (!(c.minCoeff() > 0.0)) return std::numeric_limits<double>::infinity();
      sum += 0.5 * (s.w2.array() / c.square() - 1.0 / c).sum();
    }
    return sum;
  }

 private:
  struct Prediction {
    double start_s = 0.0;
    StateVector x;
    ExtraVector extra;
    ErrorMatrix A, B;
    int next_horizon = 0;
  };
  // One sample diagonalised (file comment): w_i^2 and a_i.
  struct Sample {
    TangentVector w2, a;
  };

  // The sample of prediction p against the posterior (x, P); false when it is
  // not finite, B is not positive definite (no process noise over it), or no
  // level up to max_level makes its covariance positive definite (a posterior
  // that is not the optimal one, such as one reset to a fit with the initial
  // covariance, for which the minus in Cov(d) does not hold).
  bool AddSample(const Prediction& p, const StateVector& x, const ErrorMatrix& P) {
    TangentVector d;
    Model::Minus(p.x.data(), x.data(), d.data());
    const TangentMatrix A = (p.A - P).template topLeftCorner<kTangentSize, kTangentSize>();
    const TangentMatrix B = p.B.template topLeftCorner<kTangentSize, kTangentSize>();
    if (!d.allFinite() || !A.allFinite() || !B.allFinite()) return false;
    const Eigen::LLT<TangentMatrix> llt(B);
    if (llt.info() != Eigen::Success) return false;
    const TangentMatrix L_inv_A = llt.matrixL().solve(A);
    const TangentMatrix M = llt.matrixL().solve(L_inv_A.transpose());  // L^-1 A L^-T
    const Eigen::SelfAdjointEigenSolver<TangentMatrix> eigen(0.5 * (M + M.transpose()));
    if (eigen.info() != Eigen::Success) return false;
    Sample s;
    s.w2 = (eigen.eigenvectors().transpose() * llt.matrixL().solve(d)).array().square().matrix();
    s.a = eigen.eigenvalues();
    if (!(s.a.minCoeff() + options_.max_level > 0.0)) return false;
    samples_.push_back(s);
    return true;
  }

  // The maximum of the samples' log-likelihood over a grid in log lambda
  // (kGridPerDecade points a decade), refined by bisection on the sign of
  // its derivative in the bracket around it.
  void Refit() {
    constexpr int kGridPerDecade = 8;
    const double low = std::log(options_.min_level), high = std::log(options_.max_level);
    const int points = 1 + static_cast<int>(std::ceil((high - low) / std::log(10.0) * kGridPerDecade));
    const double step = (high - low) / (points - 1);
    int best = 0;
    double best_value = -std::numeric_limits<double>::infinity();
    for (int i = 0; i < points; ++i) {
      const double value = LogLikelihood(std::exp(low + i * step));
      if (value > best_value) {
        best_value = value;
        best = i;
      }
    }
    if (!std::isfinite(best_value)) return;  // no level fits every sample: keep the last
    double a = low + std::max(best - 1, 0) * step, b = low + std::min(best + 1, points - 1) * step;
    if (best == 0 || best == points - 1) {
      level_ = std::exp(low + best * step);
      return;
    }
    for (int i = 0; i < 30 && b - a > 1e-4; ++i) {
      const double mid = 0.5 * (a + b);
      (Score(std::exp(mid)) > 0.0 ? a : b) = mid;
    }
    level_ = std::exp(0.5 * (a + b));
  }

  DeadReckoningLevelOptions options_;
  double level_ = 1.0;
  std::vector<Prediction> predictions_;
  std::deque<Sample> samples_;
};

}  // namespace mocap
