// Shared by the tests of the capture-system protocols (natnet_source_test,
// qtm_source_test): a seeded two-body recording, the fault counters by kind,
// the bundled truck recording's head, and the check that the estimates from
// frames received over a protocol equal those from the file up to float32.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/core/recording.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/io/frame_source.h"
#include "mocap/io/recording_file.h"
#include "mocap/model/rigid_body.h"

namespace mocap {
namespace protocol_test {

// A recording of two bodies with gaps, seeded.
inline Recording TwoBodies(int frames) {
  Recording recording({"truck:M1", "truck:M2", "truck:M3", "cone:A"}, 100.0);
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> coordinate(-2.0, 2.0);
  for (int f = 0; f < frames; ++f) {
    recording.AddFrame(0.01 * f + 3.0);
    for (int m = 0; m < recording.num_markers(); ++m) {
      const Eigen::Vector3d p(coordinate(rng), coordinate(rng), coordinate(rng));
      if ((f + m) % 7 != 0) recording.SetPosition(f, m, p);  // every seventh sample missing
    }
  }
  return recording;
}

inline int64_t ProtocolErrors(const FrameSourceStats& stats, const std::string& kind) {
  for (const auto& [name, count] : stats.protocol_errors) {
    if (name == kind) return count;
  }
  return 0;
}

// The first `frames` frames of the bundled truck recording (data/truck_markers.csv).
inline Recording TruckHead(int frames) {
  Recording csv;
  std::string error;
  EXPECT_TRUE(ReadRecording(std::string(MOCAP_SOURCE_DIR) + "/data/truck_markers.csv", &csv, &error))
      << error;
  Recording head(csv.labels(), csv.rate_hz());
  for (int f = 0; f < frames && f < csv.num_frames(); ++f) {
    head.AddFrame(csv.time_s(f));
    for (int m = 0; m < csv.num_markers(); ++m) {
      if (csv.IsSeen(f, m)) head.SetPosition(f, m, csv.Position(f, m));
    }
  }
  return head;
}

// The received frames as a recording (numbered 1, 2, ... like the frames sent),
// each marker seen exactly when the file's is; *max_input_difference_m: the
// largest distance of a received marker from the file's.
inline Recording ReceivedRecording(const Recording& file, const std::vector<Frame>& received,
                                   double* max_input_difference_m) {
  Recording out(file.labels(), file.rate_hz());
  *max_input_difference_m = 0.0;
  EXPECT_EQ(received.size(), static_cast<size_t>(file.num_frames()));
  for (int f = 0; f < file.num_frames() && f < static_cast<int>(received.size()); ++f) {
    EXPECT_EQ(received[f].frame_index, f + 1);
    out.AddFrame(received[f].time_s);
    for (int m = 0; m < file.num_markers(); ++m) {
      EXPECT_EQ(received[f].marker_world_m[m].has_value(), file.IsSeen(f, m)) << f << "," << m;
      if (!received[f].marker_world_m[m]) continue;
      out.SetPosition(f, m, *received[f].marker_world_m[m]);
      *max_input_difference_m = std::max(
          *max_input_difference_m, (*received[f].marker_world_m[m] - file.Position(f, m)).norm());
    }
  }
  return out;
}

// The estimator (unicycle, both modes, offline ticks) on the file and on the
// received frames: the same statuses, time stamps within time_tolerance_s, and
// poses within float32 precision (measured: about 2.4e-8 m and 1.5e-7 rad).
inline void ExpectEstimatesEqualUpToFloat32(const Recording& file, const Recording& received,
                                            double time_tolerance_s) {
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::Calibrate(file, RigidBodyCalibrationOptions(), &body, &error)) << error;
  for (const std::string mode : {"ekf", "window"}) {
    SCOPED_TRACE(mode);
    EstimatorConfig config;
    config.mode = mode;
    config.model.kind = ProcessModelKind::kUnicycle;
    config.window.max_solve_ms = 1000.0;  // no budget fallback: the comparison is of the solutions
    std::vector<Estimate> from_file, from_wire;
    for (auto* run : {&from_file, &from_wire}) {
      std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, &error);
      ASSERT_NE(estimator, nullptr) << error;
      ASSERT_TRUE(RunOffline(run == &from_file ? file : received, OfflineRunOptions(),
                             estimator.get(), run, &error))
          << error;
    }
    ASSERT_EQ(from_file.size(), from_wire.size());
    ASSERT_GE(from_file.size(), 39u);
    int tracking = 0;
    double max_position_difference_m = 0.0, max_yaw_difference_rad = 0.0;
    for (size_t t = 0; t < from_file.size(); ++t) {
      SCOPED_TRACE(t);
      EXPECT_EQ(from_wire[t].status, from_file[t].status);
      EXPECT_NEAR(from_wire[t].time_s, from_file[t].time_s, time_tolerance_s);
      tracking += from_file[t].status == EstimateStatus::kTracking;
      max_position_difference_m =
          std::max(max_position_difference_m,
                   (from_wire[t].position_world_m - from_file[t].position_world_m).norm());
      max_yaw_difference_rad =
          std::max(max_yaw_difference_rad, std::abs(from_wire[t].yaw_rad - from_file[t].yaw_rad));
    }
    std::ostringstream differences;
    differences << std::scientific << max_position_difference_m << " m, " << max_yaw_difference_rad
                << " rad";
    ::testing::Test::RecordProperty(mode + "_max_differences", differences.str());
    EXPECT_LT(max_position_difference_m, 2.5e-7);
    EXPECT_LT(max_yaw_difference_rad, 2.5e-6);
    EXPECT_GE(tracking, 30);
  }
}

}  // namespace protocol_test
}  // namespace mocap
