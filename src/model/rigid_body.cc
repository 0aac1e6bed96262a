// RigidBody: marker layouts from a layout, from distances, or calibrated from
// a recording (MDS start, generalized Procrustes refinement), and the planar
// pose fit. Every rigid fit here is FitRigidTransform<2 or 3> (rigid_fit.h).
#include "mocap/model/rigid_body.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <utility>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/core/math.h"
#include "mocap/model/rigid_fit.h"

namespace mocap {
namespace {

double Median(std::vector<double> values) {
  CHECK(!values.empty());
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  double median = values[mid];
  if (values.size() % 2 == 0) {
    median = 0.5 * (median + *std::max_element(values.begin(), values.begin() + mid));
  }
  return median;
}

// Classical MDS: n x dims coordinates (centred) from a distance matrix.
Eigen::MatrixXd ClassicalMds(const Eigen::MatrixXd& distance_m, int dims) {
  const int n = static_cast<int>(distance_m.rows());
  const Eigen::MatrixXd D2 = distance_m.array().square().matrix();
  const Eigen::MatrixXd J =
      Eigen::MatrixXd::Identity(n, n) - Eigen::MatrixXd::Constant(n, n, 1.0 / n);
  const Eigen::MatrixXd B = -0.5 * J * D2 * J;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(B);
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(n, dims);
  for (int d = 0; d < dims && d < n; ++d) {
    const int col = n - 1 - d;  // eigenvalues ascending
    const double lambda = std::max(0.0, eig.eigenvalues()(col));
    X.col(d) = eig.eigenvectors().col(col) * std::sqrt(lambda);
  }
  return X;
}

// A rigid fit of point rows: to_i ~ R * from_i + t (dims x dims, dims).
struct RowFit {
  Eigen::MatrixXd R;
  Eigen::VectorXd t;
  double rms_residual_m = 0.0;
};

template <int kDim>
bool FitRowsInDim(const Eigen::MatrixXd& from, const Eigen::MatrixXd& to, RowFit* row_fit) {
  using Vector = typename RigidFit<kDim>::Vector;
  std::vector<Vector> from_points(from.rows()), to_points(to.rows());
  for (Eigen::Index r = 0; r < from.rows(); ++r) from_points[r] = from.row(r).transpose();
  for (Eigen::Index r = 0; r < to.rows(); ++r) to_points[r] = to.row(r).transpose();
  RigidFit<kDim> fit;
  if (!FitRigidTransform<kDim>(from_points, to_points, {}, &fit)) return false;
  row_fit->R = fit.R_to_from;
  row_fit->t = fit.t_to_from_m;
  row_fit->rms_residual_m = fit.rms_residual_m;
  return true;
}

// The rigid fit (FitRigidTransform<dims>) of the point rows `from` onto `to`
// (n x dims each, dims 2 or 3, the calibration's layout form). Returns false
// when the fit refuses the points (fewer than dims of them, or `from` coincident).
bool FitRows(const Eigen::MatrixXd& from, const Eigen::MatrixXd& to, RowFit* row_fit) {
  CHECK_EQ(from.cols(), to.cols());
  CHECK(from.cols() == 2 || from.cols() == 3) << from.cols() << " dimensions";
  return from.cols() == 2 ? FitRowsInDim<2>(from, to, row_fit) : FitRowsInDim<3>(from, to, row_fit);
}

// The points of one frame (rows, world) in the body frame, by the rigid fit onto
// the same markers of the layout (rows of model_body). False for a frame that
// the fit refuses (its markers in one place; counted in *coincident) or whose
// fit RMS exceeds outlier_residual_m.
bool FrameInBody(const Eigen::MatrixXd& points_world_m, const Eigen::MatrixXd& model_body_m,
                 double outlier_residual_m, Eigen::MatrixXd* points_body_m, int* coincident) {
  RowFit T_body_world;
  if (!FitRows(points_world_m, model_body_m, &T_body_world)) {
    ++*coincident;
    return false;
  }
  if (T_body_world.rms_residual_m > outlier_residual_m) return false;
  *points_body_m =
      (points_world_m * T_body_world.R.transpose()).rowwise() + T_body_world.t.transpose();
  return true;
}

// RMS residual of the rigid fit of `from` onto `to`; infinite when no fit exists.
double AlignedRms(const Eigen::MatrixXd& from, const Eigen::MatrixXd& to) {
  RowFit fit;
  return FitRows(from, to, &fit) ? fit.rms_residual_m : std::numeric_limits<double>::infinity();
}

// The tail of a calibration error when `coincident` frames were refused by the rigid fit.
std::string CoincidentNote(int coincident) {
  if (coincident == 0) return "";
  std::ostringstream out;
  out << "; " << coincident << " frames have their seen markers in one place (within "
      << 1e6 * kMinRigidFitSpreadRmsM << " um RMS of their centroid): no pose";
  return out.str();
}

std::string Describe(const std::vector<std::string>& labels) {
  std::ostringstream out;
  out << labels.size() << " markers";
  return out.str();
}

// The markers seen in frame f, in label order.
std::vector<int> SeenMarkers(const Recording& recording, int f) {
  std::vector<int> seen;
  for (int m = 0; m < recording.num_markers(); ++m) {
    if (recording.IsSeen(f, m)) seen.push_back(m);
  }
  return seen;
}

// Rows `markers` of `points`.
Eigen::MatrixXd Rows(const Eigen::MatrixXd& points, const std::vector<int>& markers) {
  Eigen::MatrixXd rows(markers.size(), points.cols());
  for (size_t k = 0; k < markers.size(); ++k) rows.row(k) = points.row(markers[k]);
  return rows;
}

// The seen markers of frame f (rows, in `seen` order), first `dims` coordinates.
Eigen::MatrixXd SeenPoints(const Recording& recording, int f, const std::vector<int>& seen, int dims) {
  Eigen::MatrixXd points(seen.size(), dims);
  for (size_t k = 0; k < seen.size(); ++k) {
    points.row(k) = recording.Position(f, seen[k]).head(dims).transpose();
  }
  return points;
}

std::vector<int> Union(const std::vector<int>& a, const std::vector<int>& b) {
  std::vector<int> u;
  std::set_union(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(u));
  return u;
}

int SharedCount(const std::vector<int>& a, const std::vector<int>& b) {
  std::vector<int> shared;
  std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(shared));
  return static_cast<int>(shared.size());
}

// Partial path of RigidBody::Calibrate (see the header): the layout (n x dims,
// centred) from the frames `usable` (each with >= dims markers seen). False
// with *error naming the markers when the frames do not fix the layout.
bool CalibrateFromPartialFrames(const Recording& recording, const RigidBodyCalibrationOptions& options,
                                const std::vector<int>& usable, Eigen::MatrixXd* layout_out,
                                std::string* error) {
  const int n = recording.num_markers();
  const int dims = options.planar ? 2 : 3;
  const std::vector<std::string>& labels = recording.labels();
  std::vector<std::vector<int>> seen(usable.size());
  std::vector<int> seen_count(n, 0);
  for (size_t k = 0; k < usable.size(); ++k) {
    seen[k] = SeenMarkers(recording, usable[k]);
    for (int m : seen[k]) ++seen_count[m];
  }
  for (int m = 0; m < n; ++m) {
    if (seen_count[m] == 0) {
      *error = "rigid body calibration: marker '" + labels[m] + "' is never seen in a frame with at least " +
               std::to_string(dims) + " markers seen; its place in the layout is unknown";
      return false;
    }
  }
  // Which markers the frames fix relative to each other: groups of markers seen
  // together, merged when they share >= dims markers (enough to carry the pose
  // from one to the other, mirror image included).
  std::vector<std::vector<int>> groups;
  for (const std::vector<int>& s : seen) {
    if (std::find(groups.begin(), groups.end(), s) == groups.end()) groups.push_back(s);
  }
  for (bool merged = true; merged;) {
    merged = false;
    for (size_t a = 0; a < groups.size() && !merged; ++a) {
      for (size_t b = a + 1; b < groups.size() && !merged; ++b) {
        if (SharedCount(groups[a], groups[b]) < dims) continue;
        groups[a] = Union(groups[a], groups[b]);
        groups.erase(groups.begin() + static_cast<std::ptrdiff_t>(b));
        merged = true;
      }
    }
  }
  std::stable_sort(groups.begin(), groups.end(),
            [](const std::vector<int>& a, const std::vector<int>& b) { return a.size() > b.size(); });
  // Pairs seen together, and their median distance.
  Eigen::MatrixXd distance = Eigen::MatrixXd::Zero(n, n);
  Eigen::MatrixXi together = Eigen::MatrixXi::Zero(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < i; ++j) {
      std::vector<double> d;
      for (size_t k = 0; k < usable.size(); ++k) {
        if (!std::binary_search(seen[k].begin(), seen[k].end(), i) ||
            !std::binary_search(seen[k].begin(), seen[k].end(), j)) {
          continue;
        }
        d.push_back((recording.Position(usable[k], i).head(dims) -
                     recording.Position(usable[k], j).head(dims)).norm());
      }
      together(i, j) = together(j, i) = static_cast<int>(d.size());
      if (!d.empty()) distance(i, j) = distance(j, i) = Median(std::move(d));
    }
  }
  if (static_cast<int>(groups.front().size()) < n) {
    const std::vector<int>& fixed = groups.front();
    int outside = -1, inside = -1;
    for (int m = 0; m < n && outside < 0; ++m) {
      if (!std::binary_search(fixed.begin(), fixed.end(), m)) outside = m;
    }
    for (int m : fixed) {  // prefer a pair never seen together for the message
      if (inside < 0 && together(m, outside) == 0) inside = m;
    }
    std::ostringstream out;
    out << "rigid body calibration: too few frames have every marker seen and the partially seen "
           "frames do not fix the layout: ";
    if (inside >= 0) {
      out << "markers '" << labels[std::min(inside, outside)] << "' and '"
          << labels[std::max(inside, outside)]
          << "' are never seen together, and no chain of frames sharing " << dims
          << " or more markers links them";
    } else {
      out << "marker '" << labels[outside] << "' is never seen together with " << dims
          << " or more of the markers around '" << labels[fixed.front()]
          << "' in one frame, so its side (the layout's mirror image) is not fixed";
    }
    *error = out.str();
    return false;
  }
  bool all_pairs = true;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < i; ++j) all_pairs = all_pairs && together(i, j) > 0;
  }
  // Start: MDS on the median distances (mirror chosen by the frames that see
  // more than dims markers), or, when some pair is never seen together, the
  // layout built by chaining frames: place the markers of one frame, then
  // bring each frame that shares >= dims placed markers into the body frame by
  // the rigid fit of those and place its new markers.
  Eigen::MatrixXd layout = Eigen::MatrixXd::Zero(n, dims);
  if (all_pairs) {
    layout = ClassicalMds(distance, dims);
    Eigen::MatrixXd mirrored = layout;
    mirrored.col(dims - 1) *= -1.0;
    std::vector<double> plain_rms, mirrored_rms;
    for (size_t k = 0; k < usable.size(); ++k) {
      if (static_cast<int>(seen[k].size()) <= dims) continue;
      const Eigen::MatrixXd points = SeenPoints(recording, usable[k], seen[k], dims);
      plain_rms.push_back(AlignedRms(Rows(layout, seen[k]), points));
      mirrored_rms.push_back(AlignedRms(Rows(mirrored, seen[k]), points));
    }
    if (!plain_rms.empty() && Median(mirrored_rms) < Median(plain_rms)) layout = mirrored;
  } else {
    std::vector<bool> placed(n, false);
    size_t first = 0;
    for (size_t k = 1; k < usable.size(); ++k) {
      if (seen[k].size() > seen[first].size()) first = k;
    }
    const Eigen::MatrixXd first_points = SeenPoints(recording, usable[first], seen[first], dims);
    for (size_t r = 0; r < seen[first].size(); ++r) {
      layout.row(seen[first][r]) = first_points.row(r);
      placed[seen[first][r]] = true;
    }
    for (bool grew = true; grew;) {
      grew = false;
      for (size_t k = 0; k < usable.size(); ++k) {
        std::vector<int> known, unknown;
        for (int m : seen[k]) (placed[m] ? known : unknown).push_back(m);
        if (unknown.empty() || static_cast<int>(known.size()) < dims) continue;
        RowFit T_body_world;
        if (!FitRows(SeenPoints(recording, usable[k], known, dims), Rows(layout, known),
                     &T_body_world)) {
          continue;  // the known markers coincide in this frame: it places nothing
        }
        const Eigen::MatrixXd points = SeenPoints(recording, usable[k], unknown, dims);
        for (size_t r = 0; r < unknown.size(); ++r) {
          layout.row(unknown[r]) =
              (T_body_world.R * points.row(r).transpose() + T_body_world.t).transpose();
          placed[unknown[r]] = true;
        }
        grew = true;
      }
    }
    // The groups above can link two sets through markers that no single frame
    // shares with the placed ones; the chained start does not cover that case.
    for (int m = 0; m < n; ++m) {
      if (placed[m]) continue;
      *error = "rigid body calibration: marker '" + labels[m] +
               "' is linked to the others only through groups of frames, never by one frame that "
               "sees it with " + std::to_string(dims) +
               " already placed markers; a start layout cannot be built (some pairs are never "
               "seen together)";
      return false;
    }
  }
  layout = layout.rowwise() - layout.colwise().mean();
  // Alternating refinement: the pose of each frame from its seen markers, then
  // each marker as the mean of R^T (p - t) over the frames that see it, without
  // the frames whose fit residual exceeds outlier_residual_m.
  for (int iteration = 0; iteration < options.partial_refinement_iterations; ++iteration) {
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(n, dims);
    Eigen::VectorXi count = Eigen::VectorXi::Zero(n);
    int kept = 0, coincident = 0;
    for (size_t k = 0; k < usable.size(); ++k) {
      const Eigen::MatrixXd points = SeenPoints(recording, usable[k], seen[k], dims);
      const Eigen::MatrixXd model = Rows(layout, seen[k]);
      Eigen::MatrixXd in_body;
      if (!FrameInBody(points, model, options.outlier_residual_m, &in_body, &coincident)) continue;
      for (size_t r = 0; r < seen[k].size(); ++r) {
        sum.row(seen[k][r]) += in_body.row(r);
        ++count(seen[k][r]);
      }
      ++kept;
    }
    if (kept < options.min_partial_frames) {
      *error = "rigid body calibration: only " + std::to_string(kept) +
               " partially seen frames fit the layout within " +
               std::to_string(options.outlier_residual_m) + " m, need " +
               std::to_string(options.min_partial_frames) + " (the markers are not rigid?)" +
               CoincidentNote(coincident);
      return false;
    }
    for (int m = 0; m < n; ++m) {
      if (count(m) == 0) {
        *error = "rigid body calibration: no frame that sees marker '" + labels[m] + "' fits the layout within " +
                 std::to_string(options.outlier_residual_m) + " m";
        return false;
      }
    }
    Eigen::MatrixXd next = sum.array().colwise() / count.cast<double>().array();
    next = next.rowwise() - next.colwise().mean();
    const double moved_m = (next - layout).rowwise().norm().maxCoeff();
    layout = next;
    if (moved_m < options.partial_tolerance_m) break;
  }
  *layout_out = layout;
  return true;
}

}  // namespace

