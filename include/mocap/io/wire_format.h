// The live wire format (docs/wire_format.md): one JSON object per UDP datagram
// or per line of text.
//
// A frame, from a capture system or mocap_replay:
//   {"frame": 1203, "time_s": 12.03,
//    "markers": {"M1": [0.512, 1.204, 0.081], "M2": null},
//    "controls": {"u_throttle": 80, "u_steering": 61}}
// Metres and seconds. A marker that is null or absent was not seen; a
// 2-element array is a planar position (z = 0). Labels that are not markers of
// the body are ignored and counted (WireFrameInfo::unknown_labels).
//
// An estimate, one per tick of the live estimator (EstimateToWireJson).
//
// The parsers never throw and never abort on any input: malformed text gives
// false, the kind of the problem and a message naming the field.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/core/estimate.h"

namespace mocap {

// Why a message was rejected. Sources count rejections by kind.
enum class WireErrorKind {
  kNotJson,      // not parseable JSON (includes NaN/Infinity literals, truncation)
  kNotObject,    // valid JSON but not an object
  kTooLong,      // longer than kMaxWireMessageBytes
  kBadFrame,     // "frame" not a non-negative integer
  kBadTime,      // "time_s" missing, not a number or not finite
  kBadMarkers,   // "markers" missing or not an object
  kBadMarker,    // a marker of the body is not null / [x, y] / [x, y, z] of finite numbers
  kBadControls,  // "controls" not null / an object with finite u_throttle and u_steering
};
constexpr int kNumWireErrorKinds = 8;
const char* ToString(WireErrorKind kind);

// The largest message accepted (a UDP datagram cannot be larger).
constexpr size_t kMaxWireMessageBytes = 65507;

// What a parse learned besides the Frame.
struct WireFrameInfo {
  int64_t frame_number = -1;  // the "frame" field; -1 when absent
  int unknown_labels = 0;     // marker labels that are not markers of the body
  std::string first_unknown_label;
  bool planar = false;        // at least one marker came as [x, y]
};

// Parses one message for the body whose markers are `labels` (in the body's
// order). On success fills *frame (frame_index = the "frame" field, or -1 when
// absent; marker_world_m in label order) and *info (may be null). On failure
// returns false, sets *kind (may be null) and *error (a message naming the
// field, for example "markers.M1[2]: not a finite number").
bool ParseWireFrame(const std::string& text, const std::vector<std::string>& labels,
                    Frame* frame, WireFrameInfo* info, WireErrorKind* kind, std::string* error);

// The labels of a message's "markers" object, in the order they appear.
// False (with *error) when the message is not a frame.
bool WireMarkerLabels(const std::string& text, std::vector<std::string>* labels,
                      std::string* error);

// One line of JSON (no newline) for a frame of the body `labels`. Markers not
// seen are written as null; planar bodies write [x, y]. frame_index < 0 omits
// the "frame" field. Doubles are written so that they parse back exactly.
std::string FrameToWireJson(const Frame& frame, const std::vector<std::string>& labels,
                            bool planar);

// What an estimate message says besides the Estimate itself.
struct EstimateWireContext {
  std::string body;                 // body name (prefix or a user-chosen name)
  std::string mode;                 // estimator name: "ekf", "window"
  std::vector<std::string> labels;  // the body's marker labels
  bool planar = true;               // planar bodies omit z from markers
  int64_t tick = -1;                // tick index (omitted when < 0)
  int frames_used = -1;             // frames handed to the estimator this tick (omitted when < 0)
};

// One line of JSON (no newline):
//   {"time_s":12.03,"tick":7,"body":"truck","mode":"ekf","status":"tracking",
//    "frames_used":10,"lag_ticks":0,
//    "pose":{"x_m":..,"y_m":..,"z_m":..,"yaw_rad":..,"q_wxyz":[..4..]},
//    "velocity_mps":[vx,vy,vz],
//    "covariance":{"order":["x_m","y_m","yaw_rad"],"matrix":[[..],..]} or null,
//    "markers":{"M1":{"position_m":[x,y(,z)],"source":"measured"},..},
//    "solve_us":123.4,"markers_rejected":0}
// Non-finite numbers are written as null. time_s is the time of the state
// the estimate describes: with --lag_ticks = L, that of the tick L ticks
// before `tick` (lag_ticks says L; the last estimates of a finished input say
// how many newer ticks they had).
std::string EstimateToWireJson(const Estimate& estimate, const EstimateWireContext& context);

// Parses an estimate message back (for tests and downstream tools). Fills
// *estimate and, when not null, *context (body, mode, labels, tick).
bool ParseWireEstimate(const std::string& text, Estimate* estimate,
                       EstimateWireContext* context, std::string* error);

// Parses a status name written by ToString(EstimateStatus).
bool ParseEstimateStatus(const std::string& name, EstimateStatus* status);

}  // namespace mocap
