// depthmot-inspect: what a checkpoint holds, and how it fits an architecture.

#include <cstdio>
#include <cstring>
#include <exception>
#include <map>
#include <string>

#include "depth/models.h"
#include "core/io/pth.h"
#include "core/shape.h"

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: depthmot-inspect CKPT [--arch A] [--num-classes C]\n\n"
               "Lists the tensors of CKPT (PyTorch .pth in the zip or legacy format, or safetensors): name,\n"
               "shape, dtype, and the non-tensor entries that were skipped. With --arch (fairmot-dla34,\n"
               "depthmot-dla34) also compares the keys with that architecture: missing, unexpected and\n"
               "wrong-shape keys; the exit status is 0 when a strict load would succeed, 1 otherwise.\n"
               "  --num-classes C   heatmap classes of the architecture (default: 1 FairMOT, 5 DepthMOT)\n");
}

}  // namespace

int main(int argc, char** argv) {
  using namespace depthmot;
  std::string path, arch;
  int64_t num_classes = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      usage(stdout);
      return 0;
    } else if (a == "--arch" && i + 1 < argc) {
      arch = argv[++i];
    } else if (a == "--num-classes" && i + 1 < argc) {
      num_classes = std::atoll(argv[++i]);
    } else if (!a.empty() && a[0] != '-' && path.empty()) {
      path = a;
    } else {
      std::fprintf(stderr, "depthmot-inspect: unexpected argument '%s'\n\n", a.c_str());
      usage(stderr);
      return 2;
    }
  }
  if (path.empty()) {
    usage(stderr);
    return 2;
  }
  try {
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

    depth::Model model = depth::make_model(arch, num_classes);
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
  } catch (const std::exception& e) {
    std::fprintf(stderr, "depthmot-inspect: %s\n", e.what());
    return 1;
  }
}
