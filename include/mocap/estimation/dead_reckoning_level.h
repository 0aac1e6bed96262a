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
//   e = x_pred [-] x_post,   A = Phi P_0 Phi^T + P_post,   B = sum Phi_k Q_k Phi_k^T
// (Phi the transition from the start, Q_k the model's Q of each step at level
// 1, P_post the posterior covariance now). The level lambda solves
//   mean over the newest samples of e^T (A + lambda B)^-1 e = n   (n = tangent size),
// the mean NEES of the estimator's own dead reckoning equal to its dof. The
// left side decreases with lambda, so bisection in log lambda; at the bounds
// it is clamped. Until min_samples exist the level is 1 (the model's Q); with
// nothing seen no sample arrives and the level stays as it was, so an
// occlusion is predicted with the level learnt before it.
//
// The estimator multiplies every Q by level() (the window also the random walk
// of its model parameters, a process noise too). This is covariance matching on
// multi-step predictions (the same criterion as the offline fit on a
// calibration drive, process_noise_fit.h), done on the capture itself.
#pragma once

#include <algorithm>
#include <cmath>
#include <deque>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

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
    if (horizons_s.empty() || !std::is_sorted(horizons_s.begin(), horizons_s.end()) ||
        !(horizons_s.front() > 0.0)) {
      *error = "dead-reckoning level: horizons_s must be positive and ascending";
      return false;
    }
    if (!(start_spacing_s > 0.0) || min_samples < 1 || max_samples < min_samples ||
        !(min_level > 0.0) || !(max_level > min_level)) {
      *error = "dead-reckoning level: needs start_spacing_s > 0, 1 <= min_samples <= "
               "max_samples, 0 < min_level < max_level";
      return false;
    }
    return true;
  }
};

// Model: a state model (mocap/model/state_model.h) for its sizes and Minus.
template <class Model>
class DeadReckoningLevel {
 public:
  static constexpr int kStateSize = Model::kStateSize;
  static constexpr int kTangentSize = Model::kTangentSize;
  using StateVector = Eigen::Matrix<double, kStateSize, 1>;
  using TangentVector = Eigen::Matrix<double, kTangentSize, 1>;
  using TangentMatrix = Eigen::Matrix<double, kTangentSize, kTangentSize>;

  explicit DeadReckoningLevel(const DeadReckoningLevelOptions& options) : options_(options) {}

  double level() const { return level_; }
  int samples() const { return static_cast<int>(samples_.size()); }

  // Every prediction step the estimator takes (dt_s from time_s), applied to
  // each open-loop prediction: step(x, time_s, dt_s, &next, &F, &Q) with Q at
  // level 1.
  template <class StepFn>
  void Predict(double time_s, double dt_s, const StepFn& step) {
    StateVector next;
    TangentMatrix F, Q;
    for (Prediction& p : predictions_) {
      step(p.x, time_s, dt_s, &next, &F, &Q);
      p.x = next;
      p.A = F * p.A * F.transpose();
      p.B = F * p.B * F.transpose() + Q;
    }
  }

  // The estimator's posterior at time_s; fused: markers were fused into it.
  // Scores the predictions that reached a horizon, starts a new one, refits.
  void Posterior(double time_s, const StateVector& x, const TangentMatrix& P, bool fused) {
    constexpr double kTolS = 1e-6;
    bool added = false;
    for (Prediction& p : predictions_) {
      while (p.next_horizon < static_cast<int>(options_.horizons_s.size()) &&
             time_s - p.start_s >= options_.horizons_s[p.next_horizon] - kTolS) {
        if (fused) {
          Sample s;
          Model::Minus(p.x.data(), x.data(), s.e.data());
          s.A = p.A + P;
          s.B = p.B;
          if (s.e.allFinite() && s.A.allFinite() && s.B.allFinite()) {
            samples_.push_back(s);
            added = true;
          }
        }
        ++p.next_horizon;
      }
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
      p.A = P;
      p.B.setZero();
      predictions_.push_back(p);
    }
    if (added && static_cast<int>(samples_.size()) >= options_.min_samples) Refit();
  }

  // The mean NEES of the kept samples at a level (for the tests).
  double MeanNees(double level) const {
    double sum = 0.0;
    for (const Sample& s : samples_) {
      const TangentMatrix C = s.A + level * s.B;
      sum += s.e.dot(C.ldlt().solve(s.e));
    }
    return samples_.empty() ? 0.0 : sum / samples_.size();
  }

 private:
  struct Prediction {
    double start_s = 0.0;
    StateVector x;
    TangentMatrix A, B;
    int next_horizon = 0;
  };
  struct Sample {
    TangentVector e;
    TangentMatrix A, B;
  };

  void Refit() {
    const double target = kTangentSize;
    double low = std::log(options_.min_level), high = std::log(options_.max_level);
    if (MeanNees(std::exp(low)) <= target) {
      level_ = options_.min_level;
      return;
    }
    if (MeanNees(std::exp(high)) >= target) {
      level_ = options_.max_level;
      return;
    }
    for (int i = 0; i < 40 && high - low > 1e-3; ++i) {
      const double mid = 0.5 * (low + high);
      (MeanNees(std::exp(mid)) > target ? low : high) = mid;
    }
    level_ = std::exp(0.5 * (low + high));
  }

  DeadReckoningLevelOptions options_;
  double level_ = 1.0;
  std::vector<Prediction> predictions_;
  std::deque<Sample> samples_;
};

}  // namespace mocap
