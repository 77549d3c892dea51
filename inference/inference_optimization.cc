#include "inference/inference_optimization.h"

#include <ATen/Parallel.h>

#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "kernels/add_relu_kernel.h"
#include "kernels/bf16_conversion.h"
#include "kernels/cpu_features.h"
#include "kernels/focused_attention_kernel.h"
#include "kernels/layer_norm_kernel.h"
#include "kernels/layer_output_kernel.h"
#include "kernels/linear_attention_kernel.h"
#include "kernels/matrix_product.h"
#include "kernels/window_rows.h"
#include "model/fine_matching.h"
#include "model/position_encoding.h"
#include "model/resnet_fpn.h"

namespace loflat {
namespace {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

torch::Tensor ApplyMask(const torch::Tensor& x, const torch::Tensor& mask) {
  if (!mask.defined()) return x;
  return x * mask.unsqueeze(-1).to(x.dtype());
}

// An all-valid mask changes nothing in attention (the valid count is the length); dropping it
// lets both images share one batch.
torch::Tensor DropTrivialMask(const torch::Tensor& mask) {
  if (!mask.defined() || !mask.all().item<bool>()) return mask;
  return {};
}

}  // namespace

std::string ToString(Precision precision) {
  switch (precision) {
    case Precision::kAuto:
      return "auto";
    case Precision::kFloat32:
      return "fp32";
    case Precision::kBFloat16:
      return "bf16";
  }
  return "?";
}

Precision ParsePrecision(const std::string& text) {
  if (text == "auto") return Precision::kAuto;
  if (text == "fp32") return Precision::kFloat32;
  if (text == "bf16") return Precision::kBFloat16;
  throw std::invalid_argument("precision must be auto, fp32 or bf16, got '" + text + "'");
}

Precision ResolvePrecision(Precision requested) {
  if (requested == Precision::kAuto) {
    if (const char* env = std::getenv("LOFLAT_PRECISION")) requested = ParsePrecision(env);
  }
  if (requested == Precision::kAuto) {
    return CpuHasAvx512Bf16() ? Precision::kBFloat16 : Precision::kFloat32;
  }
  if (requested == Precision::kBFloat16 && !CpuHasAvx512Bf16()) {
    throw std::invalid_argument("bf16 inference needs a CPU with AVX512-BF16");
  }
  return requested;
}

// ---------------------------------------------------------------------------------------------
// Backbone

torch::Tensor FoldedConv::operator()(const torch::Tensor& x) const {
  return torch::conv2d(x, weight, bias, {stride, stride}, {padding, padding}, {1, 1}, groups);
}

FoldedConv FoldConvBatchNorm(const nn::Conv2dImpl& conv, const nn::BatchNorm2dImpl* bn,
                             torch::ScalarType dtype, bool channels_last) {
  torch::NoGradGuard no_grad;
  torch::Tensor w = conv.weight.detach().to(torch::kFloat64);
  const int64_t out = w.size(0);
  torch::Tensor b = conv.bias.defined() ? conv.bias.detach().to(torch::kFloat64)
                                        : torch::zeros({out}, torch::kFloat64);
  if (bn != nullptr) {
    const torch::Tensor gamma = bn->weight.defined() ? bn->weight.detach().to(torch::kFloat64)
                                                     : torch::ones({out}, torch::kFloat64);
    const torch::Tensor beta = bn->bias.defined() ? bn->bias.detach().to(torch::kFloat64)
                                                  : torch::zeros({out}, torch::kFloat64);
    const torch::Tensor scale =
        gamma / torch::sqrt(bn->running_var.to(torch::kFloat64) + bn->options.eps());
    w = w * scale.view({-1, 1, 1, 1});
    b = beta + (b - bn->running_mean.to(torch::kFloat64)) * scale;
  }
  FoldedConv folded;
  folded.weight = w.to(dtype);
  if (channels_last) folded.weight = folded.weight.contiguous(torch::MemoryFormat::ChannelsLast);
  folded.bias = b.to(dtype);
  folded.stride = (*conv.options.stride())[0];
  folded.padding = w.size(2) / 2;  // every backbone convolution pads kernel / 2
  folded.groups = conv.options.groups();
  return folded;
}

FusedBackbone::FusedBackbone(const ResNetFpnImpl& backbone, const BackboneConfig& config,
                             torch::ScalarType dtype, bool channels_last, bool float32_fine_head)
    : dtype_(dtype),
      fine_head_dtype_(float32_fine_head ? torch::kFloat32 : dtype),
      channels_last_(channels_last) {
  const ResNetFpnLayers layers = backbone.Layers();
  const auto fold = [&](const ConvWithNorm& layer, torch::ScalarType type) {
    return FoldConvBatchNorm(*layer.conv, layer.norm, type, channels_last);
  };
  // The stem reads the image in float32: bf16 cannot hold 8-bit grey levels exactly, and the
  // 1-channel 7x7 convolution is under 1% of the backbone's work.
  stem_ = fold(layers.stem, torch::kFloat32);
  for (size_t s = 0; s < layers.stages.size(); ++s) {
    if (static_cast<int>(layers.stages[s].size()) != config.blocks_per_stage[s]) {
      throw std::invalid_argument("fast path: the backbone's stages do not match its config");
    }
    std::vector<Block> blocks;
    for (const BasicBlockLayers& layer : layers.stages[s]) {
      Block block;
      block.conv1 = fold(layer.conv1, dtype);
      block.conv2 = fold(layer.conv2, dtype);
      block.has_downsample = layer.downsample.conv != nullptr;
      if (block.has_downsample) block.downsample = fold(layer.downsample, dtype);
      blocks.push_back(std::move(block));
    }
    stages_.push_back(std::move(blocks));
  }
  layer3_out_ = fold(layers.layer3_out, dtype);
  layer2_out_ = fold(layers.layer2_out, dtype);
  layer2_merge_a_ = fold(layers.layer2_merge_a, dtype);
  layer2_merge_b_ = fold(layers.layer2_merge_b, dtype);
  layer1_out_ = fold(layers.layer1_out, fine_head_dtype_);
  layer1_merge_a_ = fold(layers.layer1_merge_a, fine_head_dtype_);
  layer1_merge_b_ = fold(layers.layer1_merge_b, fine_head_dtype_);
}

BackboneFeatures FusedBackbone::Forward(const torch::Tensor& images) const {
  if (images.size(0) == 1) return ForwardOne(images);
  std::vector<torch::Tensor> coarse, fine;
  for (int64_t i = 0; i < images.size(0); ++i) {
    BackboneFeatures one = ForwardOne(images.slice(0, i, i + 1));
    coarse.push_back(std::move(one.coarse));
    fine.push_back(std::move(one.fine));
  }
  return {torch::cat(coarse), torch::cat(fine)};
}

BackboneFeatures FusedBackbone::ForwardOne(const torch::Tensor& image) const {
  torch::NoGradGuard no_grad;
  torch::Tensor x = ConvertTo(stem_(ToFloat32(image)).relu_(), dtype_);
  if (channels_last_) x = x.contiguous(torch::MemoryFormat::ChannelsLast);
  std::vector<torch::Tensor> outputs;  // 1/2, 1/4, 1/8
  for (const auto& stage : stages_) {
    for (const Block& block : stage) {
      torch::Tensor y = block.conv2(block.conv1(x).relu_());
      y.add_(block.has_downsample ? block.downsample(x) : x).relu_();
      x = std::move(y);
    }
    outputs.push_back(x);
  }
  torch::Tensor coarse = layer3_out_(outputs[2]);
  torch::Tensor f4 = layer2_out_(outputs[1]).add_(Upsample2x(coarse));
  f4 = layer2_merge_a_(f4);
  f4 = layer2_merge_b_(torch::leaky_relu_(f4, 0.01));
  torch::Tensor fine = layer1_out_(ConvertTo(outputs[0], fine_head_dtype_))
                           .add_(Upsample2x(ConvertTo(f4, fine_head_dtype_)));
  fine = layer1_merge_a_(fine);
  fine = layer1_merge_b_(torch::leaky_relu_(fine, 0.01));
  return {ToFloat32(coarse), ToFloat32(fine)};
}

// ---------------------------------------------------------------------------------------------
// Transformer

struct FastTransformer::Layer {
  // Product filters [out, in, 1, 1].
  torch::Tensor w_self;  // [5C, C]: q, k, v and the MLP's x-half, from x
  torch::Tensor w_qh;    // [3C, C]: q and the MLP's x-half (cross layers)
  torch::Tensor w_kv;    // [2C, C]: k and v from the source (cross layers)
  // merge [C, C], the MLP's message-half [2C, C], its second layer [C, 2C], the norms.
  LayerOutputWeights out;
  // Focused attention.
  torch::Tensor kernel_scale;  // softplus(scale), [1, 1, C]
  torch::Tensor dwc_w, dwc_b;  // the head-shared depth-wise kernel repeated over heads, [C,1,k,k]
  int64_t dwc_padding = 0;
};

FastTransformer::FastTransformer(const FeatureTransformerImpl& transformer,
                                 const TransformerConfig& config, torch::ScalarType dtype,
                                 bool fused_bf16_attention)
    : config_(config), dtype_(dtype) {
  torch::NoGradGuard no_grad;
  // FusedFocusedAttentionBf16 takes the bf16 products' rows of 32-wide heads on CPUs with
  // AVX512-BF16: decided once, for Attend and for those who report the arithmetic (loflat_bench).
  fused_bf16_attention_ = fused_bf16_attention && dtype == torch::kBFloat16 &&
                          config.attention == AttentionType::kFocused &&
                          FocusedAttentionBf16Runs(config.d_model, config.nhead);
  const int64_t c = config.d_model;
  const std::vector<EncoderLayerWeights> weights = transformer.LayerWeights();
  if (weights.size() != config.layers.size()) {
    throw std::invalid_argument("fast path: the transformer's layers do not match its config");
  }
  for (const EncoderLayerWeights& w : weights) {
    auto layer = std::make_shared<Layer>();
    const torch::Tensor w1x = w.mlp1.slice(1, 0, c), w1m = w.mlp1.slice(1, c, 2 * c);
    layer->w_self = ProductWeight(torch::cat({w.q, w.k, w.v, w1x}, 0), dtype);
    layer->w_qh = ProductWeight(torch::cat({w.q, w1x}, 0), dtype);
    layer->w_kv = ProductWeight(torch::cat({w.k, w.v}, 0), dtype);
    LayerOutputWeights& out = layer->out;
    out.merge = ProductWeight(w.merge, dtype);
    out.mlp_m = ProductWeight(w1m, dtype);
    out.mlp2 = ProductWeight(w.mlp2, dtype);
    out.norm1_weight = w.norm1_weight;
    out.norm1_bias = w.norm1_bias;
    out.norm2_weight = w.norm2_weight;
    out.norm2_bias = w.norm2_bias;
    out.norm1_eps = w.norm1_eps;
    out.norm2_eps = w.norm2_eps;
    if (config.attention == AttentionType::kFocused) {
      layer->kernel_scale = F::softplus(w.focused_scale);
      layer->dwc_w = w.dwc_weight.repeat({config.nhead, 1, 1, 1}).contiguous();
      layer->dwc_b = w.dwc_bias.repeat({config.nhead});
      layer->dwc_padding = w.dwc_weight.size(2) / 2;
    }
    layers_.push_back(std::move(layer));
  }
}

torch::Tensor FastTransformer::Attend(const Layer& layer, const torch::Tensor& q_in,
                                      const torch::Tensor& k_in, const torch::Tensor& v_in,
                                      const torch::Tensor& q_mask, const torch::Tensor& kv_mask,
                                      GridSize q_grid, GridSize kv_grid) const {
  const int64_t b = q_in.size(0), l = q_in.size(1), s = k_in.size(1), c = q_in.size(2);
  const int64_t h = config_.nhead;
  const bool focused = config_.attention == AttentionType::kFocused;
  if (!focused && !q_mask.defined() && !kv_mask.defined()) {
    // The fine stage's windows: one pass from the products' rows to the merge's input.
    const auto length = static_cast<double>(s);
    return FusedEluLinearAttention(
        q_in, k_in, v_in, h,
        {torch::full({b}, 1.0 / length), torch::ones({b}), length, LinearAttentionImpl::kEps},
        dtype_);
  }
  LinearAttentionScales scales;
  scales.eps = FocusedLinearAttentionImpl::kEps;
  if (focused) {
    // Means over the valid keys.
    scales.kv_scale = kv_mask.defined() ? 1.0 / kv_mask.sum(1).clamp_min(1).to(torch::kFloat32)
                                        : torch::full({b}, 1.0 / static_cast<double>(s));
    scales.k_scale = scales.kv_scale;
  }
  const FocusedFeatureMap map{layer.kernel_scale, config_.focusing_factor,
                              FocusedLinearAttentionImpl::kKernelEps};
  if (fused_bf16_attention_ && q_grid == kv_grid &&
      FocusedAttentionBf16Applies(q_in, k_in, v_in, h)) {
    // In bf16 for the bf16 merge product, which would round it anyway.
    return FusedFocusedAttentionBf16(q_in, k_in, v_in, h, map, q_mask, kv_mask, scales,
                                     {layer.dwc_w, layer.dwc_b, kv_grid.height, kv_grid.width},
                                     dtype_);
  }
  // v feeds both the attention sums and the depth-wise branch: widened once (a bf16 product's
  // slice comes out as contiguous float32 rows).
  const torch::Tensor v = ToFloat32(ApplyMask(v_in, kv_mask));
  if (!focused) {
    // LoFTR's attention with masks (the loftr preset's coarse level on padded pairs).
    scales.kv_scale = torch::full({b}, 1.0 / static_cast<double>(s));
    scales.k_scale = torch::ones({b});
    scales.out_scale = static_cast<double>(s);
    return FusedLinearAttention(FusedEluFeatureMap(q_in, q_mask), FusedEluFeatureMap(k_in, kv_mask),
                                v, h, scales);
  }
  torch::Tensor out = FusedFocusedLinearAttention(q_in, k_in, v, h, map, q_mask, kv_mask, scales);

  // Depth-wise branch: v [B, S, C] is already a channels-last [B, C, Hs, Ws] image, and the
  // head-shared kernel repeated over heads acts on all C channels at once.
  const torch::Tensor image =
      v.contiguous().view({b, kv_grid.height, kv_grid.width, c}).permute({0, 3, 1, 2});
  torch::Tensor dw = torch::conv2d(image, layer.dwc_w, layer.dwc_b, {1, 1},
                                   {layer.dwc_padding, layer.dwc_padding}, {1, 1}, c);
  if (kv_grid != q_grid) {
    dw = F::interpolate(dw, F::InterpolateFuncOptions()
                                .size(std::vector<int64_t>{q_grid.height, q_grid.width})
                                .mode(torch::kBilinear)
                                .align_corners(false));
  }
  return out.add_(dw.permute({0, 2, 3, 1}).reshape({b, l, c}));
}

torch::Tensor FastTransformer::LayerForward(const Layer& layer, const torch::Tensor& x,
                                            const torch::Tensor& source,
                                            const torch::Tensor& x_mask,
                                            const torch::Tensor& source_mask, GridSize x_grid,
                                            GridSize source_grid, bool self,
                                            const torch::Tensor& out) const {
  const int64_t c = config_.d_model;
  torch::Tensor q, k, v, hx;
  if (self) {
    const torch::Tensor p = ProductInWeightType(x, layer.w_self);
    q = p.narrow(-1, 0, c);
    k = p.narrow(-1, c, c);
    v = p.narrow(-1, 2 * c, c);
    hx = p.narrow(-1, 3 * c, 2 * c);
  } else {
    const torch::Tensor pq = ProductInWeightType(x, layer.w_qh);
    const torch::Tensor pkv = ProductInWeightType(source, layer.w_kv);
    q = pq.narrow(-1, 0, c);
    hx = pq.narrow(-1, c, 2 * c);
    k = pkv.narrow(-1, 0, c);
    v = pkv.narrow(-1, c, c);
  }
  const torch::Tensor attended = Attend(layer, q, k, v, x_mask, source_mask, x_grid, source_grid);
  const LayerOutputWeights& w = layer.out;
  if (dtype_ == torch::kBFloat16) return FusedLayerOutput(attended, hx, x, w, out);
  // float32: the products' outputs feed the fused LayerNorms and the add + ReLU as they are.
  const torch::Tensor message = FusedLayerNorm(ProductInWeightType(attended, w.merge),
                                               w.norm1_weight, w.norm1_bias, w.norm1_eps, dtype_);
  torch::Tensor hidden = ProductInWeightType(message, w.mlp_m);
  AddReluInPlace(hidden, hx);
  const torch::Tensor y =
      FusedLayerNorm(ProductInWeightType(hidden, w.mlp2), w.norm2_weight, w.norm2_bias, w.norm2_eps,
                     x.scalar_type(), /*residual=*/x);
  return out.defined() ? out.copy_(y) : y;
}

std::vector<WindowLayerWeights> FastTransformer::WindowLayers() const {
  if (dtype_ != torch::kBFloat16) {
    throw std::logic_error("FastTransformer::WindowLayers: the transformer is not bf16");
  }
  std::vector<WindowLayerWeights> layers;
  for (size_t i = 0; i < layers_.size(); ++i) {
    const Layer& l = *layers_[i];
    layers.push_back({config_.layers[i] == LayerType::kSelf, l.w_self, l.w_qh, l.w_kv, l.out});
  }
  return layers;
}

size_t FastTransformer::LeadingSelfLayers() const {
  size_t n = 0;
  while (n < config_.layers.size() && config_.layers[n] == LayerType::kSelf) ++n;
  return n;
}

torch::Tensor FastTransformer::ForwardLeadingSelf(torch::Tensor x, GridSize grid) const {
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < LeadingSelfLayers(); ++i) {
    x = LayerForward(*layers_[i], x, x, {}, {}, grid, grid, true);
  }
  return x;
}

