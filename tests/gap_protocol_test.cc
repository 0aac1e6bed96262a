#include "mocap/eval/gap_protocol.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <set>

#include <gtest/gtest.h>

#include "mocap/io/recording_file.h"
#include "mocap/model/rigid_fit.h"

namespace mocap {
namespace {

constexpr double kRateHz = 100.0;

// Four markers translating together at speed_mps along x from frame
// `start_moving` on (stationary before).
Recording Translating(int frames, double speed_mps, int start_moving = 0) {
  Recording body({"b:1", "b:2", "b:3", "b:4"}, kRateHz);
  const std::vector<Eigen::Vector3d> layout = {
      {0.0, 0.0, 0.0}, {0.1, 0.0, 0.0}, {0.0, 0.1, 0.0}, {0.0, 0.0, 0.1}};
  for (int f = 0; f < frames; ++f) {
    body.AddFrame(f / kRateHz);
    const double x = speed_mps * std::max(0, f - start_moving) / kRateHz;
    for (int m = 0; m < 4; ++m) body.SetPosition(f, m, layout[m] + Eigen::Vector3d(x, 0, 0));
  }
  return body;
}

TEST(GapProtocolTest, MeanMarkerSpeed) {
  const Recording body = Translating(100, 0.5, 50);
  EXPECT_NEAR(MeanMarkerSpeedMps(body, 60, 80), 0.5, 1e-12);
  EXPECT_NEAR(MeanMarkerSpeedMps(body, 10, 40), 0.0, 1e-12);
  // Pairs (40,41)..(59,60): 10 of 20 move.
  EXPECT_NEAR(MeanMarkerSpeedMps(body, 40, 61), 0.25, 1e-12);
}

TEST(GapProtocolTest, CandidatesFollowSpeedAndVisibility) {
  GapProtocolOptions options;
  const int frames = 300, gap = 50;
  Recording body = Translating(frames, 0.5);
  // Window [s - 19, s + 50 + 10) must fit: s in [19, 240].
  EXPECT_EQ(CandidateStartFrames(body, 4, gap, options).size(), 222u);
  EXPECT_EQ(CandidateStartFrames(body, 4, gap, options).front(), 19);
  EXPECT_EQ(CandidateStartFrames(body, 4, gap, options).back(), 240);
  // A natural gap of marker 0 at frame 150 removes the windows containing it for
  // k = 4 (s - 19 <= 150 <= s + 59, i.e. s in [91, 169]), not for k <= 3.
  body.SetMissing(150, 0);
  EXPECT_EQ(CandidateStartFrames(body, 4, gap, options).size(), 222u - 79u);
  EXPECT_EQ(CandidateStartFrames(body, 3, gap, options).size(), 222u);
  // Too slow: no candidate; moving only from frame 200: the gap's mean speed
  // exceeds 0.2 m/s once more than 40% of its pairs move.
  EXPECT_TRUE(CandidateStartFrames(Translating(frames, 0.1), 1, gap, options).empty());
  const std::vector<int> late = CandidateStartFrames(Translating(frames, 0.5, 200), 1, gap, options);
  ASSERT_FALSE(late.empty());
  EXPECT_GT(MeanMarkerSpeedMps(Translating(frames, 0.5, 200), late.front(), late.front() + gap), 0.2);
  EXPECT_LE(MeanMarkerSpeedMps(Translating(frames, 0.5, 200), late.front() - 1, late.front() - 1 + gap), 0.2);
}

TEST(GapProtocolTest, DrawIsSeededAndValid) {
  GapProtocolOptions options;
  options.seed = 5;
  Recording body = Translating(300, 0.5);
  body.SetMissing(150, 0);
  const std::vector<GapTrial> a = DrawGapTrials(body, 2, 50, options);
  const std::vector<GapTrial> b = DrawGapTrials(body, 2, 50, options);
  ASSERT_EQ(a.size(), 60u);
  std::set<int> starts;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].start_frame, b[i].start_frame);
    EXPECT_EQ(a[i].hidden_markers, b[i].hidden_markers);
    starts.insert(a[i].start_frame);
    ASSERT_EQ(a[i].hidden_markers.size(), 2u);
    EXPECT_LT(a[i].hidden_markers[0], a[i].hidden_markers[1]);
    // Hidden markers have truth throughout the window.
    for (int m : a[i].hidden_markers) {
      for (int f = a[i].window_first_frame; f <= a[i].window_last_frame; ++f) {
        ASSERT_TRUE(body.IsSeen(f, m)) << f << " " << m;
      }
    }
    EXPECT_EQ(a[i].window_last_frame, a[i].start_frame + 50 + 10 - 1);
  }
  EXPECT_EQ(starts.size(), 60u);  // without replacement
  options.seed = 6;
  const std::vector<GapTrial> c = DrawGapTrials(body, 2, 50, options);
  int same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i].start_frame == c[i].start_frame;
  EXPECT_LT(same, 30);
  // Fewer candidates than 60: all of them.
  EXPECT_EQ(DrawGapTrials(Translating(100, 0.5), 1, 50, options).size(), 100u - 50 - 10 - 19 + 1);
}

