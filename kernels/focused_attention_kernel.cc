#include "kernels/focused_attention_kernel.h"

#include <ATen/record_function.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/avx512/focused_attention_kernel_avx512.h"
#include "kernels/dispatch.h"
#include "kernels/focused_attention_args.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("FusedFocusedAttentionBf16: " + what);
}

// No portable variant: where none runs, callers take the separate steps.
constexpr KernelVariants<void(const FocusedAttentionArgs&)> kFocusedAttention{
    nullptr, nullptr, LOFLAT_AVX512_VARIANT(avx512::FocusedAttentionBf16)};

Bf16Rows ViewRows(const torch::Tensor& x) {
  return {static_cast<const uint16_t*>(x.data_ptr()), x.stride(0), x.stride(1)};
}

// A [B, N] bool mask as contiguous bytes (null when undefined), checked against x [B, N, C].
torch::Tensor TokenMask(const torch::Tensor& mask, const torch::Tensor& x,
                        const std::string& what) {
  if (!mask.defined()) return {};
  if (mask.dim() != 2 || mask.size(0) != x.size(0) || mask.size(1) != x.size(1))
    Fail(what + " must be [B, N] for its [B, N, C] input");
  return mask.to(torch::kBool).contiguous();
}

// Throws where FusedFocusedAttentionBf16 does not take its arguments (the header's list).
void CheckArguments(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                    int64_t heads, const FocusedFeatureMap& map,
                    const LinearAttentionScales& scales, const DepthwiseBranch& depthwise) {
  if (!FocusedAttentionBf16Applies(q, k, v, heads)) {
    Fail("needs AVX512-BF16 and bf16 [B, N, C] rows with 32-wide heads");
  }
  if (k.sizes() != v.sizes()) Fail("k and v differ in shape");
  if (q.size(0) != k.size(0) || q.size(2) != k.size(2)) Fail("q and k differ in batch or channels");
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  if (scales.kv_scale.numel() != batch || scales.k_scale.numel() != batch)
    Fail("kv_scale and k_scale need one value per batch element");
  if (map.scale.numel() != c) Fail("the map's scale needs one value per channel");
  if (map.p < 1.0) Fail("p must be >= 1");
  if (depthwise.weight.defined()) {
    const torch::Tensor& w = depthwise.weight;
    if (w.dim() != 4 || w.size(0) != c || w.size(1) != 1 || w.size(2) != w.size(3) ||
        w.size(2) % 2 == 0 || !depthwise.bias.defined() || depthwise.bias.numel() != c)
      Fail("the depth-wise filter must be [C, 1, k, k] with k odd, its bias [C]");
    if (depthwise.height <= 0 || depthwise.width <= 0 || depthwise.height * depthwise.width != l ||
        l != s)
      Fail("the depth-wise branch needs L = S = height * width");
  }
}

}  // namespace

bool FocusedAttentionBf16Runs(int64_t channels, int64_t heads) {
  return kFocusedAttention.Active() != nullptr && heads > 0 &&
         channels == heads * kFocusedAttentionHead;
}

bool FocusedAttentionBf16Applies(const torch::Tensor& q, const torch::Tensor& k,
                                 const torch::Tensor& v, int64_t heads) {
  for (const torch::Tensor* x : {&q, &k, &v}) {
    if (x->scalar_type() != torch::kBFloat16 || x->dim() != 3 || x->stride(2) != 1) return false;
  }
  return FocusedAttentionBf16Runs(q.size(2), heads);
}

torch::Tensor FusedFocusedAttentionBf16(
    const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v, int64_t heads,
    const FocusedFeatureMap& map, const torch::Tensor& q_mask_in, const torch::Tensor& kv_mask_in,
    const LinearAttentionScales& scales, const DepthwiseBranch& depthwise,
    torch::ScalarType out_type) {
  RECORD_FUNCTION("loflat::FusedFocusedAttentionBf16", std::vector<c10::IValue>({q, k}));
  CheckArguments(q, k, v, heads, map, scales, depthwise);
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const bool branch = depthwise.weight.defined();
  const torch::Tensor q_mask = TokenMask(q_mask_in, q, "q_mask");
  const torch::Tensor kv_mask = TokenMask(kv_mask_in, k, "kv_mask");
  if (out_type != torch::kFloat32 && out_type != torch::kBFloat16) {
    Fail("the output must be float32 or bf16");
  }
  torch::Tensor out = torch::empty({batch, l, c}, q.options().dtype(out_type));
  if (out.numel() == 0) return out;
  const torch::Tensor inv_scale = (1.0 / map.scale.to(torch::kFloat32)).contiguous().view({-1});
  const torch::Tensor kv_scale = scales.kv_scale.to(torch::kFloat32).contiguous().view({-1});
  const torch::Tensor k_scale = scales.k_scale.to(torch::kFloat32).contiguous().view({-1});
  torch::Tensor taps, bias;
  int64_t kk = 0;
  if (branch) {
    kk = depthwise.weight.size(2);
    // [C, 1, k, k] -> [k * k, C]: a tap's 16-channel slice is one load.
    taps = depthwise.weight.to(torch::kFloat32).reshape({c, kk * kk}).t().contiguous();
    bias = depthwise.bias.to(torch::kFloat32).contiguous();
  }
  const FocusedAttentionArgs args{ViewRows(q),
                                  ViewRows(k),
                                  ViewRows(v),
                                  q_mask.defined() ? q_mask.data_ptr<bool>() : nullptr,
                                  kv_mask.defined() ? kv_mask.data_ptr<bool>() : nullptr,
                                  batch,
                                  l,
                                  s,
                                  c,
                                  heads,
                                  inv_scale.data_ptr<float>(),
                                  static_cast<float>(map.kernel_eps),
                                  static_cast<float>(map.p),
                                  kv_scale.data_ptr<float>(),
                                  k_scale.data_ptr<float>(),
                                  static_cast<float>(scales.out_scale),
                                  static_cast<float>(scales.eps),
                                  branch ? taps.data_ptr<float>() : nullptr,
                                  branch ? bias.data_ptr<float>() : nullptr,
                                  depthwise.height,
                                  depthwise.width,
                                  kk,
                                  out.data_ptr(),
                                  out_type == torch::kBFloat16};
  kFocusedAttention.Active()(args);
  return out;
}

}  // namespace loflat
