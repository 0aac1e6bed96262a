// What mocap_inspect prints about a capture, and the body selection and file jobs
// that mocap_inspect and mocap_convert share (the tools only parse flags).
#pragma once

#include <string>
#include <vector>

#include "mocap/core/recording.h"

namespace mocap {

// Missing samples of one marker. A gap is a maximal run of consecutive frames in
// which the marker is not seen (a run at the start or end of the capture counts).
struct MarkerGapSummary {
  std::string label;
  int samples_missing = 0;
  int num_gaps = 0;
  int longest_gap_frames = 0;
  double longest_gap_s = 0.0;  // longest_gap_frames / rate_hz; 0 when the rate is unknown
};

struct RecordingSummary {
  std::string manufacturer;  // empty when the file does not say
  int num_markers = 0;
  int num_frames = 0;
  int first_frame_number = 1;  // source frame numbers of the first and last frame
  int last_frame_number = 0;
  double rate_hz = 0.0;        // 0 = unknown (a one-frame CSV)
  std::string units;           // units of the source file ("mm", "m", ...)
  double duration_s = 0.0;     // num_frames / rate_hz (0 when the rate is unknown)
  double first_time_s = 0.0;   // capture times of the first and last frame
  double last_time_s = 0.0;
  bool planar = false;
  bool has_controls = false;
  std::vector<std::string> warnings;      // Recording::read_warnings
  std::vector<MarkerGapSummary> markers;  // in label order
};

MarkerGapSummary SummarizeMarkerGaps(const Recording& recording, int marker);
RecordingSummary SummarizeRecording(const Recording& recording);

// histogram[k] = number of frames in which exactly k of the recording's markers
// are not seen; size num_markers + 1, sums to num_frames.
std::vector<int> MissingMarkersHistogram(const Recording& recording);

// A body picked by --body_prefix=NAME (labels "NAME:*") or --markers=A,B,C.
// Both empty: the whole recording.
struct BodySelection {
  std::string body_prefix;
  std::string marker_list;  // comma-separated labels
  bool IsEmpty() const { return body_prefix.empty() && marker_list.empty(); }
  // "boite" or "A,B,C" for messages.
  std::string Describe() const;
};

// The selected markers of `recording` (all of it when the selection is empty).
// Errors: both a prefix and a list, unknown labels (the message lists the labels
// that exist), an empty list, a label named twice.
bool SelectBody(const Recording& recording, const BodySelection& selection, Recording* selected,
                std::string* error);

// The text report. `histogram` (may be null) is MissingMarkersHistogram of the body;
// `body` names it ("" for the whole recording).
std::string FormatRecordingSummary(const std::string& path, const RecordingSummary& summary,
                                   const std::vector<int>* histogram, const std::string& body);

// mocap_inspect: reads `path` (format by extension), selects the body and formats
// the report (with the histogram when a body is selected).
bool InspectRecordingFile(const std::string& path, const BodySelection& selection,
                          std::string* report, std::string* error);

// mocap_convert: reads `input_path`, keeps the selected markers and writes
// `output_path` (format by extension, atomically: on failure the output is left
// as it was). *summary is a one-line description of what was written; *warnings
// (may be null) receives what the reader recovered from (Recording::read_warnings).
bool ConvertRecordingFile(const std::string& input_path, const std::string& output_path,
                          const BodySelection& selection, std::string* summary,
                          std::vector<std::string>* warnings, std::string* error);

}  // namespace mocap
