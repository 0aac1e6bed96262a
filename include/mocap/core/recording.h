// A motion-capture recording: marker labels, capture rate, and per frame the
// capture time, every marker's position in metres (or "not seen") and the
// optional control inputs of a driven vehicle. Units inside: metres, seconds.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace mocap {

// Commands sent to a driven vehicle (the paper's truck), in the vehicle's own
// units (the paper's servo counts).
struct Controls {
  double u_throttle = 0.0;
  double u_steering = 0.0;
};

// What a tick's estimator sees of one capture frame, for the markers of one body.
struct Frame {
  int frame_index = 0;  // index of the frame in its Recording (0-based)
  double time_s = 0.0;
  // One entry per body marker, in the body's label order; nullopt = not seen.
  std::vector<std::optional<Eigen::Vector3d>> marker_world_m;
  std::optional<Controls> controls;

  int NumSeen() const;
};

class Recording {
 public:
  Recording() = default;
  Recording(std::vector<std::string> labels, double rate_hz);

  int num_markers() const { return static_cast<int>(labels_.size()); }
  int num_frames() const { return static_cast<int>(time_s_.size()); }
  const std::vector<std::string>& labels() const { return labels_; }
  double rate_hz() const { return rate_hz_; }

  // Appends a frame in which no marker is seen and no control is set; returns its index.
  int AddFrame(double time_s);
  double time_s(int frame) const { return time_s_[frame]; }

  // A non-finite position marks the sample as not seen.
  void SetPosition(int frame, int marker, const Eigen::Vector3d& position_world_m);
  void SetMissing(int frame, int marker);
  bool IsSeen(int frame, int marker) const;
  // NaN in all three coordinates when not seen.
  const Eigen::Vector3d& Position(int frame, int marker) const {
    return position_world_m_[Index(frame, marker)];
  }

  bool has_controls() const { return has_controls_; }
  void SetControls(int frame, const Controls& controls);
  // nullopt when the recording has no controls or this frame has none.
  std::optional<Controls> controls(int frame) const;

  // Index of a label, or -1.
  int FindLabel(const std::string& label) const;
  // A recording with only the given markers, in the given order.
  Recording SelectMarkers(const std::vector<int>& marker_indices) const;
  // The frame as an estimator sees it, for the markers of this recording.
  Frame FrameAt(int frame) const;

  // Metadata carried from the source file (informational).
  int first_frame_number = 1;   // number of frame 0 in the source (C3D first frame)
  std::string manufacturer;     // C3D MANUFACTURER:COMPANY/SOFTWARE, if any
  std::string source_units;     // units in the source file ("mm", "m", ...)
  bool planar = false;          // source had no z coordinates (z is 0)
  // What the reader recovered from in the source file (a C3D file's quirks: repeated
  // labels, damaged parameter records, header and parameters that disagree), one
  // message each, naming the file and the offset, parameter or label. Tools print them.
  std::vector<std::string> read_warnings;

 private:
  size_t Index(int frame, int marker) const {
    return static_cast<size_t>(frame) * labels_.size() + static_cast<size_t>(marker);
  }

  std::vector<std::string> labels_;
  double rate_hz_ = 0.0;
  std::vector<double> time_s_;
  std::vector<Eigen::Vector3d> position_world_m_;  // frame-major, NaN = not seen
  bool has_controls_ = false;
  std::vector<std::optional<Controls>> controls_;
};

// Body selection. A prefix "NAME" (or "NAME:") picks the labels "NAME:*" in file
// order (the Vicon and Motive convention). An explicit list picks the named labels
// in the given order. On failure returns false and writes an error that lists
// the labels that exist.
bool SelectMarkersByPrefix(const std::vector<std::string>& labels, const std::string& prefix,
                           std::vector<int>* marker_indices, std::string* error);
bool SelectMarkersByName(const std::vector<std::string>& labels,
                         const std::vector<std::string>& names,
                         std::vector<int>* marker_indices, std::string* error);

// Splits "A,B,C" into {"A","B","C"} (empty items dropped).
std::vector<std::string> SplitCommaList(const std::string& text);

}  // namespace mocap
