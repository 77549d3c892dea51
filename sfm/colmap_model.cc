#include "sfm/colmap_model.h"

#include "colmap/camera_models.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <type_traits>

namespace loflat {
namespace {

namespace fs = std::filesystem;

// The COLMAP 3.8 camera model table lives in colmap/camera_models.h; null for an unknown id.
const CameraModelInfo* FindModel(int model_id) {
  for (const CameraModelInfo& info : CameraModels()) {
    if (info.id == model_id) return &info;
  }
  return nullptr;
}

// --- binary I/O -----------------------------------------------------------------------------

// Reads little-endian PODs from a file, reporting the file and the record on truncation.
class BinaryReader {
 public:
  explicit BinaryReader(const std::string& path) : path_(path), in_(path, std::ios::binary) {
    if (!in_) throw std::runtime_error("cannot open '" + path + "'");
    in_.seekg(0, std::ios::end);
    size_ = static_cast<uint64_t>(in_.tellg());
    in_.seekg(0, std::ios::beg);
  }

  template <typename T>
  T Read(const char* what) {
    static_assert(std::is_trivially_copyable_v<T>);
    T value;
    in_.read(reinterpret_cast<char*>(&value), sizeof(T));
    if (!in_) Fail(std::string("truncated while reading ") + what);
    return value;
  }

  std::string ReadString(const char* what) {
    std::string s;
    for (char c; in_.get(c);) {
      if (c == '\0') return s;
      s.push_back(c);
    }
    Fail(std::string("truncated while reading ") + what + " (no NUL terminator)");
  }

  // A count of records of at least `min_record_bytes` each cannot exceed what is left.
  uint64_t ReadCount(const char* what, uint64_t min_record_bytes) {
    const uint64_t count = Read<uint64_t>(what);
    const uint64_t left = size_ - static_cast<uint64_t>(in_.tellg());
    if (min_record_bytes > 0 && count > left / min_record_bytes) {
      Fail(std::string("bad count: ") + what + " = " + std::to_string(count) + " but only " +
           std::to_string(left) + " bytes follow");
    }
    return count;
  }

  void ExpectEnd() {
    if (in_.peek() != std::char_traits<char>::eof()) {
      Fail(std::to_string(size_ - static_cast<uint64_t>(in_.tellg())) +
           " unexpected bytes after the last record");
    }
  }

  [[noreturn]] void Fail(const std::string& message) const {
    throw std::runtime_error("'" + path_ + "': " + message);
  }

