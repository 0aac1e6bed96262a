#include "mocap/io/qtm_source.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <ostream>

#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"

namespace mocap {
namespace {

// A server that sent nothing for this long is taken as gone (QTM streams
// frames at the capture rate): the client connects again, every 1, 2, 4, 8,
// 8, ... s until it answers. The handshake's answers come within it too.
constexpr double kSilentServerS = 2.0;
constexpr double kFirstBackoffS = 1.0;
constexpr double kMaxBackoffS = 8.0;
constexpr double kParametersRetryS = 1.0;
// A client that does not read its stream is dropped beyond this many queued bytes.
constexpr size_t kMaxQueuedBytes = 8 * 1024 * 1024;

double MonotonicSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void SetNonBlocking(int fd) { ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL, 0) | O_NONBLOCK); }

int PollTimeoutMs(double timeout_s) {
  return timeout_s <= 0.0 ? 0 : static_cast<int>(std::ceil(std::min(timeout_s, 3600.0) * 1e3));
}

std::string Lower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

std::vector<std::string> SplitWords(const std::string& text) {
  std::vector<std::string> words;
  size_t start = 0;
  while (true) {
    start = text.find_first_not_of(" \t", start);
    if (start == std::string::npos) break;
    const size_t end = text.find_first_of(" \t", start);
    words.push_back(text.substr(start, end == std::string::npos ? end : end - start));
    if (end == std::string::npos) break;
    start = end;
  }
  return words;
}

// Sends all of bytes on a blocking-or-not TCP socket; false on a hard error.
// *sent: how many bytes left (the rest is for the caller to queue).
bool SendSome(int fd, const std::string& bytes, size_t* sent) {
  *sent = 0;
  while (*sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + *sent, bytes.size() - *sent, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno == EAGAIN || errno == EWOULDBLOCK;
    }
    *sent += static_cast<size_t>(n);
  }
  return true;
}

}  // namespace

bool IsQtmUrl(const std::string& text) { return text.rfind("qtm://", 0) == 0; }

bool ParseQtmUrl(const std::string& url, QtmAddress* address, std::string* error) {
  *address = QtmAddress();
  std::vector<std::pair<std::string, std::string>> options;
  if (!ParseServerUrl(url, "qtm://", "QTM", "qtm://HOST[:PORT]", "host", "port", &address->host,
                      &address->port, &options, error)) {
    return false;
  }
  for (const auto& [key, value] : options) {
    if (key == "udp") {
      if (!ParseNonZeroPort(value, "udp", url, &address->udp_port, error)) return false;
    } else if (key == "components") {
      std::string components;
      size_t begin = 0;
      while (begin <= value.size()) {
        const size_t comma = value.find(',', begin);
        const std::string c = value.substr(begin, comma == std::string::npos ? comma : comma - begin);
        const std::string lower = Lower(c);
        if (lower != "3d" && lower != "3dnolabels" && lower != "6d") {
          *error = "'" + url + "': component '" + c + "' (known: 3D, 3DNoLabels, 6D)";
          return false;
        }
        components += (components.empty() ? "" : " ") + c;
        if (comma == std::string::npos) break;
        begin = comma + 1;
      }
      if ((" " + Lower(components) + " ").find(" 3d ") == std::string::npos) {
        *error = "'" + url + "': components must include 3D (the labelled markers)";
        return false;
      }
      address->components = components;
    } else if (key == "byte_order") {
      if (value == "little") {
        address->byte_order = ByteOrder::kLittleEndian;
      } else if (value == "big") {
        address->byte_order = ByteOrder::kBigEndian;
      } else {
        *error = "'" + url + "': byte_order '" + value + "' (expected little or big)";
        return false;
      }
    } else {
      *error = "'" + url + "': unknown option '" + key +
               "' (known: udp=N, components=3D,3DNoLabels,6D, byte_order=little|big)";
      return false;
    }
  }
  return true;
}

// --- Client ------------------------------------------------------------------

QtmFrameSource::~QtmFrameSource() {
  if (fd_ >= 0) ::close(fd_);
}

