// libFuzzer target for the marker CSV reader: any bytes either fail with an error
// message or give a Recording that WriteMarkerCsv writes and ReadMarkerCsv reads
// back to exactly the same recording.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>

#include "mocap/io/marker_csv.h"

namespace {

void Require(bool condition, const char* what) {
  if (condition) return;
  std::fprintf(stderr, "csv_fuzz: round trip broke: %s\n", what);
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  mocap::Recording recording;
  std::string error;
  if (!mocap::ReadMarkerCsvFromStream(in, "fuzz.csv", &recording, &error)) {
    Require(!error.empty(), "a failed read must explain itself");
    return 0;
  }
  Require(recording.num_frames() > 0, "a successful read has frames");

  // A fixed name (in the working directory): a pid in it would make runs with one seed differ.
  static const std::string path = "csv_fuzz_round_trip.csv";
  const bool written = mocap::WriteMarkerCsv(recording, path, &error);
  if (!written) std::fprintf(stderr, "csv_fuzz: write failed: %s\n", error.c_str());
  Require(written, "what was read can be written");
  mocap::Recording back;
  const bool read_back = mocap::ReadMarkerCsv(path, &back, &error);
  if (!read_back) std::fprintf(stderr, "csv_fuzz: read back failed: %s\n", error.c_str());
  Require(read_back, "what was written can be read");
  std::remove(path.c_str());

  Require(back.labels() == recording.labels(), "labels");
  Require(back.num_frames() == recording.num_frames(), "number of frames");
  Require(back.planar == recording.planar, "planar");
  Require(back.has_controls() == recording.has_controls(), "controls present");
  Require(back.rate_hz() == recording.rate_hz(), "rate");
  for (int f = 0; f < recording.num_frames(); ++f) {
    Require(back.time_s(f) == recording.time_s(f), "time");
    for (int m = 0; m < recording.num_markers(); ++m) {
      Require(back.IsSeen(f, m) == recording.IsSeen(f, m), "seen pattern");
      if (recording.IsSeen(f, m)) {
        Require(back.Position(f, m) == recording.Position(f, m), "position");
      }
    }
    const auto a = recording.controls(f);
    const auto b = back.controls(f);
    Require(a.has_value() == b.has_value(), "controls of a frame");
    if (a) Require(a->u_throttle == b->u_throttle && a->u_steering == b->u_steering, "controls");
  }
  return 0;
}