 private:
  std::string path_;
  std::ifstream in_;
  uint64_t size_ = 0;
};

class BinaryWriter {
 public:
  explicit BinaryWriter(const std::string& path) : path_(path), out_(path, std::ios::binary) {
    if (!out_) throw std::runtime_error("cannot write '" + path + "'");
  }
  template <typename T>
  void Write(const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.write(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void WriteString(const std::string& s) { out_.write(s.c_str(), s.size() + 1); }
  void Close() {
    out_.close();
    if (!out_) throw std::runtime_error("error writing '" + path_ + "'");
  }

 private:
  std::string path_;
  std::ofstream out_;
};

void CheckCamera(const ModelCamera& camera, const std::string& where) {
  const CameraModelInfo* info = FindModel(camera.model_id);
  if (info == nullptr) {
    throw std::invalid_argument(where + ": camera " + std::to_string(camera.camera_id) +
                                " has unknown camera model id " + std::to_string(camera.model_id));
  }
  if (static_cast<int>(camera.params.size()) != static_cast<int>(info->num_params())) {
    throw std::invalid_argument(where + ": camera " + std::to_string(camera.camera_id) + " (" +
                                info->name + ") has " + std::to_string(camera.params.size()) +
                                " parameters, expected " +
                                std::to_string(static_cast<int>(info->num_params())));
  }
}

std::map<uint32_t, ModelCamera> ReadCamerasBinary(const std::string& path) {
  BinaryReader in(path);
  // camera_id, model_id, width, height: 24 bytes at least.
  const uint64_t n = in.ReadCount("the number of cameras", 24);
  std::map<uint32_t, ModelCamera> cameras;
  for (uint64_t i = 0; i < n; ++i) {
    ModelCamera camera;
    camera.camera_id = in.Read<uint32_t>("a camera id");
    camera.model_id = in.Read<int32_t>("a camera model id");
    const CameraModelInfo* info = FindModel(camera.model_id);
    if (info == nullptr) {
      in.Fail("camera " + std::to_string(camera.camera_id) + " has unknown camera model id " +
              std::to_string(camera.model_id));
    }
    camera.model_name = info->name;
    camera.width = in.Read<uint64_t>("a camera width");
    camera.height = in.Read<uint64_t>("a camera height");
    for (int p = 0; p < static_cast<int>(info->num_params()); ++p) {
      camera.params.push_back(in.Read<double>("camera parameters"));
    }
    if (!cameras.emplace(camera.camera_id, camera).second) {
      in.Fail("duplicate camera id " + std::to_string(camera.camera_id));
    }
  }
  in.ExpectEnd();
  return cameras;
}

std::map<uint32_t, ModelImage> ReadImagesBinary(const std::string& path) {
  BinaryReader in(path);
  // id, q, t, camera id, empty name, point count: 4 + 56 + 4 + 1 + 8 bytes at least.
  const uint64_t n = in.ReadCount("the number of images", 73);
  std::map<uint32_t, ModelImage> images;
  for (uint64_t i = 0; i < n; ++i) {
    ModelImage image;
    image.image_id = in.Read<uint32_t>("an image id");
    double q[4], t[3];
    for (double& v : q) v = in.Read<double>("an image rotation");
    for (double& v : t) v = in.Read<double>("an image translation");
    image.q = Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
    image.t = Eigen::Vector3d(t[0], t[1], t[2]);
    image.camera_id = in.Read<uint32_t>("an image camera id");
    image.name = in.ReadString("an image name");
    const uint64_t num_points = in.ReadCount("the number of 2D points of an image", 24);
    image.points2D.reserve(num_points);
    image.point3D_ids.reserve(num_points);
    for (uint64_t p = 0; p < num_points; ++p) {
      const double x = in.Read<double>("a 2D point");
      const double y = in.Read<double>("a 2D point");
      image.points2D.emplace_back(x, y);
      image.point3D_ids.push_back(in.Read<uint64_t>("a 2D point's 3D point id"));
    }
    if (!images.emplace(image.image_id, std::move(image)).second) {
      in.Fail("duplicate image id");
    }
  }
  in.ExpectEnd();
  return images;
}

std::map<uint64_t, ModelPoint3D> ReadPointsBinary(const std::string& path) {
  BinaryReader in(path);
  // id, xyz, rgb, error, track length: 8 + 24 + 3 + 8 + 8 bytes at least.
  const uint64_t n = in.ReadCount("the number of 3D points", 51);
  std::map<uint64_t, ModelPoint3D> points;
  for (uint64_t i = 0; i < n; ++i) {
    ModelPoint3D point;
    point.id = in.Read<uint64_t>("a 3D point id");
    for (int k = 0; k < 3; ++k) point.xyz[k] = in.Read<double>("a 3D point position");
    for (int k = 0; k < 3; ++k) point.rgb[k] = in.Read<uint8_t>("a 3D point colour");
    point.error = in.Read<double>("a 3D point error");
    const uint64_t track_length = in.ReadCount("a track length", 8);
    point.track.reserve(track_length);
    for (uint64_t k = 0; k < track_length; ++k) {
      const uint32_t image_id = in.Read<uint32_t>("a track element");
      const uint32_t point2D_idx = in.Read<uint32_t>("a track element");
      point.track.emplace_back(image_id, point2D_idx);
    }
    if (!points.emplace(point.id, std::move(point)).second) in.Fail("duplicate 3D point id");
  }
  in.ExpectEnd();
  return points;
}

// --- text I/O -------------------------------------------------------------------------------

class TextLines {
 public:
  explicit TextLines(const std::string& path) : path_(path), in_(path) {
    if (!in_) throw std::runtime_error("cannot open '" + path + "'");
  }
  // Next line that is neither empty nor a comment.
  bool NextData(std::string* line) {
    while (Next(line)) {
      const size_t first = line->find_first_not_of(" \t\r");
      if (first != std::string::npos && (*line)[first] != '#') return true;
    }
    return false;
  }
  // The very next line, whatever it holds (the points line of an image may be empty).
  bool Next(std::string* line) {
    if (!std::getline(in_, *line)) return false;
    ++line_number_;
    if (!line->empty() && line->back() == '\r') line->pop_back();
    return true;
  }
  [[noreturn]] void Fail(const std::string& message) const {
    throw std::runtime_error(path_ + ":" + std::to_string(line_number_) + ": " + message);
  }
  template <typename T>
  T Parse(const std::string& word, const char* what) const {
    const char* begin = word.c_str();
    char* end = nullptr;
    errno = 0;
    T value{};
    if constexpr (std::is_floating_point_v<T>) {
      value = std::strtod(begin, &end);
    } else if constexpr (std::is_signed_v<T>) {
      const long long v = std::strtoll(begin, &end, 10);
      if (v < std::numeric_limits<T>::min() || v > std::numeric_limits<T>::max()) errno = ERANGE;
      value = static_cast<T>(v);
    } else {
      if (word.find('-') != std::string::npos) errno = ERANGE;
      const unsigned long long v = std::strtoull(begin, &end, 10);
      if (v > std::numeric_limits<T>::max()) errno = ERANGE;
      value = static_cast<T>(v);
    }
    if (end == begin || *end != '\0' || errno == ERANGE) {
      Fail(std::string("expected ") + what + ", got '" + word + "'");
    }
    return value;
  }

 private:
  std::string path_;
  std::ifstream in_;
  int line_number_ = 0;
};

std::vector<std::string> Words(const std::string& line) {
  std::istringstream stream(line);
  std::vector<std::string> words;
  for (std::string w; stream >> w;) words.push_back(w);
  return words;
}

std::map<uint32_t, ModelCamera> ReadCamerasText(const std::string& path) {
  TextLines in(path);
  std::map<uint32_t, ModelCamera> cameras;
  for (std::string line; in.NextData(&line);) {
    const std::vector<std::string> w = Words(line);
    if (w.size() < 4) in.Fail("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...");
    ModelCamera camera;
    camera.camera_id = in.Parse<uint32_t>(w[0], "a camera id");
    camera.model_name = w[1];
    const auto* info = [&]() -> const CameraModelInfo* {
      for (const CameraModelInfo& m : CameraModels()) {
        if (camera.model_name == m.name) return &m;
      }
      return nullptr;
    }();
    if (info == nullptr) in.Fail("unknown camera model '" + camera.model_name + "'");
    camera.model_id = info->id;
    camera.width = in.Parse<uint64_t>(w[2], "a width");
    camera.height = in.Parse<uint64_t>(w[3], "a height");
    if (static_cast<int>(w.size()) - 4 != static_cast<int>(info->num_params())) {
      in.Fail(camera.model_name + " needs " + std::to_string(static_cast<int>(info->num_params())) +
              " parameters, got " + std::to_string(w.size() - 4));
    }
    for (size_t k = 4; k < w.size(); ++k)
      camera.params.push_back(in.Parse<double>(w[k], "a parameter"));
    if (!cameras.emplace(camera.camera_id, camera).second) in.Fail("duplicate camera id");
  }
  return cameras;
}

std::map<uint32_t, ModelImage> ReadImagesText(const std::string& path) {
  TextLines in(path);
  std::map<uint32_t, ModelImage> images;
  for (std::string line; in.NextData(&line);) {
    // The name may contain spaces: it is everything after the ninth field.
    std::istringstream stream(line);
    std::vector<std::string> w(9);
    for (std::string& word : w) {
      if (!(stream >> word)) in.Fail("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    }
    std::string name;
    std::getline(stream >> std::ws, name);
    while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.pop_back();
    if (name.empty()) in.Fail("image without a name");
    ModelImage image;
    image.image_id = in.Parse<uint32_t>(w[0], "an image id");
    image.q = Eigen::Quaterniond(in.Parse<double>(w[1], "QW"), in.Parse<double>(w[2], "QX"),
                                 in.Parse<double>(w[3], "QY"), in.Parse<double>(w[4], "QZ"));
    image.t = Eigen::Vector3d(in.Parse<double>(w[5], "TX"), in.Parse<double>(w[6], "TY"),
                              in.Parse<double>(w[7], "TZ"));
    image.camera_id = in.Parse<uint32_t>(w[8], "a camera id");
    image.name = name;
    std::string points_line;
    if (!in.Next(&points_line)) in.Fail("truncated: image " + name + " has no points line");
    const std::vector<std::string> p = Words(points_line);
    if (p.size() % 3 != 0) in.Fail("expected X Y POINT3D_ID triples");
    for (size_t k = 0; k < p.size(); k += 3) {
      image.points2D.emplace_back(in.Parse<double>(p[k], "X"), in.Parse<double>(p[k + 1], "Y"));
      image.point3D_ids.push_back(p[k + 2] == "-1" ? kInvalidPoint3DId
                                                   : in.Parse<uint64_t>(p[k + 2], "a 3D point id"));
    }
    if (!images.emplace(image.image_id, std::move(image)).second) in.Fail("duplicate image id");
  }
  return images;
}

std::map<uint64_t, ModelPoint3D> ReadPointsText(const std::string& path) {
  TextLines in(path);
  std::map<uint64_t, ModelPoint3D> points;
  for (std::string line; in.NextData(&line);) {
    const std::vector<std::string> w = Words(line);
    if (w.size() < 8 || (w.size() - 8) % 2 != 0) {
      in.Fail("expected POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...");
    }
    ModelPoint3D point;
    point.id = in.Parse<uint64_t>(w[0], "a 3D point id");
    for (int k = 0; k < 3; ++k) point.xyz[k] = in.Parse<double>(w[1 + k], "a coordinate");
    for (int k = 0; k < 3; ++k) {
      const int c = in.Parse<int>(w[4 + k], "a colour");
      if (c < 0 || c > 255) in.Fail("colour out of range: " + w[4 + k]);
      point.rgb[k] = static_cast<uint8_t>(c);
    }
    point.error = in.Parse<double>(w[7], "an error");
    for (size_t k = 8; k < w.size(); k += 2) {
      point.track.emplace_back(in.Parse<uint32_t>(w[k], "an image id"),
                               in.Parse<uint32_t>(w[k + 1], "a point2D index"));
    }
    if (!points.emplace(point.id, std::move(point)).second) in.Fail("duplicate 3D point id");
  }
  return points;
}

// Cross-references: images name known cameras, tracks name known images and valid 2D points.
void CheckConsistency(const ColmapModel& model, const std::string& images_file,
                      const std::string& points_file) {
  for (const auto& [id, image] : model.images) {
    if (model.cameras.count(image.camera_id) == 0) {
      throw std::runtime_error("'" + images_file + "': image " + std::to_string(id) +
                               " refers to camera " + std::to_string(image.camera_id) +
                               ", which is not in the model");
    }
  }
  for (const auto& [id, point] : model.points) {
    for (const auto& [image_id, point2D_idx] : point.track) {
      const auto image = model.images.find(image_id);
      if (image == model.images.end() || point2D_idx >= image->second.points2D.size()) {
        throw std::runtime_error("'" + points_file + "': track of point " + std::to_string(id) +
                                 " refers to image " + std::to_string(image_id) + " point " +
                                 std::to_string(point2D_idx) + ", which is not in the model");
      }
    }
  }
}

void CreateDir(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    throw std::runtime_error("cannot create model folder '" + dir + "': " + ec.message());
  }
}

std::ofstream OpenText(const std::string& path) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write '" + path + "'");
  out.precision(17);  // round-trips doubles
  return out;
}

void CloseText(std::ofstream& out, const std::string& path) {
  out.close();
  if (!out) throw std::runtime_error("error writing '" + path + "'");
}

double MeanTrackLength(const ColmapModel& model) {
  size_t observations = 0;
  for (const auto& [id, point] : model.points) observations += point.track.size();
  return model.points.empty() ? 0.0 : static_cast<double>(observations) / model.points.size();
}

}  // namespace

std::string CameraModelName(int model_id) {
  const CameraModelInfo* info = FindModel(model_id);
  if (info == nullptr) {
    throw std::invalid_argument("unknown camera model id " + std::to_string(model_id));
  }
  return info->name;
}

int CameraModelId(const std::string& model_name) {
  for (const CameraModelInfo& info : CameraModels()) {
    if (model_name == info.name) return info.id;
  }
  throw std::invalid_argument("unknown camera model '" + model_name + "'");
}

int CameraModelNumParams(int model_id) {
  const CameraModelInfo* info = FindModel(model_id);
  if (info == nullptr) {
    throw std::invalid_argument("unknown camera model id " + std::to_string(model_id));
  }
  return static_cast<int>(info->num_params());
}

bool CanProjectWithCameraModel(int model_id) {
  return model_id >= 0 && model_id <= 4;
}

Eigen::Vector2d ProjectToPixel(const ModelCamera& camera, const Eigen::Vector3d& x_cam) {
  CheckCamera(camera, "ProjectToPixel");
  const std::vector<double>& p = camera.params;
  const double u = x_cam.x() / x_cam.z(), v = x_cam.y() / x_cam.z();
  const double r2 = u * u + v * v;
  double fx, fy, cx, cy, du = 0.0, dv = 0.0;
  switch (camera.model_id) {
    case 0:  // SIMPLE_PINHOLE: f, cx, cy
      fx = fy = p[0], cx = p[1], cy = p[2];
      break;
    case 1:  // PINHOLE: fx, fy, cx, cy
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      break;
    case 2: {  // SIMPLE_RADIAL: f, cx, cy, k
      fx = fy = p[0], cx = p[1], cy = p[2];
      du = u * p[3] * r2, dv = v * p[3] * r2;
      break;
    }
    case 3: {  // RADIAL: f, cx, cy, k1, k2
      fx = fy = p[0], cx = p[1], cy = p[2];
      const double radial = p[3] * r2 + p[4] * r2 * r2;
      du = u * radial, dv = v * radial;
      break;
    }
    case 4: {  // OPENCV: fx, fy, cx, cy, k1, k2, p1, p2
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      const double k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7];
      const double radial = k1 * r2 + k2 * r2 * r2;
      du = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u);
      dv = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v);
      break;
    }
    default:
      throw std::invalid_argument("ProjectToPixel: camera model " + camera.model_name +
                                  " is not supported (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, "
                                  "RADIAL and OPENCV are)");
  }
  return {fx * (u + du) + cx, fy * (v + dv) + cy};
}

