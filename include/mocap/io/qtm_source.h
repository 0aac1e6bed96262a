// The Qualisys RT protocol over TCP (IPv4): the client side as a FrameSource
// (mocap_estimator --input=qtm://HOST[:PORT]) and the server side of the
// emulator (mocap_replay --output=qtm://HOST[:PORT]). The packets are those of
// mocap/io/qtm.h; docs/live_input.md describes the exchange.
//
// Client: connects to the command port (22223, QTM's little-endian port,
// unless given; the byte order is read from the greeting, so 22224 works as
// well), waits for "QTM RT Interface connected", sends "Version 1.24" and
// needs "Version set to 1.24" (an error packet or another version is refused:
// unsupported_version, with QTM's answer), sends "GetParameters 3D" for the
// labels, then "StreamFrames AllFrames 3D" (over the TCP connection, or to a
// local UDP port with udp=N). Each data packet's 3D component becomes a frame:
// the labels' markers in their order, millimetres to metres, NaN = not seen,
// QTM's frame number and time stamp (microseconds). Body selection, label
// statistics and malformed counts are then those of every FrameSource.
// Protocol faults are counted by kind in FrameSourceStats::protocol_errors,
// the first of each kind logged; never fatal. A 3D component whose marker
// count differs from the labels asks for the parameters again (at most once a
// second). A server that closes the connection (connection_lost), refuses the
// version, or is silent for 2 s (silent_server) is connected to again with a
// back-off of 1 s doubling to 8 s.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/io/frame_source.h"
#include "mocap/io/natnet_source.h"
#include "mocap/io/qtm.h"

namespace mocap {

struct QtmAddress {
  std::string host;
  int port = qtm::kLittleEndianPort;
  int udp_port = 0;  // client: stream to this local UDP port; 0: over the TCP connection
  std::string components = "3D";  // client: the StreamFrames components, space-separated
  ByteOrder byte_order = ByteOrder::kLittleEndian;  // server: the byte order it speaks
};

// True when text starts with "qtm://".
bool IsQtmUrl(const std::string& text);
// Parses "qtm://HOST[:PORT][?udp=N][&components=3D,3DNoLabels,6D][&byte_order=big]"
// (HOST: an IPv4 address or a host name; PORT 1..65535, default 22223).
// False with *error naming the part at fault.
bool ParseQtmUrl(const std::string& url, QtmAddress* address, std::string* error);

class QtmFrameSource : public FrameSource {
 public:
  explicit QtmFrameSource(FrameSourceOptions options) : FrameSource(std::move(options)) {}
  ~QtmFrameSource() override;
  // Resolves the host, opens the UDP port when one is given, starts connecting.
  bool Connect(const QtmAddress& address, std::string* error);
  bool AtEnd() const override { return false; }
  std::string name() const override { return name_; }

  bool streaming() const { return state_ == State::kStreaming; }
  bool labels_from_server_known() const { return !server_labels_.empty(); }
  const std::vector<std::string>& server_labels() const { return server_labels_; }
  int connections() const { return connections_; }

 protected:
  bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                    std::string* error) override;

 private:
  enum class State { kDisconnected, kConnecting, kGreeting, kVersion, kParameters, kStreaming };
  void StartConnect(double now_s);
  void Drop(double now_s);  // closes the connection; connects again after the back-off
  bool SendCommand(const std::string& command);
  void ReadTcp(double now_s, std::vector<std::string>* messages);
  void HandlePacket(uint32_t type, const std::string& payload, double now_s,
                    std::vector<std::string>* messages);
  void Fault(qtm::ErrorKind kind, const std::string& message);

  QtmAddress address_;
  std::string name_ = "qtm";
  int fd_ = -1;
  NatNetSocket udp_;  // the UDP socket of natnet_source.h, for udp=N
  State state_ = State::kDisconnected;
  bool byte_order_known_ = false;
  ByteOrder order_ = ByteOrder::kLittleEndian;
  std::string buffer_;
  std::vector<std::string> server_labels_;
  int connections_ = 0;
  double next_connect_s_ = -1e9;
  double backoff_s_ = 1.0;
  double last_packet_s_ = 0.0;
  double state_since_s_ = 0.0;
  double last_parameters_request_s_ = -1e9;
  bool parameters_stale_ = false;
};

// The emulator's server: a TCP server on the command port that greets every
// client, answers Version (1.8 up to max_version: "Version set to X.Y"; an
// error packet otherwise), GetParameters (the 3D labels), ByteOrder,
// QTMVersion and GetState, and StreamFrames (AllFrames, FrequencyDivisor:N or
// Frequency:N; over TCP or UDP[:ADDRESS]:PORT; components 3D, 3DNoLabels, 6D)
// and StreamFrames Stop.
class QtmServer {
 public:
  QtmServer(qtm::Version max_version, std::vector<std::string> labels, ByteOrder order,
            double capture_rate_hz = 100.0);
  ~QtmServer();
  QtmServer(const QtmServer&) = delete;
  QtmServer& operator=(const QtmServer&) = delete;
  bool Bind(const std::string& host, int port, std::string* error);
  int port() const { return port_; }
  // Accepts clients and answers the commands that arrive within timeout_s.
  bool Serve(double timeout_s, std::string* error);
  // A frame to every streaming client, with the components and rate it asked for.
  bool SendFrame(const qtm::DataPacket& frame, std::string* error);
  // Raw bytes (a fault) to every streaming client, by TCP or its UDP port.
  bool SendRaw(const std::string& bytes, std::string* error);
  size_t num_clients() const { return clients_.size(); }
  size_t num_streaming_clients() const;
  int64_t commands() const { return commands_; }
  ByteOrder byte_order() const { return order_; }

 private:
  struct Client;
  void Answer(Client* client, const std::string& command);
  void Queue(Client* client, const std::string& bytes);
  bool Send(Client* client, const std::string& bytes, std::string* error);
  void Flush(Client* client);

  qtm::Version max_version_;
  std::vector<std::string> labels_;
  ByteOrder order_;
  double capture_rate_hz_;
  int listen_fd_ = -1;
  int port_ = 0;
  NatNetSocket udp_;
  std::vector<std::unique_ptr<Client>> clients_;
  int64_t commands_ = 0;
};

// A recording frame as a QTM data packet: the 3D component (millimetres,
// float32, NaN for markers not seen), the 3DNoLabels component (the seen
// markers, id = label index + 1) and a 6D component with one body per label
// prefix SET (labels "SET:NAME"): the mean of its seen markers and the
// identity rotation, a stand-in rather than a fitted pose (NaN when none is
// seen). Time stamp: microseconds of frame.time_s; frame number frame.frame_index.
qtm::DataPacket ToQtmData(const Frame& frame, const std::vector<std::string>& labels);

}  // namespace mocap
