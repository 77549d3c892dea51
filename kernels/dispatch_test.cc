// KernelVariants against the table it is given, and the instruction sets that ScopedKernelIsa
// selects.
#include "kernels/dispatch.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "kernels/cpu_features.h"

namespace loflat {
namespace {

int Portable(int x) {
  return x + 1;
}
int Avx512(int x) {
  return x + 2;
}
int Avx512Bf16(int x) {
  return x + 3;
}

TEST(KernelVariantsTest, PicksTheMostCapableVariantUpToTheInstructionSet) {
  constexpr KernelVariants<int(int)> all{&Portable, &Avx512, &Avx512Bf16};
  EXPECT_EQ(all.For(KernelIsa::kPortable), &Portable);
  EXPECT_EQ(all.For(KernelIsa::kAvx512), &Avx512);
  EXPECT_EQ(all.For(KernelIsa::kAvx512Bf16), &Avx512Bf16);

  constexpr KernelVariants<int(int)> no_bf16{&Portable, &Avx512};
  EXPECT_EQ(no_bf16.For(KernelIsa::kAvx512Bf16), &Avx512);

  constexpr KernelVariants<int(int)> only_bf16{&Portable, nullptr, &Avx512Bf16};
  EXPECT_EQ(only_bf16.For(KernelIsa::kAvx512), &Portable);
  EXPECT_EQ(only_bf16.For(KernelIsa::kAvx512Bf16), &Avx512Bf16);

  constexpr KernelVariants<int(int)> simd_only{nullptr, nullptr, &Avx512Bf16};
  EXPECT_EQ(simd_only.For(KernelIsa::kPortable), nullptr);
  EXPECT_EQ(simd_only.For(KernelIsa::kAvx512), nullptr);
  EXPECT_EQ(simd_only.For(KernelIsa::kAvx512Bf16), &Avx512Bf16);
}

TEST(KernelVariantsTest, CallsTheVariantOfTheActiveInstructionSet) {
  constexpr KernelVariants<int(int)> all{&Portable, &Avx512, &Avx512Bf16};
  const int offsets[] = {1, 2, 3};
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    EXPECT_EQ(ActiveKernelIsa(), isa);
    EXPECT_EQ(all.Active(), all.For(isa));
    EXPECT_EQ(all(10), 10 + offsets[static_cast<int>(isa)]);
  }
}

TEST(ScopedKernelIsaTest, RestoresTheInstructionSetBeforeIt) {
  const KernelIsa before = ActiveKernelIsa();
  EXPECT_EQ(before, BestKernelIsa());
  {
    const ScopedKernelIsa portable(KernelIsa::kPortable);
    EXPECT_EQ(ActiveKernelIsa(), KernelIsa::kPortable);
    {
      const ScopedKernelIsa best(BestKernelIsa());
      EXPECT_EQ(ActiveKernelIsa(), BestKernelIsa());
    }
    EXPECT_EQ(ActiveKernelIsa(), KernelIsa::kPortable);
  }
  EXPECT_EQ(ActiveKernelIsa(), before);
}

TEST(ScopedKernelIsaTest, AvailableSetsFollowTheCpuAndOthersAreRefused) {
  const std::vector<KernelIsa> isas = AvailableKernelIsas();
  ASSERT_FALSE(isas.empty());
  EXPECT_EQ(isas.front(), KernelIsa::kPortable);
  EXPECT_EQ(isas.back(), BestKernelIsa());
  EXPECT_EQ(CpuRuns(KernelIsa::kAvx512), CpuHasAvx512());
  EXPECT_EQ(CpuRuns(KernelIsa::kAvx512Bf16), CpuHasAvx512Bf16());
  // Each level includes the ones before it, so the list is a prefix of all of them.
  for (size_t i = 0; i < isas.size(); ++i) EXPECT_EQ(static_cast<size_t>(isas[i]), i);
  for (int i = static_cast<int>(isas.size()); i < kKernelIsaCount; ++i) {
    EXPECT_THROW(ScopedKernelIsa(static_cast<KernelIsa>(i)), std::invalid_argument);
  }
  EXPECT_STREQ(ToString(KernelIsa::kAvx512Bf16), "avx512bf16");
}

}  // namespace
}  // namespace loflat