bool QtmFrameSource::Connect(const QtmAddress& address, std::string* error) {
  address_ = address;
  name_ = "qtm://" + address.host + ":" + std::to_string(address.port);
  sockaddr_in resolved{};
  if (!ResolveIpv4(address.host, address.port, &resolved, error)) {
    *error = name_ + ": " + *error;
    return false;
  }
  if (address.udp_port != 0 && !udp_.Bind("", address.udp_port, "", error)) {
    *error = name_ + ": UDP port: " + *error;
    return false;
  }
  StartConnect(MonotonicSeconds());
  return true;
}

void QtmFrameSource::Fault(qtm::ErrorKind kind, const std::string& message) {
  CountProtocolError(qtm::ToString(kind), message);
}

void QtmFrameSource::StartConnect(double now_s) {
  sockaddr_in address{};
  std::string error;
  state_ = State::kDisconnected;
  next_connect_s_ = now_s + backoff_s_;
  // Until the first connection, every second; after a loss, 1, 2, 4, 8, 8, ... s.
  if (connections_ > 0) backoff_s_ = std::min(2.0 * backoff_s_, kMaxBackoffS);
  if (!ResolveIpv4(address_.host, address_.port, &address, &error)) return;
  fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd_ < 0) return;
  SetNonBlocking(fd_);
  const int yes = 1;
  ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
  const int status = ::connect(fd_, reinterpret_cast<const sockaddr*>(&address), sizeof(address));
  if (status != 0 && errno != EINPROGRESS) {
    ::close(fd_);
    fd_ = -1;
    return;
  }
  state_ = State::kConnecting;
  state_since_s_ = now_s;
  byte_order_known_ = false;
  buffer_.clear();
}

void QtmFrameSource::Drop(double now_s) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  state_ = State::kDisconnected;
  if (next_connect_s_ < now_s) next_connect_s_ = now_s + backoff_s_;
  buffer_.clear();
}

bool QtmFrameSource::SendCommand(const std::string& command) {
  const std::string packet = qtm::MakeTextPacket(qtm::kCommand, command, order_);
  size_t sent = 0;
  return SendSome(fd_, packet, &sent) && sent == packet.size();
}

bool QtmFrameSource::ReadMessages(double timeout_s, std::vector<std::string>* messages,
                                  std::string* error) {
  double now_s = MonotonicSeconds();
  if (state_ == State::kDisconnected && now_s >= next_connect_s_) StartConnect(now_s);
  if (state_ != State::kDisconnected && state_ != State::kConnecting &&
      now_s - last_packet_s_ > kSilentServerS) {
    Fault(qtm::ErrorKind::kSilentServer,
          "nothing from the server for " + std::to_string(now_s - last_packet_s_) +
              " s; connecting again (back-off 1 s doubling to 8 s)");
    Drop(now_s);
  }
  // Wait for the socket (connected or writable while connecting) or the UDP port.
  std::vector<pollfd> descriptors;
  if (fd_ >= 0) {
    descriptors.push_back({fd_, static_cast<short>(state_ == State::kConnecting ? POLLOUT : POLLIN), 0});
  }
  if (udp_.is_open()) descriptors.push_back({udp_.fd(), POLLIN, 0});
  double wait_s = timeout_s;
  if (state_ == State::kDisconnected) wait_s = std::min(wait_s, std::max(0.0, next_connect_s_ - now_s));
  if (::poll(descriptors.data(), descriptors.size(), PollTimeoutMs(wait_s)) < 0 && errno != EINTR) {
    *error = name_ + ": poll failed: " + std::strerror(errno);
    return false;
  }
  now_s = MonotonicSeconds();
  if (state_ == State::kConnecting) {
    pollfd check{fd_, POLLOUT, 0};
    if (::poll(&check, 1, 0) > 0) {
      int socket_error = 0;
      socklen_t length = sizeof(socket_error);
      ::getsockopt(fd_, SOL_SOCKET, SO_ERROR, &socket_error, &length);
      if (socket_error != 0) {
        Drop(now_s);  // refused: nobody listens yet; try again after the back-off
      } else {
        state_ = State::kGreeting;
        state_since_s_ = last_packet_s_ = now_s;
        ++connections_;
      }
    } else if (now_s - state_since_s_ > kSilentServerS) {
      Drop(now_s);
    }
  }
  if (udp_.is_open()) {
    for (int i = 0; i < 100000; ++i) {
      std::string datagram, peer;
      bool received = false;
      if (!udp_.Receive(&datagram, &peer, &received, error)) {
        *error = name_ + ": " + *error;
        return false;
      }
      if (!received) break;
      if (!byte_order_known_) continue;  // not from our server's stream
      uint32_t type = 0;
      std::string payload, message;
      qtm::ErrorKind kind = qtm::ErrorKind::kTruncated;
      if (!qtm::SplitPacket(datagram, order_, &type, &payload, &kind, &message)) {
        Fault(kind, "UDP datagram of " + std::to_string(datagram.size()) + " bytes: " + message);
        continue;
      }
      last_packet_s_ = now_s;
      HandlePacket(type, payload, now_s, messages);
    }
  }
  // After the datagrams: a frame sent by UDP just before the server closed
  // the connection still arrives.
  if (fd_ >= 0 && state_ != State::kConnecting) ReadTcp(now_s, messages);
  return true;
}

