#include "mocap/io/estimate_csv.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include <glog/logging.h>

namespace mocap {
namespace {

const char* const kPoseColumns[] = {"time_s",  "body",     "mode", "status", "x_m",
                                    "y_m",     "z_m",      "yaw_rad", "solve_us", "qw",
                                    "qx",      "qy",       "qz"};
const char* const kCovarianceColumns[] = {"cov_xx", "cov_xy",   "cov_xyaw",
                                          "cov_yy", "cov_yyaw", "cov_yawyaw"};
constexpr int kNumPoseColumns = 13;
constexpr int kNumCovarianceColumns = 6;

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

}  // namespace

std::vector<std::string> EstimateCsvColumns(const std::vector<std::string>& labels) {
  std::vector<std::string> columns(std::begin(kPoseColumns), std::end(kPoseColumns));
  columns.insert(columns.end(), std::begin(kCovarianceColumns), std::end(kCovarianceColumns));
  for (const std::string& label : labels) {
    for (const char* suffix : {"_x_m", "_y_m", "_z_m", "_source"}) columns.push_back(label + suffix);
  }
  return columns;
}

EstimateCsvWriter::~EstimateCsvWriter() = default;

bool EstimateCsvWriter::Open(const std::string& path, const std::string& body, const std::string& mode,
                             const std::vector<std::string>& labels, std::string* error) {
  return Open(path, {EstimateCsvBody{body, labels}}, mode, error);
}

bool EstimateCsvWriter::Open(const std::string& path, const std::vector<EstimateCsvBody>& bodies,
                             const std::string& mode, std::string* error) {
  CHECK(error != nullptr);
  CHECK(!bodies.empty()) << "EstimateCsvWriter::Open without a body";
  path_ = path;
  mode_ = mode;
  bodies_ = bodies;
  first_marker_.clear();
  num_markers_ = 0;
  std::vector<std::string> labels;
  std::set<std::string> names, unique_labels;
  for (const EstimateCsvBody& body : bodies) {
    if (!names.insert(body.name).second) {
      *error = "estimate CSV '" + path + "': body '" + body.name + "' is given twice";
      return false;
    }
    for (const std::string& label : body.labels) {
      if (!unique_labels.insert(label).second) {
        *error = "estimate CSV '" + path + "': marker '" + label + "' is in two bodies";
        return false;
      }
    }
    first_marker_.push_back(num_markers_);
    num_markers_ += static_cast<int>(body.labels.size());
    labels.insert(labels.end(), body.labels.begin(), body.labels.end());
  }
  if (path == "-") {
    out_ = &std::cout;
  } else {
    file_ = std::make_unique<AtomicFileWriter>(path);
    if (!file_->Open(error)) return false;
    out_ = &file_->stream();
  }
  const std::vector<std::string> columns = EstimateCsvColumns(labels);
  for (size_t i = 0; i < columns.size(); ++i) *out_ << (i ? "," : "") << columns[i];
  *out_ << '\n';
  return true;
}

bool EstimateCsvWriter::Write(const Estimate& e, std::string* error) { return Write(0, e, error); }

bool EstimateCsvWriter::Write(int body, const Estimate& e, std::string* error) {
  CHECK(out_ != nullptr) << "EstimateCsvWriter::Write before Open";
  CHECK(body >= 0 && body < static_cast<int>(bodies_.size())) << "no body " << body;
  const int body_markers = static_cast<int>(bodies_[body].labels.size());
  if (static_cast<int>(e.marker_world_m.size()) != body_markers ||
      static_cast<int>(e.marker_source.size()) != body_markers) {
    *error = "estimate CSV '" + path_ + "': estimate of body '" + bodies_[body].name + "' at t=" +
             std::to_string(e.time_s) + " has " + std::to_string(e.marker_world_m.size()) +
             " markers, the header " + std::to_string(body_markers);
    return false;
  }
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer), "%.6f,%s,%s,%s,%.6f,%.6f,%.6f,%.6f,%.1f", e.time_s,
                bodies_[body].name.c_str(), mode_.c_str(), ToString(e.status), e.position_world_m.x(),
                e.position_world_m.y(), e.position_world_m.z(), e.yaw_rad, e.solve_us);
  *out_ << buffer;
  const Eigen::Quaterniond& q = e.q_world_body;
  std::snprintf(buffer, sizeof(buffer), ",%.9f,%.9f,%.9f,%.9f", q.w(), q.x(), q.y(), q.z());
  *out_ << buffer;
  const Eigen::MatrixXd& C = e.pose_covariance;
  if (e.covariance_valid && C.rows() == 3 && C.cols() == 3) {
    std::snprintf(buffer, sizeof(buffer), ",%.6e,%.6e,%.6e,%.6e,%.6e,%.6e", C(0, 0), C(0, 1), C(0, 2),
                  C(1, 1), C(1, 2), C(2, 2));
    *out_ << buffer;
  } else if (e.covariance_valid && C.rows() == 6 && C.cols() == 6) {
    // Spatial: position block only; the rotation covariance is in the body
    // frame (3 angles), which these planar columns cannot carry.
    std::snprintf(buffer, sizeof(buffer), ",%.6e,%.6e,,%.6e,,", C(0, 0), C(0, 1), C(1, 1));
    *out_ << buffer;
  } else {
    *out_ << ",,,,,,";
  }
  const int first = first_marker_[body];
  for (int i = 0; i < num_markers_; ++i) {
    if (i < first || i >= first + body_markers) {
      *out_ << ",,,,";  // a marker of another body
      continue;
    }
    const Eigen::Vector3d& m = e.marker_world_m[i - first];
    const char* source = ToString(e.marker_source[i - first]);
    if (m.allFinite()) {
      std::snprintf(buffer, sizeof(buffer), ",%.6f,%.6f,%.6f,%s", m.x(), m.y(), m.z(), source);
    } else {
      std::snprintf(buffer, sizeof(buffer), ",,,,%s", source);
    }
    *out_ << buffer;
  }
  *out_ << '\n';
  if (!*out_) {
    *error = "estimate CSV '" + path_ + "': write failed";
    return false;
  }
  return true;
}