bool RigidBody::FromLayout(std::vector<std::string> labels, std::vector<Eigen::Vector3d> marker_body_m,
                           RigidBody* body, std::string* error) {
  CHECK(body != nullptr && error != nullptr);
  if (labels.size() != marker_body_m.size()) {
    *error = "rigid body layout: " + std::to_string(labels.size()) + " labels but " +
             std::to_string(marker_body_m.size()) + " marker positions";
    return false;
  }
  if (labels.size() < 2) {
    *error = "rigid body layout: needs at least 2 markers, got " + Describe(labels);
    return false;
  }
  for (size_t i = 0; i < marker_body_m.size(); ++i) {
    if (!marker_body_m[i].allFinite()) {
      *error = "rigid body layout: marker '" + labels[i] + "' has a non-finite position";
      return false;
    }
    for (size_t j = 0; j < i; ++j) {
      if (labels[i] == labels[j]) {
        *error = "rigid body layout: label '" + labels[i] + "' appears twice";
        return false;
      }
    }
  }
  body->labels_ = std::move(labels);
  body->marker_body_m_ = std::move(marker_body_m);
  return true;
}

bool RigidBody::FromDistances(std::vector<std::string> labels, const Eigen::MatrixXd& distance_m,
                              RigidBody* body, std::string* error) {
  CHECK(body != nullptr && error != nullptr);
  const int n = static_cast<int>(labels.size());
  if (distance_m.rows() != n || distance_m.cols() != n) {
    *error = "rigid body distances: expected a " + std::to_string(n) + " x " + std::to_string(n) +
             " matrix for " + Describe(labels) + ", got " + std::to_string(distance_m.rows()) +
             " x " + std::to_string(distance_m.cols());
    return false;
  }
  if (n < 2) {
    *error = "rigid body distances: needs at least 2 markers";
    return false;
  }
  constexpr double kSymmetryToleranceM = 1e-9;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const double d = distance_m(i, j);
      if (!std::isfinite(d) || d < 0.0 || (i == j && d != 0.0) ||
          std::abs(d - distance_m(j, i)) > kSymmetryToleranceM || (i != j && d == 0.0)) {
        *error = "rigid body distances: entry (" + std::to_string(i) + ", " + std::to_string(j) +
                 ") = " + std::to_string(d) +
                 " is invalid (need finite, symmetric, zero diagonal, positive off-diagonal)";
        return false;
      }
    }
  }
  Eigen::MatrixXd X = ClassicalMds(distance_m, 2);
  // Check that the distances are those of a planar layout.
  constexpr double kEmbedToleranceM = 1e-3;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < i; ++j) {
      const double d = (X.row(i) - X.row(j)).norm();
      if (std::abs(d - distance_m(i, j)) > kEmbedToleranceM + 1e-3 * distance_m(i, j)) {
        std::ostringstream out;
        out << "rigid body distances: no planar layout has them (markers '" << labels[i] << "' and '"
            << labels[j] << "': given " << distance_m(i, j) << " m, best planar " << d
            << " m; check the triangle inequality)";
        *error = out.str();
        return false;
      }
    }
  }
  // Marker 0 -> marker 1 along +x, marker 2 on the +y side.
  const Eigen::Vector2d d01 = (X.row(1) - X.row(0)).transpose();
  const Eigen::Matrix2d R = Rotation2d(-std::atan2(d01.y(), d01.x()));
  X = X * R.transpose();
  if (n >= 3) {
    const Eigen::Vector2d a = (X.row(1) - X.row(0)).transpose();
    const Eigen::Vector2d b = (X.row(2) - X.row(0)).transpose();
    if (a.x() * b.y() - a.y() * b.x() < 0) X.col(1) *= -1.0;
  }
  std::vector<Eigen::Vector3d> layout(n);
  for (int i = 0; i < n; ++i) layout[i] = Eigen::Vector3d(X(i, 0), X(i, 1), 0.0);
  RigidBody made;
  if (!FromLayout(std::move(labels), std::move(layout), &made, error)) return false;
  *body = made.WithOriginAtCentroid();
  return true;
}

