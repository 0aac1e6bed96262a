#include "mocap/eval/nees_study.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <memory>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/model/planar_kinematics.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kPoseDof = 3;

// Regularised lower incomplete gamma P(a, x): series for x < a + 1, else the
// continued fraction of Q = 1 - P (Lentz).
double RegularizedGammaP(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double log_prefactor = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-15) break;
    }
    return sum * std::exp(log_prefactor);
  }
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-15) break;
  }
  return 1.0 - std::exp(log_prefactor) * h;
}

bool AllSeen(const Recording& markers, int f) {
  for (int m = 0; m < markers.num_markers(); ++m) {
    if (!markers.IsSeen(f, m)) return false;
  }
  return true;
}

// Per tick index: the NEES of each seed (NaN where none) and whether every
// marker was seen.
struct TickSamples {
  double time_s = 0.0;
  bool all_seen = true;
  std::vector<double> nees;
  std::vector<double> position_error2_m2;  // per seed, NaN where none
};

NeesSplit Summarize(const std::map<long, TickSamples>& ticks, bool seen_split, int seeds,
                    double band_low, double band_high) {
  NeesSplit split;
  std::vector<double> seed_sum(seeds, 0.0);
  std::vector<int> seed_count(seeds, 0);
  int in_band = 0;
  double error2_sum = 0.0;
  int error2_count = 0;
  for (const auto& [index, tick] : ticks) {
    if (tick.all_seen != seen_split) continue;
    for (double e2 : tick.position_error2_m2) {
      if (!std::isfinite(e2)) continue;
      error2_sum += e2;
      ++error2_count;
    }
    double sum = 0.0;
    int count = 0;
    for (int s = 0; s < seeds; ++s) {
      if (!std::isfinite(tick.nees[s])) continue;
      sum += tick.nees[s];
      ++count;
      seed_sum[s] += tick.nees[s];
      ++seed_count[s];
    }
    if (count != seeds) continue;  // the ANEES needs every seed
    const double anees = sum / seeds;
    ++split.ticks;
    split.mean_anees += anees;
    if (anees >= band_low && anees <= band_high) ++in_band;
  }
  if (split.ticks > 0) {
    split.mean_anees /= split.ticks;
    split.fraction_in_band = static_cast<double>(in_band) / split.ticks;
  } else {
    split.mean_anees = kNaN;
    split.fraction_in_band = kNaN;
  }
  std::vector<double> per_seed;
  for (int s = 0; s < seeds; ++s) {
    per_seed.push_back(seed_count[s] > 0 ? seed_sum[s] / seed_count[s] : kNaN);
  }
  split.mean_nees = MeanWithInterval95(per_seed);
  split.position_rmse_m = error2_count > 0 ? std::sqrt(error2_sum / error2_count) : kNaN;
  return split;
}

}  // namespace

double ChiSquareQuantile(double p, int dof) {
  CHECK(p > 0.0 && p < 1.0) << p;
  CHECK_GE(dof, 1);
  const double a = 0.5 * dof;
  double low = 0.0, high = std::max(1.0, 2.0 * dof);
  while (RegularizedGammaP(a, 0.5 * high) < p) high *= 2.0;
  for (int i = 0; i < 200 && high - low > 1e-12 * high; ++i) {
    const double mid = 0.5 * (low + high);
    (RegularizedGammaP(a, 0.5 * mid) < p ? low : high) = mid;
  }
  return 0.5 * (low + high);
}

void AneesBand95(int dof, int num_runs, double* low, double* high) {
  *low = ChiSquareQuantile(0.025, dof * num_runs) / num_runs;
  *high = ChiSquareQuantile(0.975, dof * num_runs) / num_runs;
}

bool NeesStudyOptions::IsValid(std::string* error) const {
  if (seeds < 1 || seeds > 1000) {
    *error = "the NEES study needs seeds in 1..1000, got " + std::to_string(seeds);
    return false;
  }
  if (cases.empty() || methods.empty()) {
    *error = "the NEES study needs at least one case and one method";
    return false;
  }
  for (int c : cases) {
    if (c < 1 || c > 7) {
      *error = "paper case " + std::to_string(c) + " does not exist (1..7)";
      return false;
    }
  }
  for (const std::string& method : methods) {
    std::string base;
    int lag_ticks = 0;
    if (!ParseLaggedMethod(method, &base, &lag_ticks, error)) return false;
    if (base.rfind("ekf", 0) != 0 && base.rfind("window", 0) != 0) {
      *error = "the NEES study takes estimator methods only (ekf, window...), got '" + method + "'";
      return false;
    }
    const std::vector<std::string>& known = PaperCaseMethodNames();
    if (std::find(known.begin(), known.end(), base) == known.end()) {
      *error = "unknown method '" + method + "'";
      return false;
    }
  }
  return paper.IsValid(error);
}

