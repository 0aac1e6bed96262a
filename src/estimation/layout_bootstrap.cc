#include "mocap/estimation/layout_bootstrap.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include <glog/logging.h>

namespace mocap {
namespace {

using Clock = std::chrono::steady_clock;
double MicrosecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::micro>(Clock::now() - start).count();
}

bool IsComplete(const Frame& frame) {
  return frame.NumSeen() == static_cast<int>(frame.marker_world_m.size());
}

}  // namespace

bool LayoutBootstrapOptions::IsValid(std::string* error) const {
  if (complete_frames < 1) {
    *error = "layout bootstrap: complete_frames must be >= 1, got " + std::to_string(complete_frames);
    return false;
  }
  if (!std::isfinite(max_wait_s) || max_wait_s < 0.0) {
    *error = "layout bootstrap: max_wait_s must be >= 0, got " + std::to_string(max_wait_s);
    return false;
  }
  if (retry_frames < 1) {
    *error = "layout bootstrap: retry_frames must be >= 1, got " + std::to_string(retry_frames);
    return false;
  }
  if (max_buffer_frames < complete_frames) {
    *error = "layout bootstrap: max_buffer_frames (" + std::to_string(max_buffer_frames) +
             ") must be >= complete_frames (" + std::to_string(complete_frames) + ")";
    return false;
  }
  if (!std::isfinite(min_distance_stddev_m) || min_distance_stddev_m <= 0.0) {
    *error = "layout bootstrap: min_distance_stddev_m must be > 0, got " +
             std::to_string(min_distance_stddev_m);
    return false;
  }
  return config.IsValid(error);
}

std::unique_ptr<LayoutBootstrapEstimator> LayoutBootstrapEstimator::Create(
    const LayoutBootstrapOptions& options, std::vector<std::string> labels, std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  const size_t needed = options.config.spatial ? 3 : 2;
  if (labels.size() < needed) {
    *error = std::string("layout bootstrap: a ") + (options.config.spatial ? "spatial" : "planar") +
             " body needs at least " + std::to_string(needed) + " markers, got " +
             std::to_string(labels.size());
    return nullptr;
  }
  return std::unique_ptr<LayoutBootstrapEstimator>(
      new LayoutBootstrapEstimator(options, std::move(labels)));
}

LayoutBootstrapEstimator::LayoutBootstrapEstimator(const LayoutBootstrapOptions& options,
                                                   std::vector<std::string> labels)
    : options_(options), labels_(std::move(labels)) {
  options_.calibration.planar = !options_.config.spatial;
  options_.calibration.align_x_with_motion = !options_.config.spatial;
}

bool LayoutBootstrapEstimator::TryCalibrate() {
  const double span_s = buffer_.back().time_s - buffer_.front().time_s;
  const double rate_hz = buffer_.size() > 1 && span_s > 0.0 ? (buffer_.size() - 1) / span_s : 0.0;
  Recording recording(labels_, rate_hz);
  std::vector<int> seen_count(labels_.size(), 0);
  for (const Frame& frame : buffer_) {
    const int f = recording.AddFrame(frame.time_s);
    for (size_t i = 0; i < labels_.size(); ++i) {
      if (!frame.marker_world_m[i]) continue;
      recording.SetPosition(f, static_cast<int>(i), *frame.marker_world_m[i]);
      ++seen_count[i];
    }
  }
  RigidBody body;
  std::string error;
  if (!RigidBody::Calibrate(recording, options_.calibration, &body, &error)) {
    last_error_ = "layout bootstrap at t = " + std::to_string(buffer_.back().time_s) + " s: " + error;
    return false;
  }
  EstimatorConfig config = options_.config;
  if (options_.refine_layout) config.window_3d.refine_layout = true;
  if (options_.distance_stddev_from_calibration) {
    const int least_seen = *std::min_element(seen_count.begin(), seen_count.end());
    const double stddev_m =
        std::max(options_.min_distance_stddev_m,
                 2.0 * config.marker_noise_stddev_m / std::sqrt(std::max(1, least_seen)));
    config.window.distance_stddev_m = stddev_m;
    config.window_3d.distance_stddev_m = stddev_m;
  }
  std::unique_ptr<Estimator> inner = CreateEstimator(config, body, &error);
  if (inner == nullptr) {
    last_error_ = "layout bootstrap: the estimator for the calibrated layout: " + error;
    return false;
  }
  body_ = body;
  inner_ = std::move(inner);
  calibration_time_s_ = buffer_.back().time_s;
  calibration_frames_ = static_cast<int>(buffer_.size());
  buffer_.clear();
  return true;
}

Estimate LayoutBootstrapEstimator::Update(const std::vector<Frame>& frames, double tick_time_s) {
  if (inner_ != nullptr) return inner_->Update(frames, tick_time_s);
  const Clock::time_point start = Clock::now();
  const int m = static_cast<int>(labels_.size());
  // Frame by frame, so that the calibration does not depend on how the frames
  // are grouped into ticks.
  for (size_t k = 0; k < frames.size(); ++k) {
    const Frame& frame = frames[k];
    CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), m)
        << "frame " << frame.frame_index << " does not hold the body's markers";
    buffer_.push_back(frame);
    if (IsComplete(frame)) ++buffered_complete_;
    ++frames_since_attempt_;
    if (static_cast<int>(buffer_.size()) > options_.max_buffer_frames) {
      if (IsComplete(buffer_.front())) --buffered_complete_;
      buffer_.pop_front();
    }
    const bool enough_complete = buffered_complete_ >= options_.complete_frames;
    const bool waited = buffer_.back().time_s - buffer_.front().time_s >= options_.max_wait_s;
    const bool retry = !attempted_ || frames_since_attempt_ >= options_.retry_frames;
    if (!(enough_complete || waited) || !retry) continue;
    attempted_ = true;
    frames_since_attempt_ = 0;
    if (TryCalibrate()) {
      // The inner estimator starts at the frame that completed the
      // calibration (its newest) and takes the tick's frames after it; the
      // earlier buffered ones went into the calibration only. solve_us then
      // covers the calibration too.
      const std::vector<Frame> rest(frames.begin() + static_cast<std::ptrdiff_t>(k), frames.end());
      Estimate e = inner_->Update(rest, tick_time_s);
      e.solve_us = MicrosecondsSince(start);
      return e;
    }
  }
  Estimate e;
  e.time_s = frames.empty() ? tick_time_s : frames.back().time_s;
  e.status = EstimateStatus::kCalibrating;
  SetMarkersSeenOnly(frames.empty() ? nullptr : &frames.back(), m, &e);
  e.solve_us = MicrosecondsSince(start);
  return e;
}

}  // namespace mocap
