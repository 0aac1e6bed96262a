// Helpers shared by the C3D reader tests (c3d_reader_test, c3d_quirks_test,
// c3d_header_test, tools_test): the shared real captures of ../shared/data (found
// through MOCAP_SHARED_DATA_DIR), hand-built C3D byte images for the three processor
// types, and byte patches of a file's header words and parameter values, made here
// independently of the project's reader and writer.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/io/c3d.h"

namespace mocap {
namespace c3d_test_util {

// ---------------------------------------------------------------------------
// Shared real captures.

inline std::string SharedDataDir() {
  if (const char* env = std::getenv("MOCAP_SHARED_DATA_DIR")) return env;
  return MOCAP_SHARED_DATA_DIR;
}

// Reads ../shared/data/<name>; false (and the test should skip) when absent.
inline bool LoadShared(const std::string& name, Recording* recording, C3dFileInfo* info) {
  const std::string path = SharedDataDir() + "/" + name;
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::string error;
  EXPECT_TRUE(ReadC3dFromMemory(bytes.data(), bytes.size(), path, recording, info, &error))
      << error;
  return true;
}

#define LOAD_SHARED_OR_SKIP(name, recording, info)                                         \
  if (!::mocap::c3d_test_util::LoadShared(name, recording, info)) {                        \
    GTEST_SKIP() << "shared capture " << ::mocap::c3d_test_util::SharedDataDir() << "/"   \
                 << name                                                                   \
                 << " not found (set MOCAP_SHARED_DATA_DIR to the folder with the shared " \
                    "C3D files)";                                                          \
  }

inline int CountMissing(const Recording& recording, int marker) {
  int missing = 0;
  for (int f = 0; f < recording.num_frames(); ++f) missing += recording.IsSeen(f, marker) ? 0 : 1;
  return missing;
}

inline void ExpectPosition(const Recording& recording, int frame, const std::string& label, double x,
                    double y, double z) {
  const int marker = recording.FindLabel(label);
  ASSERT_GE(marker, 0) << label;
  ASSERT_TRUE(recording.IsSeen(frame, marker)) << label << " frame " << frame;
  const Eigen::Vector3d p = recording.Position(frame, marker);
  EXPECT_NEAR(p.x(), x, 1e-7) << label;
  EXPECT_NEAR(p.y(), y, 1e-7) << label;
  EXPECT_NEAR(p.z(), z, 1e-7) << label;
}

// ---------------------------------------------------------------------------
// Hand-built byte images.

// Encodes numbers for one processor type. DEC floats follow the rule "a VAX F
// value is the IEEE value of the same bits with the 16-bit words swapped,
// divided by 4", written here independently of the reader's decoder.
struct Encoder {
  int processor = 84;

  void U16(int value, std::vector<uint8_t>* out) const {
    const uint16_t v = static_cast<uint16_t>(value & 0xFFFF);
    if (processor == 86) {
      out->push_back(v >> 8);
      out->push_back(v & 0xFF);
    } else {
      out->push_back(v & 0xFF);
      out->push_back(v >> 8);
    }
  }
  void F32(float value, std::vector<uint8_t>* out) const {
    uint32_t bits;
    if (processor == 85) {
      const float times4 = value * 4.0f;
      std::memcpy(&bits, &times4, 4);
      out->push_back((bits >> 16) & 0xFF);
      out->push_back((bits >> 24) & 0xFF);
      out->push_back(bits & 0xFF);
      out->push_back((bits >> 8) & 0xFF);
      return;
    }
    std::memcpy(&bits, &value, 4);
    if (processor == 86) {
      for (int i = 3; i >= 0; --i) out->push_back((bits >> (8 * i)) & 0xFF);
    } else {
      for (int i = 0; i < 4; ++i) out->push_back((bits >> (8 * i)) & 0xFF);
    }
  }
};

class C3dBuilder {
 public:
  explicit C3dBuilder(int processor) { enc.processor = processor; }

  void Group(int id, const std::string& name) {
    std::vector<uint8_t> body = {0};  // empty description
    Record(-id, name, body);
  }
  void Param(int group, const std::string& name, int type, const std::vector<int>& dims,
             const std::vector<uint8_t>& data) {
    std::vector<uint8_t> body;
    body.push_back(static_cast<uint8_t>(static_cast<int8_t>(type)));
    body.push_back(static_cast<uint8_t>(dims.size()));
    for (int d : dims) body.push_back(static_cast<uint8_t>(d));
    body.insert(body.end(), data.begin(), data.end());
    body.push_back(0);
    Record(group, name, body);
  }
  void Int16(int group, const std::string& name, const std::vector<int>& values) {
    std::vector<uint8_t> data;
    for (int v : values) enc.U16(v, &data);
    Param(group, name, 2, values.size() == 1 ? std::vector<int>{} : std::vector<int>{int(values.size())},
          data);
  }
  void Float(int group, const std::string& name, float value) {
    std::vector<uint8_t> data;
    enc.F32(value, &data);
    Param(group, name, 4, {}, data);
  }
  void Strings(int group, const std::string& name, const std::vector<std::string>& strings,
               size_t length) {
    std::vector<uint8_t> data;
    for (std::string s : strings) {
      s.resize(length, ' ');
      data.insert(data.end(), s.begin(), s.end());
    }
    Param(group, name, -1, {int(length), int(strings.size())}, data);
  }

