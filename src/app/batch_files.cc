#include "mocap/app/batch_files.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <system_error>

#include "mocap/app/worker_pool.h"
#include "mocap/core/recording.h"
#include "mocap/io/atomic_file.h"
#include "mocap/io/recording_file.h"

namespace mocap {
namespace {

namespace fs = std::filesystem;

// "out/" and "out" name one folder; std::filesystem gives them different parents.
std::string WithoutTrailingSlashes(std::string path) {
  while (path.size() > 1 && path.back() == '/') path.pop_back();
  return path;
}

// The same file under two names (a listed file also found in a listed folder).
std::string CanonicalOrSelf(const std::string& path) {
  std::error_code ec;
  const fs::path canonical = fs::weakly_canonical(path, ec);
  return ec ? path : canonical.string();
}

// The *.c3d files of a folder, sorted by name.
bool ListFolderCaptures(const std::string& folder, std::vector<std::string>* paths, std::string* error) {
  std::error_code ec;
  std::vector<std::string> names;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code type_ec;
    if (!it->is_regular_file(type_ec)) continue;
    const std::string name = it->path().filename().string();
    if (IsC3dPath(name)) names.push_back(name);
  }
  if (ec) {
    *error = "--input: cannot list the folder '" + folder + "': " + ec.message();
    return false;
  }
  if (names.empty()) {
    *error = "--input: the folder '" + folder + "' has no capture files (*.c3d)";
    return false;
  }
  std::sort(names.begin(), names.end());
  for (const std::string& name : names) paths->push_back((fs::path(folder) / name).string());
  return true;
}

// A CSV field, quoted when it holds a comma, a quote or a line break.
std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

// A FILE* that collects what a job prints (open_memstream), read back once closed.
class CapturedStream {
 public:
  CapturedStream() : file_(open_memstream(&buffer_, &size_)) {}
  ~CapturedStream() {
    Close();
    std::free(buffer_);
  }
  CapturedStream(const CapturedStream&) = delete;
  CapturedStream& operator=(const CapturedStream&) = delete;
  FILE* file() const { return file_; }
  // Closes the stream and returns everything written to it.
  std::string Close() {
    if (file_ != nullptr) std::fclose(file_);
    file_ = nullptr;
    return buffer_ != nullptr ? std::string(buffer_, size_) : std::string();
  }

 private:
  char* buffer_ = nullptr;
  size_t size_ = 0;
  FILE* file_ = nullptr;
};

// The progress of the batch on one stream, from any worker thread: each file's
// warnings and failure as lines, and the files and frames done (the files done
// and the running files' share of their solves), redrawn in place on a
// terminal (at most every kRedrawS), else a line per file done and one at
// least every kPlainLineS while a long file runs.
class BatchProgressPrinter {
 public:
  BatchProgressPrinter(FILE* out, bool in_place, const std::vector<int64_t>& frames)
      : out_(out), in_place_(in_place), frames_(frames), running_(frames.size()) {
    for (int64_t n : frames_) total_frames_ += n;
  }

  // Body `body` of `bodies` of file `file` has done `fraction` of its solves.
  void FileProgress(int file, int body, int bodies, double fraction) {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<double>& done = running_[file];
    if (done.size() != static_cast<size_t>(bodies)) done.assign(bodies, 0.0);
    done[body] = std::max(done[body], fraction);
    const double now_s = Now();
    if (in_place_ && now_s - last_draw_s_ >= kRedrawS) {
      std::fputs("\r\033[K", out_);
      DrawBar();
    } else if (!in_place_ && now_s - last_draw_s_ >= kPlainLineS) {
      DrawBar();
      std::fputs("\n", out_);
    } else {
      return;
    }
    std::fflush(out_);
  }

  void FileDone(int index, const BatchFileResult& file) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++files_done_;
    failed_ += file.ok ? 0 : 1;
    frames_done_ += frames_[index];
    running_[index].clear();
    if (in_place_) std::fputs("\r\033[K", out_);
    PrintLog(file);
    if (in_place_) {
      if (!file.ok) std::fprintf(out_, "mocap_estimator: failed: %s\n", file.error.c_str());
      DrawBar();
    } else {
      std::fprintf(out_, "mocap_estimator: [%d/%zu files, %lld/%lld frames] ", files_done_, frames_.size(),
                   static_cast<long long>(frames_done_), static_cast<long long>(total_frames_));
      if (file.ok) {
        std::fprintf(out_, "%s: ok, %d bod%s, %d of %d missing samples filled, %.1f s\n", file.input.c_str(),
                     file.bodies, file.bodies == 1 ? "y" : "ies", file.filled_samples, file.missing_samples,
                     file.seconds);
      } else {
        std::fprintf(out_, "failed: %s\n", file.error.c_str());  // the error names the file
      }
      last_draw_s_ = Now();
    }
    std::fflush(out_);
  }

