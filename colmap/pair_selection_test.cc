#include "colmap/pair_selection.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <stdexcept>
#include <utility>

namespace loflat {
namespace {

using PairSet = std::set<std::pair<uint32_t, uint32_t>>;

PairSet ToSet(const std::vector<ImagePair>& pairs) {
  PairSet s;
  for (const ImagePair& p : pairs) s.emplace(p.a, p.b);
  return s;
}

void ExpectCanonicalUnique(const std::vector<ImagePair>& pairs) {
  for (const ImagePair& p : pairs) EXPECT_LT(p.a, p.b);
  EXPECT_EQ(ToSet(pairs).size(), pairs.size());
}

TEST(PairSelection, Exhaustive) {
  EXPECT_TRUE(ExhaustivePairs(0).empty());
  EXPECT_TRUE(ExhaustivePairs(1).empty());
  const auto pairs = ExhaustivePairs(7);
  ASSERT_EQ(pairs.size(), 21u);
  ExpectCanonicalUnique(pairs);
  EXPECT_TRUE(
      std::is_sorted(pairs.begin(), pairs.end(), [](const ImagePair& x, const ImagePair& y) {
        return std::make_pair(x.a, x.b) < std::make_pair(y.a, y.b);
      }));
  EXPECT_THROW(ExhaustivePairs(-1), std::invalid_argument);
}

// Independent statement of COLMAP 3.8's rule: offsets {1 .. overlap - 1} plus, with quadratic
// overlap, {2^0 .. 2^(overlap - 1)}.
PairSet ExpectedSequential(int n, int overlap, bool quadratic) {
  std::set<long> offsets;
  for (int o = 1; o < overlap; ++o) offsets.insert(o);
  if (quadratic) {
    for (int o = 0; o < overlap && o < 40; ++o) offsets.insert(1L << o);
  }
  PairSet s;
  for (long i = 0; i < n; ++i) {
    for (const long d : offsets) {
      if (i + d < n) s.emplace(i, i + d);
    }
  }
  return s;
}

TEST(PairSelection, SequentialMatchesColmap38) {
  for (const int n : {0, 1, 2, 5, 40, 700}) {
    for (const int overlap : {1, 2, 3, 5, 10}) {
      for (const bool quadratic : {false, true}) {
        const auto pairs = SequentialPairs(n, overlap, quadratic);
        ExpectCanonicalUnique(pairs);
        EXPECT_EQ(ToSet(pairs), ExpectedSequential(n, overlap, quadratic))
            << "n " << n << " overlap " << overlap << " quadratic " << quadratic;
        EXPECT_TRUE(
            std::is_sorted(pairs.begin(), pairs.end(),
                           [](const ImagePair& x, const ImagePair& y) { return x.a < y.a; }));
      }
    }
  }
  // COLMAP's defaults (overlap 10, quadratic) on 700 images: image 0 pairs with 1..9 and
  // 16, 32, ..., 512 (1, 2, 4, 8 already there).
  std::vector<uint32_t> partners;
  for (const ImagePair& p : SequentialPairs(700, 10, true)) {
    if (p.a == 0) partners.push_back(p.b);
  }
  // In generation order (o = 0 gives only the quadratic 0 + 1; later duplicates dropped).
  EXPECT_EQ(partners,
            (std::vector<uint32_t>{1, 2, 4, 3, 8, 16, 5, 32, 6, 64, 7, 128, 256, 9, 512}));
  EXPECT_EQ(std::set<uint32_t>(partners.begin(), partners.end()),
            (std::set<uint32_t>{1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 32, 64, 128, 256, 512}));
  EXPECT_THROW(SequentialPairs(5, 0, true), std::invalid_argument);
}

class PairListTest : public ::testing::Test {
 protected:
  std::string Write(const std::string& text) {
    const std::string path =
        (std::filesystem::path(::testing::TempDir()) /
         ("pairs_" + std::to_string(counter_++) + "_" +
          ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".txt"))
            .string();
    std::ofstream(path) << text;
    return path;
  }
  const std::vector<std::string> names_ = {"a.jpg", "b.jpg", "sub/c.png", "d.JPG"};
  int counter_ = 0;
};

TEST_F(PairListTest, ParsesTrimsSkipsAndDeduplicates) {
  const std::string path = Write(
      "# comment\n"
      "a.jpg b.jpg\n"
      "\n"
      "   sub/c.png   a.jpg  \r\n"
      "b.jpg a.jpg\n"           // duplicate, reversed
      "d.JPG b.jpg extra 12\n"  // extra columns ignored, as COLMAP does
      "   # indented comment\n"
      "a.jpg b.jpg\n");
  const auto pairs = ReadPairList(path, names_);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(pairs[0], (ImagePair{0, 1}));
  EXPECT_EQ(pairs[1], (ImagePair{0, 2}));
  EXPECT_EQ(pairs[2], (ImagePair{1, 3}));
}

TEST_F(PairListTest, ErrorsNameFileAndLine) {
  auto message = [&](const std::string& text) -> std::string {
    const std::string path = Write(text);
    try {
      ReadPairList(path, names_);
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(path), std::string::npos) << what;
      return what;
    }
    ADD_FAILURE() << "no error for: " << text;
    return "";
  };
  EXPECT_NE(message("a.jpg b.jpg\n\nzz.jpg b.jpg\n").find(":3:"), std::string::npos);
  EXPECT_NE(message("a.jpg b.jpg\nb.jpg nope\n").find("nope"), std::string::npos);
  EXPECT_NE(message("# x\na.jpg\n").find(":2:"), std::string::npos);
  EXPECT_NE(message("b.jpg b.jpg\n").find("itself"), std::string::npos);
  EXPECT_THROW(ReadPairList(Write("") + ".missing", names_), std::runtime_error);
  EXPECT_TRUE(ReadPairList(Write("# only comments\n\n"), names_).empty());
  EXPECT_THROW(ReadPairList(Write(""), {"x", "x"}), std::invalid_argument);
}

TEST(PairSelection, RetrievalAgainstBruteForce) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  const int n = 30, d = 16, k = 4;
  Eigen::MatrixXf desc(n, d);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) desc(i, j) = g(rng);
    desc.row(i).normalize();
  }
  PairSet expected;
  for (int i = 0; i < n; ++i) {
    std::vector<std::pair<double, int>> scored;  // (-similarity, j) in double
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      double s = 0;
      for (int c = 0; c < d; ++c) s += double{desc(i, c)} * desc(j, c);
      scored.emplace_back(-s, j);
    }
    std::sort(scored.begin(), scored.end());
    for (int r = 0; r < k; ++r) {
      expected.emplace(std::min(i, scored[r].second), std::max(i, scored[r].second));
    }
  }
  const auto pairs = RetrievalPairs(desc, k);
  ExpectCanonicalUnique(pairs);
  EXPECT_EQ(ToSet(pairs), expected);
  EXPECT_GE(pairs.size(), static_cast<size_t>(n * k / 2));

  // Planted structure: two tight clusters, k = 2 pairs stay inside each cluster.
  Eigen::MatrixXf planted(6, 2);
  planted << 1, 0.01f, 1, 0.02f, 1, 0.03f, 0.01f, 1, 0.02f, 1, 0.03f, 1;
  planted.rowwise().normalize();
  EXPECT_EQ(ToSet(RetrievalPairs(planted, 2)),
            (PairSet{{0, 1}, {0, 2}, {1, 2}, {3, 4}, {3, 5}, {4, 5}}));
  // k beyond n - 1 gives all pairs.
  EXPECT_EQ(RetrievalPairs(planted, 50).size(), 15u);
  EXPECT_THROW(RetrievalPairs(planted, 0), std::invalid_argument);
  planted(0, 0) = std::nanf("");
  EXPECT_THROW(RetrievalPairs(planted, 2), std::invalid_argument);
}

