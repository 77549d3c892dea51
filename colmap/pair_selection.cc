#include "colmap/pair_selection.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

namespace loflat {
namespace {

uint64_t Key(const ImagePair& p) {
  return (uint64_t{p.a} << 32) | p.b;
}

ImagePair Canonical(uint32_t i, uint32_t j) {
  return i < j ? ImagePair{i, j} : ImagePair{j, i};
}

void CheckCount(int n, const char* what) {
  if (n < 0) throw std::invalid_argument(std::string(what) + ": negative image count");
}

// Appends (i, j) unless it is a self-pair or already present.
void AddUnique(uint32_t i, uint32_t j, std::unordered_set<uint64_t>* seen,
               std::vector<ImagePair>* out) {
  if (i == j) return;
  const ImagePair p = Canonical(i, j);
  if (seen->insert(Key(p)).second) out->push_back(p);
}

std::string Trim(const std::string& s) {
  const char* ws = " \t\r\n\f\v";
  const size_t begin = s.find_first_not_of(ws);
  if (begin == std::string::npos) return "";
  return s.substr(begin, s.find_last_not_of(ws) - begin + 1);
}

// A positive integer made of digits only ("10", not "+10", "1e3" or "10x").
int ParsePositive(const std::string& text, const std::string& spec) {
  const bool digits =
      !text.empty() && text.size() <= 9 &&
      std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; });
  const int value = digits ? std::stoi(text) : 0;
  if (value < 1) {
    throw std::invalid_argument("--pairs " + spec + ": '" + text + "' is not a positive integer");
  }
  return value;
}

}  // namespace

std::vector<ImagePair> ExhaustivePairs(int n) {
  CheckCount(n, "ExhaustivePairs");
  std::vector<ImagePair> pairs;
  pairs.reserve(static_cast<size_t>(n) * (n > 0 ? n - 1 : 0) / 2);
  for (uint32_t a = 0; a < static_cast<uint32_t>(n); ++a) {
    for (uint32_t b = a + 1; b < static_cast<uint32_t>(n); ++b) pairs.push_back({a, b});
  }
  return pairs;
}

std::vector<ImagePair> SequentialPairs(int n, int overlap, bool quadratic_overlap) {
  CheckCount(n, "SequentialPairs");
  if (overlap < 1) throw std::invalid_argument("SequentialPairs: overlap must be >= 1");
  std::vector<ImagePair> pairs;
  std::unordered_set<uint64_t> seen;
  const uint64_t count = static_cast<uint64_t>(n);
  for (uint64_t i = 0; i < count; ++i) {
    for (int o = 0; o < overlap; ++o) {
      if (i + o >= count) break;
      AddUnique(static_cast<uint32_t>(i), static_cast<uint32_t>(i + o), &seen, &pairs);
      // The o < 63 guard only keeps the shift defined; 2^o >= n long before that.
      if (quadratic_overlap && o < 63 && i + (uint64_t{1} << o) < count) {
        AddUnique(static_cast<uint32_t>(i), static_cast<uint32_t>(i + (uint64_t{1} << o)), &seen,
                  &pairs);
      }
    }
  }
  return pairs;
}

std::vector<ImagePair> ReadPairList(const std::string& path,
                                    const std::vector<std::string>& names) {
  std::unordered_map<std::string, uint32_t> index;
  for (size_t i = 0; i < names.size(); ++i) {
    if (!index.emplace(names[i], static_cast<uint32_t>(i)).second) {
      throw std::invalid_argument("ReadPairList: image name '" + names[i] + "' is listed twice");
    }
  }
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the pair list");

  std::vector<ImagePair> pairs;
  std::unordered_set<uint64_t> seen;
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string name1, name2;
    fields >> name1 >> name2;
    const std::string where = path + ":" + std::to_string(line_no) + ": ";
    if (name2.empty())
      throw std::runtime_error(where + "expected 'name1 name2', got '" + line + "'");
    const auto i = index.find(name1), j = index.find(name2);
    if (i == index.end()) throw std::runtime_error(where + "unknown image '" + name1 + "'");
    if (j == index.end()) throw std::runtime_error(where + "unknown image '" + name2 + "'");
    if (i->second == j->second)
      throw std::runtime_error(where + "pair of '" + name1 + "' with itself");
    AddUnique(i->second, j->second, &seen, &pairs);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return pairs;
}

