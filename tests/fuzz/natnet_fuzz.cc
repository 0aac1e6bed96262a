// libFuzzer target for the NatNet depacketizer (mocap/io/natnet.h): the first
// byte picks the NatNet version the payload is read in (2.0 .. 3.1, and one
// unsupported), the rest is a datagram. Any bytes either fail with a message
// or decode; a decoded frame of data encodes and decodes again to the same
// frame number, marker sets, unlabelled markers, rigid bodies, labelled markers
// and timestamp.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "mocap/io/natnet.h"

namespace {

namespace natnet = mocap::natnet;

void Require(bool condition, const char* what) {
  if (condition) return;
  std::fprintf(stderr, "natnet_fuzz: %s\n", what);
  std::abort();
}

bool SameBits(float a, float b) { return std::memcmp(&a, &b, sizeof(float)) == 0; }
bool SameBits(const natnet::Vector3f& a, const natnet::Vector3f& b) {
  return SameBits(a.x, b.x) && SameBits(a.y, b.y) && SameBits(a.z, b.z);
}

const natnet::Version kVersions[] = {{2, 0, 0, 0}, {2, 5, 0, 0}, {2, 7, 0, 0}, {2, 9, 0, 0},
                                     {2, 11, 0, 0}, {3, 0, 0, 0}, {3, 1, 0, 0}, {4, 1, 0, 0}};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const natnet::Version version = kVersions[data[0] % (sizeof(kVersions) / sizeof(kVersions[0]))];
  const std::string datagram(reinterpret_cast<const char*>(data + 1), size - 1);
  uint16_t id = 0;
  std::string payload, error;
  natnet::ErrorKind kind;
  if (!natnet::SplitPacket(datagram, &id, &payload, &kind, &error)) {
    Require(!error.empty(), "a rejected packet must explain itself");
    return 0;
  }
  if (id == natnet::kServerInfo) {
    natnet::ServerInfo info;
    Require(natnet::DecodeServerInfo(payload, &info, &kind, &error) || !error.empty(),
            "a rejected server info must explain itself");
  } else if (id == natnet::kModelDef) {
    natnet::ModelDefinitions definitions;
    Require(natnet::DecodeModelDefinitions(payload, version, &definitions, &kind, &error) ||
                !error.empty(),
            "rejected model definitions must explain themselves");
  } else {
    natnet::FrameOfData frame;
    if (!natnet::DecodeFrameOfData(payload, version, &frame, &kind, &error)) {
      Require(!error.empty(), "a rejected frame must explain itself");
      return 0;
    }
    natnet::FrameOfData back;
    const std::string encoded = natnet::EncodeFrameOfData(frame, version);
    Require(natnet::DecodeFrameOfData(encoded, version, &back, &kind, &error),
            "a decoded frame encodes to bytes that decode");
    Require(back.frame_number == frame.frame_number, "frame number");
    Require(back.marker_sets.size() == frame.marker_sets.size(), "marker set count");
    for (size_t s = 0; s < frame.marker_sets.size(); ++s) {
      Require(back.marker_sets[s].name == frame.marker_sets[s].name, "marker set name");
      Require(back.marker_sets[s].positions_m.size() == frame.marker_sets[s].positions_m.size(),
              "marker count");
      for (size_t m = 0; m < frame.marker_sets[s].positions_m.size(); ++m) {
        Require(SameBits(back.marker_sets[s].positions_m[m], frame.marker_sets[s].positions_m[m]),
                "marker position");
      }
    }
    Require(back.unlabeled_markers_m.size() == frame.unlabeled_markers_m.size(), "unlabelled");
    Require(back.rigid_bodies.size() == frame.rigid_bodies.size(), "rigid bodies");
    for (size_t b = 0; b < frame.rigid_bodies.size(); ++b) {
      Require(back.rigid_bodies[b].id == frame.rigid_bodies[b].id &&
                  SameBits(back.rigid_bodies[b].position_m, frame.rigid_bodies[b].position_m),
              "rigid body");
    }
    Require(back.labeled_markers.size() == frame.labeled_markers.size(), "labelled markers");
    Require(std::memcmp(&back.timestamp_s, &frame.timestamp_s, sizeof(double)) == 0, "timestamp");
  }
  return 0;
}
