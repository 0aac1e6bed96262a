// Sources of live frames in the wire format (mocap/io/wire_format.h): UDP
// datagrams, lines on a file descriptor (stdin, "-"), lines on an istream.
// Each Poll returns the frames available now (waiting at most a timeout).
// Malformed messages are counted by kind and the first of each kind is logged;
// they are never fatal.
#pragma once

#include <array>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"

namespace mocap {

struct FrameSourceStats {
  int64_t messages = 0;   // datagrams or non-empty lines received
  int64_t frames = 0;     // well-formed frames delivered
  int64_t malformed = 0;  // messages rejected (sum of malformed_by_kind)
  std::array<int64_t, kNumWireErrorKinds> malformed_by_kind{};
  int64_t unknown_labels = 0;     // marker labels not of the body, summed over frames
  int64_t before_body_known = 0;  // messages dropped while waiting to learn a body's labels
  // Faults of a binary protocol under the messages (NatNet, QTM packets), by kind
  // in order of first occurrence; their sum in protocol_errors_total.
  std::vector<std::pair<std::string, int64_t>> protocol_errors;
  int64_t protocol_errors_total = 0;
};

struct FrameSourceOptions {
  // The body's marker labels, in the body's order. When empty, body_prefix
  // must be set: the labels are then those named "PREFIX:*" in the first
  // message that has any (in that message's order); messages before it are
  // dropped and counted (before_body_known).
  std::vector<std::string> labels;
  std::string body_prefix;
  // Where the first malformed message of each kind (and the first unknown
  // label) is reported; nullptr = silent.
  std::ostream* log = nullptr;

  bool IsValid(std::string* error) const;
};

class FrameSource {
 public:
  explicit FrameSource(FrameSourceOptions options);
  virtual ~FrameSource() = default;
  FrameSource(const FrameSource&) = delete;
  FrameSource& operator=(const FrameSource&) = delete;

  // Waits at most timeout_s (0 = no wait) for input, then appends to *frames
  // every frame that is available without waiting further. False with *error
  // on an I/O error (not on malformed input, which is counted).
  bool Poll(double timeout_s, std::vector<Frame>* frames, std::string* error);
  // True once the input has ended (end of file on a line source; never for UDP).
  virtual bool AtEnd() const = 0;
  // Where the frames come from ("udp://127.0.0.1:9000", "stdin", ...).
  virtual std::string name() const = 0;

  const FrameSourceStats& stats() const { return stats_; }
  bool labels_known() const { return !labels_.empty(); }
  const std::vector<std::string>& labels() const { return labels_; }
  // True when a frame so far sent a marker as [x, y].
  bool planar() const { return planar_; }

 protected:
  // Counts a fault of the protocol under the messages by kind; the first of
  // each kind is logged with its message.
  void CountProtocolError(const std::string& kind, const std::string& message);
  std::ostream* log() const { return options_.log; }
  // Waits at most timeout_s for the first message, then appends every message
  // available without waiting.
  virtual bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                            std::string* error) = 0;

 private:
  void HandleMessage(const std::string& message, std::vector<Frame>* frames);

  FrameSourceOptions options_;
  std::vector<std::string> labels_;
  FrameSourceStats stats_;
  std::array<bool, kNumWireErrorKinds> logged_kind_{};
  bool logged_unknown_label_ = false;
  bool logged_no_body_ = false;
  bool planar_ = false;
};

// Frames from UDP datagrams, one message per datagram.
class UdpFrameSource : public FrameSource {
 public:
  explicit UdpFrameSource(FrameSourceOptions options) : FrameSource(std::move(options)) {}
  // Binds the address (port 0: any free port, see port()).
  bool Bind(const UdpEndpoint& endpoint, std::string* error);
  int port() const { return receiver_.port(); }
  bool AtEnd() const override { return false; }
  std::string name() const override { return name_; }

 protected:
  bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                    std::string* error) override;

 private:
  UdpReceiver receiver_;
  std::string name_ = "udp";
};

// Frames from lines on a file descriptor (stdin is 0), read with poll() and
// read(), so Poll never blocks longer than its timeout. Lines longer than
// kMaxWireMessageBytes are rejected (too_long).
class FdLineFrameSource : public FrameSource {
 public:
  FdLineFrameSource(FrameSourceOptions options, int fd, std::string name);
  bool AtEnd() const override { return at_end_; }
  std::string name() const override { return name_; }

 protected:
  bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                    std::string* error) override;

 private:
  void SplitLines(std::vector<std::string>* messages);

  int fd_;
  std::string name_;
  std::string buffer_;
  bool discarding_long_line_ = false;
  bool at_end_ = false;
};

// Frames from lines on an istream (std::getline blocks; for files, pipes in
// tests and string streams). Each Poll reads at most max_lines_per_poll lines
// (0 = until end of stream).
class IstreamLineFrameSource : public FrameSource {
 public:
  IstreamLineFrameSource(FrameSourceOptions options, std::istream* in, std::string name,
                         int max_lines_per_poll = 0);
  bool AtEnd() const override { return at_end_; }
  std::string name() const override { return name_; }

 protected:
  bool ReadMessages(double timeout_s, std::vector<std::string>* messages,
                    std::string* error) override;

 private:
  std::istream* in_;
  std::string name_;
  int max_lines_per_poll_;
  bool at_end_ = false;
};

// The source for --input: "udp://HOST:PORT" (bound), "natnet://SERVER[:PORT]"
// (connected, mocap/io/natnet_source.h), "qtm://HOST[:PORT]" (connecting,
// mocap/io/qtm_source.h) or "-" (stdin). Any other text is an
// error naming the accepted forms.
bool OpenFrameSource(const std::string& input, FrameSourceOptions options,
                     std::unique_ptr<FrameSource>* source, std::string* error);

}  // namespace mocap
