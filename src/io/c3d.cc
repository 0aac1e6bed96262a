// C3D reader and writer from the public specification (C3D.ORG user guide):
// a 512-byte header block, a parameter section of group and parameter records,
// then the 3D point data (and interleaved analog samples), frame after frame.

#include "mocap/io/c3d.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <vector>

#include "mocap/io/atomic_file.h"

namespace mocap {
namespace {

constexpr size_t kBlockBytes = 512;
constexpr uint8_t kKey = 0x50;
constexpr int kTypeChar = -1;
constexpr int kTypeByte = 1;
constexpr int kTypeInt16 = 2;
constexpr int kTypeFloat = 4;
// Frames accepted when a frame holds no bytes at all (no points, no analog).
constexpr int64_t kMaxEmptyFrames = int64_t{1} << 20;

std::string Hex(unsigned value) {
  char text[16];
  std::snprintf(text, sizeof(text), "0x%02X", value);
  return text;
}

bool Fail(const std::string& name, const std::string& message, std::string* error) {
  if (error != nullptr) *error = name + ": " + message;
  return false;
}

std::string Upper(std::string text) {
  for (char& c : text) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return text;
}

std::string Lower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

// Trims spaces and NULs (C3D pads strings with either) on both sides.
std::string Trim(const std::string& text) {
  auto pad = [](char c) { return c == ' ' || c == '\0' || c == '\t' || c == '\r' || c == '\n'; };
  size_t begin = 0;
  size_t end = text.size();
  while (begin < end && pad(text[begin])) ++begin;
  while (end > begin && pad(text[end - 1])) --end;
  return text.substr(begin, end - begin);
}

// Metres per unit of POINT:UNITS, or 0 when the units are not known.
double MetresPerUnit(const std::string& units) {
  const std::string u = Lower(Trim(units));
  if (u == "mm") return 1e-3;
  if (u == "cm") return 1e-2;
  if (u == "m") return 1.0;
  return 0.0;
}

// ---------------------------------------------------------------------------
// Number encodings of the three processor types.
//   Intel: little-endian 16-bit integers, IEEE 754 single floats.
//   MIPS:  big-endian integers and IEEE floats.
//   DEC:   little-endian integers; VAX F floats stored as two little-endian
//          16-bit words, the word holding sign, exponent and high mantissa first.
// VAX F: sign s, 8-bit exponent e (bias 128), 23-bit fraction f, value
// (-1)^s * 0.1f (binary) * 2^(e - 128) = (-1)^s * (1 + f / 2^23) * 2^(e - 129);
// e = 0 is zero (s = 0) or a reserved operand (s = 1). 1.0 is bytes 80 40 00 00.
class ByteOrder {
 public:
  explicit ByteOrder(C3dProcessor processor) : processor_(processor) {}

  uint16_t U16(const uint8_t* p) const {
    if (processor_ == C3dProcessor::kMips) return static_cast<uint16_t>((p[0] << 8) | p[1]);
    return static_cast<uint16_t>(p[0] | (p[1] << 8));
  }
  int16_t I16(const uint8_t* p) const {
    const uint16_t u = U16(p);
    return u >= 0x8000 ? static_cast<int16_t>(static_cast<int32_t>(u) - 0x10000)
                       : static_cast<int16_t>(u);
  }
  double F32(const uint8_t* p) const {
    switch (processor_) {
      case C3dProcessor::kIntel: {
        const uint32_t bits = static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
                              (static_cast<uint32_t>(p[2]) << 16) |
                              (static_cast<uint32_t>(p[3]) << 24);
        return BitsToIeee(bits);
      }
      case C3dProcessor::kMips: {
        const uint32_t bits = (static_cast<uint32_t>(p[0]) << 24) |
                              (static_cast<uint32_t>(p[1]) << 16) |
                              (static_cast<uint32_t>(p[2]) << 8) | static_cast<uint32_t>(p[3]);
        return BitsToIeee(bits);
      }
      case C3dProcessor::kDec: {
        const uint32_t high = static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8);
        const uint32_t low = static_cast<uint32_t>(p[2]) | (static_cast<uint32_t>(p[3]) << 8);
        const uint32_t bits = (high << 16) | low;
        const int sign = static_cast<int>(bits >> 31);
        const int exponent = static_cast<int>((bits >> 23) & 0xFF);
        const uint32_t fraction = bits & 0x7FFFFF;
        if (exponent == 0) {
          return sign == 0 ? 0.0 : std::numeric_limits<double>::quiet_NaN();
        }
        const double magnitude =
            std::ldexp(1.0 + static_cast<double>(fraction) / 8388608.0, exponent - 129);
        return sign ? -magnitude : magnitude;
      }
    }
    return std::numeric_limits<double>::quiet_NaN();
  }

  void PutU16(uint16_t value, uint8_t* p) const {
    if (processor_ == C3dProcessor::kMips) {
      p[0] = static_cast<uint8_t>(value >> 8);
      p[1] = static_cast<uint8_t>(value & 0xFF);
    } else {
      p[0] = static_cast<uint8_t>(value & 0xFF);
      p[1] = static_cast<uint8_t>(value >> 8);
    }
  }
  void PutI16(int value, uint8_t* p) const { PutU16(static_cast<uint16_t>(value & 0xFFFF), p); }

  // False when the value cannot be represented (VAX F has a smaller range than
  // IEEE single; non-finite values have no VAX encoding).
  bool PutF32(float value, uint8_t* p) const {
    switch (processor_) {
      case C3dProcessor::kIntel:
      case C3dProcessor::kMips: {
        uint32_t bits;
        std::memcpy(&bits, &value, sizeof(bits));
        if (processor_ == C3dProcessor::kIntel) {
          for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(bits >> (8 * i));
        } else {
          for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(bits >> (8 * (3 - i)));
        }
        return true;
      }
      case C3dProcessor::kDec: {
        if (!std::isfinite(value)) return false;
        uint32_t bits = 0;
        if (value != 0.0f) {
          int exponent = 0;
          const double fraction = std::frexp(std::fabs(static_cast<double>(value)), &exponent);
          // value = fraction * 2^exponent, fraction in [0.5, 1): VAX exponent = exponent + 128.
          const int vax_exponent = exponent + 128;
          if (vax_exponent > 255) return false;
          if (vax_exponent >= 1) {
            const uint32_t mantissa = static_cast<uint32_t>(
                std::llround(fraction * 16777216.0) - 8388608);  // drop the hidden bit
            bits = (static_cast<uint32_t>(vax_exponent) << 23) | (mantissa & 0x7FFFFF);
            if (value < 0.0f) bits |= 0x80000000u;
          }  // else: below the VAX range, flushed to zero
        }
        const uint16_t high = static_cast<uint16_t>(bits >> 16);
        const uint16_t low = static_cast<uint16_t>(bits & 0xFFFF);
        p[0] = static_cast<uint8_t>(high & 0xFF);
        p[1] = static_cast<uint8_t>(high >> 8);
        p[2] = static_cast<uint8_t>(low & 0xFF);
        p[3] = static_cast<uint8_t>(low >> 8);
        return true;
      }
    }
    return false;
  }

 private:
  static double BitsToIeee(uint32_t bits) {
    float value;
    std::memcpy(&value, &bits, sizeof(value));
    return static_cast<double>(value);
  }

  C3dProcessor processor_;
};

// ---------------------------------------------------------------------------
// What the reader recovered from: warnings, each naming the file.

class Diagnostics {
 public:
  explicit Diagnostics(const std::string& file) : file_(file) {}
  const std::string& file() const { return file_; }
  void Warn(const std::string& message) { warnings_.push_back(file_ + ": " + message); }
  std::vector<std::string> TakeWarnings() { return std::move(warnings_); }

 private:
  const std::string& file_;
  std::vector<std::string> warnings_;
};

std::string N(uint64_t value) { return std::to_string(value); }

// ---------------------------------------------------------------------------
// Parameter section.

struct Parameter {
  std::string group;  // upper case
  std::string name;   // upper case
  int type = 0;       // -1 char, 1 byte, 2 int16, 4 float
  std::vector<int> dimensions;
  const uint8_t* data = nullptr;
  size_t num_bytes = 0;
  size_t offset = 0;  // file offset of the record

