#pragma once
// The architectures the command-line tools build by name, and checkpoint loading with FairMOT's
// conventions (strict by default; unused ImageNet classifier weights accepted and reported).

#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nn/module.h"

namespace depthmot::nn {
class DLASeg;
}
namespace depthmot::depth {
class DLADepth;
}

namespace depthmot::depth {

/// "fairmot-dla34" (FairMOT DLASeg: hm, wh, id 128, reg, with base.fc) or "depthmot-dla34" (DepthMOT
/// DLADepth: hm, wh, reg, depth decoder, pose network). Exactly one of fairmot / depthmot is set.
struct Model {
  std::string arch;
  std::shared_ptr<nn::Module> module;
  nn::DLASeg* fairmot = nullptr;
  depth::DLADepth* depthmot = nullptr;
};

/// The architecture names accepted by make_model.
std::vector<std::string> arch_names();
/// Builds `arch` with num_classes heatmap classes (<= 0: the architecture's default, 1 for FairMOT, 5
/// for DepthMOT) and an ID head of reid_dim channels (0: the architecture's default, FairMOT's 128 and
/// none for DepthMOT, which then gets FairMOT's head order hm, wh, id, reg); throws
/// std::invalid_argument for an unknown name or reid_dim < 0.
Model make_model(const std::string& arch, int64_t num_classes = 0, int64_t reid_dim = 0);
/// Checkpoint keys that an architecture never uses but real checkpoints carry ("base.fc.", ...).
std::vector<std::string> unused_prefixes(const std::string& arch);

/// Loads the checkpoint at `path` (safetensors or PyTorch .pth, "module." stripped) into the model. Strict:
/// any missing, unexpected (other than unused_prefixes) or wrong-shape key throws std::runtime_error
/// listing them. Non-strict (FairMOT's load_model): loads what matches and prints what was skipped to
/// stderr. Returns a one-line summary ("loaded 404 tensors from X (zip, state_dict)").
std::string load_weights(Model& model, const std::string& path, bool strict = true);

/// make_model + load_weights in one read of the checkpoint; num_classes <= 0 takes the heatmap classes
/// from the checkpoint (the rows of hm.2.weight; the architecture's default without one), and the ID
/// head's size from id.2.weight, so a model trained with any number of classes, with or without --reid,
/// loads with only its arch. `summary` (optional) receives
/// load_weights' summary line.
Model load_model(const std::string& arch, const std::string& path, int64_t num_classes = 0,
                 bool strict = true, std::string* summary = nullptr);

/// Every raw output of the network for input x [1, 3, H, W] (RGB / 255) under no_grad, by name: hm (logits,
/// before the sigmoid), wh, reg, id (when the network has it); DepthMOT also disp_0 .. disp_3 (sigmoid
/// disparities, disp_0 at the input size) and, when `prev` (the previous frame, same layout) is defined,
/// axisangle, translation ([1, 2, 1, 3], after the x 0.01 scale) and transform ([1, 4, 4], previous camera
/// -> current camera, invert = false).
std::map<std::string, core::Tensor> raw_outputs(Model& model, const core::Tensor& x,
                                                const core::Tensor& prev = core::Tensor());

/// depthmot-inspect's report on `out`: the checkpoint's format, its tensors (name, shape, dtype) and the
/// non-tensor entries skipped, and with a non-empty `arch` how its keys fit that architecture (matches,
/// unused classifier keys, missing / unexpected / wrong-shape keys; num_classes <= 0 takes the checkpoint's).
/// True when there is no arch or a strict load would succeed. Throws what load_checkpoint throws for an
/// unreadable file.
bool inspect_checkpoint(const std::string& path, const std::string& arch, int64_t num_classes,
                        std::FILE* out);

}  // namespace depthmot::depth
