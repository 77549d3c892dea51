#include "inference/coarse_matching_streamed.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "kernels/bf16_conversion.h"
#include "kernels/dual_softmax_kernel.h"
#include "kernels/matrix_product.h"

namespace loflat {
namespace {

constexpr float kNegInf = -std::numeric_limits<float>::infinity();

// scale <f0, f1> of f0 [L, C] and f1 [S, C] in row slabs [begin, end), each computed by the
// thread that reduces it, into that thread's buffer: one GemmNT(Bf16) per slab, the scale
// applied to its float32 sums. bf16 rounds the features first unless they come in bf16 (the
// products accumulate in float32); the transformer's bf16 tokens go in as they are, never
// widened, scaled and rounded again.
class SimilaritySlabs {
 public:
  SimilaritySlabs(const torch::Tensor& f0, const torch::Tensor& f1, float scale,
                  const StreamedMatchingOptions& options)
      : bf16_(options.bf16_similarity),
        scale_(scale),
        f0_(Features(f0)),
        f1_(Features(f1)),
        rows_(f0.size(0)),
        cols_(f1.size(0)) {
    // Slab count a multiple of the threads, so that they all get the same work.
    slab_rows_ = BalancedBlockRows(
        rows_, std::max<int64_t>({1, options.min_slab_rows, options.block_elements / cols_}));
  }

  int64_t rows() const { return rows_; }
  int64_t cols() const { return cols_; }

  // body(thread, begin, end, sim) for every slab, sim its [end - begin, S] floats; slabs shared
  // among the intra-op threads.
  template <typename Body>
  void ForEach(const Body& body) const {
    const int64_t slabs = (rows_ + slab_rows_ - 1) / slab_rows_;
    at::parallel_for(0, slabs, 1, [&](int64_t first, int64_t last) {
      torch::Tensor buffer = torch::empty({slab_rows_ * cols_});
      float* sim = buffer.data_ptr<float>();
      for (int64_t k = first; k < last; ++k) {
        const int64_t begin = k * slab_rows_, end = std::min(rows_, begin + slab_rows_);
        Compute(begin, end, sim);
        body(at::get_thread_num(), begin, end, sim);
      }
    });
  }

 private:
  torch::Tensor Features(const torch::Tensor& f) const {
    return (bf16_ ? ToBFloat16(f) : ToFloat32(f)).contiguous();
  }

  void Compute(int64_t begin, int64_t end, float* out) const {
    const int64_t channels = f0_.size(1);
    if (bf16_) {
      const auto* a = static_cast<const uint16_t*>(f0_.data_ptr());
      GemmNTBf16(a + begin * channels, static_cast<const uint16_t*>(f1_.data_ptr()), end - begin,
                 cols_, channels, out, 0, scale_);
    } else {
      GemmNT(f0_.data_ptr<float>() + begin * channels, f1_.data_ptr<float>(), end - begin, cols_,
             channels, out, scale_);
    }
  }

