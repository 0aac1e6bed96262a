#include "mocap/eval/reference_fill.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/Geometry>
#include <glog/logging.h>

#include "mocap/model/rigid_fit.h"

namespace mocap {
namespace {

const Eigen::Vector3d kUnfilled =
    Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());

void CheckSizes(const Recording& body, const HiddenMask& hidden) {
  CHECK_EQ(hidden.num_frames(), body.num_frames());
  CHECK_EQ(hidden.num_markers(), body.num_markers());
}

int LookbackFrames(const Recording& body, const ReferenceFillOptions& options) {
  return std::max(1, static_cast<int>(std::lround(options.velocity_window_s * body.rate_hz())));
}

// Writes a prediction into a hidden sample. Recording::SetPosition turns NaN
// into "not seen", which is what an unfilled sample is.
void Put(Recording* out, int frame, int marker, const Eigen::Vector3d& position_world_m) {
  out->SetPosition(frame, marker, position_world_m);
}

}  // namespace

HiddenMask::HiddenMask(int num_frames, int num_markers)
    : num_frames_(num_frames),
      num_markers_(num_markers),
      hidden_(static_cast<size_t>(num_frames) * num_markers, 0) {
  CHECK(num_frames >= 0 && num_markers >= 0);
}

void HiddenMask::Hide(int frame, int marker) {
  CHECK(frame >= 0 && frame < num_frames_ && marker >= 0 && marker < num_markers_);
  hidden_[static_cast<size_t>(frame) * num_markers_ + marker] = 1;
}

void HiddenMask::HideFrames(int marker, int first_frame, int end_frame) {
  for (int f = std::max(first_frame, 0); f < std::min(end_frame, num_frames_); ++f) Hide(f, marker);
}

int HiddenMask::CountHidden() const {
  return static_cast<int>(std::count(hidden_.begin(), hidden_.end(), 1));
}

Recording ApplyHiddenMask(const Recording& body, const HiddenMask& hidden) {
  CheckSizes(body, hidden);
  Recording out = body;
  for (int f = 0; f < body.num_frames(); ++f) {
    for (int m = 0; m < body.num_markers(); ++m) {
      if (hidden.IsHidden(f, m)) out.SetMissing(f, m);
    }
  }
  return out;
}

Recording FillFromEstimates(const Recording& input, const HiddenMask& hidden,
                            const std::vector<Estimate>& estimates) {
  Recording filled = input;
  const int frames = std::min<int>(filled.num_frames(), static_cast<int>(estimates.size()));
  for (int f = 0; f < frames; ++f) {
    if (!HasPose(estimates[f].status)) continue;
    for (int m = 0; m < filled.num_markers(); ++m) {
      if (hidden.IsHidden(f, m)) filled.SetPosition(f, m, estimates[f].marker_world_m[m]);
    }
  }
  return filled;
}

Recording FillHold(const Recording& body, const HiddenMask& hidden) {
  CheckSizes(body, hidden);
  Recording out = body;
  for (int m = 0; m < body.num_markers(); ++m) {
    int last_seen = -1;
    for (int f = 0; f < body.num_frames(); ++f) {
      if (hidden.IsHidden(f, m)) {
        Put(&out, f, m, last_seen >= 0 ? body.Position(last_seen, m) : kUnfilled);
      } else if (body.IsSeen(f, m)) {
        last_seen = f;
      }
    }
  }
  return out;
}

Recording FillConstantVelocity(const Recording& body, const HiddenMask& hidden,
                               const ReferenceFillOptions& options) {
  CheckSizes(body, hidden);
  const int lookback = LookbackFrames(body, options);
  Recording out = body;
  for (int m = 0; m < body.num_markers(); ++m) {
    int last_seen = -1;
    for (int f = 0; f < body.num_frames(); ++f) {
      if (!hidden.IsHidden(f, m)) {
        if (body.IsSeen(f, m)) last_seen = f;
        continue;
      }
      if (last_seen < 0) {
        Put(&out, f, m, kUnfilled);
        continue;
      }
      int reference = -1;
      for (int j = std::max(0, last_seen - lookback); j < last_seen; ++j) {
        if (body.IsSeen(j, m)) {
          reference = j;
          break;
        }
      }
      const Eigen::Vector3d& p_last = body.Position(last_seen, m);
      Eigen::Vector3d velocity_mps = Eigen::Vector3d::Zero();
      if (reference >= 0) {
        velocity_mps = (p_last - body.Position(reference, m)) /
                       (body.time_s(last_seen) - body.time_s(reference));
      }
      Put(&out, f, m, p_last + velocity_mps * (body.time_s(f) - body.time_s(last_seen)));
    }
  }
  return out;
}