  void Start() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (in_place_) DrawBar();
    std::fflush(out_);
  }

  // Ends the in-place line.
  void Finish() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (in_place_) std::fputs("\n", out_);
    std::fflush(out_);
  }

 private:
  static constexpr double kRedrawS = 0.2;
  static constexpr double kPlainLineS = 10.0;

  double Now() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }

  // The job's notes and warnings, each line naming the file.
  void PrintLog(const BatchFileResult& file) {
    const std::string prefix = "mocap_estimator: ";
    size_t begin = 0;
    while (begin < file.log.size()) {
      size_t end = file.log.find('\n', begin);
      if (end == std::string::npos) end = file.log.size();
      std::string line = file.log.substr(begin, end - begin);
      begin = end + 1;
      if (line.empty()) continue;
      if (line.compare(0, prefix.size(), prefix) == 0) line = line.substr(prefix.size());
      std::fprintf(out_, "%s%s: %s\n", prefix.c_str(), file.input.c_str(), line.c_str());
    }
  }

  // The frames done: those of the files done and the running files' share.
  int64_t FramesDone() const {
    double running = 0.0;
    for (size_t i = 0; i < running_.size(); ++i) {
      if (running_[i].empty()) continue;
      double sum = 0.0;
      for (double fraction : running_[i]) sum += fraction;
      running += static_cast<double>(frames_[i]) * sum / running_[i].size();
    }
    return frames_done_ + static_cast<int64_t>(running);
  }

  void DrawBar() {
    constexpr int kWidth = 30;
    const int64_t frames_done = FramesDone();
    const size_t total_files = frames_.size();
    const double fraction = total_frames_ > 0 ? static_cast<double>(frames_done) / total_frames_
                            : total_files > 0  ? static_cast<double>(files_done_) / total_files
                                               : 1.0;
    const int filled = std::min(kWidth, static_cast<int>(fraction * kWidth));
    std::fprintf(out_, "mocap_estimator: [%s%s] %d/%zu files (%d failed), %lld/%lld frames",
                 std::string(filled, '#').c_str(), std::string(kWidth - filled, '.').c_str(), files_done_,
                 total_files, failed_, static_cast<long long>(frames_done), static_cast<long long>(total_frames_));
    last_draw_s_ = Now();
  }

  std::mutex mutex_;
  FILE* out_;
  const bool in_place_;
  const std::vector<int64_t> frames_;  // per file
  int64_t total_frames_ = 0;
  // Per running file, each body's fraction of its solves done (empty: not running).
  std::vector<std::vector<double>> running_;
  int files_done_ = 0;
  int failed_ = 0;
  int64_t frames_done_ = 0;  // of the files done
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  double last_draw_s_ = 0.0;
};

// The checks before any file runs; kExitUsage with *error when they fail.
int CheckBatchOptions(const BatchFilesOptions& options, std::string* error) {
  const TrackingJobOptions& job = options.job;
  if (options.output_dir.empty()) {
    *error = "--output_dir is empty: give the folder for the gap-filled copies";
    return kExitUsage;
  }
  if (!job.output.empty()) {
    *error = "--output_dir writes one gap-filled file per input (DIR/<name>.c3d): leave --output=" +
             job.output + " out";
    return kExitUsage;
  }
  if (IsLiveInput(options.input)) {
    *error = "--output_dir gap-fills capture files; --input=" + options.input + " is live";
    return kExitUsage;
  }
  if (options.jobs < 1 || options.jobs > kMaxBatchJobs) {
    *error = "--jobs=" + std::to_string(options.jobs) + ": must be 1.." + std::to_string(kMaxBatchJobs) +
             " (the files filled at once)";
    return kExitUsage;
  }
  if (job.serve || job.speed > 0.0) {
    *error = std::string(job.serve ? "--serve" : "--speed") + " replays one capture: not with --output_dir";
    return kExitUsage;
  }
  if (!job.save_body_def.empty()) {
    *error = "--save_body_def writes one body: not with --output_dir (run one file)";
    return kExitUsage;
  }
  return 0;
}

