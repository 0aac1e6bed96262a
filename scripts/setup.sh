#!/usr/bin/env bash
# Installs the Debian 12 packages that are missing, then configures and builds
# mocap-estimator in Release into build/. Used by run_main_job.sh and run_tests.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

# libcpp-httplib-dev (found through pkg-config): the HTTP server of the live
# view (mocap_estimator --serve); chromium: its browser test (headless).
packages=(cmake make g++ clang libclang-rt-14-dev pkg-config
          libceres-dev libeigen3-dev libgoogle-glog-dev libgflags-dev
          libgtest-dev libbenchmark-dev nlohmann-json3-dev libcpp-httplib-dev chromium)
missing=()
for package in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$package")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing missing packages: ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive \
    apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all packages present"
fi

jobs=$(nproc)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release ${MOCAP_CMAKE_ARGS:-}
cmake --build build -j"$jobs"
