// A COLMAP database (SQLite) of any schema from COLMAP 3.8 to 3.13 (colmap/database_schema.h),
// read and written with the exact schemas and blob layouts (../shared/docs/COLMAP_INTEGRATION.md
// §1): cameras, images (and, in 3.12+, the rig and frame rows COLMAP's feature_extractor writes
// with them), keypoints (float32 N x 2), matches and two-view geometries (uint32 N x 2, column 0 =
// the smaller image id), F/E/H as 72-byte row-major float64 blobs. Tables it does not write
// (pose_priors, rig_sensors, those of other programs) are left as they are. Only the SQLite C API
// is used, so that the database is exactly what that release's `colmap mapper` reads. Not
// thread-safe: use one ColmapDatabase per thread.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "colmap/database_schema.h"
#include "colmap/database_schema_release.h"
#include "colmap/keypoint_types.h"

struct sqlite3;

namespace loflat {

using image_t = uint32_t;
using camera_t = uint32_t;

// COLMAP's kMaxNumImages (INT32_MAX): image ids are in [1, kMaxNumImages).
constexpr uint64_t kMaxNumImages = 2147483647;

// pair_id = kMaxNumImages * min(a, b) + max(a, b) (Database::ImagePairToPairId in 3.8).
uint64_t PairId(image_t a, image_t b);
// The inverse of PairId: (smaller id, larger id).
std::pair<image_t, image_t> ImagesOfPair(uint64_t pair_id);

// The PRAGMA user_version that `colmap database_creator` 3.8 writes.
constexpr int kColmapSchemaVersion = 3800;

// TwoViewGeometry::ConfigurationType (src/estimators/two_view_geometry.h@3.8).
enum TwoViewGeometryConfig : int {
  kTwoViewUndefined = 0,
  kTwoViewDegenerate = 1,
  kTwoViewCalibrated = 2,
  kTwoViewUncalibrated = 3,
  kTwoViewPlanar = 4,
  kTwoViewPanoramic = 5,
  kTwoViewPlanarOrPanoramic = 6,
  kTwoViewWatermark = 7,
  kTwoViewMultiple = 8,
};

struct CameraRow {
  camera_t camera_id = 0;  // 0: let the database choose (on AddCamera)
  int model_id = 0;
  int64_t width = 0;
  int64_t height = 0;
  std::vector<double> params;
  bool prior_focal_length = false;
};

struct ImageRow {
  image_t image_id = 0;  // 0: let the database choose (on AddImage)
  std::string name;      // relative to the image folder, '/'-separated
  camera_t camera_id = 0;
};

// One two_view_geometries row in the orientation of the (a, b) pair it is read or written for:
// x_b^T F x_a = 0, x_b ~ H x_a, and the pose of b relative to a is x_b = R(qvec) x_a + tvec.
struct TwoViewGeometryRow {
  IndexPairs inliers;                      // column 0 indexes a's keypoints, column 1 b's
  int config = 0;                          // TwoViewGeometryConfig
  std::array<double, 9> F{}, E{}, H{};     // row-major
  std::array<double, 4> qvec{1, 0, 0, 0};  // w, x, y, z
  std::array<double, 3> tvec{};
};

// Every error about a database; the message always names the database path.
class DatabaseError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class ColmapDatabase {
 public:
  // RAII write transaction (BEGIN IMMEDIATE): rolls back in the destructor unless committed.
  class Transaction {
   public:
    Transaction(Transaction&& other) noexcept;
    Transaction& operator=(Transaction&&) = delete;
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    ~Transaction();
    void Commit();

   private:
    friend class ColmapDatabase;
    Transaction(sqlite3* db, const std::string& path);
    sqlite3* db_ = nullptr;
    std::string path_;
    bool active_ = false;
  };

  // Opens `path`. A missing file (or a 0-byte file, or an SQLite file without any table) is
  // created with the schema and user_version of COLMAP release `create_as` when
  // `create_if_missing`, and refused otherwise. An existing file must be an SQLite database with
  // the tables and columns of a release from 3.8 to 3.13 (DetectSchema); any other schema, or a
  // database that another process is writing (for longer than `busy_timeout_ms`, which also
  // bounds every later wait for SQLite's write lock), is refused with a DatabaseError naming what
  // was found. Opening changes nothing in an existing file: like COLMAP, it is switched to WAL,
  // gets the F/E/H/qvec/tvec columns if it lacks them (databases of COLMAP < 3.5) and its
  // release's user_version if lower, but only before the first write (PrepareForWriting).
  static ColmapDatabase Open(const std::string& path, bool create_if_missing,
                             int busy_timeout_ms = kDefaultBusyTimeoutMs,
                             const ColmapRelease& create_as = kOldestSupportedRelease);
  static constexpr int kDefaultBusyTimeoutMs = 2000;

  ColmapDatabase(ColmapDatabase&& other) noexcept;
  ColmapDatabase& operator=(ColmapDatabase&& other) noexcept;
  ColmapDatabase(const ColmapDatabase&) = delete;
  ColmapDatabase& operator=(const ColmapDatabase&) = delete;
  ~ColmapDatabase();

  // The schema found on opening (or created).
  const DetectedSchema& schema() const { return schema_; }

  // The WAL switch and schema upgrade that Open leaves to the first write; every writing method
  // calls it. Idempotent.
  void PrepareForWriting();

