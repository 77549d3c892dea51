#include "colmap/match_plan.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <set>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "colmap/atomic_file.h"
#include "colmap/content_digest.h"

namespace loflat {

namespace {

constexpr char kMagic[] = "loflat_match_plan 1";

void CheckOneLine(const std::string& text, const std::string& what) {
  if (text.find_first_of("\n\r") != std::string::npos) {
    throw std::invalid_argument("the plan cannot record " + what + " '" + text +
                                "': it spans lines");
  }
}

// The plan's lines, one at a time, with errors naming the source and line.
class PlanReader {
 public:
  PlanReader(const std::string& text, std::string source) : in_(text), source_(std::move(source)) {}

  // The next line, which must start with `keyword` and a space (or be just `keyword`); returns
  // the rest of the line after that space.
  std::string Expect(const std::string& keyword) {
    if (!std::getline(in_, line_)) Fail("ends early; expected '" + keyword + "'");
    ++line_no_;
    if (line_ == keyword) return "";
    if (line_.compare(0, keyword.size() + 1, keyword + " ") != 0) {
      Fail("expected '" + keyword + "', got '" + line_.substr(0, 60) + "'");
    }
    return line_.substr(keyword.size() + 1);
  }

  // Whether the next line starts with `keyword` (without consuming it).
  bool Next(const std::string& keyword) {
    const std::streampos at = in_.tellg();
    std::string next;
    const bool found = static_cast<bool>(std::getline(in_, next)) &&
                       next.compare(0, keyword.size() + 1, keyword + " ") == 0;
    in_.clear();
    in_.seekg(at);
    return found;
  }

  template <typename T>
  T Number(const std::string& text, const std::string& what) {
    std::istringstream fields(text);
    T value{};
    std::string rest;
    if (!(fields >> value) || (fields >> rest)) Fail(what + " '" + text + "' is not a number");
    return value;
  }

  [[noreturn]] void Fail(const std::string& why) const {
    throw std::runtime_error("shard plan '" + source_ + "' line " + std::to_string(line_no_) +
                             ": " + why);
  }

  // Bytes read so far (the digest covers everything before the 'end' line).
  size_t Offset() { return static_cast<size_t>(in_.tellg()); }

