#include "evaluation/megadepth_pairs.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "evaluation/pose_metrics.h"
#include "tests/shared_data.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

std::string Join(const double* values, int count) {
  std::ostringstream out;
  out << std::setprecision(17);
  for (int k = 0; k < count; ++k) out << (k ? "," : "") << values[k];
  return out.str();
}

std::string RowMajor(const Eigen::Matrix3d& M) {
  const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> r = M;
  return Join(r.data(), 9);
}
std::string RowMajor(const Eigen::Matrix4d& M) {
  const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> r = M;
  return Join(r.data(), 16);
}

Eigen::Matrix4d Pose(double degrees, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(degrees * M_PI / 180.0, axis.normalized()).toRotationMatrix();
  T.topRightCorner<3, 1>() = t;
  return T;
}

// The real pair list: 1500 rows, 300 per scene file in the spec's order, consistent poses.
TEST(MegaDepthPairsTest, ReadsTheSharedPairList) {
  const fs::path tsv = testing::SharedPath("data/megadepth1500/pairs.tsv");
  if (tsv.empty()) GTEST_SKIP() << "no ../shared/data/megadepth1500/pairs.tsv";
  const std::vector<MegaDepthPair> rows = ReadMegaDepthPairs(tsv.string());
  ASSERT_EQ(rows.size(), 1500u);
  std::vector<std::string> order;
  std::map<std::string, int> counts;
  for (const MegaDepthPair& row : rows) {
    if (counts[row.scene_file]++ == 0) order.push_back(row.scene_file);
  }
  EXPECT_EQ(order, (std::vector<std::string>{"0022_0.1_0.3", "0015_0.1_0.3", "0015_0.3_0.5",
                                             "0022_0.3_0.5", "0022_0.5_0.7"}));
  for (const auto& [scene, count] : counts) EXPECT_EQ(count, 300) << scene;
  EXPECT_EQ(rows[0].line, 2);  // after the header
  EXPECT_EQ(rows[0].image0, "Undistorted_SfM/0022/images/427154679_de14c315f4_o.jpg");

  // First row against the file's own text, and T1 inv(T0) by a general 4x4 inverse.
  EXPECT_DOUBLE_EQ(rows[0].K0(0, 0), 1372.48);
  EXPECT_DOUBLE_EQ(rows[0].K1(1, 2), 426.5);
  EXPECT_DOUBLE_EQ(rows[0].T_0to1(0, 0), 0.8685632122323819);
  EXPECT_DOUBLE_EQ(rows[0].T_0to1(0, 3), -2.2895026161474483);
  EXPECT_DOUBLE_EQ(rows[0].T_0to1(2, 3), 2.640691383669556);
  const Eigen::Matrix4d direct = rows[0].T1 * rows[0].T0.inverse();
  EXPECT_LT((direct - rows[0].T_0to1).cwiseAbs().maxCoeff(), 1e-12);

  // The benchmark over a root of empty stand-in files: 806 distinct images, and every pair's
  // ground truth maps camera-0 points like the listed T_0to1 does.
  const fs::path root = fs::temp_directory_path() / ("loflat_md_root_" + std::to_string(getpid()));
  fs::remove_all(root);
  for (const MegaDepthPair& row : rows) {
    for (const std::string& image : {row.image0, row.image1}) {
      fs::create_directories((root / image).parent_path());
      std::ofstream(root / image).put('x');
    }
  }
  const PairBenchmark b = LoadMegaDepthBenchmark(tsv.string(), root.string());
  fs::remove_all(root);
  EXPECT_EQ(b.name, "megadepth1500");
  EXPECT_EQ(b.pairs.size(), 1500u);
  EXPECT_EQ(b.image_paths.size(), 806u);
  EXPECT_EQ(b.duplicate_pairs_removed, 0);
  EXPECT_EQ(b.thresholds, (std::vector<double>{5, 10, 20}));
  ASSERT_EQ(b.pair_labels.size(), 1500u);
  EXPECT_EQ(b.pair_labels[301], "0015_0.1_0.3#1");
  const Eigen::Vector3d X(0.3, -1.2, 4.0);
  for (size_t p = 0; p < rows.size(); ++p) {
    const auto [i, j] = b.pairs[p];
    EXPECT_EQ(b.cameras[i].name, rows[p].image0);
    EXPECT_EQ(b.cameras[j].name, rows[p].image1);
    const RelativePose gt = RelativeGroundTruthPose(b.cameras[i], b.cameras[j]);
    const Eigen::Vector3d expected = (rows[p].T_0to1 * X.homogeneous()).head<3>();
    ASSERT_LT((gt.R * X + gt.t - expected).norm(), 1e-9 * (1 + expected.norm())) << "pair " << p;
  }
}

class MegaDepthSyntheticTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("loflat_megadepth_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    root_ = dir_ / "MegaDepth";
    fs::create_directories(root_ / "Undistorted_SfM/0001/images");
    const cv::Mat image(12, 16, CV_8UC1, cv::Scalar(90));
    for (const char* name : {"a.jpg", "b.jpg", "c.jpg"}) {
      ASSERT_TRUE(cv::imwrite((root_ / "Undistorted_SfM/0001/images" / name).string(), image));
    }
    K_[0] << 800, 0, 320, 0, 810, 240, 0, 0, 1;
    K_[1] << 1200, 0, 400, 0, 1190, 300, 0, 0, 1;
    K_[2] << 700, 0, 8, 0, 700, 6, 0, 0, 1;
    T_[0] = Pose(10, {0, 1, 0}, {0.5, -0.2, 3.0});
    T_[1] = Pose(-25, {0.2, 1, 0.1}, {-1.0, 0.3, 2.5});
    T_[2] = Pose(40, {1, 0.2, 0.3}, {0.1, 0.1, -0.4});
    rows_ = {Row(0, 1, 0), Row(1, 2, 1), Row(0, 1, 2)};  // the last repeats the first pair
    Write();
  }
  void TearDown() override { fs::remove_all(dir_); }

  static std::string Image(int k) {
    return "Undistorted_SfM/0001/images/" + std::string(1, static_cast<char>('a' + k)) + ".jpg";
  }
  std::string Row(int a, int b, int index) const {
    return "0001_0.1_0.3\t" + std::to_string(index) + "\t" + std::to_string(a) + "\t" +
           std::to_string(b) + "\t0.25\t" + Image(a) + "\t" + Image(b) + "\t" + RowMajor(K_[a]) +
           "\t" + RowMajor(K_[b]) + "\t" + RowMajor(T_[a]) + "\t" + RowMajor(T_[b]) + "\t" +
           RowMajor(Eigen::Matrix4d(T_[b] * T_[a].inverse()));
  }
  void Write() const {
    std::ofstream out(tsv());
    out << "#scene_file\tpair_idx\tidx0\tidx1\toverlap\timage0\timage1\tK0\tK1\tT0\tT1\tT_0to1\n";
    for (const std::string& row : rows_) out << row << "\n";
  }
  std::string tsv() const { return (dir_ / "pairs.tsv").string(); }
  std::string ErrorOf() const {
    try {
      LoadMegaDepthBenchmark(tsv(), root_.string());
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "no error";
  }

  fs::path dir_, root_;
  Eigen::Matrix3d K_[3];
  Eigen::Matrix4d T_[3];
  std::vector<std::string> rows_;
};

