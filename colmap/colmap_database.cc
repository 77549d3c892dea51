#include "colmap/colmap_database.h"

#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "colmap/camera_models.h"
#include "colmap/database_schema_frames.h"
#include "colmap/sqlite_statement.h"

// COLMAP's blobs are little-endian; the code below copies them as they are in memory.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "COLMAP database blobs are little-endian: add byte swapping for this host");

namespace loflat {

namespace {

namespace fs = std::filesystem;

std::string Quoted(const std::string& path) {
  return "database '" + path + "'";
}

// Converts SqliteError into DatabaseError with the database path and what was being done.
template <typename Fn>
auto Guarded(const std::string& path, const std::string& what, Fn&& fn) -> decltype(fn()) {
  try {
    return fn();
  } catch (const SqliteError& e) {
    if (e.IsBusy()) {
      throw DatabaseError(Quoted(path) + " is locked by another process (" + what + ": " +
                          e.what() + ")");
    }
    throw DatabaseError(Quoted(path) + ": " + what + ": " + e.what());
  }
}

bool HasSqliteHeader(const std::string& path) {
  static const char kMagic[16] = "SQLite format 3";  // 15 characters and the NUL
  std::ifstream file(path, std::ios::binary);
  char header[16] = {};
  file.read(header, sizeof(header));
  return file.gcount() == sizeof(header) && std::memcmp(header, kMagic, sizeof(header)) == 0;
}

int64_t PragmaInt(sqlite3* db, const std::string& pragma) {
  SqliteStatement stmt(db, "PRAGMA " + pragma);
  return stmt.Step() ? stmt.ColumnInt64(0) : 0;
}

// What a database of schema `schema` gets when it is created: the release's tables and its
// user_version.
void CreateSchema(sqlite3* db, DatabaseSchema schema, int user_version) {
  SqliteExec(db, "BEGIN IMMEDIATE");
  try {
    for (const std::string& sql : CreateSchemaSql(schema)) SqliteExec(db, sql);
    SqliteExec(db, "PRAGMA user_version = " + std::to_string(user_version));
    SqliteExec(db, "COMMIT");
  } catch (...) {
    sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

// Every release adds the two_view_geometries columns of COLMAP 3.5 to older databases and raises
// user_version to its own on opening; this is done before the first write, not on opening, so
// that a refused run leaves the file as it was.
void UpgradeSchema(sqlite3* db, const DetectedSchema& schema) {
  const int user_version = schema.schema == DatabaseSchema::kColmap38 ? 3800 : 3900;
  SqliteExec(db, "SAVEPOINT loflat_upgrade");
  try {
    for (const std::string& column : schema.missing_two_view_columns) {
      SqliteExec(db, "ALTER TABLE two_view_geometries ADD COLUMN " + column + " BLOB");
    }
    if (PragmaInt(db, "user_version") < user_version) {
      SqliteExec(db, "PRAGMA user_version = " + std::to_string(user_version));
    }
    SqliteExec(db, "RELEASE loflat_upgrade");
  } catch (...) {
    sqlite3_exec(db, "ROLLBACK TO loflat_upgrade; RELEASE loflat_upgrade", nullptr, nullptr,
                 nullptr);
    throw;
  }
}

// Makes several statements of one database call atomic, inside or outside a transaction.
class Savepoint {
 public:
  explicit Savepoint(sqlite3* db) : db_(db) { SqliteExec(db_, "SAVEPOINT loflat_write"); }
  Savepoint(const Savepoint&) = delete;
  Savepoint& operator=(const Savepoint&) = delete;
  ~Savepoint() {
    if (!released_) {
      sqlite3_exec(db_, "ROLLBACK TO loflat_write; RELEASE loflat_write", nullptr, nullptr,
                   nullptr);
    }
  }
  void Release() {
    SqliteExec(db_, "RELEASE loflat_write");
    released_ = true;
  }

 private:
  sqlite3* db_;
  bool released_ = false;
};

using Mat3 = std::array<double, 9>;

Mat3 Transpose(const Mat3& m) {
  return {m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]};
}

// The inverse of a homography; an all-zero (not estimated) or singular matrix stays zero.
Mat3 InverseOrZero(const Mat3& m) {
  const Mat3 adj = {
      m[4] * m[8] - m[5] * m[7], m[2] * m[7] - m[1] * m[8], m[1] * m[5] - m[2] * m[4],
      m[5] * m[6] - m[3] * m[8], m[0] * m[8] - m[2] * m[6], m[2] * m[3] - m[0] * m[5],
      m[3] * m[7] - m[4] * m[6], m[1] * m[6] - m[0] * m[7], m[0] * m[4] - m[1] * m[3]};
  const double det = m[0] * adj[0] + m[1] * adj[3] + m[2] * adj[6];
  Mat3 inv{};
  if (det == 0.0 || !std::isfinite(det)) return inv;
  for (int i = 0; i < 9; ++i) inv[i] = adj[i] / det;
  return inv;
}

// x_b = R x_a + t  ->  x_a = R^T x_b - R^T t, with R from the normalised quaternion (w, x, y, z).
void InvertPose(std::array<double, 4>& q, std::array<double, 3>& t) {
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (norm == 0.0 || !std::isfinite(norm)) {
    q = {1, 0, 0, 0};
  } else {
    for (double& v : q) v /= norm;
  }
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const Mat3 r = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                  2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
  const std::array<double, 3> t_inv = {-(r[0] * t[0] + r[3] * t[1] + r[6] * t[2]),
                                       -(r[1] * t[0] + r[4] * t[1] + r[7] * t[2]),
                                       -(r[2] * t[0] + r[5] * t[1] + r[8] * t[2])};
  q = {w, -x, -y, -z};
  t = t_inv;
}

TwoViewGeometryRow Inverted(const TwoViewGeometryRow& g) {
  TwoViewGeometryRow out = g;
  for (auto& m : out.inliers) std::swap(m[0], m[1]);
  out.F = Transpose(g.F);
  out.E = Transpose(g.E);
  out.H = InverseOrZero(g.H);
  InvertPose(out.qvec, out.tvec);
  return out;
}

struct StoredPair {
  uint64_t pair_id;
  bool swapped;  // a > b: the stored column 0 is b
};

template <size_t N>
bool ReadFixedBlob(const SqliteStatement& stmt, int column, std::array<double, N>* out) {
  const int num_bytes = stmt.ColumnBytes(column);
  if (num_bytes == 0) return true;  // NULL or empty: keep the default
  if (num_bytes != static_cast<int>(N * sizeof(double))) return false;
  std::memcpy(out->data(), sqlite3_column_blob(stmt.get(), column), N * sizeof(double));
  return true;
}

// Reads a uint32 N x 2 blob (rows, cols, data at columns first..first+2).
bool ReadIndexPairsBlob(const SqliteStatement& stmt, int first, IndexPairs* out) {
  const int64_t rows = stmt.ColumnInt64(first);
  const int64_t cols = stmt.ColumnInt64(first + 1);
  const int num_bytes = stmt.ColumnBytes(first + 2);
  out->clear();
  if (rows == 0 && num_bytes == 0) return true;
  if (cols != 2 || rows < 0 || num_bytes != rows * 2 * static_cast<int64_t>(sizeof(uint32_t))) {
    return false;
  }
  out->resize(rows);
  std::memcpy(out->data(), sqlite3_column_blob(stmt.get(), first + 2), num_bytes);
  return true;
}

void BindIndexPairs(SqliteStatement& stmt, int first, const IndexPairs& pairs, bool swap) {
  IndexPairs stored = pairs;
  if (swap) {
    for (auto& m : stored) std::swap(m[0], m[1]);
  }
  static_assert(sizeof(IndexPairs::value_type) == 2 * sizeof(uint32_t), "packed uint32 pairs");
  stmt.BindInt64(first, static_cast<int64_t>(stored.size()))
      .BindInt64(first + 1, 2)
      .BindBlob(first + 2, stored.data(), stored.size() * sizeof(IndexPairs::value_type));
}

}  // namespace

uint64_t PairId(image_t a, image_t b) {
  const uint64_t lo = std::min(a, b);
  const uint64_t hi = std::max(a, b);
  return kMaxNumImages * lo + hi;
}

std::pair<image_t, image_t> ImagesOfPair(uint64_t pair_id) {
  const uint64_t hi = pair_id % kMaxNumImages;
  const uint64_t lo = (pair_id - hi) / kMaxNumImages;
  return {static_cast<image_t>(lo), static_cast<image_t>(hi)};
}

// --- Transaction ---

ColmapDatabase::Transaction::Transaction(sqlite3* db, const std::string& path)
    : db_(db), path_(path) {
  if (sqlite3_get_autocommit(db) == 0) {
    throw DatabaseError(Quoted(path) + ": a transaction is already open on this connection");
  }
  Guarded(path, "BEGIN IMMEDIATE", [&] { SqliteExec(db, "BEGIN IMMEDIATE"); });
  active_ = true;
}

ColmapDatabase::Transaction::Transaction(Transaction&& other) noexcept
    : db_(other.db_), path_(std::move(other.path_)), active_(std::exchange(other.active_, false)) {}

ColmapDatabase::Transaction::~Transaction() {
  if (active_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
}

void ColmapDatabase::Transaction::Commit() {
  if (!active_) throw DatabaseError(Quoted(path_) + ": commit of a transaction that is not open");
  Guarded(path_, "COMMIT", [&] { SqliteExec(db_, "COMMIT"); });
  active_ = false;
}

// --- ColmapDatabase: opening ---

ColmapDatabase::ColmapDatabase(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

ColmapDatabase::ColmapDatabase(ColmapDatabase&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)),
      path_(std::move(other.path_)),
      schema_(std::move(other.schema_)),
      prepared_for_writing_(other.prepared_for_writing_) {}

ColmapDatabase& ColmapDatabase::operator=(ColmapDatabase&& other) noexcept {
  if (this != &other) {
    Close();
    db_ = std::exchange(other.db_, nullptr);
    path_ = std::move(other.path_);
    schema_ = std::move(other.schema_);
    prepared_for_writing_ = other.prepared_for_writing_;
  }
  return *this;
}

ColmapDatabase::~ColmapDatabase() {
  Close();
}

void ColmapDatabase::Close() noexcept {
  if (db_ != nullptr) {
    sqlite3_close_v2(db_);
    db_ = nullptr;
  }
}

void ColmapDatabase::Fail(const std::string& what) const {
  throw DatabaseError(Quoted(path_) + ": " + what);
}

ColmapDatabase ColmapDatabase::Open(const std::string& path, bool create_if_missing,
                                    int busy_timeout_ms, const ColmapRelease& create_as) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  bool is_new = false;
  bool created_file = false;
  if (!fs::exists(status)) {
    if (!create_if_missing) throw DatabaseError(Quoted(path) + " does not exist");
    const fs::path parent = fs::path(path).parent_path();
    if (!parent.empty() && !fs::is_directory(parent, ec)) {
      throw DatabaseError(Quoted(path) + " cannot be created: folder '" + parent.string() +
                          "' does not exist");
    }
    is_new = true;
    created_file = true;
  } else if (!fs::is_regular_file(status)) {
    throw DatabaseError(Quoted(path) + " is not a regular file");
  } else if (fs::file_size(path, ec) == 0 && !ec) {
    // A 0-byte file is what `touch` or a crashed creator leaves: nothing to lose, initialise it.
    if (!create_if_missing) throw DatabaseError(Quoted(path) + " is empty (0 bytes)");
    is_new = true;
  } else if (!HasSqliteHeader(path)) {
    throw DatabaseError(Quoted(path) + " is not a SQLite database");
  }

  sqlite3* raw = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | (is_new ? SQLITE_OPEN_CREATE : 0);
  const int rc = sqlite3_open_v2(path.c_str(), &raw, flags, nullptr);
  ColmapDatabase db(raw, path);
  if (rc != SQLITE_OK) {
    const std::string message = raw != nullptr ? sqlite3_errmsg(raw) : sqlite3_errstr(rc);
    throw DatabaseError(Quoted(path) + " cannot be opened: " + message);
  }
  sqlite3_busy_timeout(raw, std::max(0, busy_timeout_ms));

  try {
    bool needs_schema = is_new;
    if (!is_new) {
      // Lock check and schema detection inside one write transaction that is rolled back:
      // another writer makes BEGIN IMMEDIATE fail, and nothing is written to a file we may refuse.
      Guarded(path, "checking the schema", [&] {
        SqliteExec(raw, "BEGIN IMMEDIATE");
        try {
          const TableColumnMap tables = ReadTableColumns(raw);
          if (tables.empty()) {
            if (!create_if_missing) {
              throw DatabaseError(Quoted(path) + " is an SQLite database without any table");
            }
            needs_schema = true;
          } else {
            try {
              db.schema_ = DetectSchema(tables, static_cast<int>(PragmaInt(raw, "user_version")));
            } catch (const std::runtime_error& e) {
              throw DatabaseError(Quoted(path) + " " + e.what());
            }
          }
        } catch (...) {
          sqlite3_exec(raw, "ROLLBACK", nullptr, nullptr, nullptr);
          throw;
        }
        SqliteExec(raw, "ROLLBACK");
      });
    }
    Guarded(path, "setting up the database", [&] {
      if (needs_schema) {
        // COLMAP opens every database in WAL mode (measured: database_creator leaves it so).
        SqliteExec(raw, "PRAGMA journal_mode = WAL");
        const DatabaseSchema schema = SchemaOfRelease(create_as);
        CreateSchema(raw, schema, UserVersionOfRelease(create_as));
        db.schema_ = DetectedSchema{schema, schema == DatabaseSchema::kColmap38, {}};
        db.prepared_for_writing_ = true;
      }
      // Settings of this connection only: the file stays as it is until the first write.
      SqliteExec(raw, "PRAGMA foreign_keys = ON");
      SqliteExec(raw, "PRAGMA temp_store = MEMORY");
      // NORMAL (COLMAP uses OFF): with WAL a killed process loses nothing that was committed.
      SqliteExec(raw, "PRAGMA synchronous = NORMAL");
    });
  } catch (...) {
    db.Close();
    if (created_file) {
      for (const char* suffix : {"", "-wal", "-shm", "-journal"}) fs::remove(path + suffix, ec);
    }
    throw;
  }
  return db;
}

void ColmapDatabase::PrepareForWriting() {
  if (prepared_for_writing_) return;
  Guarded(path_, "preparing the database for writing", [&] {
    // Like COLMAP, WAL mode; it cannot be switched inside a transaction, which only a caller of
    // handle() can have opened, and is then switched at the next call outside one.
    if (sqlite3_get_autocommit(db_) == 0) return;
    SqliteExec(db_, "PRAGMA journal_mode = WAL");
    UpgradeSchema(db_, schema_);
    schema_.missing_two_view_columns.clear();
    prepared_for_writing_ = true;
  });
}

std::string ColmapDatabase::TwoViewColumn(const std::string& column) const {
  const auto& missing = schema_.missing_two_view_columns;
  const bool absent = std::find(missing.begin(), missing.end(), column) != missing.end();
  return absent ? "NULL" : column;
}

ColmapDatabase::Transaction ColmapDatabase::BeginTransaction() {
  PrepareForWriting();
  return Transaction(db_, path_);
}

// --- cameras and images ---

camera_t ColmapDatabase::AddCamera(const CameraRow& camera) {
  const CameraModelInfo* model = nullptr;
  try {
    model = &CameraModelById(camera.model_id);
  } catch (const std::invalid_argument& e) {
    Fail(std::string("cannot add camera: ") + e.what());
  }
  if (camera.params.size() != model->num_params()) {
    Fail("cannot add camera: model " + model->name + " takes " +
         std::to_string(model->num_params()) + " parameters (" + model->ParamsInfo() + "), got " +
         std::to_string(camera.params.size()));
  }
  for (const double p : camera.params) {
    if (!std::isfinite(p)) Fail("cannot add camera: parameters must be finite");
  }
  if (camera.width <= 0 || camera.height <= 0) {
    Fail("cannot add camera: size " + std::to_string(camera.width) + "x" +
         std::to_string(camera.height) + " is not positive");
  }
  PrepareForWriting();
  return Guarded(path_, "adding a camera", [&] {
    Savepoint savepoint(db_);
    SqliteStatement stmt(db_,
                         "INSERT INTO cameras(camera_id, model, width, height, params, "
                         "prior_focal_length) VALUES(?, ?, ?, ?, ?, ?)");
    if (camera.camera_id == 0) {
      stmt.BindNull(1);
    } else {
      stmt.BindInt64(1, camera.camera_id);
    }
    stmt.BindInt64(2, camera.model_id)
        .BindInt64(3, camera.width)
        .BindInt64(4, camera.height)
        .BindBlob(5, camera.params.data(), camera.params.size() * sizeof(double))
        .BindInt64(6, camera.prior_focal_length ? 1 : 0);
    stmt.Run();
    const auto camera_id = static_cast<camera_t>(sqlite3_last_insert_rowid(db_));
    if (HasRigsAndFrames(schema_.schema)) EnsureCameraRig(db_, camera_id);
    savepoint.Release();
    return camera_id;
  });
}

std::vector<CameraRow> ColmapDatabase::ReadCameras() const {
  return Guarded(path_, "reading cameras", [&] {
    std::vector<CameraRow> cameras;
    SqliteStatement stmt(db_,
                         "SELECT camera_id, model, width, height, params, prior_focal_length FROM "
                         "cameras ORDER BY camera_id");
    while (stmt.Step()) {
      CameraRow camera;
      camera.camera_id = static_cast<camera_t>(stmt.ColumnInt64(0));
      camera.model_id = static_cast<int>(stmt.ColumnInt64(1));
      camera.width = stmt.ColumnInt64(2);
      camera.height = stmt.ColumnInt64(3);
      camera.prior_focal_length = stmt.ColumnInt64(5) != 0;
      const std::string which = "camera " + std::to_string(camera.camera_id);
      size_t num_params = 0;
      try {
        num_params = CameraModelById(camera.model_id).num_params();
      } catch (const std::invalid_argument& e) {
        Fail(which + ": " + e.what());
      }
      const int num_bytes = stmt.ColumnBytes(4);
      if (num_bytes != static_cast<int>(num_params * sizeof(double))) {
        Fail(which + " has " + std::to_string(num_bytes) +
             " bytes of parameters, its model needs " + std::to_string(num_params) + " float64");
      }
      camera.params.resize(num_params);
      std::memcpy(camera.params.data(), sqlite3_column_blob(stmt.get(), 4), num_bytes);
      cameras.push_back(std::move(camera));
    }
    return cameras;
  });
}

image_t ColmapDatabase::AddImage(const ImageRow& image) {
  if (image.name.empty()) Fail("cannot add an image with an empty name");
  if (image.image_id >= kMaxNumImages) {
    Fail("cannot add image '" + image.name + "': image_id " + std::to_string(image.image_id) +
         " is not below " + std::to_string(kMaxNumImages));
  }
  PrepareForWriting();
  return Guarded(path_, "adding image '" + image.name + "'", [&] {
    Savepoint savepoint(db_);
    SqliteStatement camera(db_, "SELECT 1 FROM cameras WHERE camera_id = ?");
    camera.BindInt64(1, image.camera_id);
    if (!camera.Step()) {
      Fail("cannot add image '" + image.name + "': camera " + std::to_string(image.camera_id) +
           " does not exist");
    }
    SqliteStatement existing(db_, "SELECT image_id FROM images WHERE name = ?");
    existing.BindText(1, image.name);
    if (existing.Step()) {
      Fail("image '" + image.name + "' is already in the database (image_id " +
           std::to_string(existing.ColumnInt64(0)) + ")");
    }
    SqliteStatement stmt(db_, "INSERT INTO images(image_id, name, camera_id) VALUES(?, ?, ?)");
    if (image.image_id == 0) {
      stmt.BindNull(1);
    } else {
      stmt.BindInt64(1, image.image_id);
    }
    stmt.BindText(2, image.name).BindInt64(3, image.camera_id);
    stmt.Run();
    const auto image_id = static_cast<image_t>(sqlite3_last_insert_rowid(db_));
    if (HasRigsAndFrames(schema_.schema)) AddImageFrame(db_, image_id, image.camera_id);
    savepoint.Release();
    return image_id;
  });
}

std::vector<ImageRow> ColmapDatabase::ReadImages() const {
  return Guarded(path_, "reading images", [&] {
    std::vector<ImageRow> images;
    SqliteStatement stmt(db_, "SELECT image_id, name, camera_id FROM images ORDER BY image_id");
    while (stmt.Step()) {
      ImageRow image;
      image.image_id = static_cast<image_t>(stmt.ColumnInt64(0));
      image.name = stmt.ColumnText(1);
      image.camera_id = static_cast<camera_t>(stmt.ColumnInt64(2));
      images.push_back(std::move(image));
    }
    return images;
  });
}

bool ColmapDatabase::ExistsImage(image_t image_id) const {
  return Guarded(path_, "looking up image " + std::to_string(image_id), [&] {
    SqliteStatement stmt(db_, "SELECT 1 FROM images WHERE image_id = ?");
    stmt.BindInt64(1, image_id);
    return stmt.Step();
  });
}

void ColmapDatabase::DeleteImage(image_t image_id) {
  PrepareForWriting();
  Guarded(path_, "deleting image " + std::to_string(image_id), [&] {
    Savepoint savepoint(db_);
    if (HasRigsAndFrames(schema_.schema)) DeleteImageFrames(db_, image_id);
    SqliteStatement stmt(db_, "DELETE FROM images WHERE image_id = ?");
    stmt.BindInt64(1, image_id).Run();
    savepoint.Release();
  });
}

void ColmapDatabase::CheckImageExists(image_t image_id, const char* action) const {
  if (!ExistsImage(image_id)) {
    Fail(std::string("cannot ") + action + ": image " + std::to_string(image_id) +
         " does not exist");
  }
}

// --- keypoints and descriptors ---

void ColmapDatabase::WriteKeypoints(image_t image_id, const Keypoints2D& keypoints) {
  PrepareForWriting();
  CheckImageExists(image_id, "write keypoints");
  for (const auto& kp : keypoints) {
    if (!std::isfinite(kp[0]) || !std::isfinite(kp[1])) {
      Fail("keypoints of image " + std::to_string(image_id) + " must be finite");
    }
  }
  Guarded(path_, "writing keypoints of image " + std::to_string(image_id), [&] {
    // INSERT OR REPLACE: one atomic statement replaces an existing row.
    SqliteStatement stmt(db_,
                         "INSERT OR REPLACE INTO keypoints(image_id, rows, cols, data) VALUES(?, "
                         "?, 2, ?)");
    static_assert(sizeof(Keypoints2D::value_type) == 2 * sizeof(float), "packed float32 x, y");
    stmt.BindInt64(1, image_id)
        .BindInt64(2, static_cast<int64_t>(keypoints.size()))
        .BindBlob(3, keypoints.data(), keypoints.size() * sizeof(Keypoints2D::value_type));
    stmt.Run();
  });
}

Keypoints2D ColmapDatabase::ReadKeypoints(image_t image_id) const {
  return Guarded(path_, "reading keypoints of image " + std::to_string(image_id), [&] {
    Keypoints2D keypoints;
    SqliteStatement stmt(db_, "SELECT rows, cols, data FROM keypoints WHERE image_id = ?");
    stmt.BindInt64(1, image_id);
    if (!stmt.Step()) return keypoints;
    const int64_t rows = stmt.ColumnInt64(0);
    const int64_t cols = stmt.ColumnInt64(1);
    const int num_bytes = stmt.ColumnBytes(2);
    if (rows == 0 && num_bytes == 0) return keypoints;
    if ((cols != 2 && cols != 4 && cols != 6) || rows < 0 ||
        num_bytes != rows * cols * static_cast<int64_t>(sizeof(float))) {
      Fail("keypoints of image " + std::to_string(image_id) + " have rows=" + std::to_string(rows) +
           " cols=" + std::to_string(cols) + " and " + std::to_string(num_bytes) +
           " bytes (expected cols 2, 4 or 6 and rows*cols float32)");
    }
    const auto* data = static_cast<const float*>(sqlite3_column_blob(stmt.get(), 2));
    keypoints.resize(rows);
    for (int64_t i = 0; i < rows; ++i) {
      std::memcpy(keypoints[i].data(), data + i * cols, 2 * sizeof(float));
    }
    return keypoints;
  });
}

int64_t ColmapDatabase::NumKeypoints(image_t image_id) const {
  return Guarded(path_, "counting keypoints of image " + std::to_string(image_id), [&] {
    SqliteStatement stmt(db_, "SELECT rows FROM keypoints WHERE image_id = ?");
    stmt.BindInt64(1, image_id);
    return stmt.Step() ? stmt.ColumnInt64(0) : int64_t{-1};
  });
}

int64_t ColmapDatabase::NumDescriptors(image_t image_id) const {
  return Guarded(path_, "counting descriptors of image " + std::to_string(image_id), [&] {
    SqliteStatement stmt(db_, "SELECT rows FROM descriptors WHERE image_id = ?");
    stmt.BindInt64(1, image_id);
    return stmt.Step() ? stmt.ColumnInt64(0) : int64_t{-1};
  });
}

void ColmapDatabase::DeleteKeypoints(image_t image_id) {
  PrepareForWriting();
  Guarded(path_, "deleting keypoints of image " + std::to_string(image_id), [&] {
    SqliteStatement stmt(db_, "DELETE FROM keypoints WHERE image_id = ?");
    stmt.BindInt64(1, image_id).Run();
  });
}

void ColmapDatabase::DeleteDescriptors(image_t image_id) {
  PrepareForWriting();
  Guarded(path_, "deleting descriptors of image " + std::to_string(image_id), [&] {
    SqliteStatement stmt(db_, "DELETE FROM descriptors WHERE image_id = ?");
    stmt.BindInt64(1, image_id).Run();
  });
}

// --- matches and two-view geometries ---

namespace {

StoredPair Orient(const std::string& path, image_t a, image_t b) {
  if (a == 0 || b == 0 || a >= kMaxNumImages || b >= kMaxNumImages || a == b) {
    throw DatabaseError(Quoted(path) + ": invalid image pair (" + std::to_string(a) + ", " +
                        std::to_string(b) + ")");
  }
  return {PairId(a, b), a > b};
}

std::string PairName(image_t a, image_t b) {
  return "pair (" + std::to_string(a) + ", " + std::to_string(b) + ")";
}

}  // namespace

void ColmapDatabase::CheckPairIndices(image_t a, image_t b, const IndexPairs& ab,
                                      const char* what) const {
  const int64_t num_a = NumKeypoints(a);
  const int64_t num_b = NumKeypoints(b);
  for (const auto& m : ab) {
    if ((num_a >= 0 && m[0] >= num_a) || (num_b >= 0 && m[1] >= num_b)) {
      Fail(std::string(what) + " of " + PairName(a, b) + ": index pair (" + std::to_string(m[0]) +
           ", " + std::to_string(m[1]) + ") is out of range: image " + std::to_string(a) + " has " +
           std::to_string(num_a) + " keypoints, image " + std::to_string(b) + " has " +
           std::to_string(num_b));
    }
  }
}

void ColmapDatabase::WriteMatches(image_t a, image_t b, const IndexPairs& ab) {
  PrepareForWriting();
  const StoredPair pair = Orient(path_, a, b);
  CheckImageExists(a, "write matches");
  CheckImageExists(b, "write matches");
  CheckPairIndices(a, b, ab, "matches");
  Guarded(path_, "writing matches of " + PairName(a, b), [&] {
    SqliteStatement stmt(db_,
                         "INSERT OR REPLACE INTO matches(pair_id, rows, cols, data) VALUES(?, ?, "
                         "?, ?)");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id));
    BindIndexPairs(stmt, 2, ab, pair.swapped);
    stmt.Run();
  });
}

