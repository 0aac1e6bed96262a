#include "mocap/eval/gap_protocol.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

#include <glog/logging.h>

namespace mocap {
namespace {

// Uniform integer in [0, n) from the raw engine output (rejection sampling),
// identical on every standard library.
uint64_t UniformBelow(std::mt19937_64* rng, uint64_t n) {
  CHECK_GT(n, 0u);
  const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
  uint64_t draw;
  do {
    draw = (*rng)();
  } while (draw >= limit);
  return draw % n;
}

// The first `count` entries of *items become a uniform random subset (partial
// Fisher-Yates); the rest is discarded.
template <typename T>
void DrawSubset(std::mt19937_64* rng, size_t count, std::vector<T>* items) {
  count = std::min(count, items->size());
  for (size_t i = 0; i < count; ++i) {
    const size_t j = i + static_cast<size_t>(UniformBelow(rng, items->size() - i));
    std::swap((*items)[i], (*items)[j]);
  }
  items->resize(count);
}

uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// Frames j = 1, 2, ... before s whose time lies strictly within seen_before_s of
// the gap start: j / rate < seen_before_s (19 frames for 0.2 s at 100 Hz).
int SeenBeforeFrames(const Recording& body, const GapProtocolOptions& options) {
  const double frames = options.seen_before_s * body.rate_hz();
  return std::max(0, static_cast<int>(std::ceil(frames - 1e-9)) - 1);
}

// Markers seen in every frame of [first, last].
std::vector<int> MarkersSeenThroughout(const Recording& body, int first, int last) {
  std::vector<int> markers;
  for (int m = 0; m < body.num_markers(); ++m) {
    bool seen = true;
    for (int f = first; f <= last && seen; ++f) seen = body.IsSeen(f, m);
    if (seen) markers.push_back(m);
  }
  return markers;
}

std::string FormatGap(double gap_s) {
  std::ostringstream out;
  out << gap_s;
  return out.str();
}

}  // namespace

bool GapProtocolOptions::IsValid(std::string* error) const {
  if (gap_lengths_s.empty()) {
    *error = "gap protocol: no gap length given";
    return false;
  }
  for (double gap_s : gap_lengths_s) {
    if (!(gap_s > 0.0) || !std::isfinite(gap_s)) {
      *error = "gap protocol: gap length " + FormatGap(gap_s) + " s is not positive";
      return false;
    }
  }
  if (min_hidden < 1 || max_hidden < 0 || (max_hidden > 0 && max_hidden < min_hidden)) {
    *error = "gap protocol: hidden counts must satisfy 1 <= min_hidden <= max_hidden (or 0)";
    return false;
  }
  if (max_trials < 1) {
    *error = "gap protocol: max_trials must be at least 1";
    return false;
  }
  if (!(min_mean_speed_mps >= 0.0) || !(seen_before_s >= 0.0) || seen_after_frames < 0) {
    *error = "gap protocol: speed threshold and seen margins must not be negative";
    return false;
  }
  return true;
}

double MeanMarkerSpeedMps(const Recording& body, int first_frame, int end_frame) {
  double sum_mps = 0.0;
  int count = 0;
  for (int f = std::max(first_frame, 0); f + 1 < std::min(end_frame, body.num_frames()); ++f) {
    const double dt_s = body.time_s(f + 1) - body.time_s(f);
    if (!(dt_s > 0.0)) continue;
    for (int m = 0; m < body.num_markers(); ++m) {
      if (!body.IsSeen(f, m) || !body.IsSeen(f + 1, m)) continue;
      sum_mps += (body.Position(f + 1, m) - body.Position(f, m)).norm() / dt_s;
      ++count;
    }
  }
  return count > 0 ? sum_mps / count : 0.0;
}

std::vector<int> CandidateStartFrames(const Recording& body, int hidden_count, int gap_frames,
                                      const GapProtocolOptions& options) {
  std::vector<int> candidates;
  if (gap_frames < 1 || hidden_count < 1 || hidden_count > body.num_markers()) return candidates;
  const int before = SeenBeforeFrames(body, options);
  // seen_run[m][f]: number of consecutive frames ending at f where m is seen,
  // so "m seen throughout [a, b]" is seen_run[m][b] >= b - a + 1.
  std::vector<std::vector<int>> seen_run(body.num_markers(), std::vector<int>(body.num_frames()));
  for (int m = 0; m < body.num_markers(); ++m) {
    for (int f = 0; f < body.num_frames(); ++f) {
      seen_run[m][f] = body.IsSeen(f, m) ? (f > 0 ? seen_run[m][f - 1] : 0) + 1 : 0;
    }
  }
  for (int s = before; s + gap_frames + options.seen_after_frames <= body.num_frames(); ++s) {
    const int first = s - before;
    const int last = s + gap_frames + options.seen_after_frames - 1;
    int throughout = 0;
    for (int m = 0; m < body.num_markers(); ++m) {
      if (seen_run[m][last] >= last - first + 1) ++throughout;
    }
    if (throughout < hidden_count) continue;
    if (MeanMarkerSpeedMps(body, s, s + gap_frames) <= options.min_mean_speed_mps) continue;
    candidates.push_back(s);
  }
  return candidates;
}

std::vector<GapTrial> DrawGapTrials(const Recording& body, int hidden_count, int gap_frames,
                                    const GapProtocolOptions& options) {
  std::vector<int> starts = CandidateStartFrames(body, hidden_count, gap_frames, options);
  std::mt19937_64 rng(SplitMix64(options.seed ^ SplitMix64(static_cast<uint64_t>(hidden_count) *
                                                               1000003u +
                                                           static_cast<uint64_t>(gap_frames))));
  DrawSubset(&rng, static_cast<size_t>(options.max_trials), &starts);
  std::sort(starts.begin(), starts.end());
  const int before = SeenBeforeFrames(body, options);
  std::vector<GapTrial> trials;
  for (int s : starts) {
    GapTrial trial;
    trial.start_frame = s;
    trial.gap_frames = gap_frames;
    trial.window_first_frame = s - before;
    trial.window_last_frame = s + gap_frames + options.seen_after_frames - 1;
    std::vector<int> eligible =
        MarkersSeenThroughout(body, trial.window_first_frame, trial.window_last_frame);
    CHECK_GE(static_cast<int>(eligible.size()), hidden_count);
    DrawSubset(&rng, static_cast<size_t>(hidden_count), &eligible);
    std::sort(eligible.begin(), eligible.end());
    trial.hidden_markers = std::move(eligible);
    trials.push_back(std::move(trial));
  }
  return trials;
}

Recording SliceFrames(const Recording& recording, int first_frame, int last_frame) {
  CHECK(first_frame >= 0 && last_frame < recording.num_frames() && first_frame <= last_frame + 1);
  Recording out(recording.labels(), recording.rate_hz());
  out.first_frame_number = recording.first_frame_number + first_frame;
  out.manufacturer = recording.manufacturer;
  out.source_units = recording.source_units;
  out.planar = recording.planar;
  for (int f = first_frame; f <= last_frame; ++f) {
    const int g = out.AddFrame(recording.time_s(f));
    for (int m = 0; m < recording.num_markers(); ++m) {
      if (recording.IsSeen(f, m)) out.SetPosition(g, m, recording.Position(f, m));
    }
    if (const auto controls = recording.controls(f)) out.SetControls(g, *controls);
  }
  return out;
}

GapTrialFrames TrialFrames(const Recording& body, const GapTrial& trial, const GapProtocolOptions& options) {
  GapTrialFrames frames;
  if (options.history_s >= 0.0) {
    frames.first = std::max(0, trial.start_frame -
                                   static_cast<int>(std::lround(options.history_s * body.rate_hz())));
  }
  const int last = std::min(body.num_frames() - 1, trial.window_last_frame + options.extra_frames_after);
  frames.truth = SliceFrames(body, frames.first, last);
  frames.hidden = HiddenMask(frames.truth.num_frames(), frames.truth.num_markers());
  for (int m : trial.hidden_markers) {
    frames.hidden.HideFrames(m, trial.start_frame - frames.first,
                             trial.start_frame - frames.first + trial.gap_frames);
  }
  return frames;
}

void RunGapTrial(const Recording& body, const GapTrial& trial, const GapProtocolOptions& options,
                 const FillMethod& method, RmseAccumulator* rmse, int* unfilled) {
  CHECK(rmse != nullptr && unfilled != nullptr);
  const GapTrialFrames frames = TrialFrames(body, trial, options);
  const Recording& truth = frames.truth;
  const HiddenMask& hidden = frames.hidden;
  const Recording input = ApplyHiddenMask(truth, hidden);
  const Recording filled = method(input, hidden);
  CHECK_EQ(filled.num_frames(), truth.num_frames()) << "fill method changed the frame count";
  CHECK_EQ(filled.num_markers(), truth.num_markers()) << "fill method changed the markers";
  for (int f = 0; f < truth.num_frames(); ++f) {
    for (int m = 0; m < truth.num_markers(); ++m) {
      if (!hidden.IsHidden(f, m)) continue;
      if (!filled.IsSeen(f, m)) {
        ++*unfilled;
        continue;
      }
      rmse->Add(filled.Position(f, m), truth.Position(f, m));
    }
  }
}

bool RunGapProtocol(const Recording& body, const std::string& file_name,
                    const std::string& body_name, const std::vector<NamedFillMethod>& methods,
                    const GapProtocolOptions& options, std::vector<GapResultRow>* rows,
                    std::string* error, const GapProgressCallback& progress) {
  CHECK(rows != nullptr && error != nullptr);
  if (!options.IsValid(error)) return false;
  if (body.num_markers() < 1) {
    *error = "gap protocol: body '" + body_name + "' of '" + file_name + "' has no marker";
    return false;
  }
  if (!(body.rate_hz() > 0.0)) {
    *error = "gap protocol: '" + file_name + "' has no positive frame rate";
    return false;
  }
  const int max_hidden =
      options.max_hidden > 0 ? std::min(options.max_hidden, body.num_markers()) : body.num_markers();
  const int rows_total =
      std::max(0, max_hidden - options.min_hidden + 1) * static_cast<int>(options.gap_lengths_s.size());
  int rows_done = 0;
  rows->clear();
  for (int k = options.min_hidden; k <= max_hidden; ++k) {
    for (double gap_s : options.gap_lengths_s) {
      const int gap_frames = std::max(1, static_cast<int>(std::lround(gap_s * body.rate_hz())));
      const std::vector<GapTrial> trials = DrawGapTrials(body, k, gap_frames, options);
      if (!trials.empty()) {
        for (const NamedFillMethod& method : methods) {
          RmseAccumulator rmse;
          int unfilled = 0;
          std::vector<double> trial_rmse_m;
          for (const GapTrial& trial : trials) {
            RmseAccumulator trial_rmse;
            RunGapTrial(body, trial, options, method.fill, &trial_rmse, &unfilled);
            rmse.AddSquared(trial_rmse.sum_sq(), trial_rmse.count());
            if (trial_rmse.count() > 0) trial_rmse_m.push_back(trial_rmse.Rmse());
          }
          GapResultRow row;
          row.file = file_name;
          row.body = body_name;
          row.hidden = k;
          row.gap_s = gap_s;
          row.method = method.name;
          row.offline = method.offline;
          row.n = static_cast<int>(trials.size());
          row.hidden_marker_rmse_m = rmse.Rmse();
          row.unfilled_samples = unfilled;
          const double k = static_cast<double>(trial_rmse_m.size());
          if (k > 0) {
            double sum = 0.0, sum_sq = 0.0;
            for (double r : trial_rmse_m) sum += r;
            row.trial_rmse_mean_m = sum / k;
            for (double r : trial_rmse_m) sum_sq += (r - row.trial_rmse_mean_m) * (r - row.trial_rmse_mean_m);
            row.trial_rmse_ci95_m = k > 1 ? 1.96 * std::sqrt(sum_sq / (k - 1) / k) : 0.0;
          }
          rows->push_back(std::move(row));
        }
      }
      ++rows_done;
      if (progress) progress(rows_done, rows_total);
    }
  }
  return true;
}

}  // namespace mocap
