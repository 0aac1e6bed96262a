// The OptiTrack NatNet protocol (Motive's streaming), depacketized directly,
// written from the protocol's public description (no vendor SDK): pure
// functions over byte buffers, an encoder for the emulator (mocap_replay
// --output=natnet://) and a decoder for the client (mocap_estimator
// --input=natnet://). docs/live_input.md describes the channels and fields.
//
// Every packet: uint16 message id, uint16 payload byte count, payload; all
// little-endian, floats IEEE-754 single, strings NUL-terminated.
// The frame-of-data and model-definition layouts depend on the NatNet
// version the server announces in its server info; supported: 2.0 .. 3.1
// (what Motive 1.x and 2.x stream; Motive 3 streams 4.x unless its bitstream
// version is set to 3.1). Other versions are refused with a clear message.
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
namespace natnet {

enum MessageId : uint16_t {
  kConnect = 0,
  kServerInfo = 1,
  kRequest = 2,
  kResponse = 3,
  kRequestModelDef = 4,
  kModelDef = 5,
  kRequestFrameOfData = 6,
  kFrameOfData = 7,
  kMessageString = 8,
  kDisconnect = 9,
  kKeepAlive = 10,
  kUnrecognizedRequest = 100,
};

constexpr int kDefaultCommandPort = 1510;
constexpr int kDefaultDataPort = 1511;
constexpr const char* kDefaultMulticastGroup = "239.255.42.99";
// The header's byte count is a uint16: no payload can be longer.
constexpr size_t kMaxPayloadBytes = 65535;
constexpr size_t kHeaderBytes = 4;
// sSender: a 256-byte name, the application's and the NatNet version (4 bytes each).
constexpr size_t kNameBytes = 256;
constexpr size_t kSenderBytes = kNameBytes + 4 + 4;

// Why a packet was rejected (the kinds shared by the protocol decoders,
// mocap/io/packet_codec.h). The client counts rejections by kind.
using ErrorKind = PacketErrorKind;
using ::mocap::ToString;

struct Version {
  int major = 0, minor = 0, build = 0, revision = 0;
  // True when this version is at least major.minor.
  bool AtLeast(int at_least_major, int at_least_minor) const {
    return major > at_least_major || (major == at_least_major && minor >= at_least_minor);
  }
  std::string ToString() const;
};
// The versions whose layouts this decoder knows: 2.0 .. 3.1. False with a
// message that says what to set in Motive otherwise.
bool IsSupportedVersion(const Version& version, std::string* error);

struct Vector3f {
  float x = 0.0f, y = 0.0f, z = 0.0f;
};

struct ServerInfo {
  std::string application;             // "Motive"
  std::array<uint8_t, 4> application_version{};
  Version natnet;                      // the bitstream version of the frames
  // NatNet 3.0 and later append these (absent: has_connection_info false).
  bool has_connection_info = false;
  uint64_t high_resolution_clock_hz = 0;
  uint16_t data_port = 0;
  bool multicast = false;
  std::array<uint8_t, 4> multicast_group{};
};

// A marker set's description: its name and its markers' names, in the order
// of the positions in every frame.
struct MarkerSetDescription {
  std::string name;
  std::vector<std::string> marker_names;
};

// What the client needs from NAT_MODELDEF: the marker sets. Rigid bodies,
// skeletons, force plates, devices and cameras are parsed (to find the next
// description) and counted.
struct ModelDefinitions {
  std::vector<MarkerSetDescription> marker_sets;
  int rigid_bodies = 0;
  int skeletons = 0;
  int other_descriptions = 0;  // force plates, devices, cameras
};

struct MarkerSetFrame {
  std::string name;
  std::vector<Vector3f> positions_m;  // in the order of its description's names
};

struct RigidBodyFrame {
  int32_t id = 0;
  Vector3f position_m;
  std::array<float, 4> q_xyzw{{0.0f, 0.0f, 0.0f, 1.0f}};
  float mean_error_m = 0.0f;
  bool tracking_valid = true;  // params bit 0 (NatNet 2.6 and later)
};

struct LabeledMarkerFrame {
  int32_t id = 0;  // NatNet 3: model id << 16 | marker id
  Vector3f position_m;
  float size_m = 0.0f;
  int16_t params = 0;  // bit 0: occluded (2.6 and later)
  float residual_m = 0.0f;  // 3.0 and later
};

struct FrameOfData {
  int32_t frame_number = 0;
  std::vector<MarkerSetFrame> marker_sets;
  std::vector<Vector3f> unlabeled_markers_m;
  std::vector<RigidBodyFrame> rigid_bodies;
  int skeletons = 0;  // parsed and counted, not kept
  std::vector<LabeledMarkerFrame> labeled_markers;
  int force_plates = 0, devices = 0;  // parsed and counted, not kept
  uint32_t timecode = 0, timecode_subframe = 0;
  double timestamp_s = 0.0;  // the capture system's clock (float before 2.7)
  uint16_t params = 0;       // bit 0 recording, bit 1 tracked models changed
};

// A marker set position that means "not seen": Motive sends occluded marker-set
// markers as (0, 0, 0); a non-finite position is also taken as not seen.
bool IsUnseenMarker(const Vector3f& position_m);

// --- Packets ---------------------------------------------------------------
// Header and payload. False (kTruncated / kOversized) when the datagram is
// shorter or longer than the header says.
bool SplitPacket(const std::string& datagram, uint16_t* message_id, std::string* payload,
                 ErrorKind* kind, std::string* error);
std::string MakePacket(uint16_t message_id, const std::string& payload);

// --- Server info (NAT_SERVERINFO, the answer to NAT_CONNECT) ---------------
std::string EncodeServerInfo(const ServerInfo& info);
bool DecodeServerInfo(const std::string& payload, ServerInfo* info, ErrorKind* kind,
                      std::string* error);
// The payload of NAT_CONNECT: the client's sSender (name and versions).
std::string EncodeConnect(const std::string& client_name, const Version& natnet);

// --- Model definitions (NAT_MODELDEF) --------------------------------------
// The encoder writes marker sets only (what the emulator serves).
std::string EncodeModelDefinitions(const ModelDefinitions& definitions, const Version& version);
bool DecodeModelDefinitions(const std::string& payload, const Version& version,
                            ModelDefinitions* definitions, ErrorKind* kind, std::string* error);

// --- Frame of data (NAT_FRAMEOFDATA) ---------------------------------------
// The encoder writes marker sets, unlabelled markers, rigid bodies and
// labelled markers; no skeletons, force plates or devices.
std::string EncodeFrameOfData(const FrameOfData& frame, const Version& version);
bool DecodeFrameOfData(const std::string& payload, const Version& version, FrameOfData* frame,
                       ErrorKind* kind, std::string* error);

}  // namespace natnet
}  // namespace mocap
