// What loflat_reconstruct reads back from a COLMAP database after matching, read-only: COLMAP
// owns the file, so nothing here may switch its journal or schema.
#pragma once

#include <string>

namespace loflat {

// Images in a COLMAP database (its `images` table); 0 if the file does not exist. Opens it
// read-only; throws std::runtime_error if it is not a database with an images table.
int CountDatabaseImages(const std::string& database_path);

// Image pairs with a verified two-view geometry (rows > 0); 0 if there is no such table.
int CountVerifiedPairs(const std::string& database_path);

}  // namespace loflat
