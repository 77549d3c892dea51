#include "matcher/flops.h"

namespace loflat {
namespace {

double ConvMacs(double pixels, int kernel, int in, int out) {
  return pixels * kernel * kernel * in * out;
}

// One encoder layer: query tokens n_q attend to n_s source tokens.
double LayerMacs(const TransformerConfig& t, double n_q, double n_s) {
  const double d = t.d_model, dh = t.head_dim();
  double macs = n_q * d * d * 2            // q projection and merge
                + n_s * d * d * 2          // k and v projections
                + n_q * (2 * d) * (2 * d)  // MLP, first layer on [x, message]
                + n_q * (2 * d) * d        // MLP, second layer
                + n_s * d * dh             // sum_s k_s^T v_s, all heads
                + n_q * d * dh;            // q (KV)
  if (t.attention == AttentionType::kFocused) {
    macs += n_s * d * t.dwconv_kernel * t.dwconv_kernel;  // depth-wise conv on v
  }
  return macs;
}

double TransformerMacs(const TransformerConfig& t, double n0, double n1) {
  double macs = 0;
  for (const LayerType type : t.layers) {
    macs += type == LayerType::kSelf ? LayerMacs(t, n0, n0) + LayerMacs(t, n1, n1)
                                     : LayerMacs(t, n0, n1) + LayerMacs(t, n1, n0);
  }
  return macs;
}

}  // namespace

double BackboneMacs(const BackboneConfig& c, int height, int width) {
  const double n2 = (height / 2.0) * (width / 2.0), n4 = n2 / 4, n8 = n2 / 16;
  const auto& d = c.block_dims;
  double macs = ConvMacs(n2, 7, 1, c.initial_dim);
  const double pixels[3] = {n2, n4, n8};
  int in = c.initial_dim;
  for (int stage = 0; stage < 3; ++stage) {
    for (int block = 0; block < c.blocks_per_stage[stage]; ++block) {
      const int out = d[stage];
      macs += ConvMacs(pixels[stage], 3, in, out) + ConvMacs(pixels[stage], 3, out, out);
      if (in != out || (block == 0 && stage > 0)) macs += ConvMacs(pixels[stage], 1, in, out);
      in = out;
    }
  }
  macs += ConvMacs(n8, 1, d[2], d[2]);                                 // layer3_outconv
  macs += ConvMacs(n4, 1, d[1], d[2]) + ConvMacs(n4, 3, d[2], d[2]) +  // layer2 merge
          ConvMacs(n4, 3, d[2], d[1]);
  macs += ConvMacs(n2, 1, d[0], d[1]) + ConvMacs(n2, 3, d[1], d[1]) +  // layer1 merge
          ConvMacs(n2, 3, d[1], d[0]);
  return macs;
}

StageMacs AnalyticMacs(const ModelConfig& config, int height0, int width0, int height1,
                       int width1) {
  const double n0 = (height0 / 8.0) * (width0 / 8.0), n1 = (height1 / 8.0) * (width1 / 8.0);
  StageMacs macs;
  macs.backbone = BackboneMacs(config.backbone, height0, width0) +
                  BackboneMacs(config.backbone, height1, width1);
  macs.coarse_transformer = TransformerMacs(config.coarse, n0, n1);
  macs.coarse_matching = n0 * n1 * config.coarse_dim();
  const double ww = static_cast<double>(config.fine.window) * config.fine.window;
  const double dc = config.coarse_dim(), df = config.fine_dim();
  macs.fine_per_match = 2 * (dc * df + ww * 2 * df * df)  // down_proj, merge_feat, both images
                        + TransformerMacs(config.fine.transformer, ww, ww) + ww * df;
  return macs;
}

}  // namespace loflat