  std::string FullName() const { return group + ":" + name; }
  size_t NumElements() const {
    size_t count = 1;
    for (int d : dimensions) count *= static_cast<size_t>(d);
    return count;
  }
};

class ParameterSet {
 public:
  const Parameter* Find(const std::string& group, const std::string& name) const {
    auto it = index_.find(group + ":" + name);
    return it == index_.end() ? nullptr : &parameters_[it->second];
  }
  // " (the parameter records were read only up to offset X)" when the walk stopped
  // at a record it could not trust, for messages about a missing parameter; else "".
  std::string StopNote() const {
    return stopped_at_ == 0 ? std::string()
                            : " (the parameter records were read only up to offset " +
                                  N(stopped_at_) + ")";
  }

  std::vector<Parameter> parameters_;
  std::map<std::string, size_t> index_;
  size_t stopped_at_ = 0;  // offset of the record the walk stopped at; 0: it did not stop early
};

// Where the parameter records may lie. `end` is where the parameter header's
// block count ends the section (for a count of 0, where header word 9 puts the
// data). `data_start` is the file offset at which header word 9 puts the point
// data when that lies beyond `end`, else `end`: records that run past `end` are
// read on up to there (writers that got the block count wrong), never into the data.
struct ParameterExtent {
  size_t begin = 0;  // the first record: 4 bytes after the parameter header's start
  size_t end = 0;
  size_t data_start = 0;
  int blocks = 0;  // the parameter header's block count
};

// A record that the walk ignored or stopped at, reported once the group names are known.
struct RecordNote {
  size_t offset = 0;
  int id = 0;        // the record's group id (negative: a group record)
  std::string name;  // empty when the name cannot be read
  std::string problem;
};

std::string DescribeRecord(const RecordNote& note, const std::map<int, std::string>& groups) {
  const std::string at = " at offset " + N(note.offset);
  if (note.name.empty()) return "parameter record" + at;
  if (note.id < 0) return "group '" + note.name + "'" + at;
  auto group = groups.find(note.id);
  if (note.id > 0 && group != groups.end()) {
    return "parameter " + group->second + ":" + note.name + at;
  }
  return "record '" + note.name + "' (group id " + std::to_string(note.id) + ")" + at;
}

// Type, dimensions and data of a parameter record whose body starts at `body`
// and ends at `record_end`. False with *problem when they do not fit the record.
bool ReadParameterBody(const uint8_t* data, size_t body, size_t record_end, Parameter* parameter,
                       std::string* problem) {
  if (body + 2 > record_end) {
    *problem = "is truncated before its type and dimension count";
    return false;
  }
  parameter->type = static_cast<int8_t>(data[body]);
  if (parameter->type != kTypeChar && parameter->type != kTypeByte &&
      parameter->type != kTypeInt16 && parameter->type != kTypeFloat) {
    *problem = "has invalid data type " + std::to_string(parameter->type) +
               " (expected -1, 1, 2 or 4)";
    return false;
  }
  const int num_dimensions = static_cast<int8_t>(data[body + 1]);
  if (num_dimensions < 0 || num_dimensions > 7) {
    *problem = "has invalid dimension count " + std::to_string(num_dimensions) +
               " (expected 0 to 7)";
    return false;
  }
  const size_t dims_pos = body + 2;
  if (dims_pos + static_cast<size_t>(num_dimensions) > record_end) {
    *problem = "has dimensions that run past the end of its record";
    return false;
  }
  for (int d = 0; d < num_dimensions; ++d) parameter->dimensions.push_back(data[dims_pos + d]);
  // At most 255^7 elements of 4 bytes: fits in 64 bits.
  const uint64_t num_bytes = static_cast<uint64_t>(std::abs(parameter->type)) *
                             static_cast<uint64_t>(parameter->NumElements());
  const size_t data_pos = dims_pos + static_cast<size_t>(num_dimensions);
  if (num_bytes > record_end - data_pos) {
    *problem = "states " + N(num_bytes) + " data bytes at offset " + N(data_pos) +
               ", which run past the end of its record (offset " + N(record_end) + ")";
    return false;
  }
  parameter->data = data + data_pos;
  parameter->num_bytes = static_cast<size_t>(num_bytes);
  return true;
}

// Walks the group and parameter records from extent.begin. A record whose name
// and offset field do not fit the section stops the walk before it; one whose
// offset to the next record is invalid or points outside the section is read as
// far as the section holds it and ends the walk: what follows cannot be found.
// A record whose link holds but whose contents are inconsistent (group id 0, a
// bad type or dimension count, data running past the record) is ignored and the
// walk goes on. Each such record is warned about with its offset.
void ParseParameters(const uint8_t* data, const ParameterExtent& extent, const ByteOrder& order,
                     Diagnostics* diagnostics, ParameterSet* set) {
  struct Pending {
    int group_id;
    Parameter parameter;
  };
  std::map<int, std::string> group_names;
  std::vector<Pending> pending;
  std::vector<RecordNote> notes;
  size_t limit = extent.end;
  // Whether a record may reach `offset`: inside the section, or up to the data start.
  auto within = [&](size_t offset) { return offset <= limit || offset <= extent.data_start; };
  // Moves the limit to the data start the first time a record reaches past the block count.
  auto extend_to = [&](size_t offset, size_t record, int id, const std::string& name) {
    if (offset <= limit) return;
    notes.push_back({record, id, name,
                     "reaches offset " + N(offset) + ", past the end of the parameter section as "
                     "the parameter header's block count gives it (" + N(extent.blocks) +
                     " blocks, ending at offset " + N(extent.end) + "); the records are read on "
                     "up to the data section at offset " + N(extent.data_start) +
                     " (header word 9)"});
    limit = extent.data_start;
  };
  // Ends the walk at a record whose link cannot be trusted (`read`: its contents were read).
  auto stop = [&](size_t record, int id, const std::string& name, const std::string& problem,
                  bool read) {
    notes.push_back({record, id, name,
                     problem + (read ? "; the walk over the parameter records ends with this one"
                                     : "; the walk over the parameter records ends before it")});
    set->stopped_at_ = record;
  };
  size_t pos = extent.begin;
  while (true) {
    if (pos + 2 > limit) {
      // The section's end by the block count; records may go on up to the data start.
      if (pos + 2 > extent.data_start || data[pos] == 0) break;
      extend_to(pos + 2, pos, 0, "");
    }
    const int name_length_signed = static_cast<int8_t>(data[pos]);
    if (name_length_signed == 0) break;  // end of the parameter records
    const size_t name_length = static_cast<size_t>(std::abs(name_length_signed));
    const int id = static_cast<int8_t>(data[pos + 1]);
    const size_t offset_pos = pos + 2 + name_length;
    if (!within(offset_pos + 2)) {
      stop(pos, id, "",
           "is truncated: its name (" + N(name_length) + " bytes) and offset field run past the "
           "end of the parameter section at offset " + N(std::max(limit, extent.data_start)),
           false);
      break;
    }
    const std::string name =
        Upper(std::string(reinterpret_cast<const char*>(data + pos + 2), name_length));
    extend_to(offset_pos + 2, pos, id, name);
    const int next = order.I16(data + offset_pos);
    const bool last = next == 0;
    // A record whose link is broken is read as far as the section holds it, and ends the walk.
    std::string broken_link;
    size_t record_end = limit;
    if (!last && next < 2) {
      broken_link = "has an invalid offset to the next record (" + std::to_string(next) +
                    ", at offset " + N(offset_pos) + ")";
    } else if (!last && !within(offset_pos + static_cast<size_t>(next))) {
      broken_link = "has an offset to the next record (" + std::to_string(next) +
                    ") that points to offset " + N(offset_pos + static_cast<size_t>(next)) +
                    ", outside the parameter section (which ends at offset " +
                    N(std::max(limit, extent.data_start)) + ")";
    } else if (!last) {
      record_end = offset_pos + static_cast<size_t>(next);
      extend_to(record_end, pos, id, name);
    }
    const size_t body = offset_pos + 2;
    if (id == 0) {
      notes.push_back({pos, id, name, "has group id 0 (negative for a group, positive for a "
                                      "parameter): ignored"});
    } else if (id < 0) {
      group_names.emplace(-id, name);  // the first definition of an id wins
    } else {
      Parameter parameter;
      parameter.name = name;
      parameter.offset = pos;
      std::string problem;
      if (ReadParameterBody(data, body, record_end, &parameter, &problem)) {
        pending.push_back({id, std::move(parameter)});
      } else {
        notes.push_back({pos, id, name, problem + ": ignored"});
      }
    }
    if (!broken_link.empty()) {
      stop(pos, id, name, broken_link, true);
      break;
    }
    if (last) break;
    pos = record_end;
  }
  std::map<int, std::pair<int, size_t>> orphans;  // group id -> parameters, first offset
  for (Pending& p : pending) {
    auto it = group_names.find(p.group_id);
    if (it == group_names.end()) {
      auto orphan = orphans.emplace(p.group_id, std::make_pair(0, p.parameter.offset)).first;
      ++orphan->second.first;
      continue;
    }
    p.parameter.group = it->second;
    const std::string key = p.parameter.FullName();
    if (set->index_.count(key)) continue;  // the first definition wins
    set->index_[key] = set->parameters_.size();
    set->parameters_.push_back(std::move(p.parameter));
  }
  for (const RecordNote& note : notes) {
    diagnostics->Warn(DescribeRecord(note, group_names) + " " + note.problem);
  }
  for (const auto& [id, count] : orphans) {
    diagnostics->Warn(std::to_string(count.first) + " parameter(s) of group id " +
                      std::to_string(id) + " (the first at offset " + N(count.second) +
                      ") have no group record" + set->StopNote() + ": ignored");
  }
}

// The i-th element of a numeric parameter as a double (int16 signed, byte unsigned).
double NumberAt(const Parameter& p, size_t i, const ByteOrder& order) {
  switch (p.type) {
    case kTypeByte:
      return p.data[i];
    case kTypeInt16:
      return order.I16(p.data + 2 * i);
    case kTypeFloat:
      return order.F32(p.data + 4 * i);
    default:
      return std::numeric_limits<double>::quiet_NaN();
  }
}

// "parameter X:Y at offset N is a character string, expected a number", or "... has no value".
std::string NotANumber(const Parameter& p) {
  return "parameter " + p.FullName() + " at offset " + N(p.offset) +
         (p.type == kTypeChar ? " is a character string, expected a number" : " has no value");
}

// A count (frames, points, blocks): int16 read as unsigned 0..65535 (the
// specification's way past 32767), byte 0..255, or a float holding an integer.
// False with *problem (naming the parameter and its offset) when it is none.
bool CountAt(const Parameter& p, size_t i, const ByteOrder& order, int64_t* value,
             std::string* problem) {
  if (p.type == kTypeChar || i >= p.NumElements()) {
    *problem = NotANumber(p);
    return false;
  }
  if (p.type == kTypeInt16) {
    *value = order.U16(p.data + 2 * i);
    return true;
  }
  const double number = NumberAt(p, i, order);
  if (!std::isfinite(number) || number < 0 || number > 4294967295.0 ||
      number != std::floor(number)) {
    std::ostringstream text;
    text << "parameter " << p.FullName() << " at offset " << p.offset << " = " << number
         << " is not a valid count";
    *problem = text.str();
    return false;
  }
  *value = static_cast<int64_t>(number);
  return true;
}

bool NumberParam(const Parameter& p, const ByteOrder& order, double* value, std::string* problem) {
  if (p.type == kTypeChar || p.NumElements() == 0) {
    *problem = NotANumber(p);
    return false;
  }
  *value = NumberAt(p, 0, order);
  return true;
}

// Character parameter as strings: the first dimension is the string length,
// the others count the strings (Fortran order). Not trimmed. False with
// *problem (naming the parameter and its offset) when it is not text.
bool Strings(const Parameter& p, std::vector<std::string>* out, std::string* problem) {
  out->clear();
  if (p.type != kTypeChar) {
    *problem = "parameter " + p.FullName() + " at offset " + N(p.offset) +
               " is not a character string (type " + std::to_string(p.type) + ")";
    return false;
  }
  if (p.dimensions.empty()) {
    out->emplace_back(reinterpret_cast<const char*>(p.data), p.num_bytes);
    return true;
  }
  const size_t length = static_cast<size_t>(p.dimensions[0]);
  const size_t count = length == 0 ? 0 : p.num_bytes / length;
  if (length == 0) {
    // Strings of length zero hold no bytes, so their count is not bounded by
    // the file size: up to 255^6 from the dimensions alone. No C3D count
    // (points, analog channels) exceeds 65535, so a larger one is refused.
    constexpr size_t kMaxEmptyStrings = 65535;
    size_t strings = 1;
    for (size_t d = 1; d < p.dimensions.size(); ++d) {
      strings *= static_cast<size_t>(p.dimensions[d]);
      if (strings > kMaxEmptyStrings) {
        *problem = "parameter " + p.FullName() + " at offset " + N(p.offset) +
                   " declares more than " + N(kMaxEmptyStrings) + " strings of length 0";
        return false;
      }
    }
    out->assign(strings, std::string());
    return true;
  }
  for (size_t i = 0; i < count; ++i) {
    out->emplace_back(reinterpret_cast<const char*>(p.data + i * length), length);
  }
  return true;
}

// ---------------------------------------------------------------------------
// Reader.

// One of the values needed to locate the point data (POINT:USED, SCALE, RATE,
// DATA_START) and its equivalent in the header.
struct NeededValue {
  const char* parameter;     // in the POINT group
  bool count;                // read as a count (CountAt), else as a number
  const char* header_field;  // "header word 2"
  double header_value;
  const char* prefix;  // how a value is shown: prefix, value, suffix ("block 8", "30 Hz")
  const char* suffix;
  // "" when a value is valid, else why not (" is not a positive finite frame rate").
  std::function<std::string(double)> invalid;
  // Whether a valid header value and a valid parameter value disagree.
  std::function<bool(double, double)> differ = [](double a, double b) { return a != b; };
};

// The parameter's value when it holds a valid one, else the header's: a missing
// parameter is listed in *from_header (for one warning), an invalid one warned
// about. Both valid and different: the parameter's, with a warning. Neither
// valid: false, with *error naming both.
bool ChooseNeeded(const NeededValue& v, const ParameterSet& parameters, const ByteOrder& order,
                  Diagnostics* diagnostics, std::vector<std::string>* from_header, double* value,
                  std::string* error) {
  const std::string name = std::string("POINT:") + v.parameter;
  auto show = [&](double x) {
    std::ostringstream text;
    text << v.prefix << x << v.suffix;
    return text.str();
  };
  const std::string header_text = std::string(v.header_field) + " = " + show(v.header_value);
  const std::string header_problem = v.invalid(v.header_value);
  std::string problem;  // why the parameter's value cannot be used
  const Parameter* p = parameters.Find("POINT", v.parameter);
  if (p == nullptr) {
    problem = name + " is missing" + parameters.StopNote();
  } else {
    double x = 0.0;
    int64_t count = 0;
    const bool read = v.count ? CountAt(*p, 0, order, &count, &problem)
                              : NumberParam(*p, order, &x, &problem);
    if (v.count) x = static_cast<double>(count);
    if (read) {
      problem = v.invalid(x);
      if (problem.empty()) {
        if (header_problem.empty() && v.differ(v.header_value, x)) {
          diagnostics->Warn(header_text + " disagrees with " + name + " = " + show(x) + ": " +
                            name + " is used");
        }
        *value = x;
        return true;
      }
      problem = name + " = " + show(x) + problem;
    }
  }
  if (!header_problem.empty()) {
    return Fail(diagnostics->file(),
                problem + ", and " + header_text + header_problem +
                    ": the point data cannot be located",
                error);
  }
  if (p == nullptr) {
    from_header->push_back(name + " (" + header_text + ")");
  } else {
    diagnostics->Warn(problem + "; " + header_text + " is used instead");
  }
  *value = v.header_value;
  return true;
}

// Gives the points without a label "point<number>" (a longer name when a label of
// the file is already that) and repeated labels deterministic unique names: the
// first point with a label keeps it, a later one gets "<label>_2", "_3", ... (the
// first that is neither a label of the file nor a name given before), with a warning.
void NameAndMakeUnique(std::vector<std::string>* labels, Diagnostics* diagnostics) {
  const std::set<std::string> in_file(labels->begin(), labels->end());
  std::set<std::string> taken;
  std::map<std::string, int> next_suffix;  // per label, the suffix to try next (from 2)
  auto unused = [&](const std::string& label) {
    int& k = next_suffix.emplace(label, 2).first->second;
    std::string candidate = label + "_" + std::to_string(k++);
    while (in_file.count(candidate) || taken.count(candidate)) {
      candidate = label + "_" + std::to_string(k++);
    }
    return candidate;
  };
  for (size_t i = 0; i < labels->size(); ++i) {
    std::string& label = (*labels)[i];
    if (!label.empty()) continue;
    label = "point" + N(i + 1);
    if (in_file.count(label)) label = unused(label);
  }
  std::map<std::string, size_t> first_point;
  for (size_t i = 0; i < labels->size(); ++i) {
    std::string& label = (*labels)[i];
    const size_t first = first_point.emplace(label, i).first->second;
    if (taken.insert(label).second) continue;
    const std::string renamed = unused(label);
    diagnostics->Warn("point " + N(i + 1) + " repeats the label '" + label + "' of point " +
                      N(first + 1) + " in POINT:LABELS: read as '" + renamed + "'");
    taken.insert(renamed);
    label = renamed;
  }
}

bool Parse(const uint8_t* data, size_t size, const std::string& file, Recording* recording,
           C3dFileInfo* info, std::string* error) {
  if (size == 0) return Fail(file, "file is empty (a C3D file starts with a 512-byte header)", error);
  if (size < kBlockBytes) {
    return Fail(file, "truncated header: the file has " + N(size) +
                          " bytes, the C3D header block alone needs 512",
                error);
  }
  if (data[1] != kKey) {
    return Fail(file, "byte 2 of the header (offset 1) is " + Hex(data[1]) +
                          ", expected the C3D key 0x50: not a C3D file",
                error);
  }
  const int parameter_block = data[0];
  if (parameter_block == 0) {
    return Fail(file, "header byte 1 (offset 0), the parameter section's block number, is 0", error);
  }
  const size_t parameter_offset = static_cast<size_t>(parameter_block - 1) * kBlockBytes;
  if (parameter_offset + 4 > size) {
    return Fail(file, "the header's parameter block pointer (block " +
                          std::to_string(parameter_block) + ", offset " + N(parameter_offset) +
                          ") points past the end of the file (" + N(size) + " bytes)",
                error);
  }
  const int parameter_block_count = data[parameter_offset + 2];
  const int processor_byte = data[parameter_offset + 3];
  if (processor_byte != 84 && processor_byte != 85 && processor_byte != 86) {
    return Fail(file, "unknown processor type " + std::to_string(processor_byte) + " at offset " +
                          N(parameter_offset + 3) + " (expected 84 Intel, 85 DEC or 86 MIPS)",
                error);
  }
  const C3dProcessor processor = static_cast<C3dProcessor>(processor_byte);
  const ByteOrder order(processor);
  Diagnostics diagnostics(file);

  // Header words (1-based word w at offset 2 (w - 1)).
  auto word = [&](int w) { return order.U16(data + 2 * (w - 1)); };
  const int header_points = word(2);
  const int header_analog_values = word(3);
  const int header_first = word(4);
  const int header_last = word(5);
  const double header_scale = order.F32(data + 12);
  const int header_data_start = word(9);
  const int header_analog_per_frame = word(10);
  const double header_rate = order.F32(data + 20);

  // Where the parameter records may lie (ParameterExtent).
  const uint64_t header_data_offset =
      static_cast<uint64_t>(std::max(header_data_start, 1) - 1) * kBlockBytes;
  const bool header_locates_data =
      header_data_start > parameter_block && header_data_offset <= size;
  ParameterExtent extent;
  extent.begin = parameter_offset + 4;
  extent.blocks = parameter_block_count;
  const std::string parameter_header = "the parameter header at offset " + N(parameter_offset);
  if (parameter_block_count == 0) {
    extent.end = header_locates_data ? static_cast<size_t>(header_data_offset) : size;
    diagnostics.Warn(parameter_header + " gives 0 parameter blocks; the section is taken to " +
                     (header_locates_data
                          ? "end where header word 9 puts the data (block " +
                                std::to_string(header_data_start) + ", offset " +
                                N(header_data_offset) + ")"
                          : "run to the end of the file (header word 9 = " +
                                std::to_string(header_data_start) + " does not locate the data)"));
  } else {
    extent.end = parameter_offset + static_cast<size_t>(parameter_block_count) * kBlockBytes;
    if (extent.end > size) {
      diagnostics.Warn(parameter_header + " gives " + std::to_string(parameter_block_count) +
                       " parameter blocks, ending at offset " + N(extent.end) +
                       ", past the end of the file (" + N(size) +
                       " bytes): the parameter section is truncated");
      extent.end = size;
    }
  }
  extent.data_start = header_locates_data && header_data_offset > extent.end
                          ? static_cast<size_t>(header_data_offset)
                          : extent.end;
  ParameterSet parameters;
  ParseParameters(data, extent, order, &diagnostics, &parameters);

  // The values that locate the points: the parameters', else the header's.
  std::vector<std::string> from_header;
  double value = 0.0;
  if (!ChooseNeeded({"USED", true, "header word 2", static_cast<double>(header_points), "", "",
                     [](double x) { return x > 65535 ? std::string(" exceeds 65535") : ""; }},
                    parameters, order, &diagnostics, &from_header, &value, error)) {
    return false;
  }
  const int64_t num_points = static_cast<int64_t>(value);
  if (!ChooseNeeded({"SCALE", false, "header words 7-8", header_scale, "", "",
                     [](double x) {
                       return std::isfinite(x) && x != 0.0
                                  ? std::string()
                                  : " is invalid (negative = float data, positive = scale of "
                                    "int16 data; it cannot be 0 or non-finite)";
                     },
                     // Float data use the sign only (their values are in POINT:UNITS).
                     [](double a, double b) {
                       return (a < 0.0) != (b < 0.0) || (b > 0.0 && a != b);
                     }},
                    parameters, order, &diagnostics, &from_header, &value, error)) {
    return false;
  }
  const double scale = value;
  const bool float_storage = scale < 0.0;
  if (!ChooseNeeded({"RATE", false, "header words 11-12", header_rate, "", " Hz",
                     [](double x) {
                       return std::isfinite(x) && x > 0.0
                                  ? std::string()
                                  : " is not a positive finite frame rate";
                     }},
                    parameters, order, &diagnostics, &from_header, &value, error)) {
    return false;
  }
  const double rate_hz = value;
  if (!ChooseNeeded({"DATA_START", true, "header word 9", static_cast<double>(header_data_start),
                     "block ", "",
                     [&](double x) {
                       if (x <= parameter_block) {
                         return " is not after the parameter section (which starts at block " +
                                std::to_string(parameter_block) + ")";
                       }
                       const double offset = (x - 1) * kBlockBytes;
                       if (offset > static_cast<double>(size)) {
                         return " (offset " + N(static_cast<uint64_t>(offset)) +
                                ") is past the end of the file (" + N(size) + " bytes)";
                       }
                       return std::string();
                     }},
                    parameters, order, &diagnostics, &from_header, &value, error)) {
    return false;
  }
  const int64_t data_start = static_cast<int64_t>(value);
  if (!from_header.empty()) {
    std::string list;
    for (const std::string& item : from_header) list += (list.empty() ? "" : ", ") + item;
    diagnostics.Warn("no parameter gives " + list + parameters.StopNote() +
                     ": read from the header");
  }
  const uint64_t data_offset = static_cast<uint64_t>(data_start - 1) * kBlockBytes;
  if (parameter_block_count > 0 && data_start < parameter_block + parameter_block_count) {
    diagnostics.Warn("the point data start at block " + std::to_string(data_start) +
                     ", inside the parameter section (blocks " + std::to_string(parameter_block) +
                     " to " + std::to_string(parameter_block + parameter_block_count - 1) +
                     " by " + parameter_header + ")");
  }

  // Analog samples stored after each frame's points: ANALOG:USED channels times
  // ANALOG:RATE / POINT:RATE samples; the header's word 3 gives their number
  // where those parameters do not.
  int64_t analog_channels = 0;
  double analog_rate_hz = 0.0;
  int64_t analog_per_frame = 0;
  uint64_t analog_values = static_cast<uint64_t>(header_analog_values);
  std::string analog_problem;  // why ANALOG:USED and ANALOG:RATE cannot give the number
  if (const Parameter* analog_used = parameters.Find("ANALOG", "USED")) {
    if (CountAt(*analog_used, 0, order, &analog_channels, &analog_problem) && analog_channels > 0) {
      if (const Parameter* p = parameters.Find("ANALOG", "RATE")) {
        if (NumberParam(*p, order, &analog_rate_hz, &analog_problem)) {
          const double ratio = analog_rate_hz / rate_hz;
          const double rounded = std::round(ratio);
          if (std::isfinite(ratio) && rounded >= 1.0 && rounded <= 65535.0 &&
              std::fabs(ratio - rounded) <= 1e-3 * rounded) {
            analog_per_frame = static_cast<int64_t>(rounded);
          } else {
            std::ostringstream text;
            text << "ANALOG:RATE = " << analog_rate_hz << " Hz is not a whole multiple of "
                 << "POINT:RATE = " << rate_hz << " Hz";
            analog_problem = text.str();
          }
        }
      } else if (header_analog_per_frame > 0) {
        analog_per_frame = header_analog_per_frame;
        analog_rate_hz = rate_hz * static_cast<double>(analog_per_frame);
      } else {
        analog_problem = "ANALOG:USED = " + std::to_string(analog_channels) +
                         " but ANALOG:RATE is missing and header word 10 is 0";
      }
    }
    if (analog_problem.empty()) {
      const uint64_t from_parameters =
          static_cast<uint64_t>(analog_channels) * static_cast<uint64_t>(analog_per_frame);
      if (from_parameters != analog_values) {
        diagnostics.Warn("header word 3 = " + N(analog_values) +
                         " analog samples per frame disagrees with ANALOG:USED and ANALOG:RATE (" +
                         N(from_parameters) + "): " + N(from_parameters) + " are used");
      }
      analog_values = from_parameters;
    } else if (analog_values == 0 && analog_channels > 0) {
      return Fail(file, analog_problem + ", and header word 3 is 0: the size of a frame "
                                         "cannot be had",
                  error);
    } else {
      diagnostics.Warn(analog_problem + "; header word 3 = " + N(analog_values) +
                       " analog samples per frame is used instead");
      analog_channels = 0;
      analog_rate_hz = 0.0;
      analog_per_frame = 0;
    }
  }

  const uint64_t word_bytes = float_storage ? 4 : 2;
  const uint64_t point_bytes = static_cast<uint64_t>(num_points) * 4 * word_bytes;
  const uint64_t frame_bytes = point_bytes + analog_values * word_bytes;
  const uint64_t available = size - data_offset;
  auto fits = [&](int64_t frames) {
    if (frame_bytes == 0) return frames <= kMaxEmptyFrames;
    return static_cast<uint64_t>(frames) <= available / frame_bytes;
  };

  // Frame count: POINT:FRAMES, else the header's first..last.
  const int64_t header_frames =
      header_last >= header_first ? static_cast<int64_t>(header_last - header_first + 1) : 0;
  const std::string header_frames_text = "header words 4-5 (frames " +
                                         std::to_string(header_first) + ".." +
                                         std::to_string(header_last) + ")";
  int64_t num_frames = header_frames;
  std::string frames_source = header_frames_text;
  bool frames_is_16bit = true;
  const Parameter* frames_param = parameters.Find("POINT", "FRAMES");
  if (frames_param != nullptr) {
    std::string problem;
    if (CountAt(*frames_param, 0, order, &num_frames, &problem)) {
      frames_is_16bit = frames_param->type != kTypeFloat;
      frames_source = "POINT:FRAMES";
    } else {
      diagnostics.Warn(problem + "; " + header_frames_text + " are used instead");
      num_frames = header_frames;
    }
  }
  const int64_t stated_frames = num_frames;
  int64_t first_frame = header_first;
  // TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD: 32-bit frame numbers as two 16-bit words.
  int64_t trial_start = -1;
  int64_t trial_end = -1;
  int64_t trial_frames = -1;
  const Parameter* start_field = parameters.Find("TRIAL", "ACTUAL_START_FIELD");
  const Parameter* end_field = parameters.Find("TRIAL", "ACTUAL_END_FIELD");
  if (start_field != nullptr && end_field != nullptr && start_field->type == kTypeInt16 &&
      end_field->type == kTypeInt16 && start_field->NumElements() >= 1 &&
      end_field->NumElements() >= 1) {
    auto field = [&](const Parameter& p) {
      int64_t value = order.U16(p.data);
      if (p.NumElements() >= 2) value += int64_t{65536} * order.U16(p.data + 2);
      return value;
    };
    const int64_t start = field(*start_field);
    const int64_t end = field(*end_field);
    if (end >= start) {
      trial_start = start;
      trial_end = end;
      trial_frames = end - start + 1;
    }
  }
  if (frames_is_16bit && fits(num_frames) && frame_bytes > 0) {
    // A 16-bit count cannot describe more than 65535 frames: take a larger
    // count from the header or the TRIAL fields when the file holds it (which
    // says nothing when a frame has no bytes: no points and no analog data).
    if (header_frames > num_frames && fits(header_frames)) num_frames = header_frames;
    if (trial_frames > num_frames && fits(trial_frames)) num_frames = trial_frames;
  }
  const std::string do_not_fit =
      " of " + N(frame_bytes) + " bytes (" + N(num_points) + " points, " + N(analog_values) +
      " analog values) from offset " + N(data_offset) + " do not fit in the file (" + N(size) +
      " bytes)";
  if (!fits(num_frames) && header_frames > 0 && header_frames != num_frames &&
      fits(header_frames)) {
    // The header and the parameters disagree, and only the header describes the file.
    diagnostics.Warn(frames_source + " gives " + N(num_frames) + " frames, but " + N(num_frames) +
                     " frames" + do_not_fit +
                     "; the " + N(header_frames) + " frames of " + header_frames_text +
                     " do, and are read");
    num_frames = header_frames;
  } else if (num_frames != stated_frames && frames_param != nullptr && stated_frames < 65535) {
    // (65535 is the specification's way of saying "more than a 16-bit count holds".)
    diagnostics.Warn("POINT:FRAMES = " + N(stated_frames) + " is less than the " + N(num_frames) +
                     " frames that " +
                     (num_frames == trial_frames ? std::string("TRIAL:ACTUAL_START_FIELD/END_FIELD")
                                                 : header_frames_text) +
                     " give and the file holds: " + N(num_frames) + " are read");
  } else if (header_frames != num_frames && num_frames == stated_frames &&
             header_first + num_frames - 1 <= 65535 && frames_param != nullptr &&
             !(trial_frames == num_frames && trial_end > 65535)) {
    // (Frames that the TRIAL fields number past 65535 cannot be described by the
    // 16-bit header words.)
    diagnostics.Warn(header_frames_text + " disagree with POINT:FRAMES = " + N(num_frames) +
                     ": POINT:FRAMES is used");
  }
  if (trial_frames == num_frames && trial_start >= 0 &&
      trial_start <= std::numeric_limits<int>::max()) {
    first_frame = trial_start;
  }
  if (!fits(num_frames) || num_frames > std::numeric_limits<int>::max()) {
    return Fail(file, N(num_frames) + " frames" + do_not_fit +
                          ": the data section is truncated or POINT:FRAMES is wrong",
                error);
  }
  // The header's 16-bit first and last frame against the 32-bit TRIAL fields. A last
  // frame past 65535 does not fit in the header, where writers then put 1..65535 (or
  // 65535 twice): no disagreement.
  if (trial_start >= 0 && trial_end <= 65535) {
    const bool trial_read = first_frame == trial_start && num_frames == trial_frames;
    const std::string outcome =
        trial_read ? std::string()
                   : "; the TRIAL fields give " + N(trial_frames) + " frames, not the " +
                         N(num_frames) + " read, and are not used (the frames are numbered "
                         "from header word 4)";
    if (header_first != trial_start) {
      diagnostics.Warn("header word 4 (first frame) = " + N(header_first) +
                       " disagrees with TRIAL:ACTUAL_START_FIELD = " + N(trial_start) +
                       (trial_read ? ": TRIAL:ACTUAL_START_FIELD is used" : outcome));
    }
    if (header_last != trial_end) {
      diagnostics.Warn("header word 5 (last frame) = " + N(header_last) +
                       " disagrees with TRIAL:ACTUAL_END_FIELD = " + N(trial_end) +
                       (trial_read ? ": TRIAL:ACTUAL_END_FIELD is used" : outcome));
    }
  }

  // Labels: POINT:LABELS, then LABELS2, LABELS3, ... until POINT:USED are known.
  std::vector<std::string> labels;
  for (int k = 1; static_cast<int64_t>(labels.size()) < num_points; ++k) {
    const std::string name = k == 1 ? "LABELS" : "LABELS" + std::to_string(k);
    const Parameter* p = parameters.Find("POINT", name);
    if (p == nullptr) break;
    std::vector<std::string> strings;
    std::string problem;
    if (!Strings(*p, &strings, &problem)) {
      diagnostics.Warn(problem + ": its labels are not read");
      break;
    }
    for (const std::string& s : strings) labels.push_back(Trim(s));
  }
  if (static_cast<int64_t>(labels.size()) < num_points) {
    diagnostics.Warn("POINT:LABELS (with LABELS2, ...) names " + N(labels.size()) +
                     " points of " + N(num_points) + parameters.StopNote() +
                     ": points " + N(labels.size() + 1) + " to " + N(num_points) +
                     " are named by number (point<number>)");
  }
  labels.resize(static_cast<size_t>(num_points));
  NameAndMakeUnique(&labels, &diagnostics);

  std::string units = "mm";
  if (const Parameter* p = parameters.Find("POINT", "UNITS")) {
    std::vector<std::string> strings;
    std::string problem;
    if (!Strings(*p, &strings, &problem)) return Fail(file, problem, error);
    units = strings.empty() ? std::string() : Trim(strings[0]);
  }
  const double metres_per_unit = MetresPerUnit(units);
  if (metres_per_unit == 0.0) {
    return Fail(file, "POINT:UNITS = '" + units + "' is not a known length unit (mm, cm, m)",
                error);
  }

  std::string manufacturer;
  for (const char* name : {"COMPANY", "SOFTWARE"}) {
    const Parameter* p = parameters.Find("MANUFACTURER", name);
    if (p == nullptr || p->type != kTypeChar) continue;
    std::vector<std::string> strings;
    std::string problem;
    if (!Strings(*p, &strings, &problem)) {
      diagnostics.Warn(problem + ": ignored");
      continue;
    }
    for (const std::string& s : strings) {
      const std::string t = Trim(s);
      if (t.empty()) continue;
      if (!manufacturer.empty()) manufacturer += " ";
      manufacturer += t;
    }
  }

  // Point data.
  Recording out(labels, rate_hz);
  out.first_frame_number = static_cast<int>(first_frame);
  out.manufacturer = manufacturer;
  out.source_units = Lower(units);
  out.read_warnings = diagnostics.TakeWarnings();
  const double int_scale = std::fabs(scale);
  for (int64_t f = 0; f < num_frames; ++f) {
    const int frame = out.AddFrame(static_cast<double>(f) / rate_hz);
    const uint8_t* frame_data = data + data_offset + static_cast<uint64_t>(f) * frame_bytes;
    for (int64_t m = 0; m < num_points; ++m) {
      const uint8_t* point = frame_data + static_cast<uint64_t>(m) * 4 * word_bytes;
      double xyz[3];
      bool valid;
      if (float_storage) {
        for (int k = 0; k < 3; ++k) xyz[k] = order.F32(point + 4 * k);
        // Word 4 is a float whose integer value is the camera-mask/residual word.
        const double residual = order.F32(point + 12);
        valid = std::isfinite(residual) && residual >= 0.0;
      } else {
        for (int k = 0; k < 3; ++k) xyz[k] = order.I16(point + 2 * k) * int_scale;
        valid = order.I16(point + 6) >= 0;
      }
      if (!valid) continue;
      if (xyz[0] == 0.0 && xyz[1] == 0.0 && xyz[2] == 0.0) continue;
      if (!std::isfinite(xyz[0]) || !std::isfinite(xyz[1]) || !std::isfinite(xyz[2])) continue;
      out.SetPosition(frame, static_cast<int>(m),
                      Eigen::Vector3d(xyz[0], xyz[1], xyz[2]) * metres_per_unit);
    }
  }

  if (info != nullptr) {
    info->processor = processor;
    info->parameter_block = parameter_block;
    info->parameter_block_count = parameter_block_count;
    info->data_start_block = static_cast<int>(data_start);
    info->float_storage = float_storage;
    info->point_scale = scale;
    info->header_first_frame = header_first;
    info->header_last_frame = header_last;
    info->analog_channels = static_cast<int>(analog_channels);
    info->analog_rate_hz = analog_rate_hz;
    info->analog_samples_per_frame = static_cast<int>(analog_per_frame);
    info->num_parameters = static_cast<int>(parameters.parameters_.size());
    info->data_offset_bytes = data_offset;
    info->frame_bytes = frame_bytes;
    info->point_word_bytes = static_cast<int>(word_bytes);
    info->num_points = static_cast<int>(num_points);
    info->num_frames = num_frames;
    info->metres_per_unit = metres_per_unit;
  }
  *recording = std::move(out);
  return true;
}

// ---------------------------------------------------------------------------
// Writer.

class ParameterWriter {
 public:
  explicit ParameterWriter(const ByteOrder& order) : order_(order) {}

