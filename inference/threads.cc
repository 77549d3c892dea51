#include "inference/threads.h"

#include <dlfcn.h>
#include <sched.h>

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <mutex>
#include <opencv2/core/utility.hpp>
#include <set>
#include <thread>

namespace loflat {

int AvailableCores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    const int count = CPU_COUNT(&set);
    if (count > 0) return count;
  }
  return std::max(1u, std::thread::hardware_concurrency());
}

int ConfigureTorchThreads(int requested) {
  const int threads = requested > 0 ? requested : AvailableCores();
  torch::set_num_threads(threads);
  cv::setNumThreads(threads);  // the match refinement's cv::parallel_for_
  return torch::get_num_threads();
}

bool ConfigureBlasThreads(int threads) {
  using SetThreads = void (*)(int);
  const auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set == nullptr) return false;
  set(threads);
  return true;
}

int ParallelForThreads(int64_t items) {
  std::mutex mutex;
  std::set<int> threads;
  // ATen's OpenMP loop hands each thread one contiguous share of the range.
  at::parallel_for(0, items, 1, [&](int64_t, int64_t) {
    const std::lock_guard<std::mutex> lock(mutex);
    threads.insert(at::get_thread_num());
  });
  return static_cast<int>(threads.size());
}

}  // namespace loflat
