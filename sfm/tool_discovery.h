// Finding the programs loflat_reconstruct runs: the running executable and its sibling tools.
#pragma once

#include <string>

namespace loflat {

// A sibling tool of the running executable: `<dir of self_exe>/<name>` (build/bin or an install
// prefix's bin/), then `name` itself if it is on PATH. Empty if none exists.
std::string FindSiblingTool(const std::string& name, const std::string& self_exe);

// The running executable (/proc/self/exe), or "" if it cannot be read.
std::string SelfExecutable();

}  // namespace loflat
