#!/usr/bin/env bash
# Quick start 2: set up, build, and run every test:
#   1. the GoogleTest suite (Release build) with ctest;
#   2. the same suite built with AddressSanitizer + UndefinedBehaviorSanitizer;
#   3. each libFuzzer target for a fixed number of inputs, with a fixed seed, from its
#      committed seed corpus.
# Set MOCAP_FUZZ_RUNS (default 300000) and MOCAP_FUZZ_SEED (default 1) to change step 3,
# MOCAP_SKIP_SANITIZERS=1 to run step 1 only.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
jobs=$(nproc)

echo
echo "== 1/3 test suite (Release)"
ctest --test-dir build --output-on-failure -j"$jobs"

if [ "${MOCAP_SKIP_SANITIZERS:-0}" = "1" ]; then
  echo "MOCAP_SKIP_SANITIZERS=1: sanitizer and fuzzing steps skipped"
  exit 0
fi

echo
echo "== 2/3 test suite under AddressSanitizer + UndefinedBehaviorSanitizer"
# -O1 -g1: sanitizer builds of the Ceres-heavy sources compile much faster than at -O2 -g.
# EIGEN_MALLOC_ALREADY_ALIGNED=1: under AddressSanitizer Eigen switches to its own aligned
# allocator (it stops trusting glibc's 16-byte malloc alignment), while Debian's static
# libceres.a, built without the sanitizer, frees the same Eigen buffers with plain free():
# ASan then reports a bad free inside Ceres (Covariance, GradientChecker). Keeping Eigen on
# malloc in our code too makes both sides agree; x86-64 malloc, ASan's included, returns
# 16-byte aligned blocks, which is all Eigen needs without AVX.
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=None -DCMAKE_CXX_FLAGS="-O1 -g1 -DEIGEN_MALLOC_ALREADY_ALIGNED=1" \
      -DMOCAP_SANITIZE=ON -DMOCAP_BUILD_BENCH=OFF >/dev/null
cmake --build build-asan -j"$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -j"$jobs"

echo
echo "== 3/3 fuzzing (libFuzzer, seed ${MOCAP_FUZZ_SEED:-1}, ${MOCAP_FUZZ_RUNS:-300000} runs per target)"
# A fixed seed, a fixed number of runs and a fresh work corpus grown only from the
# committed seeds bound this step by work, not by the machine's speed, and keep it close to
# repeatable (libFuzzer's coverage feedback still differs a little from run to run). Open-ended
# exploration is a separate, longer run (tests/fuzz/README.md); what it finds is fixed and its
# input committed to the seed corpus as a regression, which this step replays every time.
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DMOCAP_BUILD_FUZZERS=ON -DMOCAP_BUILD_TESTS=OFF -DMOCAP_BUILD_BENCH=OFF >/dev/null
# Only the fuzz targets: they link the parsers alone (tests/fuzz/CMakeLists.txt).
fuzz_targets=$(cd tests/fuzz && ls *_fuzz.cc | sed 's/\.cc$//')
cmake --build build-fuzz -j"$jobs" --target $fuzz_targets
for fuzzer in build-fuzz/tests/fuzz/*_fuzz; do
  name=$(basename "$fuzzer" _fuzz)
  corpus_seed="tests/fuzz/corpus/$name"
  work_corpus="build-fuzz/corpus-$name"
  rm -rf "$work_corpus"
  mkdir -p "$work_corpus"
  echo "-- $name: corpus $corpus_seed"
  log="build-fuzz/$name.log"
  status=0
  # -max_total_time only guards against a machine far slower than expected.
  (cd build-fuzz && "../$fuzzer" -seed="${MOCAP_FUZZ_SEED:-1}" -runs="${MOCAP_FUZZ_RUNS:-300000}" \
            -max_total_time=600 -print_final_stats=1 -timeout=10 -rss_limit_mb=4096 \
            "../$work_corpus" "../$corpus_seed") >"$log" 2>&1 || status=$?
  grep -E 'stat::number_of_executed_units|stat::new_units_added|stat::peak_rss_mb|^Done' "$log" || true
  # libFuzzer exits non-zero on a crash, leak, timeout, out-of-memory or sanitizer report.
  if [ "$status" -ne 0 ]; then
    echo "fuzzer $name failed (exit $status); the input is build-fuzz/crash-*, oom-* or"
    echo "timeout-*; the last lines of $log:"
    tail -n 40 "$log"
    exit 1
  fi
done
echo "all test steps passed"
