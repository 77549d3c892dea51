// loflat_export_weights IN OUT [--fp16] [--note TEXT]: checks that weights load into their preset
// and writes them for shipping (fp16 halves the size), keeping their metadata.
#include <iostream>

#include "common/command_line.h"
#include "model/io/model_loading.h"
#include "model/io/weights_io.h"

int main(int argc, char** argv) {
  loflat::CommandLine cl("loflat_export_weights", "IN.safetensors OUT.safetensors [options]",
                         {loflat::OptionSpec{"fp16", "", "store float tensors as fp16"},
                          loflat::OptionSpec{"note", "TEXT", "add a 'note' metadata entry"}});
  return loflat::RunTool("loflat_export_weights", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (cl.positional().size() != 2) throw loflat::UsageError("expected IN and OUT");
    const std::string& in = cl.positional()[0];
    const std::string& out = cl.positional()[1];
    loflat::LoadedModel loaded = loflat::LoadModel(in, "");  // strict: every tensor must fit
    auto metadata = loaded.report.metadata;
    metadata["config"] = loaded.model->config().name;
    metadata["exported_from"] = in;
    if (cl.Has("note")) metadata["note"] = cl.Get("note");
    loflat::SaveWeights(*loaded.model, out, metadata,
                        cl.Has("fp16") ? torch::kFloat16 : torch::kFloat32);
    std::cerr << "loflat_export_weights: " << loaded.report.loaded.size() << " tensors of '"
              << loaded.model->config().name << "' written to " << out << '\n';
    return 0;
  });
}
