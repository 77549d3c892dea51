// The dual-softmax passes against float64 computations of the same quantities.
#include "kernels/dual_softmax_kernel.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <limits>
#include <vector>

#include "kernels/cpu_features.h"

namespace loflat {
namespace {

constexpr float kNegInf = -std::numeric_limits<float>::infinity();

TEST(DualSoftmaxKernel, ExpMatchesTheLibraryToAFewUlp) {
  std::vector<float> x;
  for (float v = -87.0f; v <= 88.0f; v += 0.01731f) x.push_back(v);
  x.push_back(0.0f);
  std::vector<float> y = x;
  ExpInPlace(y.data(), static_cast<int64_t>(y.size()));
  for (size_t i = 0; i < x.size(); ++i) {
    const double expected = std::exp(static_cast<double>(x[i]));
    ASSERT_NEAR(y[i] / expected, 1.0, 5e-7) << "x = " << x[i];
  }
  EXPECT_EQ(y.back(), 1.0f);
  std::vector<float> low = {-1e30f, kNegInf, -87.5f};
  ExpInPlace(low.data(), 3);
  for (const float v : low) EXPECT_LE(v, 2e-38f);
}

struct Sim {
  int64_t rows, cols;
  torch::Tensor values;  // [rows, cols] float32
};

Sim RandomSim(int64_t rows, int64_t cols, uint64_t seed, double spread = 12) {
  torch::manual_seed(seed);
  // Wide range, as with temperature 0.1: entries far below the row and column maxima too.
  return {rows, cols, torch::randn({rows, cols}) * spread};
}

// Row log-sum-exps written directly and the column state of each part merged, for rows split
// between two "threads" at `split`.
void RunLse(const Sim& s, int64_t split, std::vector<float>& row_lse, std::vector<float>& col_lse) {
  const int64_t c = s.cols;
  std::vector<float> max_a(c, kNegInf), sum_a(c, 0.0f), max_b(c, kNegInf), sum_b(c, 0.0f);
  std::vector<float> scratch(2 * c);
  row_lse.assign(s.rows, 0.0f);
  const float* sim = s.values.data_ptr<float>();
  AccumulateDualLse(sim, split, c, row_lse.data(), {max_a.data(), sum_a.data()}, scratch.data());
  AccumulateDualLse(sim + split * c, s.rows - split, c, row_lse.data() + split,
                    {max_b.data(), sum_b.data()}, scratch.data());
  MergeColumnLse({max_b.data(), sum_b.data()}, c, {max_a.data(), sum_a.data()});
  col_lse.resize(c);
  FinishColumnLse({max_a.data(), sum_a.data()}, c, col_lse.data());
}

// The AVX-512 pass takes one of two branches per 16-row step, by how far its column maxima lie
// below its largest row maximum: spreads 12 and 7 give steps of both (a mutation of either branch
// fails them), spread 3 only the shared-exponential one.
class DualSoftmaxLse : public ::testing::TestWithParam<double> {};

TEST_P(DualSoftmaxLse, RowAndColumnLogSumExpsAcrossSplitsAndSteps) {
  // Sizes off the 16 lanes and the 16-row step; splits at 0 (one part empty) and inside.
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    for (const auto& [rows, cols] :
         {std::pair<int64_t, int64_t>{41, 37}, {16, 16}, {3, 70}, {160, 300}}) {
      const Sim s = RandomSim(rows, cols, 3 + rows, GetParam());
      const torch::Tensor sim64 = s.values.to(torch::kFloat64);
      const torch::Tensor ref_rows = torch::logsumexp(sim64, 1),
                          ref_cols = torch::logsumexp(sim64, 0);
      for (const int64_t split : {int64_t{0}, rows / 2, rows - 1}) {
        std::vector<float> row_lse, col_lse;
        RunLse(s, split, row_lse, col_lse);
        for (int64_t i = 0; i < rows; ++i)
          ASSERT_NEAR(row_lse[i], ref_rows[i].item<double>(), 2e-5 * (1 + std::abs(row_lse[i])));
        for (int64_t j = 0; j < cols; ++j)
          ASSERT_NEAR(col_lse[j], ref_cols[j].item<double>(), 2e-5 * (1 + std::abs(col_lse[j])))
              << "column " << j << ", split " << split << ", " << ToString(isa);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Spreads, DualSoftmaxLse, ::testing::Values(12.0, 7.0, 3.0));

TEST(DualSoftmaxKernel, CandidatesAreTheEntriesAboveTheRowFloor) {
  // 53 columns: three whole lanes and a tail; 40 rows: steps of 16 and a short one. Spread 12
  // takes both of the AVX-512 pass's branches.
  const Sim s = RandomSim(40, 53, 21);
  const float log_floor = std::log(0.02f);
  const float* sim = s.values.data_ptr<float>();
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    // Rows in two calls, as two slabs of one thread: the column state carries over.
    std::vector<float> max(s.cols, kNegInf), sum(s.cols, 0.0f), scratch(2 * s.cols);
    std::vector<float> lse(s.rows);
    std::vector<SimCandidate> found = {{-1, -1, 0.0f}};  // appended to, not replaced
    const CandidateSink first{log_floor, 100, &found}, second{log_floor, 107, &found};
    AccumulateDualLse(sim, 7, s.cols, lse.data(), {max.data(), sum.data()}, scratch.data(), &first);
    AccumulateDualLse(sim + 7 * s.cols, s.rows - 7, s.cols, lse.data() + 7,
                      {max.data(), sum.data()}, scratch.data(), &second);
    // Expected from the row log-sum-exps of this run (RowAndColumnLogSumExps checks those).
    std::vector<SimCandidate> expected;
    for (int64_t i = 0; i < s.rows; ++i) {
      for (int64_t j = 0; j < s.cols; ++j) {
        const float v = sim[i * s.cols + j];
        if (v > lse[i] + log_floor) expected.push_back({100 + i, j, v});
      }
    }
    ASSERT_GT(expected.size(), 20u);
    ASSERT_LT(expected.size(), static_cast<size_t>(s.rows) * 50);  // at most 1 / 0.02 per row
    ASSERT_EQ(found.size(), expected.size() + 1) << ToString(isa);
    for (size_t k = 0; k < expected.size(); ++k) {
      EXPECT_EQ(found[k + 1].row, expected[k].row);
      EXPECT_EQ(found[k + 1].col, expected[k].col);
      EXPECT_EQ(found[k + 1].sim, expected[k].sim);
    }
  }
}

TEST(DualSoftmaxKernel, LogConfidenceMaximaAndFirstColumnOfTies) {
  const Sim s = RandomSim(23, 45, 9);
  std::vector<float> row_lse, col_lse;
  RunLse(s, 11, row_lse, col_lse);
  // A tie: row 5 gets its maximum entry copied to a later column.
  torch::Tensor sim = s.values.clone();
  const int64_t first = sim[5].argmax().item<int64_t>();
  const int64_t later = first + 1 < s.cols ? first + 1 : first - 1;
  sim[5][later] = sim[5][first].item<float>();
  col_lse[later] = col_lse[first];  // keep the two entries' log P equal

  std::vector<float> row_max(s.rows), col_max(s.cols, kNegInf), scratch(s.cols);
  std::vector<int64_t> row_arg(s.rows);
  LogConfidenceMaxima(sim.data_ptr<float>(), s.rows, s.cols, row_lse.data(), col_lse.data(),
                      row_max.data(), row_arg.data(), col_max.data(), scratch.data());

  const torch::Tensor logp = 2 * sim.to(torch::kFloat64) -
                             torch::tensor(row_lse).to(torch::kFloat64).unsqueeze(1) -
                             torch::tensor(col_lse).to(torch::kFloat64).unsqueeze(0);
  for (int64_t i = 0; i < s.rows; ++i) {
    ASSERT_NEAR(row_max[i], logp[i].max().item<double>(), 1e-4) << "row " << i;
    if (i == 5) {
      EXPECT_EQ(row_arg[i], std::min(first, later));
    } else {
      EXPECT_EQ(row_arg[i], logp[i].argmax().item<int64_t>()) << "row " << i;
    }
  }
  for (int64_t j = 0; j < s.cols; ++j)
    ASSERT_NEAR(col_max[j], std::get<0>(logp.max(0))[j].item<double>(), 1e-4) << "column " << j;

  // Rows split between two "threads", their column maxima merged: the same maxima.
  const int64_t split = 7;
  std::vector<float> max_a(s.cols, kNegInf), max_b(s.cols, kNegInf);
  LogConfidenceMaxima(sim.data_ptr<float>(), split, s.cols, row_lse.data(), col_lse.data(),
                      row_max.data(), row_arg.data(), max_a.data(), scratch.data());
  LogConfidenceMaxima(sim.data_ptr<float>() + split * s.cols, s.rows - split, s.cols,
                      row_lse.data() + split, col_lse.data(), row_max.data() + split,
                      row_arg.data() + split, max_b.data(), scratch.data());
  MergeColumnMax(max_b.data(), s.cols, max_a.data());
  EXPECT_EQ(max_a, col_max);
}

}  // namespace
}  // namespace loflat
