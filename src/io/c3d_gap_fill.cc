#include "mocap/io/c3d_gap_fill.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <set>
#include <utility>

#include <glog/logging.h>

#include "mocap/io/atomic_file.h"
#include "mocap/io/c3d.h"

namespace mocap {
namespace {

std::string SampleName(const std::string& name, const Recording& recording, const C3dSampleFill& fill) {
  std::string text = name + ": fill of frame " + std::to_string(fill.frame) + ", point " +
                     std::to_string(fill.point);
  if (fill.point >= 0 && fill.point < recording.num_markers()) {
    text += " ('" + recording.labels()[static_cast<size_t>(fill.point)] + "')";
  }
  return text;
}

}  // namespace

bool GapFillC3dBytes(const std::vector<uint8_t>& input, const std::string& name,
                     const std::vector<C3dSampleFill>& fills, std::vector<uint8_t>* output,
                     C3dGapFillResult* result, std::string* error) {
  CHECK(output != nullptr && result != nullptr && error != nullptr);
  *result = C3dGapFillResult();
  Recording recording;
  C3dFileInfo info;
  if (!ReadC3dFromMemory(input.data(), input.size(), name, &recording, &info, error)) return false;
  std::set<std::pair<int, int>> done;
  for (const C3dSampleFill& fill : fills) {
    if (fill.frame < 0 || fill.frame >= recording.num_frames() || fill.point < 0 ||
        fill.point >= recording.num_markers()) {
      *error = SampleName(name, recording, fill) + ": out of range (" +
               std::to_string(recording.num_frames()) + " frames, " +
               std::to_string(recording.num_markers()) + " points)";
      return false;
    }
    if (recording.IsSeen(fill.frame, fill.point)) {
      *error = SampleName(name, recording, fill) + ": the sample is seen in the input; only "
               "missing samples are filled";
      return false;
    }
    if (!fill.position_world_m.allFinite()) {
      *error = SampleName(name, recording, fill) + ": the position is not finite";
      return false;
    }
    if (!done.insert({fill.frame, fill.point}).second) {
      *error = SampleName(name, recording, fill) + ": the sample is filled twice";
      return false;
    }
  }
  *output = input;
  const uint64_t record_bytes = 4 * static_cast<uint64_t>(info.point_word_bytes);
  std::vector<uint8_t> record(record_bytes);
  for (const C3dSampleFill& fill : fills) {
    std::string encode_error;
    if (!EncodeC3dPoint(info, fill.position_world_m, kC3dFilledResidualWord, record.data(),
                        &encode_error)) {
      ++result->not_representable;
      continue;
    }
    const uint64_t offset = info.data_offset_bytes +
                            static_cast<uint64_t>(fill.frame) * info.frame_bytes +
                            static_cast<uint64_t>(fill.point) * record_bytes;
    // The reader checked that every frame lies inside the file.
    CHECK_LE(offset + record_bytes, output->size());
    std::memcpy(output->data() + offset, record.data(), record_bytes);
    ++result->filled;
  }
  return true;
}

bool WriteGapFilledC3d(const std::string& input_path, const std::vector<C3dSampleFill>& fills,
                       const std::string& output_path, C3dGapFillResult* result,
                       std::string* error) {
  CHECK(error != nullptr);
  std::ifstream in(input_path, std::ios::binary);
  if (!in) {
    *error = input_path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  const std::vector<uint8_t> input((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  if (in.bad()) {
    *error = input_path + ": read error";
    return false;
  }
  std::vector<uint8_t> output;
  if (!GapFillC3dBytes(input, input_path, fills, &output, result, error)) return false;
  AtomicFileWriter file(output_path);
  if (!file.Open(error)) return false;
  file.stream().write(reinterpret_cast<const char*>(output.data()),
                      static_cast<std::streamsize>(output.size()));
  return file.Commit(error);
}

void CollectGapFills(const Recording& body_recording, const std::vector<int>& body_points, int frame,
                     const Estimate& estimate, std::vector<C3dSampleFill>* fills) {
  CHECK(fills != nullptr);
  CHECK_EQ(static_cast<size_t>(body_recording.num_markers()), body_points.size());
  if (frame < 0 || !HasPose(estimate.status)) return;
  CHECK_LT(frame, body_recording.num_frames());
  CHECK_EQ(estimate.marker_world_m.size(), body_points.size());
  for (size_t j = 0; j < body_points.size(); ++j) {
    if (body_recording.IsSeen(frame, static_cast<int>(j)) || !estimate.marker_world_m[j].allFinite()) continue;
    fills->push_back({frame, body_points[j], estimate.marker_world_m[j]});
  }
}

void CollectBodyGapFills(const Recording& body_recording, const std::vector<int>& body_points,
                         const std::vector<int>& estimate_frames, const std::vector<Estimate>& estimates,
                         std::vector<C3dSampleFill>* fills) {
  CHECK_EQ(estimate_frames.size(), estimates.size());
  for (size_t k = 0; k < estimates.size(); ++k) {
    CollectGapFills(body_recording, body_points, estimate_frames[k], estimates[k], fills);
  }
}

}  // namespace mocap