  // Prepares for writing, then begins. Throws DatabaseError if a transaction is already open on
  // this connection, or if another process holds the write lock for longer than the busy timeout.
  Transaction BeginTransaction();

  // Cameras. AddCamera checks the model id, the parameter count against the model, and the size;
  // in a 3.12+ database it also makes the camera the reference sensor of a rig of its own.
  camera_t AddCamera(const CameraRow& camera);
  std::vector<CameraRow> ReadCameras() const;  // sorted by camera_id

  // Images. AddImage checks that the camera exists and that the name is new; in a 3.12+
  // database it also adds the image's frame (colmap/database_schema_frames.h).
  image_t AddImage(const ImageRow& image);
  std::vector<ImageRow> ReadImages() const;  // sorted by image_id
  bool ExistsImage(image_t image_id) const;
  // Deletes an image row (its keypoints, descriptors and pose prior go with it: ON DELETE
  // CASCADE), and in a 3.12+ database its frame_data rows and the frames left empty.
  void DeleteImage(image_t image_id);

  // Keypoints: written as rows = N, cols = 2, float32 x, y (COLMAP's convention: the upper-left
  // pixel's centre is (0.5, 0.5)); an existing row is replaced. Reading accepts the 2, 4 and 6
  // column layouts COLMAP writes and returns x, y. A missing row reads as no keypoints.
  void WriteKeypoints(image_t image_id, const Keypoints2D& keypoints);
  Keypoints2D ReadKeypoints(image_t image_id) const;
  // The `rows` of the keypoints row, or -1 if the image has no keypoints row.
  int64_t NumKeypoints(image_t image_id) const;
  // The `rows` of the descriptors row, or -1 if the image has no descriptors row.
  int64_t NumDescriptors(image_t image_id) const;
  void DeleteKeypoints(image_t image_id);
  void DeleteDescriptors(image_t image_id);

  // Matches, given and returned in (a, b) orientation: column 0 indexes a's keypoints. Stored with
  // column 0 = the smaller image id (columns swapped if a > b). Indices are checked against the
  // keypoint counts of images that have a keypoints row. Writing replaces an existing row.
  void WriteMatches(image_t a, image_t b, const IndexPairs& ab);
  IndexPairs ReadMatches(image_t a, image_t b) const;  // empty if there is no row
  bool HasMatches(image_t a, image_t b) const;
  void DeleteMatches(image_t a, image_t b);

  // Two-view geometries, in (a, b) orientation; when a > b the stored row is that of (b, a):
  // inliers swapped, F and E transposed, H inverted, the relative pose inverted (as COLMAP's
  // TwoViewGeometry::Invert). With no inliers all five matrix blobs are written empty, as COLMAP
  // does; empty or NULL blobs read as the TwoViewGeometryRow defaults (zeros, identity qvec).
  void WriteTwoViewGeometry(image_t a, image_t b, const TwoViewGeometryRow& geometry);
  std::optional<TwoViewGeometryRow> ReadTwoViewGeometry(image_t a, image_t b) const;
  bool HasTwoViewGeometry(image_t a, image_t b) const;
  void DeleteTwoViewGeometry(image_t a, image_t b);

  // Sorted pair ids of all rows (rows = 0 included).
  std::vector<uint64_t> PairIdsWithMatches() const;
  std::vector<uint64_t> PairIdsWithTwoViewGeometry() const;

  // Row count of one of the schema's COLMAP tables (any other name is a DatabaseError).
  int64_t CountRows(const std::string& table) const;

  // Deletes every matches and two_view_geometries row (--overwrite).
  void ClearAllMatches();

  // Checks the rows that later work builds on, without changing them: images name an existing
  // camera; keypoints and descriptors belong to an image and their blobs hold rows x cols
  // values; matches and two_view_geometries rows belong to two images, hold rows x 2 uint32 and
  // index within both images' keypoint counts; F/E/H are 72 bytes or empty; in 3.12+, each
  // image's frame is in a rig that holds its camera. Throws DatabaseError
  // naming the table and the image or pair of the first faults (at most `limit` listed).
  void CheckRows(size_t limit = 5) const;

  // In a 3.12+ database, moves frames whose rig does not hold their cameras into their cameras'
  // rig (RepairFrameRigs in colmap/database_schema_frames.h); returns how many. 0 otherwise.
  int RepairFrameRigs();

  // Runs SQL on this connection; errors become DatabaseError naming the path.
  void Execute(const std::string& sql);

  // For modules that keep side tables of their own (with SqliteStatement).
  sqlite3* handle() { return db_; }
  const std::string& path() const { return path_; }

 private:
  ColmapDatabase(sqlite3* db, std::string path);
  void Close() noexcept;
  [[noreturn]] void Fail(const std::string& what) const;
  void CheckImageExists(image_t image_id, const char* action) const;
  void CheckPairIndices(image_t a, image_t b, const IndexPairs& ab, const char* what) const;
  // `column` of two_view_geometries, or NULL while an unprepared pre-3.5 database lacks it.
  std::string TwoViewColumn(const std::string& column) const;

  sqlite3* db_ = nullptr;
  std::string path_;
  DetectedSchema schema_;
  bool prepared_for_writing_ = false;
};

}  // namespace loflat