namespace {

// The tail of both calibration paths: the layout (n x dims) as a RigidBody,
// planar heights as the median z over height_frames, and (planar) +x turned to
// the direction of travel seen over heading_frames.
bool FinishCalibration(const Recording& recording, const RigidBodyCalibrationOptions& options,
                       const Eigen::MatrixXd& layout, const std::vector<int>& height_frames,
                       const std::vector<int>& heading_frames, RigidBody* body, std::string* error) {
  const int n = recording.num_markers();
  const int dims = options.planar ? 2 : 3;
  std::vector<Eigen::Vector3d> marker_body(n, Eigen::Vector3d::Zero());
  for (int m = 0; m < n; ++m) {
    marker_body[m].head(dims) = layout.row(m).transpose();
    if (options.planar) {
      std::vector<double> z;
      for (int f : height_frames) {
        if (recording.IsSeen(f, m)) z.push_back(recording.Position(f, m).z());
      }
      marker_body[m].z() = Median(std::move(z));
    }
  }
  RigidBody made;
  if (!RigidBody::FromLayout(recording.labels(), std::move(marker_body), &made, error)) return false;
  if (options.planar && options.align_x_with_motion) {
    // Direction of travel of the body point in the body frame, from displacements
    // of at least min_travel_for_heading_m between the calibration frames.
    double sum_cos = 0.0, sum_sin = 0.0;
    int samples = 0;
    bool have_anchor = false;
    PlanarPose anchor;
    std::string fit_error;
    for (int f : heading_frames) {
      PlanarPose pose;
      const Frame frame = recording.FrameAt(f);
      if (!FitPlanarPose(made, frame, &pose, &fit_error)) continue;
      if (PlanarFitRmsM(made, frame, pose) > options.outlier_residual_m) continue;  // mislabelled
      if (!have_anchor) {
        anchor = pose;
        have_anchor = true;
        continue;
      }
      const double dx = pose.x_m - anchor.x_m, dy = pose.y_m - anchor.y_m;
      if (std::hypot(dx, dy) < options.min_travel_for_heading_m) continue;
      const double mid_yaw = anchor.yaw_rad + 0.5 * std::remainder(pose.yaw_rad - anchor.yaw_rad,
                                                                   2.0 * kPi);
      const double angle_body = std::atan2(dy, dx) - mid_yaw;
      sum_cos += std::cos(angle_body);
      sum_sin += std::sin(angle_body);
      ++samples;
      anchor = pose;
    }
    constexpr double kMinConsistency = 0.5;  // length of the mean unit vector
    if (samples >= 2 && std::hypot(sum_cos, sum_sin) > kMinConsistency * samples) {
      made = made.RotatedAboutZ(-std::atan2(sum_sin, sum_cos));
    }
  }
  *body = made;
  return true;
}

}  // namespace

