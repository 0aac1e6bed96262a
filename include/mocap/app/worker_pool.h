// A small worker pool for independent tasks (one body's estimation each).
#pragma once

#include <functional>

namespace mocap {

// The number of cores (std::thread::hardware_concurrency), at least 1.
int DefaultThreadCount();

// Runs task(0) .. task(num_tasks - 1) on min(num_threads, num_tasks) threads, the
// caller's among them, and returns when every task is done. Tasks are handed
// out in index order, but may finish in any order: each must write only its own
// results, and nothing mutable may be shared between them. num_threads <= 1
// runs them in order on the caller's thread.
void ParallelFor(int num_tasks, int num_threads, const std::function<void(int)>& task);

}  // namespace mocap