std::pair<torch::Tensor, torch::Tensor> FastTransformer::Forward(torch::Tensor f0, torch::Tensor f1,
                                                                 torch::Tensor mask0,
                                                                 torch::Tensor mask1,
                                                                 GridSize grid0, GridSize grid1,
                                                                 size_t first) const {
  torch::NoGradGuard no_grad;
  mask0 = DropTrivialMask(mask0);
  mask1 = DropTrivialMask(mask1);
  const int64_t batch = f0.size(0);
  const bool batch_self =
      grid0 == grid1 && f0.size(0) == f1.size(0) && mask0.defined() == mask1.defined();
  const torch::Tensor mask01 = batch_self && mask0.defined() ? torch::cat({mask0, mask1}) : mask0;
  // Batched, the cross layers write both images' tokens into the halves of one tensor, which the
  // next self layer takes whole without a concatenation.
  torch::Tensor joined;
  for (size_t i = first; i < layers_.size(); ++i) {
    const Layer& layer = *layers_[i];
    if (config_.layers[i] == LayerType::kSelf) {
      if (batch_self) {
        const torch::Tensor x = joined.defined() ? joined : torch::cat({f0, f1});
        const torch::Tensor y = LayerForward(layer, x, x, mask01, mask01, grid0, grid0, true);
        f0 = y.narrow(0, 0, batch);
        f1 = y.narrow(0, batch, batch);
        joined = torch::Tensor();
      } else {
        f0 = LayerForward(layer, f0, f0, mask0, mask0, grid0, grid0, true);
        f1 = LayerForward(layer, f1, f1, mask1, mask1, grid1, grid1, true);
      }
    } else {
      if (batch_self) joined = torch::empty({2 * batch, f0.size(1), f0.size(2)}, f0.options());
      const auto half = [&](int64_t k) {
        return batch_self ? joined.narrow(0, k * batch, batch) : torch::Tensor();
      };
      f0 = LayerForward(layer, f0, f1, mask0, mask1, grid0, grid1, false, half(0));
      f1 = LayerForward(layer, f1, f0, mask1, mask0, grid1, grid0, false, half(1));
    }
  }
  return {f0.contiguous(), f1.contiguous()};
}

