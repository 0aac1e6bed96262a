// mocap_replay --input=FILE --output=udp://HOST:PORT|natnet://HOST[:PORT]|qtm://HOST[:PORT]|-
//              [--speed=1.0] [faults]
// Streams a C3D or marker CSV in the live wire format (docs/wire_format.md), one
// JSON object per datagram or line, or as an OptiTrack NatNet server or a
// Qualisys QTM RT server (docs/live_input.md), at the capture rate, so that a recording can be played
// into a live mocap_estimator as if from a capture system. Optional seeded
// fault injection: loss, reordering, duplicates, malformed messages, jitter and
// a pause of the sender.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <gflags/gflags.h>

#include "mocap/core/recording.h"
#include "mocap/io/recording_file.h"
#include "mocap/io/natnet.h"
#include "mocap/io/natnet_source.h"
#include "mocap/io/qtm.h"
#include "mocap/io/qtm_source.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"

DECLARE_bool(help);

DEFINE_string(input, "", "recording to stream: a C3D file (.c3d) or a marker CSV (.csv)");
DEFINE_string(output, "", "where to send: udp://HOST:PORT (one datagram per frame), "
              "natnet://HOST[:PORT][?multicast=GROUP] (a NatNet server on that command port, "
              "default 1510: frames to every client that connected, or to the group's data port "
              "1511), qtm://HOST[:PORT][?byte_order=big] (a Qualisys QTM RT server on that TCP "
              "port, default 22223: frames to every client that sent StreamFrames) or - (one line "
              "per frame on stdout)");
DEFINE_string(qtm_version, "1.25", "qtm output: the newest RT protocol version the emulated QTM "
              "accepts (1.8 and later; a client asking for a newer one gets an error packet)");
DEFINE_string(natnet_version, "3.1", "natnet output: the NatNet version announced and framed, "
              "2.0 .. 3.1 (another MAJOR.MINOR is announced, framed as 3.1: a client must refuse "
              "it)");
DEFINE_double(wait_for_client_s, 30.0, "natnet output (unicast): wait this long for a client's "
              "NAT_CONNECT before streaming; qtm output: for a client's StreamFrames, s; 0: stream "
              "at once");
DEFINE_double(speed, 1.0, "time scale: 2 plays twice as fast; 0 sends as fast as possible");
DEFINE_string(body_prefix, "", "send only the markers labelled NAME:* (default: every marker)");
DEFINE_string(markers, "", "send only these markers, comma-separated labels, in this order");
DEFINE_double(drop, 0.0, "fault: probability that a frame is not sent (random loss), 0..1");
DEFINE_bool(reorder, false, "fault: swap a frame with the next one (probability --fault_rate)");
DEFINE_bool(duplicate, false, "fault: send a frame twice, the copy up to 50 ms later "
            "(probability --fault_rate)");
DEFINE_bool(garbage, false, "fault: after a frame, send a malformed message (probability "
            "--fault_rate; JSON: not JSON, truncated, NaN, bad types, negative frame, binary; "
            "natnet: truncated, oversized, wrong byte count, unknown message id, unknown marker "
            "set, random bytes; qtm: a cut component, bytes after the components, an unknown "
            "packet type, a 3D component of one marker too few, an error packet, random bytes)");
DEFINE_double(fault_rate, 0.05, "probability per frame of each of --reorder, --duplicate and "
              "--garbage, 0..1");
DEFINE_double(jitter_ms, 0.0, "fault: delay each message by a uniform random 0..N ms (wall "
              "time; more than the frame period also reorders)");
DEFINE_double(pause_at_s, -1.0, "fault: the sender falls silent at this recording time, s "
              "(negative: never)");
DEFINE_double(pause_s, 0.0, "fault: for this long (recording time, s): the frames captured "
              "meanwhile are not sent");
DEFINE_uint64(seed, 1, "seed of the fault injection (std::mt19937_64)");
DEFINE_int32(max_frames, 0, "send at most this many frames of the recording (0 = all)");

