// mocap_simulate: writes a simulated capture of the paper's truck (marker CSV
// with controls) and its truth. See --help.
#include <cstdio>
#include <cstring>
#include <string>

#include <gflags/gflags.h>

#include "flag_check.h"

#include "mocap/app/truth_csv.h"
#include "mocap/io/marker_csv.h"
#include "mocap/sim/truck_simulator.h"

DEFINE_int32(case, 1, "occlusion case of the paper's Table IV, 1..7: 1 none; 2 one marker hidden "
             "50 ticks; 3 one marker 100 ticks; 4 all three 150 ticks; 5 one marker 20 ticks x3; "
             "6 two markers 20 ticks x3; 7 all three 20 ticks x3 (10 Hz ticks, first at tick 100)");
DEFINE_uint64(seed, 1, "random seed (drive, slip and marker noise); same seed, same output");
DEFINE_string(output, "", "marker CSV to write (required): time_s, <label>_x_m,<label>_y_m, "
              "u_throttle,u_steering; empty cells where a marker is hidden");
DEFINE_string(truth, "", "truth CSV to write (optional): time_s,x_m,y_m,yaw_rad then "
              "<label>_x_m,<label>_y_m per marker, one row per marker row; x_m, y_m are the rear "
              "axle's (the point whose velocity is along the heading), also when the marker "
              "centroid is not above it (--centroid_x_m, --centroid_y_m): any other body point "
              "follows from the true markers");
DEFINE_string(path, "circle", "drive: circle (the paper's), figure8, random, calibration");
DEFINE_double(duration_s, 60.0, "length of the drive, s (must hold the occlusions plus 10 s)");
DEFINE_double(noise_m, 0.001, "marker noise, standard deviation per axis, m");
DEFINE_double(outlier_fraction, 0.0, "heavier-tailed noise: the fraction of marker samples (0..1) "
              "whose noise has the standard deviation --outlier_noise_m instead");
DEFINE_double(outlier_noise_m, 0.0, "standard deviation per axis of the outlier samples, m");
DEFINE_double(throttle_delay_s, 0.4, "throttle transport delay, s (a whole number of 0.01 s "
              "capture periods, not necessarily of 0.1 s ticks: e.g. 0.37)");
DEFINE_double(steering_delay_s, 0.2, "steering transport delay, s (as --throttle_delay_s)");
DEFINE_double(centroid_x_m, 0.0, "the marker centroid ahead of the rear axle, m (0: above it)");
DEFINE_double(centroid_y_m, 0.0, "the marker centroid left of the rear axle, m (0: above it)");
DEFINE_string(occlusions, "", "general occlusions instead of the case's: items "
              "MARKERS:START:LENGTH[:REPEATS[:SPACING]] separated by ';', MARKERS = 1-based "
              "numbers joined by '+' or 'all', ticks at 10 Hz; e.g. '1+2:100:20:3:100'");

namespace {

constexpr int kExitUsage = 2;
constexpr int kExitFailure = 1;


}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "writes a simulated capture of the paper's truck (3 roof markers, 100 Hz, throttle and "
      "steering commands with 0.4 s and 0.2 s transport delays by default)\n"
      "  mocap_simulate --case=N --seed=S --output=MARKERS.csv [--truth=TRUTH.csv]\n"
      "                 [--path=circle|figure8|random|calibration] [--duration_s=60]\n"
      "                 [--noise_m=0.001] [--outlier_fraction=F --outlier_noise_m=S]\n"
      "                 [--throttle_delay_s=0.4] [--steering_delay_s=0.2]\n"
      "                 [--centroid_x_m=0 --centroid_y_m=0] [--occlusions=SPEC]\n"
      "exit status: 0 written, 1 write failed, 2 bad flags");
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-help") == 0) {
      gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_simulate.cc");
      return 0;
    }
  }
  if (!mocap::AllFlagsKnown("mocap_simulate", argc, argv)) return kExitUsage;
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  if (argc > 1) {
    std::fprintf(stderr, "mocap_simulate: unexpected argument '%s' (see --help)\n", argv[1]);
    return kExitUsage;
  }
  std::string error;
  mocap::TruckSimulatorOptions options;
  options.seed = FLAGS_seed;
  options.duration_s = FLAGS_duration_s;
  options.marker_noise_m = FLAGS_noise_m;
  options.marker_outlier_fraction = FLAGS_outlier_fraction;
  options.marker_outlier_noise_m = FLAGS_outlier_noise_m;
  options.throttle_delay_s = FLAGS_throttle_delay_s;
  options.steering_delay_s = FLAGS_steering_delay_s;
  options.marker_centroid_x_m = FLAGS_centroid_x_m;
  options.marker_centroid_y_m = FLAGS_centroid_y_m;
  if (FLAGS_output.empty()) {
    std::fprintf(stderr, "mocap_simulate: --output is required (see --help)\n");
    return kExitUsage;
  }
  if (!mocap::ParseDrivePath(FLAGS_path, &options.path, &error) ||
      !mocap::OcclusionCase(FLAGS_case, &options.occlusions, &error) ||
      (!FLAGS_occlusions.empty() &&
       !mocap::ParseOcclusionSpecs(FLAGS_occlusions, 3, &options.occlusions, &error)) ||
      !options.IsValid(&error)) {
    std::fprintf(stderr, "mocap_simulate: %s\n", error.c_str());
    return kExitUsage;
  }
  mocap::TruckSimulation simulation;
  if (!mocap::SimulateTruck(options, &simulation, &error)) {
    std::fprintf(stderr, "mocap_simulate: %s\n", error.c_str());
    return kExitUsage;
  }
  if (!mocap::WriteMarkerCsv(simulation.markers, FLAGS_output, &error)) {
    std::fprintf(stderr, "mocap_simulate: %s\n", error.c_str());
    return kExitFailure;
  }
  if (!FLAGS_truth.empty() && !mocap::WriteTruthCsv(simulation, FLAGS_truth, &error)) {
    std::fprintf(stderr, "mocap_simulate: %s\n", error.c_str());
    return kExitFailure;
  }
  std::fprintf(stderr, "mocap_simulate: %d frames (%.1f s at %.0f Hz), path %s, case %d, seed %llu -> %s\n",
               simulation.markers.num_frames(), options.duration_s, options.capture_rate_hz,
               mocap::ToString(options.path), FLAGS_case,
               static_cast<unsigned long long>(FLAGS_seed), FLAGS_output.c_str());
  return 0;
}