TEST(GapProtocolTest, HandComputedRmseOnUniformMotion) {
  // Every marker moves 5 mm per frame. Hidden for L frames after the last seen
  // frame s - 1, hold's error at the j-th hidden frame is 5 mm * j, so its RMSE
  // is 5 mm * sqrt((L + 1)(2L + 1) / 6); cv, rigid and spline are exact.
  const Recording body = Translating(400, 0.5);
  MeanLayout layout;
  std::string error;
  ASSERT_TRUE(ComputeMeanLayout(body, MeanLayoutOptions(), &layout, &error)) << error;
  GapProtocolOptions options;
  options.gap_lengths_s = {0.25, 1.0};
  options.max_hidden = 3;
  std::vector<GapResultRow> rows;
  ASSERT_TRUE(RunGapProtocol(body, "synthetic.csv", "b", ReferenceFillMethods(layout.marker_body_m, {}),
                             options, &rows, &error)) << error;
  ASSERT_EQ(rows.size(), 3u * 2u * 4u);
  for (const GapResultRow& row : rows) {
    const double gap_frames = std::round(row.gap_s * kRateHz);
    EXPECT_EQ(row.n, 60);
    EXPECT_EQ(row.unfilled_samples, 0);
    EXPECT_EQ(row.file, "synthetic.csv");
    // The plain method name; only the spline uses frames after the gap.
    EXPECT_EQ(row.offline, row.method == "spline") << row.method;
    EXPECT_TRUE(row.method == "hold" || row.method == "cv" || row.method == "rigid" ||
                row.method == "spline")
        << row.method;
    if (row.method == "hold") {
      EXPECT_NEAR(row.hidden_marker_rmse_m,
                  0.005 * std::sqrt((gap_frames + 1) * (2 * gap_frames + 1) / 6.0), 1e-12)
          << row.hidden << " " << row.gap_s;
      // Every trial has the same error: their mean is the RMSE, the interval empty.
      EXPECT_NEAR(row.trial_rmse_mean_m, row.hidden_marker_rmse_m, 1e-12);
      EXPECT_NEAR(row.trial_rmse_ci95_m, 0.0, 1e-12);
    } else {
      EXPECT_LT(row.hidden_marker_rmse_m, 1e-9) << row.method << " " << row.hidden;
    }
  }
  EXPECT_EQ(rows[0].hidden, 1);
  EXPECT_EQ(rows[0].gap_s, 0.25);
  EXPECT_EQ(rows[4].gap_s, 1.0);
  EXPECT_EQ(rows.back().hidden, 3);
}

TEST(GapProtocolTest, MethodsSeeOnlyFramesUpToTheWindowEnd) {
  const Recording body = Translating(400, 0.5);
  GapProtocolOptions options;
  options.gap_lengths_s = {0.5};
  options.max_hidden = 1;
  int calls = 0;
  bool ok = true;
  NamedFillMethod probe{"probe", false, [&](const Recording& input, const HiddenMask& hidden) {
    ++calls;
    int last_hidden = -1;
    for (int f = 0; f < input.num_frames(); ++f) {
      for (int m = 0; m < input.num_markers(); ++m) {
        if (hidden.IsHidden(f, m)) {
          last_hidden = f;
          ok = ok && !input.IsSeen(f, m);  // hidden samples are removed
        }
      }
    }
    ok = ok && last_hidden == input.num_frames() - 1 - 10;  // 10 frames after the gap
    return FillHold(input, hidden);
  }};
  std::vector<GapResultRow> rows;
  std::string error;
  int progress_calls = 0;
  ASSERT_TRUE(RunGapProtocol(body, "f", "b", {probe}, options, &rows, &error,
                             [&](int done, int total) {
                               ++progress_calls;
                               EXPECT_EQ(total, 1);
                             })) << error;
  EXPECT_EQ(calls, 60);
  EXPECT_TRUE(ok);
  EXPECT_EQ(progress_calls, 1);
}

