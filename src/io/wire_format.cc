#include "mocap/io/wire_format.h"

#include <cmath>
#include <exception>
#include <utility>

#include <nlohmann/json.hpp>

namespace mocap {
namespace {

// ordered_json keeps the sender's key order (WireMarkerLabels relies on it).
using Json = nlohmann::ordered_json;

bool Fail(WireErrorKind kind_value, const std::string& message, WireErrorKind* kind,
          std::string* error) {
  if (kind != nullptr) *kind = kind_value;
  if (error != nullptr) *error = message;
  return false;
}

// Parses text into *json; never throws.
bool ParseJson(const std::string& text, Json* json, WireErrorKind* kind, std::string* error) {
  if (text.size() > kMaxWireMessageBytes) {
    return Fail(WireErrorKind::kTooLong,
                "message of " + std::to_string(text.size()) + " bytes is longer than the " +
                    std::to_string(kMaxWireMessageBytes) + " bytes allowed",
                kind, error);
  }
  try {
    *json = Json::parse(text);
  } catch (const std::exception& e) {
    return Fail(WireErrorKind::kNotJson, std::string("not JSON: ") + e.what(), kind, error);
  }
  if (!json->is_object()) {
    return Fail(WireErrorKind::kNotObject,
                std::string("not a JSON object (a ") + json->type_name() + ")", kind, error);
  }
  return true;
}

bool IsFiniteNumber(const Json& value) {
  return value.is_number() && std::isfinite(value.get<double>());
}

// A JSON number for a double: null when not finite.
Json Number(double value) {
  if (!std::isfinite(value)) return Json(nullptr);
  return Json(value);
}

Json Vector(const Eigen::Vector3d& v, bool planar) {
  Json out = Json::array({Number(v.x()), Number(v.y())});
  if (!planar) out.push_back(Number(v.z()));
  return out;
}

// Reads a number that may be null (written for a non-finite value).
double NumberOrNan(const Json& value) {
  if (value.is_number()) return value.get<double>();
  return std::nan("");
}

std::vector<std::string> CovarianceOrder(int size) {
  if (size == 3) return {"x_m", "y_m", "yaw_rad"};
  if (size == 6) return {"x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad"};
  std::vector<std::string> names;
  for (int i = 0; i < size; ++i) names.push_back("s" + std::to_string(i));
  return names;
}

bool ParseFrameImpl(const Json& json, const std::vector<std::string>& labels, Frame* frame,
                    WireFrameInfo* info, WireErrorKind* kind, std::string* error) {
  WireFrameInfo local_info;
  Frame out;
  out.frame_index = -1;

  const auto frame_it = json.find("frame");
  if (frame_it != json.end()) {
    const Json& value = *frame_it;
    int64_t number = -1;
    if (value.is_number_unsigned()) {
      const uint64_t u = value.get<uint64_t>();
      if (u > static_cast<uint64_t>(INT32_MAX)) {
        return Fail(WireErrorKind::kBadFrame, "frame: " + value.dump() + " is too large", kind,
                    error);
      }
      number = static_cast<int64_t>(u);
    } else if (value.is_number_integer()) {
      return Fail(WireErrorKind::kBadFrame, "frame: " + value.dump() + " is negative", kind,
                  error);
    } else if (value.is_number_float()) {
      const double d = value.get<double>();
      if (!std::isfinite(d) || d != std::floor(d) || d < 0.0 || d > INT32_MAX) {
        return Fail(WireErrorKind::kBadFrame,
                    "frame: " + value.dump() + " is not a non-negative integer", kind, error);
      }
      number = static_cast<int64_t>(d);
    } else if (!value.is_null()) {
      return Fail(WireErrorKind::kBadFrame,
                  std::string("frame: a ") + value.type_name() + ", not a non-negative integer",
                  kind, error);
    }
    local_info.frame_number = number;
    out.frame_index = static_cast<int>(number);
  }

  const auto time_it = json.find("time_s");
  if (time_it == json.end()) {
    return Fail(WireErrorKind::kBadTime, "time_s: missing", kind, error);
  }
  if (!time_it->is_number()) {
    return Fail(WireErrorKind::kBadTime,
                std::string("time_s: a ") + time_it->type_name() + ", not a number", kind, error);
  }
  out.time_s = time_it->get<double>();
  if (!std::isfinite(out.time_s)) {
    return Fail(WireErrorKind::kBadTime, "time_s: not a finite number", kind, error);
  }

  const auto markers_it = json.find("markers");
  if (markers_it == json.end()) {
    return Fail(WireErrorKind::kBadMarkers, "markers: missing (use {} when none is seen)", kind,
                error);
  }
  if (!markers_it->is_object()) {
    return Fail(WireErrorKind::kBadMarkers,
                std::string("markers: a ") + markers_it->type_name() + ", not an object", kind,
                error);
  }
  out.marker_world_m.assign(labels.size(), std::nullopt);
  for (auto it = markers_it->begin(); it != markers_it->end(); ++it) {
    const std::string& label = it.key();
    int index = -1;
    for (size_t i = 0; i < labels.size(); ++i) {
      if (labels[i] == label) {
        index = static_cast<int>(i);
        break;
      }
    }
    if (index < 0) {
      if (local_info.unknown_labels == 0) local_info.first_unknown_label = label;
      ++local_info.unknown_labels;
      continue;
    }
    const Json& value = it.value();
    const std::string field = "markers." + label;
    if (value.is_null()) continue;
    if (!value.is_array() || (value.size() != 2 && value.size() != 3)) {
      return Fail(WireErrorKind::kBadMarker,
                  field + ": " +
                      (value.is_array() ? "an array of " + std::to_string(value.size()) +
                                              " elements"
                                        : std::string("a ") + value.type_name()) +
                      ", not null, [x, y] or [x, y, z]",
                  kind, error);
    }
    Eigen::Vector3d position_world_m = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < value.size(); ++k) {
      if (!IsFiniteNumber(value[k])) {
        return Fail(WireErrorKind::kBadMarker,
                    field + "[" + std::to_string(k) + "]: " + value[k].dump() +
                        " is not a finite number",
                    kind, error);
      }
      position_world_m[static_cast<int>(k)] = value[k].get<double>();
    }
    if (value.size() == 2) local_info.planar = true;
    out.marker_world_m[index] = position_world_m;
  }

