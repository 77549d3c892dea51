// phi_p of focused linear attention for one token's c channels (the map of the coarse
// transformer's attention kernels, FusedFocusedLinearAttention and FusedFocusedAttentionBf16):
//   y = (relu(x) + kernel_eps) * inv_scale,  out = ||y|| / ||y^p|| * y^p,
// computed as (y / max y)^p where ||y^p||^2 would over- or underflow float32 (as the trainable
// model does). x float32 or bf16 bits; out c floats.
#pragma once

#include <cstdint>

namespace loflat {

void FocusedToken(const float* x, const float* inv_scale, int64_t c, float kernel_eps, float p,
                  float* out);
void FocusedToken(const uint16_t* x, const float* inv_scale, int64_t c, float kernel_eps, float p,
                  float* out);

}  // namespace loflat