// One file's gap fill, as the single-file run does it, with its prints captured.
BatchFileResult RunOneFile(const BatchFilesOptions& options, const std::string& input, const std::string& output,
                           const std::function<void(int body, int bodies, double fraction)>& on_progress) {
  BatchFileResult file;
  file.input = input;
  CapturedStream log, summary;
  const auto start = std::chrono::steady_clock::now();
  int status = kExitFailure;
  std::string error;
  TrackingJobResult result;
  if (log.file() == nullptr || summary.file() == nullptr) {
    error = "cannot capture the job's messages (open_memstream failed)";
  } else {
    TrackingJobOptions job = options.job;
    job.keep_estimates = false;  // the report needs the counts, not the estimates
    job.input = input;
    job.output = output;
    job.log = log.file();
    job.summary = summary.file();
    job.on_batch_progress = on_progress;
    status = RunTrackingJob(job, &result, &error);
  }
  file.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  file.log = log.Close();
  summary.Close();
  file.ok = status == 0;
  if (!file.ok) {
    file.error = error.find(input) == std::string::npos ? input + ": " + error : error;
    // The output folder matches the report: no copy of a file that failed,
    // not even one from an earlier run.
    std::remove(output.c_str());
    return file;
  }
  file.output = output;
  file.frames = result.frames;
  file.bodies = static_cast<int>(result.bodies.size());
  file.filled_samples = result.gap_fill.file.filled;
  for (int missing : result.gap_fill.missing_per_body) file.missing_samples += missing;
  return file;
}

}  // namespace

bool IsManyFilesInput(const std::string& input) {
  if (input.empty() || IsLiveInput(input)) return false;
  std::error_code ec;
  if (fs::is_directory(input, ec)) return true;
  if (fs::exists(input, ec)) return false;
  return input.find(',') != std::string::npos;
}

bool ExpandCaptureInputs(const std::string& input, std::vector<std::string>* paths, std::string* error) {
  paths->clear();
  std::error_code ec;
  // A single file whose name holds a comma is that file.
  const std::vector<std::string> items =
      fs::is_regular_file(input, ec) ? std::vector<std::string>{input} : SplitCommaList(input);
  if (items.empty()) {
    *error = "--input='" + input + "' names no capture";
    return false;
  }
  for (const std::string& item : items) {
    if (fs::is_directory(item, ec)) {
      if (!ListFolderCaptures(WithoutTrailingSlashes(item), paths, error)) return false;
    } else if (!fs::exists(item, ec)) {
      *error = "--input: '" + item + "': no such file or folder";
      return false;
    } else if (!fs::is_regular_file(item, ec) || !IsC3dPath(item)) {
      *error = "--input: '" + item + "' is not a C3D file (*.c3d): only C3D captures can be gap-filled "
               "(mocap_convert turns a marker CSV into C3D)";
      return false;
    } else {
      paths->push_back(item);
    }
  }
  std::map<std::string, std::string> seen;  // canonical path -> as named
  for (const std::string& path : *paths) {
    const auto inserted = seen.emplace(CanonicalOrSelf(path), path);
    if (!inserted.second) {
      *error = "--input: '" + path + "' is named twice (as '" + inserted.first->second + "')";
      return false;
    }
  }
  return true;
}

std::string BatchOutputPath(const std::string& output_dir, const std::string& input) {
  return (fs::path(output_dir) / (fs::path(input).stem().string() + ".c3d")).string();
}

bool PrepareOutputDir(const std::string& dir_as_given, std::string* error) {
  const std::string dir = WithoutTrailingSlashes(dir_as_given);
  std::error_code ec;
  if (!fs::exists(dir, ec)) {
    fs::path parent = fs::path(dir).parent_path();
    if (parent.empty()) parent = ".";
    if (!fs::is_directory(parent, ec)) {
      *error = "--output_dir=" + dir_as_given + ": no such folder, and its parent '" + parent.string() +
               "' is not a folder either";
      return false;
    }
    if (!fs::create_directory(dir, ec) && ec) {
      *error = "--output_dir=" + dir_as_given + ": cannot create the folder: " + ec.message();
      return false;
    }
  }
  if (!fs::is_directory(dir, ec)) {
    *error = "--output_dir=" + dir_as_given + " is not a folder";
    return false;
  }
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    *error = "--output_dir=" + dir_as_given + ": the folder is not writable";
    return false;
  }
  return true;
}

