// The photographs of a training data folder and their fixed train/validation split, shared by
// the homographic and the synthetic-scene datasets.
#pragma once

#include <string>
#include <vector>

namespace loflat {

enum class DataSplit { kTrain, kValidation };

// Files are assigned to a split by a hash of their path relative to the data folder (1 in 20
// goes to validation), so the split never changes as files are added.
bool IsValidationFile(const std::string& relative_path);

// Image files (by extension, any case) under `root`, recursively, of one split, sorted by path.
// Throws std::runtime_error if `root` is not a folder.
std::vector<std::string> SplitImageFiles(const std::string& root, DataSplit split);

// "training" or "validation", for messages.
const char* SplitName(DataSplit split);

}  // namespace loflat
