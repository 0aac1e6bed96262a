// Test helpers that start the project's tools (or a browser) as processes of
// their own and end them by their process group id.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "sse_test_util.h"

namespace mocap {
namespace testing_util {

// Starts argv[0] with argv in a process group of its own, stdout and stderr to
// `log_path`; the pid, or -1.
inline pid_t Spawn(const std::vector<std::string>& argv, const std::string& log_path) {
  const pid_t pid = ::fork();
  if (pid != 0) {
    if (pid > 0) ::setpgid(pid, pid);  // also here: the group exists before Spawn returns
    return pid;
  }
  ::setpgid(0, 0);
  const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  if (fd >= 0) {
    ::dup2(fd, 1);
    ::dup2(fd, 2);
  }
  std::vector<char*> args;
  for (const std::string& arg : argv) args.push_back(const_cast<char*>(arg.c_str()));
  args.push_back(nullptr);
  ::execv(args[0], args.data());
  ::_exit(127);
}

// Waits at most timeout_s for the process to exit; its exit status, or -1.
inline int WaitForExit(pid_t pid, double timeout_s) {
  int status = 0;
  if (!WaitFor([&] { return ::waitpid(pid, &status, WNOHANG) == pid; }, timeout_s)) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Ends the process group that Spawn started (SIGTERM, then SIGKILL after
// grace_s) and reaps its leader.
inline void EndProcessGroup(pid_t pid, double grace_s) {
  if (pid <= 0) return;
  ::kill(-pid, SIGTERM);
  int status = 0;
  const bool ended = WaitFor([&] { return ::waitpid(pid, &status, WNOHANG) == pid; }, grace_s);
  ::kill(-pid, SIGKILL);
  if (!ended) ::waitpid(pid, &status, 0);
}

inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace testing_util
}  // namespace mocap
