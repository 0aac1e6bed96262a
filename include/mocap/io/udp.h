// A small POSIX UDP receiver and sender for the live wire format, and the
// parser of "udp://HOST:PORT" addresses (HOST: an IPv4 address, a host name
// such as localhost, or an IPv6 address in brackets, "udp://[::1]:9000").
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

struct sockaddr_in;

namespace mocap {

struct UdpEndpoint {
  std::string host;
  int port = 0;  // 0..65535; 0 only for a receiver (any free port)
};

// True when text starts with "udp://".
bool IsUdpUrl(const std::string& text);
// Parses "udp://HOST:PORT". False (with *error naming the part) for a missing
// scheme, an empty host, or a port that is not an integer in 0..65535.
bool ParseUdpUrl(const std::string& url, UdpEndpoint* endpoint, std::string* error);
// The "HOST:PORT" part of an address (an IPv6 host in brackets), with the same
// checks; the messages quote `quoted` (the whole flag value) and write the
// expected form with `scheme` in front ("udp://", or "" for a bare address).
bool ParseHostPort(const std::string& address, const std::string& quoted, const std::string& scheme,
                   std::string* host, int* port, std::string* error);

// A port number, 0..65535, written in decimal digits only; the message quotes
// `quoted` and names the port `what` ("port", "data_port").
bool ParsePortNumber(const std::string& text, const std::string& quoted, const std::string& what,
                     int* port, std::string* error);

// Resolves an IPv4 host name or address (getaddrinfo) with the port.
bool ResolveIpv4(const std::string& host, int port, sockaddr_in* address, std::string* error);
// A port of an address URL: 1..65535 (0 would pick a port at random).
bool ParseNonZeroPort(const std::string& text, const std::string& what, const std::string& url,
                      int* port, std::string* error);

// A capture system's address "SCHEME://HOST[:PORT][?KEY=VALUE[&KEY=VALUE...]]"
// (scheme "natnet://", system "NatNet", form "natnet://SERVER[:PORT]" for the
// messages; host_part "server host", port_part "command port"): *host (not
// empty), *port when one is given (1..65535; else left as it is) and the
// options in order (a key without '=' has an empty value). False with *error
// naming the part at fault.
bool ParseServerUrl(const std::string& url, const std::string& scheme, const std::string& system,
                    const std::string& form, const std::string& host_part,
                    const std::string& port_part, std::string* host, int* port,
                    std::vector<std::pair<std::string, std::string>>* options, std::string* error);

class UdpReceiver {
 public:
  UdpReceiver() = default;
  ~UdpReceiver();
  UdpReceiver(const UdpReceiver&) = delete;
  UdpReceiver& operator=(const UdpReceiver&) = delete;

  // Binds HOST:PORT (port 0 picks a free port; see port()). False with *error
  // when the host does not resolve or the address is in use.
  bool Bind(const UdpEndpoint& endpoint, std::string* error);
  // The bound port (useful after binding port 0); 0 before Bind.
  int port() const { return port_; }

  // Waits at most timeout_s (0 = do not wait) for one datagram. Returns true
  // with *received = true and the payload in *datagram, or *received = false
  // on timeout (or EINTR). False with *error on a socket error.
  bool Receive(double timeout_s, std::string* datagram, bool* received, std::string* error);

  // Datagrams longer than the receive buffer (they are cut and should be
  // treated as malformed; Receive returns them truncated and counts them).
  int64_t truncated() const { return truncated_; }

 private:
  int fd_ = -1;
  int port_ = 0;
  int64_t truncated_ = 0;
};

class UdpSender {
 public:
  UdpSender() = default;
  ~UdpSender();
  UdpSender(const UdpSender&) = delete;
  UdpSender& operator=(const UdpSender&) = delete;

  // Resolves HOST:PORT (port 1..65535). False with *error when it does not resolve.
  bool Open(const UdpEndpoint& endpoint, std::string* error);
  // Sends one datagram. Nobody listening is not an error (UDP); a payload
  // too large for a datagram is.
  bool Send(const std::string& payload, std::string* error);

 private:
  int fd_ = -1;
  // sockaddr_storage, kept opaque so that this header needs no socket headers.
  alignas(8) unsigned char address_[128] = {};
  unsigned address_length_ = 0;
};

}  // namespace mocap
