// AVX-512 variants of the elu(x) + 1 feature map (elu_feature_map.h), with the same contracts and
// signatures (the scratch unused): e^x by avx512_math.h's Exp, one pass over the values.
#pragma once

#include <cstdint>

namespace loflat::avx512 {

void EluPlusOneToken(const float* x, int64_t c, float* out);
void EluPlusOneToken(const uint16_t* x, int64_t c, float* out);
void EluPlusOneInPlace(float* x, int64_t n, float* scratch);

}  // namespace loflat::avx512