bool RunNeesStudy(const NeesStudyOptions& options, NeesStudyResult* result, std::string* error) {
  CHECK(result != nullptr && error != nullptr);
  if (!options.IsValid(error)) return false;
  TruckActuatorModel actuator;
  if (!FitPaperActuatorModel(options.paper, &actuator, error)) return false;
  *result = NeesStudyResult();
  result->seeds = options.seeds;
  result->fitted_process_noise = options.use_fitted_process_noise;
  result->adapt_process_noise = options.adapt_process_noise;
  {
    TruckSimulation calibration;
    if (!SimulateCalibrationDrive(options.paper.calibration_seed,
                                  options.paper.calibration_duration_s, &calibration, error)) {
      return false;
    }
    TruckModelOptions model = options.paper.estimator.model.truck;
    model.actuator = actuator;
    ProcessNoiseFitOptions fit_options;
    fit_options.marker_noise_stddev_m = options.paper.estimator.marker_noise_stddev_m;
    result->calibration_horizons_s = fit_options.horizons_s;
    fit_options.fit = false;
    if (!FitTruckProcessNoise(calibration.markers, calibration.body, model, fit_options,
                              &result->calibration_model, error)) {
      return false;
    }
    fit_options.fit = true;
    if (!FitTruckProcessNoise(calibration.markers, calibration.body, model, fit_options,
                              &result->calibration_fit, error)) {
      return false;
    }
  }
  AneesBand95(kPoseDof, options.seeds, &result->band_low, &result->band_high);
  EstimatorConfig base_config = options.paper.estimator;
  if (options.adapt_process_noise) SetProcessNoiseLevelEnabled(true, &base_config);
  if (options.use_fitted_process_noise) {
    TruckModelOptions& truck = base_config.model.truck;
    truck.speed_noise_m_per_sqrt_s = result->calibration_fit.speed_noise_m_per_sqrt_s;
    truck.lateral_noise_m_per_sqrt_s = result->calibration_fit.lateral_noise_m_per_sqrt_s;
    truck.yaw_rate_noise_rad_per_sqrt_s = result->calibration_fit.yaw_rate_noise_rad_per_sqrt_s;
  }
  for (int case_number : options.cases) {
    // Per method: tick index -> samples over the seeds.
    std::vector<std::map<long, TickSamples>> ticks(options.methods.size());
    for (int s = 0; s < options.seeds; ++s) {
      if (options.progress) {
        std::fprintf(stderr, "nees: case %d, seed %d of %d\n", case_number, s + 1, options.seeds);
      }
      PaperCaseOptions paper = options.paper;
      paper.seed = options.first_seed + s;
      TruckSimulation sim;
      if (!SimulatePaperCase(case_number, paper, &sim, error)) return false;
      for (size_t m = 0; m < options.methods.size(); ++m) {
        const EstimatorConfig config = PaperMethodConfig(options.methods[m], base_config, actuator);
        std::unique_ptr<Estimator> estimator = CreateEstimator(config, sim.body, error);
        if (estimator == nullptr) return false;
        OfflineRunOptions run_options;
        run_options.rate_hz = config.rate_hz;
        std::vector<Estimate> estimates;
        if (!RunOffline(sim.markers, run_options, estimator.get(), &estimates, error)) return false;
        for (const Estimate& e : estimates) {
          if (e.pending || !HasPose(e.status)) continue;
          const int f = TruthFrameAt(sim, e.time_s);
          if (f < 0) continue;
          const long index = std::lround(e.time_s * config.rate_hz);
          TickSamples& tick = ticks[m][index];
          if (tick.nees.empty()) {
            tick.nees.assign(options.seeds, kNaN);
            tick.position_error2_m2.assign(options.seeds, kNaN);
            tick.time_s = e.time_s;
            tick.all_seen = AllSeen(sim.markers, f);
          }
          const PlanarPose& truth = sim.T_world_body[f];
          const Eigen::Vector3d err(e.position_world_m.x() - truth.x_m,
                                    e.position_world_m.y() - truth.y_m,
                                    WrapAngleRad(e.yaw_rad - truth.yaw_rad));
          tick.position_error2_m2[s] = err.head<2>().squaredNorm();
          if (!e.covariance_valid || e.pose_covariance.rows() != kPoseDof) continue;
          tick.nees[s] = err.dot(e.pose_covariance.ldlt().solve(err));
        }
      }
    }
    for (size_t m = 0; m < options.methods.size(); ++m) {
      NeesStudyRow row;
      row.case_number = case_number;
      row.method = options.methods[m];
      row.seen = Summarize(ticks[m], true, options.seeds, result->band_low, result->band_high);
      row.hidden = Summarize(ticks[m], false, options.seeds, result->band_low, result->band_high);
      for (const auto& [index, tick] : ticks[m]) {
        if (std::count_if(tick.nees.begin(), tick.nees.end(),
                          [](double v) { return std::isfinite(v); }) != options.seeds) {
          continue;
        }
        double sum = 0.0;
        for (double v : tick.nees) sum += v;
        row.time_s.push_back(tick.time_s);
        row.anees.push_back(sum / options.seeds);
        row.all_seen.push_back(tick.all_seen);
      }
      result->rows.push_back(std::move(row));
    }
  }
  return true;
}

