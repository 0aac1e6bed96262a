#include "mocap/io/udp.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <vector>

#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

namespace mocap {
namespace {

constexpr size_t kReceiveBufferBytes = 65536;
static_assert(sizeof(sockaddr_storage) <= 128, "UdpSender::address_ too small");

std::string Describe(const UdpEndpoint& endpoint) {
  return "udp://" + endpoint.host + ":" + std::to_string(endpoint.port);
}

// Resolves host:port for a datagram socket; *result must be freed with freeaddrinfo.
bool Resolve(const UdpEndpoint& endpoint, bool passive, addrinfo** result, std::string* error) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  hints.ai_protocol = IPPROTO_UDP;
  hints.ai_flags = passive ? AI_PASSIVE : 0;
  const std::string port = std::to_string(endpoint.port);
  const int status = ::getaddrinfo(endpoint.host.c_str(), port.c_str(), &hints, result);
  if (status != 0) {
    *error = "cannot resolve host '" + endpoint.host + "' of " + Describe(endpoint) + ": " +
             ::gai_strerror(status);
    return false;
  }
  return true;
}

}  // namespace

bool IsUdpUrl(const std::string& text) { return text.rfind("udp://", 0) == 0; }

bool ParseUdpUrl(const std::string& url, UdpEndpoint* endpoint, std::string* error) {
  if (!IsUdpUrl(url)) {
    *error = "'" + url + "' is not a UDP address (expected udp://HOST:PORT)";
    return false;
  }
  return ParseHostPort(url.substr(6), url, "udp://", &endpoint->host, &endpoint->port, error);
}

bool ParsePortNumber(const std::string& text, const std::string& quoted, const std::string& what,
                     int* port_out, std::string* error) {
  const std::string q = "'" + quoted + "': ";
  if (text.empty() || text.size() > 5 || text.find_first_not_of("0123456789") != std::string::npos) {
    *error = q + what + " '" + text + "' is not an integer in 0..65535";
    return false;
  }
  const int port = std::stoi(text);
  if (port > 65535) {
    *error = q + what + " " + text + " is larger than 65535";
    return false;
  }
  *port_out = port;
  return true;
}

bool ParseHostPort(const std::string& address, const std::string& quoted, const std::string& scheme,
                   std::string* host_out, int* port_out, std::string* error) {
  const std::string q = "'" + quoted + "': ";
  std::string host;
  std::string port_text;
  if (!address.empty() && address[0] == '[') {
    const size_t close = address.find(']');
    if (close == std::string::npos || close + 1 >= address.size() || address[close + 1] != ':') {
      *error = q + "an IPv6 host must be written [ADDRESS]:PORT";
      return false;
    }
    host = address.substr(1, close - 1);
    port_text = address.substr(close + 2);
  } else {
    const size_t colon = address.rfind(':');
    if (colon == std::string::npos) {
      *error = q + "missing ':PORT' (expected " + scheme + "HOST:PORT)";
      return false;
    }
    host = address.substr(0, colon);
    port_text = address.substr(colon + 1);
    if (host.find(':') != std::string::npos) {
      *error = q + "an IPv6 host must be written in brackets, " + scheme + "[::1]:PORT";
      return false;
    }
  }
  if (host.empty()) {
    *error = q + "empty host (expected " + scheme + "HOST:PORT, e.g. " + scheme + "127.0.0.1:9000)";
    return false;
  }
  if (host.find('/') != std::string::npos) {
    *error = q + "host '" + host + "' contains '/'";
    return false;
  }
  int port = 0;
  if (!ParsePortNumber(port_text, quoted, "port", &port, error)) return false;
  *host_out = host;
  *port_out = port;
  return true;
}

UdpReceiver::~UdpReceiver() {
  if (fd_ >= 0) ::close(fd_);
}

bool UdpReceiver::Bind(const UdpEndpoint& endpoint, std::string* error) {
  if (fd_ >= 0) {
    *error = "receiver already bound";
    return false;
  }
  addrinfo* result = nullptr;
  if (!Resolve(endpoint, /*passive=*/true, &result, error)) return false;
  std::string last_error = "no address";
  for (addrinfo* ai = result; ai != nullptr; ai = ai->ai_next) {
    const int fd = ::socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, ai->ai_protocol);
    if (fd < 0) {
      last_error = std::strerror(errno);
      continue;
    }
    // A large receive buffer rides out bursts between ticks.
    const int buffer_bytes = 4 << 20;
    ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &buffer_bytes, sizeof(buffer_bytes));
    if (::bind(fd, ai->ai_addr, ai->ai_addrlen) != 0) {
      last_error = std::strerror(errno);
      ::close(fd);
      continue;
    }
    sockaddr_storage bound{};
    socklen_t bound_length = sizeof(bound);
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &bound_length) == 0) {
      if (bound.ss_family == AF_INET) {
        port_ = ntohs(reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
      } else if (bound.ss_family == AF_INET6) {
        port_ = ntohs(reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port);
      }
    }
    fd_ = fd;
    break;
  }
  ::freeaddrinfo(result);
  if (fd_ < 0) {
    *error = "cannot bind " + Describe(endpoint) + ": " + last_error;
    return false;
  }
  return true;
}