void QtmFrameSource::ReadTcp(double now_s, std::vector<std::string>* messages) {
  char chunk[65536];
  bool closed = false;
  for (int i = 0; i < 1024; ++i) {
    const ssize_t n = ::recv(fd_, chunk, sizeof(chunk), MSG_DONTWAIT);
    if (n > 0) {
      buffer_.append(chunk, static_cast<size_t>(n));
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) break;
    closed = true;  // 0: the server closed the connection; < 0: reset
    break;
  }
  while (fd_ >= 0) {
    if (!byte_order_known_) {
      if (buffer_.size() < qtm::kHeaderBytes) break;
      if (!qtm::DetectByteOrder(buffer_, &order_)) {
        Fault(qtm::ErrorKind::kBadValue,
              "the server's first packet is not a QTM greeting in either byte order; "
              "connecting again");
        Drop(now_s);
        return;
      }
      byte_order_known_ = true;
    }
    bool complete = false;
    uint32_t type = 0;
    std::string payload, message;
    qtm::ErrorKind kind = qtm::ErrorKind::kTruncated;
    if (!qtm::TakePacket(&buffer_, order_, &complete, &type, &payload, &kind, &message)) {
      Fault(kind, message + "; the stream cannot be followed: connecting again");
      Drop(now_s);
      return;
    }
    if (!complete) break;
    last_packet_s_ = now_s;
    HandlePacket(type, payload, now_s, messages);
  }
  if (closed && fd_ >= 0) {
    Fault(qtm::ErrorKind::kConnectionLost,
          "the server closed the connection; connecting again (back-off 1 s doubling to 8 s)");
    Drop(now_s);
  }
}

