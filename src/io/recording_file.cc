#include "mocap/io/recording_file.h"

#include <cctype>

#include "mocap/io/c3d.h"
#include "mocap/io/marker_csv.h"

namespace mocap {
namespace {

enum class FileFormat { kUnknown, kC3d, kCsv };

// The extension after the last '.' of the file name, lower-cased ("" if none).
std::string LowerExtension(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string extension = path.substr(dot + 1);
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return extension;
}

FileFormat FormatOf(const std::string& path) {
  const std::string extension = LowerExtension(path);
  if (extension == "c3d") return FileFormat::kC3d;
  if (extension == "csv") return FileFormat::kCsv;
  return FileFormat::kUnknown;
}

std::string UnknownFormatError(const std::string& path) {
  const std::string extension = LowerExtension(path);
  return "'" + path + "': unknown file type " +
         (extension.empty() ? std::string("(no extension)") : "'." + extension + "'") +
         "; expected .c3d (C3D) or .csv (marker CSV)";
}

}  // namespace

bool ReadRecording(const std::string& path, Recording* recording, std::string* error) {
  switch (FormatOf(path)) {
    case FileFormat::kC3d:
      return ReadC3d(path, recording, error);
    case FileFormat::kCsv:
      return ReadMarkerCsv(path, recording, error);
    case FileFormat::kUnknown:
      break;
  }
  *error = UnknownFormatError(path);
  return false;
}

bool WriteRecording(const Recording& recording, const std::string& path, std::string* error) {
  switch (FormatOf(path)) {
    case FileFormat::kC3d:
      return WriteC3d(recording, path, C3dWriteOptions(), error);
    case FileFormat::kCsv:
      return WriteMarkerCsv(recording, path, error);
    case FileFormat::kUnknown:
      break;
  }
  *error = UnknownFormatError(path);
  return false;
}

void PrintReadWarnings(const std::vector<std::string>& warnings, const std::string& tool,
                       std::FILE* log) {
  for (const std::string& warning : warnings) {
    std::fprintf(log, "%s: warning: %s\n", tool.c_str(), warning.c_str());
  }
}

}  // namespace mocap
