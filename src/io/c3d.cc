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
  bool HasGroup(const std::string& group) const { return groups_.count(group) > 0; }

  std::vector<Parameter> parameters_;
  std::map<std::string, size_t> index_;
  std::set<std::string> groups_;
};

bool ParseParameters(const uint8_t* data, size_t begin, size_t end, const ByteOrder& order,
                     const std::string& file, ParameterSet* set, std::string* error) {
  struct Pending {
    int group_id;
    Parameter parameter;
  };
  std::map<int, std::string> group_names;
  std::vector<Pending> pending;
  size_t pos = begin;
  while (pos + 2 <= end) {
    const int name_length_signed = static_cast<int8_t>(data[pos]);
    if (name_length_signed == 0) break;  // end of the parameter records
    const size_t name_length = static_cast<size_t>(std::abs(name_length_signed));
    const int id = static_cast<int8_t>(data[pos + 1]);
    const size_t offset_pos = pos + 2 + name_length;
    if (offset_pos + 2 > end) {
      return Fail(file,
                  "parameter record at offset " + std::to_string(pos) + " is truncated: its name (" +
                      std::to_string(name_length) + " bytes) and offset field run past the end of "
                      "the parameter section at offset " + std::to_string(end),
                  error);
    }
    const std::string name =
        Upper(std::string(reinterpret_cast<const char*>(data + pos + 2), name_length));
    if (id == 0) {
      return Fail(file, "parameter record '" + name + "' at offset " + std::to_string(pos) +
                            " has group id 0 (must be negative for a group, positive for a "
                            "parameter)",
                  error);
    }
    const int next = order.I16(data + offset_pos);
    size_t record_end = end;
    const bool last = next == 0;
    if (!last) {
      if (next < 2) {
        return Fail(file, "record '" + name + "' at offset " + std::to_string(pos) +
                              ": offset to the next record (" + std::to_string(next) +
                              ", at offset " + std::to_string(offset_pos) + ") is invalid",
                    error);
      }
      record_end = offset_pos + static_cast<size_t>(next);
      if (record_end > end) {
        return Fail(file, "record '" + name + "' at offset " + std::to_string(pos) +
                              ": offset to the next record (" + std::to_string(next) +
                              ") points to offset " + std::to_string(record_end) +
                              ", outside the parameter section (which ends at offset " +
                              std::to_string(end) + ")",
                    error);
      }
    }
    const size_t body = offset_pos + 2;
    if (id < 0) {
      group_names.emplace(-id, name);  // the first definition of an id wins
    } else {
      Parameter parameter;
      parameter.name = name;
      parameter.offset = pos;
      if (body + 2 > record_end) {
        return Fail(file, "parameter '" + name + "' at offset " + std::to_string(pos) +
                              " is truncated before its type and dimension count",
                    error);
      }
      parameter.type = static_cast<int8_t>(data[body]);
      if (parameter.type != kTypeChar && parameter.type != kTypeByte &&
          parameter.type != kTypeInt16 && parameter.type != kTypeFloat) {
        return Fail(file, "parameter '" + name + "' at offset " + std::to_string(pos) +
                              " has invalid data type " + std::to_string(parameter.type) +
                              " (expected -1, 1, 2 or 4)",
                    error);
      }
      const int num_dimensions = static_cast<int8_t>(data[body + 1]);
      if (num_dimensions < 0 || num_dimensions > 7) {
        return Fail(file, "parameter '" + name + "' at offset " + std::to_string(pos) +
                              " has invalid dimension count " + std::to_string(num_dimensions) +
                              " (expected 0 to 7)",
                    error);
      }
      const size_t dims_pos = body + 2;
      if (dims_pos + static_cast<size_t>(num_dimensions) > record_end) {
        return Fail(file, "parameter '" + name + "' at offset " + std::to_string(pos) +
                              ": its dimensions run past the end of the record",
                    error);
      }
      for (int d = 0; d < num_dimensions; ++d) parameter.dimensions.push_back(data[dims_pos + d]);
      // At most 255^7 elements of 4 bytes: fits in 64 bits.
      const uint64_t num_bytes = static_cast<uint64_t>(std::abs(parameter.type)) *
                                 static_cast<uint64_t>(parameter.NumElements());
      const size_t data_pos = dims_pos + static_cast<size_t>(num_dimensions);
      if (num_bytes > record_end - data_pos) {
        return Fail(file, "parameter '" + name + "' at offset " + std::to_string(pos) + ": its " +
                              std::to_string(num_bytes) + " data bytes at offset " +
                              std::to_string(data_pos) + " run past the end of the record (offset " +
                              std::to_string(record_end) + ")",
                    error);
      }
      parameter.data = data + data_pos;
      parameter.num_bytes = static_cast<size_t>(num_bytes);
      pending.push_back({id, std::move(parameter)});
    }
    if (last) break;
    pos = record_end;
  }
  for (auto& [id, group] : group_names) set->groups_.insert(group);
  for (Pending& p : pending) {
    auto it = group_names.find(p.group_id);
    if (it == group_names.end()) continue;  // a parameter of no group: ignored
    p.parameter.group = it->second;
    const std::string key = p.parameter.FullName();
    if (set->index_.count(key)) continue;  // the first definition wins
    set->index_[key] = set->parameters_.size();
    set->parameters_.push_back(std::move(p.parameter));
  }
  return true;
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

// A count (frames, points, blocks): int16 read as unsigned 0..65535 (the
// specification's way past 32767), byte 0..255, or a float holding an integer.
bool CountAt(const Parameter& p, size_t i, const ByteOrder& order, const std::string& file,
             int64_t* value, std::string* error) {
  if (p.type == kTypeChar || i >= p.NumElements()) {
    return Fail(file, "parameter " + p.FullName() + " at offset " + std::to_string(p.offset) +
                          (p.type == kTypeChar ? " is a character string, expected a number"
                                               : " has no value"),
                error);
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
    return Fail(file, text.str(), error);
  }
  *value = static_cast<int64_t>(number);
  return true;
}

bool NumberParam(const Parameter& p, const ByteOrder& order, const std::string& file,
                 double* value, std::string* error) {
  if (p.type == kTypeChar || p.NumElements() == 0) {
    return Fail(file, "parameter " + p.FullName() + " at offset " + std::to_string(p.offset) +
                          (p.type == kTypeChar ? " is a character string, expected a number"
                                               : " has no value"),
                error);
  }
  *value = NumberAt(p, 0, order);
  return true;
}

// Character parameter as strings: the first dimension is the string length,
// the others count the strings (Fortran order). Not trimmed.
bool Strings(const Parameter& p, const std::string& file, std::vector<std::string>* out,
             std::string* error) {
  out->clear();
  if (p.type != kTypeChar) {
    return Fail(file, "parameter " + p.FullName() + " at offset " + std::to_string(p.offset) +
                          " is not a character string (type " + std::to_string(p.type) + ")",
                error);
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
        return Fail(file, "parameter " + p.FullName() + " at offset " + std::to_string(p.offset) +
                              " declares more than " + std::to_string(kMaxEmptyStrings) +
                              " strings of length 0",
                    error);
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

bool Parse(const uint8_t* data, size_t size, const std::string& file, Recording* recording,
           C3dFileInfo* info, std::string* error) {
  if (size == 0) return Fail(file, "file is empty (a C3D file starts with a 512-byte header)", error);
  if (size < kBlockBytes) {
    return Fail(file, "truncated header: the file has " + std::to_string(size) +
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
                          std::to_string(parameter_block) + ", offset " +
                          std::to_string(parameter_offset) + ") points past the end of the file (" +
                          std::to_string(size) + " bytes)",
                error);
  }
  const int parameter_block_count = data[parameter_offset + 2];
  const int processor_byte = data[parameter_offset + 3];
  if (processor_byte != 84 && processor_byte != 85 && processor_byte != 86) {
    return Fail(file, "unknown processor type " + std::to_string(processor_byte) + " at offset " +
                          std::to_string(parameter_offset + 3) +
                          " (expected 84 Intel, 85 DEC or 86 MIPS)",
                error);
  }
  const C3dProcessor processor = static_cast<C3dProcessor>(processor_byte);
  const ByteOrder order(processor);
  if (parameter_block_count == 0) {
    return Fail(file, "the parameter header at offset " + std::to_string(parameter_offset) +
                          " gives 0 parameter blocks",
                error);
  }
  const size_t parameter_end =
      parameter_offset + static_cast<size_t>(parameter_block_count) * kBlockBytes;
  if (parameter_end > size) {
    return Fail(file, "parameter section truncated: " + std::to_string(parameter_block_count) +
                          " blocks from offset " + std::to_string(parameter_offset) +
                          " end at offset " + std::to_string(parameter_end) +
                          " but the file has " + std::to_string(size) + " bytes",
                error);
  }
  ParameterSet parameters;
  if (!ParseParameters(data, parameter_offset + 4, parameter_end, order, file, &parameters,
                       error)) {
    return false;
  }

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
  (void)header_points;

  if (!parameters.HasGroup("POINT")) {
    return Fail(file, "the parameter section has no POINT group", error);
  }
  const Parameter* used_param = parameters.Find("POINT", "USED");
  if (used_param == nullptr) return Fail(file, "parameter POINT:USED is missing", error);
  int64_t num_points = 0;
  if (!CountAt(*used_param, 0, order, file, &num_points, error)) return false;
  if (num_points > 65535) {
    return Fail(file, "POINT:USED = " + std::to_string(num_points) + " exceeds 65535", error);
  }

  double scale = header_scale;
  if (const Parameter* p = parameters.Find("POINT", "SCALE")) {
    if (!NumberParam(*p, order, file, &scale, error)) return false;
  }
  if (!std::isfinite(scale) || scale == 0.0) {
    std::ostringstream text;
    text << "POINT:SCALE = " << scale << " is invalid (negative = float data, positive = scale "
         << "of int16 data; it cannot be 0 or non-finite)";
    return Fail(file, text.str(), error);
  }
  const bool float_storage = scale < 0.0;

  double rate_hz = header_rate;
  if (const Parameter* p = parameters.Find("POINT", "RATE")) {
    if (!NumberParam(*p, order, file, &rate_hz, error)) return false;
  }
  if (!std::isfinite(rate_hz) || rate_hz <= 0.0) {
    std::ostringstream text;
    text << "POINT:RATE = " << rate_hz << " Hz is not a positive finite frame rate";
    return Fail(file, text.str(), error);
  }

  int64_t data_start = header_data_start;
  if (const Parameter* p = parameters.Find("POINT", "DATA_START")) {
    if (!CountAt(*p, 0, order, file, &data_start, error)) return false;
  }
  if (data_start <= parameter_block) {
    return Fail(file, "POINT:DATA_START = block " + std::to_string(data_start) +
                          " is not after the parameter section (which starts at block " +
                          std::to_string(parameter_block) + ")",
                error);
  }
  const uint64_t data_offset = static_cast<uint64_t>(data_start - 1) * kBlockBytes;
  if (data_offset > size) {
    return Fail(file, "POINT:DATA_START = block " + std::to_string(data_start) + " (offset " +
                          std::to_string(data_offset) + ") is past the end of the file (" +
                          std::to_string(size) + " bytes)",
                error);
  }

  // Analog samples stored after each frame's points.
  int64_t analog_channels = 0;
  double analog_rate_hz = 0.0;
  int64_t analog_per_frame = 0;
  uint64_t analog_values = 0;
  const Parameter* analog_used = parameters.Find("ANALOG", "USED");
  if (analog_used != nullptr) {
    if (!CountAt(*analog_used, 0, order, file, &analog_channels, error)) return false;
    if (analog_channels > 0) {
      if (const Parameter* p = parameters.Find("ANALOG", "RATE")) {
        if (!NumberParam(*p, order, file, &analog_rate_hz, error)) return false;
        const double ratio = analog_rate_hz / rate_hz;
        const double rounded = std::round(ratio);
        if (!std::isfinite(ratio) || rounded < 1.0 || rounded > 65535.0 ||
            std::fabs(ratio - rounded) > 1e-3 * rounded) {
          std::ostringstream text;
          text << "ANALOG:RATE = " << analog_rate_hz << " Hz is not a whole multiple of "
               << "POINT:RATE = " << rate_hz << " Hz";
          return Fail(file, text.str(), error);
        }
        analog_per_frame = static_cast<int64_t>(rounded);
      } else {
        analog_per_frame = header_analog_per_frame;
        if (analog_per_frame == 0) {
          return Fail(file, "ANALOG:USED = " + std::to_string(analog_channels) +
                                " but ANALOG:RATE is missing and header word 10 is 0",
                      error);
        }
        analog_rate_hz = rate_hz * static_cast<double>(analog_per_frame);
      }
      analog_values = static_cast<uint64_t>(analog_channels) * static_cast<uint64_t>(analog_per_frame);
    }
  } else {
    analog_values = static_cast<uint64_t>(header_analog_values);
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
  int64_t num_frames = header_frames;
  bool frames_is_16bit = true;
  const Parameter* frames_param = parameters.Find("POINT", "FRAMES");
  if (frames_param != nullptr) {
    if (!CountAt(*frames_param, 0, order, file, &num_frames, error)) return false;
    frames_is_16bit = frames_param->type != kTypeFloat;
  }
  int64_t first_frame = header_first;
  // TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD: 32-bit frame numbers as two 16-bit words.
  int64_t trial_start = -1;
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
  if (trial_frames == num_frames && trial_start >= 0 &&
      trial_start <= std::numeric_limits<int>::max()) {
    first_frame = trial_start;
  }
  if (!fits(num_frames) || num_frames > std::numeric_limits<int>::max()) {
    return Fail(file, std::to_string(num_frames) + " frames of " + std::to_string(frame_bytes) +
                          " bytes (" + std::to_string(num_points) + " points, " +
                          std::to_string(analog_values) + " analog values) from offset " +
                          std::to_string(data_offset) + " do not fit in the file (" +
                          std::to_string(size) + " bytes): the data section is truncated or "
                          "POINT:FRAMES is wrong",
                error);
  }

  // Labels: POINT:LABELS, then LABELS2, LABELS3, ... until POINT:USED are known.
  std::vector<std::string> labels;
  for (int k = 1; static_cast<int64_t>(labels.size()) < num_points; ++k) {
    const std::string name = k == 1 ? "LABELS" : "LABELS" + std::to_string(k);
    const Parameter* p = parameters.Find("POINT", name);
    if (p == nullptr) break;
    std::vector<std::string> strings;
    if (!Strings(*p, file, &strings, error)) return false;
    for (const std::string& s : strings) labels.push_back(Trim(s));
  }
  if (static_cast<int64_t>(labels.size()) < num_points) {
    return Fail(file, "POINT:LABELS (with LABELS2, ...) names " + std::to_string(labels.size()) +
                          " points but POINT:USED = " + std::to_string(num_points),
                error);
  }
  labels.resize(static_cast<size_t>(num_points));
  std::set<std::string> seen_labels;
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i].empty()) labels[i] = "point" + std::to_string(i + 1);
    if (!seen_labels.insert(labels[i]).second) {
      return Fail(file, "duplicate label '" + labels[i] + "' (point " + std::to_string(i + 1) +
                            ") in POINT:LABELS",
                  error);
    }
  }

  std::string units = "mm";
  if (const Parameter* p = parameters.Find("POINT", "UNITS")) {
    std::vector<std::string> strings;
    if (!Strings(*p, file, &strings, error)) return false;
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
    if (!Strings(*p, file, &strings, error)) return false;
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
