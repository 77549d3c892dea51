// FusedLinearAttention and FusedFocusedLinearAttention (linear_attention_kernel.h): the
// inference forward passes, one task per (batch element, head) or per block of mapped tokens.
#include "kernels/linear_attention_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <string>
#include <vector>

#include "kernels/bf16_conversion.h"
#include "kernels/focused_feature_map.h"
#include "kernels/linear_attention_heads.h"
#include "kernels/linear_attention_inputs.h"

namespace loflat {
namespace {

using linear_attention::CheckShapes;
using linear_attention::Fail;
using linear_attention::Float32Rows;
using linear_attention::ReadableRows;
using linear_attention::RowView;
using linear_attention::ScaleVector;
using linear_attention::ViewRows;

// Tokens that FusedFocusedLinearAttention maps into its L1 buffer at a time (32 KB for C = 256),
// so that every head's K V is loaded and stored once per block.
constexpr int64_t kMapBlock = 32;

// A [B, N] bool mask as contiguous bytes (null when undefined), checked against x [B, N, C].
torch::Tensor TokenMask(const torch::Tensor& mask, const torch::Tensor& x,
                        const std::string& what) {
  if (!mask.defined()) return {};
  if (mask.dim() != 2 || mask.size(0) != x.size(0) || mask.size(1) != x.size(1))
    Fail("FusedFocusedLinearAttention: " + what + " must be [B, N] for its [B, N, C] input");
  return mask.to(torch::kBool).contiguous();
}

// phi_p of `count` consecutive tokens of one batch element into dense rows of c floats; tokens
// the mask marks invalid come out zero.
template <typename T>
void MapBlock(const T* x, int64_t row_stride, const bool* valid, int64_t count, int64_t c,
              const float* inv_scale, float kernel_eps, float p, float* out) {
  for (int64_t r = 0; r < count; ++r) {
    float* row = out + r * c;
    if (valid != nullptr && !valid[r]) {
      std::fill(row, row + c, 0.0f);
    } else {
      ApplyFocusedFeatureMap(x + r * row_stride, inv_scale, c, kernel_eps, p, row);
    }
  }
}

// phi_p's prepared parameters for c channels.
struct FocusedMapping {
  const float* inv_scale;
  float kernel_eps, p;
  int64_t c;
};

// The rows that go through the map: n tokens per batch element, mask [B, n] or null.
struct MappedRows {
  RowView x;
  const bool* mask;
  int64_t n;
};

// phi_p of rows [t, t + count) of batch element b into dense rows of c floats, whichever the
// dtype; tokens the mask marks invalid come out zero.
void MapRows(const FocusedMapping& m, const MappedRows& rows, int64_t b, int64_t t, int64_t count,
             float* dst) {
  const bool* valid = rows.mask != nullptr ? rows.mask + b * rows.n + t : nullptr;
  const int64_t at = b * rows.x.batch_stride + t * rows.x.row_stride;
  if (rows.x.bf16) {
    MapBlock(static_cast<const uint16_t*>(rows.x.data) + at, rows.x.row_stride, valid, count, m.c,
             m.inv_scale, m.kernel_eps, m.p, dst);
  } else {
    MapBlock(static_cast<const float*>(rows.x.data) + at, rows.x.row_stride, valid, count, m.c,
             m.inv_scale, m.kernel_eps, m.p, dst);
  }
}

// K V and the key sums of every (batch element, head) of phi_p(keys) and v (float32 rows),
// scaled by kvs[b] and kss[b]: [B][heads][dh * dh + dh]. Per-chunk partial sums over the keys
// (one chunk per thread), then added up; a chunk's sums for all heads (C * (dh + 1) floats per
// batch element) stay in L1/L2 while the keys stream through once.
std::vector<float> FocusedKeySums(const FocusedMapping& m, const MappedRows& keys,
                                  const torch::Tensor& v, int64_t batch, int64_t heads,
                                  const float* kvs, const float* kss) {
  const int64_t c = m.c, s = keys.n, dh = c / heads;
  const float* vp = v.data_ptr<float>();
  const int64_t vb_stride = v.stride(0), vt_stride = v.stride(1);
  const int64_t per_head = dh * dh + dh, per_batch = heads * per_head;
  const int64_t chunks =
      std::max<int64_t>(1, std::min<int64_t>(at::get_num_threads(), batch * s / (4 * kMapBlock)));
  std::vector<float> partial(static_cast<size_t>(chunks * batch * per_batch), 0.0f);
  at::parallel_for(0, chunks, 1, [&](int64_t chunk_begin, int64_t chunk_end) {
    std::vector<float> phi(static_cast<size_t>(kMapBlock * c));
    for (int64_t chunk = chunk_begin; chunk < chunk_end; ++chunk) {
      float* sums = partial.data() + chunk * batch * per_batch;
      const int64_t first = chunk * batch * s / chunks, last = (chunk + 1) * batch * s / chunks;
      for (int64_t token = first; token < last;) {
        const int64_t b = token / s, t = token % s;
        const int64_t count = std::min({kMapBlock, last - token, s - t});
        MapRows(m, keys, b, t, count, phi.data());
        const float* vt = vp + b * vb_stride + t * vt_stride;
        for (int64_t h = 0; h < heads; ++h) {
          float* kv = sums + b * per_batch + h * per_head;
          AccumulateKv(phi.data() + h * dh, c, vt + h * dh, vt_stride, count, dh, kv, kv + dh * dh);
        }
        token += count;
      }
    }
  });
  std::vector<float> totals(static_cast<size_t>(batch * per_batch), 0.0f);
  for (int64_t chunk = 0; chunk < chunks; ++chunk) {
    const float* sums = partial.data() + chunk * batch * per_batch;
    for (size_t i = 0; i < totals.size(); ++i) totals[i] += sums[i];
  }
  for (int64_t b = 0; b < batch; ++b) {
    for (int64_t h = 0; h < heads; ++h) {
      float* kv = totals.data() + b * per_batch + h * per_head;
      for (int64_t i = 0; i < dh * dh; ++i) kv[i] *= kvs[b];
      for (int64_t i = dh * dh; i < per_head; ++i) kv[i] *= kss[b];
    }
  }
  return totals;
}

}  // namespace

torch::Tensor FusedLinearAttention(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                   const torch::Tensor& v_in, int64_t heads,
                                   const LinearAttentionScales& scales) {
  // Named in profiles (the loops below are not ATen operators).
  RECORD_FUNCTION("loflat::FusedLinearAttention", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  const torch::Tensor q = Float32Rows(q_in), k = Float32Rows(k_in), v = Float32Rows(v_in);
  const torch::Tensor kv_scale = ScaleVector(scales.kv_scale);
  const torch::Tensor k_scale = ScaleVector(scales.k_scale);
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  torch::Tensor out =
      torch::empty({batch, l, c}, q.options().memory_format(at::MemoryFormat::Contiguous));

  const float* qp = q.data_ptr<float>();
  const float* kp = k.data_ptr<float>();
  const float* vp = v.data_ptr<float>();
  const int64_t qb_stride = q.stride(0), qt_stride = q.stride(1);
  const int64_t kb_stride = k.stride(0), kt_stride = k.stride(1);
  const int64_t vb_stride = v.stride(0), vt_stride = v.stride(1);
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  float* op = out.data_ptr<float>();
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);

  // One task per (batch element, head): enough tasks for the cores even with two coarse maps,
  // and each task's K V (head_dim^2 floats) stays in L1.
  const int64_t grain = std::max<int64_t>(1, 4096 / std::max<int64_t>(1, (s + l) * dh * dh));
  at::parallel_for(0, batch * heads, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> kv(static_cast<size_t>(dh * dh)), ksum(static_cast<size_t>(dh)),
        num(static_cast<size_t>(dh));
    for (int64_t task = begin; task < end; ++task) {
      const int64_t b = task / heads, h = task % heads;
      std::fill(kv.begin(), kv.end(), 0.0f);
      std::fill(ksum.begin(), ksum.end(), 0.0f);
      AccumulateKv(kp + b * kb_stride + h * dh, kt_stride, vp + b * vb_stride + h * dh, vt_stride,
                   s, dh, kv.data(), ksum.data());
      const float a = kvs[b], ks = kss[b];
      for (float& x : kv) x *= a;
      for (float& x : ksum) x *= ks;
      ApplyKv(qp + b * qb_stride + h * dh, qt_stride, l, dh, kv.data(), ksum.data(), out_scale, eps,
              op + b * l * c + h * dh, c, num.data());
    }
  });
  return ConvertTo(out, q_in.scalar_type());
}

