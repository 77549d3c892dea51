#include "evaluation/turned_views.h"

#include <fstream>
#include <iomanip>
#include <stdexcept>

namespace loflat {

SceneCamera TurnCamera(const SceneCamera& camera, int quarter_turns, int width, int height) {
  if (quarter_turns < 0 || quarter_turns > 3) {
    throw std::invalid_argument("quarter turns must be 0-3, not " + std::to_string(quarter_turns));
  }
  SceneCamera turned = camera;
  // One clockwise turn moves pixels by T: (u, v) -> (h - 1 - v, u), and camera axes by M:
  // x' = -y, y' = x. P' = T K [R t] = (T K M^T) [M R | M t]; T K M^T is upper triangular for
  // a camera without skew.
  Eigen::Matrix3d axes;
  axes << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  for (int k = 0; k < quarter_turns; ++k) {
    Eigen::Matrix3d pixels;
    pixels << 0, -1, height - 1, 1, 0, 0, 0, 0, 1;
    turned.K = pixels * turned.K * axes.transpose();
    turned.R = axes * turned.R;
    turned.t = axes * turned.t;
    std::swap(width, height);
  }
  turned.width = width;
  turned.height = height;
  return turned;
}

void WriteMiddleburyCameras(const std::string& par_file, const std::vector<SceneCamera>& cameras) {
  std::ofstream out(par_file);
  if (!out) throw std::runtime_error("cannot write cameras to '" + par_file + "'");
  out << cameras.size() << '\n' << std::setprecision(17);
  for (const SceneCamera& c : cameras) {
    out << c.name;
    for (const Eigen::Matrix3d* m : {&c.K, &c.R}) {
      for (int r = 0; r < 3; ++r) {
        for (int col = 0; col < 3; ++col) out << ' ' << (*m)(r, col);
      }
    }
    out << ' ' << c.t.x() << ' ' << c.t.y() << ' ' << c.t.z() << '\n';
  }
  if (!out.flush()) throw std::runtime_error("failed writing '" + par_file + "'");
}

}  // namespace loflat
