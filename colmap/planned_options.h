// The options of a sharded run that decide its matches, keypoints and geometries, recorded in the
// plan by their command-line names so that every shard and the merge use the plan's, and refuse
// a command line that asks for other ones.
#pragma once

#include <map>
#include <set>
#include <string>

#include "colmap/colmap_matching.h"
#include "colmap/loflat_source_options.h"

namespace loflat {

using OptionRecord = std::map<std::string, std::string>;

// weights, config, resize, threshold, bidirectional, no_refine, turn_search, max_upscale, cell,
// pairs, verify, max_error, min_num_inliers, min_inlier_share, batch_pairs, threads (LibTorch's
// sums depend on the thread count, so a shard matches with the plan's to give the unsharded run's
// matches bit for bit), overwrite: exact text (numbers round-trip).
OptionRecord RecordOptions(const LoflatSourceOptions& source, const ColmapMatchOptions& matching);

// Sets the recorded options in `source` and `matching`, leaving the rest (the feature cache, the
// image folder) as they are; throws std::runtime_error naming `plan_path` on a missing or bad
// entry.
void ApplyRecordedOptions(const OptionRecord& record, const std::string& plan_path,
                          LoflatSourceOptions* source, ColmapMatchOptions* matching);

// Throws std::invalid_argument naming the first option in `given` (command-line names) whose
// value in `asked` differs from the plan's `record`.
void CheckAgainstPlan(const OptionRecord& record, const OptionRecord& asked,
                      const std::set<std::string>& given, const std::string& plan_path);

}  // namespace loflat
