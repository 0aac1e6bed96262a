// KeepLargeAllocationsInHeap (mocap_estimator --mode=batch sets it): the batch
// gives bit-identical estimates before and after it (the malloc options only
// change where memory comes from: reused heap memory instead of fresh zeroed
// pages, so a result that depended on uninitialised memory would show here),
// and on glibc a large block is then served from the heap, not by mmap.
#include "mocap/app/allocator_tuning.h"

#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "mocap/estimation/batch_smoother.h"
#include "mocap/estimation/estimator_factory.h"
#include "gap_fill_test_util.h"

namespace mocap {
namespace {

// Every field the batch fills, compared exactly.
void ExpectSameEstimates(const std::vector<Estimate>& a, const std::vector<Estimate>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t f = 0; f < a.size(); ++f) {
    SCOPED_TRACE("frame " + std::to_string(f));
    EXPECT_EQ(a[f].status, b[f].status);
    EXPECT_EQ(a[f].position_world_m, b[f].position_world_m);
    EXPECT_EQ(a[f].q_world_body.coeffs(), b[f].q_world_body.coeffs());
    EXPECT_EQ(a[f].velocity_world_mps, b[f].velocity_world_mps);
    EXPECT_EQ(a[f].marker_world_m, b[f].marker_world_m);
    EXPECT_EQ(a[f].marker_source, b[f].marker_source);
    EXPECT_EQ(a[f].markers_rejected, b[f].markers_rejected);
  }
}

TEST(AllocatorTuningTest, BatchEstimatesAreBitIdentical) {
  // 40 s at 100 Hz: two 30 s chunks (the solver's arrays are megabytes), with
  // one marker and then two hidden.
  const SimulatedBody3d sim = testing_util::SeededBody3d(21, 40.0, {{{1}, 5.0, 0.8}, {{0, 2}, 29.0, 0.5}});
  EstimatorConfig config;
  config.mode = "batch";
  config.spatial = true;
  config.marker_noise_stddev_m = RigidBodySimulator3dOptions().marker_noise_stddev_m;
  std::string error;
  std::vector<Estimate> defaults, tuned;
  BatchSummary defaults_summary, tuned_summary;
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &defaults, &error, nullptr, &defaults_summary)) << error;
  KeepLargeAllocationsInHeap();
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &tuned, &error, nullptr, &tuned_summary)) << error;
  EXPECT_EQ(defaults_summary.chunks, 2);
  EXPECT_EQ(tuned_summary.chunks, defaults_summary.chunks);
  EXPECT_EQ(tuned_summary.iterations, defaults_summary.iterations);
  EXPECT_EQ(tuned_summary.process_noise_scale, defaults_summary.process_noise_scale);
  EXPECT_EQ(tuned_summary.marker_noise_m, defaults_summary.marker_noise_m);
  ExpectSameEstimates(defaults, tuned);
}

#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
TEST(AllocatorTuningTest, LargeBlocksComeFromTheHeap) {
  KeepLargeAllocationsInHeap();
  constexpr size_t kBlockBytes = 8 << 20;  // above glibc's default 128 KiB threshold, below 32 MiB
  const size_t mmapped_before = mallinfo2().hblks;
  char* block = static_cast<char*>(std::malloc(kBlockBytes));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, kBlockBytes);
  EXPECT_EQ(mallinfo2().hblks, mmapped_before);  // not an mmap of its own
  std::free(block);
}
#endif

}  // namespace
}  // namespace mocap
