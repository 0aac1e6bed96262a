// Shared pieces of the binary protocol codecs (NatNet, mocap/io/natnet.h;
// Qualisys RT, mocap/io/qtm.h): the kinds of fault a decoder reports and the
// bounds-checked reader and writer of fixed-size fields.
//
// PacketReader never reads past its buffer: the first failure is kept, with
// the field's name and byte offset, and every later read fails too (returning
// 0), so a decoder can read a whole layout and check once at the end.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

namespace mocap {

// Why a packet was rejected. The protocol clients count rejections by kind
// (FrameSourceStats::protocol_errors, under ToString's names).
enum class PacketErrorKind {
  kTruncated,           // shorter than its header or one of its fields
  kOversized,           // bytes after the declared payload or after the last field
  kUnsupportedVersion,  // a protocol version the decoder does not know
  kUnknownMessage,      // a message (packet) type the client does not expect
  kBadValue,            // a negative or impossible count, an unterminated name, an unknown type
  kUnknownModel,        // data that the descriptions (model definitions, labels) do not describe
  kSilentServer,        // (the client) nothing from the server for a while: connecting again
  kConnectionLost,      // (a TCP client) the server closed the connection or reset it
  kServerError,         // (QTM) an error packet from the server
};
constexpr int kNumPacketErrorKinds = 9;
const char* ToString(PacketErrorKind kind);

enum class ByteOrder { kLittleEndian, kBigEndian };

float FloatFromBits(uint32_t bits);
uint32_t BitsFromFloat(float value);

class PacketReader {
 public:
  explicit PacketReader(const std::string& bytes, ByteOrder order = ByteOrder::kLittleEndian,
                        size_t begin = 0, size_t end = std::string::npos)
      : bytes_(bytes),
        order_(order),
        offset_(begin),
        end_(end == std::string::npos || end > bytes.size() ? bytes.size() : end) {}

  bool ok() const { return ok_; }
  size_t offset() const { return offset_; }
  size_t remaining() const { return end_ > offset_ ? end_ - offset_ : 0; }
  PacketErrorKind kind() const { return kind_; }
  const std::string& error() const { return error_; }

  void Fail(PacketErrorKind kind, const std::string& message) {
    if (!ok_) return;
    ok_ = false;
    kind_ = kind;
    error_ = message;
  }

