// FusedEluLinearAttention and EluWindowAttention (linear_attention_kernel.h): LoFTR's linear
// attention with elu(x) + 1 features over many small windows (the fine stage), each window
// gathered into dense float32 rows, mapped and attended while it sits in L1.
#include "kernels/linear_attention_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <vector>

#include "kernels/bf16_bits.h"
#include "kernels/elu_feature_map.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/linear_attention_heads.h"
#include "kernels/linear_attention_inputs.h"

namespace loflat {
namespace {

using linear_attention::CheckShapes;
using linear_attention::Fail;
using linear_attention::ReadableRows;
using linear_attention::RowView;
using linear_attention::ScaleVector;
using linear_attention::ViewRows;

// rows x width values at a row stride to / from a dense float32 block (the windowed attention's
// L1 buffers).
template <typename T>
LOFLAT_INLINE void GatherRowsBody(const T* __restrict src, int64_t stride, int64_t rows,
                                  int64_t width, float* __restrict dst) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < width; ++j) dst[r * width + j] = LoadAsFloat(src + r * stride, j);
  }
}
template <typename T>
LOFLAT_INLINE void ScatterRowsBody(const float* __restrict src, int64_t rows, int64_t width,
                                   T* __restrict dst, int64_t stride) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < width; ++j) StoreFromFloat(dst + r * stride, j, src[r * width + j]);
  }
}
LOFLAT_MULTIVERSION void GatherRows(const float* src, int64_t stride, int64_t rows, int64_t width,
                                    float* dst) {
  GatherRowsBody(src, stride, rows, width, dst);
}
LOFLAT_MULTIVERSION void GatherRows(const uint16_t* src, int64_t stride, int64_t rows,
                                    int64_t width, float* dst) {
  GatherRowsBody(src, stride, rows, width, dst);
}
LOFLAT_MULTIVERSION void ScatterRows(const float* src, int64_t rows, int64_t width, float* dst,
                                     int64_t stride) {
  ScatterRowsBody(src, rows, width, dst, stride);
}
LOFLAT_MULTIVERSION void ScatterRows(const float* src, int64_t rows, int64_t width, uint16_t* dst,
                                     int64_t stride) {
  ScatterRowsBody(src, rows, width, dst, stride);
}

// elu(x) + 1 attention of gathered rows (k, v: s rows, q: l rows, each `width` = heads * dh
// wide, dense) into ob (l rows of width); `sums` holds the scratch past the rows (see
// EluWindowScratchFloats). k and q are mapped in place.
void AttendGathered(float* kb, const float* vb, float* qb, int64_t s, int64_t l, int64_t width,
                    int64_t heads, float kv_scale, float k_scale, float out_scale, float eps,
                    float* ob, float* sums) {
  const int64_t dh = width / heads;
  float* const kv = sums;
  float* const ksum = kv + dh * dh;
  float* const num = ksum + dh;
  float* const scratch = num + dh;
  EluPlusOneInPlace(kb, s * width, scratch);
  EluPlusOneInPlace(qb, l * width, scratch);
  for (int64_t h = 0; h < heads; ++h) {
    std::fill(kv, kv + dh * dh, 0.0f);
    std::fill(ksum, ksum + dh, 0.0f);
    AccumulateKv(kb + h * dh, width, vb + h * dh, width, s, dh, kv, ksum);
    for (int64_t i = 0; i < dh * dh; ++i) kv[i] *= kv_scale;
    for (int64_t i = 0; i < dh; ++i) ksum[i] *= k_scale;
    ApplyKv(qb + h * dh, width, l, dh, kv, ksum, out_scale, eps, ob + h * dh, width, num);
  }
}

void Gather(const RowView& x, int64_t b, int64_t offset, int64_t rows, int64_t width, float* dst) {
  const int64_t at = b * x.batch_stride + offset;
  if (x.bf16) {
    GatherRows(static_cast<const uint16_t*>(x.data) + at, x.row_stride, rows, width, dst);
  } else {
    GatherRows(static_cast<const float*>(x.data) + at, x.row_stride, rows, width, dst);
  }
}

}  // namespace

