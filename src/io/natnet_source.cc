#include "mocap/io/natnet_source.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ostream>

#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"

namespace mocap {
namespace {

constexpr size_t kReceiveBufferBytes = 65536 + 16;  // longer than any valid packet
constexpr double kConnectRetryS = 1.0;
// Frames already arrive (multicast) while the handshake is not done: retry sooner.
constexpr double kUrgentRetryS = 0.1;
// A server that sent nothing for this long after the handshake is taken as
// gone (Motive streams frames at the capture rate, empty ones too): the client
// connects again, every 1, 2, 4, 8, 8, ... s until it answers.
constexpr double kSilentServerS = 2.0;
constexpr double kMaxReconnectBackoffS = 8.0;
// What the client announces in NAT_CONNECT (the newest layout it decodes).
const natnet::Version kClientVersion{3, 1, 0, 0};

double MonotonicSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string PeerText(const sockaddr_in& address) {
  char text[INET_ADDRSTRLEN] = {};
  ::inet_ntop(AF_INET, &address.sin_addr, text, sizeof(text));
  return std::string(text) + ":" + std::to_string(ntohs(address.sin_port));
}

}  // namespace

bool IsNatNetUrl(const std::string& text) { return text.rfind("natnet://", 0) == 0; }

bool ParseNatNetUrl(const std::string& url, NatNetAddress* address, std::string* error) {
  *address = NatNetAddress();
  std::vector<std::pair<std::string, std::string>> options;
  if (!ParseServerUrl(url, "natnet://", "NatNet", "natnet://SERVER[:PORT]", "server host",
                      "command port", &address->host, &address->command_port, &options, error)) {
    return false;
  }
  for (const auto& [key, value] : options) {
    if (key == "multicast") {
      in_addr group{};
      if (::inet_pton(AF_INET, value.c_str(), &group) != 1 ||
          (ntohl(group.s_addr) >> 28) != 0xE) {
        *error = "'" + url + "': multicast group '" + value +
                 "' is not an IPv4 multicast address (224.0.0.0 to 239.255.255.255)";
        return false;
      }
      address->multicast_group = value;
    } else if (key == "interface") {
      in_addr interface_address{};
      if (::inet_pton(AF_INET, value.c_str(), &interface_address) != 1) {
        *error = "'" + url + "': interface '" + value + "' is not an IPv4 address";
        return false;
      }
      address->multicast_interface = value;
    } else if (key == "data_port") {
      if (!ParseNonZeroPort(value, "data_port", url, &address->data_port, error)) return false;
    } else {
      *error = "'" + url + "': unknown option '" + key + "' (known: multicast=GROUP, interface=ADDRESS, data_port=N)";
      return false;
    }
  }
  if (!address->multicast_group.empty() && address->data_port == 0) {
    address->data_port = natnet::kDefaultDataPort;
  }
  return true;
}

NatNetSocket::~NatNetSocket() {
  if (fd_ >= 0) ::close(fd_);
}

bool NatNetSocket::Bind(const std::string& host, int port, const std::string& multicast_group,
                        std::string* error, const std::string& multicast_interface) {
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_ANY);
  if (!host.empty() && !ResolveIpv4(host, port, &address, error)) return false;
  fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
  if (fd_ < 0) {
    *error = std::string("socket() failed: ") + std::strerror(errno);
    return false;
  }
  if (!multicast_group.empty()) {
    const int yes = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  }
  if (::bind(fd_, reinterpret_cast<const sockaddr*>(&address), sizeof(address)) != 0) {
    *error = "cannot bind UDP port " + std::to_string(port) + ": " + std::strerror(errno);
    return false;
  }
  if (!multicast_group.empty()) {
    ip_mreq request{};
    ::inet_pton(AF_INET, multicast_group.c_str(), &request.imr_multiaddr);
    request.imr_interface.s_addr = htonl(INADDR_ANY);
    if (!multicast_interface.empty()) {
      ::inet_pton(AF_INET, multicast_interface.c_str(), &request.imr_interface);
    }
    if (::setsockopt(fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &request, sizeof(request)) != 0) {
      *error = "cannot join multicast group " + multicast_group + ": " + std::strerror(errno);
      return false;
    }
  }
  sockaddr_in bound{};
  socklen_t length = sizeof(bound);
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&bound), &length);
  port_ = ntohs(bound.sin_port);
  return true;
}