ColmapModel ReadColmapModel(const std::string& dir) {
  const fs::path root(dir);
  if (!fs::is_directory(root))
    throw std::runtime_error("model folder '" + dir + "' does not exist");
  const bool binary = fs::exists(root / "cameras.bin");
  const std::string ext = binary ? ".bin" : ".txt";
  const std::string cameras_file = (root / ("cameras" + ext)).string();
  const std::string images_file = (root / ("images" + ext)).string();
  const std::string points_file = (root / ("points3D" + ext)).string();
  for (const std::string& file : {cameras_file, images_file, points_file}) {
    if (!fs::exists(file)) {
      throw std::runtime_error("'" + file + "' does not exist" +
                               (binary ? "" : " (and there is no cameras.bin either)"));
    }
  }
  ColmapModel model;
  if (binary) {
    model.cameras = ReadCamerasBinary(cameras_file);
    model.images = ReadImagesBinary(images_file);
    model.points = ReadPointsBinary(points_file);
  } else {
    model.cameras = ReadCamerasText(cameras_file);
    model.images = ReadImagesText(images_file);
    model.points = ReadPointsText(points_file);
  }
  CheckConsistency(model, images_file, points_file);
  return model;
}

void WriteColmapModelText(const ColmapModel& model, const std::string& dir) {
  CreateDir(dir);
  for (const auto& [id, camera] : model.cameras) CheckCamera(camera, dir);
  const std::string cameras_file = (fs::path(dir) / "cameras.txt").string();
  std::ofstream cameras = OpenText(cameras_file);
  cameras << "# Camera list with one line of data per camera:\n"
          << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
          << "# Number of cameras: " << model.cameras.size() << "\n";
  for (const auto& [id, camera] : model.cameras) {
    cameras << id << " " << CameraModelName(camera.model_id) << " " << camera.width << " "
            << camera.height;
    for (const double p : camera.params) cameras << " " << p;
    cameras << "\n";
  }
  CloseText(cameras, cameras_file);

  size_t observations = 0;
  for (const auto& [id, point] : model.points) observations += point.track.size();
  const std::string images_file = (fs::path(dir) / "images.txt").string();
  std::ofstream images = OpenText(images_file);
  images << "# Image list with two lines of data per image:\n"
         << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
         << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
         << "# Number of images: " << model.images.size() << ", mean observations per image: "
         << (model.images.empty() ? 0.0 : static_cast<double>(observations) / model.images.size())
         << "\n";
  for (const auto& [id, image] : model.images) {
    if (image.points2D.size() != image.point3D_ids.size()) {
      throw std::invalid_argument("image " + image.name +
                                  ": points2D and point3D_ids differ in size");
    }
    const Eigen::Quaterniond q = image.q.normalized();
    images << id << " " << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << " "
           << image.t.x() << " " << image.t.y() << " " << image.t.z() << " " << image.camera_id
           << " " << image.name << "\n";
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      if (k > 0) images << " ";
      images << image.points2D[k].x() << " " << image.points2D[k].y() << " ";
      if (image.point3D_ids[k] == kInvalidPoint3DId) {
        images << -1;
      } else {
        images << image.point3D_ids[k];
      }
    }
    images << "\n";
  }
  CloseText(images, images_file);

  const std::string points_file = (fs::path(dir) / "points3D.txt").string();
  std::ofstream points = OpenText(points_file);
  points << "# 3D point list with one line of data per point:\n"
         << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
         << "# Number of points: " << model.points.size()
         << ", mean track length: " << MeanTrackLength(model) << "\n";
  for (const auto& [id, point] : model.points) {
    points << id << " " << point.xyz.x() << " " << point.xyz.y() << " " << point.xyz.z() << " "
           << int{point.rgb[0]} << " " << int{point.rgb[1]} << " " << int{point.rgb[2]} << " "
           << point.error;
    for (const auto& [image_id, point2D_idx] : point.track) {
      points << " " << image_id << " " << point2D_idx;
    }
    points << "\n";
  }
  CloseText(points, points_file);
}

