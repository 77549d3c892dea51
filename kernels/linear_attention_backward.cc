// FusedLinearAttentionBackward and LinearAttentionWithGrad (linear_attention_kernel.h): the
// training path's gradients, recomputing each head's K V instead of storing it.
#include "kernels/linear_attention_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <vector>

#include "kernels/head_size_variants.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/linear_attention_heads.h"
#include "kernels/linear_attention_inputs.h"

namespace loflat {
namespace {

using linear_attention::CheckShapes;
using linear_attention::Fail;
using linear_attention::Float32Rows;
using linear_attention::ScaleVector;

// The backward of one (batch element, head): with n_t = q_t KV, d_t = q_t . ksum + eps and
// out_t = os n_t / d_t, for g_t = dL/dout_t:
//   dn_t = os g_t / d_t,  dd_t = -(g_t . out_t) / d_t,  dq_t = KV dn_t + ksum dd_t,
//   dKV = sum_t q_t dn_t^T,  dksum = sum_t q_t dd_t,
//   dk_s = a dKV v_s + c dksum,  dv_s = a dKV^T k_s.
// kv and ksum hold the scaled forward values. Every inner loop is an axpy over a contiguous row
// (products with KV and dKV go through their transposes): GCC does not vectorise the float sums
// of a dot-product form without -ffast-math.
struct BackwardScratch {
  float *kvt, *dkv, *dkvt, *dksum, *dn, *num;  // dh^2, dh^2, dh^2, dh, dh, dh floats
};

template <int64_t kDh>
LOFLAT_INLINE void BackwardHeadBody(
    const float* __restrict q, int64_t q_stride, const float* __restrict k, int64_t k_stride,
    const float* __restrict v, int64_t v_stride, const float* __restrict g, int64_t g_stride,
    int64_t l, int64_t s, int64_t dh_arg, const float* __restrict kv, const float* __restrict ksum,
    float a, float c, float out_scale, float eps, float* __restrict dq, float* __restrict dk,
    float* __restrict dv, int64_t d_stride, const BackwardScratch& w) {
  const int64_t dh = kDh > 0 ? kDh : dh_arg;
  float* __restrict kvt = w.kvt;
  float* __restrict dkv = w.dkv;
  float* __restrict dkvt = w.dkvt;
  float* __restrict dksum = w.dksum;
  float* __restrict dn = w.dn;
  float* __restrict num = w.num;
  for (int64_t i = 0; i < dh; ++i) {
    for (int64_t j = 0; j < dh; ++j) kvt[j * dh + i] = kv[i * dh + j];
  }
  for (int64_t i = 0; i < dh * dh; ++i) dkv[i] = 0.0f;
  for (int64_t i = 0; i < dh; ++i) dksum[i] = 0.0f;
  for (int64_t t = 0; t < l; ++t) {
    const float* __restrict qt = q + t * q_stride;
    const float* __restrict gt = g + t * g_stride;
    float den = QueryKv(qt, kv, ksum, dh, num);
    den += eps;
    const float f = out_scale / den;
    float g_dot_out = 0.0f;
    for (int64_t j = 0; j < dh; ++j) {
      dn[j] = gt[j] * f;
      g_dot_out += gt[j] * num[j];
    }
    const float dd = -g_dot_out * f / den;
    float* __restrict dqt = dq + t * d_stride;
    for (int64_t i = 0; i < dh; ++i) dqt[i] = ksum[i] * dd;
    for (int64_t j = 0; j < dh; ++j) {
      const float dnj = dn[j];
      const float* __restrict col = kvt + j * dh;
      for (int64_t i = 0; i < dh; ++i) dqt[i] += dnj * col[i];
    }
    for (int64_t i = 0; i < dh; ++i) dksum[i] += qt[i] * dd;
    for (int64_t i = 0; i < dh; ++i) {
      const float qi = qt[i];
      float* __restrict drow = dkv + i * dh;
      for (int64_t j = 0; j < dh; ++j) drow[j] += qi * dn[j];
    }
  }
  for (int64_t i = 0; i < dh; ++i) {
    for (int64_t j = 0; j < dh; ++j) dkvt[j * dh + i] = dkv[i * dh + j];
  }
  for (int64_t t = 0; t < s; ++t) {
    const float* __restrict kt = k + t * k_stride;
    const float* __restrict vt = v + t * v_stride;
    float* __restrict dkt = dk + t * d_stride;
    float* __restrict dvt = dv + t * d_stride;
    for (int64_t i = 0; i < dh; ++i) dkt[i] = c * dksum[i];
    for (int64_t j = 0; j < dh; ++j) {
      const float avj = a * vt[j];
      const float* __restrict col = dkvt + j * dh;
      for (int64_t i = 0; i < dh; ++i) dkt[i] += avj * col[i];
    }
    for (int64_t j = 0; j < dh; ++j) dvt[j] = 0.0f;
    for (int64_t i = 0; i < dh; ++i) {
      const float aki = a * kt[i];
      const float* __restrict drow = dkv + i * dh;
      for (int64_t j = 0; j < dh; ++j) dvt[j] += aki * drow[j];
    }
  }
}

// Specialised for 32-wide heads only: a fully unrolled 16-wide loop is slower than the general
// one.
#define LOFLAT_BACKWARD_ARGS                                                                   \
  (const float* __restrict q, int64_t q_stride, const float* __restrict k, int64_t k_stride,   \
   const float* __restrict v, int64_t v_stride, const float* __restrict g, int64_t g_stride,   \
   int64_t l, int64_t s, int64_t dh, const float* __restrict kv, const float* __restrict ksum, \
   float a, float c, float out_scale, float eps, float* __restrict dq, float* __restrict dk,   \
   float* __restrict dv, int64_t d_stride, const BackwardScratch& w)
#define LOFLAT_BACKWARD_CALL                                                                     \
  (q, q_stride, k, k_stride, v, v_stride, g, g_stride, l, s, dh, kv, ksum, a, c, out_scale, eps, \
   dq, dk, dv, d_stride, w)
LOFLAT_HEAD_SIZE_VARIANTS_32(BackwardHead, LOFLAT_BACKWARD_ARGS, LOFLAT_BACKWARD_CALL)

}  // namespace

LinearAttentionGrads FusedLinearAttentionBackward(const torch::Tensor& grad_out,
                                                  const torch::Tensor& q_in,
                                                  const torch::Tensor& k_in,
                                                  const torch::Tensor& v_in, int64_t heads,
                                                  const LinearAttentionScales& scales) {
  RECORD_FUNCTION("loflat::FusedLinearAttentionBackward", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  if (grad_out.sizes() != q_in.sizes())
    Fail("FusedLinearAttentionBackward: grad_out must have q's shape");
  const torch::Tensor q = Float32Rows(q_in), k = Float32Rows(k_in), v = Float32Rows(v_in);
  const torch::Tensor g = Float32Rows(grad_out);
  const torch::Tensor kv_scale = ScaleVector(scales.kv_scale);
  const torch::Tensor k_scale = ScaleVector(scales.k_scale);
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  const auto options = q.options().memory_format(at::MemoryFormat::Contiguous);
  LinearAttentionGrads grads{torch::empty({batch, l, c}, options),
                             torch::empty({batch, s, c}, options),
                             torch::empty({batch, s, c}, options)};
  const float* qp = q.data_ptr<float>();
  const float* kp = k.data_ptr<float>();
  const float* vp = v.data_ptr<float>();
  const float* gp = g.data_ptr<float>();
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  float* dqp = grads.q.data_ptr<float>();
  float* dkp = grads.k.data_ptr<float>();
  float* dvp = grads.v.data_ptr<float>();
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);
  const int64_t grain = std::max<int64_t>(1, 2048 / std::max<int64_t>(1, (s + l) * dh * dh));
  at::parallel_for(0, batch * heads, grain, [&](int64_t begin, int64_t end) {
    const auto n2 = static_cast<size_t>(dh * dh), n1 = static_cast<size_t>(dh);
    std::vector<float> kv(n2), ksum(n1), scratch(3 * n2 + 3 * n1);
    const BackwardScratch w{
        scratch.data(),          scratch.data() + n2,          scratch.data() + 2 * n2,
        scratch.data() + 3 * n2, scratch.data() + 3 * n2 + n1, scratch.data() + 3 * n2 + 2 * n1};
    for (int64_t task = begin; task < end; ++task) {
      const int64_t b = task / heads, h = task % heads;
      const float* kb = kp + b * k.stride(0) + h * dh;
      const float* vb = vp + b * v.stride(0) + h * dh;
      std::fill(kv.begin(), kv.end(), 0.0f);
      std::fill(ksum.begin(), ksum.end(), 0.0f);
      AccumulateKv(kb, k.stride(1), vb, v.stride(1), s, dh, kv.data(), ksum.data());
      const float a = kvs[b], cs = kss[b];
      for (float& x : kv) x *= a;
      for (float& x : ksum) x *= cs;
      BackwardHead(qp + b * q.stride(0) + h * dh, q.stride(1), kb, k.stride(1), vb, v.stride(1),
                   gp + b * g.stride(0) + h * dh, g.stride(1), l, s, dh, kv.data(), ksum.data(), a,
                   cs, out_scale, eps, dqp + b * l * c + h * dh, dkp + b * s * c + h * dh,
                   dvp + b * s * c + h * dh, c, w);
    }
  });
  return grads;
}

namespace {

class LinearAttentionFunction : public torch::autograd::Function<LinearAttentionFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& q,
                               const torch::Tensor& k, const torch::Tensor& v, int64_t heads,
                               const torch::Tensor& kv_scale, const torch::Tensor& k_scale,
                               double out_scale, double eps) {
    ctx->save_for_backward({q, k, v, kv_scale, k_scale});
    ctx->saved_data["heads"] = heads;
    ctx->saved_data["out_scale"] = out_scale;
    ctx->saved_data["eps"] = eps;
    return FusedLinearAttention(q, k, v, heads, {kv_scale, k_scale, out_scale, eps});
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const LinearAttentionScales scales{saved[3], saved[4], ctx->saved_data["out_scale"].toDouble(),
                                       ctx->saved_data["eps"].toDouble()};
    const LinearAttentionGrads g = FusedLinearAttentionBackward(
        grad_outputs[0], saved[0], saved[1], saved[2], ctx->saved_data["heads"].toInt(), scales);
    return {g.q.to(saved[0].scalar_type()),
            g.k.to(saved[1].scalar_type()),
            g.v.to(saved[2].scalar_type()),
            torch::Tensor(),
            torch::Tensor(),
            torch::Tensor(),
            torch::Tensor(),
            torch::Tensor()};
  }
};

}  // namespace

torch::Tensor LinearAttentionWithGrad(const torch::Tensor& q, const torch::Tensor& k,
                                      const torch::Tensor& v, int64_t heads,
                                      const LinearAttentionScales& scales) {
  CheckShapes(q, k, v, heads, scales);
  return LinearAttentionFunction::apply(q, k, v, heads, scales.kv_scale.detach(),
                                        scales.k_scale.detach(), scales.out_scale, scales.eps);
}

}  // namespace loflat