void QtmFrameSource::HandlePacket(uint32_t type, const std::string& payload, double now_s,
                                  std::vector<std::string>* messages) {
  const std::string requested = qtm::kClientVersion.ToString();
  switch (type) {
    case qtm::kCommand: {
      const std::string text = qtm::PayloadText(payload);
      if (state_ == State::kGreeting) {
        if (text.rfind(qtm::kGreeting, 0) != 0) {
          Fault(qtm::ErrorKind::kBadValue, "greeting '" + text.substr(0, 80) +
                                               "' is not '" + qtm::kGreeting + "'");
          Drop(now_s);
          return;
        }
        SendCommand("Version " + requested);
        state_ = State::kVersion;
      } else if (state_ == State::kVersion) {
        const std::string prefix = "Version set to ";
        qtm::Version version;
        std::string refused;
        if (text.rfind(prefix, 0) != 0 || !qtm::ParseVersion(text.substr(prefix.size()), &version)) {
          Fault(qtm::ErrorKind::kBadValue, "answer '" + text.substr(0, 80) +
                                               "' to 'Version " + requested + "'");
          Drop(now_s);
        } else if (!(version == qtm::kClientVersion) || !qtm::IsSupportedVersion(version, &refused)) {
          Fault(qtm::ErrorKind::kUnsupportedVersion,
                "asked for RT protocol " + requested + ", the server set " + version.ToString() +
                    (refused.empty() ? "" : " (" + refused + ")") + "; connecting again later");
          Drop(now_s);
        } else {
          SendCommand("GetParameters 3D");
          last_parameters_request_s_ = now_s;
          state_ = State::kParameters;
        }
      }
      return;  // other answers (ByteOrder, QTMVersion, ...) are not asked for
    }
    case qtm::kError: {
      const std::string text = qtm::PayloadText(payload);
      if (state_ == State::kVersion) {
        Fault(qtm::ErrorKind::kUnsupportedVersion,
              "the server refused RT protocol version " + requested + ": '" + text.substr(0, 120) +
                  "' (this client reads " + qtm::kMinVersion.ToString() + " to " +
                  qtm::kMaxVersion.ToString() + " and asks for " + requested +
                  "; a QTM that does not speak it is too old for this client); connecting again "
                  "later");
        Drop(now_s);
      } else {
        Fault(qtm::ErrorKind::kServerError, "error packet '" + text.substr(0, 120) + "'");
      }
      return;
    }
    case qtm::kXml: {
      std::vector<std::string> labels;
      std::string message;
      if (!qtm::Parse3dLabels(qtm::PayloadText(payload), &labels, &message)) {
        Fault(qtm::ErrorKind::kBadValue, "parameters: " + message);
        parameters_stale_ = true;
        return;
      }
      const bool changed = labels != server_labels_;
      server_labels_ = std::move(labels);
      parameters_stale_ = false;
      if (changed && log() != nullptr) {
        *log() << name_ << ": RT protocol " << requested << ", " << server_labels_.size()
               << " labelled markers:";
        for (size_t i = 0; i < server_labels_.size() && i < 12; ++i) *log() << " " << server_labels_[i];
        *log() << (server_labels_.size() > 12 ? " ..." : "") << "\n";
      }
      if (state_ == State::kParameters) {
        std::string command = "StreamFrames AllFrames ";
        if (address_.udp_port != 0) command += "UDP:" + std::to_string(udp_.port()) + " ";
        SendCommand(command + address_.components);
        state_ = State::kStreaming;
      }
      return;
    }
    case qtm::kData: {
      if (server_labels_.empty()) {
        Fault(qtm::ErrorKind::kUnknownModel, "data packet before the labels are known");
        return;
      }
      qtm::DataPacket packet;
      qtm::ErrorKind kind = qtm::ErrorKind::kTruncated;
      std::string message;
      if (!qtm::DecodeData(payload, order_, &packet, &kind, &message)) {
        Fault(kind, "data packet of " + std::to_string(payload.size() + 8) + " bytes: " + message);
        return;
      }
      backoff_s_ = kFirstBackoffS;  // streaming again: the next loss starts the back-off anew
      if (!packet.has_3d) {
        Fault(qtm::ErrorKind::kUnknownModel,
              "frame " + std::to_string(packet.frame_number) + ": no 3D component");
        return;
      }
      if (packet.markers_mm.size() != server_labels_.size()) {
        Fault(qtm::ErrorKind::kUnknownModel,
              "frame " + std::to_string(packet.frame_number) + ": " +
                  std::to_string(packet.markers_mm.size()) + " 3D markers, the parameters name " +
                  std::to_string(server_labels_.size()) +
                  " labels; the frame is dropped and the parameters asked for again");
        parameters_stale_ = true;
        if (now_s - last_parameters_request_s_ >= kParametersRetryS) {
          SendCommand("GetParameters 3D");
          last_parameters_request_s_ = now_s;
        }
        return;
      }
      Frame out;
      out.frame_index = static_cast<int>(packet.frame_number);
      out.time_s = static_cast<double>(packet.timestamp_us) * 1e-6;
      for (const qtm::Vector3f& p : packet.markers_mm) {
        if (qtm::IsUnseenMarker(p)) {
          out.marker_world_m.emplace_back();
        } else {
          out.marker_world_m.emplace_back(Eigen::Vector3d(p.x, p.y, p.z) * 1e-3);
        }
      }
      messages->push_back(FrameToWireJson(out, server_labels_, /*planar=*/false));
      return;
    }
    case qtm::kEvent:
    case qtm::kNoMoreData:
      return;  // state changes of QTM and "no data now": nothing to track
    default:
      Fault(qtm::ErrorKind::kUnknownMessage,
            "packet type " + std::to_string(type) + " (" + std::to_string(payload.size() + 8) +
                " bytes) is not one a streaming client expects");
  }
}

