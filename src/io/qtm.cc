#include "mocap/io/qtm.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "mocap/io/xml_text.h"

namespace mocap {
namespace qtm {
namespace {

constexpr size_t kMaxGreetingBytes = 256;

Vector3f ReadVector(PacketReader* in, const char* field) {
  Vector3f v;
  v.x = in->Float(field);
  v.y = in->Float(field);
  v.z = in->Float(field);
  return v;
}

void WriteVector(const Vector3f& v, PacketWriter* out) {
  out->Float(v.x);
  out->Float(v.y);
  out->Float(v.z);
}

// A component's size field, patched in once its body is written.
void PatchSize(std::string* bytes, size_t at, ByteOrder order) {
  PacketWriter size(order);
  size.Unsigned(bytes->size() - at, 4);
  bytes->replace(at, 4, size.bytes());
}

// The text of the first <tag>...</tag> in [begin, end), or false.
bool ElementText(const std::string& xml, const std::string& tag, size_t begin, size_t end,
                 std::string* text, size_t* after) {
  const std::string open = "<" + tag + ">", close = "</" + tag + ">";
  const size_t start = xml.find(open, begin);
  if (start == std::string::npos || start >= end) return false;
  const size_t stop = xml.find(close, start + open.size());
  if (stop == std::string::npos || stop + close.size() > end) return false;
  *text = xml.substr(start + open.size(), stop - start - open.size());
  if (after != nullptr) *after = stop + close.size();
  return true;
}

std::string Trim(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return "";
  return text.substr(first, text.find_last_not_of(" \t\r\n") - first + 1);
}

}  // namespace

bool ParseVersion(const std::string& text, Version* version) {
  int major = -1, minor = -1, consumed = 0;
  if (std::sscanf(text.c_str(), "%3d.%3d%n", &major, &minor, &consumed) != 2 ||
      static_cast<size_t>(consumed) != text.size() || major < 0 || minor < 0 ||
      text.find_first_of("+- ") != std::string::npos) {
    return false;
  }
  version->major = major;
  version->minor = minor;
  return true;
}

bool IsSupportedVersion(const Version& version, std::string* error) {
  if (version.AtLeast(kMinVersion.major, kMinVersion.minor) &&
      kMaxVersion.AtLeast(version.major, version.minor)) {
    return true;
  }
  *error = "QTM RT protocol version " + version.ToString() + " is not supported (supported: " +
           kMinVersion.ToString() + " to " + kMaxVersion.ToString() + ")";
  return false;
}

bool IsUnseenMarker(const Vector3f& p) {
  return !std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z);
}

std::string MakePacket(uint32_t type, const std::string& payload, ByteOrder order) {
  PacketWriter out(order);
  out.Unsigned(kHeaderBytes + payload.size(), 4);
  out.Unsigned(type, 4);
  out.bytes().append(payload);
  return out.bytes();
}

std::string MakeTextPacket(uint32_t type, const std::string& text, ByteOrder order) {
  return MakePacket(type, text + std::string(1, '\0'), order);
}

bool ReadHeader(const std::string& bytes, size_t offset, ByteOrder order, uint32_t* size,
                uint32_t* type, ErrorKind* kind, std::string* error) {
  PacketReader in(bytes, order, offset);
  *size = static_cast<uint32_t>(in.Unsigned(4, "header size"));
  *type = static_cast<uint32_t>(in.Unsigned(4, "header type"));
  if (in.ok() && *size < kHeaderBytes) {
    in.Fail(ErrorKind::kBadValue, "header size " + std::to_string(*size) +
                                      " is smaller than the 8-byte header itself");
  } else if (in.ok() && *size > kMaxPacketBytes) {
    in.Fail(ErrorKind::kOversized, "header size " + std::to_string(*size) +
                                       " is larger than the " + std::to_string(kMaxPacketBytes) +
                                       " bytes a packet may have");
  }
  return in.Finish(kind, error);
}

bool DetectByteOrder(const std::string& first_bytes, ByteOrder* order) {
  for (ByteOrder candidate : {ByteOrder::kLittleEndian, ByteOrder::kBigEndian}) {
    uint32_t size = 0, type = 0;
    if (ReadHeader(first_bytes, 0, candidate, &size, &type, nullptr, nullptr) &&
        size <= kMaxGreetingBytes && (type == kCommand || type == kError)) {
      *order = candidate;
      return true;
    }
  }
  return false;
}

bool SplitPacket(const std::string& datagram, ByteOrder order, uint32_t* type,
                 std::string* payload, ErrorKind* kind, std::string* error) {
  uint32_t size = 0;
  if (!ReadHeader(datagram, 0, order, &size, type, kind, error)) return false;
  if (datagram.size() != size) {
    if (kind != nullptr) {
      *kind = datagram.size() < size ? ErrorKind::kTruncated : ErrorKind::kOversized;
    }
    if (error != nullptr) {
      *error = "header size " + std::to_string(size) + ": the datagram has " +
               std::to_string(datagram.size()) + " bytes";
    }
    return false;
  }
  *payload = datagram.substr(kHeaderBytes);
  return true;
}

bool TakePacket(std::string* buffer, ByteOrder order, bool* complete, uint32_t* type,
                std::string* payload, ErrorKind* kind, std::string* error) {
  *complete = false;
  if (buffer->size() < kHeaderBytes) return true;
  uint32_t size = 0;
  if (!ReadHeader(*buffer, 0, order, &size, type, kind, error)) return false;
  if (buffer->size() < size) return true;
  *payload = buffer->substr(kHeaderBytes, size - kHeaderBytes);
  buffer->erase(0, size);
  *complete = true;
  return true;
}

std::string PayloadText(const std::string& payload) {
  return payload.substr(0, payload.find('\0'));
}

std::string EncodeData(const DataPacket& packet, ByteOrder order) {
  PacketWriter out(order);
  out.Int64(packet.timestamp_us);
  out.Unsigned(packet.frame_number, 4);
  out.Unsigned(static_cast<uint32_t>(packet.has_3d) + packet.has_3d_no_labels + packet.has_6d, 4);
  std::string& bytes = out.bytes();
  // One component: size (patched once the body is written), type, item count,
  // the 2D rates, then each item.
  auto component = [&](ComponentType type, size_t count, const auto& write_item) {
    const size_t at = bytes.size();
    out.Unsigned(0, 4);
    out.Unsigned(type, 4);
    out.Unsigned(count, 4);
    out.Unsigned(packet.drop_rate_2d, 2);
    out.Unsigned(packet.out_of_sync_rate_2d, 2);
    for (size_t i = 0; i < count; ++i) write_item(i);
    PatchSize(&bytes, at, order);
  };
  if (packet.has_3d) {
    component(k3d, packet.markers_mm.size(), [&](size_t i) { WriteVector(packet.markers_mm[i], &out); });
  }
  if (packet.has_3d_no_labels) {
    component(k3dNoLabels, packet.unlabelled_mm.size(), [&](size_t i) {
      WriteVector(packet.unlabelled_mm[i].position_mm, &out);
      out.Unsigned(packet.unlabelled_mm[i].id, 4);
    });
  }
  if (packet.has_6d) {
    component(k6d, packet.bodies.size(), [&](size_t i) {
      WriteVector(packet.bodies[i].position_mm, &out);
      for (float r : packet.bodies[i].rotation) out.Float(r);
    });
  }
  return bytes;
}

bool DecodeData(const std::string& payload, ByteOrder order, DataPacket* packet, ErrorKind* kind,
                std::string* error) {
  *packet = DataPacket();
  PacketReader in(payload, order);
  packet->timestamp_us = in.Int64("timestamp");
  packet->frame_number = static_cast<uint32_t>(in.Unsigned(4, "frame number"));
  const uint32_t components = static_cast<uint32_t>(in.Unsigned(4, "component count"));
  if (in.ok() && static_cast<uint64_t>(components) * kComponentHeaderBytes > in.remaining()) {
    in.Fail(ErrorKind::kTruncated, "component count " + std::to_string(components) +
                                       ": the components do not fit in the " +
                                       std::to_string(in.remaining()) + " bytes that remain");
  }
  for (uint32_t c = 0; c < components && in.ok(); ++c) {
    const size_t at = in.offset();
    const uint32_t size = static_cast<uint32_t>(in.Unsigned(4, "component size"));
    const uint32_t type = static_cast<uint32_t>(in.Unsigned(4, "component type"));
    if (!in.ok()) break;
    if (size < kComponentHeaderBytes || size - kComponentHeaderBytes > in.remaining()) {
      in.Fail(size < kComponentHeaderBytes ? ErrorKind::kBadValue : ErrorKind::kTruncated,
              "component " + std::to_string(c) + " (type " + std::to_string(type) +
                  ") at byte " + std::to_string(at) + ": size " + std::to_string(size) +
                  (size < kComponentHeaderBytes
                       ? " is smaller than its 8-byte header"
                       : " is larger than the " + std::to_string(in.remaining() + 8) +
                             " bytes that remain"));
      break;
    }
    const size_t end = at + size;
    // Each component is read within its own bytes, so that a wrong count
    // cannot read into the next one.
    PacketReader body(payload, order, in.offset(), end);
    const bool duplicate = (type == k3d && packet->has_3d) ||
                           (type == k3dNoLabels && packet->has_3d_no_labels) ||
                           (type == k6d && packet->has_6d);
    if (duplicate) {
      body.Fail(ErrorKind::kBadValue, "component " + std::to_string(c) + " at byte " +
                                          std::to_string(at) + ": a second component of type " +
                                          std::to_string(type));
    } else if (type == k3d || type == k3dNoLabels || type == k6d) {
      const size_t item_bytes = type == k3d ? 12 : type == k3dNoLabels ? 16 : 48;
      const uint32_t count = static_cast<uint32_t>(body.Unsigned(4, "component item count"));
      packet->drop_rate_2d = static_cast<uint16_t>(body.Unsigned(2, "2D drop rate"));
      packet->out_of_sync_rate_2d = static_cast<uint16_t>(body.Unsigned(2, "2D out of sync rate"));
      if (body.ok() && static_cast<uint64_t>(count) * item_bytes > body.remaining()) {
        body.Fail(ErrorKind::kTruncated,
                  "component " + std::to_string(c) + " (type " + std::to_string(type) +
                      ") at byte " + std::to_string(at) + ": " + std::to_string(count) +
                      " items of " + std::to_string(item_bytes) + " bytes do not fit in its " +
                      std::to_string(body.remaining()) + " bytes");
      }
      for (uint32_t i = 0; i < count && body.ok(); ++i) {
        if (type == k3d) {
          packet->markers_mm.push_back(ReadVector(&body, "3D marker position"));
        } else if (type == k3dNoLabels) {
          UnlabelledMarker m;
          m.position_mm = ReadVector(&body, "3D unlabelled marker position");
          m.id = static_cast<uint32_t>(body.Unsigned(4, "3D unlabelled marker id"));
          packet->unlabelled_mm.push_back(m);
        } else {
          Body6d b;
          b.position_mm = ReadVector(&body, "6D body position");
          for (float& r : b.rotation) r = body.Float("6D body rotation");
          packet->bodies.push_back(b);
        }
      }
      body.ExpectEnd(type == k3d ? "3D component" : type == k3dNoLabels ? "3DNoLabels component"
                                                                         : "6D component");
      packet->has_3d = packet->has_3d || type == k3d;
      packet->has_3d_no_labels = packet->has_3d_no_labels || type == k3dNoLabels;
      packet->has_6d = packet->has_6d || type == k6d;
    } else {
      ++packet->other_components;  // skipped whole
    }
    if (!body.ok()) return body.Finish(kind, error);
    in.Skip(size - kComponentHeaderBytes, "component body");
  }
  in.ExpectEnd("data packet");
  return in.Finish(kind, error);
}

std::string Make3dParametersXml(const std::vector<std::string>& labels, const Version& version) {
  std::string xml = "<QTM_Parameters_Ver_" + version.ToString() + ">\n  <The_3D>\n";
  xml += "    <AxisUpwards>+Z</AxisUpwards>\n";
  xml += "    <Labels>" + std::to_string(labels.size()) + "</Labels>\n";
  for (const std::string& label : labels) {
    xml += "    <Label>\n      <Name>" + XmlEscape(label) +
           "</Name>\n      <RGBColor>65280</RGBColor>\n"
           "      <Trajectory_Type>Measured</Trajectory_Type>\n    </Label>\n";
  }
  xml += "  </The_3D>\n</QTM_Parameters_Ver_" + version.ToString() + ">\n";
  return xml;
}

bool Parse3dLabels(const std::string& xml, std::vector<std::string>* labels, std::string* error) {
  labels->clear();
  std::string the_3d;
  if (!ElementText(xml, "The_3D", 0, xml.size(), &the_3d, nullptr)) {
    *error = "the parameters have no <The_3D> element (was GetParameters 3D answered?)";
    return false;
  }
  std::string count_text;
  size_t position = 0;
  if (!ElementText(the_3d, "Labels", 0, the_3d.size(), &count_text, nullptr)) {
    *error = "<The_3D> has no <Labels> count";
    return false;
  }
  char* end = nullptr;
  const std::string trimmed = Trim(count_text);
  const long count = std::strtol(trimmed.c_str(), &end, 10);
  if (trimmed.empty() || *end != '\0' || count < 0) {
    *error = "<Labels>" + count_text + "</Labels> is not a count";
    return false;
  }
  std::string label;
  while (ElementText(the_3d, "Label", position, the_3d.size(), &label, &position)) {
    std::string name;
    if (!ElementText(label, "Name", 0, label.size(), &name, nullptr)) {
      *error = "<Label> " + std::to_string(labels->size()) + " has no <Name>";
      return false;
    }
    labels->push_back(XmlUnescape(name));
  }
  if (static_cast<long>(labels->size()) != count) {
    *error = "<Labels> says " + std::to_string(count) + " labels, <The_3D> has " +
             std::to_string(labels->size()) + " <Label> elements";
    return false;
  }
  return true;
}

}  // namespace qtm
}  // namespace mocap
