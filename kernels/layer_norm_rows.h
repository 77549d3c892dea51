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

// The row loops come in one instantiation per input x residual x output dtype (f: float32,
// b: bf16 bits): LOFLAT_LAYER_NORM_DTYPES(V) expands V(Name, In, Res, Out) for each, and
// LOFLAT_LAYER_NORM_TABLE lists the names in the order that LayerNormVariant indexes.
#define LOFLAT_LAYER_NORM_DTYPES(V)     \
  V(RowsFFF, float, float, float)       \
  V(RowsFFB, float, float, uint16_t)    \
  V(RowsFBF, float, uint16_t, float)    \
  V(RowsFBB, float, uint16_t, uint16_t) \
  V(RowsBFF, uint16_t, float, float)    \
  V(RowsBFB, uint16_t, float, uint16_t) \
  V(RowsBBF, uint16_t, uint16_t, float) \
  V(RowsBBB, uint16_t, uint16_t, uint16_t)
#define LOFLAT_LAYER_NORM_TABLE \
  { RowsFFF, RowsFFB, RowsFBF, RowsFBB, RowsBFF, RowsBFB, RowsBBF, RowsBBB }

inline int LayerNormVariant(const LayerNormRows& a) {
  return (a.x_bf16 ? 4 : 0) + (a.residual_bf16 ? 2 : 0) + (a.out_bf16 ? 1 : 0);
}

}  // namespace loflat
