// Reads or writes a Recording choosing the format by file extension
// (.c3d, case-insensitive, or .csv).
#pragma once

#include <string>

#include "mocap/core/recording.h"

namespace mocap {

bool ReadRecording(const std::string& path, Recording* recording, std::string* error);
bool WriteRecording(const Recording& recording, const std::string& path, std::string* error);

}  // namespace mocap
