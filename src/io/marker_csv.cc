// Marker CSV reader and writer (the contract of DESIGN.md).
//
// Decisions on the points the contract leaves open (tested in tests/marker_csv_test.cc):
// - Fields are separated by ','. A field may be quoted ("..." with "" for a quote), in
//   the header and in data rows; a quoted field cannot span lines. Header fields are
//   taken verbatim (labels may contain ':' and spaces); a UTF-8 byte-order mark before
//   the header is skipped. Numeric cells may carry surrounding spaces or tabs.
// - Line endings LF or CRLF. Blank lines are skipped.
// - Header: first column exactly `time_s`; then any order of `<label>_x_m`, `<label>_y_m`,
//   `<label>_z_m` columns (markers keep the order of their first column) and optionally
//   `u_throttle` and `u_steering` (both or neither). Every marker needs x and y; either
//   every marker has a z column or none has (then Recording::planar = true and z = 0).
//   Anything else in the header (an unknown column, a repeated column, an empty label)
//   is an error.
// - Cells: an empty cell or a NaN spelling ("nan", "NaN", "-nan", ...) means not seen.
//   A marker is seen when all of its coordinates are present, not seen when none is;
//   some present and some absent is an error naming the line and column. An infinite
//   value is an error (never silently dropped). The two control cells follow the same
//   rule (both present: controls for that frame; both absent: none).
// - time_s must be present, finite and strictly increasing.
// - At least one data row is required (a header alone is an error: a capture with no
//   frames is almost always a truncated file). With one row the rate is unknown and
//   set to 0. With more, rate_hz = 1 / median(time step); a rate that lies within 1e-9
//   (relative) of a multiple of 1e-6 Hz is snapped to it, which removes the round-off
//   of times written as frame / rate.
// - Recording::source_units is "m"; first_frame_number stays 1. If the header has
//   control columns but no row has controls, the recording has no controls.
// - The writer writes the shortest decimal form that reads back to the same double
//   (std::to_chars), so read(write(r)) == r exactly. It refuses recordings that it could
//   not read back: no frames, repeated or empty labels, labels with line breaks, times
//   that are not finite and strictly increasing.
#include "mocap/io/marker_csv.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <system_error>
#include <utility>
#include <vector>

#include "mocap/io/atomic_file.h"

