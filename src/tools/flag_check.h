// Shared by the command-line mains: gflags exits with status 1 on an unknown
// flag; the tools check the names first so that a bad flag exits with 2.
#pragma once

#include <cstdio>
#include <cstring>
#include <string>

#include <gflags/gflags.h>

namespace mocap {

// True when every "-name" / "--name[=value]" / "--noname" argument is a
// defined flag; otherwise prints "<tool>: unknown flag ..." and returns false.
inline bool AllFlagsKnown(const char* tool, int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const char* arg = argv[i];
    if (arg[0] != '-' || std::strcmp(arg, "-") == 0) continue;
    if (std::strcmp(arg, "--") == 0) break;
    std::string name = arg + (arg[1] == '-' ? 2 : 1);
    name = name.substr(0, name.find('='));
    gflags::CommandLineFlagInfo info;
    if (!gflags::GetCommandLineFlagInfo(name.c_str(), &info) &&
        !(name.size() > 2 && name.compare(0, 2, "no") == 0 &&
          gflags::GetCommandLineFlagInfo(name.substr(2).c_str(), &info))) {
      std::fprintf(stderr, "%s: unknown flag '%s' (see --help)\n", tool, arg);
      return false;
    }
  }
  return true;
}

}  // namespace mocap
