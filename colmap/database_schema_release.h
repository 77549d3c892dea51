// COLMAP release numbers: read from `colmap help` (whose first line is "COLMAP 3.13.0 --
// Structure-from-Motion ..." in every release) or from an option, and the database schema each
// release from 3.8 to 3.13 writes.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>

#include "colmap/database_schema.h"

namespace loflat {

struct ColmapRelease {
  int major = 3;
  int minor = 8;
  int patch = -1;  // -1: not given ("3.8")

  std::string ToString() const;  // "3.8", "3.13.0"
  // Orders by major, then minor (patch releases share their schema and options).
  int MinorKey() const { return major * 1000 + minor; }
};

// The oldest and newest releases whose databases this tool reads and writes.
constexpr ColmapRelease kOldestSupportedRelease{3, 8, -1};
constexpr ColmapRelease kNewestSupportedRelease{3, 13, -1};

// "3.13", "3.13.0", "v3.12.6" -> the release; nullopt for anything else.
std::optional<ColmapRelease> ParseColmapRelease(const std::string& text);

// The release named by "COLMAP X.Y[.Z]" in the first lines of `colmap help`'s output (a
// development build's "3.14.0.dev0" reads as 3.14.0); nullopt if there is none.
std::optional<ColmapRelease> ReleaseFromHelp(const std::string& help_output);

bool IsSupportedRelease(const ColmapRelease& release);

// The schema that a release writes. Throws std::invalid_argument naming the supported releases
// for one outside 3.8-3.13.
DatabaseSchema SchemaOfRelease(const ColmapRelease& release);

// The PRAGMA user_version a release writes into a database it creates: 3800 by 3.8, 3900 by 3.9
// to 3.13.
int UserVersionOfRelease(const ColmapRelease& release);

// Runs `binary help` and reads its release; nullopt, with the reason in `*why`, if the program
// is missing, fails or prints no release.
std::optional<ColmapRelease> QueryColmapRelease(const std::string& binary, std::string* why);

// The release whose schema a new database gets: `requested` (an option's "3.8", "3.12", ...) if
// not empty, else the release of the installed `colmap_binary`, else 3.8. A newer installed COLMAP
// gets the newest supported schema. Says on `log` which release was chosen and why, prefixed by
// `tool`. Throws std::invalid_argument for a `requested` text that is no supported release.
ColmapRelease ReleaseForNewDatabase(const std::string& requested, const std::string& colmap_binary,
                                    const std::string& tool, std::ostream& log);

}  // namespace loflat
