#include "colmap/planned_options.h"

#include <cstdio>
#include <stdexcept>

namespace loflat {

namespace {

std::string Exact(double v) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.17g", v);
  return text;
}

std::string Flag(bool v) {
  return v ? "1" : "0";
}

class RecordReader {
 public:
  RecordReader(const OptionRecord& record, const std::string& path)
      : record_(record), path_(path) {}

  const std::string& Text(const std::string& key) const {
    const auto found = record_.find(key);
    if (found == record_.end()) Fail(key, "is missing");
    return found->second;
  }
  double Number(const std::string& key) const {
    const std::string& text = Text(key);
    try {
      size_t used = 0;
      const double v = std::stod(text, &used);
      if (used == text.size()) return v;
    } catch (const std::exception&) {
    }
    Fail(key, "'" + text + "' is not a number");
  }
  int Integer(const std::string& key) const {
    const double v = Number(key);
    if (v != static_cast<int>(v)) Fail(key, "is not an integer");
    return static_cast<int>(v);
  }
  bool Flag(const std::string& key) const {
    const std::string& text = Text(key);
    if (text != "0" && text != "1") Fail(key, "'" + text + "' is not 0 or 1");
    return text == "1";
  }

 private:
  [[noreturn]] void Fail(const std::string& key, const std::string& why) const {
    throw std::runtime_error("shard plan '" + path_ + "': option " + key + " " + why);
  }
  const OptionRecord& record_;
  const std::string& path_;
};

}  // namespace

OptionRecord RecordOptions(const LoflatSourceOptions& source, const ColmapMatchOptions& matching) {
  OptionRecord r;
  r["weights"] = source.weights;
  r["config"] = source.config;
  r["resize"] = std::to_string(source.resize_longer_side);
  r["threshold"] = Exact(source.threshold);
  r["bidirectional"] = Flag(source.bidirectional);
  r["anchor_stride"] = std::to_string(source.anchor_stride);
  r["no_refine"] = Flag(!source.refine_matches);
  r["turn_search"] = Flag(source.turn_search);
  r["max_upscale"] = Exact(source.max_upscale);
  r["cell"] = Exact(matching.cell_px);
  r["pairs"] = matching.pairs;
  r["verify"] = matching.verify == VerifyMode::kColmap ? "colmap" : "builtin";
  r["max_error"] = Exact(matching.verification.max_error_px);
  r["min_num_inliers"] = std::to_string(matching.verification.min_num_inliers);
  r["min_inlier_share"] = Exact(matching.verification.min_inlier_share);
  r["batch_pairs"] = std::to_string(matching.batch_pairs);
  r["threads"] = std::to_string(matching.threads);
  r["overwrite"] = Flag(matching.overwrite);
  return r;
}

void ApplyRecordedOptions(const OptionRecord& record, const std::string& plan_path,
                          LoflatSourceOptions* source, ColmapMatchOptions* matching) {
  const RecordReader r(record, plan_path);
  source->weights = r.Text("weights");
  source->config = r.Text("config");
  source->resize_longer_side = r.Integer("resize");
  source->threshold = r.Number("threshold");
  source->bidirectional = r.Flag("bidirectional");
  source->anchor_stride = r.Integer("anchor_stride");
  source->refine_matches = !r.Flag("no_refine");
  source->turn_search = r.Flag("turn_search");
  source->max_upscale = r.Number("max_upscale");
  matching->cell_px = r.Number("cell");
  matching->pairs = r.Text("pairs");
  try {
    matching->verify = ParseVerifyMode(r.Text("verify"));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("shard plan '" + plan_path + "': " + e.what());
  }
  matching->verification.max_error_px = r.Number("max_error");
  matching->verification.min_num_inliers = r.Integer("min_num_inliers");
  matching->verification.min_inlier_share = r.Number("min_inlier_share");
  matching->batch_pairs = r.Integer("batch_pairs");
  matching->threads = r.Integer("threads");
  matching->overwrite = r.Flag("overwrite");
}

void CheckAgainstPlan(const OptionRecord& record, const OptionRecord& asked,
                      const std::set<std::string>& given, const std::string& plan_path) {
  for (const auto& [key, value] : record) {
    if (given.count(key) == 0) continue;
    const auto found = asked.find(key);
    if (found == asked.end() || found->second == value) continue;
    throw std::invalid_argument("--" + key + " " + found->second + " differs from the plan's " +
                                (value.empty() ? "(none)" : value) + " ('" + plan_path +
                                "'); leave it out (shards and the merge use the plan's options) "
                                "or make a new plan");
  }
}

}  // namespace loflat
