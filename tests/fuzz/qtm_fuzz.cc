// libFuzzer target for the QTM RT depacketizer (mocap/io/qtm.h): the first
// byte picks the byte order and what the rest is fed to (a TCP stream cut
// into packets, one UDP datagram, or the GetParameters 3D XML). Any bytes
// either fail with a message or decode; a decoded data packet encodes and
// decodes again to the same time stamp, frame number and components (bit for
// bit), and parsed labels write and parse back to the same labels.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "mocap/io/qtm.h"

namespace {

namespace qtm = mocap::qtm;

void Require(bool condition, const char* what) {
  if (condition) return;
  std::fprintf(stderr, "qtm_fuzz: %s\n", what);
  std::abort();
}

bool SameBits(const qtm::Vector3f& a, const qtm::Vector3f& b) {
  return std::memcmp(&a, &b, sizeof(qtm::Vector3f)) == 0;
}

void CheckData(const std::string& payload, mocap::ByteOrder order) {
  qtm::DataPacket packet;
  qtm::ErrorKind kind;
  std::string error;
  if (!qtm::DecodeData(payload, order, &packet, &kind, &error)) {
    Require(!error.empty(), "a rejected data packet must explain itself");
    return;
  }
  qtm::DataPacket back;
  Require(qtm::DecodeData(qtm::EncodeData(packet, order), order, &back, &kind, &error),
          "a decoded data packet encodes to bytes that decode");
  Require(back.timestamp_us == packet.timestamp_us && back.frame_number == packet.frame_number,
          "time stamp and frame number");
  Require(back.has_3d == packet.has_3d && back.has_3d_no_labels == packet.has_3d_no_labels &&
              back.has_6d == packet.has_6d,
          "components");
  Require(back.markers_mm.size() == packet.markers_mm.size(), "3D marker count");
  for (size_t m = 0; m < packet.markers_mm.size(); ++m) {
    Require(SameBits(back.markers_mm[m], packet.markers_mm[m]), "3D marker position");
  }
  Require(back.unlabelled_mm.size() == packet.unlabelled_mm.size(), "3DNoLabels count");
  for (size_t m = 0; m < packet.unlabelled_mm.size(); ++m) {
    Require(SameBits(back.unlabelled_mm[m].position_mm, packet.unlabelled_mm[m].position_mm) &&
                back.unlabelled_mm[m].id == packet.unlabelled_mm[m].id,
            "3DNoLabels marker");
  }
  Require(back.bodies.size() == packet.bodies.size(), "6D body count");
  for (size_t b = 0; b < packet.bodies.size(); ++b) {
    Require(SameBits(back.bodies[b].position_mm, packet.bodies[b].position_mm) &&
                std::memcmp(back.bodies[b].rotation.data(), packet.bodies[b].rotation.data(),
                            sizeof(float) * 9) == 0,
            "6D body");
  }
}

void CheckPacket(uint32_t type, const std::string& payload, mocap::ByteOrder order) {
  if (type == qtm::kData) {
    CheckData(payload, order);
  } else if (type == qtm::kXml) {
    std::vector<std::string> labels, back;
    std::string error;
    if (qtm::Parse3dLabels(qtm::PayloadText(payload), &labels, &error)) {
      Require(qtm::Parse3dLabels(qtm::Make3dParametersXml(labels, {1, 24}), &back, &error) &&
                  back == labels,
              "labels write and parse back");
    } else {
      Require(!error.empty(), "rejected parameters must explain themselves");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const mocap::ByteOrder order =
      (data[0] & 1) != 0 ? mocap::ByteOrder::kBigEndian : mocap::ByteOrder::kLittleEndian;
  const int mode = (data[0] >> 1) % 3;
  std::string bytes(reinterpret_cast<const char*>(data + 1), size - 1);
  std::string error;
  qtm::ErrorKind kind;
  if (mode == 0) {  // a TCP stream: packet after packet until one is incomplete or impossible
    while (true) {
      bool complete = false;
      uint32_t type = 0;
      std::string payload;
      if (!qtm::TakePacket(&bytes, order, &complete, &type, &payload, &kind, &error)) {
        Require(!error.empty(), "an impossible header must explain itself");
        break;
      }
      if (!complete) break;
      CheckPacket(type, payload, order);
    }
  } else if (mode == 1) {  // one datagram
    uint32_t type = 0;
    std::string payload;
    if (qtm::SplitPacket(bytes, order, &type, &payload, &kind, &error)) {
      CheckPacket(type, payload, order);
    } else {
      Require(!error.empty(), "a rejected datagram must explain itself");
    }
  } else {  // the parameters XML
    CheckPacket(qtm::kXml, bytes, order);
  }
  mocap::ByteOrder detected;
  qtm::DetectByteOrder(bytes, &detected);
  return 0;
}
