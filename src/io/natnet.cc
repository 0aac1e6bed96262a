#include "mocap/io/natnet.h"

#include <cmath>
#include <cstring>

namespace mocap {
namespace natnet {
namespace {

// The shared bounds-checked reader and writer (mocap/io/packet_codec.h), with
// NatNet's vectors and names of at most kNameBytes bytes; little-endian.
class Reader : public PacketReader {
 public:
  explicit Reader(const std::string& bytes) : PacketReader(bytes) {}
  Vector3f Vector(const char* field) {
    Vector3f v;
    v.x = Float(field);
    v.y = Float(field);
    v.z = Float(field);
    return v;
  }
  std::string Name(const char* field) { return PacketReader::Name(field, kNameBytes); }
};

class Writer : public PacketWriter {
 public:
  void Vector(const Vector3f& v) {
    Float(v.x);
    Float(v.y);
    Float(v.z);
  }
  void Name(const std::string& name) { PacketWriter::Name(name, kNameBytes); }
  void FixedName(const std::string& name) { PacketWriter::FixedName(name, kNameBytes); }
};

bool Finish(const Reader& reader, ErrorKind* kind, std::string* error) {
  return reader.Finish(kind, error);
}

bool CheckVersion(const Version& version, ErrorKind* kind, std::string* error) {
  std::string message;
  if (IsSupportedVersion(version, &message)) return true;
  if (kind != nullptr) *kind = ErrorKind::kUnsupportedVersion;
  if (error != nullptr) *error = message;
  return false;
}

// A rigid body of a frame (also inside skeletons).
RigidBodyFrame ReadRigidBody(Reader* in, const Version& version) {
  RigidBodyFrame body;
  body.id = in->Int32("rigid body id");
  body.position_m = in->Vector("rigid body position");
  for (float& q : body.q_xyzw) q = in->Float("rigid body orientation");
  if (version.major < 3) {
    // Before 3.0 the frame repeats the body's markers (3.0 moved them to the description).
    const int markers = in->Count("rigid body marker count", 12);
    in->Skip(static_cast<size_t>(markers) * 12, "rigid body marker positions");
    if (version.major >= 2) {
      in->Skip(static_cast<size_t>(markers) * 4, "rigid body marker ids");
      in->Skip(static_cast<size_t>(markers) * 4, "rigid body marker sizes");
    }
  }
  if (version.major >= 2) body.mean_error_m = in->Float("rigid body mean marker error");
  if (version.AtLeast(2, 6)) body.tracking_valid = (in->Int16("rigid body params") & 0x01) != 0;
  return body;
}

void WriteRigidBody(const RigidBodyFrame& body, const Version& version, Writer* out) {
  out->Int32(body.id);
  out->Vector(body.position_m);
  for (float q : body.q_xyzw) out->Float(q);
  if (version.major < 3) out->Int32(0);  // no repeated markers
  if (version.major >= 2) out->Float(body.mean_error_m);
  if (version.AtLeast(2, 6)) out->Int16(body.tracking_valid ? 1 : 0);
}

// A rigid body description; a skeleton's bones have no marker list (the
// marker positions and labels of NatNet 3.0 belong to rigid bodies only).
void ReadRigidBodyDescription(Reader* in, const Version& version, bool skeleton_bone) {
  if (version.major >= 2) in->Name("rigid body description name");
  in->Int32("rigid body description id");
  in->Int32("rigid body description parent id");
  in->Vector("rigid body description offset");
  if (version.major >= 3 && !skeleton_bone) {
    const int markers = in->Count("rigid body description marker count", 16);
    in->Skip(static_cast<size_t>(markers) * 12, "rigid body description marker positions");
    in->Skip(static_cast<size_t>(markers) * 4, "rigid body description marker labels");
  }
}

// Force plates and devices in a frame: per channel a count of float samples.
void SkipAnalogChannels(Reader* in, const char* what) {
  in->Int32(what);  // the plate's or device's id
  const int channels = in->Count("analog channel count", 4);
  for (int c = 0; c < channels && in->ok(); ++c) {
    const int samples = in->Count("analog channel sample count", 4);
    in->Skip(static_cast<size_t>(samples) * 4, "analog channel samples");
  }
}

}  // namespace

std::string Version::ToString() const {
  return std::to_string(major) + "." + std::to_string(minor) + "." + std::to_string(build) + "." +
         std::to_string(revision);
}

bool IsSupportedVersion(const Version& version, std::string* error) {
  if (version.major == 2 || (version.major == 3 && version.minor <= 1)) return true;
  *error = "NatNet version " + version.ToString() +
           " is not supported (supported: 2.0 to 3.1; in Motive 3, set the streaming "
           "bitstream version to 3.1)";
  return false;
}

bool IsUnseenMarker(const Vector3f& p) {
  if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) return true;
  return p.x == 0.0f && p.y == 0.0f && p.z == 0.0f;
}

bool SplitPacket(const std::string& datagram, uint16_t* message_id, std::string* payload,
                 ErrorKind* kind, std::string* error) {
  Reader in(datagram);
  *message_id = static_cast<uint16_t>(in.Unsigned(2, "header message id"));
  const size_t declared = static_cast<size_t>(in.Unsigned(2, "header byte count"));
  if (in.ok() && in.remaining() < declared) {
    in.Fail(ErrorKind::kTruncated, "header byte count " + std::to_string(declared) +
                                       ": the packet has only " + std::to_string(in.remaining()) +
                                       " payload bytes");
  } else if (in.ok() && in.remaining() > declared) {
    in.Fail(ErrorKind::kOversized, "header byte count " + std::to_string(declared) +
                                       ": the packet has " + std::to_string(in.remaining()) +
                                       " payload bytes");
  }
  if (!Finish(in, kind, error)) return false;
  *payload = datagram.substr(kHeaderBytes);
  return true;
}

std::string MakePacket(uint16_t message_id, const std::string& payload) {
  Writer out;
  out.Unsigned(message_id, 2);
  // A longer payload cannot be described by the header: it is cut, and the
  // receiver sees a packet with bytes after its declared payload.
  out.Unsigned(std::min(payload.size(), kMaxPayloadBytes), 2);
  out.bytes().append(payload);
  return out.bytes();
}

std::string EncodeServerInfo(const ServerInfo& info) {
  Writer out;
  out.FixedName(info.application);
  for (uint8_t v : info.application_version) out.Unsigned(v, 1);
  out.Unsigned(static_cast<uint8_t>(info.natnet.major), 1);
  out.Unsigned(static_cast<uint8_t>(info.natnet.minor), 1);
  out.Unsigned(static_cast<uint8_t>(info.natnet.build), 1);
  out.Unsigned(static_cast<uint8_t>(info.natnet.revision), 1);
  if (info.has_connection_info) {
    out.Unsigned(info.high_resolution_clock_hz, 8);
    out.Unsigned(info.data_port, 2);
    out.Unsigned(info.multicast ? 1 : 0, 1);
    for (uint8_t v : info.multicast_group) out.Unsigned(v, 1);
  }
  return out.bytes();
}

bool DecodeServerInfo(const std::string& payload, ServerInfo* info, ErrorKind* kind,
                      std::string* error) {
  Reader in(payload);
  const size_t name_end = payload.find('\0');
  in.Skip(kNameBytes, "server info application name");
  if (!Finish(in, kind, error)) return false;
  info->application = payload.substr(0, std::min(name_end, kNameBytes));
  for (uint8_t& v : info->application_version) {
    v = static_cast<uint8_t>(in.Unsigned(1, "server info application version"));
  }
  info->natnet.major = static_cast<int>(in.Unsigned(1, "server info NatNet version"));
  info->natnet.minor = static_cast<int>(in.Unsigned(1, "server info NatNet version"));
  info->natnet.build = static_cast<int>(in.Unsigned(1, "server info NatNet version"));
  info->natnet.revision = static_cast<int>(in.Unsigned(1, "server info NatNet version"));
  info->has_connection_info = in.ok() && in.remaining() >= 15;
  if (info->has_connection_info) {
    info->high_resolution_clock_hz = in.Unsigned(8, "server info clock frequency");
    info->data_port = static_cast<uint16_t>(in.Unsigned(2, "server info data port"));
    info->multicast = in.Unsigned(1, "server info multicast flag") != 0;
    for (uint8_t& v : info->multicast_group) {
      v = static_cast<uint8_t>(in.Unsigned(1, "server info multicast group"));
    }
  }
  return Finish(in, kind, error);
}

std::string EncodeConnect(const std::string& client_name, const Version& natnet) {
  ServerInfo sender;  // the client's sSender has the same first 264 bytes
  sender.application = client_name;
  sender.natnet = natnet;
  return EncodeServerInfo(sender);
}

std::string EncodeModelDefinitions(const ModelDefinitions& definitions, const Version& version) {
  Writer out;
  out.Int32(static_cast<int32_t>(definitions.marker_sets.size()));
  for (const MarkerSetDescription& set : definitions.marker_sets) {
    if (version.major >= 2) out.Int32(0);  // description type: marker set
    out.Name(set.name);
    out.Int32(static_cast<int32_t>(set.marker_names.size()));
    for (const std::string& name : set.marker_names) out.Name(name);
  }
  return out.bytes();
}

bool DecodeModelDefinitions(const std::string& payload, const Version& version,
                            ModelDefinitions* definitions, ErrorKind* kind, std::string* error) {
  if (!CheckVersion(version, kind, error)) return false;
  *definitions = ModelDefinitions();
  Reader in(payload);
  // Each description is at least a 4-byte type and a 1-byte name.
  const int count = in.Count("model definitions count", 5);
  for (int d = 0; d < count && in.ok(); ++d) {
    const size_t at = in.offset();
    const int32_t type = in.Int32("description type");
    switch (type) {
      case 0: {  // marker set
        MarkerSetDescription set;
        set.name = in.Name("marker set name");
        const int markers = in.Count("marker set marker count", 1);
        for (int m = 0; m < markers && in.ok(); ++m) {
          set.marker_names.push_back(in.Name("marker set marker name"));
        }
        definitions->marker_sets.push_back(std::move(set));
        break;
      }
      case 1:  // rigid body
        ReadRigidBodyDescription(&in, version, /*skeleton_bone=*/false);
        ++definitions->rigid_bodies;
        break;
      case 2: {  // skeleton
        in.Name("skeleton name");
        in.Int32("skeleton id");
        const int bodies = in.Count("skeleton rigid body count", 20);
        for (int b = 0; b < bodies && in.ok(); ++b) {
          ReadRigidBodyDescription(&in, version, /*skeleton_bone=*/true);
        }
        ++definitions->skeletons;
        break;
      }
      case 3: {  // force plate (2.9 and later)
        in.Int32("force plate id");
        in.Name("force plate serial");
        in.Skip(4 + 4 + 12 + 12 * 12 * 4 + 4 * 12, "force plate geometry and calibration");
        in.Int32("force plate type");
        in.Int32("force plate channel data type");
        const int channels = in.Count("force plate channel count", 1);
        for (int c = 0; c < channels && in.ok(); ++c) in.Name("force plate channel name");
        ++definitions->other_descriptions;
        break;
      }
      case 4: {  // peripheral device (3.0 and later)
        in.Int32("device id");
        in.Name("device name");
        in.Name("device serial");
        in.Int32("device type");
        in.Int32("device channel data type");
        const int channels = in.Count("device channel count", 1);
        for (int c = 0; c < channels && in.ok(); ++c) in.Name("device channel name");
        ++definitions->other_descriptions;
        break;
      }
      case 5:  // camera
        in.Name("camera name");
        in.Skip(12 + 16, "camera position and orientation");
        ++definitions->other_descriptions;
        break;
      default:
        in.Fail(ErrorKind::kBadValue, "description " + std::to_string(d) + " at byte " +
                                          std::to_string(at) + ": unknown description type " +
                                          std::to_string(type));
    }
  }
  in.ExpectEnd("model definitions");
  return Finish(in, kind, error);
}

std::string EncodeFrameOfData(const FrameOfData& frame, const Version& version) {
  Writer out;
  out.Int32(frame.frame_number);
  out.Int32(static_cast<int32_t>(frame.marker_sets.size()));
  for (const MarkerSetFrame& set : frame.marker_sets) {
    out.Name(set.name);
    out.Int32(static_cast<int32_t>(set.positions_m.size()));
    for (const Vector3f& p : set.positions_m) out.Vector(p);
  }
  out.Int32(static_cast<int32_t>(frame.unlabeled_markers_m.size()));
  for (const Vector3f& p : frame.unlabeled_markers_m) out.Vector(p);
  out.Int32(static_cast<int32_t>(frame.rigid_bodies.size()));
  for (const RigidBodyFrame& body : frame.rigid_bodies) WriteRigidBody(body, version, &out);
  if (version.AtLeast(2, 1)) out.Int32(0);  // skeletons
  if (version.AtLeast(2, 3)) {
    out.Int32(static_cast<int32_t>(frame.labeled_markers.size()));
    for (const LabeledMarkerFrame& marker : frame.labeled_markers) {
      out.Int32(marker.id);
      out.Vector(marker.position_m);
      out.Float(marker.size_m);
      if (version.AtLeast(2, 6)) out.Int16(marker.params);
      if (version.major >= 3) out.Float(marker.residual_m);
    }
  }
  if (version.AtLeast(2, 9)) out.Int32(0);   // force plates
  if (version.AtLeast(2, 11)) out.Int32(0);  // devices
  if (version.major < 3) out.Float(0.0f);    // software latency (removed in 3.0)
  out.Unsigned(frame.timecode, 4);
  out.Unsigned(frame.timecode_subframe, 4);
  if (version.AtLeast(2, 7)) {
    out.Double(frame.timestamp_s);
  } else {
    out.Float(static_cast<float>(frame.timestamp_s));
  }
  if (version.major >= 3) {
    for (int i = 0; i < 3; ++i) out.Unsigned(0, 8);  // mid-exposure, received, transmit clocks
  }
  if (version.AtLeast(2, 6)) out.Unsigned(frame.params, 2);
  out.Int32(0);  // end of data tag
  return out.bytes();
}

bool DecodeFrameOfData(const std::string& payload, const Version& version, FrameOfData* frame,
                       ErrorKind* kind, std::string* error) {
  if (!CheckVersion(version, kind, error)) return false;
  *frame = FrameOfData();
  Reader in(payload);
  frame->frame_number = in.Int32("frame number");
  const int sets = in.Count("marker set count", 5);
  for (int s = 0; s < sets && in.ok(); ++s) {
    MarkerSetFrame set;
    set.name = in.Name("marker set name");
    const int markers = in.Count("marker set marker count", 12);
    for (int m = 0; m < markers && in.ok(); ++m) {
      set.positions_m.push_back(in.Vector("marker set marker position"));
    }
    frame->marker_sets.push_back(std::move(set));
  }
  const int unlabeled = in.Count("unlabelled marker count", 12);
  for (int m = 0; m < unlabeled && in.ok(); ++m) {
    frame->unlabeled_markers_m.push_back(in.Vector("unlabelled marker position"));
  }
  const int bodies = in.Count("rigid body count", 32);
  for (int b = 0; b < bodies && in.ok(); ++b) {
    frame->rigid_bodies.push_back(ReadRigidBody(&in, version));
  }
  if (version.AtLeast(2, 1)) {
    frame->skeletons = in.Count("skeleton count", 8);
    for (int k = 0; k < frame->skeletons && in.ok(); ++k) {
      in.Int32("skeleton id");
      const int skeleton_bodies = in.Count("skeleton rigid body count", 32);
      for (int b = 0; b < skeleton_bodies && in.ok(); ++b) ReadRigidBody(&in, version);
    }
  }
  if (version.AtLeast(2, 3)) {
    const int labeled = in.Count("labelled marker count", 20);
    for (int m = 0; m < labeled && in.ok(); ++m) {
      LabeledMarkerFrame marker;
      marker.id = in.Int32("labelled marker id");
      marker.position_m = in.Vector("labelled marker position");
      marker.size_m = in.Float("labelled marker size");
      if (version.AtLeast(2, 6)) marker.params = in.Int16("labelled marker params");
      if (version.major >= 3) marker.residual_m = in.Float("labelled marker residual");
      frame->labeled_markers.push_back(marker);
    }
  }
  if (version.AtLeast(2, 9)) {
    frame->force_plates = in.Count("force plate count", 8);
    for (int p = 0; p < frame->force_plates && in.ok(); ++p) SkipAnalogChannels(&in, "force plate id");
  }
  if (version.AtLeast(2, 11)) {
    frame->devices = in.Count("device count", 8);
    for (int p = 0; p < frame->devices && in.ok(); ++p) SkipAnalogChannels(&in, "device id");
  }
  if (version.major < 3) in.Float("software latency");
  frame->timecode = static_cast<uint32_t>(in.Unsigned(4, "timecode"));
  frame->timecode_subframe = static_cast<uint32_t>(in.Unsigned(4, "timecode subframe"));
  frame->timestamp_s =
      version.AtLeast(2, 7) ? in.Double("timestamp") : static_cast<double>(in.Float("timestamp"));
  if (version.major >= 3) in.Skip(24, "high-resolution clock stamps");
  if (version.AtLeast(2, 6)) frame->params = static_cast<uint16_t>(in.Unsigned(2, "frame params"));
  in.Int32("end of data tag");
  in.ExpectEnd("frame of data");
  if (in.ok() && !std::isfinite(frame->timestamp_s)) {
    in.Fail(ErrorKind::kBadValue, "timestamp: not a finite number");
  }
  return Finish(in, kind, error);
}

}  // namespace natnet
}  // namespace mocap
