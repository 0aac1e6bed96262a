// Simulated capture of the paper's truck (a Tamiya Scania 1:14, about 0.45 m long,
// wheelbase 0.30 m) with three roof markers in an irregular triangle, driven by
// throttle and steering commands in servo counts, captured at 100 Hz.
//
// The truth is deliberately NOT the estimators' model:
// - the commands reach the actuators after transport delays (4 and 2 ticks at 10 Hz);
// - throttle: dead band around neutral, saturation, and a first-order speed lag;
// - steering: saturated servo angle with a first-order lag, bicycle geometry
//   w = v tan(delta) / L;
// - small random slip: a lateral velocity and a yaw-rate scale error (Ornstein-Uhlenbeck).
// So the linear actuator models v = h u + m, w = k u + n are approximations.
//
// The body point P of the truth (TRUTH.csv x_m, y_m) is the rear-axle centre; the
// marker layout is built so that its centroid lies exactly above it, and the body
// x axis is the heading (TRUTH.csv yaw_rad).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/recording.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

enum class DrivePath { kCircle, kFigureEight, kRandom, kCalibration };
const char* ToString(DrivePath path);
bool ParseDrivePath(const std::string& text, DrivePath* path, std::string* error);

// One occlusion: the given markers (0-based) hidden from start_tick for
// length_ticks, `repeats` times, the starts spaced by spacing_ticks. Ticks are
// 10 Hz controller ticks (10 capture frames each at 100 Hz).
struct OcclusionSpec {
  std::vector<int> markers;
  int start_tick = 0;
  int length_ticks = 0;
  int repeats = 1;
  int spacing_ticks = 0;
};

// Parses "MARKERS:START:LENGTH[:REPEATS[:SPACING]]" items separated by ';', MARKERS
// being 1-based marker numbers joined by '+' or "all", e.g. "1:100:20:3:100;2+3:400:50".
bool ParseOcclusionSpecs(const std::string& text, int num_markers, std::vector<OcclusionSpec>* specs,
                         std::string* error);

// The paper's Table IV cases 1..7 (ticks at 10 Hz; the first occlusion starts at
// tick 100, repeats are 100 ticks apart; one-marker cases hide M1, two-marker
// cases M1 and M2):
// 1 none; 2 one marker 50 ticks; 3 one marker 100 ticks; 4 all three 150 ticks;
// 5 one marker 20 ticks x3; 6 two markers 20 ticks x3; 7 all three 20 ticks x3.
bool OcclusionCase(int case_number, std::vector<OcclusionSpec>* specs, std::string* error);
// Shortest drive that holds the occlusions plus 10 s of recovery after the last one.
double MinimumDurationS(const std::vector<OcclusionSpec>& specs, double tick_rate_hz);

struct TruckSimulatorOptions {
  uint64_t seed = 1;
  DrivePath path = DrivePath::kCircle;
  double duration_s = 60.0;
  double capture_rate_hz = 100.0;
  double tick_rate_hz = 10.0;  // controller ticks: commands change and delays count here
  double marker_noise_m = 0.001;  // standard deviation per axis
  std::vector<OcclusionSpec> occlusions;

  // Truck geometry and actuators (the truth).
  double wheelbase_m = 0.30;
  int throttle_delay_ticks = 4;
  int steering_delay_ticks = 2;
  double throttle_neutral = 71.0;       // counts
  double throttle_dead_band = 1.0;      // counts either side of neutral
  double speed_gain_mps_per_count = 0.03;
  double max_speed_mps = 0.6;
  double speed_time_constant_s = 0.35;
  double steering_neutral = 70.0;       // counts
  double steering_gain_rad_per_count = -0.02;  // higher count steers right
  double max_steering_rad = 0.45;
  double steering_time_constant_s = 0.12;
  double slip_lateral_stddev_mps = 0.004;
  double slip_yaw_scale_stddev = 0.02;
  double slip_time_constant_s = 1.0;

  // Commands of the circle (the paper's) drive, counts.
  double circle_throttle = 79.0;
  double circle_steering = 55.0;

  bool IsValid(std::string* error) const;
};

struct TruckSimulation {
  Recording markers;  // planar, labels truck:M1..M3, controls, hidden samples missing
  RigidBody body;     // the true layout (origin P = rear axle = marker centroid, x = heading)
  // Per frame of `markers`: the true pose of P and the true (noise-free) markers.
  std::vector<PlanarPose> T_world_body;
  std::vector<std::vector<Eigen::Vector3d>> marker_world_true_m;
  std::vector<double> speed_mps;     // true speed of P along the heading
  std::vector<double> yaw_rate_radps;
};

// The simulated truck's true marker layout (labels truck:M1, truck:M2, truck:M3).
RigidBody SimulatedTruckBody();

bool SimulateTruck(const TruckSimulatorOptions& options, TruckSimulation* simulation,
                   std::string* error);
// A drive with varied piecewise-constant commands and no occlusion, on which the
// actuator fit is done once (as the paper did).
bool SimulateCalibrationDrive(uint64_t seed, double duration_s, TruckSimulation* simulation,
                              std::string* error);

}  // namespace mocap
