#include "evaluation/depth_check.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <filesystem>
#include <opencv2/hdf.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

namespace fs = std::filesystem;

// A plane n . X = d in camera 0's frame, seen by two cameras with non-square K.
struct PlaneScene {
  Eigen::Matrix3d K0, K1;
  RelativePose T_0to1;
  Eigen::Vector3d normal = Eigen::Vector3d(0.1, -0.2, 1.0).normalized();
  double distance = 4.0;
  cv::Size size{320, 240};

  PlaneScene() {
    K0 << 300, 0, 160, 0, 330, 120, 0, 0, 1;
    K1 << 280, 0, 155, 0, 270, 125, 0, 0, 1;
    T_0to1.R =
        Eigen::AngleAxisd(0.08, Eigen::Vector3d(0.2, 1.0, 0.1).normalized()).toRotationMatrix();
    T_0to1.t = Eigen::Vector3d(-0.4, 0.05, 0.1);
  }

  // The z-depth map of a camera (K, plane n . X = d in its frame) at `scale` of the image size.
  static cv::Mat DepthMap(const Eigen::Matrix3d& K, const Eigen::Vector3d& n, double d,
                          cv::Size image, double scale) {
    const cv::Size map_size(static_cast<int>(image.width * scale),
                            static_cast<int>(image.height * scale));
    cv::Mat depth(map_size, CV_32F);
    for (int v = 0; v < map_size.height; ++v) {
      for (int u = 0; u < map_size.width; ++u) {
        // The map pixel's centre in image coordinates.
        const double x = (u + 0.5) / scale - 0.5, y = (v + 0.5) / scale - 0.5;
        const Eigen::Vector3d ray = K.inverse() * Eigen::Vector3d(x, y, 1);
        depth.at<float>(v, u) = static_cast<float>(d / n.dot(ray));
      }
    }
    return depth;
  }

  DepthView View0(double scale) const {
    return {K0, DepthMap(K0, normal, distance, size, scale), size};
  }
  // The plane in camera 1's frame: (R n) . X1 = d + (R n) . t.
  DepthView View1(double scale) const {
    const Eigen::Vector3d n1 = T_0to1.R * normal;
    return {K1, DepthMap(K1, n1, distance + n1.dot(T_0to1.t), size, scale), size};
  }
  // Where image-0 pixel (x, y) of the plane appears in image 1.
  Eigen::Vector2d Project(double x, double y) const {
    const Eigen::Vector3d ray = K0.inverse() * Eigen::Vector3d(x, y, 1);
    const Eigen::Vector3d X0 = ray * (distance / normal.dot(ray));
    const Eigen::Vector3d p = K1 * (T_0to1.R * X0 + T_0to1.t);
    return p.head<2>() / p.z();
  }
};

PointMatch Match(double x0, double y0, const Eigen::Vector2d& x1) {
  return {static_cast<float>(x0), static_cast<float>(y0), static_cast<float>(x1.x()),
          static_cast<float>(x1.y()), 1.0f};
}

TEST(DepthCheckTest, PlaneMatchesAgainstProjectedTruth) {
  const PlaneScene scene;
  for (const double scale : {1.0, 0.5}) {  // depth map at the image's and at half resolution
    DepthView view0 = scene.View0(scale), view1 = scene.View1(scale);
    // No depth in image 0's left 20 columns; an occluder (half the depth) over image 1's top rows.
    view0.depth.colRange(0, static_cast<int>(20 * scale)).setTo(0);
    view1.depth.rowRange(0, static_cast<int>(40 * scale)) *= 0.5;
    std::vector<PointMatch> matches;
    int expect_no_depth = 0, expect_occluded = 0, expect_checked = 0, expect_within = 0;
    for (int y = 10; y < 230; y += 20) {
      for (int x = 5; x < 315; x += 20) {
        const Eigen::Vector2d truth = scene.Project(x, y);
        if (truth.x() < 1 || truth.y() < 1 || truth.x() > 318 || truth.y() > 238) continue;
        if (std::abs(truth.y() - 39.5) < 2) continue;  // at the occluder's edge
        const bool good = (x + y) % 40 == 15;
        const Eigen::Vector2d end =
            truth + (good ? Eigen::Vector2d(1.5, -1.0) : Eigen::Vector2d(4.0, 3.0));  // 1.8 / 5 px
        matches.push_back(Match(x, y, end));
        if (x < 20) {
          ++expect_no_depth;
        } else if (truth.y() < 39) {
          ++expect_occluded;
        } else {
          ++expect_checked;
          expect_within += good;
        }
      }
    }
    ASSERT_GT(expect_occluded, 5);
    ASSERT_GT(expect_within, 20);
    const DepthCheck check = CheckMatchesWithDepth(matches, view0, view1, scene.T_0to1);
    EXPECT_EQ(check.matches, static_cast<int>(matches.size())) << scale;
    EXPECT_EQ(check.no_depth, expect_no_depth) << scale;
    EXPECT_EQ(check.occluded, expect_occluded) << scale;
    EXPECT_EQ(check.checked, expect_checked) << scale;
    EXPECT_EQ(check.within, expect_within) << scale;
    EXPECT_EQ(check.unverified, 0) << scale;
    EXPECT_DOUBLE_EQ(check.Share(), static_cast<double>(expect_within) / expect_checked);
  }
}

