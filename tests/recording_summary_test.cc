#include "mocap/io/recording_summary.h"

#include <cstdio>
#include <fstream>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "mocap/io/marker_csv.h"

namespace mocap {
namespace {

// 10 frames at 50 Hz, frames numbered from 705.
//   box:A  missing at 0, 1, 5, 7, 8, 9  -> 6 samples, 3 gaps, longest 3
//   box:B  always seen                  -> 0, 0, 0
//   box:C  missing at 5, 6              -> 2 samples, 1 gap, longest 2
//   head   never seen                   -> 10, 1, 10
Recording MakeRecording() {
  Recording recording({"box:A", "box:B", "box:C", "head"}, 50.0);
  recording.first_frame_number = 705;
  recording.manufacturer = "Test Systems";
  recording.source_units = "mm";
  const std::vector<int> a_missing = {0, 1, 5, 7, 8, 9};
  for (int f = 0; f < 10; ++f) {
    recording.AddFrame(14.08 + f / 50.0);
    for (int m = 0; m < 3; ++m) recording.SetPosition(f, m, Eigen::Vector3d(f, m, 1.0));
    if (f == 5 || f == 6) recording.SetMissing(f, 2);
  }
  for (int f : a_missing) recording.SetMissing(f, 0);
  return recording;
}

TEST(RecordingSummaryTest, GapsPerMarker) {
  const Recording recording = MakeRecording();
  const MarkerGapSummary a = SummarizeMarkerGaps(recording, 0);
  EXPECT_EQ(a.label, "box:A");
  EXPECT_EQ(a.samples_missing, 6);
  EXPECT_EQ(a.num_gaps, 3);
  EXPECT_EQ(a.longest_gap_frames, 3);
  EXPECT_DOUBLE_EQ(a.longest_gap_s, 0.06);
  const MarkerGapSummary b = SummarizeMarkerGaps(recording, 1);
  EXPECT_EQ(b.samples_missing, 0);
  EXPECT_EQ(b.num_gaps, 0);
  EXPECT_EQ(b.longest_gap_frames, 0);
  const MarkerGapSummary c = SummarizeMarkerGaps(recording, 2);
  EXPECT_EQ(c.samples_missing, 2);
  EXPECT_EQ(c.num_gaps, 1);
  EXPECT_EQ(c.longest_gap_frames, 2);
  const MarkerGapSummary head = SummarizeMarkerGaps(recording, 3);
  EXPECT_EQ(head.samples_missing, 10);
  EXPECT_EQ(head.num_gaps, 1);
  EXPECT_EQ(head.longest_gap_frames, 10);
  EXPECT_DOUBLE_EQ(head.longest_gap_s, 0.2);
}

TEST(RecordingSummaryTest, RecordingFacts) {
  const RecordingSummary summary = SummarizeRecording(MakeRecording());
  EXPECT_EQ(summary.manufacturer, "Test Systems");
  EXPECT_EQ(summary.num_markers, 4);
  EXPECT_EQ(summary.num_frames, 10);
  EXPECT_EQ(summary.first_frame_number, 705);
  EXPECT_EQ(summary.last_frame_number, 714);
  EXPECT_EQ(summary.rate_hz, 50.0);
  EXPECT_EQ(summary.units, "mm");
  EXPECT_DOUBLE_EQ(summary.duration_s, 0.2);
  EXPECT_DOUBLE_EQ(summary.first_time_s, 14.08);
  EXPECT_DOUBLE_EQ(summary.last_time_s, 14.26);
  ASSERT_EQ(summary.markers.size(), 4u);
  EXPECT_EQ(summary.markers[2].samples_missing, 2);
}

TEST(RecordingSummaryTest, UnknownRateGivesZeroSeconds) {
  Recording recording({"a"}, 0.0);
  recording.AddFrame(0.0);
  const RecordingSummary summary = SummarizeRecording(recording);
  EXPECT_EQ(summary.markers[0].longest_gap_frames, 1);
  EXPECT_EQ(summary.markers[0].longest_gap_s, 0.0);
  EXPECT_EQ(summary.duration_s, 0.0);
  EXPECT_NE(FormatRecordingSummary("x.csv", summary, nullptr, "").find("rate      unknown"),
            std::string::npos);
}

TEST(RecordingSummaryTest, HistogramOfMissingMarkers) {
  Recording body = MakeRecording().SelectMarkers({0, 1, 2});
  // Per frame missing among A, B, C: f0 1, f1 1, f2 0, f3 0, f4 0, f5 2, f6 1, f7 1, f8 1, f9 1.
  EXPECT_EQ(MissingMarkersHistogram(body), (std::vector<int>{3, 6, 1, 0}));
  const std::vector<int> all = MissingMarkersHistogram(MakeRecording());
  ASSERT_EQ(all.size(), 5u);
  EXPECT_EQ(std::accumulate(all.begin(), all.end(), 0), 10);
  EXPECT_EQ(all[0], 0);  // head is never seen
  EXPECT_EQ(all[1], 3);
  EXPECT_EQ(all[3], 1);
}

TEST(RecordingSummaryTest, SelectBody) {
  const Recording recording = MakeRecording();
  Recording body;
  std::string error;
  BodySelection selection;
  ASSERT_TRUE(SelectBody(recording, selection, &body, &error)) << error;
  EXPECT_EQ(body.num_markers(), 4);

  selection.body_prefix = "box";
  ASSERT_TRUE(SelectBody(recording, selection, &body, &error)) << error;
  EXPECT_EQ(body.labels(), (std::vector<std::string>{"box:A", "box:B", "box:C"}));
  EXPECT_EQ(body.first_frame_number, 705);

  selection.marker_list = "head";
  EXPECT_FALSE(SelectBody(recording, selection, &body, &error));
  EXPECT_NE(error.find("not both"), std::string::npos) << error;

  selection.body_prefix.clear();
  selection.marker_list = "head,box:C";
  ASSERT_TRUE(SelectBody(recording, selection, &body, &error)) << error;
  EXPECT_EQ(body.labels(), (std::vector<std::string>{"head", "box:C"}));
  EXPECT_EQ(body.Position(0, 1), Eigen::Vector3d(0, 2, 1));

  selection.marker_list = "head,box:Z";
  EXPECT_FALSE(SelectBody(recording, selection, &body, &error));
  EXPECT_NE(error.find("unknown marker label 'box:Z'; 4 labels exist: 'box:A'"),
            std::string::npos)
      << error;
  selection.marker_list = ",";
  EXPECT_FALSE(SelectBody(recording, selection, &body, &error));
  EXPECT_NE(error.find("empty"), std::string::npos) << error;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

TEST(RecordingSummaryTest, FormatsAnAlignedTableAndTheHistogram) {
  const Recording body = MakeRecording().SelectMarkers({0, 1, 2});
  const std::vector<int> histogram = MissingMarkersHistogram(body);
  const std::string text =
      FormatRecordingSummary("cap.c3d", SummarizeRecording(body), &histogram, "box");
  const std::vector<std::string> lines = Lines(text);
  auto has_line = [&](const std::string& wanted) {
    for (const std::string& line : lines) {
      if (line == wanted) return true;
    }
    return false;
  };
  EXPECT_TRUE(has_line("system    Test Systems")) << text;
  EXPECT_TRUE(has_line("markers   3 (body box)")) << text;
  EXPECT_TRUE(has_line("frames    10 (frames 705..714)")) << text;
  EXPECT_TRUE(has_line("rate      50 Hz")) << text;
  EXPECT_TRUE(has_line("units     mm in the file (positions here in m)")) << text;
  EXPECT_TRUE(has_line("duration  0.200 s (times 14.080 .. 14.260 s)")) << text;
  EXPECT_TRUE(has_line("marker   missing  missing_%   gaps  longest_gap_f  longest_gap_s")) << text;
  EXPECT_TRUE(has_line("box:A          6      60.00      3              3          0.060")) << text;
  EXPECT_TRUE(has_line("box:B          0       0.00      0              0          0.000")) << text;
  EXPECT_TRUE(has_line("frames by number of markers missing (body box, 3 markers):")) << text;
  EXPECT_TRUE(has_line("        0         3")) << text;
  EXPECT_TRUE(has_line("        1         6")) << text;
  EXPECT_TRUE(has_line("        3         0")) << text;
  // Without a body there is no histogram.
  const std::string whole = FormatRecordingSummary("cap.c3d", SummarizeRecording(MakeRecording()),
                                                   nullptr, "");
  EXPECT_EQ(whole.find("frames by number"), std::string::npos);
  EXPECT_NE(whole.find("\nhead   "), std::string::npos) << whole;
}

TEST(RecordingSummaryTest, InspectAndConvertFiles) {
  // Unique per process: ctest may run several test processes at once.
  const std::string prefix =
      ::testing::TempDir() + "/recording_summary_test_" + std::to_string(::getpid());
  const std::string csv_path = prefix + "_in.csv";
  const std::string out_path = prefix + "_out.csv";
  std::remove(out_path.c_str());
  std::string error;
  Recording recording = MakeRecording();
  ASSERT_TRUE(WriteMarkerCsv(recording, csv_path, &error)) << error;

  BodySelection selection;
  selection.body_prefix = "box";
  std::string report;
  ASSERT_TRUE(InspectRecordingFile(csv_path, selection, &report, &error)) << error;
  EXPECT_NE(report.find("markers   3 (body box)"), std::string::npos) << report;
  EXPECT_NE(report.find("frames by number of markers missing"), std::string::npos) << report;

  std::string summary;
  ASSERT_TRUE(ConvertRecordingFile(csv_path, out_path, selection, &summary, nullptr, &error))
      << error;
  EXPECT_EQ(summary, "wrote " + out_path + ": 3 of 4 markers, 10 frames at 50 Hz (from " +
                         csv_path + ")");
  Recording converted;
  ASSERT_TRUE(ReadMarkerCsv(out_path, &converted, &error)) << error;
  EXPECT_EQ(converted.labels(), (std::vector<std::string>{"box:A", "box:B", "box:C"}));
  EXPECT_EQ(converted.num_frames(), 10);
  EXPECT_FALSE(converted.IsSeen(5, 2));
  EXPECT_EQ(converted.Position(4, 2), Eigen::Vector3d(4, 2, 1));
  std::remove(out_path.c_str());

  selection.body_prefix = "car";
  EXPECT_FALSE(ConvertRecordingFile(csv_path, out_path, selection, &summary, nullptr, &error));
  EXPECT_NE(error.find("no marker label starts with 'car:'"), std::string::npos) << error;
  EXPECT_FALSE(std::ifstream(out_path).good()) << "a failed conversion must not write OUT";
  EXPECT_FALSE(InspectRecordingFile(csv_path, selection, &report, &error));
  EXPECT_NE(error.find("'box:A'"), std::string::npos) << error;

  selection.body_prefix.clear();
  EXPECT_FALSE(
      ConvertRecordingFile(csv_path, out_path + ".xls", selection, &summary, nullptr, &error));
  EXPECT_NE(error.find("unknown file type '.xls'"), std::string::npos) << error;
  EXPECT_FALSE(std::ifstream(out_path + ".xls").good());
  EXPECT_FALSE(InspectRecordingFile("/nonexistent/cap.csv", selection, &report, &error));
  EXPECT_NE(error.find("/nonexistent/cap.csv"), std::string::npos) << error;
  std::remove(csv_path.c_str());
}

}  // namespace
}  // namespace mocap