// --- Server ------------------------------------------------------------------

struct QtmServer::Client {
  int fd = -1;
  std::string peer_address;  // a.b.c.d
  std::string in, out;
  bool streaming = false;
  bool want_3d = false, want_3d_no_labels = false, want_6d = false;
  int divisor = 1;
  int64_t frames = 0;
  std::string udp_host;
  int udp_port = 0;
};

QtmServer::QtmServer(qtm::Version max_version, std::vector<std::string> labels, ByteOrder order,
                     double capture_rate_hz)
    : max_version_(max_version),
      labels_(std::move(labels)),
      order_(order),
      capture_rate_hz_(capture_rate_hz) {}

QtmServer::~QtmServer() {
  for (auto& client : clients_) ::close(client->fd);
  if (listen_fd_ >= 0) ::close(listen_fd_);
}

bool QtmServer::Bind(const std::string& host, int port, std::string* error) {
  sockaddr_in address{};
  if (!ResolveIpv4(host, port, &address, error)) return false;
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  if (listen_fd_ < 0) {
    *error = std::string("socket() failed: ") + std::strerror(errno);
    return false;
  }
  const int yes = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&address), sizeof(address)) != 0 ||
      ::listen(listen_fd_, 8) != 0) {
    *error = "cannot listen on TCP " + host + ":" + std::to_string(port) + ": " +
             std::strerror(errno);
    return false;
  }
  SetNonBlocking(listen_fd_);
  sockaddr_in bound{};
  socklen_t length = sizeof(bound);
  ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&bound), &length);
  port_ = ntohs(bound.sin_port);
  return udp_.Bind("", 0, "", error);
}

size_t QtmServer::num_streaming_clients() const {
  size_t n = 0;
  for (const auto& client : clients_) n += client->streaming;
  return n;
}

void QtmServer::Queue(Client* client, const std::string& bytes) {
  client->out += bytes;
  Flush(client);
}

void QtmServer::Flush(Client* client) {
  if (client->out.empty() || client->fd < 0) return;
  size_t sent = 0;
  if (!SendSome(client->fd, client->out, &sent) || client->out.size() - sent > kMaxQueuedBytes) {
    ::close(client->fd);  // gone, or not reading: dropped
    client->fd = -1;
    return;
  }
  client->out.erase(0, sent);
}

bool QtmServer::Serve(double timeout_s, std::string* error) {
  std::vector<pollfd> descriptors{{listen_fd_, POLLIN, 0}};
  for (const auto& client : clients_) descriptors.push_back({client->fd, POLLIN, 0});
  if (::poll(descriptors.data(), descriptors.size(), PollTimeoutMs(timeout_s)) < 0 &&
      errno != EINTR) {
    *error = std::string("poll failed: ") + std::strerror(errno);
    return false;
  }
  while (true) {
    sockaddr_in from{};
    socklen_t length = sizeof(from);
    const int fd = ::accept(listen_fd_, reinterpret_cast<sockaddr*>(&from), &length);
    if (fd < 0) break;
    SetNonBlocking(fd);
    const int yes = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
    auto client = std::make_unique<Client>();
    client->fd = fd;
    char text[INET_ADDRSTRLEN] = {};
    ::inet_ntop(AF_INET, &from.sin_addr, text, sizeof(text));
    client->peer_address = text;
    Queue(client.get(), qtm::MakeTextPacket(qtm::kCommand, qtm::kGreeting, order_));
    clients_.push_back(std::move(client));
  }
  for (auto& client : clients_) {
    char chunk[4096];
    while (client->fd >= 0) {
      const ssize_t n = ::recv(client->fd, chunk, sizeof(chunk), MSG_DONTWAIT);
      if (n > 0) {
        client->in.append(chunk, static_cast<size_t>(n));
        continue;
      }
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) break;
      ::close(client->fd);
      client->fd = -1;
    }
    while (client->fd >= 0) {
      bool complete = false;
      uint32_t type = 0;
      std::string payload, message;
      if (!qtm::TakePacket(&client->in, order_, &complete, &type, &payload, nullptr, &message)) {
        ::close(client->fd);  // cannot follow the client's stream
        client->fd = -1;
        break;
      }
      if (!complete) break;
      ++commands_;
      if (type == qtm::kCommand) {
        Answer(client.get(), qtm::PayloadText(payload));
      } else {
        Queue(client.get(), qtm::MakeTextPacket(qtm::kError, "Command parse error", order_));
      }
    }
    Flush(client.get());
  }
  clients_.erase(std::remove_if(clients_.begin(), clients_.end(),
                                [](const std::unique_ptr<Client>& c) { return c->fd < 0; }),
                 clients_.end());
  return true;
}

