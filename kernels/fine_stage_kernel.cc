#include "kernels/fine_stage_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

#include "kernels/bf16_narrowing.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/linear_attention_kernel.h"
#include "kernels/matrix_product.h"
#include "kernels/window_rows.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("FusedFineStage: " + what);
}

const uint16_t* Bits(const torch::Tensor& t) {
  return static_cast<const uint16_t*>(t.data_ptr());
}

void CheckFilter(const torch::Tensor& w, int64_t out, int64_t in, const char* name) {
  if (!w.defined() || w.scalar_type() != torch::kBFloat16 || !w.is_contiguous() || w.dim() < 2 ||
      w.size(0) != out || w.size(1) != in || w.numel() != out * in) {
    Fail(std::string(name) + " must be a contiguous bf16 filter [" + std::to_string(out) + ", " +
         std::to_string(in) + "]");
  }
}

// dots[t] = <rows[t], centre> in float64 for `taps` rows of c floats, over 8 independent partial
// sums, which vectorise: one float64 accumulator would be a serial chain of adds.
LOFLAT_MULTIVERSION void TapDots(const float* __restrict rows, const float* __restrict centre,
                                 int64_t taps, int64_t c, double* __restrict dots) {
  constexpr int64_t kLanes = 8;
  const int64_t whole = c - c % kLanes;
  for (int64_t t = 0; t < taps; ++t) {
    const float* __restrict row = rows + t * c;
    double lanes[kLanes] = {};
    for (int64_t j = 0; j < whole; j += kLanes) {
      for (int64_t u = 0; u < kLanes; ++u) {
        lanes[u] += static_cast<double>(row[j + u]) * static_cast<double>(centre[j + u]);
      }
    }
    for (int64_t j = whole; j < c; ++j) lanes[0] += static_cast<double>(row[j]) * centre[j];
    double dot = 0;
    for (int64_t u = 0; u < kLanes; ++u) dot += lanes[u];
    dots[t] = dot;
  }
}

// rows[t] += context for `taps` rows of c floats (the merge's coarse share), multiversioned so
// that it is not left in the baseline build's SSE2.
LOFLAT_MULTIVERSION void AddToRows(float* __restrict rows, const float* __restrict context,
                                   int64_t taps, int64_t c) {
  for (int64_t t = 0; t < taps; ++t) {
    for (int64_t j = 0; j < c; ++j) rows[t * c + j] += context[j];
  }
}

// A side's inputs in the layouts the blocks read.
struct Side {
  torch::Tensor table, b_ids, cell_ids, context;
  int64_t height, width, coarse_width;
  bool bf16;
};

Side CheckSource(const WindowSource& s, int64_t c, const char* name) {
  const std::string n = name;
  if (!s.table.defined() || s.table.dim() != 2 || s.table.size(1) != c) {
    Fail(n + ".table must be [rows, " + std::to_string(c) + "]");
  }
  if (s.table.scalar_type() != torch::kFloat32 && s.table.scalar_type() != torch::kBFloat16) {
    Fail(n + ".table must be float32 or bf16");
  }
  if (s.height <= 0 || s.width <= 0 || s.table.size(0) % (s.height * s.width) != 0) {
    Fail(n + ": the table's rows must be a whole number of height x width maps");
  }
  if (s.coarse_width <= 0) Fail(n + ".coarse_width must be positive");
  if (!s.b_ids.defined() || !s.cell_ids.defined() || s.b_ids.dim() != 1 ||
      s.cell_ids.sizes() != s.b_ids.sizes()) {
    Fail(n + ": b_ids and cell_ids must be [M]");
  }
  const int64_t m = s.b_ids.size(0);
  if (!s.context.defined() || s.context.dim() != 2 || s.context.size(0) != m ||
      s.context.size(1) != c) {
    Fail(n + ".context must be [M, " + std::to_string(c) + "]");
  }
  Side side{s.table.contiguous(),
            s.b_ids.to(torch::kLong).contiguous(),
            s.cell_ids.to(torch::kLong).contiguous(),
            s.context.to(torch::kFloat32).contiguous(),
            s.height,
            s.width,
            s.coarse_width,
            s.table.scalar_type() == torch::kBFloat16};
  const int64_t batch = s.table.size(0) / (s.height * s.width);
  if (m > 0 && (side.b_ids.min().item<int64_t>() < 0 || side.b_ids.max().item<int64_t>() >= batch ||
                side.cell_ids.min().item<int64_t>() < 0)) {
    Fail(n + ": b_ids must lie in [0, " + std::to_string(batch) + ") and cell_ids be >= 0");
  }
  return side;
}

// Per-thread rows of one block of matches.
struct BlockRows {
  BlockRows(int64_t rows, int64_t c, int64_t taps, int64_t heads, const LayerOutputBlock& layer)
      : in16(static_cast<size_t>(rows * c)),
        x{std::vector<float>(static_cast<size_t>(rows * c)),
          std::vector<float>(static_cast<size_t>(rows * c))},
        products(static_cast<size_t>(rows * 5 * c)),
        attended(static_cast<size_t>(rows * c)),
        attention(EluWindowScratchFloats(taps, taps, c, heads)),
        heat(static_cast<size_t>(taps)),
        output(layer, rows) {}
  std::vector<uint16_t> in16;  // a product's bf16 input
  std::vector<float> x[2];     // the two sides' features
  std::vector<float> products;
  std::vector<uint16_t> attended;
  std::vector<float> attention;
  std::vector<double> heat;  // one window's similarities
  LayerOutputBlock::Scratch output;
};

