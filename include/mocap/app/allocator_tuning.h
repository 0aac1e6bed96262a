// Process-wide malloc settings for the tools that run large Ceres solves
// (mocap_estimator --mode=batch). Call once from main(), never from library
// code: they change the allocator of the whole process.
#pragma once

namespace mocap {

// Keeps large allocations in the heap instead of returning them to the OS
// after each use. Ceres allocates and frees its per-iteration arrays of a
// batch chunk (the Jacobian with the Levenberg-Marquardt rows appended, the
// normal equations, CHOLMOD's factor and workspace: megabytes each) every
// iteration; with glibc's defaults (mmap above a threshold that starts at
// 128 KiB, the heap top trimmed above 2x that) each one comes back as fresh
// pages that the kernel zeroes on first touch. Sets M_MMAP_THRESHOLD to
// 32 MiB (glibc's maximum on 64-bit) and M_TRIM_THRESHOLD to 256 MiB.
// The results do not change (only where the memory comes from); the peak
// RSS grows by a few MB. No effect on other C libraries.
void KeepLargeAllocationsInHeap();

}  // namespace mocap