// ---------------------------------------------------------------------------------------------
// The whole model

namespace {

// [B, C, H, W] maps as [B * H * W, C] rows of channels: a view of channels-last maps, one copy
// otherwise.
torch::Tensor PositionRows(const torch::Tensor& feat) {
  return feat.permute({0, 2, 3, 1}).reshape({-1, feat.size(1)}).contiguous();
}

}  // namespace

torch::Tensor GatherWindowsUnpadded(const torch::Tensor& feat, const torch::Tensor& b_ids,
                                    const torch::Tensor& ids, GridSize coarse_grid, int window,
                                    int stride) {
  const int64_t channels = feat.size(1), hf = feat.size(2), wf = feat.size(3);
  const int64_t m = ids.size(0), taps = int64_t{window} * window;
  const torch::Tensor table = PositionRows(feat);
  torch::Tensor out = torch::empty({m, taps, channels}, table.options());
  const torch::Tensor b_c = b_ids.to(torch::kLong).contiguous();
  const torch::Tensor id_c = ids.to(torch::kLong).contiguous();
  const int64_t* bp = b_c.data_ptr<int64_t>();
  const int64_t* ip = id_c.data_ptr<int64_t>();
  const auto row_bytes = static_cast<size_t>(channels * table.element_size());
  const auto* src = static_cast<const char*>(table.data_ptr());
  auto* dst = static_cast<char*>(out.data_ptr());
  at::parallel_for(0, m, 16, [&](int64_t begin, int64_t end) {
    for (int64_t k = begin; k < end; ++k) {
      CopyWindowRows(src, row_bytes, hf, wf, bp[k], ip[k], coarse_grid.width, stride, window,
                     dst + static_cast<size_t>(k * taps) * row_bytes);
    }
  });
  return out;
}