namespace {

constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;

int Fail(int code, const std::string& message) {
  std::fprintf(stderr, "mocap_replay: %s\n", message.c_str());
  return code;
}

struct Message {
  double send_s;  // wall time after the start
  std::string text;
  bool is_frame = true;
  bool swap_with_next_frame = false;  // --reorder
  int qtm_frame = -1;  // qtm output: the recording frame, encoded per client when sent
};

// Malformed messages of several kinds, in turn.
std::string Garbage(int index, const std::string& valid, std::mt19937_64* rng) {
  switch (index % 7) {
    case 0: return "this is not json";
    case 1: return valid.substr(0, valid.size() / 2);  // truncated
    case 2: return R"({"frame": 1, "time_s": NaN, "markers": {}})";
    case 3: return R"({"frame": -5, "time_s": 1.0, "markers": {}})";
    case 4: return R"({"time_s": "soon", "markers": {}})";
    case 5: return R"({"time_s": 1.0, "markers": [1, 2, 3]})";
    default: {
      std::string bytes(16 + (*rng)() % 48, '\0');
      for (char& c : bytes) c = static_cast<char>((*rng)() % 256);
      // A line sink would split on newlines: keep it one message.
      std::replace(bytes.begin(), bytes.end(), '\n', ' ');
      return bytes;
    }
  }
}

// Malformed NatNet packets of several kinds, in turn. `valid` is a frame-of-data packet.
std::string NatNetGarbage(int index, const std::string& valid, const mocap::natnet::Version& version,
                          std::mt19937_64* rng) {
  namespace natnet = mocap::natnet;
  switch (index % 6) {
    case 0: return valid.substr(0, valid.size() / 2);  // truncated: shorter than its byte count
    case 1: return valid + std::string(8, '\x7f');    // oversized: bytes after the payload
    case 2: {  // a byte count that cuts the frame: the last fields are missing
      const std::string payload = valid.substr(natnet::kHeaderBytes);
      return natnet::MakePacket(natnet::kFrameOfData, payload.substr(0, payload.size() - 6));
    }
    case 3: return natnet::MakePacket(77, "unknown");  // a message id no client expects
    case 4: {  // a marker set that the model definitions do not describe
      natnet::FrameOfData frame;
      frame.frame_number = 1;
      frame.marker_sets.push_back({"not_described", {natnet::Vector3f{1.0f, 2.0f, 3.0f}}});
      return natnet::MakePacket(natnet::kFrameOfData, natnet::EncodeFrameOfData(frame, version));
    }
    default: {
      std::string bytes(16 + (*rng)() % 48, '\0');
      for (char& c : bytes) c = static_cast<char>((*rng)() % 256);
      return bytes;
    }
  }
}

// Malformed QTM RT packets of several kinds, in turn. `valid` is a data packet
// (header and payload) of all three components.
std::string QtmGarbage(int index, const std::string& valid, const mocap::qtm::DataPacket& frame,
                       mocap::ByteOrder order, std::mt19937_64* rng) {
  namespace qtm = mocap::qtm;
  const std::string payload = valid.substr(qtm::kHeaderBytes);
  switch (index % 6) {
    case 0: return qtm::MakePacket(qtm::kData, payload.substr(0, payload.size() - 6), order);
    case 1: return qtm::MakePacket(qtm::kData, payload + std::string(8, '\x7f'), order);
    case 2: return qtm::MakeTextPacket(77, "unknown packet type", order);
    case 3: {  // one marker fewer than the labels
      qtm::DataPacket fewer = frame;
      if (!fewer.markers_mm.empty()) fewer.markers_mm.pop_back();
      fewer.has_3d_no_labels = fewer.has_6d = false;
      return qtm::MakePacket(qtm::kData, qtm::EncodeData(fewer, order), order);
    }
    case 4: return qtm::MakeTextPacket(qtm::kError, "emulated fault: error packet", order);
    default: {
      std::string bytes(16 + (*rng)() % 48, '\0');
      for (char& c : bytes) c = static_cast<char>((*rng)() % 256);
      return qtm::MakePacket(qtm::kData, bytes, order);
    }
  }
}

bool ParseNatNetVersion(const std::string& text, mocap::natnet::Version* version) {
  int major = -1, minor = -1;
  char end = 0;
  if (std::sscanf(text.c_str(), "%d.%d%c", &major, &minor, &end) != 2 || major < 0 ||
      major > 255 || minor < 0 || minor > 255) {
    return false;
  }
  version->major = major;
  version->minor = minor;
  return true;
}

bool InUnitInterval(double value) { return value >= 0.0 && value <= 1.0; }

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "streams a recording in the live wire format, or as an OptiTrack NatNet server or a\n"
      "Qualisys QTM RT server, at its capture rate.\n"
      "Usage: mocap_replay --input=FILE\n"
      "                    --output=udp://HOST:PORT|natnet://HOST[:PORT]|qtm://HOST[:PORT]|-\n"
      "                    [--speed=1.0] [--natnet_version=3.1] [--qtm_version=1.25]\n"
      "                    [--wait_for_client_s=30]\n"
      "                    [--body_prefix=NAME | --markers=A,B,C]\n"
      "                    [--drop=0.2] [--reorder] [--duplicate] [--garbage] [--fault_rate=0.05]\n"
      "                    [--jitter_ms=N] [--pause_at_s=T --pause_s=D] [--seed=S]\n"
      "Each frame becomes one JSON object (one UDP datagram, or one line on stdout):\n"
      "  {\"frame\":1203,\"time_s\":12.03,\"markers\":{\"M1\":[0.512,1.204,0.081],\"M2\":null},\n"
      "   \"controls\":{\"u_throttle\":80,\"u_steering\":61}}\n"
      "(metres, seconds; null = not seen; planar recordings send [x, y]). See\n"
      "docs/wire_format.md. Two terminals:\n"
      "  mocap_estimator --input=udp://127.0.0.1:9000 --layout_from=FILE ... --output=-\n"
      "  mocap_replay --input=FILE --output=udp://127.0.0.1:9000\n"
      "As an OptiTrack NatNet server (Motive's protocol; labels SET:MARKER become marker sets,\n"
      "markers not seen are sent as (0, 0, 0); docs/live_input.md):\n"
      "  mocap_replay --input=FILE --output=natnet://127.0.0.1:1510\n"
      "  mocap_estimator --input=natnet://127.0.0.1:1510 --layout_from=FILE ... --output=-\n"
      "As a Qualisys QTM RT server (TCP; the labels as they are, GetParameters 3D; millimetres,\n"
      "float32, NaN = not seen; time stamps in microseconds; docs/live_input.md):\n"
      "  mocap_replay --input=FILE --output=qtm://127.0.0.1:22223\n"
      "  mocap_estimator --input=qtm://127.0.0.1:22223 --layout_from=FILE ... --output=-\n"
      "Faults are seeded (--seed), so a run can be repeated. Prints what it sent to\n"
      "stderr. Exit status 0 when done (also when the reader of stdout goes away),\n"
      "1 on unreadable input or a send error, 2 on bad flags.");
  gflags::ParseCommandLineNonHelpFlags(&argc, &argv, /*remove_flags=*/true);
  if (FLAGS_help) {
    gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_replay");
    return 0;
  }
  gflags::HandleCommandLineHelpFlags();
  if (argc > 1) {
    return Fail(kExitUsage, std::string("unexpected argument '") + argv[1] + "' (see --help)");
  }
  if (FLAGS_input.empty()) return Fail(kExitUsage, "--input=FILE is required (see --help)");
  if (FLAGS_output.empty()) {
    return Fail(kExitUsage,
                "--output=udp://HOST:PORT, natnet://HOST[:PORT], qtm://HOST[:PORT] or - is "
                "required (see --help)");
  }
  if (!std::isfinite(FLAGS_speed) || FLAGS_speed < 0.0) {
    return Fail(kExitUsage, "--speed=" + std::to_string(FLAGS_speed) +
                                ": must be > 0 (or 0 = as fast as possible)");
  }
  if (!InUnitInterval(FLAGS_drop)) return Fail(kExitUsage, "--drop must be in 0..1");
  if (!InUnitInterval(FLAGS_fault_rate)) return Fail(kExitUsage, "--fault_rate must be in 0..1");
  if (!std::isfinite(FLAGS_jitter_ms) || FLAGS_jitter_ms < 0.0) {
    return Fail(kExitUsage, "--jitter_ms must be >= 0");
  }
  if (!std::isfinite(FLAGS_pause_s) || FLAGS_pause_s < 0.0 || !std::isfinite(FLAGS_pause_at_s)) {
    return Fail(kExitUsage, "--pause_s must be >= 0 and --pause_at_s a number");
  }
  if (FLAGS_max_frames < 0) return Fail(kExitUsage, "--max_frames must be >= 0");
  if (!FLAGS_body_prefix.empty() && !FLAGS_markers.empty()) {
    return Fail(kExitUsage, "give --body_prefix or --markers, not both");
  }

  if (!std::isfinite(FLAGS_wait_for_client_s) || FLAGS_wait_for_client_s < 0.0) {
    return Fail(kExitUsage, "--wait_for_client_s must be >= 0");
  }
  mocap::natnet::Version natnet_version;
  if (!ParseNatNetVersion(FLAGS_natnet_version, &natnet_version)) {
    return Fail(kExitUsage, "--natnet_version='" + FLAGS_natnet_version +
                                "': expected MAJOR.MINOR, for example 3.1");
  }

  mocap::qtm::Version qtm_version;
  if (!mocap::qtm::ParseVersion(FLAGS_qtm_version, &qtm_version) ||
      !qtm_version.AtLeast(mocap::qtm::kMinVersion.major, mocap::qtm::kMinVersion.minor)) {
    return Fail(kExitUsage, "--qtm_version='" + FLAGS_qtm_version +
                                "': expected MAJOR.MINOR of 1.8 or later, for example 1.25");
  }

  std::string error;
  const bool to_stdout = FLAGS_output == "-";
  const bool to_natnet = mocap::IsNatNetUrl(FLAGS_output);
  const bool to_qtm = mocap::IsQtmUrl(FLAGS_output);
  mocap::QtmAddress qtm_address;
  if (to_qtm && !mocap::ParseQtmUrl(FLAGS_output, &qtm_address, &error)) {
    return Fail(kExitUsage, "--output: " + error);
  }
  mocap::NatNetAddress natnet_address;
  if (to_natnet && !mocap::ParseNatNetUrl(FLAGS_output, &natnet_address, &error)) {
    return Fail(kExitUsage, "--output: " + error);
  }
  mocap::UdpSender sender;
  if (!to_stdout && !to_natnet && !to_qtm) {
    mocap::UdpEndpoint endpoint;
    if (!mocap::ParseUdpUrl(FLAGS_output, &endpoint, &error)) {
      return Fail(kExitUsage, "--output: " + error + "; or natnet://HOST[:PORT], qtm://HOST[:PORT], or - for stdout");
    }
    if (!sender.Open(endpoint, &error)) return Fail(kExitFailure, "--output: " + error);
  }

  mocap::Recording recording;
  if (!mocap::ReadRecording(FLAGS_input, &recording, &error)) return Fail(kExitFailure, error);
  mocap::PrintReadWarnings(recording.read_warnings, "mocap_replay", stderr);
  if (recording.num_frames() == 0) return Fail(kExitFailure, FLAGS_input + ": no frames");
  if (!FLAGS_body_prefix.empty() || !FLAGS_markers.empty()) {
    std::vector<int> indices;
    const bool ok = FLAGS_markers.empty()
                        ? mocap::SelectMarkersByPrefix(recording.labels(), FLAGS_body_prefix,
                                                       &indices, &error)
                        : mocap::SelectMarkersByName(recording.labels(),
                                                     mocap::SplitCommaList(FLAGS_markers),
                                                     &indices, &error);
    if (!ok) return Fail(kExitUsage, FLAGS_input + ": " + error);
    recording = recording.SelectMarkers(indices);
  }
  // NatNet: the labels SET:MARKER as marker sets, served by an emulated server.
  mocap::natnet::ModelDefinitions definitions;
  std::vector<std::pair<int, int>> set_and_index;
  std::unique_ptr<mocap::NatNetServer> server;
  if (to_natnet) {
    if (!mocap::MarkerSetsFromLabels(recording.labels(), &definitions, &set_and_index, &error)) {
      return Fail(kExitUsage, FLAGS_input + ": " + error);
    }
    server = std::make_unique<mocap::NatNetServer>(natnet_version, definitions);
    if (!server->Bind(natnet_address, &error)) return Fail(kExitFailure, "--output: " + error);
  }
  // QTM: the labels as they are, served by an emulated QTM RT server.
  std::unique_ptr<mocap::QtmServer> qtm_server;
  if (to_qtm) {
    qtm_server = std::make_unique<mocap::QtmServer>(qtm_version, recording.labels(),
                                                    qtm_address.byte_order, recording.rate_hz());
    if (!qtm_server->Bind(qtm_address.host, qtm_address.port, &error)) {
      return Fail(kExitFailure, "--output: " + error);
    }
  }
  auto encode = [&](const mocap::Frame& frame) {
    if (to_qtm) {
      return mocap::qtm::MakePacket(
          mocap::qtm::kData,
          mocap::qtm::EncodeData(mocap::ToQtmData(frame, recording.labels()),
                                 qtm_address.byte_order),
          qtm_address.byte_order);
    }
    if (!to_natnet) return mocap::FrameToWireJson(frame, recording.labels(), recording.planar);
    return mocap::natnet::MakePacket(
        mocap::natnet::kFrameOfData,
        mocap::natnet::EncodeFrameOfData(mocap::ToNatNetFrame(frame, definitions, set_and_index),
                                         natnet_version));
  };

  // The schedule: every message with its wall send time, faults applied.
  std::mt19937_64 rng(FLAGS_seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double speed = FLAGS_speed;
  const double t0_s = recording.time_s(0);
  const int num_frames = FLAGS_max_frames > 0 ? std::min(FLAGS_max_frames, recording.num_frames())
                                              : recording.num_frames();
  std::vector<Message> messages;
  int64_t sent_frames = 0, dropped = 0, paused = 0, duplicated = 0, reordered = 0, garbage = 0;
  for (int f = 0; f < num_frames; ++f) {
    const double recording_s = recording.time_s(f) - t0_s;
    if (FLAGS_pause_at_s >= 0.0 && recording_s >= FLAGS_pause_at_s &&
        recording_s < FLAGS_pause_at_s + FLAGS_pause_s) {
      ++paused;
      continue;
    }
    // Draw every fault for every frame, so one fault's flag does not shift the others.
    const bool drop = unit(rng) < FLAGS_drop;
    const bool duplicate = unit(rng) < FLAGS_fault_rate && FLAGS_duplicate;
    const bool reorder = unit(rng) < FLAGS_fault_rate && FLAGS_reorder;
    const bool add_garbage = unit(rng) < FLAGS_fault_rate && FLAGS_garbage;
    const double jitter_s = unit(rng) * FLAGS_jitter_ms * 1e-3;
    const double duplicate_delay_s = unit(rng) * 0.05;
    if (drop) {
      ++dropped;
      continue;
    }
    mocap::Frame frame = recording.FrameAt(f);
    frame.frame_index = recording.first_frame_number + f;
    const std::string text = encode(frame);
    const double send_s = speed > 0.0 ? recording_s / speed + jitter_s : 0.0;
    // QTM: the frame is encoded when sent, with the components each client asked for.
    messages.push_back({send_s, to_qtm ? std::string() : text, true, reorder, to_qtm ? f : -1});
    ++sent_frames;
    if (duplicate) {
      messages.push_back({send_s + (speed > 0.0 ? duplicate_delay_s : 0.0),
                          to_qtm ? std::string() : text, true, false, to_qtm ? f : -1});
      ++duplicated;
    }
    if (add_garbage) {
      const int kind = static_cast<int>(garbage);
      messages.push_back({send_s + 1e-4,
                          to_natnet ? NatNetGarbage(kind, text, natnet_version, &rng)
                          : to_qtm  ? QtmGarbage(kind, text, mocap::ToQtmData(frame, recording.labels()),
                                                 qtm_address.byte_order, &rng)
                                    : Garbage(kind, text, &rng),
                          false, false});
      ++garbage;
    }
  }
  std::stable_sort(messages.begin(), messages.end(),
                   [](const Message& a, const Message& b) { return a.send_s < b.send_s; });
  // Reordering: a marked frame trades places with the next other frame.
  for (size_t i = 0; i < messages.size(); ++i) {
    if (!messages[i].swap_with_next_frame) continue;
    for (size_t j = i + 1; j < messages.size(); ++j) {
      if (messages[j].is_frame && (messages[j].text != messages[i].text ||
                                   messages[j].qtm_frame != messages[i].qtm_frame)) {
        std::swap(messages[i].text, messages[j].text);
        std::swap(messages[i].qtm_frame, messages[j].qtm_frame);
        ++reordered;
        break;
      }
    }
  }

  std::signal(SIGPIPE, SIG_IGN);  // a closed stdout is seen as a write error
  if (to_natnet && natnet_address.multicast_group.empty() && FLAGS_wait_for_client_s > 0.0) {
    std::fprintf(stderr, "mocap_replay: NatNet server on %s:%d, waiting up to %.0f s for a client\n",
                 natnet_address.host.c_str(), server->port(), FLAGS_wait_for_client_s);
    const auto wait_end = std::chrono::steady_clock::now() +
                          std::chrono::duration<double>(FLAGS_wait_for_client_s);
    while (server->num_clients() == 0 && std::chrono::steady_clock::now() < wait_end) {
      if (!server->Serve(0.05, &error)) return Fail(kExitFailure, FLAGS_output + ": " + error);
    }
    if (server->num_clients() == 0) {
      return Fail(kExitFailure, FLAGS_output + ": no client connected within --wait_for_client_s");
    }
    // Let the client ask for the model definitions before the first frame.
    const auto settle_end = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
    while (std::chrono::steady_clock::now() < settle_end) {
      if (!server->Serve(0.02, &error)) return Fail(kExitFailure, FLAGS_output + ": " + error);
    }
  }
  if (to_qtm && FLAGS_wait_for_client_s > 0.0) {
    std::fprintf(stderr, "mocap_replay: QTM RT server on %s:%d (protocol up to %s), waiting up to "
                 "%.0f s for a client's StreamFrames\n", qtm_address.host.c_str(),
                 qtm_server->port(), qtm_version.ToString().c_str(), FLAGS_wait_for_client_s);
    const auto wait_end = std::chrono::steady_clock::now() +
                          std::chrono::duration<double>(FLAGS_wait_for_client_s);
    while (qtm_server->num_streaming_clients() == 0 && std::chrono::steady_clock::now() < wait_end) {
      if (!qtm_server->Serve(0.05, &error)) return Fail(kExitFailure, FLAGS_output + ": " + error);
    }
    if (qtm_server->num_streaming_clients() == 0) {
      return Fail(kExitFailure, FLAGS_output + ": no client streaming within --wait_for_client_s");
    }
  }
  const auto start = std::chrono::steady_clock::now();
  int64_t sent_messages = 0;
  bool reader_gone = false;
  for (const Message& message : messages) {
    const auto send_at = start + std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::duration<double>(message.send_s));
    // A NatNet or QTM server answers its clients' requests while it waits.
    while ((to_natnet || to_qtm) && std::chrono::steady_clock::now() < send_at) {
      const double wait_s =
          std::chrono::duration<double>(send_at - std::chrono::steady_clock::now()).count();
      if (!(to_natnet ? server->Serve(std::min(wait_s, 0.01), &error)
                      : qtm_server->Serve(std::min(wait_s, 0.01), &error))) {
        return Fail(kExitFailure, FLAGS_output + ": " + error);
      }
    }
    if (speed > 0.0) std::this_thread::sleep_until(send_at);
    if (to_natnet) {
      if (!server->Serve(0.0, &error) || !server->Broadcast(message.text, &error)) {
        return Fail(kExitFailure, FLAGS_output + ": " + error);
      }
    } else if (to_qtm) {
      mocap::Frame frame;
      if (message.qtm_frame >= 0) {
        frame = recording.FrameAt(message.qtm_frame);
        frame.frame_index = recording.first_frame_number + message.qtm_frame;
      }
      if (!qtm_server->Serve(0.0, &error) ||
          !(message.qtm_frame >= 0
                ? qtm_server->SendFrame(mocap::ToQtmData(frame, recording.labels()), &error)
                : qtm_server->SendRaw(message.text, &error))) {
        return Fail(kExitFailure, FLAGS_output + ": " + error);
      }
    } else if (to_stdout) {
      if (std::fwrite(message.text.data(), 1, message.text.size(), stdout) !=
              message.text.size() ||
          std::fputc('\n', stdout) == EOF || std::fflush(stdout) != 0) {
        reader_gone = true;
        break;
      }
    } else if (!sender.Send(message.text, &error)) {
      return Fail(kExitFailure, FLAGS_output + ": " + error);
    }
    ++sent_messages;
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::fprintf(stderr,
               "mocap_replay: %s -> %s: %lld messages in %.2f s (%d frames in the recording "
               "at %.4g Hz, %d markers; %lld frames sent, %lld dropped, %lld paused, "
               "%lld duplicated, %lld reordered, %lld garbage)%s\n",
               FLAGS_input.c_str(), FLAGS_output.c_str(), static_cast<long long>(sent_messages),
               elapsed_s, num_frames, recording.rate_hz(), recording.num_markers(),
               static_cast<long long>(sent_frames), static_cast<long long>(dropped),
               static_cast<long long>(paused), static_cast<long long>(duplicated),
               static_cast<long long>(reordered), static_cast<long long>(garbage),
               reader_gone ? "; stopped: the reader of stdout went away" : "");
  return 0;
}
