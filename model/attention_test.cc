// Linear and focused linear attention against explicit O(N^2) float64 computations.
#include "model/attention.h"

#include <gtest/gtest.h>

#include <cmath>

namespace loflat {
namespace {

using torch::indexing::Slice;

constexpr int kChannels = 16;
constexpr int kHeads = 2;
constexpr double kP = 3.0;

torch::Tensor RandomTokens(int64_t batch, int64_t tokens, uint64_t seed) {
  torch::manual_seed(seed);
  return torch::randn({batch, tokens, kChannels}, torch::kFloat64);
}

// Grid mask [B, H*W]: cell (y, x) valid iff y < valid_h and x < valid_w.
torch::Tensor TopLeftMask(int64_t batch, GridSize grid, int64_t valid_h, int64_t valid_w) {
  torch::Tensor m = torch::zeros({batch, grid.height, grid.width}, torch::kBool);
  m.index_put_({Slice(), Slice(0, valid_h), Slice(0, valid_w)}, true);
  return m.reshape({batch, grid.tokens()});
}

// phi_p of one token, written from the paper's formula without the max-rescaling trick.
std::vector<double> ReferenceFocusedFeature(const double* x, const std::vector<double>& scale) {
  std::vector<double> y(kChannels), yp(kChannels);
  double norm = 0, norm_p = 0;
  for (int c = 0; c < kChannels; ++c) {
    y[c] = (std::max(x[c], 0.0) + 1e-6) / std::log1p(std::exp(scale[c]));
    yp[c] = std::pow(y[c], kP);
    norm += y[c] * y[c];
    norm_p += yp[c] * yp[c];
  }
  for (int c = 0; c < kChannels; ++c) yp[c] *= std::sqrt(norm) / std::sqrt(norm_p);
  return yp;
}

std::vector<double> ReferenceEluFeature(const double* x) {
  std::vector<double> y(kChannels);
  for (int c = 0; c < kChannels; ++c) y[c] = x[c] > 0 ? x[c] + 1 : std::exp(x[c]);
  return y;
}

struct Reference {
  bool focused = false;
  std::vector<double> scale;  // focused only
  torch::Tensor dw_weight;    // [dh, 1, k, k], focused only
  torch::Tensor dw_bias;      // [dh]
};

// out_l = sum_s A_ls v_s / (sum_s A_ls + eps_total) (+ DWConv(v)_l), A_ls = phi(q_l).phi(k_s) per
// head, over valid s only, computed pair by pair.
torch::Tensor ReferenceAttention(const Reference& ref, const torch::Tensor& q,
                                 const torch::Tensor& k, const torch::Tensor& v,
                                 const torch::Tensor& kv_mask, GridSize grid) {
  const int64_t batch = q.size(0), nq = q.size(1), ns = k.size(1), dh = kChannels / kHeads;
  torch::Tensor out = torch::zeros_like(q);
  auto qa = q.accessor<double, 3>();
  auto ka = k.accessor<double, 3>();
  auto va = v.accessor<double, 3>();
  auto oa = out.accessor<double, 3>();
  for (int64_t b = 0; b < batch; ++b) {
    auto valid = [&](int64_t s) { return !kv_mask.defined() || kv_mask[b][s].item<bool>(); };
    int64_t n_valid = 0;
    for (int64_t s = 0; s < ns; ++s) n_valid += valid(s);
    std::vector<std::vector<double>> phi_k(ns);
    for (int64_t s = 0; s < ns; ++s) {
      phi_k[s] = ref.focused ? ReferenceFocusedFeature(&ka[b][s][0], ref.scale)
                             : ReferenceEluFeature(&ka[b][s][0]);
    }
    for (int64_t l = 0; l < nq; ++l) {
      const auto phi_q = ref.focused ? ReferenceFocusedFeature(&qa[b][l][0], ref.scale)
                                     : ReferenceEluFeature(&qa[b][l][0]);
      for (int64_t h = 0; h < kHeads; ++h) {
        double denom =
            ref.focused ? n_valid * FocusedLinearAttentionImpl::kEps : LinearAttentionImpl::kEps;
        std::vector<double> num(dh, 0.0);
        for (int64_t s = 0; s < ns; ++s) {
          if (!valid(s)) continue;
          double a = 0;
          for (int64_t j = 0; j < dh; ++j) a += phi_q[h * dh + j] * phi_k[s][h * dh + j];
          denom += a;
          for (int64_t j = 0; j < dh; ++j) num[j] += a * va[b][s][h * dh + j];
        }
        for (int64_t j = 0; j < dh; ++j) oa[b][l][h * dh + j] = num[j] / denom;
      }
    }
    if (!ref.focused) continue;
    // Depth-wise convolution of v on the grid, zero outside it and at padded tokens.
    const int64_t ks = ref.dw_weight.size(2), r = ks / 2;
    auto w = ref.dw_weight.accessor<double, 4>();
    auto bias = ref.dw_bias.accessor<double, 1>();
    for (int64_t y = 0; y < grid.height; ++y) {
      for (int64_t x = 0; x < grid.width; ++x) {
        for (int64_t c = 0; c < kChannels; ++c) {
          const int64_t j = c % dh;  // kernels shared across heads
          double acc = bias[j];
          for (int64_t dy = -r; dy <= r; ++dy) {
            for (int64_t dx = -r; dx <= r; ++dx) {
              const int64_t yy = y + dy, xx = x + dx;
              if (yy < 0 || xx < 0 || yy >= grid.height || xx >= grid.width) continue;
              const int64_t s = yy * grid.width + xx;
              if (!valid(s)) continue;
              acc += w[j][0][dy + r][dx + r] * va[b][s][c];
            }
          }
          oa[b][y * grid.width + x][c] += acc;
        }
      }
    }
  }
  return out;
}

FocusedLinearAttention MakeFocused(uint64_t seed) {
  torch::manual_seed(seed);
  FocusedLinearAttention attn(kChannels, kHeads, kP, 3);
  attn->to(torch::kFloat64);
  torch::NoGradGuard no_grad;
  attn->scale().uniform_(-1.0, 1.0);  // away from the all-equal init, so per-channel scale matters
  return attn;
}

Reference ReferenceOf(FocusedLinearAttention& attn) {
  Reference ref;
  ref.focused = true;
  const torch::Tensor s = attn->scale().detach().reshape({-1}).contiguous();
  ref.scale.assign(s.data_ptr<double>(), s.data_ptr<double>() + s.numel());
  ref.dw_weight = attn->dwc()->weight.detach().contiguous();
  ref.dw_bias = attn->dwc()->bias.detach().contiguous();
  return ref;
}

TEST(FocusingFunction, PreservesNormsAndSharpens) {
  torch::manual_seed(1);
  const torch::Tensor x = torch::rand({50, 32}, torch::kFloat64) + 0.01;
  const torch::Tensor y = FocusingFunction(x, 3.0);
  EXPECT_TRUE(torch::allclose(y.norm(2, -1), x.norm(2, -1), 1e-12, 1e-12));
  // Direction: proportional to x^3.
  const torch::Tensor expected = x.pow(3) * (x.norm(2, -1, true) / x.pow(3).norm(2, -1, true));
  EXPECT_TRUE(torch::allclose(y, expected, 1e-12, 1e-12));
  // Sharper: the largest component takes a bigger share of the norm.
  EXPECT_TRUE((y.amax(-1) / y.norm(2, -1) > x.amax(-1) / x.norm(2, -1)).all().item<bool>());
}

TEST(FocusingFunction, NoOverflowForLargeActivationsInFloat32) {
  const torch::Tensor x = torch::tensor({{1e15f, 2e15f, 3e15f}});
  const torch::Tensor y = FocusingFunction(x, 3.0);
  EXPECT_TRUE(torch::isfinite(y).all().item<bool>());
  EXPECT_NEAR(y.norm().item<double>() / x.norm().item<double>(), 1.0, 1e-5);
}

TEST(LinearAttention, MatchesQuadraticReference) {
  LinearAttention attn(kHeads);
  const GridSize gq{3, 4}, gs{5, 2};
  const torch::Tensor q = RandomTokens(2, gq.tokens(), 1), k = RandomTokens(2, gs.tokens(), 2),
                      v = RandomTokens(2, gs.tokens(), 3);
  const torch::Tensor out = attn->Attend(q, k, v, {}, {}, gq, gs);
  const torch::Tensor ref = ReferenceAttention(Reference{}, q, k, v, {}, gs);
  EXPECT_TRUE(torch::allclose(out, ref, 1e-10, 1e-10)) << (out - ref).abs().max();
}

TEST(LinearAttention, MasksMatchQuadraticReference) {
  LinearAttention attn(kHeads);
  const GridSize g{4, 5};
  const torch::Tensor q = RandomTokens(2, g.tokens(), 4), k = RandomTokens(2, g.tokens(), 5),
                      v = RandomTokens(2, g.tokens(), 6);
  const torch::Tensor q_mask = TopLeftMask(2, g, 3, 4), kv_mask = TopLeftMask(2, g, 2, 5);
  const torch::Tensor out = attn->Attend(q, k, v, q_mask, kv_mask, g, g);
  const torch::Tensor ref = ReferenceAttention(Reference{}, q, k, v, kv_mask, g);
  const torch::Tensor valid = q_mask.unsqueeze(-1);
  EXPECT_TRUE(torch::allclose(out * valid, ref * valid, 1e-10, 1e-10));
  EXPECT_EQ((out * valid.logical_not()).abs().max().item<double>(), 0.0);  // padded queries: 0
}

TEST(FocusedLinearAttention, MatchesQuadraticReference) {
  FocusedLinearAttention attn = MakeFocused(7);
  const GridSize g{4, 5};
  const torch::Tensor q = RandomTokens(2, g.tokens(), 8), k = RandomTokens(2, g.tokens(), 9),
                      v = RandomTokens(2, g.tokens(), 10);
  const torch::Tensor out = attn->Attend(q, k, v, {}, {}, g, g);
  const torch::Tensor ref = ReferenceAttention(ReferenceOf(attn), q, k, v, {}, g);
  EXPECT_TRUE(torch::allclose(out, ref, 1e-10, 1e-10)) << (out - ref).abs().max();
}

TEST(FocusedLinearAttention, CrossAttentionBetweenDifferentTokenCounts) {
  FocusedLinearAttention attn = MakeFocused(11);
  const GridSize g{3, 3};
  // Same grid (DWConv adds at identical positions); k, v from another image.
  const torch::Tensor q = RandomTokens(1, g.tokens(), 12), k = RandomTokens(1, g.tokens(), 13),
                      v = RandomTokens(1, g.tokens(), 14);
  const torch::Tensor out = attn->Attend(q, k, v, {}, {}, g, g);
  EXPECT_TRUE(
      torch::allclose(out, ReferenceAttention(ReferenceOf(attn), q, k, v, {}, g), 1e-10, 1e-10));
  // Different grids: the DWConv map is resized to the query grid; shapes stay consistent.
  const GridSize gs{2, 6};
  const torch::Tensor k2 = RandomTokens(1, gs.tokens(), 15), v2 = RandomTokens(1, gs.tokens(), 16);
  EXPECT_EQ(attn->Attend(q, k2, v2, {}, {}, g, gs).sizes(), q.sizes());
}

TEST(FocusedLinearAttention, MasksMatchQuadraticReference) {
  FocusedLinearAttention attn = MakeFocused(17);
  const GridSize g{5, 6};
  const torch::Tensor q = RandomTokens(2, g.tokens(), 18), k = RandomTokens(2, g.tokens(), 19),
                      v = RandomTokens(2, g.tokens(), 20);
  const torch::Tensor q_mask = TopLeftMask(2, g, 4, 4), kv_mask = TopLeftMask(2, g, 3, 5);
  const torch::Tensor out = attn->Attend(q, k, v, q_mask, kv_mask, g, g);
  const torch::Tensor ref = ReferenceAttention(ReferenceOf(attn), q, k, v, kv_mask, g);
  const torch::Tensor valid = q_mask.unsqueeze(-1);
  EXPECT_TRUE(torch::allclose(out * valid, ref * valid, 1e-10, 1e-10))
      << ((out - ref) * valid).abs().max();
}

// The same tokens with and without extra padded rows/columns (filled with garbage) give the
// same output on the valid tokens.
template <typename Attention>
void ExpectPaddingChangesNothing(Attention& attn) {
  const GridSize small{3, 4}, big{5, 7};
  torch::manual_seed(21);
  const torch::Tensor q_big = torch::randn({1, big.height, big.width, kChannels}, torch::kFloat64);
  const torch::Tensor k_big = torch::randn({1, big.height, big.width, kChannels}, torch::kFloat64);
  const torch::Tensor v_big = torch::randn({1, big.height, big.width, kChannels}, torch::kFloat64);
  auto crop = [&](const torch::Tensor& t) {
    return t.index({Slice(), Slice(0, small.height), Slice(0, small.width)})
        .reshape({1, small.tokens(), kChannels});
  };
  auto flat = [&](const torch::Tensor& t) { return t.reshape({1, big.tokens(), kChannels}); };
  const torch::Tensor mask = TopLeftMask(1, big, small.height, small.width);
  const torch::Tensor padded_out =
      attn->Attend(flat(q_big), flat(k_big), flat(v_big), mask, mask, big, big)
          .reshape({1, big.height, big.width, kChannels});
  const torch::Tensor plain_out =
      attn->Attend(crop(q_big), crop(k_big), crop(v_big), {}, {}, small, small);
  EXPECT_TRUE(torch::allclose(crop(padded_out), plain_out, 1e-12, 1e-12))
      << (crop(padded_out) - plain_out).abs().max();
}

TEST(LinearAttention, PaddedTokensChangeNothing) {
  LinearAttention attn(kHeads);
  ExpectPaddingChangesNothing(attn);
}

TEST(FocusedLinearAttention, PaddedTokensChangeNothing) {
  FocusedLinearAttention attn = MakeFocused(22);
  ExpectPaddingChangesNothing(attn);
}

TEST(FocusedLinearAttention, NewTensorsAndInitialisation) {
  FocusedLinearAttention attn(256, 8, 3.0, 5);
  const auto params = attn->named_parameters();
  ASSERT_EQ(params.size(), 3u);  // scale, dwc.weight, dwc.bias: 256 + 800 + 32 = 1088
  EXPECT_EQ(params["scale"].sizes(), (std::vector<int64_t>{1, 1, 256}));
  EXPECT_EQ(params["dwc.weight"].sizes(), (std::vector<int64_t>{32, 1, 5, 5}));
  EXPECT_EQ(params["dwc.bias"].sizes(), (std::vector<int64_t>{32}));
  EXPECT_EQ(params["scale"].abs().max().item<float>(), 0.0f);  // softplus(0) = ln 2
}

}  // namespace
}  // namespace loflat
