// This machine's measured arithmetic peaks, against which loflat_bench sets each stage: the best
// of a few runs of a large 3x3 convolution (channels-last, as the fast path runs) and of a large
// square matrix product, per dtype.
#pragma once

#include <functional>
#include <map>
#include <string>

#include <torch/torch.h>

namespace loflat {

struct Peaks {
  std::map<torch::ScalarType, double> conv, matmul;  // GFLOP/s
};

// Milliseconds that `work` takes once.
double TimeMs(const std::function<void()>& work);

// `flops` over the fastest of `runs` timed runs of `work` (after one untimed), in GFLOP/s.
double BestGflops(const std::function<void()>& work, double flops, int runs);

// The peaks in float32 and, with `bf16`, in bf16.
Peaks MeasurePeaks(bool bf16);

// "<title>, <threads> threads (GFLOP/s): conv fp32 X, matmul fp32 Y[, conv bf16 .., matmul bf16
// ..]\n". Throws std::out_of_range if `peaks` lacks a dtype asked for.
std::string FormatPeaks(const std::string& title, int threads, const Peaks& peaks, bool bf16);

// The largest relative difference between two measurements of the same peaks, relative to `a`'s.
double LargestChange(const Peaks& a, const Peaks& b);

}  // namespace loflat