InferenceModel::InferenceModel(const LoflatModelImpl& model, const InferenceOptions& options)
    : config_(model.config()), precision_(ResolvePrecision(options.precision)), options_(options) {
  torch::NoGradGuard no_grad;
  const torch::ScalarType dtype =
      precision_ == Precision::kBFloat16 ? torch::kBFloat16 : torch::kFloat32;
  for (const auto& p : model.parameters()) {
    if (p.scalar_type() != torch::kFloat32) {
      throw std::invalid_argument("fast path: the model must hold float32 weights");
    }
  }
  position_rows_ = std::make_shared<const PositionEncodingRows>(config_.position_encoding);
  backbone_ = std::make_unique<FusedBackbone>(model.backbone(), config_.backbone, dtype,
                                              options.channels_last, options.float32_fine_head);
  const auto pick = [&](bool bf16) { return bf16 ? dtype : torch::kFloat32; };
  options_.matching.bf16_similarity = pick(options.bf16_matching) == torch::kBFloat16;
  coarse_ = std::make_unique<FastTransformer>(model.coarse_transformer(), config_.coarse,
                                              pick(options.bf16_coarse_transformer),
                                              options.fused_bf16_attention);
  const torch::ScalarType fine_dtype = pick(options.bf16_fine_stage);
  fine_ = std::make_unique<FastTransformer>(model.fine_transformer(), config_.fine.transformer,
                                            fine_dtype);
  const FinePreprocessWeights pre = model.fine_preprocess().Weights();
  const int64_t cf = config_.fine_dim();
  down_w_ = ProductWeight(pre.down_weight, fine_dtype);
  down_b_ = pre.down_bias;
  const torch::Tensor& merge = pre.merge_weight;
  merge_win_w_ = ProductWeight(merge.slice(1, 0, cf), fine_dtype);
  merge_ctx_w_ = ProductWeight(merge.slice(1, cf, 2 * cf), fine_dtype);
  merge_b_ = pre.merge_bias;
  fused_fine_ = options.fused_fine_stage && fine_dtype == torch::kBFloat16 &&
                config_.fine.transformer.attention == AttentionType::kLinear;
  if (fused_fine_) {
    fine_weights_.merge_window = merge_win_w_;
    fine_weights_.layers = fine_->WindowLayers();
    fine_weights_.heads = config_.fine.transformer.nhead;
    fine_weights_.attention_eps = LinearAttentionImpl::kEps;
  }
}

