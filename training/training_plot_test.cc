#include "training/training_plot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace loflat {
namespace {

TEST(TrainingPlot, ReadsTheLogWithEmptyValidationCellsAndDrawsIt) {
  const auto path = std::filesystem::temp_directory_path() / "loflat_plot_test.csv";
  {
    std::ofstream out(path);
    out << "step,loss,loss_coarse,loss_fine,val_precision,val_recall,val_f1,val_epe_px\n"
        << "1,5.0,3.0,2.0,,,,\n"
        << "2,4.0,2.5,1.5,0.5,0.25,0.3333,1.5\n"
        << "3,3.5,2.2,1.3,,,,\n";
  }
  const TrainingLog log = ReadTrainingLog(path.string());
  ASSERT_EQ(log.rows.size(), 3u);
  EXPECT_EQ(log.Series("loss").size(), 3u);
  const auto val = log.Series("val_recall");
  ASSERT_EQ(val.size(), 1u);
  EXPECT_EQ(val[0], cv::Point2d(2, 0.25));
  EXPECT_THROW(log.Series("nope"), std::runtime_error);
  const cv::Mat picture = PlotTrainingLog(log, "test");
  EXPECT_EQ(picture.type(), CV_8UC3);
  EXPECT_LT(cv::mean(picture)[0], 254.0);  // something was drawn on the white canvas

  std::ofstream(path) << "step,loss\n1,abc\n";
  EXPECT_THROW(ReadTrainingLog(path.string()), std::runtime_error);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace loflat
