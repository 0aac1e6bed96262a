// The estimate CSV of DESIGN.md, one row per tick:
//   time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz,
//   cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,cov_yawyaw,
//   then per marker <label>_x_m,<label>_y_m,<label>_z_m,<label>_source.
// qw..qz: q_world_body (planar bodies: the rotation about z by yaw_rad).
// Covariance entries: the planar pose covariance over (x_m, y_m, yaw_rad), in
// m^2, m*rad and rad^2 (empty when the estimate has none); spatial bodies fill
// only cov_xx, cov_xy, cov_yy (their rotation covariance is not in these columns).
//
// Several bodies in one file: the marker columns of every body, body after body
// in the order given to Open; each row is one body's estimate (its name in
// `body`) and leaves the four cells of every other body's markers empty
// (x, y, z and source). A row's own markers always have a source.
#pragma once

#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "mocap/core/estimate.h"
#include "mocap/io/atomic_file.h"

namespace mocap {

// The header columns for the given marker labels.
std::vector<std::string> EstimateCsvColumns(const std::vector<std::string>& labels);

// Streams rows to a file (temporary file, committed by Close: the file appears
// whole or not at all) or to stdout for path "-".
// One body of an estimate CSV: its name (the `body` column) and marker labels.
struct EstimateCsvBody {
  std::string name;
  std::vector<std::string> labels;
};

class EstimateCsvWriter {
 public:
  EstimateCsvWriter() = default;
  ~EstimateCsvWriter();
  // Writes the header. body: the body name column; mode: "ekf", "window".
  bool Open(const std::string& path, const std::string& body, const std::string& mode,
            const std::vector<std::string>& labels, std::string* error);
  // Several bodies (at least one; names unique, labels unique across bodies).
  bool Open(const std::string& path, const std::vector<EstimateCsvBody>& bodies,
            const std::string& mode, std::string* error);
  // A row of body 0.
  bool Write(const Estimate& estimate, std::string* error);
  // A row of body `body` (index into the bodies given to Open).
  bool Write(int body, const Estimate& estimate, std::string* error);
  // Flushes and commits the file.
  bool Close(std::string* error);

 private:
  std::string path_;
  std::string mode_;
  std::vector<EstimateCsvBody> bodies_;
  std::vector<int> first_marker_;  // per body: its first marker column group
  int num_markers_ = 0;            // over all bodies
  std::unique_ptr<AtomicFileWriter> file_;
  std::ostream* out_ = nullptr;
};

// One parsed row of an estimate CSV (for tests and evaluation).
struct EstimateCsvRow {
  double time_s = 0.0;
  std::string body, mode, status;
  double x_m = 0.0, y_m = 0.0, z_m = 0.0, yaw_rad = 0.0, solve_us = 0.0;
  double qw = 1.0, qx = 0.0, qy = 0.0, qz = 0.0;
  std::vector<double> covariance;  // 6 upper-triangle entries, or empty
  // One per marker column of the file; "" (and NaN) for the markers of other
  // bodies in a file of several bodies.
  std::vector<Eigen::Vector3d> marker_world_m;
  std::vector<std::string> marker_source;
};
// False with *error naming the file, line and column on malformed input.
bool ReadEstimateCsv(const std::string& path, std::vector<std::string>* labels,
                     std::vector<EstimateCsvRow>* rows, std::string* error);

}  // namespace mocap