bool NatNetSocket::Receive(std::string* datagram, std::string* peer, bool* received,
                           std::string* error) {
  *received = false;
  datagram->resize(kReceiveBufferBytes);
  sockaddr_in from{};
  socklen_t length = sizeof(from);
  const ssize_t size = ::recvfrom(fd_, &(*datagram)[0], datagram->size(), MSG_DONTWAIT,
                                  reinterpret_cast<sockaddr*>(&from), &length);
  if (size < 0) {
    datagram->clear();
    // ECONNREFUSED: an earlier datagram found no listener (ICMP); not an error for UDP.
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR || errno == ECONNREFUSED) {
      return true;
    }
    *error = std::string("recvfrom failed: ") + std::strerror(errno);
    return false;
  }
  datagram->resize(static_cast<size_t>(size));
  *peer = PeerText(from);
  *received = true;
  return true;
}

bool NatNetSocket::SendTo(const std::string& payload, const std::string& host, int port,
                          std::string* error) {
  sockaddr_in address{};
  if (!ResolveIpv4(host, port, &address, error)) return false;
  const ssize_t sent = ::sendto(fd_, payload.data(), payload.size(), 0,
                                reinterpret_cast<const sockaddr*>(&address), sizeof(address));
  if (sent < 0 && errno != ECONNREFUSED) {
    *error = "sendto " + host + ":" + std::to_string(port) + " failed: " + std::strerror(errno);
    return false;
  }
  return true;
}

bool NatNetSocket::SendToPeer(const std::string& payload, const std::string& peer,
                              std::string* error) {
  const size_t colon = peer.rfind(':');
  return SendTo(payload, peer.substr(0, colon), std::atoi(peer.c_str() + colon + 1), error);
}

bool WaitReadable(const std::vector<const NatNetSocket*>& sockets, double timeout_s,
                  std::string* error) {
  std::vector<pollfd> descriptors;
  for (const NatNetSocket* socket : sockets) {
    if (socket->is_open()) descriptors.push_back({socket->fd(), POLLIN, 0});
  }
  const int timeout_ms =
      timeout_s <= 0.0 ? 0 : static_cast<int>(std::ceil(std::min(timeout_s, 3600.0) * 1e3));
  if (::poll(descriptors.data(), descriptors.size(), timeout_ms) < 0 && errno != EINTR) {
    *error = std::string("poll failed: ") + std::strerror(errno);
    return false;
  }
  return true;
}

bool NatNetFrameSource::Connect(const NatNetAddress& address, std::string* error) {
  address_ = address;
  name_ = "natnet://" + address.host + ":" + std::to_string(address.command_port);
  if (!command_.Bind("", 0, "", error)) {
    *error = name_ + ": command socket: " + *error;
    return false;
  }
  if (address.data_port != 0 &&
      !data_.Bind("", address.data_port, address.multicast_group, error,
                  address.multicast_interface)) {
    *error = name_ + ": data socket: " + *error;
    return false;
  }
  return SendRequests(error);
}

// NAT_CONNECT until the version is known, then NAT_REQUEST_MODELDEF until the
// definitions are known (or asked for again), each at most once a second.
bool NatNetFrameSource::SendRequests(std::string* error) {
  const double now_s = MonotonicSeconds();
  const double retry_s = frames_waiting_ ? kUrgentRetryS : reconnect_backoff_s_;
  std::string packet;
  if (!version_known_ && now_s - last_connect_s_ >= retry_s) {
    packet = natnet::MakePacket(natnet::kConnect,
                                natnet::EncodeConnect("mocap_estimator", kClientVersion));
    if (reconnecting_) reconnect_backoff_s_ = std::min(2.0 * reconnect_backoff_s_, kMaxReconnectBackoffS);
    last_connect_s_ = now_s;
  } else if (version_known_ && !version_refused_ && (!definitions_known_ || definitions_stale_) &&
             now_s - last_definitions_request_s_ >= retry_s) {
    packet = natnet::MakePacket(natnet::kRequestModelDef, "");
    last_definitions_request_s_ = now_s;
  }
  if (packet.empty()) return true;
  if (!command_.SendTo(packet, address_.host, address_.command_port, error)) {
    *error = name_ + ": " + *error;
    return false;
  }
  return true;
}

