#include "mocap/app/gap_fill.h"

namespace mocap {

bool WriteGapFilledCapture(const std::string& input_path, const Recording& recording,
                           const std::vector<std::vector<int>>& ticks,
                           const std::vector<BodySelection>& bodies,
                           const std::vector<const std::vector<Estimate>*>& estimates,
                           const std::string& output_path, GapFillSummary* summary,
                           std::string* error) {
  summary->filled_per_body.assign(bodies.size(), 0);
  summary->missing_per_body.assign(bodies.size(), 0);
  // Estimate k describes the newest frame of tick k.
  std::vector<int> estimate_frames;
  for (const std::vector<int>& tick : ticks) estimate_frames.push_back(tick.empty() ? -1 : tick.back());
  std::vector<C3dSampleFill> fills;
  for (size_t b = 0; b < bodies.size(); ++b) {
    const size_t before = fills.size();
    CollectBodyGapFills(recording, bodies[b].indices, estimate_frames, *estimates[b], &fills);
    summary->filled_per_body[b] = static_cast<int>(fills.size() - before);
    for (int f = 0; f < recording.num_frames(); ++f) {
      for (int point : bodies[b].indices) summary->missing_per_body[b] += recording.IsSeen(f, point) ? 0 : 1;
    }
  }
  return WriteGapFilledC3d(input_path, fills, output_path, &summary->file, error);
}

}  // namespace mocap