namespace mocap {
namespace {

constexpr const char* kTimeColumn = "time_s";
constexpr const char* kThrottleColumn = "u_throttle";
constexpr const char* kSteeringColumn = "u_steering";
constexpr const char* kAxisSuffix[3] = {"_x_m", "_y_m", "_z_m"};

// 'text' for messages, shortened when long (a corrupt cell can be megabytes).
std::string Quote(const std::string& text) {
  constexpr size_t kMaxShown = 60;
  if (text.size() <= kMaxShown) return "'" + text + "'";
  return "'" + text.substr(0, kMaxShown) + "...' (" + std::to_string(text.size()) + " bytes)";
}

// "name:line:column: " (column 1-based; 0 = whole line).
std::string Where(const std::string& name, int line, int column) {
  std::ostringstream out;
  out << name << ":" << line;
  if (column > 0) out << ":" << column;
  out << ": ";
  return out.str();
}

// Splits one line into fields. Returns false with *error_column (1-based) and
// *message on a malformed quoted field.
bool SplitCsvLine(const std::string& line, std::vector<std::string>* fields, int* error_column,
                  std::string* message) {
  fields->clear();
  size_t pos = 0;
  while (true) {
    std::string field;
    const int column = static_cast<int>(fields->size()) + 1;
    if (pos < line.size() && line[pos] == '"') {
      ++pos;
      bool closed = false;
      while (pos < line.size()) {
        if (line[pos] == '"') {
          if (pos + 1 < line.size() && line[pos + 1] == '"') {
            field += '"';
            pos += 2;
          } else {
            ++pos;
            closed = true;
            break;
          }
        } else {
          field += line[pos++];
        }
      }
      if (!closed) {
        *error_column = column;
        *message = "quoted field has no closing quote";
        return false;
      }
      if (pos < line.size() && line[pos] != ',') {
        *error_column = column;
        *message = "unexpected character after the closing quote of a quoted field";
        return false;
      }
    } else {
      const size_t comma = line.find(',', pos);
      const size_t end = comma == std::string::npos ? line.size() : comma;
      field = line.substr(pos, end - pos);
      pos = end;
    }
    fields->push_back(std::move(field));
    if (pos >= line.size()) break;
    ++pos;  // the comma
    if (pos == line.size()) {
      fields->emplace_back();  // a trailing comma ends with an empty field
      break;
    }
  }
  return true;
}

enum class CellKind { kMissing, kValue, kInvalid, kInfinite };

// Parses a numeric cell. Empty (after trimming spaces and tabs) or NaN: kMissing.
CellKind ParseCell(const std::string& cell, double* value) {
  size_t begin = 0;
  size_t end = cell.size();
  while (begin < end && (cell[begin] == ' ' || cell[begin] == '\t')) ++begin;
  while (end > begin && (cell[end - 1] == ' ' || cell[end - 1] == '\t')) --end;
  if (begin == end) return CellKind::kMissing;
  // from_chars takes no leading '+'; accept one before a digit or '.'.
  if (cell[begin] == '+' && end - begin > 1 && cell[begin + 1] != '-' && cell[begin + 1] != '+') {
    ++begin;
  }
  const char* first = cell.data() + begin;
  const char* last = cell.data() + end;
  double parsed = 0.0;
  const std::from_chars_result result = std::from_chars(first, last, parsed);
  if (result.ptr != last) return CellKind::kInvalid;
  if (result.ec == std::errc::result_out_of_range) {
    // Overflow is an infinite value; underflow to zero or a subnormal is a value.
    // from_chars leaves `parsed` unchanged here, so parse the magnitude with strtod.
    const std::string text(first, last);
    parsed = std::strtod(text.c_str(), nullptr);
  } else if (result.ec != std::errc()) {
    return CellKind::kInvalid;
  }
  if (std::isnan(parsed)) return CellKind::kMissing;
  if (std::isinf(parsed)) return CellKind::kInfinite;
  *value = parsed;
  return CellKind::kValue;
}

struct MarkerColumns {
  std::string label;
  int column[3] = {-1, -1, -1};  // 0-based field index of x, y, z; -1 = absent
};

struct HeaderLayout {
  std::vector<MarkerColumns> markers;
  int throttle_column = -1;
  int steering_column = -1;
  bool planar = false;
  size_t num_columns = 0;
};

bool EndsWith(const std::string& text, const std::string& suffix) {
  return text.size() >= suffix.size() &&
         text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool ParseHeader(const std::vector<std::string>& fields, const std::string& name, int line,
                 HeaderLayout* layout, std::string* error) {
  layout->num_columns = fields.size();
  if (fields.empty() || fields[0] != kTimeColumn) {
    *error = Where(name, line, 1) + "the first header column must be 'time_s', found " +
             Quote(fields.empty() ? std::string() : fields[0]);
    return false;
  }
  std::map<std::string, int> marker_by_label;
  for (size_t i = 1; i < fields.size(); ++i) {
    const std::string& field = fields[i];
    const int column = static_cast<int>(i) + 1;
    if (field == kThrottleColumn || field == kSteeringColumn) {
      int* slot = field == kThrottleColumn ? &layout->throttle_column : &layout->steering_column;
      if (*slot >= 0) {
        *error = Where(name, line, column) + "column " + Quote(field) + " appears twice";
        return false;
      }
      *slot = static_cast<int>(i);
      continue;
    }
    if (field == kTimeColumn) {
      *error = Where(name, line, column) + "column 'time_s' appears twice";
      return false;
    }
    int axis = -1;
    for (int a = 0; a < 3; ++a) {
      if (EndsWith(field, kAxisSuffix[a])) axis = a;
    }
    if (axis < 0) {
      *error = Where(name, line, column) + "header column " + Quote(field) +
               " is not time_s, <label>_x_m, <label>_y_m, <label>_z_m, u_throttle or u_steering";
      return false;
    }
    const std::string label = field.substr(0, field.size() - 4);
    if (label.empty()) {
      *error = Where(name, line, column) + "header column " + Quote(field) +
               " has an empty marker label";
      return false;
    }
    auto [it, inserted] =
        marker_by_label.emplace(label, static_cast<int>(layout->markers.size()));
    if (inserted) {
      layout->markers.emplace_back();
      layout->markers.back().label = label;
    }
    MarkerColumns& marker = layout->markers[it->second];
    if (marker.column[axis] >= 0) {
      *error = Where(name, line, column) + "duplicate column " + Quote(field) + " (marker " +
               Quote(label) + " already has a column " + Quote(field) + " at column " +
               std::to_string(marker.column[axis] + 1) + ")";
      return false;
    }
    marker.column[axis] = static_cast<int>(i);
  }
  if ((layout->throttle_column >= 0) != (layout->steering_column >= 0)) {
    const bool has_throttle = layout->throttle_column >= 0;
    *error = Where(name, line, 0) + "the header has " +
             (has_throttle ? "u_throttle but no u_steering" : "u_steering but no u_throttle") +
             " (controls need both columns or neither)";
    return false;
  }
  int with_z = 0;
  for (const MarkerColumns& marker : layout->markers) {
    for (int a = 0; a < 2; ++a) {
      if (marker.column[a] < 0) {
        *error = Where(name, line, 0) + "marker " + Quote(marker.label) + " has no column " +
                 Quote(marker.label + kAxisSuffix[a]);
        return false;
      }
    }
    with_z += marker.column[2] >= 0 ? 1 : 0;
  }
  if (with_z != 0 && with_z != static_cast<int>(layout->markers.size())) {
    for (const MarkerColumns& marker : layout->markers) {
      if (marker.column[2] < 0) {
        *error = Where(name, line, 0) + "marker " + Quote(marker.label) + " has no column " +
                 Quote(marker.label + "_z_m") +
                 " while other markers have one (either every marker has _z_m or none)";
        return false;
      }
    }
  }
  layout->planar = !layout->markers.empty() && with_z == 0;
  return true;
}

std::string CellError(const std::string& name, int line, int column_index,
                      const std::vector<std::string>& header, const std::string& what) {
  return Where(name, line, column_index + 1) + "column " + Quote(header[column_index]) + ": " +
         what;
}

double SnapRate(double rate_hz) {
  if (!(rate_hz > 0.0) || rate_hz > 1e12) return rate_hz;
  const double snapped = std::round(rate_hz * 1e6) / 1e6;
  return std::abs(snapped - rate_hz) <= 1e-9 * rate_hz ? snapped : rate_hz;
}

void AppendDouble(double value, std::string* out) {
  char buffer[64];
  const std::to_chars_result result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, result.ptr);
}

// A header field, quoted when it would not read back verbatim.
std::string HeaderField(const std::string& field) {
  if (field.find_first_of(",\"") == std::string::npos) return field;
  std::string quoted = "\"";
  for (char c : field) {
    if (c == '"') quoted += '"';
    quoted += c;
  }
  quoted += '"';
  return quoted;
}

}  // namespace

bool ReadMarkerCsvFromStream(std::istream& in, const std::string& name, Recording* recording,
                             std::string* error) {
  std::string line;
  int line_number = 0;
  bool have_header = false;
  HeaderLayout layout;
  std::vector<std::string> header;
  std::vector<std::string> fields;
  std::vector<double> times_s;
  // Per data row: positions (NaN = not seen) and controls, kept until the rate is known.
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::optional<Controls>> controls;
  int error_column = 0;
  std::string message;
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line_number == 1 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
    if (line.empty()) continue;
    if (!SplitCsvLine(line, &fields, &error_column, &message)) {
      *error = Where(name, line_number, error_column) + message;
      return false;
    }
    if (!have_header) {
      if (!ParseHeader(fields, name, line_number, &layout, error)) return false;
      header = fields;
      have_header = true;
      continue;
    }
    if (fields.size() != layout.num_columns) {
      *error = Where(name, line_number, 0) + "ragged row: " + std::to_string(fields.size()) +
               " cells, the header has " + std::to_string(layout.num_columns) + " columns";
      return false;
    }
    double time_s = 0.0;
    switch (ParseCell(fields[0], &time_s)) {
      case CellKind::kValue:
        break;
      case CellKind::kMissing:
        *error = CellError(name, line_number, 0, header,
                           "time is missing (empty or NaN: " + Quote(fields[0]) + ")");
        return false;
      case CellKind::kInfinite:
        *error = CellError(name, line_number, 0, header, "time is infinite: " + Quote(fields[0]));
        return false;
      case CellKind::kInvalid:
        *error = CellError(name, line_number, 0, header, "not a number: " + Quote(fields[0]));
        return false;
    }
    if (!times_s.empty() && !(time_s > times_s.back())) {
      std::ostringstream what;
      what.precision(17);
      what << "time " << time_s << " s is not after the previous row's " << times_s.back()
           << " s (times must increase strictly)";
      *error = CellError(name, line_number, 0, header, what.str());
      return false;
    }
    times_s.push_back(time_s);

    // Parses a group of cells that are present together or absent together.
    auto parse_group = [&](const int* columns, int count, double* values, bool* present) {
      int num_present = 0;
      int first_present = -1;
      int first_absent = -1;
      for (int k = 0; k < count; ++k) {
        const int c = columns[k];
        switch (ParseCell(fields[c], &values[k])) {
          case CellKind::kValue:
            ++num_present;
            if (first_present < 0) first_present = c;
            break;
          case CellKind::kMissing:
            if (first_absent < 0) first_absent = c;
            break;
          case CellKind::kInfinite:
            *error = CellError(name, line_number, c, header,
                               "infinite value " + Quote(fields[c]));
            return false;
          case CellKind::kInvalid:
            *error = CellError(name, line_number, c, header, "not a number: " + Quote(fields[c]));
            return false;
        }
      }
      if (num_present != 0 && num_present != count) {
        *error = CellError(name, line_number, first_absent, header,
                           "empty while " + Quote(header[first_present]) +
                               " of the same group has a value (all present or all empty)");
        return false;
      }
      *present = num_present == count;
      return true;
    };

    for (const MarkerColumns& marker : layout.markers) {
      const int count = layout.planar ? 2 : 3;
      double xyz[3] = {0.0, 0.0, 0.0};
      bool present = false;
      if (!parse_group(marker.column, count, xyz, &present)) return false;
      positions.push_back(present ? Eigen::Vector3d(xyz[0], xyz[1], xyz[2])
                                  : Eigen::Vector3d::Constant(std::nan("")));
    }
    std::optional<Controls> frame_controls;
    if (layout.throttle_column >= 0) {
      const int columns[2] = {layout.throttle_column, layout.steering_column};
      double values[2] = {0.0, 0.0};
      bool present = false;
      if (!parse_group(columns, 2, values, &present)) return false;
      if (present) frame_controls = Controls{values[0], values[1]};
    }
    controls.push_back(frame_controls);
  }
  if (in.bad()) {
    *error = name + ": read error after line " + std::to_string(line_number);
    return false;
  }
  if (!have_header) {
    *error = name + ": empty file (no header row)";
    return false;
  }
  if (times_s.empty()) {
    *error = name + ": the header has no data rows (at least one frame is required)";
    return false;
  }

