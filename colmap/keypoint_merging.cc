#include "colmap/keypoint_merging.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

namespace loflat {
namespace {

constexpr double kMinWeight = 1e-6;  // zero-confidence matches still place their keypoint
constexpr uint32_t kBlobVersion = 1;
constexpr char kBlobMagic[4] = {'L', 'F', 'K', 'M'};
constexpr size_t kHeaderBytes = 4 + 4 + 4 + 8 + 8;
constexpr size_t kCellBytes = 4 + 4 + 8 + 8 + 8;

uint64_t PackCell(int32_t ix, int32_t iy) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(ix)) << 32) | static_cast<uint32_t>(iy);
}

int32_t CellIndex(float v, double cell_px, uint32_t image) {
  const double c = std::floor(static_cast<double>(v) / cell_px);
  if (!(c >= std::numeric_limits<int32_t>::min() && c <= std::numeric_limits<int32_t>::max())) {
    throw std::invalid_argument("KeypointMerger: coordinate " + std::to_string(v) + " of image " +
                                std::to_string(image) + " is outside the cell range");
  }
  return static_cast<int32_t>(c);
}

// Little-endian writer/reader, independent of the host byte order.
void PutU32(std::vector<uint8_t>* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void PutU64(std::vector<uint8_t>* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void PutF64(std::vector<uint8_t>* out, double v) {
  uint64_t bits;
  std::memcpy(&bits, &v, sizeof(bits));
  PutU64(out, bits);
}
uint32_t GetU32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(p[i]) << (8 * i);
  return v;
}
uint64_t GetU64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
  return v;
}
double GetF64(const uint8_t* p) {
  const uint64_t bits = GetU64(p);
  double v;
  std::memcpy(&v, &bits, sizeof(v));
  return v;
}

[[noreturn]] void BadBlob(uint32_t image, const std::string& why) {
  throw std::runtime_error("KeypointMerger: merging state of image " + std::to_string(image) +
                           " is corrupt: " + why);
}

}  // namespace

void KeypointMerger::SetCellSize(uint32_t image, double cell_px) {
  if (!(cell_px > 0.0) || !std::isfinite(cell_px)) {
    throw std::invalid_argument("KeypointMerger: cell size of image " + std::to_string(image) +
                                " must be a finite number > 0, got " + std::to_string(cell_px));
  }
  ImageState& state = images_[image];
  if (state.cell_px == cell_px) return;
  if (!state.cells.empty()) {
    throw std::logic_error("KeypointMerger: image " + std::to_string(image) +
                           " already has keypoints at cell size " + std::to_string(state.cell_px));
  }
  state.cell_px = cell_px;
}

KeypointMerger::ImageState& KeypointMerger::StateFor(uint32_t image) {
  const auto found = images_.find(image);
  if (found == images_.end() || found->second.cell_px <= 0.0) {
    throw std::logic_error("KeypointMerger: no cell size set for image " + std::to_string(image));
  }
  return found->second;
}

IndexPairs KeypointMerger::AddPair(uint32_t a, uint32_t b, const std::vector<PointMatch>& matches,
                                   std::vector<uint32_t>* kept_rows) {
  if (a == b) {
    throw std::invalid_argument("KeypointMerger: pair of image " + std::to_string(a) +
                                " with itself");
  }
  if (matches.size() > std::numeric_limits<uint32_t>::max()) {
    throw std::invalid_argument("KeypointMerger: too many matches in one pair");
  }
  ImageState& state_a = StateFor(a);
  ImageState& state_b = StateFor(b);

  // Cells of both ends; validated before anything changes, so a bad pair leaves no trace.
  const size_t n = matches.size();
  std::vector<uint64_t> cell_a(n), cell_b(n);
  for (size_t i = 0; i < n; ++i) {
    const PointMatch& m = matches[i];
    if (!std::isfinite(m.x0) || !std::isfinite(m.y0) || !std::isfinite(m.x1) ||
        !std::isfinite(m.y1) || !std::isfinite(m.confidence)) {
      throw std::invalid_argument("KeypointMerger: match " + std::to_string(i) + " of pair (" +
                                  std::to_string(a) + ", " + std::to_string(b) +
                                  ") has a non-finite value");
    }
    cell_a[i] = PackCell(CellIndex(m.x0, state_a.cell_px, a), CellIndex(m.y0, state_a.cell_px, a));
    cell_b[i] = PackCell(CellIndex(m.x1, state_b.cell_px, b), CellIndex(m.y1, state_b.cell_px, b));
  }

  // Mutual best per cell (hloc): the most confident match of each cell, on each side.
  auto best_per_cell = [&](const std::vector<uint64_t>& cells) {
    std::unordered_map<uint64_t, uint32_t> best;
    best.reserve(n);
    for (size_t i = 0; i < n; ++i) {
      const auto [it, inserted] = best.emplace(cells[i], static_cast<uint32_t>(i));
      if (!inserted && matches[i].confidence > matches[it->second].confidence) {
        it->second = static_cast<uint32_t>(i);
      }
    }
    return best;
  };
  const auto best_a = best_per_cell(cell_a);
  const auto best_b = best_per_cell(cell_b);

  auto keypoint = [](ImageState& state, uint64_t key) {
    const auto [it, inserted] = state.map.emplace(key, static_cast<uint32_t>(state.cells.size()));
    if (inserted) {
      state.cells.push_back(Cell{static_cast<int32_t>(static_cast<uint32_t>(key >> 32)),
                                 static_cast<int32_t>(static_cast<uint32_t>(key)), 0.0, 0.0, 0.0});
    }
    return it->second;
  };

  IndexPairs pairs;
  if (kept_rows != nullptr) kept_rows->clear();
  for (size_t i = 0; i < n; ++i) {
    if (best_a.at(cell_a[i]) != i || best_b.at(cell_b[i]) != i) continue;
    const PointMatch& m = matches[i];
    const double w = std::max(static_cast<double>(m.confidence), kMinWeight);
    const uint32_t ka = keypoint(state_a, cell_a[i]);
    const uint32_t kb = keypoint(state_b, cell_b[i]);
    Cell& ca = state_a.cells[ka];
    ca.weight += w;
    ca.wx += w * m.x0;
    ca.wy += w * m.y0;
    Cell& cb = state_b.cells[kb];
    cb.weight += w;
    cb.wx += w * m.x1;
    cb.wy += w * m.y1;
    pairs.push_back({ka, kb});
    if (kept_rows != nullptr) kept_rows->push_back(static_cast<uint32_t>(i));
  }
  return pairs;
}

