#include "mocap/eval/fault_injection.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace mocap {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A double in [0, 1) from the raw 64-bit engine output (53 bits).
double Uniform01(std::mt19937_64* engine) {
  return static_cast<double>((*engine)() >> 11) * (1.0 / 9007199254740992.0);
}

// At least 1 frame; durations past a day's worth of frames are clamped there
// (the injections then reject the span as outside the recording).
int DurationFrames(double duration_s, double rate_hz) {
  const double frames = std::min(duration_s * rate_hz, 86400.0 * std::max(rate_hz, 1.0));
  if (!(frames >= 1.0)) return 1;
  return static_cast<int>(std::lround(frames));
}

bool CheckMarker(const Recording& recording, int marker, const char* what, std::string* error) {
  if (marker < 0 || marker >= recording.num_markers()) {
    *error = std::string(what) + ": marker " + std::to_string(marker) + " does not exist (" +
             std::to_string(recording.num_markers()) + " markers)";
    return false;
  }
  return true;
}

bool CheckSpan(const Recording& recording, const FrameSpan& span, const char* what,
               std::string* error) {
  if (span.first_frame < 0 || span.num_frames() < 1 || span.end_frame > recording.num_frames()) {
    *error = std::string(what) + ": frames [" + std::to_string(span.first_frame) + ", " +
             std::to_string(span.end_frame) + ") are not inside the recording's " +
             std::to_string(recording.num_frames()) + " frames";
    return false;
  }
  return true;
}

bool CheckPositive(double value, const char* what, const char* name, std::string* error) {
  if (!(std::isfinite(value) && value > 0.0)) {
    *error = std::string(what) + ": " + name + " must be > 0, got " + std::to_string(value);
    return false;
  }
  return true;
}

// Offsets the seen samples of `marker` over `span` by `offset_world_m`.
void OffsetSamples(Recording* recording, int marker, const FrameSpan& span,
                   const Eigen::Vector3d& offset_world_m) {
  for (int f = span.first_frame; f < span.end_frame; ++f) {
    if (!recording->IsSeen(f, marker)) continue;
    recording->SetPosition(f, marker, recording->Position(f, marker) + offset_world_m);
  }
}

}  // namespace

const char* ToString(FaultType type) {
  switch (type) {
    case FaultType::kSwap: return "swap";
    case FaultType::kGhost: return "ghost";
    case FaultType::kJump: return "jump";
    case FaultType::kReacquire: return "reacquire";
  }
  return "unknown";
}

bool ParseFaultType(const std::string& text, FaultType* type, std::string* error) {
  for (FaultType t : {FaultType::kSwap, FaultType::kGhost, FaultType::kJump, FaultType::kReacquire}) {
    if (text == ToString(t)) {
      *type = t;
      return true;
    }
  }
  *error = "unknown fault '" + text + "' (expected swap, ghost, jump or reacquire)";
  return false;
}

bool ParseFaultList(const std::string& text, std::vector<FaultType>* types, std::string* error) {
  types->clear();
  for (const std::string& item : SplitCommaList(text)) {
    FaultType type;
    if (!ParseFaultType(item, &type, error)) return false;
    if (std::find(types->begin(), types->end(), type) != types->end()) {
      *error = "fault '" + item + "' given twice";
      return false;
    }
    types->push_back(type);
  }
  if (types->empty()) {
    *error = "no fault given (expected some of swap, ghost, jump, reacquire)";
    return false;
  }
  return true;
}

Eigen::Vector3d RandomDirection(uint64_t seed, bool planar) {
  std::mt19937_64 engine(seed);
  const double azimuth_rad = 2.0 * kPi * Uniform01(&engine);
  if (planar) return Eigen::Vector3d(std::cos(azimuth_rad), std::sin(azimuth_rad), 0.0);
  // Uniform on the sphere: z uniform in [-1, 1], azimuth uniform.
  const double z = 2.0 * Uniform01(&engine) - 1.0;
  const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
  return Eigen::Vector3d(r * std::cos(azimuth_rad), r * std::sin(azimuth_rad), z);
}

bool InjectSwap(const Recording& recording, const SwapFault& fault, FaultedRecording* faulted,
                std::string* error) {
  const char* what = "swap fault";
  if (!CheckMarker(recording, fault.marker_a, what, error) ||
      !CheckMarker(recording, fault.marker_b, what, error) ||
      !CheckPositive(fault.duration_s, what, "duration_s", error)) {
    return false;
  }
  if (fault.marker_a == fault.marker_b) {
    *error = "swap fault: the two markers must differ, got " + std::to_string(fault.marker_a) + " twice";
    return false;
  }
  const FrameSpan span{fault.first_frame,
                       fault.first_frame + DurationFrames(fault.duration_s, recording.rate_hz())};
  if (!CheckSpan(recording, span, what, error)) return false;
  faulted->recording = recording;
  for (int f = span.first_frame; f < span.end_frame; ++f) {
    // Positions exchanged with their seen state (NaN = not seen).
    const Eigen::Vector3d a = recording.Position(f, fault.marker_a);
    const Eigen::Vector3d b = recording.Position(f, fault.marker_b);
    faulted->recording.SetPosition(f, fault.marker_a, b);
    faulted->recording.SetPosition(f, fault.marker_b, a);
  }
  faulted->span = span;
  faulted->markers = {fault.marker_a, fault.marker_b};
  return true;
}