  double rate_hz = 0.0;
  if (times_s.size() >= 2) {
    std::vector<double> steps_s(times_s.size() - 1);
    for (size_t i = 0; i + 1 < times_s.size(); ++i) steps_s[i] = times_s[i + 1] - times_s[i];
    const size_t middle = steps_s.size() / 2;
    std::nth_element(steps_s.begin(), steps_s.begin() + middle, steps_s.end());
    double median_s = steps_s[middle];
    if (steps_s.size() % 2 == 0) {
      const double lower = *std::max_element(steps_s.begin(), steps_s.begin() + middle);
      median_s = 0.5 * lower + 0.5 * median_s;
    }
    rate_hz = 1.0 / median_s;
    if (!std::isfinite(median_s) || !std::isfinite(rate_hz) || !(rate_hz > 0.0)) {
      std::ostringstream what;
      what << name << ": the median time step (" << median_s
           << " s) gives no finite capture rate";
      *error = what.str();
      return false;
    }
    rate_hz = SnapRate(rate_hz);
  }

  std::vector<std::string> labels;
  for (const MarkerColumns& marker : layout.markers) labels.push_back(marker.label);
  Recording out(std::move(labels), rate_hz);
  out.source_units = "m";
  out.planar = layout.planar;
  const int num_markers = out.num_markers();
  for (size_t f = 0; f < times_s.size(); ++f) {
    const int frame = out.AddFrame(times_s[f]);
    for (int m = 0; m < num_markers; ++m) {
      const Eigen::Vector3d& p = positions[f * static_cast<size_t>(num_markers) + m];
      if (std::isfinite(p.x())) out.SetPosition(frame, m, p);
    }
    if (controls[f]) out.SetControls(frame, *controls[f]);
  }
  *recording = std::move(out);
  return true;
}

