// The whole content of a FILE* that a job wrote (a tmpfile() given as its log
// or summary), for tests that check what it printed.
#pragma once

#include <cstdio>
#include <string>

namespace mocap {
namespace testing_util {

inline std::string ReadBack(FILE* file) {
  std::fflush(file);
  std::rewind(file);
  std::string text;
  char buffer[4096];
  for (size_t n; (n = std::fread(buffer, 1, sizeof(buffer), file)) > 0;) text.append(buffer, n);
  return text;
}

}  // namespace testing_util
}  // namespace mocap
