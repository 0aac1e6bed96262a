// The one main() of mocap_bench (bench/CMakeLists.txt links
// benchmark::benchmark, not benchmark_main). Every other bench/*.cc only
// registers benchmarks.
#include <benchmark/benchmark.h>

BENCHMARK_MAIN();
