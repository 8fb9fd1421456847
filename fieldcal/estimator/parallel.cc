#include "fieldcal/estimator/parallel.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

namespace fieldcal {

int ThreadCount(int requested) {
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  return requested > 0 ? std::min(requested, kThreadsPerCore * cores) : cores;
}

void ParallelFor(int count, int num_threads,
                 const std::function<void(int)>& body,
                 const std::function<void(int)>& after) {
  std::atomic<int> next{0};
  std::mutex mutex;
  int done = 0;
  const auto work = [&]() {
    for (int i = next++; i < count; i = next++) {
      body(i);
      if (after) {
        std::lock_guard<std::mutex> lock(mutex);
        after(++done);
      }
    }
  };
  const int threads = std::clamp(num_threads, 1, std::max(1, count));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) {
    // A thread the system cannot start leaves its share to the others.
    try {
      pool.emplace_back(work);
    } catch (const std::system_error&) {
      break;
    }
  }
  work();
  for (std::thread& thread : pool) thread.join();
}

int NumChunks(int count, int indices_per_chunk) {
  return (count + indices_per_chunk - 1) / indices_per_chunk;
}

void ParallelForChunks(
    int count, int num_threads,
    const std::function<void(int chunk, int begin, int end)>& body,
    int indices_per_chunk) {
  ParallelFor(NumChunks(count, indices_per_chunk), num_threads, [&](int c) {
    body(c, c * indices_per_chunk,
         std::min(count, (c + 1) * indices_per_chunk));
  });
}

}  // namespace fieldcal
