// Offline gap filling over many files (mocap_estimator --input=A.c3d,B.c3d|FOLDER
// --output_dir=DIR --jobs=N): each input C3D is gap-filled as the single-file
// run (--output=FILE.c3d) fills it, into DIR/<stem>.c3d, on a pool of N
// threads; DIR/report.csv gets one line per input (input order, whatever N);
// a file that fails is reported and skipped, and the others still run. The
// progress (files and frames done) goes to a stream as the files finish.
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "mocap/app/tracking_job.h"

namespace mocap {

// The most files that may run at once (--jobs).
constexpr int kMaxBatchJobs = 64;

// True when `input` names several captures: a comma-separated list, or a
// folder. A single existing file (even with a comma in its name) is not.
bool IsManyFilesInput(const std::string& input);

// The captures that `input` names, in order: each comma-separated item is a
// file (kept in the given order) or a folder (its *.c3d files, any case of the
// extension, sorted by name; other files and subfolders are left out). Only
// C3D files can be gap-filled. False with *error naming the item for a missing
// file or folder, a listed file that is not .c3d, a folder without C3D files,
// an empty list, or a file named twice.
bool ExpandCaptureInputs(const std::string& input, std::vector<std::string>* paths, std::string* error);

// The filled copy of `input` in `output_dir`: DIR/<stem>.c3d.
std::string BatchOutputPath(const std::string& output_dir, const std::string& input);

// Makes sure `dir` is a writable folder, creating it (one level) when its
// parent exists. False with *error otherwise.
bool PrepareOutputDir(const std::string& dir, std::string* error);

struct BatchFilesOptions {
  // As --input gives it: see ExpandCaptureInputs.
  std::string input;
  std::string output_dir;
  int jobs = 1;  // files at once, 1 .. kMaxBatchJobs
  // Every file's job: its input, output, log and summary are set per file (the
  // output must be empty here); job.threads is the bodies in parallel within a file.
  TrackingJobOptions job;
  // The progress, each file's warnings and the closing line. in_place: one
  // line redrawn with '\r' (a terminal); else a line per file done.
  FILE* progress = stderr;
  bool progress_in_place = false;
};

struct BatchFileResult {
  std::string input;
  std::string output;  // empty when the file failed
  bool ok = false;
  int frames = 0;      // of the input (0 when it cannot be read)
  int bodies = 0;      // bodies filled
  int filled_samples = 0;
  int missing_samples = 0;  // of the filled bodies, in the input
  double seconds = 0.0;     // wall time of the file's job
  std::string error;        // why it failed (names the file)
  std::string log;          // the job's notes and warnings
};

struct BatchFilesResult {
  std::vector<BatchFileResult> files;  // in input order
  int ok = 0;
  int failed = 0;
  std::string report_path;
};

// Runs the batch. Returns 0 when every file was filled, kExitFailure when any
// failed (the others are still filled and every file is in the report) or the
// report cannot be written, kExitUsage (before any file runs) for options that
// do not fit: --output given, live input, a bad --jobs, an output folder that
// cannot be made or written, inputs that do not expand, two inputs with one
// output name, or an output that would replace its input. *error says why
// (without the tool's name) when not 0. result may be null.
int RunBatchFiles(const BatchFilesOptions& options, BatchFilesResult* result, std::string* error);

// The report: a header, then per file input,output,status (ok|failed),frames,
// bodies,filled_samples,missing_samples,seconds,error (CSV-quoted when needed).
std::string BatchReportCsv(const std::vector<BatchFileResult>& files);

}  // namespace mocap
