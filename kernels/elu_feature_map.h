// elu(x) + 1, the feature map of LoFTR's linear attention (the fine stage), for the kernels that
// map rows they hold: e^x where x <= 0 (exactly elu + 1 there), x + 1 elsewhere, with AVX-512
// variants (kernels/dispatch.h). FusedEluFeatureMap (linear_attention_kernel.h) maps tensors.
#pragma once

#include <cstdint>

namespace loflat {

// One token's c values (float32 or bf16 bits) into out.
void EluPlusOneToken(const float* x, int64_t c, float* out);
void EluPlusOneToken(const uint16_t* x, int64_t c, float* out);

// x <- elu(x) + 1 over n dense floats; scratch holds n floats.
void EluPlusOneInPlace(float* x, int64_t n, float* scratch);

}  // namespace loflat
