#include "mocap/io/frame_source.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <istream>
#include <ostream>

#include "mocap/io/natnet_source.h"
#include "mocap/io/qtm_source.h"

#include <poll.h>
#include <unistd.h>

namespace mocap {
namespace {

constexpr size_t kReadChunkBytes = 65536;

bool IsBlank(const std::string& line) {
  return line.find_first_not_of(" \t\r\n") == std::string::npos;
}

void StripCarriageReturn(std::string* line) {
  if (!line->empty() && line->back() == '\r') line->pop_back();
}

}  // namespace

bool FrameSourceOptions::IsValid(std::string* error) const {
  if (labels.empty() && body_prefix.empty()) {
    *error = "frame source: give the body's marker labels (--markers) or a body prefix "
             "(--body_prefix)";
    return false;
  }
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i].empty()) {
      *error = "frame source: marker label " + std::to_string(i) + " is empty";
      return false;
    }
    for (size_t j = 0; j < i; ++j) {
      if (labels[j] == labels[i]) {
        *error = "frame source: marker label '" + labels[i] + "' is named twice";
        return false;
      }
    }
  }
  return true;
}

FrameSource::FrameSource(FrameSourceOptions options)
    : options_(std::move(options)), labels_(options_.labels) {}

bool FrameSource::Poll(double timeout_s, std::vector<Frame>* frames, std::string* error) {
  std::vector<std::string> messages;
  if (!ReadMessages(timeout_s, &messages, error)) return false;
  for (const std::string& message : messages) HandleMessage(message, frames);
  return true;
}

void FrameSource::HandleMessage(const std::string& message, std::vector<Frame>* frames) {
  ++stats_.messages;
  if (labels_.empty()) {
    // Learn the body from the first message that names markers "PREFIX:*".
    std::string full_prefix = options_.body_prefix;
    if (full_prefix.empty() || full_prefix.back() != ':') full_prefix += ':';
    std::vector<std::string> all_labels;
    std::vector<std::string> candidate;
    std::string ignored;
    if (WireMarkerLabels(message, &all_labels, &ignored)) {
      for (const std::string& label : all_labels) {
        if (label.compare(0, full_prefix.size(), full_prefix) == 0) candidate.push_back(label);
      }
    }
    Frame unused;
    if (!candidate.empty() &&
        ParseWireFrame(message, candidate, &unused, nullptr, nullptr, nullptr)) {
      labels_ = std::move(candidate);
      if (options_.log != nullptr) {
        *options_.log << name() << ": body '" << options_.body_prefix << "' has "
                      << labels_.size() << " markers:";
        for (const std::string& label : labels_) *options_.log << " " << label;
        *options_.log << "\n";
      }
    } else if (candidate.empty()) {
      if (ParseWireFrame(message, {}, &unused, nullptr, nullptr, nullptr)) {
        ++stats_.before_body_known;
        if (!logged_no_body_ && options_.log != nullptr) {
          *options_.log << name() << ": waiting for a message with markers '" << full_prefix
                        << "*'; messages without them are dropped and counted\n";
          logged_no_body_ = true;
        }
        return;
      }
    }
    // Otherwise malformed: classified and counted below.
  }
  Frame frame;
  WireFrameInfo info;
  WireErrorKind kind = WireErrorKind::kNotJson;
  std::string parse_error;
  if (!ParseWireFrame(message, labels_, &frame, &info, &kind, &parse_error)) {
    const int k = static_cast<int>(kind);
    ++stats_.malformed;
    ++stats_.malformed_by_kind[k];
    if (!logged_kind_[k] && options_.log != nullptr) {
      std::string excerpt = message.substr(0, 80);
      for (char& c : excerpt) {
        if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
      }
      *options_.log << name() << ": malformed message " << stats_.messages << " ("
                    << ToString(kind) << "): " << parse_error << "; message starts '" << excerpt
                    << "'; further " << ToString(kind)
                    << " messages are counted, not logged\n";
      logged_kind_[k] = true;
    }
    return;
  }
  stats_.unknown_labels += info.unknown_labels;
  if (info.unknown_labels > 0 && !logged_unknown_label_ && options_.log != nullptr) {
    *options_.log << name() << ": message " << stats_.messages << " names marker '"
                  << info.first_unknown_label
                  << "' that is not a marker of the body; such labels are ignored and counted\n";
    logged_unknown_label_ = true;
  }
  planar_ = planar_ || info.planar;
  ++stats_.frames;
  frames->push_back(std::move(frame));
}

void FrameSource::CountProtocolError(const std::string& kind, const std::string& message) {
  ++stats_.protocol_errors_total;
  for (auto& [name, count] : stats_.protocol_errors) {
    if (name == kind) {
      ++count;
      return;
    }
  }
  stats_.protocol_errors.emplace_back(kind, 1);
  if (options_.log != nullptr) {
    *options_.log << name() << ": " << kind << ": " << message << "; further " << kind
                  << " faults are counted, not logged\n";
  }
}

bool UdpFrameSource::Bind(const UdpEndpoint& endpoint, std::string* error) {
  if (!receiver_.Bind(endpoint, error)) return false;
  name_ = "udp://" + endpoint.host + ":" + std::to_string(receiver_.port());
  return true;
}

