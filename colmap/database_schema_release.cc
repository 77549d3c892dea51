#include "colmap/database_schema_release.h"

#include <ostream>
#include <regex>
#include <sstream>
#include <stdexcept>

#include "common/subprocess.h"

namespace loflat {

namespace {

// How many lines of `colmap help` may precede the one naming the release.
constexpr int kHelpLinesSearched = 3;

std::string SupportedReleases() {
  return kOldestSupportedRelease.ToString() + " to " + kNewestSupportedRelease.ToString();
}

}  // namespace

std::string ColmapRelease::ToString() const {
  std::string text = std::to_string(major) + "." + std::to_string(minor);
  if (patch >= 0) text += "." + std::to_string(patch);
  return text;
}

std::optional<ColmapRelease> ParseColmapRelease(const std::string& text) {
  static const std::regex kRelease(R"(v?(\d{1,3})\.(\d{1,3})(?:\.(\d{1,4}))?)");
  std::smatch match;
  if (!std::regex_match(text, match, kRelease)) return std::nullopt;
  ColmapRelease release;
  release.major = std::stoi(match[1]);
  release.minor = std::stoi(match[2]);
  release.patch = match[3].matched ? std::stoi(match[3]) : -1;
  return release;
}

std::optional<ColmapRelease> ReleaseFromHelp(const std::string& help_output) {
  static const std::regex kLine(R"(^\s*COLMAP (\d{1,3}\.\d{1,3}(?:\.\d{1,4})?)(?:[.\-][^\s]*)?\s)");
  std::istringstream lines(help_output);
  std::string line;
  for (int i = 0; i < kHelpLinesSearched && std::getline(lines, line); ++i) {
    std::smatch match;
    const std::string padded = line + " ";
    if (std::regex_search(padded, match, kLine)) return ParseColmapRelease(match[1]);
  }
  return std::nullopt;
}

bool IsSupportedRelease(const ColmapRelease& release) {
  return release.MinorKey() >= kOldestSupportedRelease.MinorKey() &&
         release.MinorKey() <= kNewestSupportedRelease.MinorKey();
}

DatabaseSchema SchemaOfRelease(const ColmapRelease& release) {
  if (!IsSupportedRelease(release)) {
    throw std::invalid_argument("COLMAP " + release.ToString() +
                                " is not a supported release (supported: " + SupportedReleases() +
                                ")");
  }
  if (release.minor >= 12) return DatabaseSchema::kColmap312;
  if (release.minor == 11) return DatabaseSchema::kColmap311;
  if (release.minor == 10) return DatabaseSchema::kColmap310;
  return DatabaseSchema::kColmap38;  // 3.8 and 3.9
}

int UserVersionOfRelease(const ColmapRelease& release) {
  SchemaOfRelease(release);  // checks that it is supported
  return release.minor == 8 ? 3800 : 3900;
}

std::optional<ColmapRelease> QueryColmapRelease(const std::string& binary, std::string* why) {
  if (!ProgramExists(binary)) {
    *why = "'" + binary + "' was not found";
    return std::nullopt;
  }
  ProcessResult result;
  try {
    result = RunProcess({binary, "help"});
  } catch (const std::exception& e) {
    *why = "'" + binary + " help' could not be run: " + e.what();
    return std::nullopt;
  }
  const std::optional<ColmapRelease> release = ReleaseFromHelp(result.output);
  if (!release) {
    *why = "'" + binary + " help' did not print 'COLMAP <version>' in its first lines";
  }
  return release;
}

ColmapRelease ReleaseForNewDatabase(const std::string& requested, const std::string& colmap_binary,
                                    const std::string& tool, std::ostream& log) {
  if (!requested.empty()) {
    const std::optional<ColmapRelease> release = ParseColmapRelease(requested);
    if (!release || !IsSupportedRelease(*release)) {
      throw std::invalid_argument("--colmap_version '" + requested +
                                  "' is not a supported COLMAP release (give one of " +
                                  SupportedReleases() + ", e.g. 3.8, 3.9, 3.12)");
    }
    log << tool << "new database with the schema of COLMAP " << release->ToString() << " ("
        << SchemaName(SchemaOfRelease(*release)) << ", --colmap_version)\n";
    return *release;
  }
  std::string why;
  const std::optional<ColmapRelease> installed = QueryColmapRelease(colmap_binary, &why);
  if (!installed) {
    log << tool << "new database with the schema of COLMAP " << kOldestSupportedRelease.ToString()
        << ": the installed COLMAP's version is unknown (" << why
        << "); pass --colmap_version to choose\n";
    return kOldestSupportedRelease;
  }
  if (installed->MinorKey() > kNewestSupportedRelease.MinorKey()) {
    log << tool << "new database with the schema of COLMAP " << kNewestSupportedRelease.ToString()
        << ", the newest supported: the installed COLMAP is " << installed->ToString() << "\n";
    return kNewestSupportedRelease;
  }
  if (!IsSupportedRelease(*installed)) {
    log << tool << "new database with the schema of COLMAP " << kOldestSupportedRelease.ToString()
        << ", the oldest supported: the installed COLMAP is " << installed->ToString() << "\n";
    return kOldestSupportedRelease;
  }
  log << tool << "new database with the schema of COLMAP " << installed->ToString()
      << " (the installed '" << colmap_binary << "'; --colmap_version chooses another)\n";
  return *installed;
}

}  // namespace loflat