IndexPairs ColmapDatabase::ReadMatches(image_t a, image_t b) const {
  const StoredPair pair = Orient(path_, a, b);
  return Guarded(path_, "reading matches of " + PairName(a, b), [&] {
    IndexPairs matches;
    SqliteStatement stmt(db_, "SELECT rows, cols, data FROM matches WHERE pair_id = ?");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id));
    if (!stmt.Step()) return matches;
    if (!ReadIndexPairsBlob(stmt, 0, &matches)) {
      Fail("matches of " + PairName(a, b) + " are not a uint32 N x 2 blob");
    }
    if (pair.swapped) {
      for (auto& m : matches) std::swap(m[0], m[1]);
    }
    return matches;
  });
}

bool ColmapDatabase::HasMatches(image_t a, image_t b) const {
  const StoredPair pair = Orient(path_, a, b);
  return Guarded(path_, "looking up matches of " + PairName(a, b), [&] {
    SqliteStatement stmt(db_, "SELECT 1 FROM matches WHERE pair_id = ?");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id));
    return stmt.Step();
  });
}

void ColmapDatabase::DeleteMatches(image_t a, image_t b) {
  PrepareForWriting();
  const StoredPair pair = Orient(path_, a, b);
  Guarded(path_, "deleting matches of " + PairName(a, b), [&] {
    SqliteStatement stmt(db_, "DELETE FROM matches WHERE pair_id = ?");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id)).Run();
  });
}