std::vector<ImagePair> RetrievalPairs(const Eigen::MatrixXf& descriptors, int k) {
  if (k < 1) throw std::invalid_argument("RetrievalPairs: k must be >= 1");
  if (!descriptors.allFinite()) {
    throw std::invalid_argument("RetrievalPairs: descriptors contain non-finite values");
  }
  const Eigen::Index n = descriptors.rows();
  const Eigen::MatrixXf similarity = descriptors * descriptors.transpose();
  const Eigen::Index kk = std::min<Eigen::Index>(k, std::max<Eigen::Index>(n - 1, 0));

  std::unordered_set<uint64_t> seen;
  std::vector<ImagePair> pairs;
  std::vector<uint32_t> others;
  for (Eigen::Index i = 0; i < n; ++i) {
    others.clear();
    for (Eigen::Index j = 0; j < n; ++j) {
      if (j != i) others.push_back(static_cast<uint32_t>(j));
    }
    std::partial_sort(others.begin(), others.begin() + kk, others.end(),
                      [&](uint32_t x, uint32_t y) {
                        const float sx = similarity(i, x), sy = similarity(i, y);
                        return sx > sy || (sx == sy && x < y);
                      });
    for (Eigen::Index r = 0; r < kk; ++r) {
      AddUnique(static_cast<uint32_t>(i), others[r], &seen, &pairs);
    }
  }
  return OrderPairsForLocality(std::move(pairs));
}

std::vector<ImagePair> OrderPairsForLocality(std::vector<ImagePair> pairs) {
  for (ImagePair& p : pairs) {
    if (p.a == p.b) throw std::invalid_argument("OrderPairsForLocality: self-pair");
    p = Canonical(p.a, p.b);
  }
  std::sort(pairs.begin(), pairs.end(),
            [](const ImagePair& x, const ImagePair& y) { return Key(x) < Key(y); });
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  return pairs;
}

PairsSpec ParsePairsSpec(const std::string& spec) {
  const size_t colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const bool has_arg = colon != std::string::npos;
  const std::string arg = has_arg ? spec.substr(colon + 1) : "";
  PairsSpec out;
  if (kind == "exhaustive" && !has_arg) {
    out.kind = PairsSpec::Kind::kExhaustive;
  } else if (kind == "sequential") {
    out.kind = PairsSpec::Kind::kSequential;
    if (has_arg) out.overlap = ParsePositive(arg, spec);
  } else if (kind == "retrieval") {
    out.kind = PairsSpec::Kind::kRetrieval;
    if (has_arg) out.num_neighbors = ParsePositive(arg, spec);
  } else if (kind == "file") {
    out.kind = PairsSpec::Kind::kFile;
    if (arg.empty()) throw std::invalid_argument("--pairs " + spec + ": file: needs a path");
    out.path = arg;
  } else {
    throw std::invalid_argument("--pairs '" + spec +
                                "': expected exhaustive, sequential[:K], file:PATH or "
                                "retrieval[:K]");
  }
  return out;
}

std::vector<ImagePair> OrderPairsForCache(std::vector<ImagePair> pairs, int num_images,
                                          int capacity) {
  pairs = OrderPairsForLocality(std::move(pairs));
  if (capacity >= num_images) return pairs;
  const int block = std::max(1, capacity / 2);
  std::stable_sort(pairs.begin(), pairs.end(), [block](const ImagePair& x, const ImagePair& y) {
    const int bx = static_cast<int>(x.a) / block, by = static_cast<int>(y.a) / block;
    const int cx = static_cast<int>(x.b) / block, cy = static_cast<int>(y.b) / block;
    return bx != by ? bx < by : cx < cy;
  });
  return pairs;
}

}  // namespace loflat