void QtmServer::Answer(Client* client, const std::string& command) {
  const std::vector<std::string> words = SplitWords(command);
  const std::string verb = words.empty() ? "" : Lower(words[0]);
  auto reply = [&](uint32_t type, const std::string& text) {
    Queue(client, qtm::MakeTextPacket(type, text, order_));
  };
  if (verb == "version") {
    qtm::Version version;
    if (words.size() == 1) {
      reply(qtm::kCommand, "Version is " + max_version_.ToString());
    } else if (words.size() == 2 && qtm::ParseVersion(words[1], &version) &&
               version.AtLeast(qtm::kMinVersion.major, qtm::kMinVersion.minor) &&
               max_version_.AtLeast(version.major, version.minor)) {
      reply(qtm::kCommand, "Version set to " + version.ToString());
    } else {
      reply(qtm::kError, "Version NOT supported");
    }
  } else if (verb == "byteorder") {
    reply(qtm::kCommand, order_ == ByteOrder::kLittleEndian ? "Byte order is little endian"
                                                            : "Byte order is big endian");
  } else if (verb == "qtmversion") {
    reply(qtm::kCommand, "QTM Version is mocap_replay (emulator)");
  } else if (verb == "getstate") {
    PacketWriter event(order_);
    event.Unsigned(8, 1);  // EventRTfromFileStarted
    Queue(client, qtm::MakePacket(qtm::kEvent, event.bytes(), order_));
  } else if (verb == "getparameters") {
    bool wants_3d = false;
    for (size_t i = 1; i < words.size(); ++i) {
      const std::string w = Lower(words[i]);
      wants_3d = wants_3d || w == "3d" || w == "all";
    }
    if (!wants_3d) {
      reply(qtm::kError, "Parse error: only GetParameters 3D (or All) is served");
    } else {
      reply(qtm::kXml, qtm::Make3dParametersXml(labels_, max_version_));
    }
  } else if (verb == "streamframes") {
    if (words.size() >= 2 && Lower(words[1]) == "stop") {
      client->streaming = false;
      return;
    }
    Client request;
    bool rate_given = false;
    std::string fault;
    for (size_t i = 1; i < words.size() && fault.empty(); ++i) {
      const std::string w = Lower(words[i]);
      if (w == "allframes") {
        request.divisor = 1;
        rate_given = true;
      } else if (w.rfind("frequencydivisor:", 0) == 0 || w.rfind("frequency:", 0) == 0) {
        const bool divisor = w[9] == 'd';
        const long n = std::strtol(w.c_str() + w.find(':') + 1, nullptr, 10);
        if (n <= 0) {
          fault = "Parse error: " + words[i];
        } else {
          request.divisor = divisor ? static_cast<int>(n)
                                    : std::max(1, static_cast<int>(std::lround(capture_rate_hz_ / n)));
        }
        rate_given = true;
      } else if (w.rfind("udp", 0) == 0) {
        const std::vector<std::string> parts = [&] {
          std::vector<std::string> out;
          size_t begin = 0;
          while (true) {
            const size_t colon = w.find(':', begin);
            out.push_back(w.substr(begin, colon == std::string::npos ? colon : colon - begin));
            if (colon == std::string::npos) break;
            begin = colon + 1;
          }
          return out;
        }();
        const long port = parts.empty() ? 0 : std::strtol(parts.back().c_str(), nullptr, 10);
        if (parts.size() < 2 || parts.size() > 3 || port <= 0 || port > 65535) {
          fault = "Parse error: " + words[i];
        } else {
          request.udp_port = static_cast<int>(port);
          request.udp_host = parts.size() == 3 ? parts[1] : client->peer_address;
        }
      } else if (w == "3d") {
        request.want_3d = true;
      } else if (w == "3dnolabels") {
        request.want_3d_no_labels = true;
      } else if (w == "6d") {
        request.want_6d = true;
      } else {
        fault = "Parse error: component " + words[i] + " is not served";
      }
    }
    if (fault.empty() && !rate_given) fault = "Parse error: no rate (AllFrames, Frequency:N, FrequencyDivisor:N)";
    if (fault.empty() && !request.want_3d && !request.want_3d_no_labels && !request.want_6d) {
      fault = "Parse error: no component";
    }
    if (!fault.empty()) {
      reply(qtm::kError, fault);
      return;
    }
    client->streaming = true;
    client->want_3d = request.want_3d;
    client->want_3d_no_labels = request.want_3d_no_labels;
    client->want_6d = request.want_6d;
    client->divisor = request.divisor;
    client->frames = 0;
    client->udp_host = request.udp_host;
    client->udp_port = request.udp_port;
  } else {
    reply(qtm::kError, "Parse error: command not served by the emulator");
  }
}