bool ReadMarkerCsv(const std::string& path, Recording* recording, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = "cannot open '" + path + "' for reading";
    return false;
  }
  return ReadMarkerCsvFromStream(in, path, recording, error);
}

bool WriteMarkerCsv(const Recording& recording, const std::string& path, std::string* error) {
  if (recording.num_frames() == 0) {
    *error = "cannot write '" + path + "': the recording has no frames";
    return false;
  }
  std::set<std::string> seen_labels;
  for (const std::string& label : recording.labels()) {
    if (label.empty() || label.find_first_of("\r\n") != std::string::npos) {
      *error = "cannot write '" + path + "': marker label " + Quote(label) +
               " is empty or contains a line break";
      return false;
    }
    if (!seen_labels.insert(label).second) {
      *error = "cannot write '" + path + "': marker label " + Quote(label) +
               " appears twice (CSV columns would clash)";
      return false;
    }
  }
  for (int f = 0; f < recording.num_frames(); ++f) {
    const std::optional<Controls> c = recording.controls(f);
    if (c && !(std::isfinite(c->u_throttle) && std::isfinite(c->u_steering))) {
      *error = "cannot write '" + path + "': controls of frame " + std::to_string(f) +
               " are not finite";
      return false;
    }
    const double t = recording.time_s(f);
    if (!std::isfinite(t) || (f > 0 && !(t > recording.time_s(f - 1)))) {
      *error = "cannot write '" + path + "': time of frame " + std::to_string(f) +
               " is not finite or not after the previous frame's";
      return false;
    }
  }

  const bool planar = recording.planar;
  const int num_axes = planar ? 2 : 3;
  std::string text;
  text += kTimeColumn;
  for (const std::string& label : recording.labels()) {
    for (int a = 0; a < num_axes; ++a) {
      text += ',';
      text += HeaderField(label + kAxisSuffix[a]);
    }
  }
  if (recording.has_controls()) {
    text += ',';
    text += kThrottleColumn;
    text += ',';
    text += kSteeringColumn;
  }
  text += '\n';

  AtomicFileWriter writer(path);
  if (!writer.Open(error)) return false;
  std::ofstream& out = writer.stream();
  for (int f = 0; f < recording.num_frames(); ++f) {
    AppendDouble(recording.time_s(f), &text);
    for (int m = 0; m < recording.num_markers(); ++m) {
      const bool seen = recording.IsSeen(f, m);
      const Eigen::Vector3d& p = recording.Position(f, m);
      for (int a = 0; a < num_axes; ++a) {
        text += ',';
        if (seen) AppendDouble(p[a], &text);
      }
    }
    if (recording.has_controls()) {
      const std::optional<Controls> c = recording.controls(f);
      text += ',';
      if (c) AppendDouble(c->u_throttle, &text);
      text += ',';
      if (c) AppendDouble(c->u_steering, &text);
    }
    text += '\n';
    if (text.size() > (1u << 20)) {
      out << text;
      text.clear();
    }
  }
  out << text;
  return writer.Commit(error);
}

}  // namespace mocap