bool RigidBody::Calibrate(const Recording& recording, const RigidBodyCalibrationOptions& options,
                          RigidBody* body, std::string* error) {
  CHECK(body != nullptr && error != nullptr);
  const int n = recording.num_markers();
  if (n < 2) {
    *error = "rigid body calibration: needs at least 2 markers, the recording has " +
             std::to_string(n);
    return false;
  }
  const int dims = options.planar ? 2 : 3;
  if (n < RigidFit3d::kMinPoints && !options.planar) {
    *error = "rigid body calibration: a 3D layout needs at least " +
             std::to_string(RigidFit3d::kMinPoints) + " markers, the recording has " + std::to_string(n);
    return false;
  }
  std::vector<int> complete;
  for (int f = 0; f < recording.num_frames(); ++f) {
    bool all = true;
    for (int m = 0; m < n && all; ++m) all = recording.IsSeen(f, m);
    if (all) complete.push_back(f);
  }
  const bool partial = static_cast<int>(complete.size()) < options.min_complete_frames;
  // The frames the layout is computed from: the complete ones, or on the
  // partial path those with at least dims markers seen.
  std::vector<int> candidates = complete;
  if (partial) {
    const std::string complete_text = "only " + std::to_string(complete.size()) + " of " +
                                      std::to_string(recording.num_frames()) +
                                      " frames have every marker seen; need at least " +
                                      std::to_string(options.min_complete_frames);
    if (!options.allow_partial_frames) {
      *error = "rigid body calibration: " + complete_text;
      return false;
    }
    candidates.clear();
    for (int f = 0; f < recording.num_frames(); ++f) {
      if (static_cast<int>(SeenMarkers(recording, f).size()) >= dims) candidates.push_back(f);
    }
    if (static_cast<int>(candidates.size()) < options.min_partial_frames) {
      *error = "rigid body calibration: " + complete_text + ", and only " +
               std::to_string(candidates.size()) + " frames have at least " + std::to_string(dims) +
               " markers seen; need at least " + std::to_string(options.min_partial_frames) +
               " for a calibration from partially seen frames";
      return false;
    }
  }
  std::vector<int> used = candidates;
  if (options.max_complete_frames > 0 &&
      static_cast<int>(used.size()) > options.max_complete_frames) {
    used.clear();
    const double step = static_cast<double>(candidates.size()) / options.max_complete_frames;
    for (int i = 0; i < options.max_complete_frames; ++i) {
      used.push_back(candidates[static_cast<size_t>(i * step)]);
    }
  }
  if (partial) {
    Eigen::MatrixXd layout;
    if (!CalibrateFromPartialFrames(recording, options, used, &layout, error)) return false;
    return FinishCalibration(recording, options, layout, used, used, body, error);
  }
  auto frame_points = [&](int f) {
    Eigen::MatrixXd points(n, dims);
    for (int m = 0; m < n; ++m) points.row(m) = recording.Position(f, m).head(dims).transpose();
    return points;
  };
  // Median distances and the MDS start.
  Eigen::MatrixXd distance = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < i; ++j) {
      std::vector<double> d;
      d.reserve(used.size());
      for (int f : used) {
        d.push_back((recording.Position(f, i).head(dims) - recording.Position(f, j).head(dims)).norm());
      }
      distance(i, j) = distance(j, i) = Median(std::move(d));
    }
  }
  Eigen::MatrixXd layout = ClassicalMds(distance, dims);
  // Distances do not fix the handedness: keep the mirror image the frames fit better.
  {
    Eigen::MatrixXd mirrored = layout;
    mirrored.col(dims - 1) *= -1.0;
    std::vector<double> plain_rms, mirrored_rms;
    for (int f : used) {
      const Eigen::MatrixXd points = frame_points(f);
      plain_rms.push_back(AlignedRms(layout, points));
      mirrored_rms.push_back(AlignedRms(mirrored, points));
    }
    if (Median(mirrored_rms) < Median(plain_rms)) layout = mirrored;
  }
  // Generalized Procrustes refinement without the outlier frames.
  for (int iteration = 0; iteration < options.refinement_iterations; ++iteration) {
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(n, dims);
    int kept = 0, coincident = 0;
    for (int f : used) {
      const Eigen::MatrixXd points = frame_points(f);
      Eigen::MatrixXd in_body;
      if (!FrameInBody(points, layout, options.outlier_residual_m, &in_body, &coincident)) continue;
      sum += in_body;
      ++kept;
    }
    if (kept < options.min_complete_frames) {
      *error = "rigid body calibration: only " + std::to_string(kept) +
               " complete frames fit the median layout within " +
               std::to_string(options.outlier_residual_m) + " m (the markers are not rigid?)" +
               CoincidentNote(coincident);
      return false;
    }
    layout = sum / kept;
    layout = layout.rowwise() - layout.colwise().mean();
  }
  return FinishCalibration(recording, options, layout, used, complete, body, error);
}

