// The marker CSV of DESIGN.md: header row, first column time_s, per marker
// <label>_x_m,<label>_y_m[,<label>_z_m], optional u_throttle,u_steering.
// Metres and seconds; an empty cell or "nan" means not seen.
#pragma once

#include <istream>
#include <string>

#include "mocap/core/recording.h"

namespace mocap {

// On failure returns false and sets *error naming the file, line and column.
bool ReadMarkerCsv(const std::string& path, Recording* recording, std::string* error);
// The same from a stream; `name` is used in error messages.
bool ReadMarkerCsvFromStream(std::istream& in, const std::string& name, Recording* recording,
                             std::string* error);

// Writes atomically (temporary file and rename). Planar recordings are written
// without the _z_m columns; controls as u_throttle,u_steering when present.
bool WriteMarkerCsv(const Recording& recording, const std::string& path, std::string* error);

}  // namespace mocap