  bool bf16_;
  float scale_;
  torch::Tensor f0_, f1_;
  int64_t rows_, cols_, slab_rows_ = 1;
};

// Per-thread rows of `count` floats, filled with `value`.
torch::Tensor PerThread(int64_t count, float value) {
  return torch::full({at::get_num_threads(), count}, value);
}

// Rows and columns of one batch element that take part: padded tokens have -inf similarity to
// everything, so they add nothing to any log-sum-exp, are never a maximum and never match;
// leaving them out gives the same matches.
struct Compacted {
  torch::Tensor f;      // [n, C]
  torch::Tensor index;  // [n] original token of each row, or undefined when nothing is padded
};

Compacted Compact(const torch::Tensor& f, const torch::Tensor& mask) {
  if (!mask.defined() || mask.all().item<bool>()) return {f, {}};
  const torch::Tensor index = torch::nonzero(mask).view(-1);
  return {f.index_select(0, index), index};
}

struct DualLse {
  torch::Tensor rows, cols;  // [rows], [cols]
};

// Pass 1 over the slabs: the log-sum-exp of every row and, online, of every column; with
// log_floor, also each thread's entries with row softmax above e^log_floor.
DualLse LogSumExps(const SimilaritySlabs& sims, const float* log_floor,
                   std::vector<std::vector<SimCandidate>>& candidates) {
  RECORD_FUNCTION("loflat::DualSoftmaxLse", std::vector<c10::IValue>());
  const int64_t rows = sims.rows(), cols = sims.cols(), threads = at::get_num_threads();
  DualLse lse{torch::empty({rows}), torch::empty({cols})};
  torch::Tensor col_max = PerThread(cols, kNegInf), col_sum = PerThread(cols, 0.0f);
  torch::Tensor scratch = PerThread(2 * cols, 0.0f);
  candidates.assign(threads, {});
  const auto state = [&](int64_t t) {
    return ColumnLseState{col_max[t].data_ptr<float>(), col_sum[t].data_ptr<float>()};
  };
  float* row_lse = lse.rows.data_ptr<float>();
  sims.ForEach([&](int64_t t, int64_t begin, int64_t end, const float* sim) {
    const CandidateSink sink{log_floor ? *log_floor : 0.0f, begin, &candidates[t]};
    AccumulateDualLse(sim, end - begin, cols, row_lse + begin, state(t),
                      scratch[t].data_ptr<float>(), log_floor ? &sink : nullptr);
  });
  for (int64_t t = 1; t < threads; ++t) MergeColumnLse(state(t), cols, state(0));
  FinishColumnLse(state(0), cols, lse.cols.data_ptr<float>());
  return lse;
}

// The row maxima of log P with their first columns, and the column maxima.
struct LogConfidenceExtrema {
  torch::Tensor row_max, row_arg, col_max;  // [rows], [rows] long, [cols]
};

// From the candidates: log P = 2 sim - lse_row - lse_col, as LogConfidenceMaxima computes it.
// Rows without candidates get column -1.
LogConfidenceExtrema CandidateExtrema(const std::vector<std::vector<SimCandidate>>& candidates,
                                      const DualLse& lse) {
  const int64_t rows = lse.rows.size(0), cols = lse.cols.size(0);
  LogConfidenceExtrema out{torch::full({rows}, kNegInf), torch::full({rows}, -1, torch::kLong),
                           torch::full({cols}, kNegInf)};
  const float* row_lse = lse.rows.data_ptr<float>();
  const float* col_lse = lse.cols.data_ptr<float>();
  float* row_max = out.row_max.data_ptr<float>();
  int64_t* row_arg = out.row_arg.data_ptr<int64_t>();
  float* col_max = out.col_max.data_ptr<float>();
  for (const auto& list : candidates) {
    for (const SimCandidate& c : list) {
      const float v = (2.0f * c.sim - col_lse[c.col]) - row_lse[c.row];
      if (v > row_max[c.row] || (v == row_max[c.row] && c.col < row_arg[c.row])) {
        row_max[c.row] = v;
        row_arg[c.row] = c.col;
      }
      col_max[c.col] = std::max(col_max[c.col], v);
    }
  }
  return out;
}

// Pass 2 over recomputed slabs, for thresholds too low for candidates: the same extrema over
// every entry.
LogConfidenceExtrema Extrema(const SimilaritySlabs& sims, const DualLse& lse) {
  RECORD_FUNCTION("loflat::DualSoftmaxMaxima", std::vector<c10::IValue>());
  const int64_t rows = sims.rows(), cols = sims.cols(), threads = at::get_num_threads();
  LogConfidenceExtrema out{torch::empty({rows}), torch::empty({rows}, torch::kLong),
                           torch::Tensor()};
  torch::Tensor col_max = PerThread(cols, kNegInf), scratch = PerThread(cols, 0.0f);
  sims.ForEach([&](int64_t t, int64_t begin, int64_t end, const float* sim) {
    LogConfidenceMaxima(sim, end - begin, cols, lse.rows.data_ptr<float>() + begin,
                        lse.cols.data_ptr<float>(), out.row_max.data_ptr<float>() + begin,
                        out.row_arg.data_ptr<int64_t>() + begin, col_max[t].data_ptr<float>(),
                        scratch[t].data_ptr<float>());
  });
  for (int64_t t = 1; t < threads; ++t) {
    MergeColumnMax(col_max[t].data_ptr<float>(), cols, col_max[0].data_ptr<float>());
  }
  out.col_max = col_max[0];
  return out;
}

// Mutual maxima above the threshold among allowed cells. A row whose maximum is tied keeps its
// first column, as the full-matrix extraction does, unless only a later one of the tied columns
// is a column maximum (float ties of both kinds at once: not seen in practice).
void ExtractMutual(const LogConfidenceExtrema& e, const Compacted& c0, const Compacted& c1,
                   const torch::Tensor& allowed0, const torch::Tensor& allowed1, double threshold,
                   std::vector<int64_t>& i_out, std::vector<int64_t>& j_out,
                   std::vector<float>& conf_out) {
  const auto* rmax = e.row_max.data_ptr<float>();
  const auto* rarg = e.row_arg.data_ptr<int64_t>();
  const auto* cbest = e.col_max.data_ptr<float>();
  const auto* ok0 = allowed0.data_ptr<bool>();
  const auto* ok1 = allowed1.data_ptr<bool>();
  const auto* index0 = c0.index.defined() ? c0.index.data_ptr<int64_t>() : nullptr;
  const auto* index1 = c1.index.defined() ? c1.index.data_ptr<int64_t>() : nullptr;
  for (int64_t r = 0; r < e.row_max.size(0); ++r) {
    const int64_t j = rarg[r];
    if (j < 0 || !(rmax[r] == cbest[j])) continue;
    const int64_t i0 = index0 ? index0[r] : r, j0 = index1 ? index1[j] : j;
    if (!ok0[i0] || !ok1[j0]) continue;
    const float p = std::exp(rmax[r]);
    if (!(p > threshold)) continue;
    i_out.push_back(i0);
    j_out.push_back(j0);
    conf_out.push_back(p);
  }
}

void MatchElement(const Compacted& c0, const Compacted& c1, const torch::Tensor& allowed0,
                  const torch::Tensor& allowed1, const CoarseMatchingConfig& config,
                  const StreamedMatchingOptions& options, std::vector<int64_t>& i_out,
                  std::vector<int64_t>& j_out, std::vector<float>& conf_out) {
  if (c0.f.size(0) == 0 || c1.f.size(0) == 0) return;
  const float scale =
      static_cast<float>(1.0 / (static_cast<double>(c0.f.size(1)) * config.temperature));
  const SimilaritySlabs sims(c0.f, c1.f, scale, options);
  // Candidates need row softmax > threshold; the margin covers the float rounding of P's factors.
  const bool use_candidates = config.threshold >= kMinCandidateThreshold;
  const float log_floor = static_cast<float>(std::log(config.threshold)) - 1e-3f;
  std::vector<std::vector<SimCandidate>> candidates;
  const DualLse lse = LogSumExps(sims, use_candidates ? &log_floor : nullptr, candidates);
  const LogConfidenceExtrema extrema =
      use_candidates ? CandidateExtrema(candidates, lse) : Extrema(sims, lse);
  ExtractMutual(extrema, c0, c1, allowed0, allowed1, config.threshold, i_out, j_out, conf_out);
}

torch::Tensor LongTensor(const std::vector<int64_t>& v) {
  return torch::tensor(v, torch::kLong).view(-1);
}

}  // namespace

CoarseMatches StreamedCoarseMatches(const torch::Tensor& f0_in, const torch::Tensor& f1_in,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    GridSize grid0, GridSize grid1,
                                    const CoarseMatchingConfig& config,
                                    const StreamedMatchingOptions& options) {
  torch::NoGradGuard no_grad;
  if (f0_in.dim() != 3 || f1_in.dim() != 3 || f0_in.size(0) != f1_in.size(0) ||
      f0_in.size(2) != f1_in.size(2) || f0_in.size(1) != grid0.tokens() ||
      f1_in.size(1) != grid1.tokens()) {
    throw std::invalid_argument("StreamedCoarseMatches: expected f0 [B,L,C], f1 [B,S,C] on grids");
  }
  const bool masked = mask0.defined() && mask1.defined();
  const int64_t batch = f0_in.size(0);
  torch::Tensor allowed0 =
      masked ? mask0.to(torch::kBool) : torch::ones({batch, f0_in.size(1)}, torch::kBool);
  torch::Tensor allowed1 =
      masked ? mask1.to(torch::kBool) : torch::ones({batch, f1_in.size(1)}, torch::kBool);
  if (config.border_rm > 0) {
    allowed0 = allowed0 &
               BorderAllowedCells(masked ? mask0 : torch::Tensor(), grid0, batch, config.border_rm);
    allowed1 = allowed1 &
               BorderAllowedCells(masked ? mask1 : torch::Tensor(), grid1, batch, config.border_rm);
  }
  allowed0 = allowed0.contiguous();
  allowed1 = allowed1.contiguous();

  std::vector<int64_t> b_ids, i_ids, j_ids;
  std::vector<float> mconf;
  for (int64_t b = 0; b < batch; ++b) {
    const Compacted c0 = Compact(f0_in[b], masked ? mask0[b].to(torch::kBool) : torch::Tensor());
    const Compacted c1 = Compact(f1_in[b], masked ? mask1[b].to(torch::kBool) : torch::Tensor());
    MatchElement(c0, c1, allowed0[b], allowed1[b], config, options, i_ids, j_ids, mconf);
    b_ids.resize(i_ids.size(), b);
  }
  CoarseMatches matches;
  matches.b_ids = LongTensor(b_ids);
  matches.i_ids = LongTensor(i_ids);
  matches.j_ids = LongTensor(j_ids);
  matches.mconf = torch::tensor(mconf, torch::kFloat32).view(-1);
  return matches;
}

}  // namespace loflat
