// Gap-filled C3D output: on a seeded simulated capture of two spatial bodies
// with known occlusions, written as float (Intel, DEC, MIPS) and int16 C3D, the
// gaps of one body are filled by the 3D EKF. Checks: every byte outside the
// filled records is identical to the input (header, parameters, seen samples,
// the other body's gaps), the filled records carry the residual word 0, and the
// filled positions are near the truth. Then the error handling, and the Vicon
// capture of ../shared/data when present.

#include "mocap/io/c3d_gap_fill.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/io/c3d.h"
#include "mocap/model/rigid_body.h"
#include "two_body_capture.h"

namespace mocap {
namespace {

using testing_util::kNoiseStddevM;
using testing_util::MakeTwoBodyCapture;
using testing_util::TwoBodyCapture;

std::vector<uint8_t> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Runs the 3D EKF on the body with the given file points over every frame and
// returns its fills.
std::vector<C3dSampleFill> FillsOfBody(const Recording& recording, const std::vector<int>& points) {
  const Recording body_recording = recording.SelectMarkers(points);
  RigidBodyCalibrationOptions calibration;
  calibration.planar = false;
  calibration.align_x_with_motion = false;
  RigidBody body;
  std::string error;
  EXPECT_TRUE(RigidBody::Calibrate(body_recording, calibration, &body, &error)) << error;
  EstimatorConfig config;
  config.mode = "ekf";
  config.spatial = true;
  config.rate_hz = 0.0;
  config.marker_noise_stddev_m = kNoiseStddevM;
  std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, &error);
  EXPECT_TRUE(estimator != nullptr) << error;
  std::vector<Estimate> estimates;
  OfflineRunOptions run_options;
  run_options.rate_hz = 0.0;
  EXPECT_TRUE(RunOffline(body_recording, run_options, estimator.get(), &estimates, &error)) << error;
  std::vector<int> frames;
  for (int f = 0; f < recording.num_frames(); ++f) frames.push_back(f);
  std::vector<C3dSampleFill> fills;
  CollectBodyGapFills(body_recording, points, frames, estimates, &fills);
  return fills;
}

struct StorageCase {
  const char* name;
  C3dProcessor processor;
  bool int16_storage;
};

class GapFillStorageTest : public ::testing::TestWithParam<StorageCase> {};

TEST_P(GapFillStorageTest, OnlyFilledRecordsChangeAndTheyAreNearTheTruth) {
  const StorageCase& storage = GetParam();
  const TwoBodyCapture capture = MakeTwoBodyCapture();
  const std::string input = ::testing::TempDir() + "/gap_fill_in_" + storage.name + ".c3d";
  const std::string output = ::testing::TempDir() + "/gap_fill_out_" + storage.name + ".c3d";
  C3dWriteOptions write_options;
  write_options.processor = storage.processor;
  write_options.int16_storage = storage.int16_storage;
  std::string error;
  ASSERT_TRUE(WriteC3d(capture.recording, input, write_options, &error)) << error;
  Recording original;
  C3dFileInfo info;
  const std::vector<uint8_t> in_bytes = ReadBytes(input);
  ASSERT_TRUE(ReadC3dFromMemory(in_bytes.data(), in_bytes.size(), input, &original, &info, &error))
      << error;
  ASSERT_EQ(info.point_word_bytes, storage.int16_storage ? 2 : 4);
  ASSERT_EQ(info.num_points, 8);

  const std::vector<int> body_a = {0, 1, 2, 3};
  const std::vector<C3dSampleFill> fills = FillsOfBody(original, body_a);
  C3dGapFillResult result;
  ASSERT_TRUE(WriteGapFilledC3d(input, fills, output, &result, &error)) << error;
  EXPECT_EQ(result.not_representable, 0);
  EXPECT_EQ(result.filled, static_cast<int>(fills.size()));

  // Body A's gaps: 100 samples of M2, 30 each of M1 and M3, all after the
  // EKF's first frame, so every one is filled.
  int missing_a = 0;
  for (int f = 0; f < original.num_frames(); ++f) {
    for (int p : body_a) missing_a += original.IsSeen(f, p) ? 0 : 1;
  }
  EXPECT_EQ(missing_a, 160);
  EXPECT_EQ(result.filled, missing_a);

  // Byte comparison: outside the filled records every byte is the input's.
  const std::vector<uint8_t> out_bytes = ReadBytes(output);
  ASSERT_EQ(out_bytes.size(), in_bytes.size());
  const size_t record_bytes = 4 * static_cast<size_t>(info.point_word_bytes);
  std::vector<bool> in_filled_record(in_bytes.size(), false);
  for (const C3dSampleFill& fill : fills) {
    const size_t offset = info.data_offset_bytes + fill.frame * info.frame_bytes + fill.point * record_bytes;
    for (size_t i = 0; i < record_bytes; ++i) in_filled_record[offset + i] = true;
    // The residual word is 0 (camera mask 0, residual 0: computed, not measured).
    const size_t word = offset + 3 * info.point_word_bytes;
    for (int i = 0; i < info.point_word_bytes; ++i) EXPECT_EQ(out_bytes[word + i], 0) << fill.frame;
  }
  ASSERT_GT(info.data_offset_bytes, 512u);
  EXPECT_EQ(std::memcmp(in_bytes.data(), out_bytes.data(), info.data_offset_bytes), 0)
      << "header or parameter section changed";
  size_t changed_outside = 0;
  for (size_t i = 0; i < in_bytes.size(); ++i) {
    changed_outside += !in_filled_record[i] && in_bytes[i] != out_bytes[i] ? 1 : 0;
  }
  EXPECT_EQ(changed_outside, 0u);

  // Read back: A's gaps are seen now, near the truth; B's gaps stay gaps.
  Recording filled;
  ASSERT_TRUE(ReadC3d(output, &filled, &error)) << error;
  testing_util::FillErrors errors;
  int compared = 0, b_missing_in = 0, b_missing_out = 0;
  for (int f = 0; f < original.num_frames(); ++f) {
    for (int p = 0; p < original.num_markers(); ++p) {
      const bool in_a = p < testing_util::kMarkersPerBody;
      if (!in_a) {
        b_missing_in += original.IsSeen(f, p) ? 0 : 1;
        b_missing_out += filled.IsSeen(f, p) ? 0 : 1;
        continue;
      }
      if (original.IsSeen(f, p)) continue;
      ASSERT_TRUE(filled.IsSeen(f, p)) << "frame " << f << " point " << p;
      errors.Add(original, f, p, filled.Position(f, p), capture.truth_world_m[f][p]);
      ++compared;
    }
  }
  EXPECT_EQ(b_missing_in, 200);
  EXPECT_EQ(b_missing_out, b_missing_in);
  ASSERT_EQ(compared, missing_a);
  EXPECT_EQ(errors.observed, 100);
  EXPECT_EQ(errors.two_seen, 60);
  // (An int16 file adds at most half a POINT:SCALE count, 0.03 mm here.)
  EXPECT_TRUE(errors.WithinBounds()) << storage.name;
}

INSTANTIATE_TEST_SUITE_P(Storages, GapFillStorageTest,
                         ::testing::Values(StorageCase{"intel_float", C3dProcessor::kIntel, false},
                                           StorageCase{"intel_int16", C3dProcessor::kIntel, true},
                                           StorageCase{"dec_float", C3dProcessor::kDec, false},
                                           StorageCase{"dec_int16", C3dProcessor::kDec, true},
                                           StorageCase{"mips_float", C3dProcessor::kMips, false},
                                           StorageCase{"mips_int16", C3dProcessor::kMips, true}),
                         [](const ::testing::TestParamInfo<StorageCase>& info) {
                           return std::string(info.param.name);
                         });

// A small capture: one body of 3 markers, marker 2 missing in frame 1.
Recording SmallCapture() {
  Recording recording({"T:a", "T:b", "T:c"}, 50.0);
  for (int f = 0; f < 3; ++f) {
    recording.AddFrame(f / 50.0);
    for (int m = 0; m < 3; ++m) {
      if (f == 1 && m == 2) continue;
      recording.SetPosition(f, m, Eigen::Vector3d(0.1 * (m + 1), 0.2, 0.3 + 0.01 * f));
    }
  }
  return recording;
}

std::vector<uint8_t> SmallCaptureBytes(const C3dWriteOptions& options) {
  // One file per test: ctest runs the tests of this file as parallel processes.
  const std::string path = ::testing::TempDir() + "/gap_fill_small_" +
                           ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".c3d";
  std::string error;
  EXPECT_TRUE(WriteC3d(SmallCapture(), path, options, &error)) << error;
  return ReadBytes(path);
}

TEST(GapFillTest, RefusesFillsOfSeenOrUnknownSamples) {
  const std::vector<uint8_t> input = SmallCaptureBytes(C3dWriteOptions());
  std::vector<uint8_t> output;
  C3dGapFillResult result;
  std::string error;
  const Eigen::Vector3d p(0.3, 0.2, 0.31);
  EXPECT_FALSE(GapFillC3dBytes(input, "small.c3d", {{0, 2, p}}, &output, &result, &error));
  EXPECT_NE(error.find("small.c3d: fill of frame 0, point 2 ('T:c'): the sample is seen"),
            std::string::npos)
      << error;
  EXPECT_FALSE(GapFillC3dBytes(input, "small.c3d", {{3, 2, p}}, &output, &result, &error));
  EXPECT_NE(error.find("out of range"), std::string::npos) << error;
  EXPECT_FALSE(GapFillC3dBytes(input, "small.c3d", {{1, 7, p}}, &output, &result, &error));
  EXPECT_NE(error.find("out of range"), std::string::npos) << error;
  EXPECT_FALSE(GapFillC3dBytes(input, "small.c3d", {{1, 2, p}, {1, 2, p}}, &output, &result, &error));
  EXPECT_NE(error.find("filled twice"), std::string::npos) << error;
  EXPECT_FALSE(GapFillC3dBytes(input, "small.c3d", {{1, 2, Eigen::Vector3d(NAN, 0, 0)}}, &output,
                               &result, &error));
  EXPECT_NE(error.find("not finite"), std::string::npos) << error;
  const std::vector<uint8_t> text = {'t', 'i', 'm', 'e', '_', 's', '\n'};
  EXPECT_FALSE(GapFillC3dBytes(text, "markers.csv", {}, &output, &result, &error));
  EXPECT_NE(error.find("markers.csv"), std::string::npos) << error;
  EXPECT_FALSE(WriteGapFilledC3d(::testing::TempDir() + "/no_such_file.c3d", {}, ::testing::TempDir() +
                                 "/never_written.c3d", &result, &error));
  EXPECT_FALSE(std::ifstream(::testing::TempDir() + "/never_written.c3d").good());

  // A valid fill: exactly that record changes, to the position read back.
  ASSERT_TRUE(GapFillC3dBytes(input, "small.c3d", {{1, 2, p}}, &output, &result, &error)) << error;
  EXPECT_EQ(result.filled, 1);
  Recording filled;
  ASSERT_TRUE(ReadC3dFromMemory(output.data(), output.size(), "out", &filled, &error)) << error;
  ASSERT_TRUE(filled.IsSeen(1, 2));
  EXPECT_LT((filled.Position(1, 2) - p).norm(), 1e-6);
}

TEST(GapFillTest, PositionsOutsideTheInt16RangeStayMissing) {
  C3dWriteOptions options;
  options.int16_storage = true;  // POINT:SCALE = 330 mm / 32000: up to about +-338 mm fit
  const std::vector<uint8_t> input = SmallCaptureBytes(options);
  std::vector<uint8_t> output;
  C3dGapFillResult result;
  std::string error;
  ASSERT_TRUE(GapFillC3dBytes(input, "small.c3d", {{1, 2, Eigen::Vector3d(5.0, 0.2, 0.3)}}, &output,
                              &result, &error))
      << error;
  EXPECT_EQ(result.filled, 0);
  EXPECT_EQ(result.not_representable, 1);
  EXPECT_EQ(output, input);
}

TEST(GapFillTest, CollectFillsOnlyMissingSamplesOfInitialisedEstimates) {
  const Recording recording = SmallCapture();
  std::vector<Estimate> estimates(3);
  for (Estimate& e : estimates) {
    e.status = EstimateStatus::kTracking;
    e.marker_world_m.assign(2, Eigen::Vector3d(0.5, 0.5, 0.5));
    e.marker_source.assign(2, MarkerSource::kPredicted);
  }
  estimates[0].status = EstimateStatus::kUninitialized;
  estimates[2].marker_world_m[1] = Eigen::Vector3d::Constant(NAN);
  // Body = points {2, 0}; estimates describe frames 1, 1 and 1 (and one none).
  std::vector<C3dSampleFill> fills;
  const Recording body_recording = recording.SelectMarkers({2, 0});
  CollectBodyGapFills(body_recording, {2, 0}, {1, 1, 1}, estimates, &fills);
  ASSERT_EQ(fills.size(), 2u);  // estimate 0 uninitialised; point 0 is seen in frame 1
  EXPECT_EQ(fills[0].frame, 1);
  EXPECT_EQ(fills[0].point, 2);
  fills.clear();
  CollectBodyGapFills(body_recording, {2, 0}, {-1, -1, -1}, estimates, &fills);
  EXPECT_TRUE(fills.empty());
}

// The Vicon capture of ../shared/data: fill the gaps of `boite`.
std::string SharedDataDir() {
  if (const char* env = std::getenv("MOCAP_SHARED_DATA_DIR")) return env;
  return MOCAP_SHARED_DATA_DIR;
}

TEST(GapFillSharedDataTest, ViconBoiteGapsFilledOtherBytesIdentical) {
  const std::string input = SharedDataDir() + "/Vicon.c3d";
  if (!std::ifstream(input).good()) {
    GTEST_SKIP() << input << " not found (set MOCAP_SHARED_DATA_DIR to the folder with the shared "
                             "C3D files)";
  }
  Recording recording;
  C3dFileInfo info;
  const std::vector<uint8_t> in_bytes = ReadBytes(input);
  std::string error;
  ASSERT_TRUE(ReadC3dFromMemory(in_bytes.data(), in_bytes.size(), input, &recording, &info, &error))
      << error;
  std::vector<int> boite;
  ASSERT_TRUE(SelectMarkersByPrefix(recording.labels(), "boite", &boite, &error)) << error;
  const std::vector<C3dSampleFill> fills = FillsOfBody(recording, boite);
  ASSERT_FALSE(fills.empty());
  const std::string output = ::testing::TempDir() + "/vicon_boite_filled.c3d";
  C3dGapFillResult result;
  ASSERT_TRUE(WriteGapFilledC3d(input, fills, output, &result, &error)) << error;
  EXPECT_EQ(result.filled + result.not_representable, static_cast<int>(fills.size()));
  EXPECT_GT(result.filled, 0);

  const std::vector<uint8_t> out_bytes = ReadBytes(output);
  ASSERT_EQ(out_bytes.size(), in_bytes.size());
  EXPECT_EQ(std::memcmp(in_bytes.data(), out_bytes.data(), info.data_offset_bytes), 0);
  const size_t record_bytes = 4 * static_cast<size_t>(info.point_word_bytes);
  std::set<size_t> filled_records;
  for (const C3dSampleFill& fill : fills) {
    filled_records.insert(info.data_offset_bytes + fill.frame * info.frame_bytes + fill.point * record_bytes);
  }
  size_t changed_outside = 0;
  for (size_t i = info.data_offset_bytes; i < in_bytes.size(); ++i) {
    if (in_bytes[i] == out_bytes[i]) continue;
    const size_t record = info.data_offset_bytes +
                          (i - info.data_offset_bytes) / info.frame_bytes * info.frame_bytes +
                          ((i - info.data_offset_bytes) % info.frame_bytes) / record_bytes * record_bytes;
    changed_outside += filled_records.count(record) ? 0 : 1;
  }
  EXPECT_EQ(changed_outside, 0u);

  // Read back: the filled samples are seen, every other sample as it was.
  Recording filled;
  ASSERT_TRUE(ReadC3d(output, &filled, &error)) << error;
  std::set<std::pair<int, int>> filled_samples;
  for (const C3dSampleFill& fill : fills) filled_samples.insert({fill.frame, fill.point});
  int mismatches = 0;
  for (int f = 0; f < recording.num_frames(); ++f) {
    for (int p = 0; p < recording.num_markers(); ++p) {
      if (filled_samples.count({f, p})) continue;
      const bool same = recording.IsSeen(f, p) == filled.IsSeen(f, p) &&
                        (!recording.IsSeen(f, p) || recording.Position(f, p) == filled.Position(f, p));
      mismatches += same ? 0 : 1;
    }
  }
  EXPECT_EQ(mismatches, 0);
  int seen_filled = 0;
  for (const C3dSampleFill& fill : fills) seen_filled += filled.IsSeen(fill.frame, fill.point) ? 1 : 0;
  EXPECT_EQ(seen_filled, result.filled);
}

}  // namespace
}  // namespace mocap
