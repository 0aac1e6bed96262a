#include "mocap/sim/rigid_body_simulator_3d.h"

#include <cmath>

#include "mocap/core/math.h"
#include <random>

#include <Eigen/Geometry>
#include <Eigen/SVD>

namespace mocap {
namespace {

constexpr double kTwoPi = 2.0 * kPi;
constexpr int kSinusoidsPerAxis = 3;
constexpr int kSubSteps = 20;


struct Sinusoid {
  double amplitude = 0.0;
  double omega_radps = 0.0;
  double phase_rad = 0.0;
};

class Uniform {
 public:
  explicit Uniform(std::mt19937_64* engine) : engine_(engine) {}
  double operator()(double low, double high) {
    // 53 random bits -> [0, 1): independent of the standard library's distributions.
    const double unit = static_cast<double>((*engine_)() >> 11) * (1.0 / 9007199254740992.0);
    return low + (high - low) * unit;
  }

 private:
  std::mt19937_64* engine_;
};

std::vector<Sinusoid> DrawSinusoids(Uniform* uniform, double total_amplitude, double min_hz,
                                    double max_hz) {
  std::vector<Sinusoid> s(kSinusoidsPerAxis);
  double weight_sum = 0.0;
  std::vector<double> weights(kSinusoidsPerAxis);
  for (double& w : weights) {
    w = (*uniform)(0.3, 1.0);
    weight_sum += w;
  }
  for (int k = 0; k < kSinusoidsPerAxis; ++k) {
    s[k].amplitude = total_amplitude * weights[k] / weight_sum;
    s[k].omega_radps = kTwoPi * (*uniform)(min_hz, max_hz);
    s[k].phase_rad = (*uniform)(0.0, kTwoPi);
  }
  return s;
}

double Value(const std::vector<Sinusoid>& s, double t) {
  double sum = 0.0;
  for (const Sinusoid& k : s) sum += k.amplitude * std::sin(k.omega_radps * t + k.phase_rad);
  return sum;
}
double Rate(const std::vector<Sinusoid>& s, double t) {
  double sum = 0.0;
  for (const Sinusoid& k : s) {
    sum += k.amplitude * k.omega_radps * std::cos(k.omega_radps * t + k.phase_rad);
  }
  return sum;
}

Eigen::Vector3d UnitVector(Uniform* uniform) {
  for (;;) {
    const Eigen::Vector3d v((*uniform)(-1, 1), (*uniform)(-1, 1), (*uniform)(-1, 1));
    const double n = v.norm();
    if (n > 0.1 && n <= 1.0) return v / n;
  }
}

// No three markers nearly collinear and no two closer than 0.3 * radius.
bool LayoutWellConditioned(const std::vector<Eigen::Vector3d>& m, double radius_m) {
  const int n = static_cast<int>(m.size());
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      if ((m[i] - m[j]).norm() < 0.3 * radius_m) return false;
      for (int k = j + 1; k < n; ++k) {
        const double area2 = (m[j] - m[i]).cross(m[k] - m[i]).norm();
        if (area2 < 0.2 * radius_m * radius_m) return false;
      }
    }
  }
  return true;
}

}  // namespace

bool RigidBodySimulator3dOptions::IsValid(std::string* error) const {
  if (num_markers < 3 || num_markers > 8) {
    *error = "simulator 3d: num_markers must be in 3..8, got " + std::to_string(num_markers);
    return false;
  }
  const bool positive = CheckAllPositive(
      {
          {"rate_hz", rate_hz},
          {"duration_s", duration_s},
          {"marker_noise_stddev_m", marker_noise_stddev_m},
          {"layout_radius_m", layout_radius_m},
          {"position_min_frequency_hz", position_min_frequency_hz},
          {"position_max_frequency_hz", position_max_frequency_hz},
          {"angular_min_frequency_hz", angular_min_frequency_hz},
          {"angular_max_frequency_hz", angular_max_frequency_hz},
      },
      "simulator 3d: ", error);
  if (!positive) return false;
  if (!(position_amplitude_m >= 0.0) || !(angular_velocity_amplitude_radps >= 0.0)) {
    *error = "simulator 3d: the motion amplitudes must be >= 0";
    return false;
  }
  for (size_t o = 0; o < occlusions.size(); ++o) {
    const Occlusion3d& occlusion = occlusions[o];
    if (!(occlusion.length_s >= 0.0) || !std::isfinite(occlusion.start_s)) {
      *error = "simulator 3d: occlusion " + std::to_string(o) + " has a negative or invalid time";
      return false;
    }
    for (int m : occlusion.markers) {
      if (m < 0 || m >= num_markers) {
        *error = "simulator 3d: occlusion " + std::to_string(o) + " names marker " +
                 std::to_string(m) + " of a body with " + std::to_string(num_markers);
        return false;
      }
    }
  }
  return true;
}

