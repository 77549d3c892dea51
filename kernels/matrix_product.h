// x w^T for the fast path: weights held as 1x1 convolution filters, float32 products run as
// oneDNN's 1x1 convolution over channels-last rows, faster than torch::mm's OpenBLAS sgemm (whose
// threads also spin after a call and slow the next stage); bf16 products run as per-thread row
// blocks of oneDNN's gemm (ProductBf16Rows).
#pragma once

#include <torch/torch.h>

namespace loflat {

// w [out, in] as a Product filter [out, in, 1, 1] in `dtype`.
torch::Tensor ProductWeight(const torch::Tensor& w, torch::ScalarType dtype);

// x [..., in] times w^T for a filter w from ProductWeight; x is converted to w's dtype; float32
// result [..., out].
torch::Tensor Product(const torch::Tensor& x, const torch::Tensor& w);

// The same product left in w's dtype, for consumers that read bf16 rows themselves (the fused
// kernels): widening a bf16 product to float32 is a pass over memory of its own.
torch::Tensor ProductInWeightType(const torch::Tensor& x, const torch::Tensor& w);

// c [m, n] = a [m, k] b [n, k]^T, row-major and contiguous, by oneDNN's gemm: float32, and bf16
// inputs (raw bits) with float32 accumulation and result, the coarse similarity on the bf16 path,
// whose values decide the matches (LibTorch 1.13's bf16 products return bf16, rounding the
// similarities). oneDNN is the libdnnl LibTorch links. Inside a parallel region they run
// on the calling thread, so that each thread can compute its own row blocks (the streamed
// matching). c = alpha a b^T where alpha is given (a scale applied to the float32 sums, so that
// bf16 inputs need not be rescaled and rounded again). Throw std::runtime_error if oneDNN fails.
void GemmNT(const float* a, const float* b, int64_t m, int64_t n, int64_t k, float* c,
            float alpha = 1.0f);
// GemmNTBf16's a may have a row stride lda >= k (0: k).
void GemmNTBf16(const uint16_t* a, const uint16_t* b, int64_t m, int64_t n, int64_t k, float* c,
                int64_t lda = 0, float alpha = 1.0f);

// Rows per block of the per-thread blocked products (ProductBf16Rows, the fused layer output):
// the fastest block for the transformers' products; fewer rows repack the weights more often.
constexpr int64_t kProductBlockRows = 256;

// Block rows of at most `most` (>= 1) that split `rows` into a multiple of the intra-op threads'
// count of blocks, so that they all get the same work (4800 rows in 256-row blocks would give one
// thread 10 blocks and the other 9): the blocked products and the streamed matching's slabs.
int64_t BalancedBlockRows(int64_t rows, int64_t most = kProductBlockRows);

// x [N, in] (float32 or bf16 rows at one stride, e.g. a narrowed view; anything else is
// widened to float32 first) times the bf16 filter w [out, in, 1, 1] from ProductWeight: bf16
// [N, out], float32 accumulation rounded once. Throws std::invalid_argument for bad shapes.
torch::Tensor ProductBf16Rows(const torch::Tensor& x, const torch::Tensor& w);

}  // namespace loflat
