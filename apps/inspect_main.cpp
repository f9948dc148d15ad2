// depthmot-inspect: what a checkpoint holds, and how it fits an architecture (depth/models.h).
#include <cstdio>
#include <string>

#include "apps/cli/cli.h"
#include "depth/models.h"

int main(int argc, char** argv) {
  std::string path, arch;
  int64_t num_classes = 0;
  depthmot::cli::Parser p(
      "depthmot-inspect", "CKPT [--arch A] [--num-classes C]",
      "Lists the tensors of CKPT (PyTorch .pth in the zip or legacy format, or safetensors): "
      "name, shape, dtype, and the non-tensor entries that were skipped. With --arch also "
      "compares the keys with that architecture: missing, unexpected and wrong-shape keys; "
      "the exit status is 0 when a strict load would succeed, 1 otherwise.");
  p.positional("CKPT", path, "the checkpoint").required().must_exist(depthmot::cli::PathKind::kFile);
  p.choice("--arch", arch, depthmot::depth::arch_names(), "compare with this architecture").no_default();
  p.option("--num-classes", num_classes, "C", "heatmap classes of the architecture")
      .range(1, 1000)
      .default_text("the checkpoint's");
  return depthmot::cli::run(argc, argv, p, [&] {
    return depthmot::depth::inspect_checkpoint(path, arch, num_classes, stdout) ? depthmot::cli::kExitOk
                                                                                : depthmot::cli::kExitData;
  });
}
