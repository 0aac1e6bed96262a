// An output file that appears whole or not at all: the content goes to a
// temporary file beside the target, which Commit() renames over the target.
// Destroying an uncommitted writer removes the temporary file.
#pragma once

#include <fstream>
#include <string>

namespace mocap {

class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(std::string path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  // False (with *error) when the temporary file cannot be created.
  bool Open(std::string* error);
  std::ofstream& stream() { return stream_; }
  // Flushes, checks for write errors and renames into place.
  bool Commit(std::string* error);

 private:
  std::string path_;
  std::string temp_path_;
  std::ofstream stream_;
  bool committed_ = false;
};

}  // namespace mocap