void NatNetFrameSource::Fault(natnet::ErrorKind kind, const std::string& message) {
  CountProtocolError(natnet::ToString(kind), message);
}

bool NatNetFrameSource::ReadMessages(double timeout_s, std::vector<std::string>* messages,
                                     std::string* error) {
  const double now_s = MonotonicSeconds();
  if (definitions_known_ && now_s - last_packet_s_ > kSilentServerS) {
    Fault(natnet::ErrorKind::kSilentServer,
          "nothing from the server for " + std::to_string(now_s - last_packet_s_) +
              " s; connecting again (back-off 1 s doubling to 8 s)");
    version_known_ = definitions_known_ = definitions_stale_ = false;
    reconnecting_ = true;
    reconnect_backoff_s_ = kConnectRetryS;
    last_connect_s_ = -1e9;
  }
  if (!SendRequests(error)) return false;
  if (!WaitReadable({&command_, &data_}, timeout_s, error)) {
    *error = name_ + ": " + *error;
    return false;
  }
  // Drain what is queued, capped so that a flood cannot starve the ticks.
  for (NatNetSocket* socket : {&command_, &data_}) {
    if (!socket->is_open()) continue;
    for (int i = 0; i < 100000; ++i) {
      std::string datagram, peer;
      bool received = false;
      if (!socket->Receive(&datagram, &peer, &received, error)) {
        *error = name_ + ": " + *error;
        return false;
      }
      if (!received) break;
      HandlePacket(datagram, messages);
    }
  }
  return SendRequests(error);
}

