// The second half of an encoder layer on the bf16 fast path, fused per block of token rows:
//   out = x + LN2(W2 relu(hx + Wm LN1(Wmerge a))),
// a the attention's output, hx the first MLP layer's share of the layer input (sliced from the
// layer's fused input product), LN1 / LN2 the layer's norms.
//
// Each thread takes blocks of rows through all three products (oneDNN's gemm on the calling
// thread, float32 results) and the steps between them while the block sits in L2: run as whole
// tensors, the two LayerNorms, the add + ReLU and the narrowing of each product's output would be
// passes over memory that keep the 2-core coarse transformer well below the products' peak.
// Each product's result stays float32 up to its consumer, which narrows once (LN1 and the ReLU
// write the next product's bf16 input).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace loflat {

struct LayerOutputWeights {
  // bf16 product filters (ProductWeight): merge [C, C], mlp_m [H, C], mlp2 [C, H].
  torch::Tensor merge, mlp_m, mlp2;
  torch::Tensor norm1_weight, norm1_bias, norm2_weight, norm2_bias;  // [C]
  double norm1_eps = 1e-5, norm2_eps = 1e-5;
};

// The same steps for one block of rows on the calling thread, for kernels that hold the rows
// themselves (the fused fine stage). Checks the weights once; the LayerNorms' parameters are
// kept as contiguous float32.
class LayerOutputBlock {
 public:
  // Per-thread buffers for blocks of up to `rows` rows.
  class Scratch {
   public:
    Scratch(const LayerOutputBlock& block, int64_t rows);

   private:
    friend class LayerOutputBlock;
    int64_t rows_;
    std::vector<float> acc_, norm_;
    std::vector<uint16_t> message_, hidden_;
  };

  explicit LayerOutputBlock(const LayerOutputWeights& w);  // std::invalid_argument if unfit
  int64_t channels() const { return c_; }
  int64_t hidden() const { return hidden_; }

  // n <= scratch's rows: a (bf16 bits, row stride lda), hx (float32 or bf16, hx_stride), the
  // residual x (float32, x_stride) into out (n contiguous rows of C; may be x when x_stride is C,
  // each row is read before it is written).
  void Run(const uint16_t* a, int64_t lda, const float* hx, int64_t hx_stride, const float* x,
           int64_t x_stride, int64_t n, float* out, Scratch& scratch) const;
  void Run(const uint16_t* a, int64_t lda, const uint16_t* hx, int64_t hx_stride, const float* x,
           int64_t x_stride, int64_t n, float* out, Scratch& scratch) const;

 private:
  template <typename Hx>
  void RunRows(const uint16_t* a, int64_t lda, const Hx* hx, int64_t hx_stride, const float* x,
               int64_t x_stride, int64_t n, float* out, Scratch& scratch) const;

  LayerOutputWeights w_;
  torch::Tensor n1w_, n1b_, n2w_, n2b_;  // float32, contiguous
  int64_t c_ = 0, hidden_ = 0;
};

// attended [..., C] float32 or bf16, hx [..., H] bf16 and x [..., C] float32, all with the same
// leading sizes, unit channel strides and rows at one stride (narrowed views included). Returns
// contiguous float32 [..., C]: `out` where given (x's shape, contiguous float32, apart from the
// inputs; e.g. one half of a buffer that joins two images' tokens for the next batched self
// layer, which then needs no concatenation), else a new tensor. Throws std::invalid_argument for
// inconsistent shapes or dtypes.
torch::Tensor FusedLayerOutput(const torch::Tensor& attended, const torch::Tensor& hx,
                               const torch::Tensor& x, const LayerOutputWeights& w,
                               const torch::Tensor& out = {});

}  // namespace loflat