bool EstimateCsvWriter::Close(std::string* error) {
  if (out_ == nullptr) return true;
  out_->flush();
  out_ = nullptr;
  if (file_) {
    const bool ok = file_->Commit(error);
    file_.reset();
    return ok;
  }
  if (!std::cout) {
    *error = "estimate CSV: write to stdout failed";
    return false;
  }
  return true;
}

bool ReadEstimateCsv(const std::string& path, std::vector<std::string>* labels,
                     std::vector<EstimateCsvRow>* rows, std::string* error) {
  CHECK(labels != nullptr && rows != nullptr && error != nullptr);
  labels->clear();
  rows->clear();
  std::ifstream in(path);
  if (!in) {
    *error = "cannot open estimate CSV '" + path + "'";
    return false;
  }
  std::string line;
  if (!std::getline(in, line)) {
    *error = path + ":1: empty file, expected the header";
    return false;
  }
  const std::vector<std::string> header = SplitCsvLine(line);
  const int fixed = kNumPoseColumns + kNumCovarianceColumns;
  if (static_cast<int>(header.size()) < fixed || (header.size() - fixed) % 4 != 0) {
    *error = path + ":1: header has " + std::to_string(header.size()) +
             " columns; expected 19 plus 4 per marker";
    return false;
  }
  for (int i = 0; i < fixed; ++i) {
    const char* expected = i < kNumPoseColumns ? kPoseColumns[i] : kCovarianceColumns[i - kNumPoseColumns];
    if (header[i] != expected) {
      *error = path + ":1: column " + std::to_string(i + 1) + " is '" + header[i] + "', expected '" +
               expected + "'";
      return false;
    }
  }
  for (size_t i = fixed; i < header.size(); i += 4) {
    const std::string& x = header[i];
    if (x.size() < 5 || x.compare(x.size() - 4, 4, "_x_m") != 0) {
      *error = path + ":1: column " + std::to_string(i + 1) + " '" + x + "' is not <label>_x_m";
      return false;
    }
    labels->push_back(x.substr(0, x.size() - 4));
  }
  const int num_markers = static_cast<int>(labels->size());
  int line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty()) continue;
    const std::vector<std::string> cells = SplitCsvLine(line);
    if (cells.size() != header.size()) {
      *error = path + ":" + std::to_string(line_number) + ": " + std::to_string(cells.size()) +
               " cells, the header has " + std::to_string(header.size());
      return false;
    }
    auto number = [&](int column, double* value) {
      const std::string& cell = cells[column];
      if (cell.empty()) {
        *value = std::nan("");
        return true;
      }
      char* end = nullptr;
      *value = std::strtod(cell.c_str(), &end);
      if (*end != '\0') {
        *error = path + ":" + std::to_string(line_number) + ": column " + std::to_string(column + 1) +
                 " ('" + header[column] + "') is not a number: '" + cell + "'";
        return false;
      }
      return true;
    };
    EstimateCsvRow row;
    row.body = cells[1];
    row.mode = cells[2];
    row.status = cells[3];
    if (!number(0, &row.time_s) || !number(4, &row.x_m) || !number(5, &row.y_m) || !number(6, &row.z_m) ||
        !number(7, &row.yaw_rad) || !number(8, &row.solve_us) || !number(9, &row.qw) ||
        !number(10, &row.qx) || !number(11, &row.qy) || !number(12, &row.qz)) {
      return false;
    }
    if (!cells[kNumPoseColumns].empty() && !cells[kNumPoseColumns + 2].empty()) {
      row.covariance.resize(kNumCovarianceColumns);
      for (int c = 0; c < kNumCovarianceColumns; ++c) {
        if (!number(kNumPoseColumns + c, &row.covariance[c])) return false;
      }
    }
    for (int m = 0; m < num_markers; ++m) {
      const int base = fixed + 4 * m;
      Eigen::Vector3d p;
      if (!number(base, &p.x()) || !number(base + 1, &p.y()) || !number(base + 2, &p.z())) return false;
      const std::string& source = cells[base + 3];
      // Empty: a marker of another body (files of several bodies), no position.
      const bool other_body = source.empty() && p.array().isNaN().all();
      if (source != "measured" && source != "predicted" && !other_body) {
        *error = path + ":" + std::to_string(line_number) + ": column " + std::to_string(base + 4) +
                 " ('" + header[base + 3] + "') is '" + source + "', expected measured or predicted" +
                 (source.empty() ? " (empty only for another body's marker, with empty x, y, z)" : "");
        return false;
      }
      row.marker_world_m.push_back(p);
      row.marker_source.push_back(source);
    }
    rows->push_back(std::move(row));
  }
  return true;
}

}  // namespace mocap