  void Group(int id, const std::string& name, const std::string& description) {
    StartRecord(-id, name);
    std::vector<uint8_t> body;
    AppendDescription(description, &body);
    FinishRecord(body);
  }

  void Char(int group_id, const std::string& name, const std::vector<std::string>& strings,
            size_t length, bool two_dimensional, const std::string& description) {
    std::vector<uint8_t> values;
    for (const std::string& s : strings) {
      std::string padded = s.substr(0, length);
      padded.resize(length, ' ');
      values.insert(values.end(), padded.begin(), padded.end());
    }
    std::vector<int> dims = {static_cast<int>(length)};
    if (two_dimensional) dims.push_back(static_cast<int>(strings.size()));
    Param(group_id, name, kTypeChar, dims, values, description);
  }

  void Int16(int group_id, const std::string& name, const std::vector<int>& values,
             bool as_array, const std::string& description) {
    std::vector<uint8_t> bytes(2 * values.size());
    for (size_t i = 0; i < values.size(); ++i) order_.PutI16(values[i], bytes.data() + 2 * i);
    std::vector<int> dims;
    if (as_array) dims.push_back(static_cast<int>(values.size()));
    Param(group_id, name, kTypeInt16, dims, bytes, description);
  }

  bool Float(int group_id, const std::string& name, float value, const std::string& description) {
    std::vector<uint8_t> bytes(4);
    if (!order_.PutF32(value, bytes.data())) return false;
    Param(group_id, name, kTypeFloat, {}, bytes, description);
    return true;
  }

