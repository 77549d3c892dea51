// Which image pairs to match: exhaustive, sequential (COLMAP 3.8's sequential matcher), an explicit
// COLMAP match list, or retrieval by a global descriptor; and an order that keeps each image's
// pairs together.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace loflat {

// Indices into the sorted image list; a < b (canonical), so a pair and its reverse are one pair.
struct ImagePair {
  uint32_t a, b;
  bool operator==(const ImagePair& o) const { return a == o.a && b == o.b; }
  bool operator!=(const ImagePair& o) const { return !(*this == o); }
};

// All n (n - 1) / 2 pairs, ordered by (a, b).
std::vector<ImagePair> ExhaustivePairs(int n);

// COLMAP 3.8's SequentialFeatureMatcher, exactly (src/feature/matching.cc@3.8,
// RunSequentialMatching): for every image i and every o in [0, overlap), the pair (i, i + o) and,
// with quadratic overlap, (i, i + 2^o), while i + o < n. Self-pairs (o = 0) and duplicates are
// dropped as 3.8's matcher drops them. Note that this pairs i linearly with i + 1 .. i + overlap
// - 1 only (3.8's off-by-one; the quadratic term adds i + 1 back). Order: by i, then as generated.
std::vector<ImagePair> SequentialPairs(int n, int overlap, bool quadratic_overlap);

// COLMAP's match list (`matches_importer --match_type pairs`): one "name1 name2" per line, trimmed,
// empty and '#' lines skipped, columns after the second ignored. Names are looked up in `names`
// (the sorted image list, unique). Unknown names, lines with one name and self-pairs throw
// std::runtime_error naming the file and line; duplicates in either order are dropped. Order: as
// first listed.
std::vector<ImagePair> ReadPairList(const std::string& path, const std::vector<std::string>& names);

// Each image with its k most similar others by dot product of the rows of `descriptors` (n x d,
// rows L2-normalised, so the cosine similarity), ties to the lower index; the union of these
// lists, deduplicated, ordered by (a, b). k is clamped to n - 1; k < 1 throws.
std::vector<ImagePair> RetrievalPairs(const Eigen::MatrixXf& descriptors, int k);

// Sorts by (a, b): all pairs of image a come in one run, and once that run is over image a is
// needed again only as the second image of later pairs (which never happens, since a < b). So a
// feature cache that evicts the lowest index first (inference/feature_cache.h) and the
// keypoint merger (whose image a is final after its run: hloc's "images finish early") both stay
// bounded. Also deduplicates.
std::vector<ImagePair> OrderPairsForLocality(std::vector<ImagePair> pairs);

// For a feature cache of `capacity` images (least recently used evicted): pairs go in blocks,
// all pairs between a block of images [I] and a block [J] (capacity / 2 images each) before the
// next J, so each block's features are computed about n / block times instead of once per pair.
// With room for all images this is OrderPairsForLocality's (a, b) order.
std::vector<ImagePair> OrderPairsForCache(std::vector<ImagePair> pairs, int num_images,
                                          int capacity);

// The --pairs option: "exhaustive", "sequential" (overlap 10, quadratic, COLMAP's defaults),
// "sequential:K", "file:PATH", "retrieval" (k 20), "retrieval:K". Throws std::invalid_argument
// naming the option on anything else (unknown kind, K not a positive integer, empty path).
struct PairsSpec {
  enum class Kind { kExhaustive, kSequential, kFile, kRetrieval };
  Kind kind = Kind::kExhaustive;
  int overlap = 10;               // sequential
  bool quadratic_overlap = true;  // sequential
  std::string path;               // file
  int num_neighbors = 20;         // retrieval
};
PairsSpec ParsePairsSpec(const std::string& spec);

}  // namespace loflat