TEST(PairSelection, OrderForLocality) {
  const std::vector<ImagePair> in = {{3, 1}, {0, 2}, {2, 3}, {1, 3}, {0, 1}, {2, 0}};
  const auto out = OrderPairsForLocality(in);
  EXPECT_EQ(out, (std::vector<ImagePair>{{0, 1}, {0, 2}, {1, 3}, {2, 3}}));
  // Each image's run as first image is contiguous, and it never appears after its run.
  const auto seq = OrderPairsForLocality(SequentialPairs(50, 6, true));
  for (size_t i = 1; i < seq.size(); ++i) EXPECT_LE(seq[i - 1].a, seq[i].a);
  for (size_t i = 0; i < seq.size(); ++i) {
    for (size_t j = i + 1; j < seq.size(); ++j) {
      if (seq[j].a != seq[i].a) {
        EXPECT_NE(seq[j].b, seq[i].a);
      }
    }
  }
  EXPECT_THROW(OrderPairsForLocality({{2, 2}}), std::invalid_argument);
}

TEST(PairSelection, ParsePairsSpec) {
  using Kind = PairsSpec::Kind;
  EXPECT_EQ(ParsePairsSpec("exhaustive").kind, Kind::kExhaustive);
  const PairsSpec seq = ParsePairsSpec("sequential");
  EXPECT_EQ(seq.kind, Kind::kSequential);
  EXPECT_EQ(seq.overlap, 10);
  EXPECT_TRUE(seq.quadratic_overlap);
  EXPECT_EQ(ParsePairsSpec("sequential:25").overlap, 25);
  const PairsSpec file = ParsePairsSpec("file:/tmp/my pairs:1.txt");
  EXPECT_EQ(file.kind, Kind::kFile);
  EXPECT_EQ(file.path, "/tmp/my pairs:1.txt");
  EXPECT_EQ(ParsePairsSpec("retrieval").num_neighbors, 20);
  EXPECT_EQ(ParsePairsSpec("retrieval:7").kind, Kind::kRetrieval);
  EXPECT_EQ(ParsePairsSpec("retrieval:7").num_neighbors, 7);
  for (const char* bad : {"", "sequential:0", "sequential:", "sequential:-3", "sequential:3x",
                          "sequential:+3", "retrieval:x", "retrieval:1e3", "retrieval:99999999999",
                          "file:", "file", "exhaustive:3", "Exhaustive", "vocab_tree", "seq"}) {
    EXPECT_THROW(ParsePairsSpec(bad), std::invalid_argument) << bad;
  }
}

}  // namespace
}  // namespace loflat

