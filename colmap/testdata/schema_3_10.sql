-- A database as COLMAP 3.10 writes it: images without the prior columns and a pose_priors
-- table without position_covariance; one camera, two images with keypoints, a pose prior and a
-- table of another program that must stay as they are.
PRAGMA user_version = 3900;
CREATE TABLE cameras (
  camera_id          INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model              INTEGER NOT NULL,
  width              INTEGER NOT NULL,
  height             INTEGER NOT NULL,
  params             BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE images (
  image_id  INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name      TEXT NOT NULL UNIQUE,
  camera_id INTEGER NOT NULL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX index_name ON images(name);
CREATE TABLE pose_priors (
  image_id          INTEGER PRIMARY KEY NOT NULL,
  position          BLOB,
  coordinate_system INTEGER NOT NULL,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE keypoints (
  image_id INTEGER PRIMARY KEY NOT NULL,
  rows     INTEGER NOT NULL,
  cols     INTEGER NOT NULL,
  data     BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE descriptors (
  image_id INTEGER PRIMARY KEY NOT NULL,
  rows     INTEGER NOT NULL,
  cols     INTEGER NOT NULL,
  data     BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE matches (
  pair_id INTEGER PRIMARY KEY NOT NULL,
  rows    INTEGER NOT NULL,
  cols    INTEGER NOT NULL,
  data    BLOB);
CREATE TABLE two_view_geometries (
  pair_id INTEGER PRIMARY KEY NOT NULL,
  rows    INTEGER NOT NULL,
  cols    INTEGER NOT NULL,
  data    BLOB,
  config  INTEGER NOT NULL,
  F       BLOB,
  E       BLOB,
  H       BLOB,
  qvec    BLOB,
  tvec    BLOB);
-- f = 768, cx = 320, cy = 240, k = 0 (float64, little-endian).
INSERT INTO cameras VALUES (1, 2, 640, 480,
  X'000000000000884000000000000074400000000000006E400000000000000000', 0);
INSERT INTO images (image_id, name, camera_id) VALUES (1, 'a.png', 1);
INSERT INTO images (image_id, name, camera_id) VALUES (2, 'b.png', 1);
-- Two keypoints each, (0.5, 0.5) and (1.5, 2.5) (float32).
INSERT INTO keypoints VALUES (1, 2, 2, X'0000003F0000003F0000C03F00002040');
INSERT INTO keypoints VALUES (2, 2, 2, X'0000003F0000003F0000C03F00002040');
CREATE TABLE survey_notes (note TEXT NOT NULL);
INSERT INTO survey_notes VALUES ('written by another program; never touched');
-- Image 1 at (1, 2, 3) in coordinate system 1 (WGS84).
INSERT INTO pose_priors VALUES (1, X'000000000000F03F00000000000000400000000000000840', 1);