class FineBlocks {
 public:
  FineBlocks(const Side* sides, const FineStageWeights& w, const std::vector<LayerOutputBlock>& out,
             int64_t c, int window, int stride)
      : sides_(sides),
        w_(w),
        out_(out),
        c_(c),
        window_(window),
        stride_(stride),
        taps_(int64_t{window} * window) {}

  // Matches [first, first + count) through every step; rows.x then holds their final features.
  void Run(int64_t first, int64_t count, BlockRows& rows) const {
    const int64_t n = count * taps_;
    for (int s = 0; s < 2; ++s) Merge(sides_[s], first, count, rows, rows.x[s].data());
    for (size_t i = 0; i < w_.layers.size(); ++i) {
      const WindowLayerWeights& layer = w_.layers[i];
      if (layer.self) {
        for (auto& x : rows.x) Self(layer, out_[i], x.data(), n, rows);
      } else {
        Cross(layer, out_[i], rows.x[0].data(), rows.x[1].data(), n, rows);
        Cross(layer, out_[i], rows.x[1].data(), rows.x[0].data(), n, rows);
      }
    }
  }

  // FineExpectation of the block's match k from its final features into e (3 floats).
  void Expectation(BlockRows& rows, int64_t k, float* e) const {
    const float* centre = rows.x[0].data() + (k * taps_ + taps_ / 2) * c_;
    const float* f1 = rows.x[1].data() + k * taps_ * c_;
    const double inv_sqrt_c = 1.0 / std::sqrt(static_cast<double>(c_));
    std::vector<double>& sim = rows.heat;
    TapDots(f1, centre, taps_, c_, sim.data());
    double top = -INFINITY;
    for (int64_t t = 0; t < taps_; ++t) {
      sim[t] *= inv_sqrt_c;
      top = std::max(top, sim[t]);
    }
    double total = 0, mx = 0, my = 0, mxx = 0, myy = 0;
    for (int64_t t = 0; t < taps_; ++t) {
      const double p = std::exp(sim[t] - top);
      const double gx = Axis(t % window_), gy = Axis(t / window_);
      total += p;
      mx += p * gx;
      my += p * gy;
      mxx += p * gx * gx;
      myy += p * gy * gy;
    }
    mx /= total;
    my /= total;
    const double vx = mxx / total - mx * mx, vy = myy / total - my * my;
    e[0] = static_cast<float>(mx);
    e[1] = static_cast<float>(my);
    e[2] = static_cast<float>(std::sqrt(std::max(vx, 1e-10)) + std::sqrt(std::max(vy, 1e-10)));
  }

 private:
  double Axis(int64_t i) const { return -1.0 + 2.0 * static_cast<double>(i) / (window_ - 1); }

  // The window rows narrowed into rows.in16, then x = merge_window(rows) + context.
  void Merge(const Side& side, int64_t first, int64_t count, BlockRows& rows, float* x) const {
    const int64_t c = c_;
    const int64_t* b = side.b_ids.data_ptr<int64_t>();
    const int64_t* ids = side.cell_ids.data_ptr<int64_t>();
    const auto row_bytes = static_cast<size_t>(c) * (side.bf16 ? 2 : 4);
    const auto* table = static_cast<const char*>(side.table.data_ptr());
    // float32 rows are staged in x (overwritten by the product) and narrowed at once.
    auto* dst = side.bf16 ? reinterpret_cast<char*>(rows.in16.data()) : reinterpret_cast<char*>(x);
    for (int64_t m = first; m < first + count; ++m) {
      dst = CopyWindowRows(table, row_bytes, side.height, side.width, b[m], ids[m],
                           side.coarse_width, stride_, window_, dst);
    }
    const int64_t n = count * taps_;
    if (!side.bf16) NarrowRowsToBf16(x, c, n, c, rows.in16.data(), c);
    GemmNTBf16(rows.in16.data(), Bits(w_.merge_window), n, c, c, x);
    const float* context = side.context.data_ptr<float>();
    for (int64_t k = 0; k < count; ++k) {
      AddToRows(x + k * taps_ * c, context + (first + k) * c, taps_, c);
    }
  }

  // Each window's attention of q, k, v rows (strided in rows.products) into rows.attended.
  void Attend(const float* q, int64_t q_stride, const float* k, const float* v, int64_t kv_stride,
              int64_t n, BlockRows& rows) const {
    for (int64_t r = 0; r < n; r += taps_) {
      const EluWindowRows window{q + r * q_stride,
                                 q_stride,
                                 k + r * kv_stride,
                                 kv_stride,
                                 v + r * kv_stride,
                                 kv_stride,
                                 taps_,
                                 taps_,
                                 c_,
                                 w_.attention_eps,
                                 rows.attended.data() + r * c_,
                                 c_};
      EluWindowAttention(window, w_.heads, rows.attention.data());
    }
  }