torch::Tensor FusedFocusedLinearAttention(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                          const torch::Tensor& v_in, int64_t heads,
                                          const FocusedFeatureMap& map,
                                          const torch::Tensor& q_mask_in,
                                          const torch::Tensor& kv_mask_in,
                                          const LinearAttentionScales& scales) {
  RECORD_FUNCTION("loflat::FusedFocusedLinearAttention", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  const std::string name = "FusedFocusedLinearAttention: ";
  if (map.scale.numel() != q_in.size(2)) Fail(name + "scale needs one value per channel");
  if (map.p < 1.0) Fail(name + "p must be >= 1");
  const torch::Tensor q = ReadableRows(q_in), k = ReadableRows(k_in), v = Float32Rows(v_in);
  const torch::Tensor q_mask = TokenMask(q_mask_in, q, "q_mask");
  const torch::Tensor kv_mask = TokenMask(kv_mask_in, k, "kv_mask");
  const torch::Tensor inv_scale = (1.0 / map.scale.to(torch::kFloat32)).contiguous().view({-1});
  const torch::Tensor kv_scale = ScaleVector(scales.kv_scale);
  const torch::Tensor k_scale = ScaleVector(scales.k_scale);
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  // Every row is written below (an invalid query's zero features give a zero row).
  torch::Tensor out = torch::empty(
      {batch, l, c},
      q_in.options().dtype(torch::kFloat32).memory_format(at::MemoryFormat::Contiguous));
  if (out.numel() == 0) return out;
  const FocusedMapping mapping{inv_scale.data_ptr<float>(), static_cast<float>(map.kernel_eps),
                               static_cast<float>(map.p), c};
  const MappedRows keys{ViewRows(k), kv_mask.defined() ? kv_mask.data_ptr<bool>() : nullptr, s};
  const MappedRows queries{ViewRows(q), q_mask.defined() ? q_mask.data_ptr<bool>() : nullptr, l};
  const std::vector<float> totals = FocusedKeySums(
      mapping, keys, v, batch, heads, kv_scale.data_ptr<float>(), k_scale.data_ptr<float>());

  // The queries, a block of tokens at a time through the map and every head's K V.
  const int64_t per_head = dh * dh + dh, per_batch = heads * per_head;
  float* op = out.data_ptr<float>();
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);
  const int64_t grain = std::max<int64_t>(kMapBlock, 16384 / std::max<int64_t>(1, c));
  at::parallel_for(0, batch * l, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> phi(static_cast<size_t>(kMapBlock * c)), num(static_cast<size_t>(dh));
    for (int64_t token = begin; token < end;) {
      const int64_t b = token / l, t = token % l;
      const int64_t count = std::min({kMapBlock, end - token, l - t});
      MapRows(mapping, queries, b, t, count, phi.data());
      for (int64_t h = 0; h < heads; ++h) {
        const float* kv = totals.data() + b * per_batch + h * per_head;
        ApplyKv(phi.data() + h * dh, c, count, dh, kv, kv + dh * dh, out_scale, eps,
                op + token * c + h * dh, c, num.data());
      }
      token += count;
    }
  });
  return out;
}

}  // namespace loflat
