// Online (causal) start of an estimator whose body layout is not known in
// advance: an Estimator decorator that buffers the first frames, returns
// kCalibrating estimates (the seen markers as measured, the others NaN) until
// it has enough of them, calibrates the layout from those frames only
// (RigidBody::Calibrate: from the complete frames, else from the partially
// seen ones), builds the inner estimator with CreateEstimator and feeds it
// every frame from then on. The inner estimator never sees the buffered
// frames, so the distances of the early calibration (the window's distance
// factors, with their uncertainty) and the observations the window adds later
// are independent information. A window with layout blocks (planar always,
// 3D with WindowSmoother3dOptions::refine_layout) then refines the layout while
// running.
//
// When calibrate: at the first frame (in capture order, however the frames
// are grouped into ticks) where either
//   - the buffer holds at least `complete_frames` frames with every marker seen, or
//   - the buffered frames span at least `max_wait_s` and a calibration succeeds
//     (complete frames when there are min_complete_frames of them, else the
//     partially seen ones);
// a failed attempt is retried after `retry_frames` more frames. The buffer keeps
// at most `max_buffer_frames` (the oldest are dropped). The inner estimator's
// first update gets that frame and the tick's frames after it. So a live run,
// whose ticks group the frames by arrival, learns the same layout from the same
// frames as an offline run of the same capture.
//
// The truck model's actuator fit stays offline: the inner configuration's
// actuator values are used as given.
#pragma once

#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "mocap/estimation/estimator.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct LayoutBootstrapOptions {
  // The inner estimator (mode, model, noise). config.spatial selects a 3D
  // calibration (planar = false, no alignment with motion) or a planar one.
  EstimatorConfig config;
  // Calibration options; `planar` and `align_x_with_motion` are set from
  // config.spatial.
  RigidBodyCalibrationOptions calibration;
  int complete_frames = 50;
  double max_wait_s = 0.5;
  int retry_frames = 10;
  int max_buffer_frames = 3000;
  // Set the windows' distance_stddev_m from the calibration: the uncertainty of
  // a distance from n frames is about 2 sigma_marker / sqrt(n) (each marker's
  // mean over n frames is good to sigma sqrt(2/n) per axis, including the pose
  // fit), floored at min_distance_stddev_m.
  bool distance_stddev_from_calibration = true;
  double min_distance_stddev_m = 1e-5;
  // Turn on WindowSmoother3dOptions::refine_layout for the 3D window (an early
  // layout is what the refinement is for; the planar window always refines).
  bool refine_layout = true;

  bool IsValid(std::string* error) const;
};

class LayoutBootstrapEstimator : public Estimator {
 public:
  // labels: the body's markers (every Frame holds them in this order).
  // nullptr with *error for invalid options (checked through the inner config).
  static std::unique_ptr<LayoutBootstrapEstimator> Create(const LayoutBootstrapOptions& options,
                                                          std::vector<std::string> labels,
                                                          std::string* error);

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::vector<Estimate> Flush() override { return inner_ != nullptr ? inner_->Flush() : std::vector<Estimate>(); }
  std::string name() const override { return options_.config.mode; }
  // The inner estimator's, once calibrated (empty before).
  std::string SolveDescription() const override {
    return inner_ != nullptr ? inner_->SolveDescription() : std::string();
  }

  bool calibrated() const { return inner_ != nullptr; }
  // The layout calibrated from the first frames (valid once calibrated()).
  const RigidBody& initial_body() const { return body_; }
  // Capture time of the newest frame used for the calibration, and how many
  // buffered frames it had (valid once calibrated()).
  double calibration_time_s() const { return calibration_time_s_; }
  int calibration_frames() const { return calibration_frames_; }
  // Progress before the calibration: the frames buffered, how many of them
  // have every marker seen (of options().complete_frames needed), and the
  // capture time they span (of options().max_wait_s).
  int buffered_frames() const { return static_cast<int>(buffer_.size()); }
  int buffered_complete_frames() const { return buffered_complete_; }
  double buffered_span_s() const {
    return buffer_.empty() ? 0.0 : buffer_.back().time_s - buffer_.front().time_s;
  }
  const LayoutBootstrapOptions& options() const { return options_; }
  // The message of the last failed calibration attempt (empty when none failed).
  const std::string& last_calibration_error() const { return last_error_; }
  // The inner estimator (nullptr before the calibration).
  Estimator* inner() const { return inner_.get(); }

 private:
  LayoutBootstrapEstimator(const LayoutBootstrapOptions& options, std::vector<std::string> labels);
  // Calibrates from the buffer and creates the inner estimator; false (and
  // last_error_) when the frames do not fix the layout yet. A failure to create
  // the inner estimator from a calibrated layout is also reported there.
  bool TryCalibrate();

  LayoutBootstrapOptions options_;
  std::vector<std::string> labels_;
  std::deque<Frame> buffer_;
  int buffered_complete_ = 0;
  int frames_since_attempt_ = 0;
  bool attempted_ = false;
  RigidBody body_;
  std::unique_ptr<Estimator> inner_;
  double calibration_time_s_ = 0.0;
  int calibration_frames_ = 0;
  std::string last_error_;
};

}  // namespace mocap