TEST(DepthCheckTest, ProjectionsOutsideImageOneAreUnverifiedButCounted) {
  const PlaneScene scene;
  const DepthView view0 = scene.View0(1.0), view1 = scene.View1(1.0);
  RelativePose far = scene.T_0to1;
  far.t.x() += 10.0;  // everything lands far right of image 1
  const std::vector<PointMatch> matches = {Match(100, 100, {50, 50}), Match(200, 120, {60, 60})};
  const DepthCheck check = CheckMatchesWithDepth(matches, view0, view1, far);
  EXPECT_EQ(check.checked, 2);
  EXPECT_EQ(check.unverified, 2);
  EXPECT_EQ(check.within, 0);
  DepthCheck sum = check;
  sum += check;
  EXPECT_EQ(sum.checked, 4);
  EXPECT_EQ(sum.matches, 4);
}

TEST(DepthCheckTest, DepthAtScalesImageCoordinatesToTheMap) {
  DepthView view;
  view.image_size = cv::Size(8, 4);
  view.depth = cv::Mat(2, 4, CV_32F);
  for (int v = 0; v < 2; ++v) {
    for (int u = 0; u < 4; ++u) view.depth.at<float>(v, u) = static_cast<float>(10 * v + u);
  }
  EXPECT_DOUBLE_EQ(DepthAt(view, 0, 0), 0.0);    // map pixel (0, 0)
  EXPECT_DOUBLE_EQ(DepthAt(view, 2.6, 0), 1.0);  // (2.6 + 0.5) / 2 - 0.5 = 1.05
  EXPECT_DOUBLE_EQ(DepthAt(view, 7, 3), 13.0);
  EXPECT_DOUBLE_EQ(DepthAt(view, 8.5, 3), 0.0);  // outside
  EXPECT_DOUBLE_EQ(DepthAt(view, -1.2, 0), 0.0);
}

class DepthFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("loflat_depth_check_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(DepthFileTest, Reads16BitMillimetresAndHdf5Metres) {
  cv::Mat millimetres(3, 4, CV_16U, cv::Scalar(0));
  millimetres.at<uint16_t>(1, 2) = 1234;
  millimetres.at<uint16_t>(2, 3) = 65535;
  const std::string pgm = (dir_ / "d.pgm").string(), png = (dir_ / "d.png").string();
  ASSERT_TRUE(cv::imwrite(pgm, millimetres));
  ASSERT_TRUE(cv::imwrite(png, millimetres));
  for (const std::string& path : {pgm, png}) {
    const cv::Mat depth = ReadDepthMap(path, 1e-3);
    ASSERT_EQ(depth.type(), CV_32F) << path;
    EXPECT_FLOAT_EQ(depth.at<float>(1, 2), 1.234f) << path;
    EXPECT_FLOAT_EQ(depth.at<float>(2, 3), 65.535f) << path;
    EXPECT_EQ(depth.at<float>(0, 0), 0.0f) << path;
  }

  cv::Mat metres(5, 6, CV_32F, cv::Scalar(2.5f));
  metres.at<float>(4, 5) = std::numeric_limits<float>::quiet_NaN();
  metres.at<float>(0, 1) = -1.0f;
  const std::string h5 = (dir_ / "d.h5").string();
  {
    const cv::Ptr<cv::hdf::HDF5> file = cv::hdf::open(h5);
    file->dswrite(metres, "depth");
    file->close();
  }
  const cv::Mat depth = ReadDepthMap(h5);
  ASSERT_EQ(depth.size(), cv::Size(6, 5));
  EXPECT_FLOAT_EQ(depth.at<float>(2, 3), 2.5f);
  EXPECT_EQ(depth.at<float>(4, 5), 0.0f);  // NaN -> unknown
  EXPECT_EQ(depth.at<float>(0, 1), 0.0f);  // negative -> unknown
  const DepthView view = LoadDepthView(Eigen::Matrix3d::Identity(), h5, 1.0, cv::Size(12, 10));
  EXPECT_DOUBLE_EQ(DepthAt(view, 11, 9), 0.0);
  EXPECT_DOUBLE_EQ(DepthAt(view, 4, 4), 2.5);
}

TEST_F(DepthFileTest, ErrorsNameTheFile) {
  const std::string missing = (dir_ / "none.h5").string();
  EXPECT_THROW(
      {
        try {
          ReadDepthMap(missing);
        } catch (const std::runtime_error& e) {
          EXPECT_NE(std::string(e.what()).find(missing + "' does not exist"), std::string::npos)
              << e.what();
          throw;
        }
      },
      std::runtime_error);
  const std::string other = (dir_ / "other.h5").string();
  {
    const cv::Ptr<cv::hdf::HDF5> file = cv::hdf::open(other);
    file->dswrite(cv::Mat(2, 2, CV_32F, cv::Scalar(1)), "range");
    file->close();
  }
  try {
    ReadDepthMap(other);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(other + "' has no HDF5 dataset 'depth'"),
              std::string::npos)
        << e.what();
  }
  const std::string colour = (dir_ / "colour.png").string();
  ASSERT_TRUE(cv::imwrite(colour, cv::Mat(4, 4, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_THROW(ReadDepthMap(colour), std::runtime_error);
  const std::string narrow = (dir_ / "narrow.png").string();
  ASSERT_TRUE(cv::imwrite(narrow, cv::Mat(48, 32, CV_16U, cv::Scalar(1000))));
  try {
    LoadDepthView(Eigen::Matrix3d::Identity(), narrow, 1e-3, cv::Size(640, 480));
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(narrow + "' (32x48) does not fit its image (640x480)"),
              std::string::npos)
        << e.what();
  }
  EXPECT_NO_THROW(LoadDepthView(Eigen::Matrix3d::Identity(), narrow, 1e-3, cv::Size(320, 480)));
}

}  // namespace
}  // namespace loflat
