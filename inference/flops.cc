#include "inference/flops.h"

namespace loflat {
namespace {

double ConvMacs(double pixels, int kernel, int in, int out) {
  return pixels * kernel * kernel * in * out;
}

struct TransformerParts {
  double total = 0, attention = 0, dwconv = 0;
};

// One encoder layer: query tokens n_q attend to n_s source tokens.
TransformerParts LayerMacs(const TransformerConfig& t, double n_q, double n_s) {
  const double d = t.d_model, dh = t.head_dim();
  TransformerParts parts;
  parts.attention = n_s * d * dh     // sum_s k_s^T v_s, all heads
                    + n_q * d * dh;  // q (KV)
  if (t.attention == AttentionType::kFocused) {
    parts.dwconv = n_s * d * t.dwconv_kernel * t.dwconv_kernel;  // depth-wise conv on v
  }
  parts.total = n_q * d * d * 2            // q projection and merge
                + n_s * d * d * 2          // k and v projections
                + n_q * (2 * d) * (2 * d)  // MLP, first layer on [x, message]
                + n_q * (2 * d) * d        // MLP, second layer
                + parts.attention + parts.dwconv;
  return parts;
}

TransformerParts TransformerMacs(const TransformerConfig& t, double n0, double n1) {
  TransformerParts sum;
  const auto add = [&sum](const TransformerParts& p) {
    sum.total += p.total;
    sum.attention += p.attention;
    sum.dwconv += p.dwconv;
  };
  for (const LayerType type : t.layers) {
    const bool self = type == LayerType::kSelf;
    add(LayerMacs(t, n0, self ? n0 : n1));
    add(LayerMacs(t, n1, self ? n1 : n0));
  }
  return sum;
}

double StemMacs(const BackboneConfig& c, int height, int width) {
  return ConvMacs((height / 2.0) * (width / 2.0), 7, 1, c.initial_dim);
}

double FineHeadMacs(const BackboneConfig& c, int height, int width) {
  const double n2 = (height / 2.0) * (width / 2.0);
  const auto& d = c.block_dims;
  return ConvMacs(n2, 1, d[0], d[1]) + ConvMacs(n2, 3, d[1], d[1]) + ConvMacs(n2, 3, d[1], d[0]);
}

}  // namespace

double BackboneMacs(const BackboneConfig& c, int height, int width) {
  const double n2 = (height / 2.0) * (width / 2.0), n4 = n2 / 4, n8 = n2 / 16;
  const auto& d = c.block_dims;
  double macs = StemMacs(c, height, width);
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
  return macs + FineHeadMacs(c, height, width);  // layer1 merge
}

StageMacs AnalyticMacs(const ModelConfig& config, int height0, int width0, int height1,
                       int width1) {
  const double n0 = (height0 / 8.0) * (width0 / 8.0), n1 = (height1 / 8.0) * (width1 / 8.0);
  StageMacs macs;
  macs.backbone = BackboneMacs(config.backbone, height0, width0) +
                  BackboneMacs(config.backbone, height1, width1);
  macs.backbone_stem =
      StemMacs(config.backbone, height0, width0) + StemMacs(config.backbone, height1, width1);
  macs.backbone_fine_head = FineHeadMacs(config.backbone, height0, width0) +
                            FineHeadMacs(config.backbone, height1, width1);
  const TransformerParts coarse = TransformerMacs(config.coarse, n0, n1);
  macs.coarse_transformer = coarse.total;
  macs.coarse_attention = coarse.attention;
  macs.coarse_dwconv = coarse.dwconv;
  macs.coarse_matching = n0 * n1 * config.coarse_dim();
  const double ww = static_cast<double>(config.fine.window) * config.fine.window;
  const double dc = config.coarse_dim(), df = config.fine_dim();
  const TransformerParts fine = TransformerMacs(config.fine.transformer, ww, ww);
  macs.fine_per_match = 2 * (dc * df + ww * 2 * df * df)  // down_proj, merge_feat, both images
                        + fine.total + ww * df;
  macs.fine_attention_per_match = fine.attention;
  return macs;
}

}  // namespace loflat