BackboneFeatures InferenceModel::ExtractFeatures(const torch::Tensor& image) const {
  CheckImageBatch(image, "InferenceModel");
  return backbone_->Forward(image);
}

torch::Tensor InferenceModel::TokensOf(const torch::Tensor& coarse_map) const {
  // AddPositionEncoding's sum, computed in the token layout (a view of channels-last maps): one
  // pass, with the grid's encoding built once.
  const int64_t b = coarse_map.size(0), c = coarse_map.size(1);
  const int64_t h = coarse_map.size(2), w = coarse_map.size(3);
  const torch::Tensor pe = position_rows_->Get(static_cast<int>(c), static_cast<int>(h),
                                               static_cast<int>(w), coarse_map.scalar_type());
  return (coarse_map.permute({0, 2, 3, 1}).reshape({b, h * w, c}) + pe).contiguous();
}

torch::Tensor InferenceModel::ImageTokens(const torch::Tensor& coarse_map) const {
  torch::NoGradGuard no_grad;
  return coarse_->ForwardLeadingSelf(TokensOf(coarse_map),
                                     {coarse_map.size(2), coarse_map.size(3)});
}

CoarseTokens InferenceModel::TransformImageTokens(const torch::Tensor& tokens0,
                                                  const torch::Tensor& tokens1,
                                                  const torch::Tensor& mask0,
                                                  const torch::Tensor& mask1, GridSize grid0,
                                                  GridSize grid1) const {
  if (tokens0.dim() != 3 || tokens0.size(1) != grid0.tokens() || tokens1.dim() != 3 ||
      tokens1.size(1) != grid1.tokens()) {
    throw std::invalid_argument("TransformImageTokens: tokens [B, N, C] must match their grids");
  }
  torch::NoGradGuard no_grad;
  CoarseTokens t;
  t.grid0 = grid0;
  t.grid1 = grid1;
  t.mask0 = FlattenMask(mask0);
  t.mask1 = FlattenMask(mask1);
  std::tie(t.f0, t.f1) = coarse_->Forward(tokens0, tokens1, t.mask0, t.mask1, grid0, grid1,
                                          coarse_->LeadingSelfLayers());
  return t;
}

