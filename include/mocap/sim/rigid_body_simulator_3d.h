// Simulated capture of a spatial rigid body (a tool, a drone, a head cluster)
// with 3 to 8 markers, for the tests of the 3D estimators.
//
// - Layout: markers drawn at seeded random directions and radii in
//   [0.5, 1] * layout_radius_m, re-drawn until no three are nearly collinear;
//   the body origin is the marker centroid.
// - Motion: position_world_m(t) = centre + sum of sinusoids per axis (seeded
//   amplitudes, frequencies and phases; the velocity is their exact
//   derivative); angular_velocity_body_radps(t) = sums of sinusoids per axis,
//   integrated into q_world_body with 20 midpoint sub-steps per frame from a
//   seeded initial orientation. The truth is smooth, NOT the estimators'
//   random-walk model.
// - Measurements: truth markers plus isotropic Gaussian noise
//   (marker_noise_stddev_m); hidden markers (the occlusion spec) are not seen.
// All randomness from std::mt19937_64 seeded with options.seed.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/recording.h"
#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

// The given markers (0-based) are not seen for capture times in
// [start_s, start_s + length_s).
struct Occlusion3d {
  std::vector<int> markers;
  double start_s = 0.0;
  double length_s = 0.0;
};

struct RigidBodySimulator3dOptions {
  uint64_t seed = 1;
  int num_markers = 4;              // 3..8
  double rate_hz = 100.0;
  double duration_s = 10.0;
  double marker_noise_stddev_m = 0.0005;
  double layout_radius_m = 0.1;
  // Sum of the sinusoid amplitudes per axis, m, and their frequency range, Hz.
  double position_amplitude_m = 0.4;
  double position_min_frequency_hz = 0.1;
  double position_max_frequency_hz = 0.5;
  // Sum of the angular-velocity sinusoid amplitudes per body axis, rad/s.
  double angular_velocity_amplitude_radps = 1.5;
  double angular_min_frequency_hz = 0.1;
  double angular_max_frequency_hz = 0.4;
  std::vector<Occlusion3d> occlusions;

  bool IsValid(std::string* error) const;
};

struct SpatialTruthFrame {
  double time_s = 0.0;
  SpatialState state;
  std::vector<Eigen::Vector3d> marker_world_m;  // noise-free, every marker
};

struct SimulatedBody3d {
  RigidBody body;         // the true layout (labels "Sim3d:M1", ...)
  Recording recording;    // the measured markers, hidden ones not seen
  std::vector<SpatialTruthFrame> truth;  // one per recording frame
};

// False with *error for invalid options (an occlusion naming a marker that does
// not exist, num_markers outside 3..8, non-positive rates, ...).
bool SimulateRigidBody3d(const RigidBodySimulator3dOptions& options, SimulatedBody3d* simulated,
                         std::string* error);

}  // namespace mocap