bool QtmServer::Send(Client* client, const std::string& bytes, std::string* error) {
  if (client->udp_port != 0) return udp_.SendTo(bytes, client->udp_host, client->udp_port, error);
  Queue(client, bytes);
  return true;
}

bool QtmServer::SendFrame(const qtm::DataPacket& frame, std::string* error) {
  for (auto& client : clients_) {
    if (!client->streaming || client->fd < 0) continue;
    if (client->frames++ % client->divisor != 0) continue;
    qtm::DataPacket packet = frame;
    packet.has_3d = client->want_3d;
    packet.has_3d_no_labels = client->want_3d_no_labels;
    packet.has_6d = client->want_6d;
    if (!Send(client.get(), qtm::MakePacket(qtm::kData, qtm::EncodeData(packet, order_), order_),
              error)) {
      return false;
    }
  }
  return true;
}

bool QtmServer::SendRaw(const std::string& bytes, std::string* error) {
  for (auto& client : clients_) {
    if (client->streaming && client->fd >= 0 && !Send(client.get(), bytes, error)) return false;
  }
  return true;
}

qtm::DataPacket ToQtmData(const Frame& frame, const std::vector<std::string>& labels) {
  qtm::DataPacket packet;
  packet.timestamp_us = std::llround(frame.time_s * 1e6);
  packet.frame_number = static_cast<uint32_t>(std::max(0, frame.frame_index));
  packet.has_3d = packet.has_3d_no_labels = packet.has_6d = true;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<std::string> sets;
  std::vector<Eigen::Vector3d> sums;
  std::vector<int> seen;
  for (size_t i = 0; i < labels.size(); ++i) {
    const auto& position = i < frame.marker_world_m.size() ? frame.marker_world_m[i] : std::nullopt;
    qtm::Vector3f p{nan, nan, nan};
    if (position) {
      p = {static_cast<float>(position->x() * 1e3), static_cast<float>(position->y() * 1e3),
           static_cast<float>(position->z() * 1e3)};
      packet.unlabelled_mm.push_back({p, static_cast<uint32_t>(i + 1)});
    }
    packet.markers_mm.push_back(p);
    const size_t colon = labels[i].find(':');
    if (colon == std::string::npos) continue;
    const std::string set = labels[i].substr(0, colon);
    size_t s = std::find(sets.begin(), sets.end(), set) - sets.begin();
    if (s == sets.size()) {
      sets.push_back(set);
      sums.push_back(Eigen::Vector3d::Zero());
      seen.push_back(0);
    }
    if (position) {
      sums[s] += *position * 1e3;
      ++seen[s];
    }
  }
  for (size_t s = 0; s < sets.size(); ++s) {
    qtm::Body6d body;
    body.position_mm = {nan, nan, nan};
    if (seen[s] > 0) {
      const Eigen::Vector3d mean = sums[s] / seen[s];
      body.position_mm = {static_cast<float>(mean.x()), static_cast<float>(mean.y()),
                          static_cast<float>(mean.z())};
    }
    body.rotation = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    packet.bodies.push_back(body);
  }
  return packet;
}

}  // namespace mocap
