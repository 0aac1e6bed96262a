// C3D reader and writer, written from the format's public specification
// (C3D.ORG "The C3D File Format User Guide").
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
  // Units written in POINT:UNITS; positions are converted from metres.
  std::string units = "mm";
};

// Reads a C3D file into a Recording (positions converted to metres; a sample is
// "not seen" when its residual word is negative, when x = y = z = 0, or when a
// coordinate is not finite). On failure returns false and sets *error to a
// message that names the file and what is wrong (offset, parameter, frame).
bool ReadC3d(const std::string& path, Recording* recording, std::string* error);
// The same from memory; `name` is used in error messages.
bool ReadC3dFromMemory(const uint8_t* data, size_t size, const std::string& name,
                       Recording* recording, std::string* error);

// Writes a Recording as C3D (float data, POINT:SCALE negative, not-seen markers
// with residual -1). The file appears atomically: it is written to a temporary
// file beside `path` and renamed, so a failed write never leaves half a file.
bool WriteC3d(const Recording& recording, const std::string& path, const C3dWriteOptions& options,
              std::string* error);

}  // namespace mocap
