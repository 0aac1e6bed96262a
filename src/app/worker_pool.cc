#include "mocap/app/worker_pool.h"

#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace mocap {

int DefaultThreadCount() {
  // hardware_concurrency() may return 0 when the count is not known.
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

void ParallelFor(int num_tasks, int num_threads, const std::function<void(int)>& task) {
  const int workers = std::min(num_tasks, std::max(1, num_threads));
  if (workers <= 1) {
    for (int i = 0; i < num_tasks; ++i) task(i);
    return;
  }
  std::atomic<int> next{0};
  auto work = [&]() {
    for (int i = next++; i < num_tasks; i = next++) task(i);
  };
  std::vector<std::thread> threads;
  threads.reserve(workers - 1);
  for (int t = 1; t < workers; ++t) threads.emplace_back(work);
  work();
  for (std::thread& thread : threads) thread.join();
}

}  // namespace mocap