  const auto controls_it = json.find("controls");
  if (controls_it != json.end() && !controls_it->is_null()) {
    if (!controls_it->is_object()) {
      return Fail(WireErrorKind::kBadControls,
                  std::string("controls: a ") + controls_it->type_name() + ", not an object",
                  kind, error);
    }
    Controls controls;
    for (const char* name : {"u_throttle", "u_steering"}) {
      const auto value_it = controls_it->find(name);
      if (value_it == controls_it->end()) {
        return Fail(WireErrorKind::kBadControls, std::string("controls.") + name + ": missing",
                    kind, error);
      }
      if (!IsFiniteNumber(*value_it)) {
        return Fail(WireErrorKind::kBadControls,
                    std::string("controls.") + name + ": " + value_it->dump() +
                        " is not a finite number",
                    kind, error);
      }
      (std::string(name) == "u_throttle" ? controls.u_throttle : controls.u_steering) =
          value_it->get<double>();
    }
    out.controls = controls;
  }

  *frame = std::move(out);
  if (info != nullptr) *info = std::move(local_info);
  return true;
}

}  // namespace

const char* ToString(WireErrorKind kind) {
  switch (kind) {
    case WireErrorKind::kNotJson: return "not_json";
    case WireErrorKind::kNotObject: return "not_object";
    case WireErrorKind::kTooLong: return "too_long";
    case WireErrorKind::kBadFrame: return "bad_frame";
    case WireErrorKind::kBadTime: return "bad_time";
    case WireErrorKind::kBadMarkers: return "bad_markers";
    case WireErrorKind::kBadMarker: return "bad_marker";
    case WireErrorKind::kBadControls: return "bad_controls";
  }
  return "unknown";
}

bool ParseWireFrame(const std::string& text, const std::vector<std::string>& labels,
                    Frame* frame, WireFrameInfo* info, WireErrorKind* kind, std::string* error) {
  try {
    Json json;
    if (!ParseJson(text, &json, kind, error)) return false;
    return ParseFrameImpl(json, labels, frame, info, kind, error);
  } catch (const std::exception& e) {
    // Not expected (every access is type-checked), but never let one escape.
    return Fail(WireErrorKind::kNotJson, std::string("unreadable message: ") + e.what(), kind,
                error);
  }
}

bool WireMarkerLabels(const std::string& text, std::vector<std::string>* labels,
                      std::string* error) {
  labels->clear();
  try {
    Json json;
    if (!ParseJson(text, &json, nullptr, error)) return false;
    const auto markers_it = json.find("markers");
    if (markers_it == json.end() || !markers_it->is_object()) {
      *error = "markers: missing or not an object";
      return false;
    }
    for (auto it = markers_it->begin(); it != markers_it->end(); ++it) {
      labels->push_back(it.key());
    }
    return true;
  } catch (const std::exception& e) {
    *error = std::string("unreadable message: ") + e.what();
    return false;
  }
}