Keypoints2D KeypointMerger::Keypoints(uint32_t image) const {
  Keypoints2D points;
  const auto found = images_.find(image);
  if (found == images_.end()) return points;
  points.reserve(found->second.cells.size());
  for (const Cell& c : found->second.cells) {
    // Every stored cell has weight >= kMinWeight (a keypoint exists only once a match is in it).
    points.push_back(
        {static_cast<float>(c.wx / c.weight + 0.5), static_cast<float>(c.wy / c.weight + 0.5)});
  }
  return points;
}

size_t KeypointMerger::NumKeypoints(uint32_t image) const {
  const auto found = images_.find(image);
  return found == images_.end() ? 0 : found->second.cells.size();
}

double KeypointMerger::CellSize(uint32_t image) const {
  const auto found = images_.find(image);
  return found == images_.end() ? 0.0 : found->second.cell_px;
}

std::vector<uint32_t> KeypointMerger::Images() const {
  std::vector<uint32_t> ids;
  for (const auto& [id, state] : images_) {
    if (state.cell_px > 0.0) ids.push_back(id);
  }
  return ids;
}

std::vector<uint8_t> KeypointMerger::SerializeImage(uint32_t image) const {
  const auto found = images_.find(image);
  if (found == images_.end() || found->second.cell_px <= 0.0) {
    throw std::logic_error("KeypointMerger: nothing to save for image " + std::to_string(image));
  }
  const ImageState& state = found->second;
  std::vector<uint8_t> blob;
  blob.reserve(kHeaderBytes + kCellBytes * state.cells.size());
  for (const char c : kBlobMagic) blob.push_back(static_cast<uint8_t>(c));
  PutU32(&blob, kBlobVersion);
  PutU32(&blob, image);
  PutF64(&blob, state.cell_px);
  PutU64(&blob, state.cells.size());
  for (const Cell& c : state.cells) {
    PutU32(&blob, static_cast<uint32_t>(c.ix));
    PutU32(&blob, static_cast<uint32_t>(c.iy));
    PutF64(&blob, c.weight);
    PutF64(&blob, c.wx);
    PutF64(&blob, c.wy);
  }
  return blob;
}

void KeypointMerger::RestoreImage(uint32_t image, const std::vector<uint8_t>& blob) {
  if (blob.size() < kHeaderBytes) BadBlob(image, "only " + std::to_string(blob.size()) + " bytes");
  const uint8_t* p = blob.data();
  if (std::memcmp(p, kBlobMagic, 4) != 0) BadBlob(image, "not a keypoint merging blob");
  const uint32_t version = GetU32(p + 4);
  if (version != kBlobVersion) BadBlob(image, "unknown version " + std::to_string(version));
  const uint32_t stored_image = GetU32(p + 8);
  if (stored_image != image) BadBlob(image, "it belongs to image " + std::to_string(stored_image));
  const double cell_px = GetF64(p + 12);
  if (!(cell_px > 0.0) || !std::isfinite(cell_px)) BadBlob(image, "bad cell size");
  const uint64_t count = GetU64(p + 20);
  if (count > (blob.size() - kHeaderBytes) / kCellBytes ||
      blob.size() != kHeaderBytes + count * kCellBytes) {
    BadBlob(image, std::to_string(blob.size()) + " bytes for " + std::to_string(count) +
                       " keypoints (expected " + std::to_string(kHeaderBytes + count * kCellBytes) +
                       ")");
  }

  ImageState state;
  state.cell_px = cell_px;
  state.cells.reserve(count);
  state.map.reserve(count);
  p += kHeaderBytes;
  for (uint64_t k = 0; k < count; ++k, p += kCellBytes) {
    Cell c{static_cast<int32_t>(GetU32(p)), static_cast<int32_t>(GetU32(p + 4)), GetF64(p + 8),
           GetF64(p + 16), GetF64(p + 24)};
    if (!(c.weight > 0.0) || !std::isfinite(c.weight) || !std::isfinite(c.wx) ||
        !std::isfinite(c.wy)) {
      BadBlob(image, "keypoint " + std::to_string(k) + " has invalid sums");
    }
    if (!state.map.emplace(PackCell(c.ix, c.iy), static_cast<uint32_t>(k)).second) {
      BadBlob(image, "keypoint " + std::to_string(k) + " repeats a cell");
    }
    state.cells.push_back(c);
  }
  images_[image] = std::move(state);
}

std::vector<PointMatch> UnionBidirectional(const std::vector<PointMatch>& ab,
                                           const std::vector<PointMatch>& ba_swapped) {
  std::vector<PointMatch> all;
  all.reserve(ab.size() + ba_swapped.size());
  all.insert(all.end(), ab.begin(), ab.end());
  all.insert(all.end(), ba_swapped.begin(), ba_swapped.end());
  return all;
}

}  // namespace loflat
