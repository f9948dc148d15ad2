// depthmot-inspect: what a checkpoint holds, and how it fits an architecture.

#include <cstdio>
#include <map>
#include <string>

#include "apps/cli/cli.h"
#include "core/io/pth.h"
#include "core/shape.h"
#include "depth/models.h"

namespace {

struct Options {
  std::string path, arch;
  int64_t num_classes = 0;
};

int inspect(const Options& o) {
  using namespace depthmot;
  const std::string& path = o.path;
  const std::string& arch = o.arch;
  {
    core::io::CheckpointInfo info;
    const auto tensors = core::io::load_checkpoint(path, &info);
    int64_t numel = 0;
    for (const auto& [name, t] : tensors) numel += t.numel();
    std::printf("%s: %s, %zu tensors, %lld elements%s%s\n", path.c_str(), info.format.c_str(), tensors.size(),
                static_cast<long long>(numel),
                info.container.empty() ? "" : (", in '" + info.container + "'").c_str(),
                info.had_module_prefix ? ", 'module.' prefix stripped" : "");
    for (const auto& s : info.skipped) std::printf("skipped non-tensor entry: %s\n", s.c_str());
    for (const auto& [name, t] : tensors)
      std::printf("%-60s %-20s %s\n", name.c_str(), core::shape_str(t.sizes()).c_str(),
                  core::dtype_name(t.dtype()));
    if (arch.empty()) return 0;

    depth::Model model = depth::make_model(arch, o.num_classes);
    const nn::LoadReport report = model.module->load_state_dict(tensors, false, depth::unused_prefixes(arch));
    std::printf("\nagainst %s (%zu state_dict entries): %lld match\n", arch.c_str(),
                model.module->state_dict().size(), static_cast<long long>(report.loaded));
    for (const auto& [name, t] : tensors)
      for (const auto& p : depth::unused_prefixes(arch))
        if (name.compare(0, p.size(), p) == 0) std::printf("unused by %s: %s\n", arch.c_str(), name.c_str());
    if (report.ok()) {
      std::printf("a strict load succeeds\n");
      return 0;
    }
    std::printf("%s", report.describe().c_str());
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  depthmot::cli::Parser p(
      "depthmot-inspect", "CKPT [--arch A] [--num-classes C]",
      "Lists the tensors of CKPT (PyTorch .pth in the zip or legacy format, or safetensors): "
      "name, shape, dtype, and the non-tensor entries that were skipped. With --arch also "
      "compares the keys with that architecture: missing, unexpected and wrong-shape keys; "
      "the exit status is 0 when a strict load would succeed, 1 otherwise.");
  p.positional("CKPT", o.path, "the checkpoint").required().must_exist(depthmot::cli::PathKind::kFile);
  p.choice("--arch", o.arch, depthmot::depth::arch_names(), "compare with this architecture").no_default();
  p.option("--num-classes", o.num_classes, "C", "heatmap classes of the architecture")
      .range(1, 1000)
      .default_text("1 FairMOT, 5 DepthMOT");
  return depthmot::cli::run(argc, argv, p, [&] { return inspect(o); });
}