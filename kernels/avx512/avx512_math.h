// Vector helpers for the AVX-512 variants (kernels/avx512/*.cc): masks for row tails, float32 and
// bf16 loads and stores, e^x. Inlined into their LOFLAT_AVX512 (or LOFLAT_AVX512_BF16) callers;
// include only from those files.
#pragma once

#if defined(__GNUC__) && defined(__x86_64__)

// GCC 12's own intrinsics (_mm512_undefined_ps inside the masked loads and reductions) trip
// -Wmaybe-uninitialized and -Wuninitialized.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>

#include <cstdint>

#include "kernels/avx512/avx512_target.h"

namespace loflat::avx512 {

constexpr int64_t kLanes = 16;

// Lanes [j, j + 16) that lie inside n.
LOFLAT_AVX512_INLINE __mmask16 Lanes(int64_t j, int64_t n) {
  return n - j >= kLanes ? __mmask16{0xFFFF} : static_cast<__mmask16>((1u << (n - j)) - 1u);
}

// 16 values (the lanes in `in`, others 0) as float32.
LOFLAT_AVX512_INLINE __m512 Load(const float* p, __mmask16 in) {
  return _mm512_maskz_loadu_ps(in, p);
}
LOFLAT_AVX512_INLINE __m512 Load(const uint16_t* p, __mmask16 in) {
  const __m512i wide = _mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(in, p));
  return _mm512_castsi512_ps(_mm512_slli_epi32(wide, 16));
}

// bf16 bits of v (in the low halves of the 32-bit lanes), rounded to nearest even with NaN as
// the quiet NaN 0x7FC0: FloatToBf16Bits (bf16_bits.h).
LOFLAT_AVX512_INLINE __m512i Bf16Bits(__m512 v) {
  const __m512i bits = _mm512_castps_si512(v);
  const __m512i odd = _mm512_and_si512(_mm512_srli_epi32(bits, 16), _mm512_set1_epi32(1));
  const __m512i rounded = _mm512_srli_epi32(
      _mm512_add_epi32(bits, _mm512_add_epi32(odd, _mm512_set1_epi32(0x7FFF))), 16);
  return _mm512_mask_mov_epi32(rounded, _mm512_cmp_ps_mask(v, v, _CMP_UNORD_Q),
                               _mm512_set1_epi32(0x7FC0));
}

// Stores the lanes in `in`, as float32 or as bf16 (Bf16Bits).
LOFLAT_AVX512_INLINE void Store(float* p, __mmask16 in, __m512 v) {
  _mm512_mask_storeu_ps(p, in, v);
}
LOFLAT_AVX512_INLINE void Store(uint16_t* p, __mmask16 in, __m512 v) {
  _mm256_mask_storeu_epi16(p, in, _mm512_cvtepi32_epi16(Bf16Bits(v)));
}

// e^x as 2^(x log2 e): k = round, 2^f for |f| <= 1/2 by Cephes' exp2f polynomial (about 2 ulp),
// scaled by 2^k with vscalefps. Inputs below -87 give about e^-87 (as the portable ExpBody);
// callers pass x <= 88.
LOFLAT_AVX512_INLINE __m512 Exp(__m512 x) {
  const __m512 t = _mm512_max_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                 _mm512_set1_ps(-125.0f));
  const __m512 k = _mm512_roundscale_ps(t, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m512 f = _mm512_sub_ps(t, k);
  __m512 p = _mm512_set1_ps(1.535336188319500e-4f);
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.339887440266574e-3f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(9.618437357674640e-3f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(5.550332471162809e-2f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(2.402264791363012e-1f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(6.931472028550421e-1f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
  return _mm512_scalef_ps(p, k);
}

}  // namespace loflat::avx512

#endif
