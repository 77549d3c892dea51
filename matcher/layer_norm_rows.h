// The row loops of FusedLayerNorm (layer_norm_kernel.h): their arguments, shared by the
// portable loops and the AVX-512 ones (layer_norm_kernel_avx512.cc).
#pragma once

#include <cstdint>

namespace loflat {

struct LayerNormRows {
  const void* x;  // float32, or bf16 bits where x_bf16
  int64_t x_stride;
  const void* residual;  // nullptr: none
  int64_t residual_stride;
  const float* weight;
  const float* bias;
  float eps;
  void* out;  // contiguous rows of c
  int64_t c;
  bool x_bf16, residual_bf16, out_bf16;
};

}  // namespace loflat
