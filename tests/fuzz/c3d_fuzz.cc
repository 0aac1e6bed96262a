// libFuzzer target for the C3D reader: any input must be rejected with an
// error or read; what is read must write back as C3D and read back the same.

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <unistd.h>

#include "mocap/io/c3d.h"

namespace {

void Check(bool condition, const char* what, const std::string& detail) {
  if (!condition) {
    std::fprintf(stderr, "c3d_fuzz: %s: %s\n", what, detail.c_str());
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mocap::Recording recording;
  mocap::C3dFileInfo info;
  std::string error;
  if (!mocap::ReadC3dFromMemory(data, size, "fuzz.c3d", &recording, &info, &error)) {
    Check(error.rfind("fuzz.c3d: ", 0) == 0, "error does not name the file", error);
    return 0;
  }

  // A fixed name (in the working directory): a pid in it would make runs with one seed differ.
  static const std::string path = "c3d_fuzz_round_trip.c3d";
  mocap::C3dWriteOptions options;
  options.processor = info.processor;
  options.units = recording.source_units;
  if (!mocap::WriteC3d(recording, path, options, &error)) {
    // The parameter section of the writer holds at most 255 blocks, and an
    // integer file with a huge POINT:SCALE can hold coordinates beyond the range
    // of the float the writer stores; anything else that was read must be writable.
    Check(error.find("255 blocks") != std::string::npos ||
              error.find("exceeds the range of a C3D float") != std::string::npos,
          "write failed", error);
    return 0;
  }
  mocap::Recording again;
  const bool read_back = mocap::ReadC3d(path, &again, &error);
  std::remove(path.c_str());
  Check(read_back, "read back failed", error);
  Check(again.labels() == recording.labels(), "labels differ", "");
  Check(again.num_frames() == recording.num_frames(), "frame counts differ", "");
  Check(std::fabs(again.rate_hz() - recording.rate_hz()) <= 1e-6 * recording.rate_hz(),
        "rates differ", "");
  for (int f = 0; f < recording.num_frames(); ++f) {
    for (int m = 0; m < recording.num_markers(); ++m) {
      if (!recording.IsSeen(f, m) || !again.IsSeen(f, m)) continue;
      const double scale = std::max(1e-30, recording.Position(f, m).cwiseAbs().maxCoeff());
      const double diff = (recording.Position(f, m) - again.Position(f, m)).cwiseAbs().maxCoeff();
      Check(diff <= 1e-6 * scale, "positions differ",
            "frame " + std::to_string(f) + " marker " + std::to_string(m));
    }
  }
  return 0;
}
