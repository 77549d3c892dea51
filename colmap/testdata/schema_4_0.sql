-- A database as COLMAP 4.0 writes it, newer than any release this tool knows: pose_priors keyed by
-- pose_prior_id with the data they belong to, and descriptors with a type column.
PRAGMA user_version = 4000000;
CREATE TABLE rigs (
  rig_id          INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  ref_sensor_id   INTEGER NOT NULL,
  ref_sensor_type INTEGER NOT NULL);
CREATE UNIQUE INDEX rig_ref_sensor_assignment ON rigs(ref_sensor_id, ref_sensor_type);
CREATE TABLE rig_sensors (
  rig_id          INTEGER NOT NULL,
  sensor_id       INTEGER NOT NULL,
  sensor_type     INTEGER NOT NULL,
  sensor_from_rig BLOB,
  FOREIGN KEY(rig_id) REFERENCES rigs(rig_id) ON DELETE CASCADE);
CREATE UNIQUE INDEX rig_sensor_assignment ON rig_sensors(sensor_id, sensor_type);
CREATE TABLE cameras (
  camera_id          INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model              INTEGER NOT NULL,
  width              INTEGER NOT NULL,
  height             INTEGER NOT NULL,
  params             BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE frames (
  frame_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  rig_id   INTEGER NOT NULL,
  FOREIGN KEY(rig_id) REFERENCES rigs(rig_id) ON DELETE CASCADE);
CREATE TABLE frame_data (
  frame_id    INTEGER NOT NULL,
  data_id     INTEGER NOT NULL,
  sensor_id   INTEGER NOT NULL,
  sensor_type INTEGER NOT NULL,
  FOREIGN KEY(frame_id) REFERENCES frames(frame_id) ON DELETE CASCADE);
CREATE UNIQUE INDEX frame_sensor_assignment ON frame_data(data_id, sensor_type);
CREATE TABLE images (
  image_id  INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name      TEXT NOT NULL UNIQUE,
  camera_id INTEGER NOT NULL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX index_name ON images(name);
CREATE TABLE pose_priors (
  pose_prior_id       INTEGER PRIMARY KEY NOT NULL,
  corr_data_id        INTEGER NOT NULL,
  corr_sensor_id      INTEGER NOT NULL,
  corr_sensor_type    INTEGER NOT NULL,
  position            BLOB,
  position_covariance BLOB,
  gravity             BLOB,
  coordinate_system   INTEGER NOT NULL);
CREATE UNIQUE INDEX pose_prior_data_assignment ON
  pose_priors(corr_data_id, corr_sensor_id, corr_sensor_type);
CREATE TABLE keypoints (
  image_id INTEGER PRIMARY KEY NOT NULL,
  rows     INTEGER NOT NULL,
  cols     INTEGER NOT NULL,
  data     BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE descriptors (
  image_id INTEGER PRIMARY KEY NOT NULL,
  type     INTEGER NOT NULL,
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
INSERT INTO cameras VALUES (2, 2, 640, 480,
  X'000000000000884000000000000074400000000000006E400000000000000000', 0);
INSERT INTO images (image_id, name, camera_id) VALUES (2, 'b.png', 2);
-- Two keypoints each, (0.5, 0.5) and (1.5, 2.5) (float32).
INSERT INTO keypoints VALUES (1, 2, 2, X'0000003F0000003F0000C03F00002040');
INSERT INTO keypoints VALUES (2, 2, 2, X'0000003F0000003F0000C03F00002040');
CREATE TABLE survey_notes (note TEXT NOT NULL);
INSERT INTO survey_notes VALUES ('written by another program; never touched');
INSERT INTO pose_priors VALUES (1, 1, 1, 0, X'000000000000F03F00000000000000400000000000000840', X'000000000000F03F00000000000000000000000000000000000000000000000000000000000000F03F00000000000000000000000000000000000000000000000000000000000000F03F', NULL, 1);
-- A stereo rig: camera 1 is its reference sensor, camera 2 sits 0.5 along x (rotation w x y z,
-- then translation); both images are the data of one frame.
INSERT INTO rigs VALUES (1, 1, 0);
INSERT INTO rig_sensors VALUES (1, 2, 0,
  X'000000000000F03F000000000000000000000000000000000000000000000000000000000000E03F00000000000000000000000000000000');
INSERT INTO frames VALUES (1, 1);
INSERT INTO frame_data VALUES (1, 1, 1, 0);
INSERT INTO frame_data VALUES (1, 2, 2, 0);
