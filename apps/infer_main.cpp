// depthmot-infer: one image through a FairMOT / DepthMOT network, every raw output dumped to safetensors.

#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <map>
#include <string>

#include "depth/models.h"
#include "apps/pipeline/preprocess.h"
#include "core/autograd/grad_mode.h"
#include "core/io/safetensors.h"
#include "depth/dla_depth.h"
#include "nn/dla.h"

namespace {

void usage(FILE* out) {
  std::fprintf(
      out,
      "usage: depthmot-infer --arch {fairmot-dla34|depthmot-dla34} --weights CKPT --image IMG\n"
      "                      --input-size WxH --dump OUT.safetensors [options]\n\n"
      "Reads IMG with OpenCV (BGR -> RGB), resizes it to WxH (bilinear), divides by 255, runs the network "
      "in\n"
      "eval mode and writes its raw outputs as float32 NCHW tensors: hm (logits, before the sigmoid), wh, "
      "reg,\n"
      "id (when the network has it) and, for DepthMOT, disp_0 .. disp_3 (sigmoid disparities, disp_0 at the\n"
      "input size) and with --prev-image also axisangle, translation ([1, 2, 1, 3], after the x 0.01 scale)\n"
      "and transform ([1, 4, 4], previous camera -> current camera, invert = false).\n\n"
      "options:\n"
      "  --num-classes C     heatmap classes (default 1 for fairmot-dla34, 5 for depthmot-dla34)\n"
      "  --prev-image IMG    the previous frame, for DepthMOT's pose network (input cat[prev, cur])\n"
      "  --letterbox         FairMOT's letterbox preprocessing instead of the plain resize\n"
      "  --non-strict        load matching keys only (FairMOT's load_model) and report the rest\n"
      "  --threads N         OpenMP threads (default: all cores)\n");
}

}  // namespace

int main(int argc, char** argv) {
  using namespace depthmot;
  std::string arch, weights, image, prev_image, dump, size;
  int64_t num_classes = 0;
  bool letterbox = false, strict = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    std::string v;
    if (a == "--help" || a == "-h") {
      usage(stdout);
      return 0;
    } else if (a == "--arch" && value(&arch)) {
    } else if (a == "--weights" && value(&weights)) {
    } else if (a == "--image" && value(&image)) {
    } else if (a == "--prev-image" && value(&prev_image)) {
    } else if (a == "--dump" && value(&dump)) {
    } else if (a == "--input-size" && value(&size)) {
    } else if (a == "--num-classes" && value(&v)) {
      num_classes = std::atoll(v.c_str());
    } else if (a == "--threads" && value(&v)) {
      omp_set_num_threads(std::atoi(v.c_str()));
    } else if (a == "--letterbox") {
      letterbox = true;
    } else if (a == "--non-strict") {
      strict = false;
    } else {
      std::fprintf(stderr, "depthmot-infer: unexpected argument '%s'\n\n", a.c_str());
      usage(stderr);
      return 2;
    }
  }
  int64_t width = 0, height = 0;
  if (arch.empty() || weights.empty() || image.empty() || dump.empty() ||
      !depthmot::pipeline::parse_size(size, &width, &height)) {
    std::fprintf(stderr,
                 "depthmot-infer: --arch, --weights, --image, --input-size WxH and --dump are required\n\n");
    usage(stderr);
    return 2;
  }
  try {
    depth::Model model = depth::make_model(arch, num_classes);
    std::fprintf(stderr, "%s\n", depth::load_weights(model, weights, strict).c_str());
    model.module->eval();
    core::NoGradGuard no_grad;
    const core::Tensor x = pipeline::load_image(image, width, height, letterbox);
    std::map<std::string, core::Tensor> out;
    if (model.fairmot) {
      out = model.fairmot->forward_heads(x);
    } else {
      depth::DLADepthOutputs o = model.depthmot->forward_all(x);
      out = o.heads;
      for (size_t s = 0; s < o.disps.size(); ++s) out["disp_" + std::to_string(s)] = o.disps[s];
      if (!prev_image.empty()) {
        const core::Tensor prev = pipeline::load_image(prev_image, width, height, letterbox);
        depth::DLADepthPose pose = model.depthmot->forward_pose(prev, x, false);
        out["axisangle"] = pose.axisangle;
        out["translation"] = pose.translation;
        out["transform"] = pose.transform;
      }
    }
    core::io::save_safetensors(dump, out, {{"arch", arch}, {"image", image}, {"input_size", size}});
    for (const auto& [name, t] : out)
      std::fprintf(stderr, "%-12s %s\n", name.c_str(), core::shape_str(t.sizes()).c_str());
    std::fprintf(stderr, "wrote %s\n", dump.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "depthmot-infer: %s\n", e.what());
    return 1;
  }
}
