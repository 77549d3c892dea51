#include "sfm/tool_discovery.h"

#include <filesystem>
#include <ostream>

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

std::optional<ColmapRelease> DetectColmapRelease(const std::string& colmap, std::ostream& log) {
  std::string why;
  const std::optional<ColmapRelease> release = QueryColmapRelease(colmap, &why);
  if (!release) {
    log << "loflat_reconstruct: COLMAP's version is unknown (" << why
        << "); using the option names of COLMAP " << kOldestSupportedRelease.ToString() << "\n";
  } else if (release->MinorKey() > kNewestSupportedRelease.MinorKey()) {
    log << "loflat_reconstruct: COLMAP " << release->ToString() << " is newer than "
        << kNewestSupportedRelease.ToString() << ", the newest tested; using its option names\n";
  } else {
    log << "loflat_reconstruct: COLMAP " << release->ToString() << " ('" << colmap << "')\n";
  }
  return release;
}

}  // namespace loflat