std::string FrameToWireJson(const Frame& frame, const std::vector<std::string>& labels,
                            bool planar) {
  Json json = Json::object();
  if (frame.frame_index >= 0) json["frame"] = frame.frame_index;
  json["time_s"] = Number(frame.time_s);
  Json markers = Json::object();
  for (size_t i = 0; i < labels.size(); ++i) {
    const bool seen = i < frame.marker_world_m.size() && frame.marker_world_m[i].has_value() &&
                      frame.marker_world_m[i]->allFinite();
    markers[labels[i]] = seen ? Vector(*frame.marker_world_m[i], planar) : Json(nullptr);
  }
  json["markers"] = std::move(markers);
  if (frame.controls.has_value()) {
    json["controls"] = {{"u_throttle", Number(frame.controls->u_throttle)},
                        {"u_steering", Number(frame.controls->u_steering)}};
  }
  return json.dump();
}

std::string EstimateToWireJson(const Estimate& estimate, const EstimateWireContext& context) {
  Json json = Json::object();
  json["time_s"] = Number(estimate.time_s);
  if (context.tick >= 0) json["tick"] = context.tick;
  json["body"] = context.body;
  json["mode"] = context.mode;
  json["status"] = ToString(estimate.status);
  if (context.frames_used >= 0) json["frames_used"] = context.frames_used;
  json["lag_ticks"] = estimate.lag_ticks;
  const Eigen::Quaterniond& q = estimate.q_world_body;
  json["pose"] = {{"x_m", Number(estimate.position_world_m.x())},
                  {"y_m", Number(estimate.position_world_m.y())},
                  {"z_m", Number(estimate.position_world_m.z())},
                  {"yaw_rad", Number(estimate.yaw_rad)},
                  {"q_wxyz", Json::array({Number(q.w()), Number(q.x()), Number(q.y()),
                                          Number(q.z())})}};
  json["velocity_mps"] = Vector(estimate.velocity_world_mps, /*planar=*/false);
  const Eigen::MatrixXd& cov = estimate.pose_covariance;
  if (estimate.covariance_valid && cov.rows() > 0 && cov.rows() == cov.cols()) {
    Json matrix = Json::array();
    for (int r = 0; r < cov.rows(); ++r) {
      Json row = Json::array();
      for (int c = 0; c < cov.cols(); ++c) row.push_back(Number(cov(r, c)));
      matrix.push_back(std::move(row));
    }
    json["covariance"] = {{"order", CovarianceOrder(static_cast<int>(cov.rows()))},
                          {"matrix", std::move(matrix)}};
  } else {
    json["covariance"] = nullptr;
  }
  Json markers = Json::object();
  for (size_t i = 0; i < context.labels.size(); ++i) {
    Json marker = Json::object();
    if (i < estimate.marker_world_m.size()) {
      marker["position_m"] = Vector(estimate.marker_world_m[i], context.planar);
    } else {
      marker["position_m"] = nullptr;
    }
    marker["source"] = i < estimate.marker_source.size() ? ToString(estimate.marker_source[i])
                                                          : "predicted";
    markers[context.labels[i]] = std::move(marker);
  }
  json["markers"] = std::move(markers);
  json["solve_us"] = Number(estimate.solve_us);
  json["markers_rejected"] = estimate.markers_rejected;
  return json.dump();
}

bool ParseEstimateStatus(const std::string& name, EstimateStatus* status) {
  for (EstimateStatus candidate :
       {EstimateStatus::kUninitialized, EstimateStatus::kTracking, EstimateStatus::kPredicted,
        EstimateStatus::kLost, EstimateStatus::kOverrun, EstimateStatus::kCalibrating}) {
    if (name == ToString(candidate)) {
      *status = candidate;
      return true;
    }
  }
  return false;
}