void WriteColmapModelBinary(const ColmapModel& model, const std::string& dir) {
  CreateDir(dir);
  for (const auto& [id, camera] : model.cameras) CheckCamera(camera, dir);
  {
    BinaryWriter out((fs::path(dir) / "cameras.bin").string());
    out.Write<uint64_t>(model.cameras.size());
    for (const auto& [id, camera] : model.cameras) {
      out.Write<uint32_t>(id);
      out.Write<int32_t>(camera.model_id);
      out.Write<uint64_t>(camera.width);
      out.Write<uint64_t>(camera.height);
      for (const double p : camera.params) out.Write<double>(p);
    }
    out.Close();
  }
  {
    BinaryWriter out((fs::path(dir) / "images.bin").string());
    out.Write<uint64_t>(model.images.size());
    for (const auto& [id, image] : model.images) {
      if (image.points2D.size() != image.point3D_ids.size()) {
        throw std::invalid_argument("image " + image.name +
                                    ": points2D and point3D_ids differ in size");
      }
      const Eigen::Quaterniond q = image.q.normalized();
      out.Write<uint32_t>(id);
      for (const double v : {q.w(), q.x(), q.y(), q.z()}) out.Write<double>(v);
      for (int k = 0; k < 3; ++k) out.Write<double>(image.t[k]);
      out.Write<uint32_t>(image.camera_id);
      out.WriteString(image.name);
      out.Write<uint64_t>(image.points2D.size());
      for (size_t k = 0; k < image.points2D.size(); ++k) {
        out.Write<double>(image.points2D[k].x());
        out.Write<double>(image.points2D[k].y());
        out.Write<uint64_t>(image.point3D_ids[k]);
      }
    }
    out.Close();
  }
  {
    BinaryWriter out((fs::path(dir) / "points3D.bin").string());
    out.Write<uint64_t>(model.points.size());
    for (const auto& [id, point] : model.points) {
      out.Write<uint64_t>(id);
      for (int k = 0; k < 3; ++k) out.Write<double>(point.xyz[k]);
      for (int k = 0; k < 3; ++k) out.Write<uint8_t>(point.rgb[k]);
      out.Write<double>(point.error);
      out.Write<uint64_t>(point.track.size());
      for (const auto& [image_id, point2D_idx] : point.track) {
        out.Write<uint32_t>(image_id);
        out.Write<uint32_t>(point2D_idx);
      }
    }
    out.Close();
  }
}

