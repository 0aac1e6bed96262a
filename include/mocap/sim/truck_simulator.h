// Simulated capture of the paper's truck (a Tamiya Scania 1:14, about 0.45 m long,
// wheelbase 0.30 m) with three roof markers in an irregular triangle, driven by
// throttle and steering commands in servo counts, captured at 100 Hz.
//
// The truth is deliberately NOT the estimators' model:
// - the commands reach the actuators after transport delays (by default 0.4 s and
//   0.2 s, 4 and 2 ticks at 10 Hz; any whole number of capture frames, e.g. 0.37 s);
// - throttle: dead band around neutral, saturation, and a first-order speed lag;
// - steering: saturated servo angle with a first-order lag, bicycle geometry
//   w = v tan(delta) / L;
// - small random slip: a lateral velocity and a yaw-rate scale error (Ornstein-Uhlenbeck).
// So the linear actuator models v = h u + m, w = k u + n are approximations.
//
// The pose of the truth (T_world_body, TRUTH.csv x_m, y_m) is the rear-axle centre,
// the point whose velocity is along the heading; the body x axis is the heading
// (TRUTH.csv yaw_rad). By default the marker layout is built so that its centroid
// lies exactly above the axle (the estimators' default body point); with
// marker_centroid_x_m / marker_centroid_y_m it does not, and the pose of any other
// body point follows from the true layout (TruckSimulation::body, origin at the
// axle) and the true markers.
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
  double marker_noise_m = 0.001;  // standard deviation per axis (the truth's, not what
                                  // the estimators assume: EstimatorConfig)
  // A heavier-tailed noise: each marker sample has, with probability
  // marker_outlier_fraction (drawn from its own random stream), the standard
  // deviation marker_outlier_noise_m per axis instead (0: plain Gaussian).
  double marker_outlier_fraction = 0.0;
  double marker_outlier_noise_m = 0.0;
  std::vector<OcclusionSpec> occlusions;

  // Truck geometry and actuators (the truth).
  double wheelbase_m = 0.30;
  // Transport delays, s: the actuator sees at time t the command in effect at
  // t - delay (applied at the capture frames, so a delay must be a whole number
  // of capture periods; it need not be a whole number of ticks).
  double throttle_delay_s = 0.4;
  double steering_delay_s = 0.2;
  // The marker centroid in the rear-axle frame (x along the heading, y to the
  // left), m: 0, 0 puts it exactly above the axle.
  double marker_centroid_x_m = 0.0;
  double marker_centroid_y_m = 0.0;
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
  RigidBody body;     // the true layout (origin = rear axle, x = heading; its centroid
                      // at marker_centroid_x_m, marker_centroid_y_m)
  // Per frame of `markers`: the true pose of the rear axle and the true
  // (noise-free) markers.
  std::vector<PlanarPose> T_world_body;
  std::vector<std::vector<Eigen::Vector3d>> marker_world_true_m;
  std::vector<double> speed_mps;     // true speed of the rear axle along the heading
  std::vector<double> yaw_rate_radps;
};

// The simulated truck's true marker layout (labels truck:M1, truck:M2, truck:M3),
// its centroid at the origin (the rear axle), or at (centroid_x_m, centroid_y_m).
RigidBody SimulatedTruckBody();
RigidBody SimulatedTruckBody(double centroid_x_m, double centroid_y_m);

// The true pose of the body point `body_point_body_m` (a point of the body frame
// of TruckSimulation::body, e.g. its marker centroid) for the axle pose
// T_world_axle: same heading, the point moved to the world.
PlanarPose PoseOfBodyPoint(const PlanarPose& T_world_axle, const Eigen::Vector3d& body_point_body_m);

bool SimulateTruck(const TruckSimulatorOptions& options, TruckSimulation* simulation,
                   std::string* error);
// A drive with varied piecewise-constant commands and no occlusion, on which the
// actuator fit is done once (as the paper did). The overload drives the truck of
// `truck` (its delays, noise and marker layout; its seed, path, duration and
// occlusions are replaced).
bool SimulateCalibrationDrive(uint64_t seed, double duration_s, TruckSimulation* simulation,
                              std::string* error);
bool SimulateCalibrationDrive(const TruckSimulatorOptions& truck, uint64_t seed, double duration_s,
                              TruckSimulation* simulation, std::string* error);

}  // namespace mocap
