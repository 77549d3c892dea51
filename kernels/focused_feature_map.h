// phi_p, the feature map of focused linear attention, for one token's c channels:
//   y = (relu(x) + kernel_eps) / scale,  phi = ||y|| / ||y^p|| * y^p,
// computed as (y / max y)^p where ||y^p||^2 would over- or underflow float32 (as the trainable
// model does). The coarse transformer's attention kernels (FusedFocusedLinearAttention and
// FusedFocusedAttentionBf16) apply it to q and k as they read them.
#pragma once

#include <torch/torch.h>

#include <cstdint>

namespace loflat {

struct FocusedFeatureMap {
  torch::Tensor scale;  // [C] (any shape with C elements), positive
  double p = 3.0;       // >= 1
  double kernel_eps = 1e-6;
};

// phi_p of x (c float32 values or bf16 bits) into out (c floats), with inv_scale = 1 / scale.
void ApplyFocusedFeatureMap(const float* x, const float* inv_scale, int64_t c, float kernel_eps,
                            float p, float* out);
void ApplyFocusedFeatureMap(const uint16_t* x, const float* inv_scale, int64_t c, float kernel_eps,
                            float p, float* out);

}  // namespace loflat