bool SimulateRigidBody3d(const RigidBodySimulator3dOptions& options, SimulatedBody3d* simulated,
                         std::string* error) {
  if (!options.IsValid(error)) return false;
  std::mt19937_64 engine(options.seed);
  Uniform uniform(&engine);
  std::normal_distribution<double> normal(0.0, options.marker_noise_stddev_m);

  // Layout, centred at its centroid.
  const int m = options.num_markers;
  std::vector<Eigen::Vector3d> layout(m);
  for (int attempt = 0;; ++attempt) {
    for (int i = 0; i < m; ++i) {
      layout[i] = UnitVector(&uniform) * options.layout_radius_m * uniform(0.5, 1.0);
    }
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& p : layout) centroid += p;
    centroid /= m;
    for (auto& p : layout) p -= centroid;
    if (LayoutWellConditioned(layout, options.layout_radius_m) || attempt > 1000) break;
  }
  std::vector<std::string> labels;
  for (int i = 0; i < m; ++i) labels.push_back("Sim3d:M" + std::to_string(i + 1));
  if (!RigidBody::FromLayout(labels, layout, &simulated->body, error)) return false;

  // Motion.
  std::vector<Sinusoid> position[3], angular[3];
  for (int a = 0; a < 3; ++a) {
    position[a] = DrawSinusoids(&uniform, options.position_amplitude_m,
                                options.position_min_frequency_hz, options.position_max_frequency_hz);
  }
  for (int a = 0; a < 3; ++a) {
    angular[a] = DrawSinusoids(&uniform, options.angular_velocity_amplitude_radps,
                               options.angular_min_frequency_hz, options.angular_max_frequency_hz);
  }
  const Eigen::Vector3d centre_m(0.0, 0.0, 1.0);
  auto omega_at = [&](double t) {
    return Eigen::Vector3d(Value(angular[0], t), Value(angular[1], t), Value(angular[2], t));
  };
  Eigen::Quaterniond q = QuaternionExp(Eigen::Vector3d(UnitVector(&uniform) * uniform(0.0, 3.0)));

  const int num_frames = static_cast<int>(std::floor(options.duration_s * options.rate_hz)) + 1;
  const double dt_s = 1.0 / options.rate_hz;
  simulated->recording = Recording(labels, options.rate_hz);
  simulated->truth.clear();
  simulated->truth.reserve(num_frames);
  for (int f = 0; f < num_frames; ++f) {
    const double t = f * dt_s;
    if (f > 0) {
      const double h = dt_s / kSubSteps;
      for (int k = 0; k < kSubSteps; ++k) {
        const double t_mid = (f - 1) * dt_s + (k + 0.5) * h;
        q = (q * QuaternionExp(Eigen::Vector3d(omega_at(t_mid) * h))).normalized();
      }
    }
    SpatialTruthFrame truth;
    truth.time_s = t;
    for (int a = 0; a < 3; ++a) {
      truth.state.position_world_m[a] = centre_m[a] + Value(position[a], t);
      truth.state.velocity_world_mps[a] = Rate(position[a], t);
    }
    truth.state.q_world_body = q;
    truth.state.angular_velocity_body_radps = omega_at(t);
    const int frame = simulated->recording.AddFrame(t);
    const Eigen::Matrix3d R = q.toRotationMatrix();
    for (int i = 0; i < m; ++i) {
      const Eigen::Vector3d world = R * layout[i] + truth.state.position_world_m;
      truth.marker_world_m.push_back(world);
      const Eigen::Vector3d noise(normal(engine), normal(engine), normal(engine));
      bool hidden = false;
      for (const Occlusion3d& occlusion : options.occlusions) {
        if (t >= occlusion.start_s - 1e-9 && t < occlusion.start_s + occlusion.length_s - 1e-9) {
          for (int h : occlusion.markers) hidden = hidden || h == i;
        }
      }
      if (!hidden) simulated->recording.SetPosition(frame, i, world + noise);
    }
    simulated->truth.push_back(std::move(truth));
  }
  return true;
}

}  // namespace mocap
