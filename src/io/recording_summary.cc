#include "mocap/io/recording_summary.h"

#include <algorithm>
#include <cstdarg>
#include <cstdio>
#include <utility>

#include <glog/logging.h>

#include "mocap/io/recording_file.h"

namespace mocap {
namespace {

std::string Format(const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list copy;
  va_copy(copy, args);
  const int size = std::vsnprintf(nullptr, 0, format, copy);
  va_end(copy);
  std::string out(size > 0 ? static_cast<size_t>(size) : 0u, '\0');
  if (size > 0) std::vsnprintf(&out[0], out.size() + 1, format, args);
  va_end(args);
  return out;
}

}  // namespace

MarkerGapSummary SummarizeMarkerGaps(const Recording& recording, int marker) {
  CHECK(marker >= 0 && marker < recording.num_markers());
  MarkerGapSummary out;
  out.label = recording.labels()[marker];
  int run = 0;
  for (int f = 0; f <= recording.num_frames(); ++f) {
    const bool missing = f < recording.num_frames() && !recording.IsSeen(f, marker);
    if (missing) {
      ++out.samples_missing;
      ++run;
    } else if (run > 0) {
      ++out.num_gaps;
      out.longest_gap_frames = std::max(out.longest_gap_frames, run);
      run = 0;
    }
  }
  if (recording.rate_hz() > 0.0) out.longest_gap_s = out.longest_gap_frames / recording.rate_hz();
  return out;
}

RecordingSummary SummarizeRecording(const Recording& recording) {
  RecordingSummary out;
  out.manufacturer = recording.manufacturer;
  out.num_markers = recording.num_markers();
  out.num_frames = recording.num_frames();
  out.first_frame_number = recording.first_frame_number;
  out.last_frame_number = recording.first_frame_number + recording.num_frames() - 1;
  out.rate_hz = recording.rate_hz();
  out.units = recording.source_units;
  out.duration_s = recording.rate_hz() > 0.0 ? recording.num_frames() / recording.rate_hz() : 0.0;
  if (recording.num_frames() > 0) {
    out.first_time_s = recording.time_s(0);
    out.last_time_s = recording.time_s(recording.num_frames() - 1);
  }
  out.planar = recording.planar;
  out.has_controls = recording.has_controls();
  out.warnings = recording.read_warnings;
  for (int m = 0; m < recording.num_markers(); ++m) {
    out.markers.push_back(SummarizeMarkerGaps(recording, m));
  }
  return out;
}

std::vector<int> MissingMarkersHistogram(const Recording& recording) {
  std::vector<int> histogram(static_cast<size_t>(recording.num_markers()) + 1, 0);
  for (int f = 0; f < recording.num_frames(); ++f) {
    int missing = 0;
    for (int m = 0; m < recording.num_markers(); ++m) missing += recording.IsSeen(f, m) ? 0 : 1;
    ++histogram[missing];
  }
  return histogram;
}

std::string BodySelection::Describe() const {
  if (!body_prefix.empty()) return body_prefix;
  return marker_list;
}

bool SelectBody(const Recording& recording, const BodySelection& selection, Recording* selected,
                std::string* error) {
  if (!selection.body_prefix.empty() && !selection.marker_list.empty()) {
    *error = "give a body prefix or a marker list, not both";
    return false;
  }
  if (selection.IsEmpty()) {
    *selected = recording;
    return true;
  }
  std::vector<int> indices;
  if (!selection.body_prefix.empty()) {
    if (!SelectMarkersByPrefix(recording.labels(), selection.body_prefix, &indices, error)) {
      return false;
    }
  } else if (!SelectMarkersByName(recording.labels(), SplitCommaList(selection.marker_list),
                                  &indices, error)) {
    return false;
  }
  *selected = recording.SelectMarkers(indices);
  return true;
}

std::string FormatRecordingSummary(const std::string& path, const RecordingSummary& summary,
                                   const std::vector<int>* histogram, const std::string& body) {
  std::string out;
  out += Format("file      %s\n", path.c_str());
  out += Format("system    %s\n",
                summary.manufacturer.empty() ? "(not given in the file)"
                                             : summary.manufacturer.c_str());
  out += Format("markers   %d%s\n", summary.num_markers,
                body.empty() ? "" : Format(" (body %s)", body.c_str()).c_str());
  out += Format("frames    %d (frames %d..%d)\n", summary.num_frames, summary.first_frame_number,
                summary.last_frame_number);
  if (summary.rate_hz > 0.0) {
    out += Format("rate      %.6g Hz\n", summary.rate_hz);
  } else {
    out += "rate      unknown (fewer than two frames)\n";
  }
  out += Format("units     %s in the file (positions here in m)%s\n",
                summary.units.empty() ? "?" : summary.units.c_str(),
                summary.planar ? "; planar (no z)" : "");
  out += Format("duration  %.3f s (times %.3f .. %.3f s)\n", summary.duration_s,
                summary.first_time_s, summary.last_time_s);
  out += Format("controls  %s\n", summary.has_controls ? "u_throttle, u_steering" : "none");
  if (!summary.warnings.empty()) {
    out += Format("warnings  %zu (what the reader recovered from in the file)\n",
                  summary.warnings.size());
    for (const std::string& warning : summary.warnings) out += "  " + warning + "\n";
  }

  size_t label_width = std::string("marker").size();
  for (const MarkerGapSummary& marker : summary.markers) {
    label_width = std::max(label_width, marker.label.size());
  }
  const int width = static_cast<int>(label_width);
  out += "\n";
  out += Format("%-*s  %8s  %9s  %5s  %13s  %13s\n", width, "marker", "missing", "missing_%",
                "gaps", "longest_gap_f", "longest_gap_s");
  for (const MarkerGapSummary& marker : summary.markers) {
    const double percent =
        summary.num_frames > 0 ? 100.0 * marker.samples_missing / summary.num_frames : 0.0;
    out += Format("%-*s  %8d  %9.2f  %5d  %13d  %13.3f\n", width, marker.label.c_str(),
                  marker.samples_missing, percent, marker.num_gaps, marker.longest_gap_frames,
                  marker.longest_gap_s);
  }
  if (histogram != nullptr) {
    out += "\n";
    out += Format("frames by number of markers missing (body %s, %d markers):\n",
                  body.empty() ? "all" : body.c_str(), summary.num_markers);
    out += Format("%9s  %8s\n", "missing", "frames");
    for (size_t k = 0; k < histogram->size(); ++k) {
      out += Format("%9zu  %8d\n", k, (*histogram)[k]);
    }
  }
  return out;
}

bool InspectRecordingFile(const std::string& path, const BodySelection& selection,
                          std::string* report, std::string* error) {
  Recording recording;
  if (!ReadRecording(path, &recording, error)) return false;
  Recording body;
  if (!SelectBody(recording, selection, &body, error)) {
    *error = "'" + path + "': " + *error;
    return false;
  }
  const RecordingSummary summary = SummarizeRecording(body);
  if (selection.IsEmpty()) {
    *report = FormatRecordingSummary(path, summary, nullptr, "");
  } else {
    const std::vector<int> histogram = MissingMarkersHistogram(body);
    *report = FormatRecordingSummary(path, summary, &histogram, selection.Describe());
  }
  return true;
}

bool ConvertRecordingFile(const std::string& input_path, const std::string& output_path,
                          const BodySelection& selection, std::string* summary,
                          std::vector<std::string>* warnings, std::string* error) {
  Recording recording;
  if (!ReadRecording(input_path, &recording, error)) return false;
  if (warnings != nullptr) *warnings = recording.read_warnings;
  Recording body;
  if (!SelectBody(recording, selection, &body, error)) {
    *error = "'" + input_path + "': " + *error;
    return false;
  }
  if (!WriteRecording(body, output_path, error)) return false;
  *summary = Format("wrote %s: %d of %d markers, %d frames at %.6g Hz (from %s)",
                    output_path.c_str(), body.num_markers(), recording.num_markers(),
                    body.num_frames(), body.rate_hz(), input_path.c_str());
  return true;
}

}  // namespace mocap
