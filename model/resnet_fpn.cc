#include "model/resnet_fpn.h"

namespace loflat {
namespace {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

nn::Conv2d Conv(int in, int out, int kernel, int stride = 1) {
  return nn::Conv2d(
      nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2).bias(false));
}

// conv3x3 -> BN -> LeakyReLU -> conv3x3, the FPN merge head.
nn::Sequential MergeHead(int in, int out) {
  return nn::Sequential(Conv(in, in, 3), nn::BatchNorm2d(in),
                        nn::LeakyReLU(nn::LeakyReLUOptions().negative_slope(0.01)),
                        Conv(in, out, 3));
}

}  // namespace

torch::Tensor Upsample2x(const torch::Tensor& x) {
  // LibTorch 1.13's NCHW bilinear kernel is scalar for bf16; its channels-last kernel is fast
  // but accumulates bf16 gradients in bf16, so with autograd the upsampling runs in float32,
  // without it channels-last.
  const auto options = F::InterpolateFuncOptions()
                           .scale_factor(std::vector<double>{2.0, 2.0})
                           .mode(torch::kBilinear)
                           .align_corners(true);
  if (x.requires_grad() && torch::GradMode::is_enabled()) {
    const bool reduced = x.scalar_type() == torch::kBFloat16 || x.scalar_type() == torch::kHalf;
    if (!reduced) return F::interpolate(x, options);
    return F::interpolate(x.to(torch::kFloat32), options).to(x.scalar_type());
  }
  return F::interpolate(x.contiguous(at::MemoryFormat::ChannelsLast), options)
      .contiguous(x.suggest_memory_format());
}

BasicBlockImpl::BasicBlockImpl(int in_dim, int out_dim, int stride) {
  conv1_ = register_module("conv1", Conv(in_dim, out_dim, 3, stride));
  conv2_ = register_module("conv2", Conv(out_dim, out_dim, 3));
  bn1_ = register_module("bn1", nn::BatchNorm2d(out_dim));
  bn2_ = register_module("bn2", nn::BatchNorm2d(out_dim));
  if (stride != 1 || in_dim != out_dim) {
    downsample_ = register_module(
        "downsample", nn::Sequential(Conv(in_dim, out_dim, 1, stride), nn::BatchNorm2d(out_dim)));
  }
}

torch::Tensor BasicBlockImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = torch::relu(bn1_(conv1_(x)));
  y = bn2_(conv2_(y));
  const torch::Tensor shortcut = downsample_ ? downsample_->forward(x) : x;
  return torch::relu(shortcut + y);
}

ResNetFpnImpl::ResNetFpnImpl(const BackboneConfig& c) {
  const auto& d = c.block_dims;
  conv1_ = register_module(
      "conv1", nn::Conv2d(nn::Conv2dOptions(1, c.initial_dim, 7).stride(2).padding(3).bias(false)));
  bn1_ = register_module("bn1", nn::BatchNorm2d(c.initial_dim));
  layer1_ = register_module("layer1", MakeStage(c.initial_dim, d[0], c.blocks_per_stage[0], 1));
  layer2_ = register_module("layer2", MakeStage(d[0], d[1], c.blocks_per_stage[1], 2));
  layer3_ = register_module("layer3", MakeStage(d[1], d[2], c.blocks_per_stage[2], 2));
  layer3_outconv_ = register_module("layer3_outconv", Conv(d[2], d[2], 1));
  layer2_outconv_ = register_module("layer2_outconv", Conv(d[1], d[2], 1));
  layer2_outconv2_ = register_module("layer2_outconv2", MergeHead(d[2], d[1]));
  layer1_outconv_ = register_module("layer1_outconv", Conv(d[0], d[1], 1));
  layer1_outconv2_ = register_module("layer1_outconv2", MergeHead(d[1], d[0]));

  // Kaiming-normal (fan_out, ReLU) for convolutions, unit BN: the reference initialisation.
  for (auto& module : modules(/*include_self=*/false)) {
    if (auto* conv = module->as<nn::Conv2d>()) {
      nn::init::kaiming_normal_(conv->weight, 0.0, torch::kFanOut, torch::kReLU);
    } else if (auto* bn = module->as<nn::BatchNorm2d>()) {
      nn::init::ones_(bn->weight);
      nn::init::zeros_(bn->bias);
    }
  }
}

namespace {

template <typename T>
const T* Element(const nn::Sequential& sequence, size_t index) {
  return sequence->ptr(index)->as<T>();
}

ConvWithNorm ConvOf(const nn::Conv2d& conv) {
  return {conv.get(), nullptr};
}

ConvWithNorm ConvWithNormOf(const nn::Sequential& sequence, size_t conv_index) {
  return {Element<nn::Conv2dImpl>(sequence, conv_index),
          Element<nn::BatchNorm2dImpl>(sequence, conv_index + 1)};
}

std::vector<BasicBlockLayers> StageLayers(const nn::Sequential& stage) {
  std::vector<BasicBlockLayers> blocks;
  for (size_t i = 0; i < stage->size(); ++i) {
    blocks.push_back(Element<BasicBlockImpl>(stage, i)->Layers());
  }
  return blocks;
}

}  // namespace

BasicBlockLayers BasicBlockImpl::Layers() const {
  BasicBlockLayers layers{{conv1_.get(), bn1_.get()}, {conv2_.get(), bn2_.get()}, {}};
  if (!downsample_.is_empty()) layers.downsample = ConvWithNormOf(downsample_, 0);
  return layers;
}

ResNetFpnLayers ResNetFpnImpl::Layers() const {
  ResNetFpnLayers layers;
  layers.stem = {conv1_.get(), bn1_.get()};
  layers.stages = {StageLayers(layer1_), StageLayers(layer2_), StageLayers(layer3_)};
  layers.layer3_out = ConvOf(layer3_outconv_);
  layers.layer2_out = ConvOf(layer2_outconv_);
  layers.layer2_merge_a = ConvWithNormOf(layer2_outconv2_, 0);
  layers.layer2_merge_b = {Element<nn::Conv2dImpl>(layer2_outconv2_, 3), nullptr};
  layers.layer1_out = ConvOf(layer1_outconv_);
  layers.layer1_merge_a = ConvWithNormOf(layer1_outconv2_, 0);
  layers.layer1_merge_b = {Element<nn::Conv2dImpl>(layer1_outconv2_, 3), nullptr};
  return layers;
}

nn::Sequential ResNetFpnImpl::MakeStage(int in_dim, int out_dim, int blocks, int stride) {
  nn::Sequential stage;
  stage->push_back(BasicBlock(in_dim, out_dim, stride));
  for (int i = 1; i < blocks; ++i) stage->push_back(BasicBlock(out_dim, out_dim, 1));
  return stage;
}

BackboneFeatures ResNetFpnImpl::forward(const torch::Tensor& image) {
  const torch::Tensor x0 = torch::relu(bn1_(conv1_(image)));
  const torch::Tensor x1 = layer1_->forward(x0);  // 1/2
  const torch::Tensor x2 = layer2_->forward(x1);  // 1/4
  const torch::Tensor x3 = layer3_->forward(x2);  // 1/8

  torch::Tensor coarse = layer3_outconv_(x3);
  const torch::Tensor f4 = layer2_outconv2_->forward(layer2_outconv_(x2) + Upsample2x(coarse));
  torch::Tensor fine = layer1_outconv2_->forward(layer1_outconv_(x1) + Upsample2x(f4));
  return {std::move(coarse), std::move(fine)};
}

}  // namespace loflat
