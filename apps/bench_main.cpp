// depthmot-bench: timings of the layers, kernels, networks, tracker and loader (apps/bench/).
#include <cstdio>
#include <exception>
#include <string>

#include "apps/bench/bench.h"

namespace {

void usage(FILE* out) {
  std::fprintf(
      out,
      "usage: depthmot-bench <command> [options]\n\n"
      "commands:\n"
      "  layers   conv / transposed-conv / DCN layers of DLA-34 and ResNet-18, forward and forward+backward\n"
      "  model    whole networks (FairMOT DLA-34, DepthMOT), forward or forward+backward, peak memory\n"
      "  tracker  association time per frame at 10 / 100 / 500 objects\n"
      "  ops      elementwise, activation and reduction kernels\n"
      "  loader   training batch loader: decode + augment time per batch, consumer wait with prefetching\n\n"
      "`depthmot-bench <command> --help` describes a command's options.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  const std::string command = argv[1];
  if (command == "--help" || command == "-h" || command == "help") {
    usage(stdout);
    return 0;
  }
  try {
    // Subcommands see their own name as argv[0].
    if (command == "layers") return depthmot::bench::bench_layers(argc - 1, argv + 1);
    if (command == "ops") return depthmot::bench::bench_ops(argc - 1, argv + 1);
    if (command == "model") return depthmot::bench::bench_model(argc - 1, argv + 1);
    if (command == "tracker") return depthmot::bench::bench_tracker(argc - 1, argv + 1);
    if (command == "loader") return depthmot::bench::bench_loader(argc - 1, argv + 1);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "depthmot-bench %s: %s\n", command.c_str(), e.what());
    return 1;
  }
  std::fprintf(stderr, "depthmot-bench: unknown command '%s'\n\n", command.c_str());
  usage(stderr);
  return 2;
}
