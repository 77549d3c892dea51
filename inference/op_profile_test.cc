#include "inference/op_profile.h"

#include <gtest/gtest.h>

#include <torch/torch.h>
#include <algorithm>
#include <sstream>

namespace loflat {
namespace {

const OpTime* Find(const std::vector<OpTime>& ops, const std::string& name) {
  const auto it =
      std::find_if(ops.begin(), ops.end(), [&](const OpTime& op) { return op.name == name; });
  return it == ops.end() ? nullptr : &*it;
}

TEST(OpProfile, CountsCallsAndSplitsNestedTimeIntoSelfTime) {
  const torch::Tensor a = torch::randn({256, 256}), b = torch::randn({256, 256});
  OpProfile profile;
  for (int i = 0; i < 3; ++i) torch::mm(a, b);
  // matmul dispatches to mm: its self time leaves the nested product out.
  torch::matmul(a, b);
  const std::vector<OpTime> ops = profile.Finish();
  const OpTime* mm = Find(ops, "aten::mm");
  const OpTime* matmul = Find(ops, "aten::matmul");
  ASSERT_NE(mm, nullptr);
  ASSERT_NE(matmul, nullptr);
  EXPECT_EQ(mm->calls, 4);
  EXPECT_EQ(matmul->calls, 1);
  EXPECT_GT(mm->self_ms, 0.0);
  EXPECT_LT(matmul->self_ms, mm->self_ms / 4);  // a dispatch, not a product
  EXPECT_TRUE(std::is_sorted(ops.begin(), ops.end(), [](const OpTime& x, const OpTime& y) {
    return x.self_ms > y.self_ms;
  }));
}

TEST(OpProfile, ShapesTellOperatorsApart) {
  const torch::Tensor a = torch::randn({8, 4}), b = torch::randn({4, 2});
  OpProfile profile(/*with_shapes=*/true);
  torch::mm(a, b);
  torch::mm(b.t(), a.t());
  const std::vector<OpTime> ops = profile.Finish();
  EXPECT_NE(Find(ops, "aten::mm [8,4] [4,2]"), nullptr);
  EXPECT_NE(Find(ops, "aten::mm [2,4] [4,8]"), nullptr);
}

TEST(OpProfile, TableListsTheTopOperatorsAndTheRest) {
  const std::vector<OpTime> ops = {
      {"aten::mm", 2, 30.0}, {"aten::add", 5, 10.0}, {"aten::mul", 1, 5.0}};
  std::ostringstream out;
  PrintOpTable(out, ops, 2, 50.0);
  const std::string table = out.str();
  EXPECT_NE(table.find("aten::mm"), std::string::npos);
  EXPECT_NE(table.find("60.0%"), std::string::npos) << table;  // 30 of 50 ms
  EXPECT_EQ(table.find("aten::mul"), std::string::npos);
  EXPECT_NE(table.find("(other operators)"), std::string::npos);
  EXPECT_NE(table.find("(outside recorded operators)"), std::string::npos);
}

}  // namespace
}  // namespace loflat
