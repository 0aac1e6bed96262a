// mocap_inspect FILE [--body_prefix=NAME | --markers=A,B,C]
// Summarises a capture (C3D or marker CSV): system, markers, frames, rate, units,
// duration, and per marker the missing samples and gaps.
#include <cstdio>
#include <string>

#include <gflags/gflags.h>

#include "mocap/io/recording_summary.h"

DECLARE_bool(help);

DEFINE_string(body_prefix, "",
              "Restrict the summary to one body: the markers labelled NAME:* (Vicon/Motive "
              "convention), and add a histogram of frames by number of markers missing.");
DEFINE_string(markers, "",
              "Restrict the summary to these markers, comma-separated labels (for example "
              "'car:M1,car:M2,car:M3'); adds the same histogram. Not with --body_prefix.");

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "summarises a motion-capture recording.\n"
      "Usage: mocap_inspect FILE [--body_prefix=NAME | --markers=A,B,C]\n"
      "  FILE  a C3D file (.c3d, any case) or a marker CSV (.csv: time_s,\n"
      "        <label>_x_m,<label>_y_m[,<label>_z_m]...[,u_throttle,u_steering])\n"
      "Prints the system (C3D MANUFACTURER), the number of markers, the frames\n"
      "(first..last frame numbers), rate, units and duration, the warnings of the\n"
      "reader (quirks of the file it recovered from), then per marker the\n"
      "samples missing, the number of gaps and the longest gap in frames and\n"
      "seconds. With --body_prefix or --markers it summarises only those markers\n"
      "and adds how many frames have 0, 1, 2, ... of them missing.\n"
      "Exit status 0 on success, 1 on bad input or bad flags.");
  // --help shows this tool's flags only and exits 0; unknown flags exit 1.
  gflags::ParseCommandLineNonHelpFlags(&argc, &argv, /*remove_flags=*/true);
  if (FLAGS_help) {
    gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_inspect");
    return 0;
  }
  gflags::HandleCommandLineHelpFlags();  // --helpfull, --version, ...
  if (argc != 2) {
    std::fprintf(stderr, "mocap_inspect: expected exactly one FILE argument, got %d\n%s\n",
                 argc - 1, gflags::ProgramUsage());
    return 1;
  }
  mocap::BodySelection selection;
  selection.body_prefix = FLAGS_body_prefix;
  selection.marker_list = FLAGS_markers;
  std::string report;
  std::string error;
  if (!mocap::InspectRecordingFile(argv[1], selection, &report, &error)) {
    std::fprintf(stderr, "mocap_inspect: %s\n", error.c_str());
    return 1;
  }
  std::fputs(report.c_str(), stdout);
  return 0;
}