  // False when a record exceeds the 16-bit offset field.
  bool ok() const { return ok_; }
  // The records, the last one with offset 0.
  const std::vector<uint8_t>& bytes() {
    if (!buffer_.empty()) order_.PutU16(0, buffer_.data() + last_offset_pos_);
    return buffer_;
  }

 private:
  void Param(int group_id, const std::string& name, int type, const std::vector<int>& dims,
             const std::vector<uint8_t>& values, const std::string& description) {
    StartRecord(group_id, name);
    std::vector<uint8_t> body;
    body.push_back(static_cast<uint8_t>(static_cast<int8_t>(type)));
    body.push_back(static_cast<uint8_t>(dims.size()));
    for (int d : dims) body.push_back(static_cast<uint8_t>(d));
    body.insert(body.end(), values.begin(), values.end());
    AppendDescription(description, &body);
    FinishRecord(body);
  }

  void StartRecord(int id, const std::string& name) {
    buffer_.push_back(static_cast<uint8_t>(name.size()));
    buffer_.push_back(static_cast<uint8_t>(static_cast<int8_t>(id)));
    buffer_.insert(buffer_.end(), name.begin(), name.end());
  }
  static void AppendDescription(const std::string& description, std::vector<uint8_t>* body) {
    const std::string d = description.substr(0, 127);
    body->push_back(static_cast<uint8_t>(d.size()));
    body->insert(body->end(), d.begin(), d.end());
  }
  void FinishRecord(const std::vector<uint8_t>& body) {
    const size_t offset = body.size() + 2;
    if (offset > 32767) ok_ = false;
    last_offset_pos_ = buffer_.size();
    buffer_.resize(buffer_.size() + 2);
    order_.PutU16(static_cast<uint16_t>(std::min<size_t>(offset, 32767)),
                  buffer_.data() + last_offset_pos_);
    buffer_.insert(buffer_.end(), body.begin(), body.end());
  }

