// depthmot-bench: timings of the layers, kernels, networks, tracker and loader (apps/bench/).
#include <ostream>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "apps/cli/cli.h"

using namespace depthmot;

namespace {

// The subcommand `name`: its parser from the library's help text and option declarations, then its run.
template <class Options>
cli::Command command(const std::string& name, const std::string& summary, bench::CommandHelp (*help)(),
                     void (*declare)(cli::Parser&, Options&), int (*run)(const Options&)) {
  return {name, summary, [=](const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
            Options o;
            const bench::CommandHelp h = help();
            cli::Parser p("depthmot-bench " + name, h.usage, h.description);
            declare(p, o);
            return cli::run(
                args, p, [&] { return run(o); }, out, err);
          }};
}

}  // namespace

int main(int argc, char** argv) {
  return cli::run_commands(
      argc, argv, "depthmot-bench",
      "Timings of depthmot's layers, kernels, networks, tracker and batch loader.",
      {command("layers",
               "conv / transposed-conv / DCN layers of DLA-34 and ResNet-18, forward and forward+backward",
               bench::layers_help, bench::declare_layers_options, bench::run_layers),
       command("model", "whole networks (FairMOT DLA-34, DepthMOT), forward or forward+backward, peak memory",
               bench::model_help, bench::declare_model_options, bench::run_model),
       command("tracker", "association time per frame at 10 / 100 / 500 objects", bench::tracker_help,
               bench::declare_tracker_options, bench::run_tracker),
       command("ops", "elementwise, activation and reduction kernels", bench::ops_help,
               bench::declare_ops_options, bench::run_ops),
       command("loader",
               "training batch loader: decode + augment time per batch, consumer wait with prefetching",
               bench::loader_help, bench::declare_loader_options, bench::run_loader),
       command("allreduce",
               "the gradient sum of data-parallel training over message sizes (under mpirun -np K)",
               bench::allreduce_help, bench::declare_allreduce_options, bench::run_allreduce)});
}