Recording FillRigid(const Recording& body, const HiddenMask& hidden,
                    const std::vector<Eigen::Vector3d>& layout_body_m,
                    const ReferenceFillOptions& options) {
  CheckSizes(body, hidden);
  CHECK_EQ(static_cast<int>(layout_body_m.size()), body.num_markers());
  const int num_markers = body.num_markers();
  const int lookback = LookbackFrames(body, options);
  Recording out = body;

  std::vector<bool> fitted(body.num_frames(), false);
  std::vector<Eigen::Isometry3d> pose(body.num_frames(), Eigen::Isometry3d::Identity());
  int last_fitted = -1;
  std::vector<Eigen::Vector3d> layout_seen, world_seen;
  const std::vector<double> no_weights;
  for (int f = 0; f < body.num_frames(); ++f) {
    layout_seen.clear();
    world_seen.clear();
    bool any_hidden = false;
    for (int m = 0; m < num_markers; ++m) {
      any_hidden = any_hidden || hidden.IsHidden(f, m);
      if (body.IsSeen(f, m)) {
        layout_seen.push_back(layout_body_m[m]);
        world_seen.push_back(body.Position(f, m));
      }
    }
    if (layout_seen.size() >= 3) {
      RigidFit3d fit;  // layout (body) -> world
      if (FitRigidTransform<3>(layout_seen, world_seen, no_weights, &fit)) {
        fitted[f] = true;
        pose[f] = fit.T_to_from();
      }
    }
    if (any_hidden) {
      Eigen::Isometry3d T_world_body;
      bool have_pose = true;
      if (fitted[f]) {
        T_world_body = pose[f];
      } else if (last_fitted < 0) {
        have_pose = false;
      } else {
        const int g = last_fitted;
        int j = -1;
        for (int k = std::max(0, g - lookback); k < g; ++k) {
          if (fitted[k]) {
            j = k;
            break;
          }
        }
        const double ahead_s = body.time_s(f) - body.time_s(g);
        T_world_body = pose[g];
        if (j >= 0) {
          const double dt_s = body.time_s(g) - body.time_s(j);
          const Eigen::Vector3d velocity_mps =
              (pose[g].translation() - pose[j].translation()) / dt_s;
          const Eigen::AngleAxisd delta(pose[g].linear() * pose[j].linear().transpose());
          const Eigen::Vector3d rate_radps = delta.axis() * (delta.angle() / dt_s);
          const double angle_rad = rate_radps.norm() * ahead_s;
          Eigen::Matrix3d rotation = pose[g].linear();
          if (angle_rad > 0.0) {
            rotation = Eigen::AngleAxisd(angle_rad, rate_radps.normalized()).toRotationMatrix() *
                       rotation;
          }
          T_world_body.linear() = rotation;
          T_world_body.translation() = pose[g].translation() + velocity_mps * ahead_s;
        }
      }
      for (int m = 0; m < num_markers; ++m) {
        if (!hidden.IsHidden(f, m)) continue;
        Put(&out, f, m, have_pose ? Eigen::Vector3d(T_world_body * layout_body_m[m]) : kUnfilled);
      }
    }
    if (fitted[f]) last_fitted = f;
  }
  return out;
}

Recording FillSpline(const Recording& body, const HiddenMask& hidden,
                     const ReferenceFillOptions& options) {
  CheckSizes(body, hidden);
  const int support = std::max(1, options.spline_support_frames);
  Recording out = body;
  for (int m = 0; m < body.num_markers(); ++m) {
    int f = 0;
    while (f < body.num_frames()) {
      if (body.IsSeen(f, m)) {
        ++f;
        continue;
      }
      // A run [run_begin, run_end) of unseen frames.
      const int run_begin = f;
      bool any_hidden = false;
      while (f < body.num_frames() && !body.IsSeen(f, m)) {
        any_hidden = any_hidden || hidden.IsHidden(f, m);
        ++f;
      }
      const int run_end = f;
      if (!any_hidden) continue;
      std::vector<int> knots;
      for (int k = run_begin - 1; k >= 0 && static_cast<int>(knots.size()) < support; --k) {
        if (body.IsSeen(k, m)) knots.push_back(k);
      }
      std::reverse(knots.begin(), knots.end());
      int after = 0;
      for (int k = run_end; k < body.num_frames() && after < support; ++k) {
        if (body.IsSeen(k, m)) {
          knots.push_back(k);
          ++after;
        }
      }
      std::vector<double> t;
      for (int k : knots) t.push_back(body.time_s(k));
      std::vector<NaturalCubicSpline> splines;
      for (int axis = 0; axis < 3; ++axis) {
        std::vector<double> y;
        for (int k : knots) y.push_back(body.Position(k, m)(axis));
        splines.emplace_back(t, std::move(y));
      }
      for (int h = run_begin; h < run_end; ++h) {
        if (!hidden.IsHidden(h, m)) continue;
        const double time_s = body.time_s(h);
        Put(&out, h, m,
            Eigen::Vector3d(splines[0].Evaluate(time_s), splines[1].Evaluate(time_s),
                            splines[2].Evaluate(time_s)));
      }
    }
  }
  return out;
}