void ColmapDatabase::WriteTwoViewGeometry(image_t a, image_t b,
                                          const TwoViewGeometryRow& geometry) {
  PrepareForWriting();
  const StoredPair pair = Orient(path_, a, b);
  if (geometry.config < kTwoViewUndefined || geometry.config > kTwoViewMultiple) {
    Fail("two-view geometry of " + PairName(a, b) + ": config " + std::to_string(geometry.config) +
         " is not a COLMAP configuration (0-8)");
  }
  CheckImageExists(a, "write a two-view geometry");
  CheckImageExists(b, "write a two-view geometry");
  CheckPairIndices(a, b, geometry.inliers, "two-view geometry");
  const TwoViewGeometryRow stored = pair.swapped ? Inverted(geometry) : geometry;
  Guarded(path_, "writing the two-view geometry of " + PairName(a, b), [&] {
    SqliteStatement stmt(db_,
                         "INSERT OR REPLACE INTO two_view_geometries(pair_id, rows, cols, data, "
                         "config, F, E, H, qvec, tvec) VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id));
    BindIndexPairs(stmt, 2, stored.inliers, false);  // already in stored orientation
    stmt.BindInt64(5, stored.config);
    // COLMAP writes all five blobs when there are inliers and empty blobs otherwise.
    const bool write = !stored.inliers.empty();
    stmt.BindBlob(6, stored.F.data(), write ? sizeof(stored.F) : 0)
        .BindBlob(7, stored.E.data(), write ? sizeof(stored.E) : 0)
        .BindBlob(8, stored.H.data(), write ? sizeof(stored.H) : 0)
        .BindBlob(9, stored.qvec.data(), write ? sizeof(stored.qvec) : 0)
        .BindBlob(10, stored.tvec.data(), write ? sizeof(stored.tvec) : 0);
    stmt.Run();
  });
}

std::optional<TwoViewGeometryRow> ColmapDatabase::ReadTwoViewGeometry(image_t a, image_t b) const {
  const StoredPair pair = Orient(path_, a, b);
  return Guarded(path_, "reading the two-view geometry of " + PairName(a, b), [&] {
    std::optional<TwoViewGeometryRow> result;
    std::string columns;
    for (const char* column : {"F", "E", "H", "qvec", "tvec"})
      columns += ", " + TwoViewColumn(column);
    SqliteStatement stmt(db_, "SELECT rows, cols, data, config" + columns +
                                  " FROM two_view_geometries WHERE pair_id = ?");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id));
    if (!stmt.Step()) return result;
    TwoViewGeometryRow g;
    if (!ReadIndexPairsBlob(stmt, 0, &g.inliers)) {
      Fail("two-view geometry of " + PairName(a, b) + ": inliers are not a uint32 N x 2 blob");
    }
    g.config = static_cast<int>(stmt.ColumnInt64(3));
    if (!ReadFixedBlob(stmt, 4, &g.F) || !ReadFixedBlob(stmt, 5, &g.E) ||
        !ReadFixedBlob(stmt, 6, &g.H) || !ReadFixedBlob(stmt, 7, &g.qvec) ||
        !ReadFixedBlob(stmt, 8, &g.tvec)) {
      Fail("two-view geometry of " + PairName(a, b) +
           ": F/E/H must be 72 bytes, qvec 32, tvec 24 (or empty)");
    }
    result = pair.swapped ? Inverted(g) : g;
    return result;
  });
}

