// The browser view of a run (mocap_estimator --serve=HOST:PORT): an HTTP
// server on threads of its own with
//   GET /        the page: HTML and JavaScript built into the binary, nothing
//                fetched from elsewhere;
//   GET /events  Server-Sent Events: every estimate as an unnamed event whose
//                data is its live JSON (docs/wire_format.md), the statistics as
//                `event: stats`, and `event: end` when the run is over;
//   GET /stats   the statistics so far, as JSON.
//
// Threads: the estimator's thread only calls the Publish* methods. Each pushes
// the message into every client's bounded queue (when a queue is full its
// oldest message is dropped and counted) and returns; it never waits for a
// socket. Each /events client has a server thread of its own that moves its
// queue to its socket; a client whose socket accepts nothing for
// write_timeout_s is disconnected. A slow or vanished browser therefore never
// delays a tick.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mocap {

struct LiveViewOptions {
  std::string host = "127.0.0.1";  // the address to listen on (loopback unless asked)
  int port = 0;                    // 0: a free port chosen by the system (LiveViewServer::port())
  // Per /events client: messages held for a client that lags (and at most as
  // many more taken out by its thread, being written).
  int queue_messages = 256;
  int max_clients = 8;             // /events streams at once; more are refused (503)
  double write_timeout_s = 1.0;    // a client whose socket takes nothing this long is dropped

  bool IsValid(std::string* error) const;
};

// --serve: "HOST:PORT" (an IPv6 host in brackets), or "PORT" alone for
// 127.0.0.1:PORT. PORT 0 asks for any free port. False with *error naming the
// part at fault.
bool ParseServeAddress(const std::string& text, LiveViewOptions* options, std::string* error);

// True for 127.0.0.0/8, ::1 and localhost.
bool IsLoopbackHost(const std::string& host);

// One /events client, as GET /stats lists it.
struct LiveViewClientCounters {
  int64_t id = 0;
  std::string remote;    // address:port of the browser
  int64_t sent = 0;      // messages written to its socket
  int64_t dropped = 0;   // messages dropped from its full queue (the oldest first)
  int64_t queued = 0;    // messages waiting in its queue or being written
};

struct LiveViewCounters {
  int64_t estimates_published = 0;  // PublishEstimate calls
  int64_t clients_connected = 0;    // /events streams accepted since the start
  int64_t clients_refused = 0;      // /events requests over max_clients
  int64_t messages_dropped = 0;     // over every client, the ones gone included
  std::vector<LiveViewClientCounters> clients;  // the streams open now

  nlohmann::json ToJson() const;
};

class LiveViewServer {
 public:
  LiveViewServer();
  ~LiveViewServer();  // Stop()
  LiveViewServer(const LiveViewServer&) = delete;
  LiveViewServer& operator=(const LiveViewServer&) = delete;

  // Listens on options.host:port and serves on its own threads. False with
  // *error when the options are not valid or the address cannot be bound.
  bool Start(const LiveViewOptions& options, std::string* error);
  int port() const;         // the port bound (the chosen one when options.port was 0)
  std::string url() const;  // http://HOST:PORT/

  // The estimator's thread. `json` is one estimate's live JSON (one line).
  void PublishEstimate(const std::string& json);
  // The statistics so far: GET /stats serves them (with "serve": the
  // counters above), and every client gets them as `event: stats`.
  void PublishStats(const nlohmann::json& stats);
  // The run is over: every client gets `event: end` after what it has queued;
  // its stream then closes. Nothing is published after this.
  void Finish();

  // Finish(), then waits (at most write_timeout_s and a little more) for the
  // streams to close, and stops listening. Idempotent.
  void Stop();

  LiveViewCounters counters() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mocap
