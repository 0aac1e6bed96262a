// A headless Chromium driven over the DevTools protocol, for the live view's
// browser test: the browser is started with --remote-debugging-port=0, its
// page is reached through a WebSocket (RFC 6455, the little a client needs:
// masked text frames out, text/continuation/ping/close frames in), and
// commands are JSON messages answered by id. No network beyond loopback, no
// npm, no driver binary.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "process_test_util.h"
#include "sse_test_util.h"

namespace mocap {
namespace testing_util {

// The first of `names` found on PATH, or empty.
inline std::string FindOnPath(const std::vector<std::string>& names) {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return "";
  for (const std::string& name : names) {
    std::string dirs = path;
    size_t start = 0;
    while (start <= dirs.size()) {
      size_t end = dirs.find(':', start);
      if (end == std::string::npos) end = dirs.size();
      const std::string candidate = dirs.substr(start, end - start) + "/" + name;
      if (::access(candidate.c_str(), X_OK) == 0) return candidate;
      start = end + 1;
    }
  }
  return "";
}

inline std::string DecodeBase64(const std::string& text) {
  std::string out;
  unsigned value = 0;
  int bits = 0;
  for (char c : text) {
    int digit;
    if (c >= 'A' && c <= 'Z') digit = c - 'A';
    else if (c >= 'a' && c <= 'z') digit = c - 'a' + 26;
    else if (c >= '0' && c <= '9') digit = c - '0' + 52;
    else if (c == '+') digit = 62;
    else if (c == '/') digit = 63;
    else continue;  // padding, line breaks
    value = (value << 6) | static_cast<unsigned>(digit);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((value >> bits) & 0xFF));
    }
  }
  return out;
}

class HeadlessChromium {
 public:
  ~HeadlessChromium() {
    if (socket_ >= 0) {
      std::string ignored;
      nlohmann::json result;
      Call("Browser.close", nlohmann::json::object(), &result, &ignored, 5.0);
      ::close(socket_);
    }
    EndProcessGroup(pid_, 10.0);
  }

  // Starts the browser on a fresh profile in profile_dir and connects to its
  // page. Root (CI) needs --no-sandbox.
  bool Launch(const std::string& chromium, const std::string& profile_dir, int width, int height,
              double timeout_s, std::string* error) {
    ::mkdir(profile_dir.c_str(), 0700);
    const std::string port_file = profile_dir + "/DevToolsActivePort";
    std::remove(port_file.c_str());
    pid_ = Spawn({chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                  "--no-first-run", "--no-default-browser-check", "--disable-extensions",
                  "--remote-debugging-port=0", "--user-data-dir=" + profile_dir,
                  "--window-size=" + std::to_string(width) + "," + std::to_string(height), "about:blank"},
                 profile_dir + "/chromium.log");
    if (pid_ < 0) {
      *error = "cannot start " + chromium;
      return false;
    }
    // Chromium writes its DevTools port, then the browser's path, to this file.
    int port = 0;
    if (!WaitFor([&] {
          std::ifstream in(port_file);
          return static_cast<bool>(in >> port) && port > 0;
        }, timeout_s)) {
      *error = "chromium wrote no " + port_file + " within " + std::to_string(timeout_s) +
               " s; its log: " + ReadFile(profile_dir + "/chromium.log");
      return false;
    }
    std::string page_path;
    WaitFor([&] {
      httplib::Client client("127.0.0.1", port);
      const httplib::Result list = client.Get("/json/list");
      if (!list || list->status != 200) return false;
      for (const nlohmann::json& target : nlohmann::json::parse(list->body)) {
        if (target.value("type", "") != "page") continue;
        const std::string url = target.value("webSocketDebuggerUrl", "");
        const size_t path = url.find("/devtools/");
        if (path != std::string::npos) page_path = url.substr(path);
      }
      return !page_path.empty();
    }, timeout_s);
    if (page_path.empty()) {
      *error = "chromium lists no page target on port " + std::to_string(port);
      return false;
    }
    return Connect(port, page_path, error);
  }