std::vector<std::string> ListModels(const std::string& sparse_dir) {
  if (!fs::is_directory(sparse_dir)) {
    throw std::runtime_error("sparse folder '" + sparse_dir + "' does not exist");
  }
  std::vector<std::pair<unsigned long long, std::string>> found;
  for (const fs::directory_entry& entry : fs::directory_iterator(sparse_dir)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_directory() || name.empty() ||
        !std::all_of(name.begin(), name.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      continue;
    }
    if (!fs::exists(entry.path() / "cameras.bin") && !fs::exists(entry.path() / "cameras.txt")) {
      continue;
    }
    found.emplace_back(std::stoull(name), entry.path().string());
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> models;
  for (auto& [number, path] : found) models.push_back(std::move(path));
  return models;
}

ColmapModel ModelFromSceneCameras(const std::vector<SceneCamera>& cameras) {
  ColmapModel model;
  uint32_t id = 1;
  for (const SceneCamera& scene : cameras) {
    const Eigen::Matrix3d& K = scene.K;
    if (scene.width <= 0 || scene.height <= 0) {
      throw std::invalid_argument("camera of " + scene.name +
                                  " has no image size: set width and height first");
    }
    if (std::abs(K(0, 1)) > 1e-9 * std::abs(K(0, 0))) {
      throw std::invalid_argument("camera of " + scene.name +
                                  " has a skewed K, which PINHOLE cannot represent");
    }
    ModelCamera camera;
    camera.camera_id = id;
    camera.model_id = 1;
    camera.model_name = "PINHOLE";
    camera.width = static_cast<uint64_t>(scene.width);
    camera.height = static_cast<uint64_t>(scene.height);
    camera.params = {K(0, 0), K(1, 1), K(0, 2) + 0.5, K(1, 2) + 0.5};
    model.cameras.emplace(id, camera);
    ModelImage image;
    image.image_id = id;
    // Keep the camera centre exact when R is a rotation only to a few digits (Strecha files).
    const Eigen::Vector3d centre = -(scene.R.inverse() * scene.t);
    image.q = Eigen::Quaterniond(scene.R).normalized();
    image.t = -(image.R() * centre);
    image.camera_id = id;
    image.name = scene.name;
    model.images.emplace(id, image);
    ++id;
  }
  return model;
}

std::vector<SceneCamera> SceneCamerasFromModel(const ColmapModel& model) {
  std::vector<SceneCamera> cameras;
  for (const auto& [id, image] : model.images) {
    const auto found = model.cameras.find(image.camera_id);
    if (found == model.cameras.end()) {
      throw std::invalid_argument("image " + image.name + " refers to a missing camera");
    }
    const ModelCamera& camera = found->second;
    CheckCamera(camera, "SceneCamerasFromModel");
    const std::vector<double>& p = camera.params;
    // The pinhole part: (f, cx, cy, ...) or (fx, fy, cx, cy, ...).
    const bool single_focal = camera.model_id == 0 || camera.model_id == 2 ||
                              camera.model_id == 3 || camera.model_id == 8 || camera.model_id == 9;
    const double fx = p[0], fy = single_focal ? p[0] : p[1];
    const double cx = single_focal ? p[1] : p[2], cy = single_focal ? p[2] : p[3];
    SceneCamera scene;
    scene.name = image.name;
    scene.image_path = image.name;
    scene.K << fx, 0, cx - 0.5, 0, fy, cy - 0.5, 0, 0, 1;
    scene.R = image.R();
    scene.t = image.t;
    scene.width = static_cast<int>(camera.width);
    scene.height = static_cast<int>(camera.height);
    cameras.push_back(scene);
  }
  std::sort(cameras.begin(), cameras.end(),
            [](const SceneCamera& a, const SceneCamera& b) { return a.name < b.name; });
  return cameras;
}

}  // namespace loflat
