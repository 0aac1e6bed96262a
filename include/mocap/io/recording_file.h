// Reads or writes a Recording choosing the format by file extension
// (.c3d, case-insensitive, or .csv).
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "mocap/core/recording.h"

namespace mocap {

bool ReadRecording(const std::string& path, Recording* recording, std::string* error);
bool WriteRecording(const Recording& recording, const std::string& path, std::string* error);

// Writes each warning (a reader's Recording::read_warnings) to `log` as one line,
// "<tool>: warning: <warning>".
void PrintReadWarnings(const std::vector<std::string>& warnings, const std::string& tool,
                       std::FILE* log);

}  // namespace mocap