 private:
  std::istringstream in_;
  std::string source_, line_;
  int line_no_ = 0;
};

void ReadImages(PlanReader& reader, MatchPlan& plan) {
  const auto count = reader.Number<size_t>(reader.Expect("images"), "image count");
  plan.images.reserve(count);
  for (size_t i = 0; i < count; ++i) {
    std::istringstream fields(reader.Expect("image"));
    PlannedImage image;
    if (!(fields >> image.image_id >> image.camera_id >> image.width >> image.height) ||
        fields.get() != ' ') {
      reader.Fail("expected 'image ID CAMERA WIDTH HEIGHT NAME'");
    }
    std::getline(fields, image.name);
    if (image.name.empty()) reader.Fail("image without a name");
    plan.images.push_back(std::move(image));
  }
}

void ReadPairs(PlanReader& reader, MatchPlan& plan) {
  const auto count = reader.Number<size_t>(reader.Expect("pairs"), "pair count");
  plan.pairs.reserve(count);
  plan.shard_of_pair.reserve(count);
  for (size_t i = 0; i < count; ++i) {
    std::istringstream fields(reader.Expect("pair"));
    ImagePair pair{};
    int shard = 0;
    std::string rest;
    if (!(fields >> pair.a >> pair.b >> shard) || (fields >> rest)) {
      reader.Fail("expected 'pair A B SHARD'");
    }
    if (pair.a >= pair.b || pair.b >= plan.images.size()) {
      reader.Fail("pair (" + std::to_string(pair.a) + ", " + std::to_string(pair.b) +
                  ") is not a pair of the plan's " + std::to_string(plan.images.size()) +
                  " images");
    }
    if (shard < MatchPlan::kDone || shard >= plan.num_shards) {
      reader.Fail("shard " + std::to_string(shard) + " is not one of the plan's " +
                  std::to_string(plan.num_shards));
    }
    plan.pairs.push_back(pair);
    plan.shard_of_pair.push_back(shard);
  }
}

}  // namespace

namespace {

// Cuts `order` (a permutation of the pairs) into num_shards runs of equal size (within one).
std::vector<int> CutIntoShards(const std::vector<size_t>& order, int num_shards) {
  std::vector<int> shard_of(order.size());
  for (size_t rank = 0; rank < order.size(); ++rank) {
    shard_of[order[rank]] = static_cast<int>(rank * num_shards / order.size());
  }
  return shard_of;
}

// The images the shards need, summed over the shards.
size_t ImagesNeeded(const std::vector<ImagePair>& pairs, const std::vector<int>& shard_of,
                    int num_shards) {
  std::vector<std::set<uint32_t>> images(num_shards);
  for (size_t i = 0; i < pairs.size(); ++i) {
    images[shard_of[i]].insert(pairs[i].a);
    images[shard_of[i]].insert(pairs[i].b);
  }
  size_t total = 0;
  for (const auto& set : images) total += set.size();
  return total;
}

}  // namespace

std::vector<int> AssignShards(const std::vector<ImagePair>& pairs, int num_images, int num_shards) {
  if (num_shards < 1) throw std::invalid_argument("the number of shards must be at least 1");
  for (const ImagePair& p : pairs) {
    if (p.a >= p.b || p.b >= static_cast<uint32_t>(std::max(num_images, 0))) {
      throw std::invalid_argument("AssignShards: pair (" + std::to_string(p.a) + ", " +
                                  std::to_string(p.b) + ") is not a pair of " +
                                  std::to_string(num_images) + " images");
    }
  }
  std::vector<size_t> given(pairs.size());
  std::iota(given.begin(), given.end(), 0);
  // Rows of about num_images / sqrt(2 num_shards) first images, by second image within a row
  // (ascending and descending in turn, so consecutive shards share images): a shard is then a
  // band of first images times a range of second ones, close to the square that needs fewest.
  const uint32_t row_images =
      static_cast<uint32_t>(std::max(1L, std::lround(num_images / std::sqrt(2.0 * num_shards))));
  std::vector<size_t> tiled = given;
  std::stable_sort(tiled.begin(), tiled.end(), [&](size_t x, size_t y) {
    auto key = [&](const ImagePair& p) {
      const uint32_t row = p.a / row_images;
      return std::make_tuple(row, row % 2 == 0 ? p.b : ~p.b, p.a);
    };
    return key(pairs[x]) < key(pairs[y]);
  });
  // The given order wins where it is already local (sequential pairs); the rows elsewhere.
  std::vector<int> in_given_order = CutIntoShards(given, num_shards);
  std::vector<int> in_rows = CutIntoShards(tiled, num_shards);
  return ImagesNeeded(pairs, in_rows, num_shards) < ImagesNeeded(pairs, in_given_order, num_shards)
             ? in_rows
             : in_given_order;
}

std::vector<ImagePair> PairsOfShard(const MatchPlan& plan, int shard) {
  std::vector<ImagePair> pairs;
  for (size_t i = 0; i < plan.pairs.size(); ++i) {
    if (plan.shard_of_pair[i] == shard) pairs.push_back(plan.pairs[i]);
  }
  return pairs;
}

std::vector<uint32_t> ImagesOfShard(const MatchPlan& plan, int shard) {
  std::set<uint32_t> images;
  for (const ImagePair& p : PairsOfShard(plan, shard)) {
    images.insert(p.a);
    images.insert(p.b);
  }
  return {images.begin(), images.end()};
}

std::string PlanPath(const std::string& shard_dir) {
  return (std::filesystem::path(shard_dir) / "plan.txt").string();
}

std::string SerializePlan(const MatchPlan& plan) {
  if (plan.pairs.size() != plan.shard_of_pair.size()) {
    throw std::logic_error("SerializePlan: one shard per pair is needed");
  }
  for (const std::string* text :
       {&plan.database_path, &plan.image_path, &plan.fingerprint, &plan.weights_digest}) {
    CheckOneLine(*text, "the text");
  }
  std::ostringstream out;
  out << kMagic << "\n";
  out << "database " << plan.database_path << "\n";
  out << "image_path " << plan.image_path << "\n";
  out << "fingerprint " << plan.fingerprint << "\n";
  out << "weights_digest " << plan.weights_digest << "\n";
  out << "shards " << plan.num_shards << "\n";
  for (const auto& [key, value] : plan.options) {
    CheckOneLine(key + value, "the option");
    if (key.empty() || key.find(' ') != std::string::npos) {
      throw std::invalid_argument("the plan cannot record an option named '" + key + "'");
    }
    out << "option " << key << " " << value << "\n";
  }
  for (size_t k = 0; k < plan.shard_memory_bytes.size(); ++k) {
    out << "shard_memory " << k << " " << plan.shard_memory_bytes[k] << "\n";
  }
  out << "images " << plan.images.size() << "\n";
  for (const PlannedImage& image : plan.images) {
    CheckOneLine(image.name, "the image name");
    out << "image " << image.image_id << " " << image.camera_id << " " << image.width << " "
        << image.height << " " << image.name << "\n";
  }
  out << "pairs " << plan.pairs.size() << "\n";
  for (size_t i = 0; i < plan.pairs.size(); ++i) {
    out << "pair " << plan.pairs[i].a << " " << plan.pairs[i].b << " " << plan.shard_of_pair[i]
        << "\n";
  }
  std::string text = out.str();
  ContentDigest digest;
  digest.Add(text);
  return text + "end " + digest.Hex() + "\n";
}

MatchPlan ParsePlan(const std::string& text, const std::string& source) {
  PlanReader reader(text, source);
  if (reader.Expect(kMagic) != "") reader.Fail("not a loflat_match_plan version 1");
  MatchPlan plan;
  plan.database_path = reader.Expect("database");
  plan.image_path = reader.Expect("image_path");
  plan.fingerprint = reader.Expect("fingerprint");
  plan.weights_digest = reader.Expect("weights_digest");
  plan.num_shards = reader.Number<int>(reader.Expect("shards"), "shard count");
  if (plan.num_shards < 1) reader.Fail("the shard count must be at least 1");
  while (reader.Next("option")) {
    const std::string entry = reader.Expect("option");
    const size_t space = entry.find(' ');
    if (space == std::string::npos || space == 0) reader.Fail("expected 'option KEY VALUE'");
    plan.options[entry.substr(0, space)] = entry.substr(space + 1);
  }
  while (reader.Next("shard_memory")) {
    std::istringstream fields(reader.Expect("shard_memory"));
    size_t shard = 0;
    int64_t bytes = 0;
    if (!(fields >> shard >> bytes) || shard != plan.shard_memory_bytes.size()) {
      reader.Fail("expected 'shard_memory " + std::to_string(plan.shard_memory_bytes.size()) +
                  " BYTES'");
    }
    plan.shard_memory_bytes.push_back(bytes);
  }
  ReadImages(reader, plan);
  ReadPairs(reader, plan);
  const size_t covered = reader.Offset();
  const std::string end = reader.Expect("end");
  ContentDigest digest;
  digest.Add(text.data(), covered);
  if (end != digest.Hex()) reader.Fail("damaged: its digest does not match its text");
  return plan;
}

uint64_t PlanId(const MatchPlan& plan) {
  const std::string text = SerializePlan(plan);
  const size_t end = text.rfind("end ");
  return ParseDigestHex(text.substr(end + 4, 16));
}

void WritePlan(const MatchPlan& plan, const std::string& shard_dir) {
  const std::string text = SerializePlan(plan);
  std::filesystem::create_directories(shard_dir);
  const std::string path = PlanPath(shard_dir);
  if (std::filesystem::exists(path)) {
    std::ifstream in(path, std::ios::binary);
    const std::string existing((std::istreambuf_iterator<char>(in)),
                               std::istreambuf_iterator<char>());
    if (existing == text) return;
    throw std::runtime_error("shard folder '" + shard_dir +
                             "' holds the plan of another run (other images, pairs or options); "
                             "use an empty folder, or remove it. Nothing was changed there");
  }
  AtomicFileWriter writer(path);
  writer.Write(text);
  writer.Commit();
}

MatchPlan ReadPlan(const std::string& shard_dir) {
  const std::string path = PlanPath(shard_dir);
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw std::runtime_error("shard folder '" + shard_dir +
                             "' has no plan (plan.txt); make one with --plan DIR --shards N");
  }
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return ParsePlan(text, path);
}

}  // namespace loflat
