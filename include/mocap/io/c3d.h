// C3D reader and writer, written from the format's public specification
// (C3D.ORG "The C3D File Format User Guide").
//
// Conventions of this implementation:
// - Values are taken from the parameter section (POINT:USED, POINT:FRAMES, POINT:SCALE,
//   POINT:RATE, POINT:DATA_START, POINT:LABELS/LABELS2..., POINT:UNITS, ANALOG:USED,
//   ANALOG:RATE). Where one of those that locate the points (USED, SCALE, RATE,
//   DATA_START, ANALOG:USED/RATE for the frame size) is missing or invalid, the header's
//   equivalent is used (words 2, 7-8, 11-12, 9, 3); where both hold valid values that
//   disagree, the parameter's. When POINT:FRAMES is a 16-bit integer (read as unsigned,
//   0..65535) and the header's first/last frame or TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD
//   (two 16-bit words each, low word first) describe more frames that fit in the file, the
//   larger count is used; when POINT:FRAMES describes more frames than the file holds and
//   the header's first/last frame describe what it holds, the header's.
// - Where the header and the parameters disagree, a warning names the header field and
//   the parameter with both values, and says which one is used: header word 2 (number
//   of points) against POINT:USED, words 4-5 (first..last frame) against POINT:FRAMES,
//   word 4 (first frame) against TRIAL:ACTUAL_START_FIELD and word 5 (last frame)
//   against TRIAL:ACTUAL_END_FIELD. The header's frame numbers are 16-bit: a frame
//   count or a TRIAL frame number past 65535 that the header cannot hold (writers then
//   put 1..65535 or 65535 there) is no disagreement, nor is POINT:FRAMES = 65535 (the
//   specification's "more than a 16-bit count holds").
// - Files as labs have them are read with a warning (Recording::read_warnings, each
//   naming the file and the offset, parameter or label) instead of refused:
//   - several points with one label: every point is read; the second and later get
//     "<label>_2", "_3", ... (the first suffix that is no label of the file);
//   - a parameter header that gives 0 blocks: the section ends where header word 9
//     puts the data;
//   - records that run past the section's block count: read on up to where header
//     word 9 puts the data;
//   - a record whose offset to the next record is invalid or points outside that:
//     read as far as the section holds it; the walk over the records ends with it;
//   - a record that does not fit its own link (group id 0, a bad type or dimension
//     count, data running past the record): ignored, the walk goes on;
//   - labels missing or not text: the points are named "point<number>".
//   A file whose points cannot be located (no valid rate, scale or data start in the
//   parameters or the header, frames that do not fit in the file, unknown units) is
//   refused with the reason.
// - Recording::first_frame_number is the header's first frame (or TRIAL:ACTUAL_START_FIELD
//   when that describes the frames read); frame i of the Recording has time_s = i / rate,
//   i.e. time is relative to the first frame stored in the file.
// - Analog samples interleaved after each frame's points are skipped: ANALOG:USED channels
//   times ANALOG:RATE / POINT:RATE samples per point frame (stored like the points, int16
//   or float); without an ANALOG:USED parameter the header's word 3 gives the count.
// - POINT:UNITS "mm", "cm" or "m" (case-insensitive, spaces trimmed); absent = "mm";
//   anything else is an error.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "mocap/core/recording.h"

namespace mocap {

// The three processor types of the C3D parameter header (byte 4 of the
// parameter section: 84 Intel, 85 DEC, 86 MIPS).
enum class C3dProcessor { kIntel = 84, kDec = 85, kMips = 86 };

struct C3dWriteOptions {
  C3dProcessor processor = C3dProcessor::kIntel;
  // Units written in POINT:UNITS ("mm", "cm" or "m"); positions are converted from metres.
  std::string units = "mm";
  // Store coordinates as 16-bit integers scaled by POINT:SCALE instead of floats.
  bool int16_storage = false;
  // |POINT:SCALE| in `units` per count; 0 = the specification's recommendation,
  // max |coordinate| / 32000 (float files use it only for the residual word).
  double scale = 0.0;
};

// What the reader found in a C3D file besides the Recording.
struct C3dFileInfo {
  C3dProcessor processor = C3dProcessor::kIntel;
  int parameter_block = 0;        // first block of the parameter section (1-based)
  int parameter_block_count = 0;  // byte 3 of the parameter header
  int data_start_block = 0;       // POINT:DATA_START (1-based block)
  bool float_storage = false;     // POINT:SCALE < 0
  double point_scale = 0.0;       // POINT:SCALE as stored
  int header_first_frame = 0;     // header words 4 and 5
  int header_last_frame = 0;
  int analog_channels = 0;        // ANALOG:USED
  double analog_rate_hz = 0.0;    // ANALOG:RATE
  int analog_samples_per_frame = 0;
  int num_parameters = 0;         // parameter records read
  // Layout of the data section (what src/io/c3d_gap_fill.cc patches in place):
  // frame f starts at data_offset_bytes + f * frame_bytes with POINT:USED point
  // records of 4 words (x, y, z, camera mask/residual), then the analog samples.
  uint64_t data_offset_bytes = 0;  // file offset of frame 0: (POINT:DATA_START - 1) * 512
  uint64_t frame_bytes = 0;        // points and analog samples of one frame
  int point_word_bytes = 0;        // 4 (float storage) or 2 (int16 storage)
  int num_points = 0;              // POINT:USED
  int64_t num_frames = 0;          // frames read
  double metres_per_unit = 0.0;    // POINT:UNITS in metres (1e-3 for mm)
};

// Reads a C3D file into a Recording (positions converted to metres; a sample is
// "not seen" when its residual word is negative, when x = y = z = 0, or when a
// coordinate is not finite). What it recovered from is in recording->read_warnings.
// On failure returns false and sets *error to a message that names the file and
// what is wrong (offset, parameter, frame).
bool ReadC3d(const std::string& path, Recording* recording, std::string* error);
// The same from memory; `name` is used in error messages.
bool ReadC3dFromMemory(const uint8_t* data, size_t size, const std::string& name,
                       Recording* recording, std::string* error);
// The same, also filling *info (may be null).
bool ReadC3dFromMemory(const uint8_t* data, size_t size, const std::string& name,
                       Recording* recording, C3dFileInfo* info, std::string* error);

// Encodes one point record as the file described by `info` stores it: x, y, z
// (position_m in metres, converted to POINT:UNITS) and the camera-mask/residual
// word, in the file's processor format, as floats or as int16 counts of
// POINT:SCALE. Writes 4 * info.point_word_bytes bytes to *out. False with *error
// when the position is not finite or does not fit (int16 range, VAX F range),
// or when it encodes as x = y = z = 0 (which readers take as not seen).
bool EncodeC3dPoint(const C3dFileInfo& info, const Eigen::Vector3d& position_m, int residual_word,
                    uint8_t* out, std::string* error);

// Writes a Recording as C3D (float data, POINT:SCALE negative, not-seen markers
// with residual -1). Labels must be unique as the file stores them (padded with
// spaces, which readers trim): two that are the same after trimming are an error.
// The file appears atomically: it is written to a temporary file beside `path`
// and renamed, so a failed write never leaves half a file.
// A seen marker at exactly (0, 0, 0) in the stored units cannot be represented
// (C3D readers treat it as not seen).
bool WriteC3d(const Recording& recording, const std::string& path, const C3dWriteOptions& options,
              std::string* error);

}  // namespace mocap
