#include "inference/measured_peaks.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "kernels/matrix_product.h"

namespace loflat {

double TimeMs(const std::function<void()>& work) {
  const auto start = std::chrono::steady_clock::now();
  work();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

double BestGflops(const std::function<void()>& work, double flops, int runs) {
  work();
  double best_ms = 1e30;
  for (int i = 0; i < runs; ++i) best_ms = std::min(best_ms, TimeMs(work));
  return flops / (best_ms * 1e6);
}

namespace {

// The matrix peak is the fastest of the ways the fast path multiplies matrices, each measured
// for both dtypes so that each peak is the strictest: torch::mm (OpenBLAS in float32, oneDNN in
// bf16), the same product as a 1x1 oneDNN convolution over a channels-last image of the rows
// (float32 products run that way: matrix_product.h), and oneDNN's gemm with float32 results
// (the bf16 products' row blocks and the similarity).
double MeasureMatmulPeak(torch::ScalarType type) {
  const int64_t n = 2048;
  const double flops = 2.0 * n * n * n;
  const torch::Tensor a = torch::randn({n, n}).to(type), b = torch::randn({n, n}).to(type);
  const double mm = BestGflops([&] { torch::mm(a, b); }, flops, 3);
  const torch::Tensor rows = a.view({1, n, 1, n}).permute({0, 3, 1, 2});
  const torch::Tensor filters = b.t().contiguous().view({n, n, 1, 1});
  const double conv1x1 = BestGflops([&] { torch::conv2d(rows, filters); }, flops, 3);
  torch::Tensor c = torch::empty({n, n});
  const double gemm = BestGflops(
      [&] {
        if (type == torch::kBFloat16) {
          GemmNTBf16(static_cast<const uint16_t*>(a.data_ptr()),
                     static_cast<const uint16_t*>(b.data_ptr()), n, n, n, c.data_ptr<float>());
        } else {
          GemmNT(a.data_ptr<float>(), b.data_ptr<float>(), n, n, n, c.data_ptr<float>());
        }
      },
      flops, 3);
  return std::max({mm, conv1x1, gemm});
}

double MeasureConvPeak(torch::ScalarType type) {
  const auto cl = torch::MemoryFormat::ChannelsLast;
  const torch::Tensor x = torch::randn({1, 256, 120, 160}).to(type).contiguous(cl);
  const torch::Tensor w = (torch::randn({256, 256, 3, 3}) * 0.02).to(type).contiguous(cl);
  const double conv_flops = 2.0 * 256 * 256 * 9 * 120 * 160;
  return BestGflops([&] { torch::conv2d(x, w, {}, 1, 1); }, conv_flops, 3);
}

}  // namespace

Peaks MeasurePeaks(bool bf16) {
  torch::NoGradGuard no_grad;
  Peaks peaks;
  std::vector<torch::ScalarType> types = {torch::kFloat32};
  if (bf16) types.push_back(torch::kBFloat16);
  for (const auto type : types) {
    peaks.conv[type] = MeasureConvPeak(type);
    peaks.matmul[type] = MeasureMatmulPeak(type);
  }
  return peaks;
}

std::string FormatPeaks(const std::string& title, int threads, const Peaks& peaks, bool bf16) {
  char text[512];
  int n = std::snprintf(text, sizeof text,
                        "%s, %d threads (GFLOP/s): conv fp32 %.1f, matmul fp32 %.1f", title.c_str(),
                        threads, peaks.conv.at(torch::kFloat32), peaks.matmul.at(torch::kFloat32));
  std::string line(text, std::min<size_t>(n, sizeof text - 1));
  if (bf16) {
    n = std::snprintf(text, sizeof text, ", conv bf16 %.1f, matmul bf16 %.1f",
                      peaks.conv.at(torch::kBFloat16), peaks.matmul.at(torch::kBFloat16));
    line.append(text, std::min<size_t>(n, sizeof text - 1));
  }
  return line + "\n";
}

double LargestChange(const Peaks& a, const Peaks& b) {
  double largest = 0;
  const auto compare = [&](const std::map<torch::ScalarType, double>& x,
                           const std::map<torch::ScalarType, double>& y) {
    for (const auto& [type, gflops] : x) {
      largest = std::max(largest, std::abs(y.at(type) - gflops) / gflops);
    }
  };
  compare(a.conv, b.conv);
  compare(a.matmul, b.matmul);
  return largest;
}

}  // namespace loflat