TEST(GapProtocolTest, UnfilledSamplesAreCountedAndOptionsValidated) {
  const Recording body = Translating(200, 0.5);
  GapProtocolOptions options;
  options.gap_lengths_s = {0.25};
  options.max_hidden = 1;
  NamedFillMethod nothing{"nothing", false, [](const Recording& input, const HiddenMask&) {
    return input;  // leaves every hidden sample unseen
  }};
  std::vector<GapResultRow> rows;
  std::string error;
  ASSERT_TRUE(RunGapProtocol(body, "f", "b", {nothing}, options, &rows, &error)) << error;
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].unfilled_samples, rows[0].n * 25);
  EXPECT_TRUE(std::isnan(rows[0].hidden_marker_rmse_m));

  options.gap_lengths_s = {0.25, -1.0};
  EXPECT_FALSE(RunGapProtocol(body, "f", "b", {nothing}, options, &rows, &error));
  EXPECT_NE(error.find("-1"), std::string::npos) << error;
  options.gap_lengths_s = {0.25};
  options.max_trials = 0;
  EXPECT_FALSE(RunGapProtocol(body, "f", "b", {nothing}, options, &rows, &error));
  EXPECT_NE(error.find("max_trials"), std::string::npos) << error;
}

// REFERENCE.md reproduction on Vicon.c3d (boite): skipped without the shared data.
std::string SharedDataDir() {
  const char* env = std::getenv("MOCAP_SHARED_DATA_DIR");
  return env != nullptr ? env : MOCAP_SHARED_DATA_DIR;
}

TEST(GapProtocolTest, ReproducesReferenceOnViconBoite) {
  const std::string path = SharedDataDir() + "/Vicon.c3d";
  if (!std::ifstream(path).good()) GTEST_SKIP() << "shared data not found: " << path;
  Recording recording;
  std::string error;
  if (!ReadRecording(path, &recording, &error)) GTEST_SKIP() << "cannot read C3D yet: " << error;
  std::vector<int> indices;
  ASSERT_TRUE(SelectMarkersByPrefix(recording.labels(), "boite", &indices, &error)) << error;
  const Recording body = recording.SelectMarkers(indices);
  MeanLayout layout;
  ASSERT_TRUE(ComputeMeanLayout(body, MeanLayoutOptions(), &layout, &error)) << error;
  GapProtocolOptions options;
  // The rows of REFERENCE.md with fewer than 60 candidates: exactly its n.
  EXPECT_EQ(CandidateStartFrames(body, 5, 200, options).size(), 50u);
  EXPECT_EQ(CandidateStartFrames(body, 6, 200, options).size(), 43u);
  EXPECT_EQ(CandidateStartFrames(body, 7, 200, options).size(), 42u);
  EXPECT_EQ(CandidateStartFrames(body, 8, 200, options).size(), 34u);
  EXPECT_EQ(CandidateStartFrames(body, 8, 100, options).size(), 59u);
  EXPECT_GT(CandidateStartFrames(body, 8, 50, options).size(), 60u);
  options.max_hidden = 2;
  std::vector<GapResultRow> rows;
  ASSERT_TRUE(RunGapProtocol(body, "Vicon.c3d", "boite",
                             ReferenceFillMethods(layout.marker_body_m, {}), options, &rows,
                             &error)) << error;
  // REFERENCE.md, hidden 1 and 2 (mm): hold, cv, rigid, spline per gap length.
  const double reference_mm[2][4][4] = {
      {{92.2, 52.3, 0.4, 1.5}, {165.3, 143.4, 0.5, 10.6}, {245.0, 357.2, 0.4, 51.6},
       {298.8, 649.2, 0.4, 177.1}},
      {{93.5, 50.6, 1.6, 1.4}, {167.3, 138.8, 1.9, 10.1}, {267.3, 325.0, 1.2, 54.7},
       {303.6, 603.6, 1.3, 182.6}}};
  ASSERT_EQ(rows.size(), 2u * 4u * 4u);
  for (const GapResultRow& row : rows) {
    const int k = row.hidden - 1;
    const int g = row.gap_s == 0.25 ? 0 : row.gap_s == 0.5 ? 1 : row.gap_s == 1.0 ? 2 : 3;
    const int m = row.method == "hold" ? 0 : row.method == "cv" ? 1 : row.method == "rigid" ? 2 : 3;
    const double ours_mm = row.hidden_marker_rmse_m * 1e3;
    const double ref_mm = reference_mm[k][g][m];
    EXPECT_EQ(row.n, 60);
    if (row.method == "rigid") {
      EXPECT_LT(ours_mm, 3.0) << "rigid k=" << row.hidden << " gap " << row.gap_s;
    } else {
      // Different random draws of 60 windows: within 15 %.
      EXPECT_NEAR(ours_mm, ref_mm, 0.15 * ref_mm) << row.method << " k=" << row.hidden
                                                   << " gap " << row.gap_s;
    }
  }
}

}  // namespace
}  // namespace mocap
