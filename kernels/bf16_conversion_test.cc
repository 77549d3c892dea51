// The fast conversions against ATen's, bit for bit, on every layout they take.
#include "kernels/bf16_conversion.h"

#include <gtest/gtest.h>

#include <limits>

namespace loflat {
namespace {

// Values that exercise rounding: ties to even both ways, subnormals, infinities, and
// magnitudes that round up into the next binade.
torch::Tensor Awkward() {
  std::vector<float> v = {0.0f,
                          -0.0f,
                          1.0f,
                          1.00390625f,
                          1.01171875f,
                          1.0f + 1.0f / 256.0f,
                          -3.99609375f,
                          1e-40f,
                          -1e-42f,
                          3.3895314e38f,
                          65504.0f,
                          std::numeric_limits<float>::infinity(),
                          -std::numeric_limits<float>::infinity()};
  for (int i = 0; i < 200; ++i) v.push_back(1.0f + static_cast<float>(i) / 65536.0f);
  return torch::tensor(v);
}

void ExpectSameBits(const torch::Tensor& a, const torch::Tensor& b) {
  ASSERT_EQ(a.scalar_type(), b.scalar_type());
  ASSERT_EQ(a.sizes(), b.sizes());
  const torch::Tensor ia =
      a.contiguous().view(a.scalar_type() == torch::kFloat32 ? torch::kInt32 : torch::kInt16);
  const torch::Tensor ib =
      b.contiguous().view(b.scalar_type() == torch::kFloat32 ? torch::kInt32 : torch::kInt16);
  EXPECT_TRUE(torch::equal(ia, ib));
}

TEST(Bf16Conversion, RoundsLikeATen) {
  const torch::Tensor x = Awkward();
  ExpectSameBits(ToBFloat16(x), x.to(torch::kBFloat16));
  // NaN stays NaN (ATen's vector path writes 0xFFFF, its scalar path 0x7FC0: both NaN).
  const torch::Tensor nan = torch::full({3}, std::numeric_limits<float>::quiet_NaN());
  EXPECT_TRUE(torch::isnan(ToBFloat16(nan)).all().item<bool>());
  EXPECT_TRUE(torch::isnan(ToFloat32(ToBFloat16(nan))).all().item<bool>());
  const torch::Tensor r = torch::randn({100003}) * 1e3;  // several parallel tasks and a tail
  ExpectSameBits(ToBFloat16(r), r.to(torch::kBFloat16));
  const torch::Tensor h = r.to(torch::kBFloat16);
  ExpectSameBits(ToFloat32(h), h.to(torch::kFloat32));
}

TEST(Bf16Conversion, KeepsChannelsLastAndConvertsNarrowedRows) {
  const torch::Tensor cl = torch::randn({2, 8, 5, 7}).contiguous(torch::MemoryFormat::ChannelsLast);
  const torch::Tensor b = ToBFloat16(cl);
  EXPECT_TRUE(b.is_contiguous(torch::MemoryFormat::ChannelsLast));
  ExpectSameBits(b, cl.to(torch::kBFloat16));
  ExpectSameBits(ToFloat32(b), b.to(torch::kFloat32));

  const torch::Tensor wide = torch::randn({3, 11, 40});
  const torch::Tensor narrow = wide.narrow(2, 8, 16);  // rows of 16 at stride 40
  ExpectSameBits(ToBFloat16(narrow), narrow.to(torch::kBFloat16));
  const torch::Tensor t = wide.transpose(0, 2);  // permuted but dense: strides kept
  ExpectSameBits(ToBFloat16(t), t.to(torch::kBFloat16));
  EXPECT_EQ(ToBFloat16(t).strides(), t.strides());
  const torch::Tensor odd = narrow.transpose(1, 2);  // neither dense nor unit-stride rows: ATen
  ExpectSameBits(ToBFloat16(odd), odd.to(torch::kBFloat16));
}

TEST(Bf16Conversion, SameTypeIsTheTensorItself) {
  const torch::Tensor x = torch::randn({4});
  EXPECT_TRUE(ToFloat32(x).is_same(x));
  const torch::Tensor h = x.to(torch::kBFloat16);
  EXPECT_TRUE(ToBFloat16(h).is_same(h));
  EXPECT_EQ(ConvertTo(x, torch::kDouble).scalar_type(), torch::kDouble);
}

}  // namespace
}  // namespace loflat