bool ColmapDatabase::HasTwoViewGeometry(image_t a, image_t b) const {
  const StoredPair pair = Orient(path_, a, b);
  return Guarded(path_, "looking up the two-view geometry of " + PairName(a, b), [&] {
    SqliteStatement stmt(db_, "SELECT 1 FROM two_view_geometries WHERE pair_id = ?");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id));
    return stmt.Step();
  });
}

void ColmapDatabase::DeleteTwoViewGeometry(image_t a, image_t b) {
  PrepareForWriting();
  const StoredPair pair = Orient(path_, a, b);
  Guarded(path_, "deleting the two-view geometry of " + PairName(a, b), [&] {
    SqliteStatement stmt(db_, "DELETE FROM two_view_geometries WHERE pair_id = ?");
    stmt.BindInt64(1, static_cast<int64_t>(pair.pair_id)).Run();
  });
}

namespace {

std::vector<uint64_t> PairIds(sqlite3* db, const std::string& table) {
  std::vector<uint64_t> ids;
  SqliteStatement stmt(db, "SELECT pair_id FROM " + table + " ORDER BY pair_id");
  while (stmt.Step()) ids.push_back(static_cast<uint64_t>(stmt.ColumnInt64(0)));
  return ids;
}

}  // namespace

std::vector<uint64_t> ColmapDatabase::PairIdsWithMatches() const {
  return Guarded(path_, "listing matches", [&] { return PairIds(db_, "matches"); });
}

