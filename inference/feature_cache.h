// Per-image features computed once and reused by every pair an image takes part in, held within
// a bound on their bytes and on their count.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <list>
#include <map>
#include <stdexcept>
#include <utility>

namespace loflat {

// Which entry makes room first: the least recently used one (pairs in any order), or the lowest
// image index (pairs visited as (i, j > i) with i ascending never need an image below i again).
enum class CacheEviction { kLeastRecentlyUsed, kLowestIndex };

struct FeatureCacheLimits {
  int64_t max_bytes = std::numeric_limits<int64_t>::max();
  size_t max_entries = std::numeric_limits<size_t>::max();  // at least 2 are always allowed
  CacheEviction eviction = CacheEviction::kLeastRecentlyUsed;
};

// Holds at most `max_entries` (2 or more) and, as long as more than two are held, at most
// `max_bytes` of features: whatever the bounds, the two images of a pair stay. Room for the
// count is made before a computation, room for the bytes after it (only then are they known).
template <typename Features>
class FeatureCache {
 public:
  using Compute = std::function<Features(int)>;
  using Bytes = std::function<int64_t(const Features&)>;
  static constexpr int kKeepNone = std::numeric_limits<int>::min();

  // `bytes` measures an entry; without it every entry counts as 0 bytes.
  FeatureCache(FeatureCacheLimits limits, Compute compute, Bytes bytes = nullptr)
      : limits_(limits), compute_(std::move(compute)), bytes_of_(std::move(bytes)) {
    limits_.max_entries = std::max<size_t>(limits_.max_entries, 2);
    if (!compute_) throw std::invalid_argument("a feature cache needs a compute function");
  }

  // The features of `index`, never evicting `keep` (the other image of the pair). The reference
  // stays valid until a later Get evicts the entry or Clear.
  const Features& Get(int index, int keep = kKeepNone) {
    const auto found = entries_.find(index);
    if (found != entries_.end()) {
      recency_.splice(recency_.begin(), recency_, found->second.recency);
      return found->second.features;
    }
    while (entries_.size() >= limits_.max_entries) Evict(keep);
    Features features = compute_(index);
    ++computed_;
    const int64_t bytes = bytes_of_ ? bytes_of_(features) : 0;
    while (entries_.size() >= 2 && bytes_ + bytes > limits_.max_bytes) Evict(keep);
    recency_.push_front(index);
    Entry& entry = entries_[index];
    entry.features = std::move(features);
    entry.recency = recency_.begin();
    entry.bytes = bytes;
    bytes_ += bytes;
    return entry.features;
  }

  void Clear() {
    entries_.clear();
    recency_.clear();
    bytes_ = 0;
  }

  size_t size() const { return entries_.size(); }
  int64_t bytes() const { return bytes_; }        // of the entries held
  int64_t computed() const { return computed_; }  // calls of `compute` so far
  bool contains(int index) const { return entries_.count(index) > 0; }

 private:
  struct Entry {
    Features features;
    std::list<int>::iterator recency;
    int64_t bytes = 0;
  };

  // Removes the first entry in eviction order other than `keep`; needs two or more entries.
  void Evict(int keep) {
    int victim = 0;
    if (limits_.eviction == CacheEviction::kLowestIndex) {
      auto it = entries_.begin();
      if (it->first == keep) ++it;
      victim = it->first;
    } else {
      auto it = std::prev(recency_.end());
      if (*it == keep) --it;
      victim = *it;
    }
    const auto entry = entries_.find(victim);
    recency_.erase(entry->second.recency);
    bytes_ -= entry->second.bytes;
    entries_.erase(entry);
  }

  FeatureCacheLimits limits_;
  Compute compute_;
  Bytes bytes_of_;
  std::map<int, Entry> entries_;  // by image index
  std::list<int> recency_;        // most recently used first
  int64_t bytes_ = 0, computed_ = 0;
};

}  // namespace loflat
