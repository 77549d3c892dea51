// Per-image features computed once and reused by every pair an image takes part in, with a cap
// on how many are held.
#pragma once

#include <algorithm>
#include <cstddef>
#include <functional>
#include <map>
#include <utility>

namespace loflat {

// Pairs are visited as (i, j > i) with i ascending, so images below the current i are never
// needed again: the lowest index is evicted first. With capacity >= the image count every image
// is computed exactly once; below that, memory stays at `capacity` images and later images are
// recomputed.
template <typename Features>
class FeatureCache {
 public:
  FeatureCache(size_t capacity, std::function<Features(int)> compute)
      : capacity_(std::max<size_t>(capacity, 2)), compute_(std::move(compute)) {}

  // The features of `index`, never evicting `keep` (the other image of the pair). The reference
  // stays valid until a later Get evicts the entry.
  const Features& Get(int index, int keep) {
    const auto found = cache_.find(index);
    if (found != cache_.end()) return found->second;
    while (cache_.size() >= capacity_) {
      auto victim = cache_.begin();
      if (victim->first == keep) ++victim;
      cache_.erase(victim);
    }
    ++computed_;
    return cache_.emplace(index, compute_(index)).first->second;
  }

  size_t size() const { return cache_.size(); }
  size_t computed() const { return computed_; }  // calls of `compute` so far

 private:
  size_t capacity_;
  std::function<Features(int)> compute_;
  std::map<int, Features> cache_;
  size_t computed_ = 0;
};

}  // namespace loflat
