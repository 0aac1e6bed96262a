// Gap-filled C3D output: a copy of a C3D file in which chosen not-seen point
// samples are overwritten with estimated positions, everything else left
// byte for byte as it was.
//
// The input's bytes are copied and only the 4 words (x, y, z, camera
// mask/residual) of each filled sample are rewritten in the data section, in
// the file's own processor format (Intel, DEC, MIPS) and storage (float, or
// int16 counts of POINT:SCALE). Header, parameter section, analog samples and
// every other point sample stay bit-identical.
//
// A filled sample carries the residual word 0 (camera mask 0, residual 0): by
// the C3D specification (C3D.ORG user guide, "Notes for programmers - Integer
// 3D data" and "3D Data - Floating-point Format") a valid point that was
// interpolated, filtered or otherwise computed, not measured by cameras.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/recording.h"
#include "mocap/core/estimate.h"

namespace mocap {

// The residual word of a filled sample (camera mask 0, residual 0: computed).
constexpr int kC3dFilledResidualWord = 0;

// One sample to fill: point `point` (0-based, file order) of frame `frame`
// (0-based, as the reader numbers the frames) at position_world_m (metres).
struct C3dSampleFill {
  int frame = 0;
  int point = 0;
  Eigen::Vector3d position_world_m = Eigen::Vector3d::Zero();
};

struct C3dGapFillResult {
  int filled = 0;
  // Samples whose position cannot be stored in this file (outside the int16
  // range of its POINT:SCALE, outside the VAX float range, or encoding as
  // (0, 0, 0)): left not seen.
  int not_representable = 0;
};

// Patches `input` (the bytes of a C3D file; `name` is used in messages) into
// *output. Every fill must name a sample that the input holds as not seen
// (the project's reader's rule): a fill of a seen sample, of a frame or point
// out of range, a non-finite position or two fills of one sample are errors
// (false, *error names the file, frame and point). Input that is not a valid
// C3D file is an error with the reader's message.
bool GapFillC3dBytes(const std::vector<uint8_t>& input, const std::string& name,
                     const std::vector<C3dSampleFill>& fills, std::vector<uint8_t>* output,
                     C3dGapFillResult* result, std::string* error);

// The same from file to file; the output appears atomically (whole or not at all).
bool WriteGapFilledC3d(const std::string& input_path, const std::vector<C3dSampleFill>& fills,
                       const std::string& output_path, C3dGapFillResult* result,
                       std::string* error);

// The fills of one body from its estimates. body_recording: the body's
// markers as read (marker j is the file's point body_points[j], as
// Recording::SelectMarkers(body_points) of the whole file gives them);
// estimate_frames[k]: the frame that estimates[k] describes (-1: none).
// A sample is filled when the estimate has a pose (status not uninitialized),
// the point is not seen in that frame and the estimated marker is finite.
// Appends to *fills.
void CollectBodyGapFills(const Recording& body_recording, const std::vector<int>& body_points,
                         const std::vector<int>& estimate_frames, const std::vector<Estimate>& estimates,
                         std::vector<C3dSampleFill>* fills);

// The same for one estimate, of frame `frame` (-1: none).
void CollectGapFills(const Recording& body_recording, const std::vector<int>& body_points, int frame,
                     const Estimate& estimate, std::vector<C3dSampleFill>* fills);

}  // namespace mocap
