// loflat_plot_training LOG.csv OUT.png: the training curve of a run as a picture.
#include <iostream>
#include <opencv2/imgcodecs.hpp>

#include "common/command_line.h"
#include "training/training_plot.h"

int main(int argc, char** argv) {
  loflat::CommandLine cl("loflat_plot_training", "LOG.csv OUT.png [--title TEXT]",
                         {loflat::OptionSpec{"title", "TEXT", "title line of the picture"}});
  return loflat::RunTool("loflat_plot_training", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (cl.positional().size() != 2) throw loflat::UsageError("expected LOG.csv and OUT.png");
    const loflat::TrainingLog log = loflat::ReadTrainingLog(cl.positional()[0]);
    const cv::Mat picture = loflat::PlotTrainingLog(log, cl.Get("title", cl.positional()[0]));
    if (!cv::imwrite(cl.positional()[1], picture)) {
      throw std::runtime_error("cannot write '" + cl.positional()[1] + "'");
    }
    std::cerr << "loflat_plot_training: " << log.rows.size() << " steps plotted\n";
    return 0;
  });
}