TEST_F(MegaDepthSyntheticTest, LoadsCamerasPairsAndGroundTruth) {
  const PairBenchmark b = LoadMegaDepthBenchmark(tsv(), root_.string());
  EXPECT_FALSE(b.homography);
  EXPECT_EQ(b.name, dir_.filename().string());
  EXPECT_EQ(b.unit, "deg");
  EXPECT_EQ(b.duplicate_pairs_removed, 1);
  ASSERT_EQ(b.image_paths.size(), 3u);
  EXPECT_EQ(b.image_paths[2], (root_ / Image(2)).string());
  EXPECT_EQ(b.pairs, (std::vector<std::pair<int, int>>{{0, 1}, {1, 2}}));
  EXPECT_EQ(b.pair_labels, (std::vector<std::string>{"0001_0.1_0.3#0", "0001_0.1_0.3#1"}));
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(b.cameras[k].K.isApprox(K_[k], 1e-15));
    // World-to-camera: a world point lands where T_k puts it.
    const Eigen::Vector3d X(1.0, 2.0, 3.0);
    EXPECT_LT((b.cameras[k].R * X + b.cameras[k].t - (T_[k] * X.homogeneous()).head<3>()).norm(),
              1e-12);
  }
  // Ground-truth relative pose of pair (b, c): x_c = R x_b + t for points of camera b's frame.
  const RelativePose gt = RelativeGroundTruthPose(b.cameras[1], b.cameras[2]);
  for (const Eigen::Vector3d& X : {Eigen::Vector3d(0.2, 0.1, 5.0), Eigen::Vector3d(-3, 1, 2)}) {
    const Eigen::Vector3d x_b = (T_[1] * X.homogeneous()).head<3>();
    const Eigen::Vector3d x_c = (T_[2] * X.homogeneous()).head<3>();
    EXPECT_LT((gt.R * x_b + gt.t - x_c).norm(), 1e-12);
  }
}

TEST_F(MegaDepthSyntheticTest, RefusesACorruptRowNamingItsLine) {
  // Row 2 (file line 3) with the T_0to1 of another pair.
  rows_[1] = rows_[1].substr(0, rows_[1].rfind('\t') + 1) +
             RowMajor(Eigen::Matrix4d(T_[1] * T_[0].inverse()));
  Write();
  std::string error = ErrorOf();
  EXPECT_NE(error.find("pairs.tsv' line 3: T_0to1 differs from T1 * inv(T0)"), std::string::npos)
      << error;

  rows_[1] = "0001_0.1_0.3\t1\t1\t2";
  Write();
  error = ErrorOf();
  EXPECT_NE(error.find("line 3: expected 12 tab-separated fields, got 4"), std::string::npos)
      << error;

  rows_[1] = Row(1, 2, 1);
  rows_[2] = Row(0, 1, 2);
  const size_t k0 = rows_[2].find("\t800,");
  rows_[2].replace(k0, 5, "\t8x0,");
  Write();
  error = ErrorOf();
  EXPECT_NE(error.find("line 4: K0: '8x0' is not a finite number"), std::string::npos) << error;

  T_[2].topLeftCorner<3, 3>() *= 1.001;  // scaled: not a rotation
  rows_[1] = Row(1, 2, 1);
  rows_[2] = Row(0, 1, 2);
  Write();
  error = ErrorOf();
  EXPECT_NE(error.find("line 3: T1: the 3x3 block is not a rotation"), std::string::npos) << error;
}

TEST_F(MegaDepthSyntheticTest, RefusesAnImageListedWithTwoCameras) {
  T_[1] = Pose(-24, {0.2, 1, 0.1}, {-1.0, 0.3, 2.5});
  rows_[1] = Row(1, 2, 1);  // image b with another pose than on line 2
  Write();
  const std::string error = ErrorOf();
  EXPECT_NE(error.find("line 3: image '" + Image(1) + "' has another K or T than on line 2"),
            std::string::npos)
      << error;
}

TEST_F(MegaDepthSyntheticTest, RefusesMissingImagesNamingTheFirst) {
  fs::remove(root_ / Image(2));
  fs::remove(root_ / Image(1));
  const std::string error = ErrorOf();
  EXPECT_NE(error.find("2 of the 3 images"), std::string::npos) << error;
  EXPECT_NE(error.find("the first is '" + (root_ / Image(1)).string() + "' (line 2)"),
            std::string::npos)
      << error;
  EXPECT_THROW(LoadMegaDepthBenchmark(tsv(), (dir_ / "nowhere").string()), std::runtime_error);
  EXPECT_THROW(LoadMegaDepthBenchmark((dir_ / "none.tsv").string(), root_.string()),
               std::runtime_error);
}

}  // namespace
}  // namespace loflat
