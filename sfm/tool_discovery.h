// Finding the programs loflat_reconstruct runs: the running executable, its sibling tools, and
// the release of the COLMAP it runs.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>

#include "colmap/database_schema_release.h"

namespace loflat {

// A sibling tool of the running executable: `<dir of self_exe>/<name>` (build/bin or an install
// prefix's bin/), then `name` itself if it is on PATH. Empty if none exists.
std::string FindSiblingTool(const std::string& name, const std::string& self_exe);

// The running executable (/proc/self/exe), or "" if it cannot be read.
std::string SelfExecutable();

// The release of the COLMAP executable `colmap`, from the first lines of `colmap help`, which
// picks the option names of every later call (OptionNamesFor). Says on `log` which release was
// found, or that none was and 3.8's option names are used (nullopt), or that it is newer than
// the newest tested (3.13's names are used).
std::optional<ColmapRelease> DetectColmapRelease(const std::string& colmap, std::ostream& log);

}  // namespace loflat
