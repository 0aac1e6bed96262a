#include "mocap/serve/live_view_server.h"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>

#include <sys/socket.h>

#include <httplib.h>

#include "live_view_page.h"
#include "mocap/io/udp.h"

namespace mocap {
namespace {

using Message = std::shared_ptr<const std::string>;

// How long a stream's thread waits for messages before it looks again at the
// server's state; after kHeartbeatS without any it writes a comment line, so
// that a browser that has gone is noticed (the write fails) even when the run
// publishes nothing.
constexpr auto kQueueWait = std::chrono::milliseconds(100);
constexpr double kHeartbeatS = 10.0;
// Server threads besides one per /events stream: the page, /stats, refusals.
constexpr int kSpareThreads = 4;
// The kernel's send buffer of each connection (Linux doubles it): about a
// hundred estimates.
constexpr int kSocketSendBufferBytes = 64 * 1024;
// The browser's reconnection delay after a dropped stream (SSE `retry:`), ms.
constexpr int kRetryMs = 1000;

Message MakeMessage(std::string text) { return std::make_shared<const std::string>(std::move(text)); }

double SteadySeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

bool LiveViewOptions::IsValid(std::string* error) const {
  if (host.empty()) {
    *error = "live view: empty host";
    return false;
  }
  if (port < 0 || port > 65535) {
    *error = "live view: port " + std::to_string(port) + " is not in 0..65535";
    return false;
  }
  if (queue_messages < 1 || max_clients < 1) {
    *error = "live view: queue_messages and max_clients must be >= 1";
    return false;
  }
  if (!(write_timeout_s > 0.0) || !std::isfinite(write_timeout_s)) {
    *error = "live view: write_timeout_s must be > 0";
    return false;
  }
  return true;
}

bool ParseServeAddress(const std::string& text, LiveViewOptions* options, std::string* error) {
  if (!text.empty() && text.size() <= 5 && text.find_first_not_of("0123456789") == std::string::npos) {
    return ParseHostPort("127.0.0.1:" + text, text, "", &options->host, &options->port, error);
  }
  return ParseHostPort(text, text, "", &options->host, &options->port, error);
}

bool IsLoopbackHost(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

nlohmann::json LiveViewCounters::ToJson() const {
  nlohmann::json clients_json = nlohmann::json::array();
  for (const LiveViewClientCounters& client : clients) {
    clients_json.push_back({{"id", client.id},
                            {"remote", client.remote},
                            {"sent", client.sent},
                            {"dropped", client.dropped},
                            {"queued", client.queued}});
  }
  return {{"estimates_published", estimates_published},
          {"clients_connected", clients_connected},
          {"clients_refused", clients_refused},
          {"messages_dropped", messages_dropped},
          {"clients", std::move(clients_json)}};
}

struct LiveViewServer::Impl {
  // One /events stream. Its queue is filled by the publishing thread and
  // emptied by the stream's own server thread.
  struct Client {
    int64_t id = 0;
    std::string remote;
    std::mutex mutex;
    std::condition_variable ready;
    std::deque<Message> queue;  // guarded by mutex, as are the fields below
    bool finished = false;      // no more messages: close once the queue is written
    int64_t writing = 0;        // taken from the queue, being written
    int64_t sent = 0;
    int64_t dropped = 0;
  };

  LiveViewOptions options;
  httplib::Server http;
  std::thread listener;
  int port = -1;
  bool started = false;
  bool stopped = false;

  mutable std::mutex clients_mutex;
  std::condition_variable clients_changed;
  std::vector<std::shared_ptr<Client>> clients;  // guarded by clients_mutex, as below
  bool finished = false;
  int64_t next_client_id = 1;
  int64_t estimates_published = 0;
  int64_t clients_connected = 0;
  int64_t clients_refused = 0;
  int64_t dropped_by_gone_clients = 0;

  std::mutex stats_mutex;
  nlohmann::json stats = nlohmann::json::object();  // guarded by stats_mutex

  // Every client's queue gets the message; a full queue loses its oldest.
  void Push(const Message& message, bool last) {
    std::lock_guard<std::mutex> lock(clients_mutex);
    if (finished) return;
    for (const std::shared_ptr<Client>& client : clients) {
      std::lock_guard<std::mutex> client_lock(client->mutex);
      if (client->queue.size() >= static_cast<size_t>(options.queue_messages)) {
        client->queue.pop_front();
        ++client->dropped;
      }
      client->queue.push_back(message);
      client->finished = client->finished || last;
      client->ready.notify_one();
    }
    finished = last;
  }

  std::shared_ptr<Client> AddClient(const httplib::Request& request) {
    std::lock_guard<std::mutex> lock(clients_mutex);
    if (static_cast<int>(clients.size()) >= options.max_clients) {
      ++clients_refused;
      return nullptr;
    }
    auto client = std::make_shared<Client>();
    client->id = next_client_id++;
    client->remote = request.remote_addr + ":" + std::to_string(request.remote_port);
    client->queue.push_back(MakeMessage("retry: " + std::to_string(kRetryMs) + "\n\n"));
    // A run already over: the stream says so and closes.
    if (finished) {
      client->queue.push_back(MakeMessage("event: end\ndata: {}\n\n"));
      client->finished = true;
    }
    clients.push_back(client);
    ++clients_connected;
    return client;
  }

  void RemoveClient(const std::shared_ptr<Client>& client) {
    std::lock_guard<std::mutex> lock(clients_mutex);
    for (size_t i = 0; i < clients.size(); ++i) {
      if (clients[i] != client) continue;
      {
        std::lock_guard<std::mutex> client_lock(client->mutex);
        dropped_by_gone_clients += client->dropped;
      }
      clients.erase(clients.begin() + static_cast<std::ptrdiff_t>(i));
      break;
    }
    clients_changed.notify_all();
  }

  // The stream's thread: waits a little for messages and writes what is
  // queued. False (the stream is closed) when a write fails, which includes a
  // socket that stays full for the write timeout.
  static bool WriteQueued(Client& client, double* last_write_s, httplib::DataSink& sink) {
    std::deque<Message> batch;
    bool finished = false;
    {
      std::unique_lock<std::mutex> lock(client.mutex);
      client.ready.wait_for(lock, kQueueWait, [&] { return !client.queue.empty() || client.finished; });
      batch.swap(client.queue);
      client.writing = static_cast<int64_t>(batch.size());
      finished = client.finished;
    }
    const double now_s = SteadySeconds();
    if (batch.empty() && !finished && now_s - *last_write_s > kHeartbeatS) {
      batch.push_back(MakeMessage(":\n\n"));
    }
    int64_t written = 0;
    bool ok = true;
    for (const Message& message : batch) {
      if (!sink.write(message->data(), message->size())) {
        ok = false;
        break;
      }
      ++written;
    }
    if (!batch.empty()) *last_write_s = now_s;
    {
      std::lock_guard<std::mutex> lock(client.mutex);
      client.sent += written;
      client.writing = 0;
      finished = client.finished && client.queue.empty();
    }
    if (ok && finished) sink.done();
    return ok;
  }

  LiveViewCounters Counters() const {
    LiveViewCounters out;
    std::lock_guard<std::mutex> lock(clients_mutex);
    out.estimates_published = estimates_published;
    out.clients_connected = clients_connected;
    out.clients_refused = clients_refused;
    out.messages_dropped = dropped_by_gone_clients;
    for (const std::shared_ptr<Client>& client : clients) {
      std::lock_guard<std::mutex> client_lock(client->mutex);
      out.clients.push_back({client->id, client->remote, client->sent, client->dropped,
                             static_cast<int64_t>(client->queue.size()) + client->writing});
      out.messages_dropped += client->dropped;
    }
    return out;
  }

  void SetUpRoutes() {
    http.Get("/", [](const httplib::Request&, httplib::Response& response) {
      response.set_header("Cache-Control", "no-store");
      response.set_content(kLiveViewPageHtml, kLiveViewPageHtmlBytes, "text/html; charset=utf-8");
    });
    http.Get("/stats", [this](const httplib::Request&, httplib::Response& response) {
      nlohmann::json body;
      {
        std::lock_guard<std::mutex> lock(stats_mutex);
        body = stats;
      }
      body["serve"] = Counters().ToJson();
      response.set_header("Cache-Control", "no-store");
      response.set_content(body.dump() + "\n", "application/json");
    });
    http.Get("/events", [this](const httplib::Request& request, httplib::Response& response) {
      std::shared_ptr<Client> client = AddClient(request);
      if (client == nullptr) {
        response.status = 503;
        response.set_content("too many /events streams open (at most " +
                                 std::to_string(options.max_clients) + ")\n",
                             "text/plain");
        return;
      }
      response.set_header("Cache-Control", "no-store");
      auto last_write_s = std::make_shared<double>(SteadySeconds());
      response.set_chunked_content_provider(
          "text/event-stream",
          [client, last_write_s](size_t /*offset*/, httplib::DataSink& sink) {
            return WriteQueued(*client, last_write_s.get(), sink);
          },
          [this, client](bool /*success*/) { RemoveClient(client); });
    });
  }
};

LiveViewServer::LiveViewServer() : impl_(std::make_unique<Impl>()) {}

LiveViewServer::~LiveViewServer() { Stop(); }

bool LiveViewServer::Start(const LiveViewOptions& options, std::string* error) {
  if (impl_->started) {
    *error = "live view: already started";
    return false;
  }
  if (!options.IsValid(error)) return false;
  impl_->options = options;
  httplib::Server& http = impl_->http;
  // One thread per /events stream and a few for the rest; short keep-alive so
  // that Stop does not wait long for idle connections.
  const size_t threads = static_cast<size_t>(options.max_clients + kSpareThreads);
  http.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  const auto timeout_us = static_cast<int64_t>(std::llround(options.write_timeout_s * 1e6));
  http.set_write_timeout(static_cast<time_t>(timeout_us / 1000000), static_cast<time_t>(timeout_us % 1000000));
  http.set_keep_alive_timeout(1);
  // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, with which a second
  // server on the same port binds too and silently shares its connections.
  // A fixed send buffer, which the connections inherit: the kernel would grow
  // it to megabytes (minutes of stale estimates) for a browser that lags, where
  // its queue drops the oldest instead.
  http.set_socket_options([](int sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    const int send_buffer_bytes = kSocketSendBufferBytes;
    ::setsockopt(sock, SOL_SOCKET, SO_SNDBUF, &send_buffer_bytes, sizeof(send_buffer_bytes));
  });
  impl_->SetUpRoutes();
  // A browser that goes away mid-write must not end the process.
  std::signal(SIGPIPE, SIG_IGN);
  errno = 0;
  const int port = options.port == 0 ? http.bind_to_any_port(options.host)
                                     : (http.bind_to_port(options.host, options.port) ? options.port : -1);
  if (port < 0) {
    *error = "cannot listen on " + options.host + ":" + std::to_string(options.port) +
             (errno != 0 ? std::string(" (") + std::strerror(errno) + ")" : std::string()) +
             ": is the port in use, or the host not an address of this machine?";
    return false;
  }
  impl_->port = port;
  impl_->started = true;
  impl_->listener = std::thread([this] { impl_->http.listen_after_bind(); });
  // Stop() before the listener runs would not stop it: wait until it does.
  for (int waited_ms = 0; !http.is_running() && waited_ms < 5000; ++waited_ms) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

int LiveViewServer::port() const { return impl_->port; }

std::string LiveViewServer::url() const {
  const std::string& host = impl_->options.host;
  const bool ipv6 = host.find(':') != std::string::npos;
  return "http://" + (ipv6 ? "[" + host + "]" : host) + ":" + std::to_string(impl_->port) + "/";
}

void LiveViewServer::PublishEstimate(const std::string& json) {
  {
    std::lock_guard<std::mutex> lock(impl_->clients_mutex);
    ++impl_->estimates_published;
  }
  impl_->Push(MakeMessage("data: " + json + "\n\n"), /*last=*/false);
}

void LiveViewServer::PublishStats(const nlohmann::json& stats) {
  nlohmann::json event = stats;
  event["serve"] = impl_->Counters().ToJson();
  impl_->Push(MakeMessage("event: stats\ndata: " + event.dump() + "\n\n"), /*last=*/false);
  std::lock_guard<std::mutex> lock(impl_->stats_mutex);
  impl_->stats = stats;
}

void LiveViewServer::Finish() { impl_->Push(MakeMessage("event: end\ndata: {}\n\n"), /*last=*/true); }

void LiveViewServer::Stop() {
  if (!impl_->started || impl_->stopped) return;
  impl_->stopped = true;
  Finish();
  {
    // The streams close once their queues are written, or after the write
    // timeout for a client that does not read.
    std::unique_lock<std::mutex> lock(impl_->clients_mutex);
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration<double>(impl_->options.write_timeout_s + 0.5);
    impl_->clients_changed.wait_until(lock, deadline, [this] { return impl_->clients.empty(); });
  }
  impl_->http.stop();
  if (impl_->listener.joinable()) impl_->listener.join();
}

LiveViewCounters LiveViewServer::counters() const { return impl_->Counters(); }

}  // namespace mocap
