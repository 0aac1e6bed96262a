// Test helpers for the live view (mocap_estimator --serve): a Server-Sent
// Events parser and a reader of GET /events on a thread of its own.
#pragma once

#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <httplib.h>
// httplib includes <resolv.h>, whose macro _res breaks Eigen's headers (a
// parameter of that name) when they come later.
#undef _res

namespace mocap {
namespace testing_util {

struct SseEvent {
  std::string name;  // the `event:` field; empty for an unnamed (message) event
  std::string data;
};

// Splits a stream into events (a blank line ends one); comment lines and the
// retry field are skipped.
class SseParser {
 public:
  void Feed(const char* data, size_t size) {
    buffer_.append(data, size);
    for (size_t end; (end = buffer_.find("\n\n")) != std::string::npos;) {
      const std::string block = buffer_.substr(0, end);
      buffer_.erase(0, end + 2);
      SseEvent event;
      bool has_data = false;
      size_t start = 0;
      while (start <= block.size()) {
        size_t newline = block.find('\n', start);
        if (newline == std::string::npos) newline = block.size();
        const std::string line = block.substr(start, newline - start);
        start = newline + 1;
        if (line.rfind("event: ", 0) == 0) event.name = line.substr(7);
        if (line.rfind("data: ", 0) == 0) {
          event.data += (has_data ? "\n" : "") + line.substr(6);
          has_data = true;
        }
      }
      if (has_data) events_.push_back(std::move(event));
    }
  }
  const std::vector<SseEvent>& events() const { return events_; }

 private:
  std::string buffer_;
  std::vector<SseEvent> events_;
};

// Reads GET /events of 127.0.0.1:port until the stream ends, on its own thread.
class SseReader {
 public:
  explicit SseReader(int port)
      : thread_([this, port] {
          httplib::Client client("127.0.0.1", port);
          client.set_read_timeout(10, 0);
          const httplib::Result result =
              client.Get("/events", [this](const char* data, size_t size) {
                std::lock_guard<std::mutex> lock(mutex_);
                parser_.Feed(data, size);
                return true;
              });
          std::lock_guard<std::mutex> lock(mutex_);
          status_ = result ? result->status : -1;
        }) {}
  ~SseReader() { Join(); }
  void Join() {
    if (thread_.joinable()) thread_.join();
  }
  std::vector<SseEvent> events() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return parser_.events();
  }
  int status() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return status_;
  }
  // The events named `name` ("" for estimates).
  std::vector<std::string> Data(const std::string& name) const {
    std::vector<std::string> out;
    for (const SseEvent& event : events()) {
      if (event.name == name) out.push_back(event.data);
    }
    return out;
  }

 private:
  mutable std::mutex mutex_;
  SseParser parser_;
  int status_ = 0;
  std::thread thread_;
};

// A browser that asks for GET /events and then never reads: a small receive
// buffer, so that the server's writes soon stop going through.
class StalledClient {
 public:
  explicit StalledClient(int port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    const int receive_buffer_bytes = 4096;
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer_bytes, sizeof(receive_buffer_bytes));
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<uint16_t>(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) return;
    const std::string request = "GET /events HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n";
    if (::send(fd_, request.data(), request.size(), 0) != static_cast<ssize_t>(request.size())) return;
    sockaddr_in local{};
    socklen_t length = sizeof(local);
    if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&local), &length) == 0) local_port_ = ntohs(local.sin_port);
  }
  ~StalledClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  StalledClient(const StalledClient&) = delete;
  StalledClient& operator=(const StalledClient&) = delete;
  int local_port() const { return local_port_; }  // 0 when the connection failed

 private:
  int fd_ = -1;
  int local_port_ = 0;
};

// Polls `condition` every 10 ms for at most timeout_s; true when it held.
template <typename Condition>
bool WaitFor(Condition condition, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!condition()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

}  // namespace testing_util
}  // namespace mocap