  // Header + parameter section (parameters at block 2) + data; header word 9
  // (written in the header only; add POINT:DATA_START yourself) is DataStartBlock(),
  // the block after the parameters, unless header_data_start says otherwise.
  std::vector<uint8_t> Build(const std::vector<uint8_t>& frames, int points, int first, int last,
                             float scale, float rate, int analog_values_per_frame = 0) const {
    const int block_count =
        header_block_count >= 0 ? header_block_count : static_cast<int>(ParameterBlocks());
    std::vector<uint8_t> parameters = {1, 0x50, static_cast<uint8_t>(block_count),
                                       static_cast<uint8_t>(enc.processor)};
    parameters.insert(parameters.end(), records.begin(), records.end());
    if (parameters.size() > ParameterBlocks() * 512) ADD_FAILURE() << "test parameters too long";
    parameters.resize(ParameterBlocks() * 512, 0);
    std::vector<uint8_t> header;
    header.push_back(2);
    header.push_back(0x50);
    enc.U16(points, &header);
    enc.U16(analog_values_per_frame, &header);
    enc.U16(first, &header);
    enc.U16(last, &header);
    enc.U16(0, &header);
    enc.F32(scale, &header);
    enc.U16(header_data_start >= 0 ? header_data_start : DataStartBlock(), &header);
    enc.U16(0, &header);
    enc.F32(rate, &header);
    header.resize(512, 0);
    std::vector<uint8_t> file = header;
    file.insert(file.end(), parameters.begin(), parameters.end());
    file.insert(file.end(), frames.begin(), frames.end());
    return file;
  }
  // The blocks that the parameter section takes in the file.
  size_t ParameterBlocks() const { return parameter_blocks; }
  int DataStartBlock() const { return 2 + static_cast<int>(ParameterBlocks()); }
  // File offset of byte `i` of `records`.
  static size_t FileOffset(size_t i) { return 512 + 4 + i; }

  Encoder enc;
  std::vector<uint8_t> records;
  size_t last_record = 0;  // index in `records` of the last record added
  size_t last_offset = 0;  // index in `records` of its offset to the next record
  size_t parameter_blocks = 2;
  int header_block_count = -1;  // byte 3 of the parameter header; -1: ParameterBlocks()
  int header_data_start = -1;   // header word 9; -1: DataStartBlock()

 private:
  void Record(int id, const std::string& name, const std::vector<uint8_t>& body) {
    last_record = records.size();
    records.push_back(static_cast<uint8_t>(name.size()));
    records.push_back(static_cast<uint8_t>(static_cast<int8_t>(id)));
    records.insert(records.end(), name.begin(), name.end());
    last_offset = records.size();
    enc.U16(static_cast<int>(body.size() + 2), &records);
    records.insert(records.end(), body.begin(), body.end());
  }
};

// ---------------------------------------------------------------------------
// Byte patches (of a file the project's writer wrote, say).

// Sets header word `word` (1-based, at offset 2 (word - 1)) to the 16-bit `value`.
inline void PatchHeaderWord(int processor, int word, int value, std::vector<uint8_t>* file) {
  std::vector<uint8_t> bytes;
  Encoder{processor}.U16(value, &bytes);
  ASSERT_GE(file->size(), static_cast<size_t>(2 * word));
  std::copy(bytes.begin(), bytes.end(), file->begin() + 2 * (word - 1));
}

// The file offset of the data of parameter GROUP:NAME, found by walking the
// parameter records from header byte 1 (name length, group id, name, offset to the
// next record, then type, dimension count, dimensions, data); 0 when not found.
inline size_t ParameterDataOffset(const std::vector<uint8_t>& file, const std::string& group,
                                  const std::string& name) {
  if (file.empty() || file[0] == 0) return 0;
  const size_t section = (static_cast<size_t>(file[0]) - 1) * 512;
  if (section + 4 > file.size()) return 0;
  const int processor = file[section + 3];
  auto u16 = [&](size_t at) {
    return processor == 86 ? (file[at] << 8) | file[at + 1] : file[at] | (file[at + 1] << 8);
  };
  int group_id = 0;
  for (size_t at = section + 4; at + 4 <= file.size();) {
    const int name_length = std::abs(static_cast<int8_t>(file[at]));
    const int id = static_cast<int8_t>(file[at + 1]);
    if (name_length == 0 || at + 4 + name_length > file.size()) return 0;
    const std::string record_name(reinterpret_cast<const char*>(&file[at + 2]), name_length);
    const size_t link = at + 2 + name_length;
    if (id < 0 && record_name == group) group_id = -id;
    if (id > 0 && id == group_id && record_name == name) {
      if (link + 4 > file.size()) return 0;
      return link + 4 + file[link + 3];  // past the type, the dimension count and the dimensions
    }
    const int offset = u16(link);
    if (offset == 0) return 0;
    at = link + offset;
  }
  return 0;
}

// Sets the 16-bit values of parameter GROUP:NAME from its first value on.
inline void PatchParameterWords(const std::string& group, const std::string& name,
                                const std::vector<int>& values, std::vector<uint8_t>* file) {
  const size_t at = ParameterDataOffset(*file, group, name);
  ASSERT_NE(at, 0u) << group << ":" << name << " not found";
  const int processor = (*file)[(static_cast<size_t>((*file)[0]) - 1) * 512 + 3];
  std::vector<uint8_t> bytes;
  for (int value : values) Encoder{processor}.U16(value, &bytes);
  ASSERT_LE(at + bytes.size(), file->size());
  std::copy(bytes.begin(), bytes.end(), file->begin() + static_cast<std::ptrdiff_t>(at));
}

}  // namespace c3d_test_util
}  // namespace mocap