bool UdpReceiver::Receive(double timeout_s, std::string* datagram, bool* received,
                          std::string* error) {
  *received = false;
  if (fd_ < 0) {
    *error = "receiver not bound";
    return false;
  }
  pollfd descriptor{};
  descriptor.fd = fd_;
  descriptor.events = POLLIN;
  const int timeout_ms =
      timeout_s <= 0.0 ? 0 : static_cast<int>(std::ceil(std::min(timeout_s, 3600.0) * 1e3));
  const int ready = ::poll(&descriptor, 1, timeout_ms);
  if (ready < 0) {
    if (errno == EINTR) return true;
    *error = std::string("poll on UDP socket failed: ") + std::strerror(errno);
    return false;
  }
  if (ready == 0) return true;
  std::vector<char> buffer(kReceiveBufferBytes);
  const ssize_t length = ::recv(fd_, buffer.data(), buffer.size(), MSG_DONTWAIT | MSG_TRUNC);
  if (length < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR || errno == ECONNREFUSED) {
      return true;
    }
    *error = std::string("receive on UDP socket failed: ") + std::strerror(errno);
    return false;
  }
  size_t kept = static_cast<size_t>(length);
  if (kept > buffer.size()) {
    ++truncated_;
    kept = buffer.size();
  }
  datagram->assign(buffer.data(), kept);
  *received = true;
  return true;
}

UdpSender::~UdpSender() {
  if (fd_ >= 0) ::close(fd_);
}

bool UdpSender::Open(const UdpEndpoint& endpoint, std::string* error) {
  if (fd_ >= 0) {
    *error = "sender already open";
    return false;
  }
  if (endpoint.port <= 0 || endpoint.port > 65535) {
    *error = "cannot send to " + Describe(endpoint) + ": the port must be in 1..65535";
    return false;
  }
  addrinfo* result = nullptr;
  if (!Resolve(endpoint, /*passive=*/false, &result, error)) return false;
  std::string last_error = "no address";
  for (addrinfo* ai = result; ai != nullptr; ai = ai->ai_next) {
    const int fd = ::socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, ai->ai_protocol);
    if (fd < 0) {
      last_error = std::strerror(errno);
      continue;
    }
    std::memcpy(address_, ai->ai_addr, ai->ai_addrlen);
    address_length_ = static_cast<unsigned>(ai->ai_addrlen);
    fd_ = fd;
    break;
  }
  ::freeaddrinfo(result);
  if (fd_ < 0) {
    *error = "cannot open a UDP socket for " + Describe(endpoint) + ": " + last_error;
    return false;
  }
  return true;
}

bool UdpSender::Send(const std::string& payload, std::string* error) {
  if (fd_ < 0) {
    *error = "sender not open";
    return false;
  }
  for (int attempt = 0; attempt < 3; ++attempt) {
    const ssize_t sent = ::sendto(fd_, payload.data(), payload.size(), 0,
                                  reinterpret_cast<const sockaddr*>(address_),
                                  static_cast<socklen_t>(address_length_));
    if (sent >= 0) return true;
    if (errno == EINTR) continue;
    // Nobody listening (an ICMP port unreachable reported on a later send) or a
    // momentarily full queue: the datagram is lost, as UDP allows.
    if (errno == ECONNREFUSED || errno == ENOBUFS || errno == EAGAIN) return true;
    *error = "send of " + std::to_string(payload.size()) +
             " bytes failed: " + std::strerror(errno);
    return false;
  }
  return true;
}

bool ResolveIpv4(const std::string& host, int port, sockaddr_in* address, std::string* error) {
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* result = nullptr;
  const int status =
      ::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &result);
  if (status != 0 || result == nullptr) {
    *error = "cannot resolve IPv4 host '" + host + "': " + ::gai_strerror(status);
    return false;
  }
  std::memcpy(address, result->ai_addr, sizeof(sockaddr_in));
  ::freeaddrinfo(result);
  return true;
}

bool ParseNonZeroPort(const std::string& text, const std::string& what, const std::string& url,
                      int* port, std::string* error) {
  if (!ParsePortNumber(text, url, what, port, error)) return false;
  if (*port == 0) {
    *error = "'" + url + "': " + what + " 0: give a port in 1..65535";
    return false;
  }
  return true;
}

bool ParseServerUrl(const std::string& url, const std::string& scheme, const std::string& system,
                    const std::string& form, const std::string& host_part,
                    const std::string& port_part, std::string* host, int* port,
                    std::vector<std::pair<std::string, std::string>>* options, std::string* error) {
  options->clear();
  if (url.rfind(scheme, 0) != 0) {
    *error = "'" + url + "' is not a " + system + " address (expected " + form + ")";
    return false;
  }
  const std::string after_scheme = url.substr(scheme.size());
  const size_t question = after_scheme.find('?');
  const std::string address = after_scheme.substr(0, question);
  const size_t colon = address.find(':');
  *host = address.substr(0, colon);
  if (host->empty()) {
    *error = "'" + url + "': the " + host_part + " is empty (expected " + form + ")";
    return false;
  }
  if (colon != std::string::npos &&
      !ParseNonZeroPort(address.substr(colon + 1), port_part, url, port, error)) {
    return false;
  }
  const std::string query = question == std::string::npos ? "" : after_scheme.substr(question + 1);
  size_t start = 0;
  while (!query.empty() && start <= query.size()) {
    const size_t amp = query.find('&', start);
    const std::string item = query.substr(start, amp == std::string::npos ? amp : amp - start);
    const size_t equals = item.find('=');
    options->emplace_back(item.substr(0, equals),
                          equals == std::string::npos ? "" : item.substr(equals + 1));
    if (amp == std::string::npos) break;
    start = amp + 1;
  }
  return true;
}

}  // namespace mocap
