#include "mocap/sim/truck_simulator.h"

#include <algorithm>

#include "mocap/core/math.h"
#include <cmath>
#include <cstdio>
#include <random>
#include <utility>
#include <sstream>

#include <glog/logging.h>

#include "mocap/model/planar_kinematics.h"

namespace mocap {
namespace {

// Integration substeps per capture frame (1 kHz at 100 Hz capture).
constexpr int kSubstepsPerFrame = 10;
// A delay within this many capture periods of a whole number counts as whole.
constexpr double kWholeFrameTolerance = 1e-6;
// The truck is about 0.45 m long: a marker centroid farther from the axle is a typo.
constexpr double kMaxCentroidOffsetM = 0.5;

// floor(a / b) for b > 0, also for negative a.
int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// The commands of every 10 Hz tick of a drive.
std::vector<Controls> DriveCommands(const TruckSimulatorOptions& o, int num_ticks, std::mt19937_64* rng) {
  std::vector<Controls> commands(num_ticks);
  switch (o.path) {
    case DrivePath::kCircle:
      for (Controls& c : commands) c = Controls{o.circle_throttle, o.circle_steering};
      break;
    case DrivePath::kFigureEight: {
      // One loop to the left, one to the right, at the circle's speed and curvature.
      const double v = o.speed_gain_mps_per_count *
                       (o.circle_throttle - o.throttle_neutral - o.throttle_dead_band);
      const double delta = std::min(o.max_steering_rad, std::abs(o.steering_gain_rad_per_count *
                                                                 (o.circle_steering - o.steering_neutral)));
      const double w = std::max(1e-3, std::abs(v * std::tan(delta) / o.wheelbase_m));
      const int loop_ticks = std::max(1, static_cast<int>(std::lround(2.0 * kPi / w * o.tick_rate_hz)));
      const double offset = o.circle_steering - o.steering_neutral;
      for (int k = 0; k < num_ticks; ++k) {
        const bool first_loop = (k / loop_ticks) % 2 == 0;
        commands[k] = Controls{o.circle_throttle, o.steering_neutral + (first_loop ? offset : -offset)};
      }
      break;
    }
    case DrivePath::kRandom:
    case DrivePath::kCalibration: {
      const bool calibration = o.path == DrivePath::kCalibration;
      std::uniform_real_distribution<double> throttle(calibration ? 75.0 : 76.0, calibration ? 87.0 : 84.0);
      std::uniform_real_distribution<double> steering(calibration ? 50.0 : 52.0, calibration ? 90.0 : 88.0);
      std::uniform_int_distribution<int> hold_ticks(calibration ? 10 : 10, calibration ? 30 : 40);
      int k = 0;
      while (k < num_ticks) {
        const Controls c{std::round(throttle(*rng)), std::round(steering(*rng))};
        const int hold = hold_ticks(*rng);
        for (int i = 0; i < hold && k < num_ticks; ++i, ++k) commands[k] = c;
      }
      break;
    }
  }
  return commands;
}

double TargetSpeedMps(const TruckSimulatorOptions& o, double u_throttle) {
  const double above = u_throttle - (o.throttle_neutral + o.throttle_dead_band);
  const double below = u_throttle - (o.throttle_neutral - o.throttle_dead_band);
  double v = 0.0;
  if (above > 0.0) v = o.speed_gain_mps_per_count * above;
  if (below < 0.0) v = o.speed_gain_mps_per_count * below;
  return std::clamp(v, -0.5 * o.max_speed_mps, o.max_speed_mps);
}

double TargetSteeringRad(const TruckSimulatorOptions& o, double u_steering) {
  return std::clamp(o.steering_gain_rad_per_count * (u_steering - o.steering_neutral),
                    -o.max_steering_rad, o.max_steering_rad);
}

}  // namespace

const char* ToString(DrivePath path) {
  switch (path) {
    case DrivePath::kCircle: return "circle";
    case DrivePath::kFigureEight: return "figure8";
    case DrivePath::kRandom: return "random";
    case DrivePath::kCalibration: return "calibration";
  }
  return "unknown";
}

bool ParseDrivePath(const std::string& text, DrivePath* path, std::string* error) {
  if (text == "circle") {
    *path = DrivePath::kCircle;
  } else if (text == "figure8") {
    *path = DrivePath::kFigureEight;
  } else if (text == "random") {
    *path = DrivePath::kRandom;
  } else if (text == "calibration") {
    *path = DrivePath::kCalibration;
  } else {
    *error = "unknown path '" + text + "' (expected circle, figure8, random or calibration)";
    return false;
  }
  return true;
}

bool ParseOcclusionSpecs(const std::string& text, int num_markers, std::vector<OcclusionSpec>* specs,
                         std::string* error) {
  CHECK(specs != nullptr && error != nullptr);
  specs->clear();
  std::istringstream items(text);
  std::string item;
  int item_number = 0;
  while (std::getline(items, item, ';')) {
    ++item_number;
    if (item.empty()) continue;
    const std::string where = "occlusion item " + std::to_string(item_number) + " '" + item + "'";
    std::vector<std::string> fields;
    std::istringstream parts(item);
    std::string field;
    while (std::getline(parts, field, ':')) fields.push_back(field);
    if (fields.size() < 3 || fields.size() > 5) {
      *error = where + ": expected MARKERS:START:LENGTH[:REPEATS[:SPACING]]";
      return false;
    }
    OcclusionSpec spec;
    if (fields[0] == "all") {
      for (int m = 0; m < num_markers; ++m) spec.markers.push_back(m);
    } else {
      std::istringstream markers(fields[0]);
      std::string marker;
      while (std::getline(markers, marker, '+')) {
        char* end = nullptr;
        const long number = std::strtol(marker.c_str(), &end, 10);
        if (marker.empty() || *end != '\0' || number < 1 || number > num_markers) {
          *error = where + ": marker '" + marker + "' is not a number 1.." + std::to_string(num_markers);
          return false;
        }
        spec.markers.push_back(static_cast<int>(number - 1));
      }
    }
    if (spec.markers.empty()) {
      *error = where + ": no marker named";
      return false;
    }
    int values[4] = {0, 0, 1, 0};
    const char* names[4] = {"START", "LENGTH", "REPEATS", "SPACING"};
    for (size_t i = 1; i < fields.size(); ++i) {
      char* end = nullptr;
      const long value = std::strtol(fields[i].c_str(), &end, 10);
      if (fields[i].empty() || *end != '\0' || value < 0 || value > 1000000) {
        *error = where + ": " + names[i - 1] + " '" + fields[i] + "' is not a tick count >= 0";
        return false;
      }
      values[i - 1] = static_cast<int>(value);
    }
    spec.start_tick = values[0];
    spec.length_ticks = values[1];
    spec.repeats = values[2];
    spec.spacing_ticks = values[3];
    if (spec.length_ticks < 1 || spec.repeats < 1) {
      *error = where + ": LENGTH and REPEATS must be >= 1";
      return false;
    }
    if (spec.repeats > 1 && spec.spacing_ticks < spec.length_ticks) {
      *error = where + ": SPACING must be >= LENGTH when REPEATS > 1";
      return false;
    }
    specs->push_back(spec);
  }
  return true;
}

bool OcclusionCase(int case_number, std::vector<OcclusionSpec>* specs, std::string* error) {
  constexpr int kStartTick = 100;
  constexpr int kSpacingTicks = 100;
  const std::vector<int> one = {0}, two = {0, 1}, all = {0, 1, 2};
  specs->clear();
  switch (case_number) {
    case 1: break;
    case 2: specs->push_back({one, kStartTick, 50, 1, 0}); break;
    case 3: specs->push_back({one, kStartTick, 100, 1, 0}); break;
    case 4: specs->push_back({all, kStartTick, 150, 1, 0}); break;
    case 5: specs->push_back({one, kStartTick, 20, 3, kSpacingTicks}); break;
    case 6: specs->push_back({two, kStartTick, 20, 3, kSpacingTicks}); break;
    case 7: specs->push_back({all, kStartTick, 20, 3, kSpacingTicks}); break;
    default:
      *error = "unknown occlusion case " + std::to_string(case_number) + " (the paper's cases are 1..7)";
      return false;
  }
  return true;
}

double MinimumDurationS(const std::vector<OcclusionSpec>& specs, double tick_rate_hz) {
  constexpr double kRecoveryS = 10.0;
  int last_tick = 0;
  for (const OcclusionSpec& s : specs) {
    last_tick = std::max(last_tick, s.start_tick + (s.repeats - 1) * s.spacing_ticks + s.length_ticks);
  }
  return last_tick / tick_rate_hz + kRecoveryS;
}

bool TruckSimulatorOptions::IsValid(std::string* error) const {
  if (!(duration_s > 0.0) || !std::isfinite(duration_s)) {
    *error = "simulator: duration_s must be > 0, got " + std::to_string(duration_s);
    return false;
  }
  if (!(capture_rate_hz > 0.0) || !(tick_rate_hz > 0.0)) {
    *error = "simulator: capture_rate_hz and tick_rate_hz must be > 0";
    return false;
  }
  const double ratio = capture_rate_hz / tick_rate_hz;
  if (std::abs(ratio - std::round(ratio)) > 1e-9 || ratio < 1.0) {
    *error = "simulator: capture_rate_hz must be a whole multiple of tick_rate_hz";
    return false;
  }
  if (!(marker_noise_m >= 0.0) || !std::isfinite(marker_noise_m)) {
    *error = "simulator: marker_noise_m must be >= 0, got " + std::to_string(marker_noise_m);
    return false;
  }
  if (!(marker_outlier_fraction >= 0.0 && marker_outlier_fraction <= 1.0) ||
      !(marker_outlier_noise_m >= 0.0) || !std::isfinite(marker_outlier_noise_m)) {
    *error = "simulator: marker_outlier_fraction must be in [0, 1] and marker_outlier_noise_m >= 0, got " +
             std::to_string(marker_outlier_fraction) + " and " + std::to_string(marker_outlier_noise_m);
    return false;
  }
  if (!(wheelbase_m > 0.0) || !(speed_time_constant_s > 0.0) || !(steering_time_constant_s > 0.0) ||
      !(slip_time_constant_s > 0.0)) {
    *error = "simulator: wheelbase and time constants must be > 0";
    return false;
  }
  const std::pair<const char*, double> delays[] = {{"throttle_delay_s", throttle_delay_s},
                                                   {"steering_delay_s", steering_delay_s}};
  for (const auto& [name, delay_s] : delays) {
    const double frames = delay_s * capture_rate_hz;
    if (!(delay_s >= 0.0) || !(delay_s <= 60.0) ||
        std::abs(frames - std::round(frames)) > kWholeFrameTolerance) {
      char text[160];
      std::snprintf(text, sizeof(text), "must be in [0, 60] s and a whole number of capture periods (%g s), got %g",
                    1.0 / capture_rate_hz, delay_s);
      *error = std::string("simulator: ") + name + " " + text;
      return false;
    }
  }
  if (!std::isfinite(marker_centroid_x_m) || !std::isfinite(marker_centroid_y_m) ||
      std::hypot(marker_centroid_x_m, marker_centroid_y_m) > kMaxCentroidOffsetM) {
    *error = "simulator: the marker centroid must be within " + std::to_string(kMaxCentroidOffsetM) +
             " m of the rear axle, got (" + std::to_string(marker_centroid_x_m) + ", " +
             std::to_string(marker_centroid_y_m) + ")";
    return false;
  }
  const double needed = MinimumDurationS(occlusions, tick_rate_hz);
  if (!occlusions.empty() && duration_s + 1e-9 < needed) {
    *error = "simulator: duration_s " + std::to_string(duration_s) + " is too short for the occlusions "
             "and 10 s of recovery; need at least " + std::to_string(needed) + " s";
    return false;
  }
  for (const OcclusionSpec& s : occlusions) {
    for (int m : s.markers) {
      if (m < 0 || m >= 3) {
        *error = "simulator: occlusion marker index " + std::to_string(m) + " out of range 0..2";
        return false;
      }
    }
  }
  return true;
}

RigidBody SimulatedTruckBody() { return SimulatedTruckBody(0.0, 0.0); }

RigidBody SimulatedTruckBody(double centroid_x_m, double centroid_y_m) {
  // Body frame: x forward, y left; origin = rear-axle centre; the marker
  // centroid at (centroid_x_m, centroid_y_m).
  std::vector<Eigen::Vector3d> layout = {
      {0.14, 0.03, 0.0}, {-0.07, 0.07, 0.0}, {-0.03, -0.08, 0.0}};
  RigidBody body;
  std::string error;
  CHECK(RigidBody::FromLayout({"truck:M1", "truck:M2", "truck:M3"}, layout, &body, &error)) << error;
  const RigidBody centred = body.WithOriginAtCentroid();
  std::vector<Eigen::Vector3d> shifted = centred.markers_body_m();
  for (Eigen::Vector3d& m : shifted) m += Eigen::Vector3d(centroid_x_m, centroid_y_m, 0.0);
  CHECK(RigidBody::FromLayout(centred.labels(), shifted, &body, &error)) << error;
  return body;
}

PlanarPose PoseOfBodyPoint(const PlanarPose& T_world_axle, const Eigen::Vector3d& body_point_body_m) {
  const double c = std::cos(T_world_axle.yaw_rad), s = std::sin(T_world_axle.yaw_rad);
  return PlanarPose{T_world_axle.x_m + c * body_point_body_m.x() - s * body_point_body_m.y(),
                    T_world_axle.y_m + s * body_point_body_m.x() + c * body_point_body_m.y(),
                    T_world_axle.yaw_rad};
}

bool SimulateTruck(const TruckSimulatorOptions& o, TruckSimulation* sim, std::string* error) {
  CHECK(sim != nullptr && error != nullptr);
  if (!o.IsValid(error)) return false;
  const int frames_per_tick = static_cast<int>(std::lround(o.capture_rate_hz / o.tick_rate_hz));
  const int num_frames = static_cast<int>(std::floor(o.duration_s * o.capture_rate_hz + 1e-9)) + 1;
  const int num_ticks = (num_frames + frames_per_tick - 1) / frames_per_tick;

  // Independent streams, so that the same seed gives the same drive, slip and
  // noise whatever the occlusions.
  std::seed_seq drive_seed{o.seed, uint64_t{1}}, slip_seed{o.seed, uint64_t{2}},
      noise_seed{o.seed, uint64_t{3}}, outlier_seed{o.seed, uint64_t{4}};
  std::mt19937_64 drive_rng(drive_seed), slip_rng(slip_seed), noise_rng(noise_seed),
      outlier_rng(outlier_seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  // The delays in capture frames, and the tick whose command is in effect `delay`
  // frames before frame f.
  const int throttle_delay_frames = static_cast<int>(std::lround(o.throttle_delay_s * o.capture_rate_hz));
  const int steering_delay_frames = static_cast<int>(std::lround(o.steering_delay_s * o.capture_rate_hz));
  auto delayed_tick = [&](int f, int delay_frames) { return FloorDiv(f - delay_frames, frames_per_tick); };

  const std::vector<Controls> commands = DriveCommands(o, num_ticks, &drive_rng);
  auto command_at_tick = [&](int k) { return commands[std::clamp(k, 0, num_ticks - 1)]; };

  std::vector<std::vector<bool>> hidden(num_frames, std::vector<bool>(3, false));
  for (const OcclusionSpec& s : o.occlusions) {
    for (int r = 0; r < s.repeats; ++r) {
      const int first = (s.start_tick + r * s.spacing_ticks) * frames_per_tick;
      const int last = first + s.length_ticks * frames_per_tick;
      for (int f = std::max(0, first); f < std::min(num_frames, last); ++f) {
        for (int m : s.markers) hidden[f][m] = true;
      }
    }
  }

  sim->body = SimulatedTruckBody(o.marker_centroid_x_m, o.marker_centroid_y_m);
  sim->markers = Recording(sim->body.labels(), o.capture_rate_hz);
  sim->markers.planar = true;
  sim->markers.source_units = "m";
  sim->markers.manufacturer = "mocap_simulate";
  sim->T_world_body.clear();
  sim->marker_world_true_m.clear();
  sim->speed_mps.clear();
  sim->yaw_rate_radps.clear();

  // Truth state: rear axle (x, y), heading, speed, steering angle, slip.
  double x = 0.0, y = 0.0, yaw = 0.0;
  double v = TargetSpeedMps(o, command_at_tick(delayed_tick(0, throttle_delay_frames)).u_throttle);
  double delta = TargetSteeringRad(o, command_at_tick(delayed_tick(0, steering_delay_frames)).u_steering);
  double slip_lateral_mps = 0.0, slip_yaw_scale = 0.0;
  double w = 0.0;
  const double dt_s = 1.0 / (o.capture_rate_hz * kSubstepsPerFrame);
  const double slip_decay = dt_s / o.slip_time_constant_s;
  const double slip_drive = std::sqrt(2.0 * slip_decay);

  for (int f = 0; f < num_frames; ++f) {
    const double time_s = f / o.capture_rate_hz;
    const int tick = f / frames_per_tick;
    if (f > 0) {
      // Integrate over (t_{f-1}, t_f]: the actuators see the commands in effect
      // at t_{f-1} - delay.
      const double target_v =
          TargetSpeedMps(o, command_at_tick(delayed_tick(f - 1, throttle_delay_frames)).u_throttle);
      const double target_delta =
          TargetSteeringRad(o, command_at_tick(delayed_tick(f - 1, steering_delay_frames)).u_steering);
      for (int s = 0; s < kSubstepsPerFrame; ++s) {
        v += (target_v - v) * dt_s / o.speed_time_constant_s;
        delta += (target_delta - delta) * dt_s / o.steering_time_constant_s;
        slip_lateral_mps += -slip_lateral_mps * slip_decay + o.slip_lateral_stddev_mps * slip_drive * normal(slip_rng);
        slip_yaw_scale += -slip_yaw_scale * slip_decay + o.slip_yaw_scale_stddev * slip_drive * normal(slip_rng);
        w = v * std::tan(delta) / o.wheelbase_m * (1.0 + slip_yaw_scale);
        const double c = std::cos(yaw), sn = std::sin(yaw);
        x += (v * c - slip_lateral_mps * sn) * dt_s;
        y += (v * sn + slip_lateral_mps * c) * dt_s;
        yaw += w * dt_s;
      }
    }
    const PlanarPose pose{x, y, yaw};
    sim->markers.AddFrame(time_s);
    sim->markers.SetControls(f, command_at_tick(tick));
    std::vector<Eigen::Vector3d> truth(3);
    for (int m = 0; m < 3; ++m) {
      truth[m] = MarkerWorldPlanar(sim->body, pose, m);
      const bool outlier = o.marker_outlier_fraction > 0.0 && uniform(outlier_rng) < o.marker_outlier_fraction;
      const double sigma_m = outlier ? o.marker_outlier_noise_m : o.marker_noise_m;
      const Eigen::Vector3d noise(sigma_m * normal(noise_rng), sigma_m * normal(noise_rng), 0.0);
      if (!hidden[f][m]) sim->markers.SetPosition(f, m, truth[m] + noise);
    }
    sim->T_world_body.push_back(PlanarPose{x, y, WrapAngleRad(yaw)});
    sim->marker_world_true_m.push_back(truth);
    sim->speed_mps.push_back(v);
    sim->yaw_rate_radps.push_back(w);
  }
  return true;
}

bool SimulateCalibrationDrive(uint64_t seed, double duration_s, TruckSimulation* simulation,
                              std::string* error) {
  return SimulateCalibrationDrive(TruckSimulatorOptions(), seed, duration_s, simulation, error);
}

bool SimulateCalibrationDrive(const TruckSimulatorOptions& truck, uint64_t seed, double duration_s,
                              TruckSimulation* simulation, std::string* error) {
  TruckSimulatorOptions options = truck;
  options.occlusions.clear();
  options.seed = seed;
  options.path = DrivePath::kCalibration;
  options.duration_s = duration_s;
  return SimulateTruck(options, simulation, error);
}

}  // namespace mocap
