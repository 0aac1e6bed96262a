#include "mocap/core/recording.h"

#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

#include <glog/logging.h>

namespace mocap {
namespace {

const Eigen::Vector3d kNotSeen = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());

std::string ListLabels(const std::vector<std::string>& labels) {
  std::ostringstream out;
  out << labels.size() << " labels exist:";
  for (const std::string& label : labels) out << " '" << label << "'";
  return out.str();
}

}  // namespace

int Frame::NumSeen() const {
  int seen = 0;
  for (const auto& marker : marker_world_m) seen += marker.has_value() ? 1 : 0;
  return seen;
}

Recording::Recording(std::vector<std::string> labels, double rate_hz)
    : labels_(std::move(labels)), rate_hz_(rate_hz) {}

int Recording::AddFrame(double time_s) {
  time_s_.push_back(time_s);
  position_world_m_.resize(position_world_m_.size() + labels_.size(), kNotSeen);
  controls_.emplace_back();
  return num_frames() - 1;
}

void Recording::SetPosition(int frame, int marker, const Eigen::Vector3d& position_world_m) {
  CHECK(frame >= 0 && frame < num_frames() && marker >= 0 && marker < num_markers());
  position_world_m_[Index(frame, marker)] = position_world_m.allFinite() ? position_world_m : kNotSeen;
}

void Recording::SetMissing(int frame, int marker) {
  CHECK(frame >= 0 && frame < num_frames() && marker >= 0 && marker < num_markers());
  position_world_m_[Index(frame, marker)] = kNotSeen;
}

bool Recording::IsSeen(int frame, int marker) const {
  return std::isfinite(position_world_m_[Index(frame, marker)].x());
}

void Recording::SetControls(int frame, const Controls& controls) {
  CHECK(frame >= 0 && frame < num_frames());
  has_controls_ = true;
  controls_[frame] = controls;
}

std::optional<Controls> Recording::controls(int frame) const {
  if (!has_controls_) return std::nullopt;
  return controls_[frame];
}

int Recording::FindLabel(const std::string& label) const {
  for (int i = 0; i < num_markers(); ++i) {
    if (labels_[i] == label) return i;
  }
  return -1;
}

Recording Recording::SelectMarkers(const std::vector<int>& marker_indices) const {
  std::vector<std::string> labels;
  for (int index : marker_indices) {
    CHECK(index >= 0 && index < num_markers());
    labels.push_back(labels_[index]);
  }
  Recording out(std::move(labels), rate_hz_);
  out.first_frame_number = first_frame_number;
  out.manufacturer = manufacturer;
  out.source_units = source_units;
  out.planar = planar;
  out.read_warnings = read_warnings;
  for (int f = 0; f < num_frames(); ++f) {
    out.AddFrame(time_s_[f]);
    for (size_t m = 0; m < marker_indices.size(); ++m) {
      out.position_world_m_[out.Index(f, static_cast<int>(m))] = Position(f, marker_indices[m]);
    }
    if (controls_[f]) out.SetControls(f, *controls_[f]);
  }
  out.has_controls_ = has_controls_;
  return out;
}

Frame Recording::FrameAt(int frame) const {
  Frame out;
  out.frame_index = frame;
  out.time_s = time_s_[frame];
  out.marker_world_m.resize(labels_.size());
  for (int m = 0; m < num_markers(); ++m) {
    if (IsSeen(frame, m)) out.marker_world_m[m] = Position(frame, m);
  }
  out.controls = controls(frame);
  return out;
}

bool SelectMarkersByPrefix(const std::vector<std::string>& labels, const std::string& prefix,
                           std::vector<int>* marker_indices, std::string* error) {
  CHECK(marker_indices != nullptr && error != nullptr);
  marker_indices->clear();
  std::string full_prefix = prefix;
  if (full_prefix.empty() || full_prefix.back() != ':') full_prefix += ':';
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i].compare(0, full_prefix.size(), full_prefix) == 0) {
      marker_indices->push_back(static_cast<int>(i));
    }
  }
  if (marker_indices->empty()) {
    *error = "no marker label starts with '" + full_prefix + "'; " + ListLabels(labels);
    return false;
  }
  return true;
}

bool SelectMarkersByName(const std::vector<std::string>& labels,
                         const std::vector<std::string>& names,
                         std::vector<int>* marker_indices, std::string* error) {
  CHECK(marker_indices != nullptr && error != nullptr);
  marker_indices->clear();
  if (names.empty()) {
    *error = "the marker list is empty; " + ListLabels(labels);
    return false;
  }
  for (const std::string& name : names) {
    int found = -1;
    for (size_t i = 0; i < labels.size(); ++i) {
      if (labels[i] == name) found = static_cast<int>(i);
    }
    if (found < 0) {
      *error = "unknown marker label '" + name + "'; " + ListLabels(labels);
      return false;
    }
    for (int already : *marker_indices) {
      if (already == found) {
        *error = "marker label '" + name + "' is named twice";
        return false;
      }
    }
    marker_indices->push_back(found);
  }
  return true;
}

std::vector<std::string> SplitCommaList(const std::string& text) {
  std::vector<std::string> items;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, ',')) {
    if (!item.empty()) items.push_back(item);
  }
  return items;
}

}  // namespace mocap