bool ParseWireEstimate(const std::string& text, Estimate* estimate,
                       EstimateWireContext* context, std::string* error) {
  try {
    Json json;
    if (!ParseJson(text, &json, nullptr, error)) return false;
    Estimate out;
    EstimateWireContext local;
    const auto time_it = json.find("time_s");
    if (time_it == json.end() || !time_it->is_number()) {
      *error = "time_s: missing or not a number";
      return false;
    }
    out.time_s = time_it->get<double>();
    const auto status_it = json.find("status");
    if (status_it == json.end() || !status_it->is_string() ||
        !ParseEstimateStatus(status_it->get<std::string>(), &out.status)) {
      *error = "status: missing or not one of uninitialized, tracking, predicted, lost, overrun";
      return false;
    }
    if (json.contains("body") && json["body"].is_string()) local.body = json["body"];
    if (json.contains("mode") && json["mode"].is_string()) local.mode = json["mode"];
    if (json.contains("tick") && json["tick"].is_number_integer()) local.tick = json["tick"];
    if (json.contains("frames_used") && json["frames_used"].is_number_integer()) {
      local.frames_used = json["frames_used"];
    }
    if (json.contains("lag_ticks")) {
      if (!json["lag_ticks"].is_number_integer() || json["lag_ticks"].get<int64_t>() < 0) {
        *error = "lag_ticks: not an integer >= 0";
        return false;
      }
      out.lag_ticks = json["lag_ticks"].get<int>();
    }
    const auto pose_it = json.find("pose");
    if (pose_it == json.end() || !pose_it->is_object()) {
      *error = "pose: missing or not an object";
      return false;
    }
    for (const char* name : {"x_m", "y_m", "z_m", "yaw_rad"}) {
      if (!pose_it->contains(name)) {
        *error = std::string("pose.") + name + ": missing";
        return false;
      }
    }
    out.position_world_m = Eigen::Vector3d(NumberOrNan((*pose_it)["x_m"]),
                                           NumberOrNan((*pose_it)["y_m"]),
                                           NumberOrNan((*pose_it)["z_m"]));
    out.yaw_rad = NumberOrNan((*pose_it)["yaw_rad"]);
    if (pose_it->contains("q_wxyz") && (*pose_it)["q_wxyz"].is_array() &&
        (*pose_it)["q_wxyz"].size() == 4) {
      const Json& q = (*pose_it)["q_wxyz"];
      out.q_world_body = Eigen::Quaterniond(NumberOrNan(q[0]), NumberOrNan(q[1]),
                                            NumberOrNan(q[2]), NumberOrNan(q[3]));
    }
    if (json.contains("velocity_mps") && json["velocity_mps"].is_array() &&
        json["velocity_mps"].size() == 3) {
      const Json& v = json["velocity_mps"];
      out.velocity_world_mps =
          Eigen::Vector3d(NumberOrNan(v[0]), NumberOrNan(v[1]), NumberOrNan(v[2]));
    }
    const auto cov_it = json.find("covariance");
    if (cov_it != json.end() && cov_it->is_object()) {
      const auto matrix_it = cov_it->find("matrix");
      if (matrix_it == cov_it->end() || !matrix_it->is_array()) {
        *error = "covariance.matrix: missing or not an array";
        return false;
      }
      const int n = static_cast<int>(matrix_it->size());
      out.pose_covariance.resize(n, n);
      for (int r = 0; r < n; ++r) {
        const Json& row = (*matrix_it)[r];
        if (!row.is_array() || static_cast<int>(row.size()) != n) {
          *error = "covariance.matrix[" + std::to_string(r) + "]: not a row of " +
                   std::to_string(n) + " numbers";
          return false;
        }
        for (int c = 0; c < n; ++c) out.pose_covariance(r, c) = NumberOrNan(row[c]);
      }
      out.covariance_valid = true;
    }
    const auto markers_it = json.find("markers");
    if (markers_it == json.end() || !markers_it->is_object()) {
      *error = "markers: missing or not an object";
      return false;
    }
    bool planar = false;
    for (auto it = markers_it->begin(); it != markers_it->end(); ++it) {
      const Json& marker = it.value();
      const std::string field = "markers." + it.key();
      if (!marker.is_object() || !marker.contains("position_m") ||
          !marker["position_m"].is_array() ||
          (marker["position_m"].size() != 2 && marker["position_m"].size() != 3)) {
        *error = field + ".position_m: missing or not [x, y] or [x, y, z]";
        return false;
      }
      const Json& p = marker["position_m"];
      planar = p.size() == 2;
      out.marker_world_m.emplace_back(NumberOrNan(p[0]), NumberOrNan(p[1]),
                                      p.size() == 3 ? NumberOrNan(p[2]) : 0.0);
      const std::string source =
          marker.contains("source") && marker["source"].is_string() ? marker["source"] : "";
      if (source != "measured" && source != "predicted") {
        *error = field + ".source: not 'measured' or 'predicted'";
        return false;
      }
      out.marker_source.push_back(source == "measured" ? MarkerSource::kMeasured
                                                       : MarkerSource::kPredicted);
      local.labels.push_back(it.key());
    }
    local.planar = planar;
    if (json.contains("solve_us")) out.solve_us = NumberOrNan(json["solve_us"]);
    if (json.contains("markers_rejected") && json["markers_rejected"].is_number_integer()) {
      out.markers_rejected = json["markers_rejected"];
    }
    *estimate = std::move(out);
    if (context != nullptr) *context = std::move(local);
    return true;
  } catch (const std::exception& e) {
    *error = std::string("unreadable estimate: ") + e.what();
    return false;
  }
}

}  // namespace mocap
