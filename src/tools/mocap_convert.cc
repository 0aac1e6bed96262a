// mocap_convert IN OUT [--body_prefix=NAME | --markers=A,B,C]
// Converts between C3D and the marker CSV, chosen by file extension.
#include <cstdio>
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "mocap/io/recording_file.h"
#include "mocap/io/recording_summary.h"

DECLARE_bool(help);

DEFINE_string(body_prefix, "",
              "Keep only the markers labelled NAME:* (Vicon/Motive convention).");
DEFINE_string(markers, "",
              "Keep only these markers, comma-separated labels, in this order. "
              "Not with --body_prefix.");

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "converts a motion-capture recording between C3D and the marker CSV.\n"
      "Usage: mocap_convert IN OUT [--body_prefix=NAME | --markers=A,B,C]\n"
      "  IN, OUT  .c3d (C3D, any case) or .csv (marker CSV); the format of each is\n"
      "           chosen by its extension (.c3d -> .csv, .csv -> .c3d, or copies).\n"
      "C3D is written as Intel float in mm. OUT appears whole or not at all (it is\n"
      "written to a temporary file and renamed). Prints one summary line.\n"
      "Exit status 0 on success, 1 on bad input or bad flags.");
  // --help shows this tool's flags only and exits 0; unknown flags exit 1.
  gflags::ParseCommandLineNonHelpFlags(&argc, &argv, /*remove_flags=*/true);
  if (FLAGS_help) {
    gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_convert");
    return 0;
  }
  gflags::HandleCommandLineHelpFlags();  // --helpfull, --version, ...
  if (argc != 3) {
    std::fprintf(stderr, "mocap_convert: expected IN and OUT arguments, got %d argument(s)\n%s\n",
                 argc - 1, gflags::ProgramUsage());
    return 1;
  }
  mocap::BodySelection selection;
  selection.body_prefix = FLAGS_body_prefix;
  selection.marker_list = FLAGS_markers;
  std::string summary;
  std::vector<std::string> warnings;
  std::string error;
  const bool converted =
      mocap::ConvertRecordingFile(argv[1], argv[2], selection, &summary, &warnings, &error);
  mocap::PrintReadWarnings(warnings, "mocap_convert", stderr);
  if (!converted) {
    std::fprintf(stderr, "mocap_convert: %s\n", error.c_str());
    return 1;
  }
  std::printf("%s\n", summary.c_str());
  return 0;
}
