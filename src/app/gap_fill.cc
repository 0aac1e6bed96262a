#include "mocap/app/gap_fill.h"

namespace mocap {

std::vector<int> EstimateFrames(const std::vector<std::vector<int>>& ticks) {
  std::vector<int> frames;
  frames.reserve(ticks.size());
  for (const std::vector<int>& tick : ticks) frames.push_back(tick.empty() ? -1 : tick.back());
  return frames;
}

bool WriteGapFilledCapture(const std::string& input_path, const std::vector<std::vector<int>>& ticks,
                           const std::vector<GapFillBody>& bodies,
                           const std::vector<const std::vector<Estimate>*>& estimates,
                           const std::string& output_path, GapFillSummary* summary, std::string* error) {
  const std::vector<int> estimate_frames = EstimateFrames(ticks);
  std::vector<std::vector<C3dSampleFill>> fills(bodies.size());
  for (size_t b = 0; b < bodies.size(); ++b) {
    CollectBodyGapFills(*bodies[b].recording, bodies[b].selection->indices, estimate_frames, *estimates[b],
                        &fills[b]);
  }
  return WriteGapFilledCapture(input_path, bodies, fills, output_path, summary, error);
}

bool WriteGapFilledCapture(const std::string& input_path, const std::vector<GapFillBody>& bodies,
                           const std::vector<std::vector<C3dSampleFill>>& fills,
                           const std::string& output_path, GapFillSummary* summary, std::string* error) {
  summary->filled_per_body.assign(bodies.size(), 0);
  summary->missing_per_body.assign(bodies.size(), 0);
  size_t total = 0;
  for (const std::vector<C3dSampleFill>& body_fills : fills) total += body_fills.size();
  std::vector<C3dSampleFill> all;
  all.reserve(total);
  for (size_t b = 0; b < bodies.size(); ++b) {
    all.insert(all.end(), fills[b].begin(), fills[b].end());
    summary->filled_per_body[b] = static_cast<int>(fills[b].size());
    const Recording& recording = *bodies[b].recording;
    for (int f = 0; f < recording.num_frames(); ++f) {
      for (int j = 0; j < recording.num_markers(); ++j) {
        summary->missing_per_body[b] += recording.IsSeen(f, j) ? 0 : 1;
      }
    }
  }
  return WriteGapFilledC3d(input_path, all, output_path, &summary->file, error);
}

}  // namespace mocap
