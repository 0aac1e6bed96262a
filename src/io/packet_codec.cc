#include "mocap/io/packet_codec.h"

namespace mocap {

const char* ToString(PacketErrorKind kind) {
  switch (kind) {
    case PacketErrorKind::kTruncated: return "truncated";
    case PacketErrorKind::kOversized: return "oversized";
    case PacketErrorKind::kUnsupportedVersion: return "unsupported_version";
    case PacketErrorKind::kUnknownMessage: return "unknown_message";
    case PacketErrorKind::kBadValue: return "bad_value";
    case PacketErrorKind::kUnknownModel: return "unknown_model";
    case PacketErrorKind::kSilentServer: return "silent_server";
    case PacketErrorKind::kConnectionLost: return "connection_lost";
    case PacketErrorKind::kServerError: return "server_error";
  }
  return "unknown";
}

float FloatFromBits(uint32_t bits) {
  float value;
  std::memcpy(&value, &bits, 4);
  return value;
}

uint32_t BitsFromFloat(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, 4);
  return bits;
}

}  // namespace mocap
