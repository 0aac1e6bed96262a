// The real-capture gap protocol of ../shared/data/REFERENCE.md.
//
// For each hidden count k (1..n markers) and gap length L (frames = round(L_s * rate)):
//  1. Candidate start frames s: the window of frames whose time lies strictly
//     within 0.2 s before the gap start (s - 19 at 100 Hz), the gap, and the 10
//     frames after it, [s - ceil(0.2 s * rate) + 1, s + L + 10), lies in the
//     recording, at least k markers are seen in every
//     frame of it (the same k or more markers throughout, so that the hidden ones
//     have ground truth), and the body's mean marker speed over the gap exceeds
//     0.2 m/s. The mean marker speed is the mean of |p(f+1) - p(f)| / dt over the
//     markers and the frame pairs f, f+1 inside [s, s + L) where both are seen.
//  2. Up to 60 candidates are drawn without replacement (all of them when fewer
//     exist), with a std::mt19937_64 seeded from (seed, k, L) so that every row is
//     reproducible on its own. Draws use the raw 64-bit engine output (rejection
//     sampling), not std::uniform_int_distribution, so they do not depend on the
//     standard library.
//  3. The k hidden markers of a trial: drawn at random (same engine) among the
//     markers seen in every frame of its window. They are hidden for [s, s + L);
//     the other markers keep their natural gaps.
//  4. The method runs on the frames [first, s + L + 10), first = 0 by default
//     (history_s limits it), so causal methods see nothing after the window. The
//     same trials are used for every method.
//     These bounds reproduce every n of REFERENCE.md (with the closed window
//     [s - 20, s + L + 10] at 100 Hz, the five Vicon rows with n < 60 get n - 1).
//  5. Per row and method: RMSE over all hidden samples of all trials (metres),
//     n = number of trials. Rows with no candidate are left out.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/eval/metrics.h"
#include "mocap/eval/reference_fill.h"

namespace mocap {

struct GapProtocolOptions {
  std::vector<double> gap_lengths_s = {0.25, 0.5, 1.0, 2.0};
  int min_hidden = 1;
  int max_hidden = 0;                // 0: up to all markers of the body
  int max_trials = 60;
  double min_mean_speed_mps = 0.2;
  double seen_before_s = 0.2;        // seen margin before the gap (strictly within)
  int seen_after_frames = 10;        // seen margin after the gap
  uint64_t seed = 1;
  // Frames given to the method start at max(0, s - round(history_s * rate));
  // negative: from frame 0. Only to bound the run time of slow estimators.
  double history_s = -1.0;
  // Frames given to the method after the window (clipped at the capture's
  // end): the look-ahead of a lagged estimator (--lag_ticks), so that the
  // gap's last frames are smoothed with as many newer frames as the lag.
  // Not scored; the trials do not depend on it.
  int extra_frames_after = 0;

  bool IsValid(std::string* error) const;
};

struct GapTrial {
  int start_frame = 0;          // s
  int gap_frames = 0;           // L
  int window_first_frame = 0;   // s - seen margin (first frame of the window)
  int window_last_frame = 0;    // s + L + seen_after_frames - 1 (inclusive)
  std::vector<int> hidden_markers;  // increasing marker indices
};

// Mean marker speed (m/s) over the frame pairs inside [first_frame, end_frame)
// (see the file comment); 0 when no pair has both samples seen.
double MeanMarkerSpeedMps(const Recording& body, int first_frame, int end_frame);

// Candidate start frames for k hidden markers and a gap of gap_frames, increasing.
std::vector<int> CandidateStartFrames(const Recording& body, int hidden_count, int gap_frames,
                                      const GapProtocolOptions& options);

// The seeded draw of steps 2 and 3 for one (k, L) row.
std::vector<GapTrial> DrawGapTrials(const Recording& body, int hidden_count, int gap_frames,
                                    const GapProtocolOptions& options);

// The frames a trial's method is given (step 4; history_s and
// extra_frames_after as in the options): the capture's slice, its frame 0
// being frame `first` of the body, and the mask of the trial's hidden samples
// in the slice's frames.
struct GapTrialFrames {
  int first = 0;
  Recording truth;
  HiddenMask hidden;
};
GapTrialFrames TrialFrames(const Recording& body, const GapTrial& trial, const GapProtocolOptions& options);

// Runs one trial of one method and adds its squared errors over the hidden
// samples to *rmse; samples left unfilled (non-finite) are counted in *unfilled.
void RunGapTrial(const Recording& body, const GapTrial& trial, const GapProtocolOptions& options,
                 const FillMethod& method, RmseAccumulator* rmse, int* unfilled);

// Called after each (k, L) row with the rows done and the total.
using GapProgressCallback = std::function<void(int rows_done, int rows_total)>;

// The whole protocol for every method; rows ordered by k, then L, then method
// order. Returns false with *error for invalid options or a body with no marker.
bool RunGapProtocol(const Recording& body, const std::string& file_name,
                    const std::string& body_name, const std::vector<NamedFillMethod>& methods,
                    const GapProtocolOptions& options, std::vector<GapResultRow>* rows,
                    std::string* error, const GapProgressCallback& progress = nullptr);

// The frames [first_frame, last_frame] (inclusive) of a recording, with
// labels, rate, controls and metadata.
Recording SliceFrames(const Recording& recording, int first_frame, int last_frame);

}  // namespace mocap