torch::Tensor FusedEluLinearAttention(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                      const torch::Tensor& v_in, int64_t heads,
                                      const LinearAttentionScales& scales,
                                      torch::ScalarType out_type) {
  RECORD_FUNCTION("loflat::FusedEluLinearAttention", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  if (out_type != torch::kFloat32 && out_type != torch::kBFloat16)
    Fail("FusedEluLinearAttention: the output must be float32 or bf16");
  const torch::Tensor q = ReadableRows(q_in), k = ReadableRows(k_in), v = ReadableRows(v_in);
  const torch::Tensor kv_scale = ScaleVector(scales.kv_scale);
  const torch::Tensor k_scale = ScaleVector(scales.k_scale);
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  torch::Tensor out = torch::empty({batch, l, c}, q_in.options().dtype(out_type));
  if (out.numel() == 0) return out;
  const RowView qv = ViewRows(q), kv_rows = ViewRows(k), vv = ViewRows(v);
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  void* op = out.data_ptr();
  const bool out_bf16 = out_type == torch::kBFloat16;
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);

  // A task is a window with all its heads while windows are small (the fine stage: whole rows
  // are read, where per-head tasks would read 32-byte pieces of each row and wait on memory),
  // else one (batch element, head): a long sequence's rows would not stay in cache, and a batch
  // of one or two would leave cores idle.
  constexpr int64_t kWholeWindowFloats = 16384;
  const bool whole = (s + l) * c <= kWholeWindowFloats && batch >= at::get_num_threads();
  const int64_t task_heads = whole ? heads : 1, groups = heads / task_heads;
  const int64_t width = task_heads * dh;  // channels of a task
  const int64_t grain = std::max<int64_t>(1, 4096 / std::max<int64_t>(1, (s + l) * width * dh));
  at::parallel_for(0, batch * groups, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> buf(EluWindowScratchFloats(l, s, width, task_heads));
    float* const kb = buf.data();
    float* const vb = kb + s * width;
    float* const qb = vb + s * width;
    float* const ob = qb + l * width;
    float* const sums = ob + l * width;
    for (int64_t task = begin; task < end; ++task) {
      const int64_t b = task / groups, first = task % groups * width;
      Gather(kv_rows, b, first, s, width, kb);
      Gather(vv, b, first, s, width, vb);
      Gather(qv, b, first, l, width, qb);
      AttendGathered(kb, vb, qb, s, l, width, task_heads, kvs[b], kss[b], out_scale, eps, ob, sums);
      const int64_t at = b * l * c + first;
      if (out_bf16) {
        ScatterRows(ob, l, width, static_cast<uint16_t*>(op) + at, c);
      } else {
        ScatterRows(ob, l, width, static_cast<float*>(op) + at, c);
      }
    }
  });
  return out;
}

size_t EluWindowScratchFloats(int64_t l, int64_t s, int64_t c, int64_t heads) {
  const int64_t dh = c / heads;
  // k, v, q and out rows, then K V, the key sum, the numerators and the exponential's scratch.
  return static_cast<size_t>(2 * s * c + 2 * l * c + dh * dh + 2 * dh + std::max(s, l) * c);
}

void EluWindowAttention(const EluWindowRows& rows, int64_t heads, float* scratch) {
  const int64_t c = rows.c, s = rows.s, l = rows.l;
  float* const kb = scratch;
  float* const vb = kb + s * c;
  float* const qb = vb + s * c;
  float* const ob = qb + l * c;
  GatherRows(rows.k, rows.k_stride, s, c, kb);
  GatherRows(rows.v, rows.v_stride, s, c, vb);
  GatherRows(rows.q, rows.q_stride, l, c, qb);
  const auto length = static_cast<float>(s);
  AttendGathered(kb, vb, qb, s, l, c, heads, 1.0f / length, 1.0f, length,
                 static_cast<float>(rows.eps), ob, ob + l * c);
  ScatterRows(ob, l, c, rows.out, rows.out_stride);
}

}  // namespace loflat