  const ByteOrder& order_;
  std::vector<uint8_t> buffer_;
  size_t last_offset_pos_ = 0;
  bool ok_ = true;
};

// Writes a char array split into NAME, NAME2, NAME3, ... of at most 255 strings
// (and at most ~32000 bytes, the limit of a record's 16-bit offset) each.
void WriteSplitStrings(int group_id, const std::string& name,
                       const std::vector<std::string>& strings, size_t length,
                       const std::string& description, ParameterWriter* writer) {
  const size_t per_parameter = std::max<size_t>(1, std::min<size_t>(255, 32000 / length));
  size_t begin = 0;
  int k = 1;
  do {
    const size_t end = std::min(strings.size(), begin + per_parameter);
    std::vector<std::string> chunk(strings.begin() + begin, strings.begin() + end);
    writer->Char(group_id, k == 1 ? name : name + std::to_string(k), chunk, length, true,
                 description);
    begin = end;
    ++k;
  } while (begin < strings.size());
}

// The largest magnitude a C3D float holds on a processor: the IEEE single's
// FLT_MAX on Intel and MIPS; on DEC the VAX F float, whose exponent stops at
// 2^127, so its largest value is (1 - 2^-24) * 2^127 (about 1.70e38).
double LargestC3dFloat(C3dProcessor processor) {
  if (processor == C3dProcessor::kDec) return std::ldexp(1.0 - std::ldexp(1.0, -24), 127);
  return static_cast<double>(std::numeric_limits<float>::max());
}

}  // namespace