double RigidBody::BodyAngleRad(int i, int j) const {
  const Eigen::Vector3d d = marker_body_m_[j] - marker_body_m_[i];
  return std::atan2(d.y(), d.x());
}

Eigen::Vector3d RigidBody::Centroid() const {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& m : marker_body_m_) sum += m;
  return marker_body_m_.empty() ? sum : Eigen::Vector3d(sum / marker_body_m_.size());
}

bool RigidBody::WithOriginAt(const Eigen::VectorXd& weights, bool planar, RigidBody* moved,
                             std::string* error) const {
  CHECK(moved != nullptr && error != nullptr);
  if (weights.size() != num_markers()) {
    *error = "body point weights: " + std::to_string(weights.size()) + " weights for " +
             std::to_string(num_markers()) + " markers";
    return false;
  }
  constexpr double kSumTolerance = 1e-9;
  if (!weights.allFinite() || std::abs(weights.sum() - 1.0) > kSumTolerance) {
    *error = "body point weights must be finite and sum to 1 (a + b + c = 1), sum is " +
             std::to_string(weights.sum());
    return false;
  }
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  for (int i = 0; i < num_markers(); ++i) origin += weights(i) * marker_body_m_[i];
  if (planar) origin.z() = 0.0;  // planar bodies keep the marker heights
  *moved = *this;
  for (Eigen::Vector3d& m : moved->marker_body_m_) m -= origin;
  return true;
}