  void Self(const WindowLayerWeights& layer, const LayerOutputBlock& out, float* x, int64_t n,
            BlockRows& rows) const {
    const int64_t c = c_, stride = 5 * c;
    float* const p = rows.products.data();
    NarrowRowsToBf16(x, c, n, c, rows.in16.data(), c);
    GemmNTBf16(rows.in16.data(), Bits(layer.w_self), n, stride, c, p);
    Attend(p, stride, p + c, p + 2 * c, stride, n, rows);
    out.Run(rows.attended.data(), c, p + 3 * c, stride, x, c, n, x, rows.output);
  }

  // x <- layer(x, source): the queries and the MLP's x-half from x, keys and values from source.
  void Cross(const WindowLayerWeights& layer, const LayerOutputBlock& out, float* x,
             const float* source, int64_t n, BlockRows& rows) const {
    const int64_t c = c_;
    float* const pq = rows.products.data();
    float* const pkv = pq + n * 3 * c;
    NarrowRowsToBf16(x, c, n, c, rows.in16.data(), c);
    GemmNTBf16(rows.in16.data(), Bits(layer.w_qh), n, 3 * c, c, pq);
    NarrowRowsToBf16(source, c, n, c, rows.in16.data(), c);
    GemmNTBf16(rows.in16.data(), Bits(layer.w_kv), n, 2 * c, c, pkv);
    Attend(pq, 3 * c, pkv, pkv + c, 2 * c, n, rows);
    out.Run(rows.attended.data(), c, pq + c, 3 * c, x, c, n, x, rows.output);
  }

  const Side* sides_;
  const FineStageWeights& w_;
  const std::vector<LayerOutputBlock>& out_;
  const int64_t c_;
  const int window_, stride_;
  const int64_t taps_;
};

}  // namespace

FineStageResult FusedFineStage(const WindowSource& source0, const WindowSource& source1,
                               const FineStageWeights& weights, int window, int stride,
                               bool keep_features) {
  RECORD_FUNCTION("loflat::FusedFineStage", std::vector<c10::IValue>());
  if (window < 3 || window % 2 == 0) Fail("window must be odd and >= 3");
  if (stride < 1) Fail("stride must be >= 1");
  if (weights.layers.empty()) Fail("no layers");
  if (!weights.merge_window.defined() || weights.merge_window.dim() < 2) {
    Fail("merge_window must be a bf16 filter [C, C]");
  }
  const int64_t c = weights.merge_window.size(0);
  CheckFilter(weights.merge_window, c, c, "merge_window");
  if (weights.heads <= 0 || c % weights.heads != 0) Fail("C must be a multiple of the heads");
  std::vector<LayerOutputBlock> outputs;
  for (const WindowLayerWeights& layer : weights.layers) {
    if (layer.self) {
      CheckFilter(layer.w_self, 5 * c, c, "w_self");
    } else {
      CheckFilter(layer.w_qh, 3 * c, c, "w_qh");
      CheckFilter(layer.w_kv, 2 * c, c, "w_kv");
    }
    outputs.emplace_back(layer.out);
    if (outputs.back().channels() != c || outputs.back().hidden() != 2 * c) {
      Fail("each layer's output needs C channels and a 2C-wide MLP");
    }
  }
  const Side sides[2] = {CheckSource(source0, c, "source0"), CheckSource(source1, c, "source1")};
  const int64_t m = sides[0].b_ids.size(0);
  if (sides[1].b_ids.size(0) != m) Fail("the two sources have different match counts");

  const int64_t taps = int64_t{window} * window;
  FineStageResult result;
  result.expectation = torch::empty({m, 3});
  if (keep_features) {
    result.features0 = torch::empty({m, taps, c});
    result.features1 = torch::empty({m, taps, c});
  }
  if (m == 0) return result;
  const FineBlocks blocks(sides, weights, outputs, c, window, stride);
  const int64_t per_block = kFineStageBlockMatches;
  const int64_t count = (m + per_block - 1) / per_block;
  float* const expectation = result.expectation.data_ptr<float>();
  at::parallel_for(0, count, 1, [&](int64_t begin, int64_t end) {
    BlockRows rows(per_block * taps, c, taps, weights.heads, outputs.front());
    for (int64_t block = begin; block < end; ++block) {
      const int64_t first = block * per_block, n = std::min(m - first, per_block);
      blocks.Run(first, n, rows);
      for (int64_t k = 0; k < n; ++k) blocks.Expectation(rows, k, expectation + (first + k) * 3);
      if (keep_features) {
        const auto bytes = static_cast<size_t>(n * taps * c) * sizeof(float);
        std::memcpy(result.features0.data_ptr<float>() + first * taps * c, rows.x[0].data(), bytes);
        std::memcpy(result.features1.data_ptr<float>() + first * taps * c, rows.x[1].data(), bytes);
      }
    }
  });
  return result;
}

}  // namespace loflat
