#include "sfm/tool_discovery.h"

#include <filesystem>

#include "common/subprocess.h"

namespace loflat {

namespace fs = std::filesystem;

std::string SelfExecutable() {
  std::error_code error;
  const fs::path self = fs::read_symlink("/proc/self/exe", error);
  return error ? std::string() : self.string();
}

std::string FindSiblingTool(const std::string& name, const std::string& self_exe) {
  if (!self_exe.empty()) {
    const fs::path candidate = fs::path(self_exe).parent_path() / name;
    if (ProgramExists(candidate.string())) return candidate.lexically_normal().string();
  }
  return ProgramExists(name) ? name : std::string();
}

}  // namespace loflat