bool ParseOriginWeights(const std::string& text, int num_markers, Eigen::VectorXd* weights,
                        std::string* error) {
  CHECK(weights != nullptr && error != nullptr);
  CHECK_GT(num_markers, 0);
  if (text.empty()) {
    *weights = Eigen::VectorXd::Constant(num_markers, 1.0 / num_markers);
    return true;
  }
  std::vector<double> values;
  size_t begin = 0;
  while (true) {
    const size_t comma = text.find(',', begin);
    const std::string item = text.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin);
    char* end = nullptr;
    const double value = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0' || !std::isfinite(value)) {
      *error = "origin weights '" + text + "': item " + std::to_string(values.size() + 1) + " '" + item +
               "' is not a finite number";
      return false;
    }
    values.push_back(value);
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  if (static_cast<int>(values.size()) != num_markers) {
    *error = "origin weights '" + text + "': " + std::to_string(values.size()) + " weights for a body of " +
             std::to_string(num_markers) + " markers (one per marker, in the body's order)";
    return false;
  }
  *weights = Eigen::Map<const Eigen::VectorXd>(values.data(), num_markers);
  constexpr double kDecimalSumTolerance = 1e-6;
  const double sum = weights->sum();
  if (std::abs(sum - 1.0) > kDecimalSumTolerance) {
    *error = "origin weights '" + text + "' must sum to 1 (a + b + c = 1), sum is " + std::to_string(sum);
    return false;
  }
  *weights /= sum;
  return true;
}

