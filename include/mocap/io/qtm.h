// The Qualisys Track Manager real-time protocol (QTM RT), written from its
// public description and checked against Qualisys' open SDKs (read, not
// copied): pure functions over byte buffers, an encoder for the emulator
// (mocap_replay --output=qtm://) and a decoder for the client
// (mocap_estimator --input=qtm://). docs/live_input.md describes the exchange.
//
// Every packet: uint32 size (the whole packet, these 8 header bytes
// included), uint32 type, payload. The byte order is that of the port the
// client connected to: QTM's 22223 is little-endian, 22224 big-endian, and
// its legacy 22222 (protocol 1.0) big-endian; the client reads it from the
// greeting's header. Command, error and XML payloads are NUL-terminated text.
// A data packet: int64 timestamp (microseconds), uint32 frame number, uint32
// component count, then components, each uint32 size (its 8 header bytes
// included), uint32 type, body. Positions are float32 millimetres (protocol
// 1.8 and later; doubles before); a labelled marker not seen is NaN.
//
// The decoders never throw and never abort on any input: malformed bytes give
// false, a kind and a message naming the field and its byte offset.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "mocap/io/packet_codec.h"

namespace mocap {
namespace qtm {

enum PacketType : uint32_t {
  kError = 0,
  kCommand = 1,
  kXml = 2,
  kData = 3,
  kNoMoreData = 4,
  kC3dFile = 5,
  kEvent = 6,
  kDiscover = 7,
  kQtmFile = 8,
};

enum ComponentType : uint32_t {
  k3d = 1,
  k3dNoLabels = 2,
  kAnalog = 3,
  kForce = 4,
  k6d = 5,
  k6dEuler = 6,
  k2d = 7,
  k2dLinearized = 8,
  k3dResidual = 9,
  k3dNoLabelsResidual = 10,
  k6dResidual = 11,
  k6dEulerResidual = 12,
  // 13 .. 19: analog single, image, force single, gaze vector, timecode, skeleton, eye tracker
};

// QTM's ports: base 22222 (legacy, protocol 1.0 only), 22223 little-endian,
// 22224 big-endian (versions 1.1 and later), 22226 UDP discovery.
constexpr int kLegacyPort = 22222;
constexpr int kLittleEndianPort = 22223;
constexpr int kBigEndianPort = 22224;
constexpr size_t kHeaderBytes = 8;
constexpr size_t kComponentHeaderBytes = 8;
// Larger packets are refused (QTM's largest are images; marker data are far smaller).
constexpr size_t kMaxPacketBytes = 16 * 1024 * 1024;
constexpr const char* kGreeting = "QTM RT Interface connected";

using ErrorKind = PacketErrorKind;
using ::mocap::ToString;

struct Version {
  int major = 0, minor = 0;
  bool AtLeast(int at_least_major, int at_least_minor) const {
    return major > at_least_major || (major == at_least_major && minor >= at_least_minor);
  }
  bool operator==(const Version& other) const {
    return major == other.major && minor == other.minor;
  }
  std::string ToString() const { return std::to_string(major) + "." + std::to_string(minor); }
};
// "1.24" -> {1, 24}; false for anything else.
bool ParseVersion(const std::string& text, Version* version);
// The layouts this decoder knows: 1.8 (float32 positions) to 1.26. False with
// a message otherwise.
bool IsSupportedVersion(const Version& version, std::string* error);
// What the client asks for: the Python SDK's default (qtm_rt.connect).
constexpr Version kClientVersion{1, 24};
constexpr Version kMinVersion{1, 8};
constexpr Version kMaxVersion{1, 26};

struct Vector3f {
  float x = 0.0f, y = 0.0f, z = 0.0f;
};

struct UnlabelledMarker {
  Vector3f position_mm;
  uint32_t id = 0;
};

struct Body6d {
  Vector3f position_mm;
  std::array<float, 9> rotation{};  // 3x3 rotation matrix, in the order sent
};

// What the client needs from a data packet: the 3D (labelled, in the order of
// the labels of GetParameters 3D), 3DNoLabels and 6D components; other
// components are skipped and counted.
struct DataPacket {
  int64_t timestamp_us = 0;
  uint32_t frame_number = 0;
  bool has_3d = false;
  uint16_t drop_rate_2d = 0, out_of_sync_rate_2d = 0;  // of the 3D component
  std::vector<Vector3f> markers_mm;                     // NaN: not seen
  bool has_3d_no_labels = false;
  std::vector<UnlabelledMarker> unlabelled_mm;
  bool has_6d = false;
  std::vector<Body6d> bodies;
  int other_components = 0;
};

// A labelled position that means "not seen": NaN (QTM's), or any non-finite coordinate.
bool IsUnseenMarker(const Vector3f& position_mm);

// --- Packets ---------------------------------------------------------------
std::string MakePacket(uint32_t type, const std::string& payload, ByteOrder order);
// A command, error or XML packet: the text and its NUL.
std::string MakeTextPacket(uint32_t type, const std::string& text, ByteOrder order);
// Reads a packet header: size and type. False (kBadValue) for a size below 8
// or (kOversized) above kMaxPacketBytes: a stream then cannot be followed.
bool ReadHeader(const std::string& bytes, size_t offset, ByteOrder order, uint32_t* size,
                uint32_t* type, ErrorKind* kind, std::string* error);
// The byte order of a server's first packet (its greeting): the one in which
// the header reads as a command packet of at most 256 bytes. False when neither does.
bool DetectByteOrder(const std::string& first_bytes, ByteOrder* order);
// One whole datagram (UDP): header, then exactly the payload its size declares.
bool SplitPacket(const std::string& datagram, ByteOrder order, uint32_t* type,
                 std::string* payload, ErrorKind* kind, std::string* error);
// Takes the first whole packet off the front of a TCP stream buffer. *complete
// false (and true returned) when more bytes are needed. False when the header
// is impossible (the stream cannot be followed).
bool TakePacket(std::string* buffer, ByteOrder order, bool* complete, uint32_t* type,
                std::string* payload, ErrorKind* kind, std::string* error);
// The text of a command, error or XML payload (up to its first NUL; a payload
// without a NUL is taken whole).
std::string PayloadText(const std::string& payload);

// --- Data packets ------------------------------------------------------------
// The encoder writes the components that are present (has_*), in the order 3D, 3DNoLabels, 6D.
std::string EncodeData(const DataPacket& packet, ByteOrder order);
bool DecodeData(const std::string& payload, ByteOrder order, DataPacket* packet,
                ErrorKind* kind, std::string* error);

// --- Parameters (GetParameters 3D) -------------------------------------------
// <QTM_Parameters_Ver_1.24><The_3D>...<Labels>N</Labels><Label><Name>...</Name>...
std::string Make3dParametersXml(const std::vector<std::string>& labels, const Version& version);
// The labels of The_3D, in order. False with a message when the XML has no
// The_3D element or its label count disagrees with its Label elements.
bool Parse3dLabels(const std::string& xml, std::vector<std::string>* labels, std::string* error);

}  // namespace qtm
}  // namespace mocap
