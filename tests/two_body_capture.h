// A seeded simulated capture of two spatial bodies with known occlusions, for
// the gap-fill and mocap_estimator tool tests.
//   A: 4 markers "A:M1".."A:M4"; M2 hidden for [2, 3) s, M1 and M3 for [4, 4.3) s.
//   B: 4 markers "B:M1".."B:M4", 1.5 m along x from A; M3 hidden for [1, 3) s.
// 100 Hz, 6 s, marker noise 0.5 mm per axis. FillErrors compares filled or
// predicted markers with the truth under bounds derived from these settings.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "mocap/core/recording.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

namespace mocap {
namespace testing_util {

constexpr double kNoiseStddevM = 0.0005;
constexpr int kMarkersPerBody = 4;  // points 0..3 are A, 4..7 are B
constexpr double kLayoutRadiusM = 0.1;
constexpr double kAngularVelocityAmplitudeRadps = 1.5;
constexpr double kAngularMaxFrequencyHz = 0.4;
constexpr double kTwoSeenGapS = 0.3;  // A's M1 and M3 hidden together

// Two simulated bodies in one capture: A (4 markers) and B (3 markers), both
// with occlusions; truth_world_m[frame][point] for every point of the file.
struct TwoBodyCapture {
  Recording recording;
  std::vector<std::vector<Eigen::Vector3d>> truth_world_m;
};

inline TwoBodyCapture MakeTwoBodyCapture() {
  TwoBodyCapture capture;
  RigidBodySimulator3dOptions a;
  a.seed = 11;
  a.num_markers = kMarkersPerBody;
  a.duration_s = 6.0;
  a.layout_radius_m = kLayoutRadiusM;
  a.angular_velocity_amplitude_radps = kAngularVelocityAmplitudeRadps;
  a.angular_max_frequency_hz = kAngularMaxFrequencyHz;
  a.marker_noise_stddev_m = kNoiseStddevM;
  a.occlusions = {{{1}, 2.0, 1.0}, {{0, 2}, 4.0, kTwoSeenGapS}};
  RigidBodySimulator3dOptions b = a;
  b.seed = 12;
  b.occlusions = {{{2}, 1.0, 2.0}};
  SimulatedBody3d sim_a, sim_b;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(a, &sim_a, &error)) << error;
  EXPECT_TRUE(SimulateRigidBody3d(b, &sim_b, &error)) << error;
  std::vector<std::string> labels;
  for (int m = 0; m < a.num_markers; ++m) labels.push_back("A:M" + std::to_string(m + 1));
  for (int m = 0; m < b.num_markers; ++m) labels.push_back("B:M" + std::to_string(m + 1));
  capture.recording = Recording(labels, a.rate_hz);
  // B is shifted so that the bodies do not overlap.
  const Eigen::Vector3d offset_b_m(1.5, 0.0, 0.0);
  for (int f = 0; f < sim_a.recording.num_frames(); ++f) {
    capture.recording.AddFrame(sim_a.recording.time_s(f));
    std::vector<Eigen::Vector3d> truth;
    for (int m = 0; m < a.num_markers; ++m) {
      if (sim_a.recording.IsSeen(f, m)) capture.recording.SetPosition(f, m, sim_a.recording.Position(f, m));
      truth.push_back(sim_a.truth[f].marker_world_m[m]);
    }
    for (int m = 0; m < b.num_markers; ++m) {
      if (sim_b.recording.IsSeen(f, m)) {
        capture.recording.SetPosition(f, a.num_markers + m, sim_b.recording.Position(f, m) + offset_b_m);
      }
      truth.push_back(sim_b.truth[f].marker_world_m[m] + offset_b_m);
    }
    capture.truth_world_m.push_back(truth);
  }
  return capture;
}

// Errors of filled (or predicted) markers against the truth, in two classes:
// - observed: at least 3 markers of the body seen in the frame, so the pose is
//   measured: a hidden marker's error is of the order of the noise (0.87 mm in
//   3D); bounds 3 sigma (RMS) and 8 sigma (max);
// - two seen: the rotation about the line through the two seen markers is not
//   observed and follows the model (constant angular velocity) through the
//   gap; the simulated angular acceleration is at most
//   alpha = 2 pi f_max A_omega, so a marker within r of the line drifts by at
//   most alpha L^2 r / 2 over the gap of length L; bound that plus 8 sigma.
struct FillErrors {
  double sum_sq_observed_m2 = 0.0, max_observed_m = 0.0, max_two_seen_m = 0.0;
  int observed = 0, two_seen = 0;

  void Add(const Recording& input, int frame, int point, const Eigen::Vector3d& position_m,
           const Eigen::Vector3d& truth_m) {
    const int first = point < kMarkersPerBody ? 0 : kMarkersPerBody;
    int seen = 0;
    for (int m = first; m < first + kMarkersPerBody; ++m) seen += input.IsSeen(frame, m) ? 1 : 0;
    const double e = (position_m - truth_m).norm();
    if (seen >= 3) {
      sum_sq_observed_m2 += e * e;
      max_observed_m = std::max(max_observed_m, e);
      ++observed;
    } else {
      max_two_seen_m = std::max(max_two_seen_m, e);
      ++two_seen;
    }
  }
  static double TwoSeenBoundM() {
    const double alpha = 2.0 * M_PI * kAngularMaxFrequencyHz * kAngularVelocityAmplitudeRadps;
    return 0.5 * alpha * kTwoSeenGapS * kTwoSeenGapS * kLayoutRadiusM + 8.0 * kNoiseStddevM;
  }
  ::testing::AssertionResult WithinBounds() const {
    const double rms = observed > 0 ? std::sqrt(sum_sq_observed_m2 / observed) : 0.0;
    const bool ok = rms < 3.0 * kNoiseStddevM && max_observed_m < 8.0 * kNoiseStddevM &&
                    max_two_seen_m < TwoSeenBoundM();
    ::testing::AssertionResult result =
        ok ? ::testing::AssertionSuccess() : ::testing::AssertionFailure();
    return result << "observed: " << observed << " samples, RMS " << rms * 1e3 << " mm (bound "
                  << 3e3 * kNoiseStddevM << "), max " << max_observed_m * 1e3 << " mm (bound "
                  << 8e3 * kNoiseStddevM << "); two seen: " << two_seen << " samples, max "
                  << max_two_seen_m * 1e3 << " mm (bound " << TwoSeenBoundM() * 1e3 << ")";
  }
};

}  // namespace testing_util
}  // namespace mocap