void NatNetFrameSource::HandlePacket(const std::string& datagram,
                                     std::vector<std::string>* messages) {
  uint16_t id = 0;
  std::string payload, message;
  natnet::ErrorKind kind = natnet::ErrorKind::kTruncated;
  if (!natnet::SplitPacket(datagram, &id, &payload, &kind, &message)) {
    Fault(kind, "packet of " + std::to_string(datagram.size()) + " bytes: " + message);
    return;
  }
  last_packet_s_ = MonotonicSeconds();
  switch (id) {
    case natnet::kServerInfo: {
      natnet::ServerInfo info;
      if (!natnet::DecodeServerInfo(payload, &info, &kind, &message)) {
        Fault(kind, "server info: " + message);
        return;
      }
      if (version_known_) return;  // an answer to a repeated connect
      version_known_ = true;
      version_ = info.natnet;
      std::string refused;
      version_refused_ = !natnet::IsSupportedVersion(version_, &refused);
      if (version_refused_) {
        Fault(natnet::ErrorKind::kUnsupportedVersion,
              "server '" + info.application + "': " + refused + "; its frames are dropped");
      } else if (log() != nullptr) {
        *log() << name_ << ": server '" << info.application << "', NatNet "
               << version_.ToString() << "\n";
      }
      return;
    }
    case natnet::kModelDef: {
      if (!version_known_ || version_refused_) return;  // cannot be read without the version
      natnet::ModelDefinitions definitions;
      if (!natnet::DecodeModelDefinitions(payload, version_, &definitions, &kind, &message)) {
        Fault(kind, "model definitions: " + message);
        return;
      }
      definitions_ = std::move(definitions);
      definitions_known_ = true;
      definitions_stale_ = false;
      frames_waiting_ = false;
      reconnecting_ = false;
      reconnect_backoff_s_ = kConnectRetryS;
      if (log() != nullptr) {
        *log() << name_ << ": " << definitions_.marker_sets.size() << " marker sets:";
        for (const auto& set : definitions_.marker_sets) {
          *log() << " " << set.name << " (" << set.marker_names.size() << ")";
        }
        *log() << "\n";
      }
      return;
    }
    case natnet::kFrameOfData: {
      if (!version_known_ || version_refused_ || !definitions_known_) {
        frames_waiting_ = !version_refused_;
        Fault(natnet::ErrorKind::kUnknownModel,
              version_refused_ ? "frame of data in an unsupported NatNet version"
                               : "frame of data before the server info and model definitions");
        return;
      }
      natnet::FrameOfData frame;
      if (!natnet::DecodeFrameOfData(payload, version_, &frame, &kind, &message)) {
        Fault(kind, "frame of data: " + message);
        return;
      }
      // The labels "SET:MARKER" of every described marker set in the frame.
      Frame out;
      out.frame_index = frame.frame_number;
      out.time_s = frame.timestamp_s;
      std::vector<std::string> labels;
      for (const natnet::MarkerSetFrame& set : frame.marker_sets) {
        const natnet::MarkerSetDescription* description = nullptr;
        for (const auto& d : definitions_.marker_sets) {
          if (d.name == set.name) description = &d;
        }
        if (description == nullptr || description->marker_names.size() != set.positions_m.size()) {
          Fault(natnet::ErrorKind::kUnknownModel,
                "frame " + std::to_string(frame.frame_number) + ": marker set '" + set.name +
                    "' with " + std::to_string(set.positions_m.size()) + " markers " +
                    (description == nullptr ? "is not in the model definitions"
                                            : "differs from its model definition (" +
                                                  std::to_string(description->marker_names.size()) +
                                                  " markers)") +
                    "; its markers are ignored and the definitions asked for again");
          definitions_stale_ = true;  // ask again (once a second), keep decoding meanwhile
          continue;
        }
        for (size_t m = 0; m < set.positions_m.size(); ++m) {
          labels.push_back(set.name + ":" + description->marker_names[m]);
          const natnet::Vector3f& p = set.positions_m[m];
          if (natnet::IsUnseenMarker(p)) {
            out.marker_world_m.emplace_back();
          } else {
            out.marker_world_m.emplace_back(Eigen::Vector3d(p.x, p.y, p.z));
          }
        }
      }
      // A frame of marker sets that are all undescribed carries nothing for any body.
      if (labels.empty() && !frame.marker_sets.empty()) return;
      messages->push_back(FrameToWireJson(out, labels, /*planar=*/false));
      return;
    }
    case natnet::kMessageString:
    case natnet::kResponse:
    case natnet::kUnrecognizedRequest:
      return;  // answers to nothing we asked, harmless
    default:
      Fault(natnet::ErrorKind::kUnknownMessage,
            "message id " + std::to_string(id) + " (" + std::to_string(payload.size()) +
                " bytes) is not one a client expects");
  }
}

bool NatNetServer::Bind(const NatNetAddress& address, std::string* error) {
  address_ = address;
  if (!command_.Bind(address.host, address.command_port, "", error)) return false;
  // Multicast frames leave by the interface of the server's address (the
  // system's default route otherwise, which a loopback server does not use).
  if (!address.multicast_group.empty()) {
    sockaddr_in bound{};
    if (!ResolveIpv4(address.host, address.command_port, &bound, error)) return false;
    if (::setsockopt(command_.fd(), IPPROTO_IP, IP_MULTICAST_IF, &bound.sin_addr,
                     sizeof(bound.sin_addr)) != 0) {
      *error = "cannot send multicast by " + address.host + ": " + std::strerror(errno);
      return false;
    }
  }
  return true;
}

