// Marker faults injected into a recording (issue 13, "Bad markers"): pure
// functions that return the faulted copy and the frames the fault spans. Each
// fault starts at a given frame and lasts a duration in seconds (frames =
// round(duration_s * rate_hz), at least 1) or a number of frames; a fault that
// would run past the end of the recording, or names a marker that does not
// exist, is refused with an error. Samples that are not seen stay not seen
// (a ghost or a jump of a hidden marker is not invented). Random directions
// come from a std::mt19937_64 seeded by the fault's seed, converted from the
// raw engine output (no std:: distribution, so that the draw does not depend
// on the standard library); planar recordings (Recording::planar) get
// directions in the x-y plane, spatial ones on the sphere.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/recording.h"

namespace mocap {

enum class FaultType { kSwap, kGhost, kJump, kReacquire };
const char* ToString(FaultType type);
bool ParseFaultType(const std::string& text, FaultType* type, std::string* error);
// "swap,ghost,jump,reacquire" -> the types, in the given order (no repeats).
bool ParseFaultList(const std::string& text, std::vector<FaultType>* types, std::string* error);

// Frames [first_frame, end_frame) of a recording.
struct FrameSpan {
  int first_frame = 0;
  int end_frame = 0;
  int num_frames() const { return end_frame - first_frame; }
  bool Contains(int frame) const { return frame >= first_frame && frame < end_frame; }
};

struct FaultedRecording {
  Recording recording;
  FrameSpan span;            // the frames whose samples the fault changed (or hid)
  std::vector<int> markers;  // the markers it changed
};

// Two markers exchange their samples (a labelling swap), for duration_s.
struct SwapFault {
  int marker_a = 0;
  int marker_b = 1;
  int first_frame = 0;
  double duration_s = 1.0;
};

// A ghost (a reflection taken for the marker): the marker's seen samples
// replaced by a point offset_m from the real one, in one random direction
// (seeded) held for the whole fault, for duration_s.
struct GhostFault {
  int marker = 0;
  int first_frame = 0;
  double duration_s = 0.5;
  double offset_m = 0.02;
  uint64_t seed = 1;
};

// A marker jumping offset_m (one random direction, seeded) for `frames` frames.
struct JumpFault {
  int marker = 0;
  int first_frame = 0;
  int frames = 3;
  double offset_m = 0.05;
  uint64_t seed = 1;
};

// A marker lost (hidden) for hidden_s and re-acquired offset_m off (one random
// direction, seeded): its samples after the loss are offset for offset_s, or
// for the rest of the capture when offset_s <= 0. The span covers the loss and
// the offset samples.
struct ReacquireFault {
  int marker = 0;
  int first_frame = 0;
  double hidden_s = 0.5;
  double offset_m = 0.01;
  double offset_s = 1.0;
  uint64_t seed = 1;
};

bool InjectSwap(const Recording& recording, const SwapFault& fault, FaultedRecording* faulted,
                std::string* error);
bool InjectGhost(const Recording& recording, const GhostFault& fault, FaultedRecording* faulted,
                 std::string* error);
bool InjectJump(const Recording& recording, const JumpFault& fault, FaultedRecording* faulted,
                std::string* error);
bool InjectReacquire(const Recording& recording, const ReacquireFault& fault,
                     FaultedRecording* faulted, std::string* error);

// The frames a fault of `type` with its defaults lasts in a recording of rate_hz
// (reacquire: the loss plus the default offset span).
int DefaultFaultFrames(FaultType type, double rate_hz);

// A fault of `type` with its defaults (markers given: `marker_a`, and for the
// swap `marker_b`), starting at first_frame.
bool InjectDefaultFault(const Recording& recording, FaultType type, int marker_a, int marker_b,
                        int first_frame, uint64_t seed, FaultedRecording* faulted,
                        std::string* error);

// A unit direction drawn from the engine seeded by `seed`: in the x-y plane
// when planar, else on the sphere.
Eigen::Vector3d RandomDirection(uint64_t seed, bool planar);

}  // namespace mocap