std::string BatchReportCsv(const std::vector<BatchFileResult>& files) {
  std::string csv = "input,output,status,frames,bodies,filled_samples,missing_samples,seconds,error\n";
  for (const BatchFileResult& file : files) {
    char seconds[32];
    std::snprintf(seconds, sizeof(seconds), "%.3f", file.seconds);
    csv += CsvField(file.input) + "," + CsvField(file.output) + "," + (file.ok ? "ok" : "failed") + "," +
           std::to_string(file.frames) + "," + std::to_string(file.bodies) + "," +
           std::to_string(file.filled_samples) + "," + std::to_string(file.missing_samples) + "," + seconds +
           "," + CsvField(file.error) + "\n";
  }
  return csv;
}

int RunBatchFiles(const BatchFilesOptions& options, BatchFilesResult* result, std::string* error) {
  const int checked = CheckBatchOptions(options, error);
  if (checked != 0) return checked;
  std::vector<std::string> inputs;
  if (!ExpandCaptureInputs(options.input, &inputs, error)) return kExitUsage;
  std::vector<std::string> outputs;
  std::map<std::string, std::string> output_of;  // output -> the input written there
  for (const std::string& input : inputs) {
    outputs.push_back(BatchOutputPath(options.output_dir, input));
    const auto inserted = output_of.emplace(outputs.back(), input);
    if (!inserted.second) {
      *error = "--input: '" + inserted.first->second + "' and '" + input + "' would both be written to " +
               outputs.back() + " (one output per file name; rename one or run them apart)";
      return kExitUsage;
    }
  }
  if (!PrepareOutputDir(options.output_dir, error)) return kExitUsage;
  for (size_t i = 0; i < inputs.size(); ++i) {
    std::error_code ec;
    if (fs::equivalent(inputs[i], outputs[i], ec)) {
      *error = "--output_dir=" + options.output_dir + " holds the input " + inputs[i] +
               ": its gap-filled copy would replace it; choose another folder";
      return kExitUsage;
    }
  }

  // The frames of every file, for the progress (a file that cannot be read counts 0).
  const int num_files = static_cast<int>(inputs.size());
  std::vector<int64_t> frames(inputs.size(), 0);
  ParallelFor(num_files, options.jobs, [&](int i) {
    Recording recording;
    std::string read_error;
    if (ReadRecording(inputs[i], &recording, &read_error)) frames[i] = recording.num_frames();
  });
  int64_t total_frames = 0;
  for (int64_t n : frames) total_frames += n;
  std::fprintf(options.progress, "mocap_estimator: gap filling %d file(s), %lld frames, into %s, %d at once\n",
               num_files, static_cast<long long>(total_frames), options.output_dir.c_str(), options.jobs);
  BatchProgressPrinter progress(options.progress, options.progress_in_place, frames);
  progress.Start();

  BatchFilesResult batch;
  batch.files.resize(inputs.size());
  ParallelFor(num_files, options.jobs, [&](int i) {
    batch.files[i] = RunOneFile(options, inputs[i], outputs[i], [&progress, i](int body, int bodies, double fraction) {
      progress.FileProgress(i, body, bodies, fraction);
    });
    if (!batch.files[i].ok) batch.files[i].frames = static_cast<int>(frames[i]);
    progress.FileDone(i, batch.files[i]);
  });
  progress.Finish();
  for (const BatchFileResult& file : batch.files) (file.ok ? batch.ok : batch.failed) += 1;

  batch.report_path = (fs::path(options.output_dir) / "report.csv").string();
  AtomicFileWriter report(batch.report_path);
  bool report_written = report.Open(error);
  if (report_written) {
    report.stream() << BatchReportCsv(batch.files);
    report_written = report.Commit(error);
  }
  std::fprintf(options.progress, "mocap_estimator: %d of %d file(s) gap-filled, %d failed; report %s\n", batch.ok,
               num_files, batch.failed, report_written ? batch.report_path.c_str() : "not written");
  std::fflush(options.progress);
  if (result != nullptr) *result = batch;
  if (!report_written) {
    *error = "the report: " + *error;
    return kExitFailure;
  }
  if (batch.failed > 0) {
    *error = std::to_string(batch.failed) + " of " + std::to_string(num_files) + " file(s) failed (" +
             batch.report_path + ")";
    return kExitFailure;
  }
  return 0;
}

}  // namespace mocap