bool NatNetServer::Serve(double timeout_s, std::string* error) {
  if (!WaitReadable({&command_}, timeout_s, error)) return false;
  for (int i = 0; i < 1000; ++i) {
    std::string datagram, peer;
    bool received = false;
    if (!command_.Receive(&datagram, &peer, &received, error)) return false;
    if (!received) return true;
    ++requests_;
    uint16_t id = 0;
    std::string payload, message;
    natnet::ErrorKind kind;
    if (!natnet::SplitPacket(datagram, &id, &payload, &kind, &message)) {
      ++bad_requests_;
      continue;
    }
    std::string answer;
    if (id == natnet::kConnect) {
      natnet::ServerInfo info;
      info.application = "mocap_replay";
      info.application_version = {1, 0, 0, 0};
      info.natnet = version_;
      info.has_connection_info = version_.major >= 3;
      info.data_port = static_cast<uint16_t>(
          address_.data_port != 0 ? address_.data_port : natnet::kDefaultDataPort);
      info.multicast = !address_.multicast_group.empty();
      if (info.multicast) {
        in_addr group{};
        ::inet_pton(AF_INET, address_.multicast_group.c_str(), &group);
        std::memcpy(info.multicast_group.data(), &group, 4);
      }
      answer = natnet::MakePacket(natnet::kServerInfo, natnet::EncodeServerInfo(info));
      bool known = false;
      for (const std::string& client : clients_) known = known || client == peer;
      if (!known) clients_.push_back(peer);
    } else if (id == natnet::kRequestModelDef) {
      answer = natnet::MakePacket(natnet::kModelDef,
                                  natnet::EncodeModelDefinitions(definitions_, version_));
    } else if (id == natnet::kKeepAlive || id == natnet::kDisconnect) {
      continue;
    } else {
      answer = natnet::MakePacket(natnet::kUnrecognizedRequest, "");
    }
    if (!command_.SendToPeer(answer, peer, error)) return false;
  }
  return true;
}

bool NatNetServer::Broadcast(const std::string& packet, std::string* error) {
  if (!address_.multicast_group.empty()) {
    return command_.SendTo(packet, address_.multicast_group,
                           address_.data_port != 0 ? address_.data_port : natnet::kDefaultDataPort,
                           error);
  }
  for (const std::string& client : clients_) {
    if (!command_.SendToPeer(packet, client, error)) return false;
  }
  return true;
}

bool MarkerSetsFromLabels(const std::vector<std::string>& labels,
                          natnet::ModelDefinitions* definitions,
                          std::vector<std::pair<int, int>>* set_and_index, std::string* error) {
  *definitions = natnet::ModelDefinitions();
  set_and_index->clear();
  for (const std::string& label : labels) {
    const size_t colon = label.find(':');
    if (colon == std::string::npos || colon == 0 || colon + 1 == label.size()) {
      *error = "marker label '" + label +
               "' is not SET:MARKER (NatNet sends markers in named marker sets)";
      return false;
    }
    const std::string set_name = label.substr(0, colon);
    int set = -1;
    for (size_t s = 0; s < definitions->marker_sets.size(); ++s) {
      if (definitions->marker_sets[s].name == set_name) set = static_cast<int>(s);
    }
    if (set < 0) {
      set = static_cast<int>(definitions->marker_sets.size());
      definitions->marker_sets.push_back({set_name, {}});
    }
    auto& names = definitions->marker_sets[static_cast<size_t>(set)].marker_names;
    set_and_index->emplace_back(set, static_cast<int>(names.size()));
    names.push_back(label.substr(colon + 1));
  }
  return true;
}

natnet::FrameOfData ToNatNetFrame(const Frame& frame, const natnet::ModelDefinitions& definitions,
                                  const std::vector<std::pair<int, int>>& set_and_index) {
  natnet::FrameOfData out;
  out.frame_number = frame.frame_index;
  out.timestamp_s = frame.time_s;
  for (const auto& set : definitions.marker_sets) {
    out.marker_sets.push_back({set.name, std::vector<natnet::Vector3f>(set.marker_names.size())});
  }
  for (size_t i = 0; i < set_and_index.size() && i < frame.marker_world_m.size(); ++i) {
    const auto& position = frame.marker_world_m[i];
    if (!position) continue;  // (0, 0, 0): not seen
    natnet::Vector3f& p = out.marker_sets[static_cast<size_t>(set_and_index[i].first)]
                              .positions_m[static_cast<size_t>(set_and_index[i].second)];
    p.x = static_cast<float>(position->x());
    p.y = static_cast<float>(position->y());
    p.z = static_cast<float>(position->z());
  }
  return out;
}

}  // namespace mocap