std::vector<uint64_t> ColmapDatabase::PairIdsWithTwoViewGeometry() const {
  return Guarded(path_, "listing two-view geometries",
                 [&] { return PairIds(db_, "two_view_geometries"); });
}

int64_t ColmapDatabase::CountRows(const std::string& table) const {
  const std::vector<std::string> tables = SchemaTables(schema_.schema);
  const bool known = std::find(tables.begin(), tables.end(), table) != tables.end();
  if (!known) Fail("CountRows: '" + table + "' is not a COLMAP table");
  return Guarded(path_, "counting rows of " + table, [&] {
    SqliteStatement stmt(db_, "SELECT COUNT(*) FROM " + table);
    stmt.Step();
    return stmt.ColumnInt64(0);
  });
}

void ColmapDatabase::ClearAllMatches() {
  PrepareForWriting();
  Guarded(path_, "clearing matches and two-view geometries",
          [&] { SqliteExec(db_, "DELETE FROM matches; DELETE FROM two_view_geometries;"); });
}

int ColmapDatabase::RepairFrameRigs() {
  if (!HasRigsAndFrames(schema_.schema)) return 0;
  PrepareForWriting();
  return Guarded(path_, "moving frames into their cameras' rigs", [&] {
    Savepoint savepoint(db_);
    const int moved = loflat::RepairFrameRigs(db_);
    savepoint.Release();
    return moved;
  });
}