CoarseTokens InferenceModel::TransformCoarse(const torch::Tensor& coarse0,
                                             const torch::Tensor& coarse1,
                                             const torch::Tensor& mask0,
                                             const torch::Tensor& mask1) const {
  torch::NoGradGuard no_grad;
  CoarseTokens t;
  t.grid0 = {coarse0.size(2), coarse0.size(3)};
  t.grid1 = {coarse1.size(2), coarse1.size(3)};
  t.mask0 = FlattenMask(mask0);
  t.mask1 = FlattenMask(mask1);
  std::tie(t.f0, t.f1) =
      coarse_->Forward(TokensOf(coarse0), TokensOf(coarse1), t.mask0, t.mask1, t.grid0, t.grid1);
  return t;
}

CoarseMatches InferenceModel::MatchCoarse(const CoarseTokens& t) const {
  return StreamedCoarseMatches(t.f0, t.f1, t.mask0, t.mask1, t.grid0, t.grid1, config_.matching,
                               options_.matching);
}

torch::Tensor InferenceModel::FuseWindows(const torch::Tensor& windows,
                                          const torch::Tensor& coarse) const {
  // merge_feat([windows, down_proj(coarse)]) with the concatenation split into two products,
  // the context half once per match instead of once per window token.
  return Product(windows, merge_win_w_).add_(WindowContext(coarse).unsqueeze(1));
}