std::vector<NamedFillMethod> ReferenceFillMethods(
    const std::vector<Eigen::Vector3d>& layout_body_m, const ReferenceFillOptions& options) {
  std::vector<NamedFillMethod> methods;
  methods.push_back({"hold", false, [](const Recording& body, const HiddenMask& hidden) {
                       return FillHold(body, hidden);
                     }});
  methods.push_back({"cv", false, [options](const Recording& body, const HiddenMask& hidden) {
                       return FillConstantVelocity(body, hidden, options);
                     }});
  methods.push_back(
      {"rigid", false, [layout_body_m, options](const Recording& body, const HiddenMask& hidden) {
         return FillRigid(body, hidden, layout_body_m, options);
       }});
  methods.push_back({"spline", true, [options](const Recording& body, const HiddenMask& hidden) {
                       return FillSpline(body, hidden, options);
                     }});
  return methods;
}

NaturalCubicSpline::NaturalCubicSpline(std::vector<double> t, std::vector<double> y)
    : t_(std::move(t)), y_(std::move(y)) {
  CHECK_EQ(t_.size(), y_.size());
  const int n = static_cast<int>(t_.size());
  for (int i = 1; i < n; ++i) CHECK_LT(t_[i - 1], t_[i]) << "knot times must increase";
  second_derivative_.assign(n, 0.0);
  if (n < 3) return;
  // Tridiagonal system for the interior second derivatives M_1..M_{n-2}
  // (M_0 = M_{n-1} = 0): h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1}
  //   = 6 ((y_{i+1} - y_i) / h_i - (y_i - y_{i-1}) / h_{i-1}). Thomas algorithm.
  std::vector<double> diag(n, 0.0), upper(n, 0.0), rhs(n, 0.0);
  for (int i = 1; i < n - 1; ++i) {
    const double h0 = t_[i] - t_[i - 1];
    const double h1 = t_[i + 1] - t_[i];
    diag[i] = 2.0 * (h0 + h1);
    upper[i] = h1;
    rhs[i] = 6.0 * ((y_[i + 1] - y_[i]) / h1 - (y_[i] - y_[i - 1]) / h0);
    if (i > 1) {
      const double factor = h0 / diag[i - 1];
      diag[i] -= factor * upper[i - 1];
      rhs[i] -= factor * rhs[i - 1];
    }
  }
  for (int i = n - 2; i >= 1; --i) {
    second_derivative_[i] = (rhs[i] - upper[i] * second_derivative_[i + 1]) / diag[i];
  }
}

double NaturalCubicSpline::Evaluate(double t) const {
  const int n = static_cast<int>(t_.size());
  if (n == 0) return std::numeric_limits<double>::quiet_NaN();
  if (n == 1) return y_[0];
  // Slope at an end of a natural spline: the segment's first derivative there.
  auto segment_slope = [this](int i, double at_t) {
    const double h = t_[i + 1] - t_[i];
    const double a = (t_[i + 1] - at_t) / h;
    const double b = (at_t - t_[i]) / h;
    return (y_[i + 1] - y_[i]) / h +
           h / 6.0 * (-(3.0 * a * a - 1.0) * second_derivative_[i] +
                      (3.0 * b * b - 1.0) * second_derivative_[i + 1]);
  };
  if (t <= t_.front()) return y_.front() + segment_slope(0, t_.front()) * (t - t_.front());
  if (t >= t_.back()) return y_.back() + segment_slope(n - 2, t_.back()) * (t - t_.back());
  const int i = static_cast<int>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin()) - 1;
  const double h = t_[i + 1] - t_[i];
  const double a = (t_[i + 1] - t) / h;
  const double b = (t - t_[i]) / h;
  return a * y_[i] + b * y_[i + 1] +
         ((a * a * a - a) * second_derivative_[i] + (b * b * b - b) * second_derivative_[i + 1]) *
             h * h / 6.0;
}

}  // namespace mocap
