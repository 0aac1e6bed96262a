// NatNet over UDP (IPv4): the client side as a FrameSource
// (mocap_estimator --input=natnet://SERVER[:PORT]) and the server side of the
// emulator (mocap_replay --output=natnet://HOST[:PORT]). The packets are those
// of mocap/io/natnet.h; docs/live_input.md describes the exchange.
//
// Client: from an ephemeral command socket it sends NAT_CONNECT to the
// server's command port (1510) until a NAT_SERVERINFO answers (once a second),
// checks the NatNet version, then sends NAT_REQUEST_MODELDEF until the marker
// sets are known. Frames of data are taken from the command socket (unicast:
// the emulator sends them there), from the data port when one is given
// (data_port=N; Motive's unicast sends there) and from the multicast group
// when one is given (multicast=GROUP, data port 1511 by default). A frame's
// marker set "truck" with markers "M1", "M2" gives the labels "truck:M1",
// "truck:M2": body selection, label statistics and malformed counts are then
// those of every FrameSource. Protocol faults (truncated and oversized
// packets, unsupported versions, unknown marker sets, unexpected message ids)
// are counted by kind in FrameSourceStats::protocol_errors, the first of each
// kind logged; never fatal. A frame naming a marker set the definitions lack
// asks the server for the definitions again (at most once a second). A server
// silent for 2 s after the handshake is counted (silent_server) and connected
// to again with a back-off of 1 s doubling to 8 s (a restarted Motive has
// forgotten its unicast clients).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/io/frame_source.h"
#include "mocap/io/natnet.h"

namespace mocap {

struct NatNetAddress {
  std::string host;
  int command_port = natnet::kDefaultCommandPort;
  std::string multicast_group;  // empty: unicast
  std::string multicast_interface;  // the local IPv4 address that joins the group; empty: any
  int data_port = 0;            // 0: none (unicast) or 1511 (multicast)
};

// True when text starts with "natnet://".
bool IsNatNetUrl(const std::string& text);
// Parses "natnet://HOST[:PORT][?multicast=GROUP][&interface=ADDRESS][&data_port=N]"
// (HOST: an IPv4 address or a host name; PORT 1..65535, default 1510;
// interface: the local address that joins the group). False with *error naming
// the part at fault.
bool ParseNatNetUrl(const std::string& url, NatNetAddress* address, std::string* error);

// An IPv4 UDP socket that knows its peers' addresses (kept opaque here).
class NatNetSocket {
 public:
  NatNetSocket() = default;
  ~NatNetSocket();
  NatNetSocket(const NatNetSocket&) = delete;
  NatNetSocket& operator=(const NatNetSocket&) = delete;

  // Binds host:port (empty host: any interface; port 0: a free port). With a
  // multicast group, joins it and allows other sockets on the port.
  bool Bind(const std::string& host, int port, const std::string& multicast_group,
            std::string* error, const std::string& multicast_interface = "");
  bool is_open() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  int port() const { return port_; }
  // Receives one datagram if one is queued (no wait). *peer: "a.b.c.d:port".
  bool Receive(std::string* datagram, std::string* peer, bool* received, std::string* error);
  // Sends to "a.b.c.d:port" or to host:port (resolved).
  bool SendTo(const std::string& payload, const std::string& host, int port, std::string* error);
  bool SendToPeer(const std::string& payload, const std::string& peer, std::string* error);

 private:
  int fd_ = -1;
  int port_ = 0;
};

// Waits at most timeout_s until one of the open sockets is readable; false on a poll error.
bool WaitReadable(const std::vector<const NatNetSocket*>& sockets, double timeout_s,
                  std::string* error);

class NatNetFrameSource : public FrameSource {
 public:
  explicit NatNetFrameSource(FrameSourceOptions options) : FrameSource(std::move(options)) {}
  // Opens the sockets and sends the first NAT_CONNECT.
  bool Connect(const NatNetAddress& address, std::string* error);
  bool AtEnd() const override { return false; }
  std::string name() const override { return name_; }

  bool version_known() const { return version_known_; }
  const natnet::Version& version() const { return version_; }
  bool definitions_known() const { return definitions_known_; }

 protected:
  bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                    std::string* error) override;

 private:
  void HandlePacket(const std::string& datagram, std::vector<std::string>* messages);
  void Fault(natnet::ErrorKind kind, const std::string& message);
  bool SendRequests(std::string* error);

  NatNetAddress address_;
  std::string name_ = "natnet";
  NatNetSocket command_;
  NatNetSocket data_;
  bool version_known_ = false;
  bool version_refused_ = false;
  natnet::Version version_;
  bool definitions_known_ = false;
  natnet::ModelDefinitions definitions_;
  bool definitions_stale_ = false;  // a frame named a marker set they lack
  bool frames_waiting_ = false;     // frames arrive before the handshake is done
  bool reconnecting_ = false;       // the server fell silent: connecting again
  double reconnect_backoff_s_ = 1.0;
  double last_packet_s_ = 0.0;      // monotonic time of the last well-framed packet
  double last_connect_s_ = -1e9;
  double last_definitions_request_s_ = -1e9;
};

// The emulator's server: answers NAT_CONNECT with a NAT_SERVERINFO of the
// given version and NAT_REQUEST_MODELDEF with the marker sets, and sends
// frames to every client that connected (unicast, to its command socket) or to
// the multicast group's data port.
class NatNetServer {
 public:
  NatNetServer(natnet::Version version, natnet::ModelDefinitions definitions)
      : version_(version), definitions_(std::move(definitions)) {}
  bool Bind(const NatNetAddress& address, std::string* error);
  int port() const { return command_.port(); }
  // Answers the requests that arrive within timeout_s.
  bool Serve(double timeout_s, std::string* error);
  // Sends one packet to the clients (or the group). False only on a socket error.
  bool Broadcast(const std::string& packet, std::string* error);
  size_t num_clients() const { return clients_.size(); }
  int64_t requests() const { return requests_; }
  int64_t bad_requests() const { return bad_requests_; }

 private:
  natnet::Version version_;
  natnet::ModelDefinitions definitions_;
  NatNetAddress address_;
  NatNetSocket command_;
  std::vector<std::string> clients_;
  int64_t requests_ = 0;
  int64_t bad_requests_ = 0;
};

// The marker sets of labels "SET:NAME" (in first-appearance order of the
// sets), and for each label its set and its index in the set. False with
// *error for a label without a "SET:" prefix.
bool MarkerSetsFromLabels(const std::vector<std::string>& labels,
                          natnet::ModelDefinitions* definitions,
                          std::vector<std::pair<int, int>>* set_and_index, std::string* error);

// A recording frame as a NatNet frame of data (markers not seen: (0, 0, 0);
// positions rounded to float32); frame_number = frame.frame_index.
natnet::FrameOfData ToNatNetFrame(const Frame& frame, const natnet::ModelDefinitions& definitions,
                                  const std::vector<std::pair<int, int>>& set_and_index);

}  // namespace mocap
