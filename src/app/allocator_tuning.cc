#include "mocap/app/allocator_tuning.h"

#include <cstdlib>  // defines __GLIBC__ (through <features.h>) on glibc

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace mocap {

void KeepLargeAllocationsInHeap() {
#if defined(__GLIBC__)
  constexpr int kMmapThresholdBytes = 32 << 20;  // glibc's maximum (HEAP_MAX_SIZE / 2 on 64-bit)
  constexpr int kTrimThresholdBytes = 256 << 20;
  // Both: a fixed M_TRIM_THRESHOLD alone turns off glibc's dynamic mmap
  // threshold and makes every large allocation an mmap.
  mallopt(M_MMAP_THRESHOLD, kMmapThresholdBytes);
  mallopt(M_TRIM_THRESHOLD, kTrimThresholdBytes);
#endif
}

}  // namespace mocap