torch::Tensor InferenceModel::WindowContext(const torch::Tensor& coarse) const {
  return Product(Product(coarse, down_w_).add_(down_b_), merge_ctx_w_).add_(merge_b_);
}

void InferenceModel::RefineFine(const torch::Tensor& fine0, const torch::Tensor& fine1,
                                const CoarseTokens& tokens, const CoarseMatches& matches,
                                MatchOutput& out) const {
  torch::NoGradGuard no_grad;
  constexpr int kWindowStride = ModelConfig::kCoarseStride / ModelConfig::kFineStride;
  SetCoarseMatches(matches, tokens.grid0, tokens.grid1, out);
  if (matches.size() == 0) return;
  const int window = config_.fine.window;
  if (fused_fine_) {
    const auto source = [&](const torch::Tensor& fine, const torch::Tensor& ids, GridSize grid,
                            const torch::Tensor& coarse_tokens) {
      WindowSource s;
      s.table = PositionRows(fine);
      s.height = fine.size(2);
      s.width = fine.size(3);
      s.b_ids = matches.b_ids;
      s.cell_ids = ids;
      s.coarse_width = grid.width;
      s.context = WindowContext(coarse_tokens.index({matches.b_ids, ids}));
      return s;
    };
    SetFineExpectation(FusedFineStage(source(fine0, matches.i_ids, tokens.grid0, tokens.f0),
                                      source(fine1, matches.j_ids, tokens.grid1, tokens.f1),
                                      fine_weights_, window, kWindowStride)
                           .expectation,
                       window, out);
    return;
  }
  const torch::Tensor w0 = GatherWindowsUnpadded(fine0, matches.b_ids, matches.i_ids, tokens.grid0,
                                                 window, kWindowStride);
  const torch::Tensor w1 = GatherWindowsUnpadded(fine1, matches.b_ids, matches.j_ids, tokens.grid1,
                                                 window, kWindowStride);
  const GridSize window_grid{window, window};
  const auto [t0, t1] =
      fine_->Forward(FuseWindows(w0, tokens.f0.index({matches.b_ids, matches.i_ids})),
                     FuseWindows(w1, tokens.f1.index({matches.b_ids, matches.j_ids})), {}, {},
                     window_grid, window_grid);
  SetFineExpectation(FineExpectation(t0, t1), window, out);
}