void ColmapDatabase::Execute(const std::string& sql) {
  PrepareForWriting();
  Guarded(path_, "executing SQL", [&] { SqliteExec(db_, sql); });
}

namespace {

// Collects row faults of one database check, up to a limit, and counts the rest.
class RowFaults {
 public:
  explicit RowFaults(size_t limit) : limit_(limit) {}
  void Add(const std::string& fault) {
    if (faults_.size() < limit_) faults_.push_back(fault);
    ++count_;
  }
  bool empty() const { return count_ == 0; }
  std::string Describe() const {
    std::string text;
    for (const std::string& fault : faults_) text += (text.empty() ? "" : "; ") + fault;
    if (count_ > faults_.size())
      text += "; and " + std::to_string(count_ - faults_.size()) + " more";
    return text;
  }

 private:
  size_t limit_;
  size_t count_ = 0;
  std::vector<std::string> faults_;
};

// Checks one matches or two_view_geometries row: owners, blob size and index ranges.
void CheckPairRow(const std::string& table, uint64_t pair_id, int64_t rows, int64_t cols,
                  const uint8_t* data, int64_t bytes, const std::map<image_t, std::string>& names,
                  const std::map<image_t, int64_t>& keypoints, RowFaults& faults) {
  const auto [a, b] = ImagesOfPair(pair_id);
  const auto name_a = names.find(a), name_b = names.find(b);
  const std::string pair = "pair " + std::to_string(pair_id) + " (images " + std::to_string(a) +
                           (name_a != names.end() ? " '" + name_a->second + "'" : "") + ", " +
                           std::to_string(b) +
                           (name_b != names.end() ? " '" + name_b->second + "'" : "") + ")";
  if (name_a == names.end() || name_b == names.end()) {
    faults.Add("table " + table + ", " + pair + ": names an image that table images lacks");
    return;
  }
  if (rows < 0 || (rows > 0 && cols != 2) || bytes != rows * cols * 4) {
    faults.Add("table " + table + ", " + pair + ": rows=" + std::to_string(rows) +
               " cols=" + std::to_string(cols) + " but the blob holds " + std::to_string(bytes) +
               " bytes (expected rows x 2 uint32)");
    return;
  }
  const auto count_a = keypoints.find(a), count_b = keypoints.find(b);
  const int64_t num_a = count_a == keypoints.end() ? 0 : count_a->second;
  const int64_t num_b = count_b == keypoints.end() ? 0 : count_b->second;
  for (int64_t r = 0; r < rows; ++r) {
    uint32_t ij[2];
    std::memcpy(ij, data + r * 8, sizeof(ij));
    if (ij[0] >= num_a || ij[1] >= num_b) {
      faults.Add("table " + table + ", " + pair + ": row " + std::to_string(r) + " indexes (" +
                 std::to_string(ij[0]) + ", " + std::to_string(ij[1]) + ") but the images have " +
                 std::to_string(num_a) + " and " + std::to_string(num_b) + " keypoints");
      return;
    }
  }
}

}  // namespace