RigidBody RigidBody::WithOriginAtCentroid() const {
  RigidBody moved;
  std::string error;
  CHECK(WithOriginAt(Eigen::VectorXd::Constant(num_markers(), 1.0 / num_markers()), /*planar=*/true, &moved,
                     &error))
      << error;
  return moved;
}

RigidBody RigidBody::RotatedAboutZ(double yaw_rad) const {
  RigidBody rotated = *this;
  const Eigen::Matrix2d R = Rotation2d(yaw_rad);
  for (Eigen::Vector3d& m : rotated.marker_body_m_) m.head<2>() = R * m.head<2>();
  return rotated;
}

bool FitPlanarPose(const RigidBody& body, const Frame& frame, PlanarPose* T_world_body,
                   std::string* error) {
  CHECK(T_world_body != nullptr && error != nullptr);
  if (static_cast<int>(frame.marker_world_m.size()) != body.num_markers()) {
    *error = "frame " + std::to_string(frame.frame_index) + " has " +
             std::to_string(frame.marker_world_m.size()) + " markers, the body " +
             std::to_string(body.num_markers());
    return false;
  }
  // The seen markers (a non-finite position counts as not seen, as in a Recording).
  std::vector<Eigen::Vector2d> marker_body_m, marker_world_m;
  for (int i = 0; i < body.num_markers(); ++i) {
    const std::optional<Eigen::Vector3d>& seen = frame.marker_world_m[i];
    if (!seen || !seen->head<2>().allFinite()) continue;
    marker_body_m.push_back(body.marker_body_m(i).head<2>());
    marker_world_m.push_back(seen->head<2>());
  }
  RigidFit2d fit;
  if (!FitRigidTransform<2>(marker_body_m, marker_world_m, {}, &fit)) {
    if (fit.failure == RigidFitFailure::kTooFewPoints) {
      *error = "frame " + std::to_string(frame.frame_index) + ": " + std::to_string(fit.num_points) +
               " marker(s) seen, a planar pose needs at least " + std::to_string(RigidFit2d::kMinPoints);
    } else {
      CHECK(fit.failure == RigidFitFailure::kCoincidentPoints) << "finite points of one size";
      *error = "frame " + std::to_string(frame.frame_index) +
               ": the seen markers coincide in the body layout; no heading";
    }
    return false;
  }
  T_world_body->yaw_rad = std::atan2(fit.R_to_from(1, 0), fit.R_to_from(0, 0));
  T_world_body->x_m = fit.t_to_from_m.x();
  T_world_body->y_m = fit.t_to_from_m.y();
  return true;
}

double PlanarFitRmsM(const RigidBody& body, const Frame& frame, const PlanarPose& T_world_body) {
  double sum = 0.0;
  int seen = 0;
  for (int i = 0; i < body.num_markers(); ++i) {
    if (!frame.marker_world_m[i]) continue;
    sum += (MarkerWorldPlanar(body, T_world_body, i).head<2>() - frame.marker_world_m[i]->head<2>())
               .squaredNorm();
    ++seen;
  }
  return seen == 0 ? 0.0 : std::sqrt(sum / seen);
}

Eigen::Vector3d MarkerWorldPlanar(const RigidBody& body, const PlanarPose& T_world_body, int marker) {
  const Eigen::Vector3d& b = body.marker_body_m(marker);
  const Eigen::Vector2d xy =
      Rotation2d(T_world_body.yaw_rad) * b.head<2>() + Eigen::Vector2d(T_world_body.x_m, T_world_body.y_m);
  return Eigen::Vector3d(xy.x(), xy.y(), b.z());
}

}  // namespace mocap
