#include "inference/threads.h"

#include <dlfcn.h>
#include <gtest/gtest.h>

#include <torch/torch.h>
#include <opencv2/core/utility.hpp>

namespace loflat {
namespace {

// OpenBLAS's own getter, looked up like the setter.
int OpenBlasThreads() {
  using GetThreads = int (*)();
  const auto get = reinterpret_cast<GetThreads>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  return get != nullptr ? get() : -1;
}

TEST(Threads, BlasThreadsAreSetWhenTheBlasIsOpenBlas) {
  if (OpenBlasThreads() < 0) {
    EXPECT_FALSE(ConfigureBlasThreads(1));
    GTEST_SKIP() << "this binary's BLAS is not OpenBLAS";
  }
  const int before = OpenBlasThreads();
  ASSERT_TRUE(ConfigureBlasThreads(1));
  EXPECT_EQ(OpenBlasThreads(), 1);
  ASSERT_TRUE(ConfigureBlasThreads(2));
  EXPECT_EQ(OpenBlasThreads(), 2);
  ConfigureBlasThreads(before);
}

TEST(Threads, TorchThreadsFollowTheRequestOrTheCores) {
  EXPECT_GE(AvailableCores(), 1);
  EXPECT_EQ(ConfigureTorchThreads(1), 1);
  EXPECT_EQ(cv::getNumThreads(), 1);
  EXPECT_EQ(ConfigureTorchThreads(0), AvailableCores());
}

TEST(Threads, ParallelLoopsOfThisLibraryUseTheIntraOpThreads) {
  const int before = torch::get_num_threads();
  torch::set_num_threads(2);  // two threads run even on one core
  EXPECT_EQ(ParallelForThreads(64), 2);
  torch::set_num_threads(1);
  EXPECT_EQ(ParallelForThreads(64), 1);
  torch::set_num_threads(before);
}

}  // namespace
}  // namespace loflat
