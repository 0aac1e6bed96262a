#include "mocap/app/truth_csv.h"

#include <cstdio>
#include <ostream>

#include "mocap/io/atomic_file.h"

namespace mocap {

bool WriteTruthCsv(const TruckSimulation& sim, const std::string& path, std::string* error) {
  AtomicFileWriter file(path);
  if (!file.Open(error)) return false;
  std::ostream& out = file.stream();
  out << "time_s,x_m,y_m,yaw_rad";
  for (const std::string& label : sim.body.labels()) out << ',' << label << "_x_m," << label << "_y_m";
  out << '\n';
  char buffer[64];
  for (int f = 0; f < sim.markers.num_frames(); ++f) {
    const PlanarPose& p = sim.T_world_body[f];
    std::snprintf(buffer, sizeof(buffer), "%.4f,%.6f,%.6f,%.6f", sim.markers.time_s(f), p.x_m, p.y_m,
                  p.yaw_rad);
    out << buffer;
    for (const Eigen::Vector3d& m : sim.marker_world_true_m[f]) {
      std::snprintf(buffer, sizeof(buffer), ",%.6f,%.6f", m.x(), m.y());
      out << buffer;
    }
    out << '\n';
  }
  return file.Commit(error);
}

}  // namespace mocap