bool InjectGhost(const Recording& recording, const GhostFault& fault, FaultedRecording* faulted,
                 std::string* error) {
  const char* what = "ghost fault";
  if (!CheckMarker(recording, fault.marker, what, error) ||
      !CheckPositive(fault.duration_s, what, "duration_s", error) ||
      !CheckPositive(fault.offset_m, what, "offset_m", error)) {
    return false;
  }
  const FrameSpan span{fault.first_frame,
                       fault.first_frame + DurationFrames(fault.duration_s, recording.rate_hz())};
  if (!CheckSpan(recording, span, what, error)) return false;
  faulted->recording = recording;
  OffsetSamples(&faulted->recording, fault.marker, span,
                fault.offset_m * RandomDirection(fault.seed, recording.planar));
  faulted->span = span;
  faulted->markers = {fault.marker};
  return true;
}

bool InjectJump(const Recording& recording, const JumpFault& fault, FaultedRecording* faulted,
                std::string* error) {
  const char* what = "jump fault";
  if (!CheckMarker(recording, fault.marker, what, error) ||
      !CheckPositive(fault.offset_m, what, "offset_m", error)) {
    return false;
  }
  if (fault.frames < 1) {
    *error = "jump fault: frames must be >= 1, got " + std::to_string(fault.frames);
    return false;
  }
  const FrameSpan span{fault.first_frame, fault.first_frame + fault.frames};
  if (!CheckSpan(recording, span, what, error)) return false;
  faulted->recording = recording;
  OffsetSamples(&faulted->recording, fault.marker, span,
                fault.offset_m * RandomDirection(fault.seed, recording.planar));
  faulted->span = span;
  faulted->markers = {fault.marker};
  return true;
}

bool InjectReacquire(const Recording& recording, const ReacquireFault& fault,
                     FaultedRecording* faulted, std::string* error) {
  const char* what = "reacquire fault";
  if (!CheckMarker(recording, fault.marker, what, error) ||
      !CheckPositive(fault.hidden_s, what, "hidden_s", error) ||
      !CheckPositive(fault.offset_m, what, "offset_m", error)) {
    return false;
  }
  if (!std::isfinite(fault.offset_s)) {
    *error = std::string(what) + ": offset_s must be finite (<= 0: to the end of the capture)";
    return false;
  }
  const int hidden_end = fault.first_frame + DurationFrames(fault.hidden_s, recording.rate_hz());
  const int end = fault.offset_s > 0.0
                      ? hidden_end + DurationFrames(fault.offset_s, recording.rate_hz())
                      : recording.num_frames();
  const FrameSpan span{fault.first_frame, end};
  if (!CheckSpan(recording, span, what, error)) return false;
  if (hidden_end >= end) {
    *error = "reacquire fault: the marker is hidden up to the end of the recording (frame " +
             std::to_string(hidden_end) + "), it is never re-acquired";
    return false;
  }
  faulted->recording = recording;
  for (int f = span.first_frame; f < hidden_end; ++f) faulted->recording.SetMissing(f, fault.marker);
  OffsetSamples(&faulted->recording, fault.marker, FrameSpan{hidden_end, end},
                fault.offset_m * RandomDirection(fault.seed, recording.planar));
  faulted->span = span;
  faulted->markers = {fault.marker};
  return true;
}

int DefaultFaultFrames(FaultType type, double rate_hz) {
  switch (type) {
    case FaultType::kSwap: return DurationFrames(SwapFault().duration_s, rate_hz);
    case FaultType::kGhost: return DurationFrames(GhostFault().duration_s, rate_hz);
    case FaultType::kJump: return JumpFault().frames;
    case FaultType::kReacquire:
      return DurationFrames(ReacquireFault().hidden_s, rate_hz) +
             DurationFrames(ReacquireFault().offset_s, rate_hz);
  }
  return 1;
}

bool InjectDefaultFault(const Recording& recording, FaultType type, int marker_a, int marker_b,
                        int first_frame, uint64_t seed, FaultedRecording* faulted,
                        std::string* error) {
  switch (type) {
    case FaultType::kSwap: {
      SwapFault fault;
      fault.marker_a = marker_a;
      fault.marker_b = marker_b;
      fault.first_frame = first_frame;
      return InjectSwap(recording, fault, faulted, error);
    }
    case FaultType::kGhost: {
      GhostFault fault;
      fault.marker = marker_a;
      fault.first_frame = first_frame;
      fault.seed = seed;
      return InjectGhost(recording, fault, faulted, error);
    }
    case FaultType::kJump: {
      JumpFault fault;
      fault.marker = marker_a;
      fault.first_frame = first_frame;
      fault.seed = seed;
      return InjectJump(recording, fault, faulted, error);
    }
    case FaultType::kReacquire: {
      ReacquireFault fault;
      fault.marker = marker_a;
      fault.first_frame = first_frame;
      fault.seed = seed;
      return InjectReacquire(recording, fault, faulted, error);
    }
  }
  *error = "unknown fault type";
  return false;
}

}  // namespace mocap
