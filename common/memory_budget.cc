#include "common/memory_budget.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace loflat {

namespace {

// Runtime, allocator pools and libraries before any image: the fixed part of a run.
constexpr int64_t kFixedBytes = int64_t{256} << 20;
// The weights, their folded inference copy and packed product operands.
constexpr int64_t kWeightCopies = 4;
// Live float32 maps per image and coarse cell, in units of one map of every stage: above what the
// measured peaks of both presets need (README, loflat_colmap_match), with a margin.
constexpr double kLiveMapsPerCell = 4.5;
// Streamed matching: each thread's similarity slab, at least 64 rows, and its reductions.
constexpr int64_t kSlabElements = int64_t{1} << 20;
constexpr int64_t kMinSlabRows = 64;

}  // namespace

int64_t EstimatePairPeakBytes(const PairMemoryModel& model, int64_t grid_height,
                              int64_t grid_width) {
  // A turned image swaps its grid's sides: the common grid may span both.
  if (model.any_quarter_turn) grid_height = grid_width = std::max(grid_height, grid_width);
  const int64_t cells = std::max<int64_t>(0, grid_height) * std::max<int64_t>(0, grid_width);
  // One coarse cell is 4x4 positions at 1/2 resolution, 2x2 at 1/4 and one at 1/8.
  const int64_t floats_per_cell =
      16 * std::max(model.initial_dim, model.fine_dim) + 4 * model.mid_dim + model.coarse_dim;
  const auto per_image =
      static_cast<int64_t>(kLiveMapsPerCell * static_cast<double>(cells * floats_per_cell * 4));
  int64_t matching = 0;
  if (model.streamed_matching) {
    const int64_t slab = std::max(kSlabElements, kMinSlabRows * cells);
    matching = 2 * std::max(1, model.threads) * slab * 4;
  } else {
    matching = 4 * cells * cells * 4;
  }
  return kFixedBytes + kWeightCopies * model.weight_bytes + 2 * per_image + matching;
}

int64_t EstimateFeatureBytes(const PairMemoryModel& model, int64_t grid_height,
                             int64_t grid_width) {
  const int64_t cells = std::max<int64_t>(0, grid_height) * std::max<int64_t>(0, grid_width);
  // Model input (64 pixels a cell), the 1/2 map, the 1/8 map and the coarse tokens.
  return cells * 4 * (64 + 16 * model.fine_dim + 2 * model.coarse_dim);
}

int LargestFittingResize(const std::function<int64_t(int)>& bytes_at, int requested,
                         int64_t budget) {
  for (int resize = requested / 8 * 8; resize >= 32; resize -= 8) {
    if (bytes_at(resize) <= budget) return resize;
  }
  return 0;
}

int64_t PhysicalMemoryBytes() {
  std::ifstream meminfo("/proc/meminfo");
  std::string line;
  while (std::getline(meminfo, line)) {
    std::istringstream fields(line);
    std::string key, unit;
    int64_t kib = 0;
    if (fields >> key >> kib >> unit && key == "MemTotal:") return kib * 1024;
  }
  return 0;
}

int64_t DefaultMemoryBudgetBytes() {
  const int64_t physical = PhysicalMemoryBytes();
  return physical > 0 ? physical / 4 * 3 : int64_t{4} << 30;
}

std::string FormatBytes(int64_t bytes) {
  char text[32];
  if (bytes >= (int64_t{1} << 30)) {
    std::snprintf(text, sizeof(text), "%.1f GiB", static_cast<double>(bytes) / (1 << 30));
  } else {
    std::snprintf(text, sizeof(text), "%lld MiB", static_cast<long long>(bytes >> 20));
  }
  return text;
}

}  // namespace loflat
