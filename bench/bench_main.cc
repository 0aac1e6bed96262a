// The one main() of mocap_bench (bench/CMakeLists.txt links
// benchmark::benchmark, not benchmark_main). Every other bench/*.cc only
// registers benchmarks. Started with kMeasureChildFlag it is the launcher of
// BM_BatchSmoothCapture's child runs instead (bench_util.h).
#include <benchmark/benchmark.h>

#include <cstring>

#include "bench_util.h"

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], mocap::bench::kMeasureChildFlag) == 0) {
    return mocap::bench::MeasureChildMain(argc, argv);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