bool UdpFrameSource::ReadMessages(double timeout_s, std::vector<std::string>* messages,
                                  std::string* error) {
  double wait_s = timeout_s;
  // Drain what is queued, but cap one call so a flood cannot starve the ticks.
  for (int i = 0; i < 100000; ++i) {
    std::string datagram;
    bool received = false;
    if (!receiver_.Receive(wait_s, &datagram, &received, error)) {
      *error = name_ + ": " + *error;
      return false;
    }
    if (!received) break;
    messages->push_back(std::move(datagram));
    wait_s = 0.0;
  }
  return true;
}

FdLineFrameSource::FdLineFrameSource(FrameSourceOptions options, int fd, std::string name)
    : FrameSource(std::move(options)), fd_(fd), name_(std::move(name)) {}

void FdLineFrameSource::SplitLines(std::vector<std::string>* messages) {
  size_t start = 0;
  while (true) {
    const size_t newline = buffer_.find('\n', start);
    if (newline == std::string::npos) break;
    std::string line = buffer_.substr(start, newline - start);
    start = newline + 1;
    if (discarding_long_line_) {
      discarding_long_line_ = false;  // the rest of an over-long line
      continue;
    }
    StripCarriageReturn(&line);
    if (!IsBlank(line)) messages->push_back(std::move(line));
  }
  buffer_.erase(0, start);
  if (buffer_.size() > kMaxWireMessageBytes) {
    if (!discarding_long_line_) {
      // Reported once as too_long; the rest up to the newline is skipped.
      messages->push_back(buffer_);
      discarding_long_line_ = true;
    }
    buffer_.clear();
  }
}

bool FdLineFrameSource::ReadMessages(double timeout_s, std::vector<std::string>* messages,
                                     std::string* error) {
  if (at_end_) return true;
  int timeout_ms =
      timeout_s <= 0.0 ? 0 : static_cast<int>(std::ceil(std::min(timeout_s, 3600.0) * 1e3));
  std::vector<char> chunk(kReadChunkBytes);
  // Read until nothing more is available now (bounded, so ticks are not starved).
  for (int i = 0; i < 1024; ++i) {
    pollfd descriptor{};
    descriptor.fd = fd_;
    descriptor.events = POLLIN;
    const int ready = ::poll(&descriptor, 1, timeout_ms);
    if (ready < 0) {
      if (errno == EINTR) return true;
      *error = name_ + ": poll failed: " + std::strerror(errno);
      return false;
    }
    if (ready == 0) break;
    const ssize_t length = ::read(fd_, chunk.data(), chunk.size());
    if (length < 0) {
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) break;
      *error = name_ + ": read failed: " + std::strerror(errno);
      return false;
    }
    if (length == 0) {
      at_end_ = true;
      // A last line without a newline still counts.
      if (!discarding_long_line_) {
        StripCarriageReturn(&buffer_);
        if (!IsBlank(buffer_)) messages->push_back(buffer_);
      }
      buffer_.clear();
      break;
    }
    buffer_.append(chunk.data(), static_cast<size_t>(length));
    SplitLines(messages);
    timeout_ms = 0;
  }
  return true;
}

IstreamLineFrameSource::IstreamLineFrameSource(FrameSourceOptions options, std::istream* in,
                                               std::string name, int max_lines_per_poll)
    : FrameSource(std::move(options)),
      in_(in),
      name_(std::move(name)),
      max_lines_per_poll_(max_lines_per_poll) {}

bool IstreamLineFrameSource::ReadMessages(double timeout_s, std::vector<std::string>* messages,
                                          std::string* error) {
  if (at_end_) return true;
  int lines = 0;
  std::string line;
  while (max_lines_per_poll_ <= 0 || lines < max_lines_per_poll_) {
    if (!std::getline(*in_, line)) {
      if (in_->bad()) {
        *error = name_ + ": read failed";
        return false;
      }
      at_end_ = true;
      break;
    }
    StripCarriageReturn(&line);
    if (IsBlank(line)) continue;
    messages->push_back(line);
    ++lines;
  }
  return true;
}

bool OpenFrameSource(const std::string& input, FrameSourceOptions options,
                     std::unique_ptr<FrameSource>* source, std::string* error) {
  if (!options.IsValid(error)) return false;
  if (input == "-") {
    *source = std::make_unique<FdLineFrameSource>(std::move(options), STDIN_FILENO, "stdin");
    return true;
  }
  if (IsUdpUrl(input)) {
    UdpEndpoint endpoint;
    if (!ParseUdpUrl(input, &endpoint, error)) return false;
    auto udp = std::make_unique<UdpFrameSource>(std::move(options));
    if (!udp->Bind(endpoint, error)) return false;
    *source = std::move(udp);
    return true;
  }
  if (IsNatNetUrl(input)) {
    NatNetAddress address;
    if (!ParseNatNetUrl(input, &address, error)) return false;
    auto natnet = std::make_unique<NatNetFrameSource>(std::move(options));
    if (!natnet->Connect(address, error)) return false;
    *source = std::move(natnet);
    return true;
  }
  if (IsQtmUrl(input)) {
    QtmAddress address;
    if (!ParseQtmUrl(input, &address, error)) return false;
    auto qtm = std::make_unique<QtmFrameSource>(std::move(options));
    if (!qtm->Connect(address, error)) return false;
    *source = std::move(qtm);
    return true;
  }
  *error = "live input '" + input +
           "' is neither udp://HOST:PORT, natnet://SERVER[:PORT], qtm://HOST[:PORT] nor - (stdin)";
  return false;
}

}  // namespace mocap