  // An unsigned integer of `size` bytes (1..8) in the reader's byte order.
  uint64_t Unsigned(size_t size, const char* field) {
    if (!Need(size, field)) return 0;
    uint64_t value = 0;
    for (size_t i = 0; i < size; ++i) {
      const uint64_t byte = static_cast<unsigned char>(bytes_[offset_ + i]);
      value |= order_ == ByteOrder::kLittleEndian ? byte << (8 * i) : byte << (8 * (size - 1 - i));
    }
    offset_ += size;
    return value;
  }
  int64_t Int64(const char* field) { return static_cast<int64_t>(Unsigned(8, field)); }
  int32_t Int32(const char* field) { return static_cast<int32_t>(Unsigned(4, field)); }
  int16_t Int16(const char* field) { return static_cast<int16_t>(Unsigned(2, field)); }
  float Float(const char* field) { return FloatFromBits(static_cast<uint32_t>(Unsigned(4, field))); }
  double Double(const char* field) {
    const uint64_t raw = Unsigned(8, field);
    double value;
    std::memcpy(&value, &raw, 8);
    return value;
  }
  void Skip(size_t size, const char* field) {
    if (Need(size, field)) offset_ += size;
  }
  // A NUL-terminated string shorter than max_bytes (NUL included).
  std::string Name(const char* field, size_t max_bytes) {
    if (!ok_) return "";
    const size_t found = bytes_.find('\0', offset_);
    const bool unterminated = found == std::string::npos || found >= end_;
    if (unterminated || found - offset_ >= max_bytes) {
      Fail(unterminated ? PacketErrorKind::kTruncated : PacketErrorKind::kBadValue,
           std::string(field) + " at byte " + std::to_string(offset_) +
               (unterminated ? ": the name has no terminating NUL"
                             : ": the name is longer than " + std::to_string(max_bytes - 1) +
                                   " bytes"));
      return "";
    }
    std::string name = bytes_.substr(offset_, found - offset_);
    offset_ = found + 1;
    return name;
  }
  // A signed 32-bit count of items of at least min_item_bytes each: negative or
  // more than the rest of the packet could hold is an error.
  int Count(const char* field, size_t min_item_bytes) {
    const size_t at = offset_;
    const int32_t count = Int32(field);
    if (!ok_) return 0;
    if (count < 0 || static_cast<uint64_t>(count) * min_item_bytes > remaining()) {
      Fail(count < 0 ? PacketErrorKind::kBadValue : PacketErrorKind::kTruncated,
           std::string(field) + " at byte " + std::to_string(at) + ": " + std::to_string(count) +
               (count < 0 ? " is negative"
                          : " items do not fit in the " + std::to_string(remaining()) +
                                " bytes that remain"));
      return 0;
    }
    return count;
  }
  // After the last field: bytes left over are an error (the layout was misread).
  void ExpectEnd(const char* what) {
    if (ok_ && remaining() != 0) {
      Fail(PacketErrorKind::kOversized, std::string(what) + ": " + std::to_string(remaining()) +
                                            " bytes after the last field (at byte " +
                                            std::to_string(offset_) + ")");
    }
  }
  // Copies the first failure out (when kind / error are given); the reader's ok().
  bool Finish(PacketErrorKind* kind, std::string* error) const {
    if (ok_) return true;
    if (kind != nullptr) *kind = kind_;
    if (error != nullptr) *error = error_;
    return false;
  }

 private:
  bool Need(size_t size, const char* field) {
    if (!ok_) return false;
    if (remaining() < size) {
      Fail(PacketErrorKind::kTruncated, std::string(field) + " at byte " +
                                            std::to_string(offset_) + ": needs " +
                                            std::to_string(size) + " bytes, " +
                                            std::to_string(remaining()) + " remain");
      return false;
    }
    return true;
  }

  const std::string& bytes_;
  ByteOrder order_;
  size_t offset_;
  size_t end_;
  bool ok_ = true;
  PacketErrorKind kind_ = PacketErrorKind::kTruncated;
  std::string error_;
};

class PacketWriter {
 public:
  explicit PacketWriter(ByteOrder order = ByteOrder::kLittleEndian) : order_(order) {}
  void Unsigned(uint64_t value, size_t size) {
    for (size_t i = 0; i < size; ++i) {
      const size_t shift = order_ == ByteOrder::kLittleEndian ? 8 * i : 8 * (size - 1 - i);
      bytes_.push_back(static_cast<char>((value >> shift) & 0xff));
    }
  }
  void Int64(int64_t value) { Unsigned(static_cast<uint64_t>(value), 8); }
  void Int32(int32_t value) { Unsigned(static_cast<uint32_t>(value), 4); }
  void Int16(int16_t value) { Unsigned(static_cast<uint16_t>(value), 2); }
  void Float(float value) { Unsigned(BitsFromFloat(value), 4); }
  void Double(double value) {
    uint64_t raw;
    std::memcpy(&raw, &value, 8);
    Unsigned(raw, 8);
  }
  // A NUL-terminated name, cut to max_bytes - 1 characters.
  void Name(const std::string& name, size_t max_bytes) {
    bytes_.append(name.substr(0, max_bytes - 1));
    bytes_.push_back('\0');
  }
  // A fixed-size, NUL-padded name of max_bytes bytes.
  void FixedName(const std::string& name, size_t max_bytes) {
    std::string field = name.substr(0, max_bytes - 1);
    field.resize(max_bytes, '\0');
    bytes_.append(field);
  }
  std::string& bytes() { return bytes_; }

 private:
  ByteOrder order_;
  std::string bytes_;
};

}  // namespace mocap
