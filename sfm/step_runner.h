// Running one step of loflat_reconstruct (a colmap or matcher process) with timing, heartbeat
// progress lines and its output in a log shared by the steps.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

namespace loflat {

struct StageTime {
  std::string name;  // "feature_extractor", "matching", "mapper", ...
  double seconds = 0.0;
  int exit_code = 0;
};

// Runs one step: prints "[label] name ..." and, while it runs, a line with the elapsed time
// (and the last line of the log) at most every `heartbeat_s` seconds, then "[label] name done in
// 0:42" or "failed (exit N)". The program's output goes to `log_path`. Throws
// std::runtime_error if the program cannot be started.
StageTime RunStep(const std::string& label, const std::string& name,
                  const std::vector<std::string>& argv, const std::string& log_path,
                  std::ostream& progress, double heartbeat_s = 15.0);

}  // namespace loflat
