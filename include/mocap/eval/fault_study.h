// The fault study of issue 13 (mocap_evaluate --faults=swap,ghost,jump,reacquire):
// marker faults (fault_injection.h) injected at seeded random times into the
// simulated paper drive (the truck of paper_cases.h, case 1: nothing hidden,
// several seeds) or into a real capture, each method run on the unfaulted and
// on every faulted recording, and scored against its own unfaulted run.
//
// Per tick (an estimate), the marker error is the RMS over all the body's
// marker outputs of |m_faulted - m_unfaulted| and the position error
// |p_faulted - p_unfaulted| (the body point). Per fault and method, over all
// trials:
// - during: the RMSE over the ticks whose time lies within the fault's frames;
// - after: the RMSE over the ticks up to after_s after the fault's last frame;
// - recovery: the ticks after the fault's last frame until the first tick from
//   which the marker error stays below recovery_threshold_m to the end of the
//   run (0: already below at the first tick after the fault); a trial whose
//   error never stays below is counted as not recovered;
// - rejected: the markers the estimator reported rejected (markers_rejected)
//   over the during and after ticks, per trial, and the same over the same
//   ticks of the unfaulted run.
// Trials: the fault starts at the newest frame of a tick (so that a 3-frame
// jump is seen by a tick also when a tick holds several frames), drawn
// uniformly (std::mt19937_64 seeded from the seed and the fault, raw engine
// output) at least margin_before_s after the first frame and ending at least
// margin_after_s before the last; its markers are drawn among those seen in
// every frame of the fault.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/eval/fault_injection.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct FaultStudyOptions {
  std::vector<FaultType> faults = {FaultType::kSwap, FaultType::kGhost, FaultType::kJump,
                                   FaultType::kReacquire};
  // Estimator methods: ekf, window and their lagged outputs (ekf@L, window@L).
  std::vector<std::string> methods = {"ekf", "window", "ekf@10", "window@10"};
  int trials = 6;  // per fault and recording
  uint64_t seed = 1;
  double after_s = 0.5;
  // Recovered once the marker error stays below this: the marker noise sigma
  // of the estimators' default (1 mm), m.
  double recovery_threshold_m = 0.001;
  // Faults start at least margin_before_s after the first frame (the
  // estimators settled, the window full) and end at least margin_after_s
  // before the last (the after_s window and some ticks to recover), s.
  double margin_before_s = 1.0;
  double margin_after_s = 1.0;

  bool IsValid(std::string* error) const;
};

// The sums of one (fault, method) cell over its trials.
struct FaultCell {
  std::string fault;
  std::string method;
  int trials = 0;
  double marker_sq_during = 0.0, marker_sq_after = 0.0;  // squared marker errors, m^2
  int64_t marker_samples_during = 0, marker_samples_after = 0;
  double position_sq_during = 0.0, position_sq_after = 0.0;
  int64_t ticks_during = 0, ticks_after = 0;
  int64_t recovery_ticks_sum = 0;
  int recovery_ticks_max = 0;
  int recovered = 0;
  int64_t rejected = 0, rejected_unfaulted = 0;

  double MarkerRmseDuringM() const;
  double MarkerRmseAfterM() const;
  double PositionRmseDuringM() const;
  double PositionRmseAfterM() const;
  double MeanRecoveryTicks() const;  // over the recovered trials (NaN when none)
  double RejectedPerTrial() const;
  double RejectedUnfaultedPerTrial() const;
};

// The study on one recording (body_recording: the body's markers in the body's
// label order; config: the base configuration, its mode and lag set per
// method). Cells are added to *cells (one per fault and method, in that order;
// cells already there with the same fault and method are added to).
bool RunFaultStudyOnRecording(const Recording& body_recording, const RigidBody& body,
                              const EstimatorConfig& config, const FaultStudyOptions& options,
                              std::vector<FaultCell>* cells, std::string* error);

// The simulated paper drive (case 1 of paper_cases.h, the actuator model fitted
// on its calibration drive) for seeds seed .. seed + seeds - 1.
bool RunSimulatedFaultStudy(const FaultStudyOptions& options, int seeds,
                            std::vector<FaultCell>* cells, std::string* error);

// A markdown table of the cells.
std::string FaultTableMarkdown(const std::vector<FaultCell>& cells, const FaultStudyOptions& options);

// mocap_evaluate --faults=...: the simulated drive, or --input with a body.
struct FaultStudyRequest {
  std::string faults;       // "swap,ghost,jump,reacquire"
  std::string input;        // real capture; empty: the simulated paper drive
  std::string body_prefix;
  std::string markers;
  std::string model;        // --input: constant_velocity_3d (default), constant_acceleration_3d or unicycle
  std::string methods;      // empty: ekf,window,ekf@10,window@10
  uint64_t seed = 1;
  int seeds = 1;            // simulated drives
  int trials = 6;           // per fault (and drive)
  bool progress = true;
};

// Prints the table to `out`. False with *error; *exit_code 2 for a bad
// request, 1 for a failed run.
bool RunFaultStudyRequest(const FaultStudyRequest& request, std::FILE* out, int* exit_code,
                          std::string* error);

}  // namespace mocap
