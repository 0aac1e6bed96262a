#include "mocap/io/atomic_file.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <utility>

#include <unistd.h>

namespace mocap {

AtomicFileWriter::AtomicFileWriter(std::string path)
    : path_(std::move(path)), temp_path_(path_ + ".tmp." + std::to_string(::getpid())) {}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) {
    if (stream_.is_open()) stream_.close();
    std::remove(temp_path_.c_str());
  }
}

bool AtomicFileWriter::Open(std::string* error) {
  stream_.open(temp_path_, std::ios::binary | std::ios::trunc);
  if (!stream_) {
    *error = "cannot create '" + temp_path_ + "' (for '" + path_ + "'): " + std::strerror(errno);
    return false;
  }
  return true;
}

bool AtomicFileWriter::Commit(std::string* error) {
  stream_.flush();
  const bool write_ok = static_cast<bool>(stream_);
  stream_.close();
  if (!write_ok || stream_.fail()) {
    *error = "write to '" + temp_path_ + "' failed (disk full?); '" + path_ + "' left unchanged";
    std::remove(temp_path_.c_str());
    return false;
  }
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    *error = "cannot rename '" + temp_path_ + "' to '" + path_ + "': " + std::strerror(errno);
    std::remove(temp_path_.c_str());
    return false;
  }
  committed_ = true;
  return true;
}

}  // namespace mocap