MatchOutput InferenceModel::MatchFeatures(const BackboneFeatures& feats0,
                                          const BackboneFeatures& feats1,
                                          const torch::Tensor& mask0,
                                          const torch::Tensor& mask1) const {
  torch::NoGradGuard no_grad;
  const CoarseTokens tokens = TransformCoarse(feats0.coarse, feats1.coarse, mask0, mask1);
  MatchOutput out;
  RefineFine(feats0.fine, feats1.fine, tokens, MatchCoarse(tokens), out);
  return out;
}

MatchOutput InferenceModel::MatchImageTokens(
    const BackboneFeatures& feats0, const BackboneFeatures& feats1, const torch::Tensor& tokens0,
    const torch::Tensor& tokens1, const torch::Tensor& mask0, const torch::Tensor& mask1) const {
  torch::NoGradGuard no_grad;
  const CoarseTokens tokens = TransformImageTokens(tokens0, tokens1, mask0, mask1,
                                                   {feats0.coarse.size(2), feats0.coarse.size(3)},
                                                   {feats1.coarse.size(2), feats1.coarse.size(3)});
  MatchOutput out;
  RefineFine(feats0.fine, feats1.fine, tokens, MatchCoarse(tokens), out);
  return out;
}

MatchOutput InferenceModel::MatchPair(const BackboneFeatures& feats0,
                                      const BackboneFeatures& feats1, const torch::Tensor& mask0,
                                      const torch::Tensor& mask1, const torch::Tensor& tokens0,
                                      const torch::Tensor& tokens1) const {
  if (tokens0.defined() && tokens1.defined()) {
    return MatchImageTokens(feats0, feats1, tokens0, tokens1, mask0, mask1);
  }
  return MatchFeatures(feats0, feats1, mask0, mask1);
}

}  // namespace loflat