void ColmapDatabase::CheckRows(size_t limit) const {
  Guarded(path_, "checking rows", [&] {
    RowFaults faults(limit);
    std::set<camera_t> cameras;
    {
      SqliteStatement stmt(db_, "SELECT camera_id FROM cameras");
      while (stmt.Step()) cameras.insert(static_cast<camera_t>(stmt.ColumnInt64(0)));
    }
    std::map<image_t, std::string> names;
    {
      SqliteStatement stmt(db_, "SELECT image_id, name, camera_id FROM images");
      while (stmt.Step()) {
        const auto image = static_cast<image_t>(stmt.ColumnInt64(0));
        names[image] = stmt.ColumnText(1);
        const int64_t camera = stmt.ColumnInt64(2);
        if (cameras.count(static_cast<camera_t>(camera)) == 0) {
          faults.Add("table images, image " + std::to_string(image) + " '" + names[image] +
                     "': camera_id " + std::to_string(camera) + " is not in table cameras");
        }
      }
    }
    std::map<image_t, int64_t> keypoints;
    for (const char* table : {"keypoints", "descriptors"}) {
      const bool is_keypoints = std::strcmp(table, "keypoints") == 0;
      SqliteStatement stmt(db_,
                           std::string("SELECT image_id, rows, cols, length(data) FROM ") + table);
      while (stmt.Step()) {
        const auto image = static_cast<image_t>(stmt.ColumnInt64(0));
        const int64_t rows = stmt.ColumnInt64(1), cols = stmt.ColumnInt64(2);
        const int64_t bytes = stmt.ColumnInt64(3);
        const auto name = names.find(image);
        const std::string who = "table " + std::string(table) + ", image " + std::to_string(image) +
                                (name != names.end() ? " '" + name->second + "'" : "");
        // Keypoints are float32 with 2, 4 or 6 columns; descriptors uint8 (COLMAP's SIFT: 128).
        const int64_t value_bytes = is_keypoints ? 4 : 1;
        const bool cols_ok = !is_keypoints || cols == 2 || cols == 4 || cols == 6 || rows == 0;
        // Matches are checked against `rows` even when this blob is damaged: one fault, not two.
        if (is_keypoints) keypoints[image] = rows;
        if (name == names.end()) {
          faults.Add(who + ": no such image in table images");
        } else if (rows < 0 || cols < 0 || !cols_ok || bytes != rows * cols * value_bytes) {
          faults.Add(who + ": rows=" + std::to_string(rows) + " cols=" + std::to_string(cols) +
                     " but the blob holds " + std::to_string(bytes) + " bytes (expected " +
                     std::to_string(rows * cols * value_bytes) + ")");
        }
      }
    }
    for (const char* table : {"matches", "two_view_geometries"}) {
      SqliteStatement stmt(db_, std::string("SELECT pair_id, rows, cols, data FROM ") + table);
      while (stmt.Step()) {
        const auto* data = static_cast<const uint8_t*>(sqlite3_column_blob(stmt.get(), 3));
        CheckPairRow(table, static_cast<uint64_t>(stmt.ColumnInt64(0)), stmt.ColumnInt64(1),
                     stmt.ColumnInt64(2), data, stmt.ColumnBytes(3), names, keypoints, faults);
      }
    }
    {
      SqliteStatement stmt(db_, "SELECT pair_id, length(" + TwoViewColumn("F") + "), length(" +
                                    TwoViewColumn("E") + "), length(" + TwoViewColumn("H") +
                                    ") FROM two_view_geometries");
      while (stmt.Step()) {
        for (int column = 1; column <= 3; ++column) {
          const int64_t bytes = stmt.ColumnInt64(column);
          if (bytes != 0 && bytes != 72) {
            faults.Add("table two_view_geometries, pair " + std::to_string(stmt.ColumnInt64(0)) +
                       ": " + "FEH"[column - 1] + " holds " + std::to_string(bytes) +
                       " bytes (expected 72 or none)");
          }
        }
      }
    }
    if (HasRigsAndFrames(schema_.schema)) {
      for (const FrameOutsideItsRig& entry : FramesOutsideTheirRig(db_)) {
        const auto image = static_cast<image_t>(entry.image_id);
        const auto name = names.find(image);
        faults.Add("table frames, frame " + std::to_string(entry.frame_id) + ": its rig " +
                   std::to_string(entry.rig_id) + " does not hold camera " +
                   std::to_string(entry.camera_id) + " of image " + std::to_string(image) +
                   (name != names.end() ? " '" + name->second + "'" : "") +
                   " (as COLMAP 3.12-3.13's database_merger leaves the frames of its second "
                   "database)");
      }
    }
    if (!faults.empty()) {
      Fail("damaged rows: " + faults.Describe() +
           ". Nothing was changed; --overwrite rewrites the keypoints and matches and puts such "
           "frames in their cameras' rigs");
    }
  });
}

}  // namespace loflat