bool ReadC3dFromMemory(const uint8_t* data, size_t size, const std::string& name,
                       Recording* recording, C3dFileInfo* info, std::string* error) {
  if (data == nullptr && size != 0) return Fail(name, "no data", error);
  static const uint8_t kEmpty[1] = {0};
  return Parse(data == nullptr ? kEmpty : data, size, name, recording, info, error);
}

bool ReadC3dFromMemory(const uint8_t* data, size_t size, const std::string& name,
                       Recording* recording, std::string* error) {
  return ReadC3dFromMemory(data, size, name, recording, nullptr, error);
}

bool ReadC3d(const std::string& path, Recording* recording, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Fail(path, std::string("cannot open: ") + std::strerror(errno), error);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return Fail(path, "read error", error);
  return ReadC3dFromMemory(bytes.data(), bytes.size(), path, recording, nullptr, error);
}

bool EncodeC3dPoint(const C3dFileInfo& info, const Eigen::Vector3d& position_m, int residual_word,
                    uint8_t* out, std::string* error) {
  const std::string name = "C3D point record";
  if (!position_m.allFinite()) return Fail(name, "the position is not finite", error);
  if (!(info.metres_per_unit > 0.0) || (info.point_word_bytes != 2 && info.point_word_bytes != 4)) {
    return Fail(name, "the file layout (units, word size) is not set", error);
  }
  if (residual_word < -32768 || residual_word > 32767) {
    return Fail(name, "residual word " + std::to_string(residual_word) + " is not a 16-bit integer",
                error);
  }
  const ByteOrder order(info.processor);
  const Eigen::Vector3d units = position_m / info.metres_per_unit;
  if (info.point_word_bytes == 2) {
    const double scale = std::fabs(info.point_scale);
    int counts[3];
    for (int k = 0; k < 3; ++k) {
      const double c = std::round(units[k] / scale);
      if (!(c >= -32768.0 && c <= 32767.0)) {
        return Fail(name, "coordinate " + std::to_string(units[k]) + " exceeds the int16 range "
                              "of POINT:SCALE " + std::to_string(scale),
                    error);
      }
      counts[k] = static_cast<int>(c);
    }
    if (counts[0] == 0 && counts[1] == 0 && counts[2] == 0) {
      return Fail(name, "the position encodes as (0, 0, 0), read as not seen", error);
    }
    for (int k = 0; k < 3; ++k) order.PutI16(counts[k], out + 2 * k);
    order.PutI16(residual_word, out + 6);
    return true;
  }
  const double largest_float = LargestC3dFloat(info.processor);
  for (int k = 0; k < 3; ++k) {
    // Checked before the conversion: a double beyond the float range has no float value.
    if (!(std::fabs(units[k]) <= largest_float)) {
      return Fail(name, "coordinate " + std::to_string(units[k]) +
                            " exceeds the range of a C3D float on this processor",
                  error);
    }
    const float value = static_cast<float>(units[k]);
    if (!order.PutF32(value, out + 4 * k)) {
      return Fail(name, "coordinate " + std::to_string(units[k]) + " cannot be encoded for this "
                            "processor type",
                  error);
    }
  }
  if (order.F32(out) == 0.0 && order.F32(out + 4) == 0.0 && order.F32(out + 8) == 0.0) {
    return Fail(name, "the position encodes as (0, 0, 0), read as not seen", error);
  }
  order.PutF32(static_cast<float>(residual_word), out + 12);
  return true;
}

