#include "model/encoder_layer.h"

namespace loflat {
namespace {

namespace nn = torch::nn;

// Reduced-precision activations (bf16 autocast) go up to float32; float64 models stay float64.
torch::Tensor AtLeastFloat32(const torch::Tensor& t) {
  return t.scalar_type() == torch::kBFloat16 || t.scalar_type() == torch::kHalf
             ? t.to(torch::kFloat32)
             : t;
}

nn::Linear LinearNoBias(int in, int out) {
  return nn::Linear(nn::LinearOptions(in, out).bias(false));
}

std::shared_ptr<AttentionBase> MakeAttention(const TransformerConfig& c) {
  if (c.attention == AttentionType::kFocused) {
    return std::make_shared<FocusedLinearAttentionImpl>(c.d_model, c.nhead, c.focusing_factor,
                                                        c.dwconv_kernel);
  }
  return std::make_shared<LinearAttentionImpl>(c.nhead);
}

}  // namespace

EncoderLayerImpl::EncoderLayerImpl(const TransformerConfig& c) {
  const int d = c.d_model;
  q_proj_ = register_module("q_proj", LinearNoBias(d, d));
  k_proj_ = register_module("k_proj", LinearNoBias(d, d));
  v_proj_ = register_module("v_proj", LinearNoBias(d, d));
  attention_ = register_module("attention", MakeAttention(c));
  merge_ = register_module("merge", LinearNoBias(d, d));
  mlp_ = register_module(
      "mlp", nn::Sequential(LinearNoBias(2 * d, 2 * d), nn::ReLU(), LinearNoBias(2 * d, d)));
  norm1_ = register_module("norm1", nn::LayerNorm(nn::LayerNormOptions({d})));
  norm2_ = register_module("norm2", nn::LayerNorm(nn::LayerNormOptions({d})));
  ResetLoftrParameters();
}

void EncoderLayerImpl::ResetLoftrParameters() {
  torch::NoGradGuard no_grad;
  for (nn::Linear* linear : {&q_proj_, &k_proj_, &v_proj_, &merge_}) {
    nn::init::xavier_uniform_((*linear)->weight);
  }
  for (auto& module : mlp_->children()) {
    if (auto* linear = module->as<nn::Linear>()) nn::init::xavier_uniform_(linear->weight);
  }
}

EncoderLayerWeights EncoderLayerImpl::Weights() const {
  EncoderLayerWeights w;
  w.q = q_proj_->weight.detach();
  w.k = k_proj_->weight.detach();
  w.v = v_proj_->weight.detach();
  w.merge = merge_->weight.detach();
  w.mlp1 = mlp_->ptr(0)->as<nn::LinearImpl>()->weight.detach();
  w.mlp2 = mlp_->ptr(2)->as<nn::LinearImpl>()->weight.detach();
  w.norm1_weight = norm1_->weight.detach();
  w.norm1_bias = norm1_->bias.detach();
  w.norm2_weight = norm2_->weight.detach();
  w.norm2_bias = norm2_->bias.detach();
  w.norm1_eps = norm1_->options.eps();
  w.norm2_eps = norm2_->options.eps();
  if (const auto* focused = dynamic_cast<const FocusedLinearAttentionImpl*>(attention_.get())) {
    w.focused_scale = focused->scale().detach();
    w.dwc_weight = focused->dwc()->weight.detach();
    w.dwc_bias = focused->dwc()->bias.detach();
  }
  return w;
}

torch::Tensor EncoderLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& source,
                                        const torch::Tensor& x_mask,
                                        const torch::Tensor& source_mask, GridSize x_grid,
                                        GridSize source_grid) {
  torch::Tensor message = attention_->Attend(q_proj_(x), k_proj_(source), v_proj_(source), x_mask,
                                             source_mask, x_grid, source_grid);
  // LayerNorm in fp32: LibTorch 1.13's CPU autocast leaves it uncovered, so bf16 inputs would
  // meet fp32 weights. A no-op without autocast.
  message = norm1_(AtLeastFloat32(merge_(message)));
  message = norm2_(AtLeastFloat32(mlp_->forward(torch::cat({x, message}, /*dim=*/2))));
  return x + message;
}

}  // namespace loflat
