// The four reference gap-fill methods of ../shared/data/REFERENCE.md, and the
// common interface through which mocap_evaluate also plugs in the estimators.
//
// A fill method receives one body's recording in which the hidden samples are
// "not seen" (together with the natural gaps of the capture), and the mask of
// the hidden samples. It returns a recording with the same labels and frames
// in which every hidden sample holds the method's prediction; a sample it cannot
// predict is NaN (counted as unfilled by the gap protocol). Samples that are
// not hidden are not read by the evaluation.
//
//  hold   causal   last seen position of the marker.
//  cv     causal   constant velocity of each marker: v = (p(g) - p(j)) / (t(g) - t(j)),
//                  g the marker's last seen frame before the gap, j the earliest seen
//                  frame in [g - round(0.1 s * rate), g - 1] (hold when there is none).
//  rigid  causal   where >= 3 markers are seen in the frame: least-squares rigid fit
//                  (FitRigidTransform<3>) of the layout to them, hidden markers placed
//                  by the fit.
//                  Otherwise constant-velocity extrapolation of the last fitted pose
//                  T(g) = (R_g, t_g): the velocity is taken between the fitted pose
//                  at g and the earliest fitted pose j within the 0.1 s before g,
//                  v = (t_g - t_j) / dt, w = log(R_g R_j^T) / dt (world frame, the
//                  body origin is the layout centroid), and
//                  R(t) = exp(w (t - t_g)) R_g, t(t) = t_g + v (t - t_g).
//                  Visible markers of a frame with fewer than 3 seen are ignored, as
//                  in REFERENCE.md.
//  spline  OFFLINE (uses the future)  per marker and coordinate, a natural cubic
//                  spline in time through the 10 seen samples before and the 10 seen
//                  samples after each run of unseen frames that contains hidden
//                  samples (fewer where the recording ends; linear with 2 samples).
//
// Causal methods compute frame f only from frames <= f.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/estimate.h"
#include "mocap/core/recording.h"

namespace mocap {

// Which samples (frame, marker) of a body recording are hidden.
class HiddenMask {
 public:
  HiddenMask() = default;
  HiddenMask(int num_frames, int num_markers);

  int num_frames() const { return num_frames_; }
  int num_markers() const { return num_markers_; }
  bool IsHidden(int frame, int marker) const {
    return hidden_[static_cast<size_t>(frame) * num_markers_ + marker] != 0;
  }
  void Hide(int frame, int marker);
  // Hides frames [first_frame, end_frame) of one marker (clipped to the recording).
  void HideFrames(int marker, int first_frame, int end_frame);
  int CountHidden() const;

 private:
  int num_frames_ = 0;
  int num_markers_ = 0;
  std::vector<uint8_t> hidden_;
};

// The recording with every hidden sample set to "not seen". CHECKs that the mask
// has the recording's size.
Recording ApplyHiddenMask(const Recording& body, const HiddenMask& hidden);

// The common interface (see the file comment).
using FillMethod =
    std::function<Recording(const Recording& body_with_hidden, const HiddenMask& hidden)>;

struct NamedFillMethod {
  std::string name;     // "hold", "cv", "rigid", "spline", "ekf", "window", ...
  bool offline = false; // true when the method uses frames after the one it fills
  FillMethod fill;
};

struct ReferenceFillOptions {
  double velocity_window_s = 0.1;  // cv and rigid: velocity over this look-back
  int spline_support_frames = 10;  // spline: seen samples used on each side of a gap
};

Recording FillHold(const Recording& body_with_hidden, const HiddenMask& hidden);
Recording FillConstantVelocity(const Recording& body_with_hidden, const HiddenMask& hidden,
                               const ReferenceFillOptions& options);
// layout_body_m: one body-frame point per marker (e.g. from ComputeMeanLayout).
Recording FillRigid(const Recording& body_with_hidden, const HiddenMask& hidden,
                    const std::vector<Eigen::Vector3d>& layout_body_m,
                    const ReferenceFillOptions& options);
Recording FillSpline(const Recording& body_with_hidden, const HiddenMask& hidden,
                     const ReferenceFillOptions& options);

// Each hidden sample of body_with_hidden set to the estimate's marker of its
// frame (estimates[f] describes frame f); uninitialised frames, and frames
// past the end of estimates, leave it unfilled (the protocol counts them).
Recording FillFromEstimates(const Recording& body_with_hidden, const HiddenMask& hidden,
                            const std::vector<Estimate>& estimates);

// hold, cv, rigid, spline (in that order) as named methods; rigid uses the layout.
std::vector<NamedFillMethod> ReferenceFillMethods(
    const std::vector<Eigen::Vector3d>& layout_body_m, const ReferenceFillOptions& options);

// Natural cubic spline (second derivative 0 at both ends) through (t_i, y_i),
// t strictly increasing. Evaluate returns NaN with no knots, the constant with
// one, and extrapolates linearly outside [t_0, t_n-1].
class NaturalCubicSpline {
 public:
  NaturalCubicSpline(std::vector<double> t, std::vector<double> y);
  double Evaluate(double t) const;

 private:
  std::vector<double> t_, y_, second_derivative_;
};

}  // namespace mocap
