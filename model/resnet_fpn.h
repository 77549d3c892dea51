// ResNet-FPN backbone with outputs at 1/8 (coarse) and 1/2 (fine) resolution, module names as in
// LoFTR's ResNetFPN_8_2 so that its checkpoint loads by name.
#pragma once

#include <torch/torch.h>

#include <vector>

#include "model/model_config.h"

namespace loflat {

// A convolution and the BatchNorm that follows it (null where none does).
struct ConvWithNorm {
  const torch::nn::Conv2dImpl* conv = nullptr;
  const torch::nn::BatchNorm2dImpl* norm = nullptr;
};

// A residual block's layers; downsample.conv is null where the shortcut is the identity.
struct BasicBlockLayers {
  ConvWithNorm conv1, conv2, downsample;
};

class BasicBlockImpl : public torch::nn::Module {
 public:
  BasicBlockImpl(int in_dim, int out_dim, int stride);
  torch::Tensor forward(const torch::Tensor& x);
  BasicBlockLayers Layers() const;

 private:
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  torch::nn::Sequential downsample_{nullptr};  // conv1x1 + BN; only when the shape changes
};
TORCH_MODULE(BasicBlock);

struct BackboneFeatures {
  torch::Tensor coarse;  // [B, block_dims[2], H/8, W/8]
  torch::Tensor fine;    // [B, block_dims[0], H/2, W/2]
};

// The FPN's 2x bilinear upsampling (align_corners, as LoFTR), in x's dtype and memory format.
torch::Tensor Upsample2x(const torch::Tensor& x);

// The backbone's layers in forward order, for code that folds them (the inference fast path).
// Each merge head is a 3x3 convolution with BatchNorm, a leaky ReLU and a 3x3 convolution (a, b).
struct ResNetFpnLayers {
  ConvWithNorm stem;
  std::vector<std::vector<BasicBlockLayers>> stages;  // outputs at 1/2, 1/4, 1/8
  ConvWithNorm layer3_out, layer2_out, layer2_merge_a, layer2_merge_b;
  ConvWithNorm layer1_out, layer1_merge_a, layer1_merge_b;
};

class ResNetFpnImpl : public torch::nn::Module {
 public:
  explicit ResNetFpnImpl(const BackboneConfig& config);
  // image: [B, 1, H, W] float in [0, 1], H and W multiples of 8.
  BackboneFeatures forward(const torch::Tensor& image);
  ResNetFpnLayers Layers() const;

 private:
  torch::nn::Sequential MakeStage(int in_dim, int out_dim, int blocks, int stride);

  torch::nn::Conv2d conv1_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr};
  torch::nn::Sequential layer1_{nullptr}, layer2_{nullptr}, layer3_{nullptr};
  torch::nn::Conv2d layer3_outconv_{nullptr}, layer2_outconv_{nullptr}, layer1_outconv_{nullptr};
  torch::nn::Sequential layer2_outconv2_{nullptr}, layer1_outconv2_{nullptr};
};
TORCH_MODULE(ResNetFpn);

}  // namespace loflat