  // Sends a command to the page and waits for its answer (events between are
  // skipped). False with *error on a protocol error or a timeout.
  bool Call(const std::string& method, const nlohmann::json& params, nlohmann::json* result,
            std::string* error, double timeout_s = 30.0) {
    const int id = ++last_id_;
    const nlohmann::json message = {{"id", id}, {"method", method}, {"params", params}};
    if (!SendText(message.dump())) {
      *error = method + ": the DevTools connection is closed";
      return false;
    }
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(timeout_s));
    while (std::chrono::steady_clock::now() < deadline) {
      std::string text;
      if (!ReceiveText(deadline, &text)) break;
      const nlohmann::json reply = nlohmann::json::parse(text, nullptr, false);
      if (!reply.is_object() || reply.value("id", -1) != id) continue;
      if (reply.contains("error")) {
        *error = method + ": " + reply["error"].dump();
        return false;
      }
      *result = reply.value("result", nlohmann::json::object());
      return true;
    }
    *error = method + ": no answer within " + std::to_string(timeout_s) + " s";
    return false;
  }

  // The value of a JavaScript expression in the page (JSON-serialisable).
  bool Evaluate(const std::string& expression, nlohmann::json* value, std::string* error) {
    nlohmann::json result;
    if (!Call("Runtime.evaluate", {{"expression", expression}, {"returnByValue", true}}, &result, error)) {
      return false;
    }
    if (result.contains("exceptionDetails")) {
      *error = "Runtime.evaluate: " + result["exceptionDetails"].dump();
      return false;
    }
    *value = result["result"].value("value", nlohmann::json());
    return true;
  }

 private:
  bool Connect(int port, const std::string& path, std::string* error) {
    socket_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<uint16_t>(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(socket_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) {
      *error = "cannot connect to DevTools on port " + std::to_string(port);
      return false;
    }
    const std::string request = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                                "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                                "Sec-WebSocket-Key: bW9jYXAtbGl2ZS12aWV3IQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
    if (!SendAll(request)) {
      *error = "DevTools: cannot send the WebSocket handshake";
      return false;
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    std::string head;
    char c;
    while (head.size() < 4 || head.compare(head.size() - 4, 4, "\r\n\r\n") != 0) {
      if (!ReadExact(&c, 1, deadline)) {
        *error = "DevTools: no WebSocket handshake answer";
        return false;
      }
      head.push_back(c);
    }
    if (head.find(" 101 ") == std::string::npos) {
      *error = "DevTools refused the WebSocket: " + head;
      return false;
    }
    return true;
  }

  bool SendAll(const std::string& bytes) {
    for (size_t done = 0; done < bytes.size();) {
      const ssize_t n = ::send(socket_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return false;
      done += static_cast<size_t>(n);
    }
    return true;
  }

  bool ReadExact(char* out, size_t size, std::chrono::steady_clock::time_point deadline) {
    for (size_t done = 0; done < size;) {
      const auto left_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                               deadline - std::chrono::steady_clock::now()).count();
      if (left_ms <= 0) return false;
      pollfd fd{socket_, POLLIN, 0};
      if (::poll(&fd, 1, static_cast<int>(left_ms)) <= 0) return false;
      const ssize_t n = ::recv(socket_, out + done, size - done, 0);
      if (n <= 0) return false;
      done += static_cast<size_t>(n);
    }
    return true;
  }

  // One frame to the server: FIN, the opcode, the length, a mask (clients mask).
  bool SendFrame(int opcode, const std::string& payload) {
    std::string frame(1, static_cast<char>(0x80 | opcode));
    const size_t size = payload.size();
    if (size < 126) {
      frame.push_back(static_cast<char>(0x80 | size));
    } else if (size < 65536) {
      frame.push_back(static_cast<char>(0x80 | 126));
      for (int shift = 8; shift >= 0; shift -= 8) frame.push_back(static_cast<char>((size >> shift) & 0xFF));
    } else {
      frame.push_back(static_cast<char>(0x80 | 127));
      for (int shift = 56; shift >= 0; shift -= 8) frame.push_back(static_cast<char>((size >> shift) & 0xFF));
    }
    const char mask[4] = {0x12, 0x34, 0x56, 0x78};
    frame.append(mask, 4);
    for (size_t i = 0; i < size; ++i) frame.push_back(static_cast<char>(payload[i] ^ mask[i % 4]));
    return SendAll(frame);
  }
  bool SendText(const std::string& text) { return SendFrame(0x1, text); }

  // The next whole text message (fragments joined; pings answered).
  bool ReceiveText(std::chrono::steady_clock::time_point deadline, std::string* text) {
    text->clear();
    while (true) {
      unsigned char head[2];
      if (!ReadExact(reinterpret_cast<char*>(head), 2, deadline)) return false;
      const int opcode = head[0] & 0x0F;
      uint64_t size = head[1] & 0x7F;
      const int extra = size == 126 ? 2 : size == 127 ? 8 : 0;
      if (extra > 0) {
        unsigned char bytes[8];
        if (!ReadExact(reinterpret_cast<char*>(bytes), static_cast<size_t>(extra), deadline)) return false;
        size = 0;
        for (int i = 0; i < extra; ++i) size = (size << 8) | bytes[i];
      }
      char mask[4] = {0, 0, 0, 0};
      const bool masked = (head[1] & 0x80) != 0;
      if (masked && !ReadExact(mask, 4, deadline)) return false;
      std::string payload(static_cast<size_t>(size), '\0');
      if (size > 0 && !ReadExact(&payload[0], payload.size(), deadline)) return false;
      if (masked) {
        for (size_t i = 0; i < payload.size(); ++i) payload[i] = static_cast<char>(payload[i] ^ mask[i % 4]);
      }
      if (opcode == 0x8) return false;  // close
      if (opcode == 0x9) {
        SendFrame(0xA, payload);  // pong
        continue;
      }
      if (opcode == 0x1 || opcode == 0x0) {
        text->append(payload);
        if ((head[0] & 0x80) != 0) return true;
      }
    }
  }

  pid_t pid_ = -1;
  int socket_ = -1;
  int last_id_ = 0;
};

}  // namespace testing_util
}  // namespace mocap
