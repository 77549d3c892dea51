// The AVX512-BF16 variant of FusedFocusedAttentionBf16 (focused_attention_kernel.h), its only
// one: the sums run on vdpbf16ps, 32 multiply-adds of bf16 pairs into float32 lanes per
// instruction, twice the float32 FMA's rate.
#pragma once

#include "kernels/focused_attention_args.h"

namespace loflat::avx512 {

// The kernel over at::parallel_for's threads: K V and the key sums of every (batch element,
// head), then the queries a block at a time with the block's depth-wise branch.
void FocusedAttentionBf16(const FocusedAttentionArgs& args);

}  // namespace loflat::avx512
