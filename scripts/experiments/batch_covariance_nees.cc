// Experiment (built as experiment_batch_covariance_nees; not a test): how
// honest the batch's covariance is on a real capture. The gap protocol of
// ../shared/data/REFERENCE.md (src/eval/gap_protocol.h: the same trials, 2 s
// of capture before each gap as mocap_evaluate gives), --mode=batch with
// constant_velocity_3d; per hidden sample the marker's predicted covariance
//   S = J P J^T + sigma_m^2 I,   J = [I, -R [l]x]  (d marker / d (dp, dtheta)),
// P the estimate's pose covariance, l the marker in the body frame, sigma_m
// the marker noise the batch estimated (the truth sample is itself a
// measurement), and its NEES e^T S^-1 e (3 dof; e = fill - truth). Per row
// (k hidden, gap length): the mean and median NEES (consistent: 3 and 2.37),
// the share inside the chi2(3) 95 % interval (consistent: 95 %), the RMS
// error per axis and the RMS predicted spreads of its two parts.
//
//   build/experiment_batch_covariance_nees ../shared/data/Vicon.c3d boite
//   build/experiment_batch_covariance_nees FILE "" Head1,Head2,Head3   (markers by name)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "mocap/core/recording.h"
#include "mocap/estimation/batch_smoother.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/eval/evaluation_report.h"
#include "mocap/eval/gap_protocol.h"
#include "mocap/eval/nees_study.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/io/recording_file.h"
#include "mocap/model/rigid_body.h"

namespace {

using namespace mocap;

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

int Fail(const std::string& message) {
  std::fprintf(stderr, "experiment_batch_covariance_nees: %s\n", message.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: %s FILE BODY_PREFIX [MARKER,MARKER,...]\n", argv[0]);
    return 2;
  }
  const std::string path = argv[1], prefix = argv[2], markers = argc > 3 ? argv[3] : "";
  Recording recording;
  std::string error;
  if (!ReadRecording(path, &recording, &error)) return Fail(error);
  std::vector<int> indices;
  const bool selected = markers.empty()
                            ? SelectMarkersByPrefix(recording.labels(), prefix, &indices, &error)
                            : SelectMarkersByName(recording.labels(), SplitCommaList(markers), &indices, &error);
  if (!selected) return Fail(path + ": " + error);
  const Recording body_recording = recording.SelectMarkers(indices);
  EstimatorConfig config;
  RigidBodyCalibrationOptions calibration;
  if (!SetRealCaptureModel("constant_velocity_3d", &config, &calibration, &error)) return Fail(error);
  config.mode = "batch";
  RigidBody body;
  if (!RigidBody::Calibrate(body_recording, calibration, &body, &error)) return Fail(path + ": " + error);
  GapProtocolOptions protocol;
  protocol.history_s = 2.0;  // as mocap_evaluate --history_s
  const double low = ChiSquareQuantile(0.025, 3), high = ChiSquareQuantile(0.975, 3);
  std::printf("%s %s: hidden-marker NEES (3 dof) of the batch; chi2(3) 95%% interval [%.3f, %.2f]\n",
              path.c_str(), markers.empty() ? prefix.c_str() : markers.c_str(), low, high);
  std::printf("%6s %6s %6s %9s %7s %7s %12s %12s %12s\n", "hidden", "gap_s", "trials", "mean", "median",
              "inside", "rms_err_mm", "pose_sd_mm", "noise_sd_mm");
  const double rate_hz = body_recording.rate_hz();
  for (int k = 1; k <= body_recording.num_markers(); ++k) {
    for (double gap_s : protocol.gap_lengths_s) {
      const int gap_frames = static_cast<int>(std::lround(gap_s * rate_hz));
      const std::vector<GapTrial> trials = DrawGapTrials(body_recording, k, gap_frames, protocol);
      if (trials.empty()) continue;
      std::vector<double> nees;
      double sum = 0.0, error2 = 0.0, pose_variance = 0.0, noise_variance = 0.0;
      for (const GapTrial& trial : trials) {
        const GapTrialFrames frames = TrialFrames(body_recording, trial, protocol);
        const int first = frames.first;
        const Recording& truth = frames.truth;
        const HiddenMask& hidden = frames.hidden;
        std::vector<Estimate> estimates;
        BatchSummary summary;
        if (!SmoothBatch(ApplyHiddenMask(truth, hidden), config, body, &estimates, &error, nullptr, &summary)) {
          return Fail(path + ": trial at frame " + std::to_string(trial.start_frame) + ": " + error);
        }
        const double r = summary.marker_noise_m * summary.marker_noise_m;
        for (int f = 0; f < truth.num_frames(); ++f) {
          const Estimate& e = estimates[f];
          if (!e.covariance_valid) return Fail("frame " + std::to_string(first + f) + ": no covariance");
          const Eigen::Matrix3d R = e.q_world_body.toRotationMatrix();
          for (int m : trial.hidden_markers) {
            if (!hidden.IsHidden(f, m)) continue;
            const Eigen::Vector3d filled = e.marker_world_m[m];
            const Eigen::Vector3d l = R.transpose() * (filled - e.position_world_m);
            Eigen::Matrix<double, 3, 6> J;
            J << Eigen::Matrix3d::Identity(), -R * Skew(l);
            const Eigen::Matrix3d pose_part = J * e.pose_covariance * J.transpose();
            const Eigen::Matrix3d S = pose_part + r * Eigen::Matrix3d::Identity();
            const Eigen::Vector3d err = filled - truth.Position(f, m);
            const double d2 = err.dot(S.ldlt().solve(err));
            nees.push_back(d2);
            sum += d2;
            error2 += err.squaredNorm() / 3.0;
            pose_variance += pose_part.trace() / 3.0;
            noise_variance += r;
          }
        }
      }
      if (nees.empty()) continue;
      std::sort(nees.begin(), nees.end());
      int inside = 0;
      for (double d2 : nees) inside += d2 >= low && d2 <= high;
      const double n = static_cast<double>(nees.size());
      std::printf("%6d %6.2f %6zu %9.2f %7.2f %6.0f%% %12.3f %12.3f %12.3f\n", k, gap_s, trials.size(), sum / n,
                  nees[nees.size() / 2], 100.0 * inside / n, 1e3 * std::sqrt(error2 / n),
                  1e3 * std::sqrt(pose_variance / n), 1e3 * std::sqrt(noise_variance / n));
      std::fflush(stdout);
    }
  }
  return 0;
}