bool WriteC3d(const Recording& recording, const std::string& path, const C3dWriteOptions& options,
              std::string* error) {
  const double metres_per_unit = MetresPerUnit(options.units);
  if (metres_per_unit == 0.0 || Trim(options.units) != options.units) {
    return Fail(path, "cannot write units '" + options.units + "' (use mm, cm or m)", error);
  }
  if (options.processor != C3dProcessor::kIntel && options.processor != C3dProcessor::kDec &&
      options.processor != C3dProcessor::kMips) {
    return Fail(path, "unknown processor type in C3dWriteOptions", error);
  }
  const double largest_float = LargestC3dFloat(options.processor);
  const double rate_hz = recording.rate_hz();
  if (!std::isfinite(rate_hz) || rate_hz <= 0.0 || rate_hz > largest_float) {
    return Fail(path, "the recording's rate " + std::to_string(rate_hz) + " Hz is not valid", error);
  }
  const int num_points = recording.num_markers();
  const int num_frames = recording.num_frames();
  if (num_points > 65535) {
    return Fail(path, std::to_string(num_points) + " markers exceed the C3D limit of 65535", error);
  }
  if (recording.first_frame_number < 0) {
    return Fail(path, "first_frame_number " + std::to_string(recording.first_frame_number) +
                          " is negative",
                error);
  }
  size_t label_length = 1;
  for (const std::string& label : recording.labels()) {
    if (label.size() > 255) {
      return Fail(path, "label '" + label.substr(0, 40) + "...' is longer than 255 characters",
                  error);
    }
    label_length = std::max(label_length, label.size());
  }
  // Labels are written padded with spaces and read back trimmed: two that are the
  // same after trimming would read back as one repeated label.
  std::map<std::string, int> written_labels;
  for (int m = 0; m < num_points; ++m) {
    const std::string& label = recording.labels()[m];
    const std::string stored = Trim(label);
    if (stored.empty()) continue;  // read back as "point<number>"
    auto [first, inserted] = written_labels.emplace(stored, m);
    if (!inserted) {
      return Fail(path, "markers " + std::to_string(first->second + 1) + " ('" +
                            recording.labels()[first->second] + "') and " + std::to_string(m + 1) +
                            " ('" + label + "') would both be labelled '" + stored +
                            "' in POINT:LABELS; C3D labels must be unique",
                  error);
    }
  }

  // POINT:SCALE from the largest coordinate (in the stored units).
  double max_abs_units = 0.0;
  for (int f = 0; f < num_frames; ++f) {
    for (int m = 0; m < num_points; ++m) {
      if (!recording.IsSeen(f, m)) continue;
      max_abs_units =
          std::max(max_abs_units, recording.Position(f, m).cwiseAbs().maxCoeff() / metres_per_unit);
    }
  }
  // Largest magnitude accepted as a float (values within rounding of the
  // processor's largest float are clamped to it).
  const double float_limit = largest_float * (1.0 + 1e-7);
  if (max_abs_units > float_limit) {
    return Fail(path, "a coordinate exceeds the range of a C3D float", error);
  }
  double scale = options.scale;
  if (!(scale >= 0.0) || scale > largest_float) {
    return Fail(path, "C3dWriteOptions::scale must be a finite float >= 0", error);
  }
  if (scale == 0.0) scale = max_abs_units / 32000.0;
  if (!std::isnormal(static_cast<float>(scale))) scale = options.int16_storage ? 1e-3 : 1.0;
  const float stored_scale = static_cast<float>(options.int16_storage ? scale : -scale);

  const ByteOrder order(options.processor);
  const int64_t first = recording.first_frame_number;
  const int64_t last = first + num_frames - 1;
  const int64_t header_first = std::min<int64_t>(first, 65535);
  const int64_t header_last = std::max<int64_t>(0, std::min<int64_t>(last, 65535));

  // Parameter section, then compute where the data start.
  enum GroupId { kPoint = 1, kAnalog = 2, kTrial = 3, kManufacturer = 4 };
  int64_t data_start = 0;
  std::vector<uint8_t> parameter_section;
  for (int pass = 0; pass < 2; ++pass) {
    ParameterWriter writer(order);
    writer.Group(kPoint, "POINT", "3-D point parameters");
    writer.Int16(kPoint, "USED", {num_points}, false, "Number of 3-D points");
    if (num_frames <= 32767) {
      writer.Int16(kPoint, "FRAMES", {num_frames}, false, "Number of frames");
    } else if (!writer.Float(kPoint, "FRAMES", static_cast<float>(num_frames), "Number of frames")) {
      return Fail(path, "cannot encode POINT:FRAMES", error);
    }
    if (!writer.Float(kPoint, "SCALE", stored_scale, "3-D scale factor") ||
        !writer.Float(kPoint, "RATE", static_cast<float>(rate_hz), "3-D frame rate (Hz)")) {
      return Fail(path, "cannot encode POINT:SCALE or POINT:RATE for this processor type", error);
    }
    writer.Int16(kPoint, "DATA_START", {static_cast<int>(data_start)}, false,
                 "Number of the first block of 3-D data");
    WriteSplitStrings(kPoint, "LABELS", recording.labels(), label_length, "3-D point labels",
                      &writer);
    WriteSplitStrings(kPoint, "DESCRIPTIONS",
                      std::vector<std::string>(static_cast<size_t>(num_points), " "), 1,
                      "3-D point descriptions", &writer);
    writer.Char(kPoint, "UNITS", {options.units}, options.units.size(), false, "3-D units");
    writer.Group(kAnalog, "ANALOG", "Analog data parameters");
    writer.Int16(kAnalog, "USED", {0}, false, "Number of analog channels");
    if (!writer.Float(kAnalog, "RATE", static_cast<float>(rate_hz), "Analog sample rate (Hz)")) {
      return Fail(path, "cannot encode ANALOG:RATE", error);
    }
    if (num_frames > 0 && last <= int64_t{0xFFFFFFFF}) {
      writer.Group(kTrial, "TRIAL", "Trial parameters");
      writer.Int16(kTrial, "ACTUAL_START_FIELD",
                   {static_cast<int>(first & 0xFFFF), static_cast<int>((first >> 16) & 0xFFFF)},
                   true, "First frame (low word, high word)");
      writer.Int16(kTrial, "ACTUAL_END_FIELD",
                   {static_cast<int>(last & 0xFFFF), static_cast<int>((last >> 16) & 0xFFFF)},
                   true, "Last frame (low word, high word)");
    }
    if (!recording.manufacturer.empty()) {
      const std::string company = recording.manufacturer.substr(0, 255);
      writer.Group(kManufacturer, "MANUFACTURER", "Software that wrote the file");
      writer.Char(kManufacturer, "COMPANY", {company}, company.size(), false, "Company");
    }
    if (!writer.ok()) return Fail(path, "a parameter record exceeds 32767 bytes", error);
    const std::vector<uint8_t>& records = writer.bytes();
    const size_t blocks = (4 + records.size() + 1 + kBlockBytes - 1) / kBlockBytes;
    if (blocks > 255) {
      return Fail(path, "the parameters (" + std::to_string(num_points) +
                            " labels) need more than 255 blocks",
                  error);
    }
    parameter_section.assign(blocks * kBlockBytes, 0);
    parameter_section[0] = 1;
    parameter_section[1] = kKey;
    parameter_section[2] = static_cast<uint8_t>(blocks);
    parameter_section[3] = static_cast<uint8_t>(options.processor);
    std::copy(records.begin(), records.end(), parameter_section.begin() + 4);
    data_start = 2 + static_cast<int64_t>(blocks);
  }

  std::vector<uint8_t> header(kBlockBytes, 0);
  header[0] = 2;
  header[1] = kKey;
  auto put_word = [&](int w, int64_t value) {
    order.PutU16(static_cast<uint16_t>(value & 0xFFFF), header.data() + 2 * (w - 1));
  };
  put_word(2, num_points);
  put_word(3, 0);
  put_word(4, header_first);
  put_word(5, header_last);
  put_word(6, 0);
  order.PutF32(stored_scale, header.data() + 12);
  put_word(9, data_start);
  put_word(10, 0);
  order.PutF32(static_cast<float>(rate_hz), header.data() + 20);

  AtomicFileWriter file(path);
  if (!file.Open(error)) return false;
  std::ostream& out = file.stream();
  out.write(reinterpret_cast<const char*>(header.data()), static_cast<std::streamsize>(header.size()));
  out.write(reinterpret_cast<const char*>(parameter_section.data()),
            static_cast<std::streamsize>(parameter_section.size()));

  const size_t word_bytes = options.int16_storage ? 2 : 4;
  std::vector<uint8_t> frame(static_cast<size_t>(num_points) * 4 * word_bytes);
  uint64_t data_bytes = 0;
  for (int f = 0; f < num_frames; ++f) {
    for (int m = 0; m < num_points; ++m) {
      uint8_t* point = frame.data() + static_cast<size_t>(m) * 4 * word_bytes;
      const bool seen = recording.IsSeen(f, m);
      const Eigen::Vector3d units =
          seen ? Eigen::Vector3d(recording.Position(f, m) / metres_per_unit)
               : Eigen::Vector3d::Zero();
      if (options.int16_storage) {
        for (int k = 0; k < 3; ++k) {
          const double counts = std::round(units[k] / scale);
          if (counts < -32768.0 || counts > 32767.0) {
            return Fail(path, "frame " + std::to_string(f) + ", marker '" +
                                  recording.labels()[m] + "': coordinate " +
                                  std::to_string(units[k]) + " " + options.units +
                                  " exceeds the int16 range with scale " + std::to_string(scale),
                        error);
          }
          order.PutI16(static_cast<int>(counts), point + 2 * k);
        }
        order.PutI16(seen ? 0 : -1, point + 6);
      } else {
        for (int k = 0; k < 3; ++k) {
          const double clamped =
              std::max(-largest_float, std::min(largest_float, units[k]));
          if (!order.PutF32(static_cast<float>(clamped), point + 4 * k)) {
            return Fail(path, "frame " + std::to_string(f) + ", marker '" + recording.labels()[m] +
                                  "': coordinate cannot be encoded for this processor type",
                        error);
          }
        }
        order.PutF32(seen ? 0.0f : -1.0f, point + 12);
      }
    }
    out.write(reinterpret_cast<const char*>(frame.data()), static_cast<std::streamsize>(frame.size()));
    data_bytes += frame.size();
  }
  // Pad the data section to whole blocks.
  const size_t padding = static_cast<size_t>((kBlockBytes - data_bytes % kBlockBytes) % kBlockBytes);
  const std::vector<char> zeros(padding, 0);
  out.write(zeros.data(), static_cast<std::streamsize>(zeros.size()));
  return file.Commit(error);
}

}  // namespace mocap