namespace loflat {
namespace {

// Feature computations of an LRU cache holding `capacity` images, visiting the pairs in order.
int CacheMisses(const std::vector<ImagePair>& pairs, int capacity) {
  std::vector<int> lru;  // most recent last
  int misses = 0;
  for (const ImagePair& p : pairs) {
    for (const int image : {static_cast<int>(p.a), static_cast<int>(p.b)}) {
      const auto it = std::find(lru.begin(), lru.end(), image);
      if (it != lru.end()) {
        lru.erase(it);
      } else {
        ++misses;
        if (static_cast<int>(lru.size()) == capacity) lru.erase(lru.begin());
      }
      lru.push_back(image);
    }
  }
  return misses;
}

TEST(OrderPairsForCacheTest, BlocksCutFeatureRecomputationUnderASmallCache) {
  const int n = 40, capacity = 10;
  std::vector<ImagePair> shuffled = ExhaustivePairs(n);
  std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(5));
  const std::vector<ImagePair> ordered = OrderPairsForCache(shuffled, n, capacity);
  // A permutation of the input.
  std::set<std::pair<int, int>> in, out;
  for (const ImagePair& p : shuffled) in.insert({static_cast<int>(p.a), static_cast<int>(p.b)});
  for (const ImagePair& p : ordered) out.insert({static_cast<int>(p.a), static_cast<int>(p.b)});
  EXPECT_EQ(ordered.size(), shuffled.size());
  EXPECT_EQ(in, out);
  const int locality = CacheMisses(OrderPairsForLocality(shuffled), capacity);
  const int blocks = CacheMisses(ordered, capacity);
  // In (a, b) order the run of each a cycles through more images b than the cache holds, so
  // nearly every b is recomputed; in blocks of 5 each block is loaded about n / 5 times
  // (measured here: 258 vs 774 computations).
  EXPECT_LT(blocks * 2, locality) << blocks << " vs " << locality;
  EXPECT_GE(blocks, n);  // every image at least once
}

TEST(OrderPairsForCacheTest, RoomForAllImagesKeepsTheLocalityOrder) {
  std::vector<ImagePair> shuffled = ExhaustivePairs(12);
  std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(6));
  const auto ordered = OrderPairsForCache(shuffled, 12, 12);
  const auto locality = OrderPairsForLocality(shuffled);
  ASSERT_EQ(ordered.size(), locality.size());
  for (size_t i = 0; i < ordered.size(); ++i) {
    EXPECT_EQ(ordered[i].a, locality[i].a);
    EXPECT_EQ(ordered[i].b, locality[i].b);
  }
  EXPECT_EQ(CacheMisses(ordered, 12), 12);
}

}  // namespace
}  // namespace loflat
