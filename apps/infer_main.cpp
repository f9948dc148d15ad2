// depthmot-infer: one image through a FairMOT / DepthMOT network, every raw output dumped to safetensors.

#include <omp.h>

#include <cstdio>
#include <map>
#include <string>

#include "apps/cli/cli.h"
#include "apps/pipeline/preprocess.h"
#include "core/io/safetensors.h"
#include "depth/models.h"

namespace {

struct Options {
  std::string arch, weights, image, prev_image, dump;
  int64_t num_classes = 0, width = 0, height = 0;
  int threads = 0;
  bool letterbox = false, strict = true;
};

void declare(depthmot::cli::Parser& p, Options& o) {
  using depthmot::cli::PathKind;
  p.choice("--arch", o.arch, depthmot::depth::arch_names(), "the network").required();
  p.option("--weights", o.weights, "CKPT", "safetensors or PyTorch .pth")
      .required()
      .must_exist(PathKind::kFile);
  p.option("--image", o.image, "IMG", "the frame").required().must_exist(PathKind::kFile);
  p.size("--input-size", o.width, o.height, "WxH", "network input")
      .required()
      .range(32, 8192)
      .multiple_of(32);
  p.option("--dump", o.dump, "OUT.safetensors", "where the outputs go").writes().required();
  p.option("--num-classes", o.num_classes, "C", "heatmap classes")
      .range(1, 1000)
      .default_text("the checkpoint's");
  p.option("--prev-image", o.prev_image, "IMG",
           "the previous frame, for DepthMOT's pose network (input cat[prev, cur])")
      .must_exist(PathKind::kFile)
      .no_default();
  p.flag("--letterbox", o.letterbox, "FairMOT's letterbox preprocessing instead of the plain resize");
  p.flag("--non-strict", o.strict, false,
         "load matching keys only (FairMOT's load_model) and report the rest");
  p.option("--threads", o.threads, "N", "OpenMP threads").range(1, 1024).default_text("all cores");
}

int infer(const Options& o) {
  using namespace depthmot;
  if (o.threads > 0) omp_set_num_threads(o.threads);
  std::string summary;
  depth::Model model = depth::load_model(o.arch, o.weights, o.num_classes, o.strict, &summary);
  std::fprintf(stderr, "%s\n", summary.c_str());
  model.module->eval();
  const core::Tensor x = pipeline::load_image(o.image, o.width, o.height, o.letterbox);
  const core::Tensor prev = o.prev_image.empty() || !model.depthmot
                                ? core::Tensor()
                                : pipeline::load_image(o.prev_image, o.width, o.height, o.letterbox);
  const std::map<std::string, core::Tensor> out = depth::raw_outputs(model, x, prev);
  core::io::save_safetensors(o.dump, out,
                             {{"arch", o.arch},
                              {"image", o.image},
                              {"input_size", std::to_string(o.width) + "x" + std::to_string(o.height)}});
  for (const auto& [name, t] : out)
    std::fprintf(stderr, "%-12s %s\n", name.c_str(), core::shape_str(t.sizes()).c_str());
  std::fprintf(stderr, "wrote %s\n", o.dump.c_str());
  return cli::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  depthmot::cli::Parser p(
      "depthmot-infer",
      "--arch {fairmot-dla34|depthmot-dla34} --weights CKPT --image IMG --input-size WxH --dump "
      "OUT.safetensors "
      "[options]",
      "Reads IMG with OpenCV (BGR -> RGB), resizes it to WxH (bilinear), divides by 255, runs the network in "
      "eval mode and writes its raw outputs as float32 NCHW tensors: hm (logits, before the sigmoid), wh, "
      "reg, "
      "id (when the network has it) and, for DepthMOT, disp_0 .. disp_3 (sigmoid disparities, disp_0 at the "
      "input size) and with --prev-image also axisangle, translation ([1, 2, 1, 3], after the x 0.01 scale) "
      "and "
      "transform ([1, 4, 4], previous camera -> current camera, invert = false).");
  declare(p, o);
  return depthmot::cli::run(argc, argv, p, [&] { return infer(o); });
}