void PrintNeesStudy(const NeesStudyResult& result, std::FILE* out) {
  std::fprintf(out,
               "Pose NEES (x, y, yaw; 3 dof), %d seeds per case. ANEES: per tick the mean over the "
               "seeds; 95%% band for %d seeds: [%.3f, %.3f] (consistent: 3.0, 95%% of ticks in "
               "band). mean NEES: per-seed mean over the split, mean +- 95%% interval over the "
               "seeds. seen: every marker seen; hidden: at least one hidden. RMSE_mm: position error over "
               "the split's ticks of every seed.\n",
               result.seeds, result.seeds, result.band_low, result.band_high);
  if (result.fitted_process_noise) {
    std::fprintf(out, "The estimators ran with the process noise fitted on the calibration drive.\n");
  }
  if (result.adapt_process_noise) {
    std::fprintf(out, "Both modes fitted their process noise's level online on their own dead "
                      "reckoning (--adapt_process_noise, dead_reckoning_level.h).\n");
  }
  std::fprintf(out, "%-5s %-15s | %-48s | %-48s\n", "", "", "markers seen", "markers hidden");
  std::fprintf(out, "%-5s %-15s | %6s %8s %7s %15s %8s | %6s %8s %7s %15s %8s\n", "case",
               "method", "ticks", "ANEES", "inband", "mean NEES", "RMSE_mm", "ticks", "ANEES",
               "inband", "mean NEES", "RMSE_mm");
  auto cell = [](const NeesSplit& s) {
    char text[128];
    if (s.ticks == 0) {
      std::snprintf(text, sizeof(text), "%6s %8s %7s %15s %8s", "0", "-", "-", "-", "-");
    } else {
      char interval[32];
      std::snprintf(interval, sizeof(interval), "%.3g +- %.2g", s.mean_nees.mean,
                    s.mean_nees.half_width_95);
      std::snprintf(text, sizeof(text), "%6d %8.3f %6.0f%% %15s %8.2f", s.ticks, s.mean_anees,
                    100.0 * s.fraction_in_band, interval, 1e3 * s.position_rmse_m);
    }
    return std::string(text);
  };
  for (const NeesStudyRow& row : result.rows) {
    std::fprintf(out, "%-5d %-15s | %s | %s\n", row.case_number, row.method.c_str(),
                 cell(row.seen).c_str(), cell(row.hidden).c_str());
  }
  auto horizons = [&](const char* label, const ProcessNoiseFitResult& fit) {
    std::fprintf(out, "%s (speed %.4g m/sqrt(s), lateral %.4g m/sqrt(s), yaw rate %.4g rad/sqrt(s)):",
                 label, fit.speed_noise_m_per_sqrt_s, fit.lateral_noise_m_per_sqrt_s,
                 fit.yaw_rate_noise_rad_per_sqrt_s);
    for (size_t h = 0; h < fit.horizon_mean_nees.size(); ++h) {
      std::fprintf(out, " %gs %.3g", result.calibration_horizons_s[h], fit.horizon_mean_nees[h]);
    }
    std::fprintf(out, "\n");
  };
  std::fprintf(out, "Calibration drive, dead reckoning from a marker pose: mean NEES per horizon "
                    "(process_noise_fit.h)\n");
  horizons("  estimators' noise", result.calibration_model);
  horizons("  fitted noise     ", result.calibration_fit);
}

bool RunNeesStudyFlags(const std::string& noise, const std::string& cases,
                       const std::string& methods, uint64_t first_seed, int seeds, bool progress,
                       std::FILE* out, std::string* error) {
  NeesStudyOptions options;
  if (noise != "model" && noise != "fitted" && noise != "adaptive") {
    *error = "'" + noise + "': expected model (the estimators' process noise), fitted (fitted on "
             "the calibration drive) or adaptive (its level fitted online on each estimator's own "
             "dead reckoning)";
    return false;
  }
  options.use_fitted_process_noise = noise == "fitted";
  options.adapt_process_noise = noise == "adaptive";
  auto split = [](const std::string& text) {
    std::vector<std::string> items;
    size_t begin = 0;
    while (begin <= text.size()) {
      const size_t end = std::min(text.find(',', begin), text.size());
      if (end > begin) items.push_back(text.substr(begin, end - begin));
      begin = end + 1;
    }
    return items;
  };
  if (cases == "paper") {
    options.cases = {1, 2, 3, 4, 5, 6, 7};
  } else if (!cases.empty()) {
    options.cases.clear();
    for (const std::string& item : split(cases)) {
      char* end = nullptr;
      const long value = std::strtol(item.c_str(), &end, 10);
      if (*end != '\0' || value < 1 || value > 7) {
        *error = "--cases: '" + item + "' is not a paper case 1..7";
        return false;
      }
      options.cases.push_back(static_cast<int>(value));
    }
  }
  if (!methods.empty()) options.methods = split(methods);
  options.first_seed = first_seed;
  options.seeds = seeds;
  options.progress = progress;
  // Offline: each tick bounded by the window's iterations, not by wall time.
  options.paper.estimator.window.max_solve_ms = 1000.0;
  NeesStudyResult result;
  if (!RunNeesStudy(options, &result, error)) return false;
  PrintNeesStudy(result, out);
  return true;
}

}  // namespace mocap
