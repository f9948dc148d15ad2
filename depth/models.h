#pragma once
// The architectures the command-line tools build by name, and checkpoint loading with FairMOT's
// conventions (strict by default; unused ImageNet classifier weights accepted and reported).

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
/// for DepthMOT); throws std::invalid_argument for an unknown name.
Model make_model(const std::string& arch, int64_t num_classes = 0);
/// Checkpoint keys that an architecture never uses but real checkpoints carry ("base.fc.", ...).
std::vector<std::string> unused_prefixes(const std::string& arch);

/// Loads the checkpoint at `path` (safetensors or PyTorch .pth, "module." stripped) into the model. Strict:
/// any missing, unexpected (other than unused_prefixes) or wrong-shape key throws std::runtime_error
/// listing them. Non-strict (FairMOT's load_model): loads what matches and prints what was skipped to
/// stderr. Returns a one-line summary ("loaded 404 tensors from X (zip, state_dict)").
std::string load_weights(Model& model, const std::string& path, bool strict = true);

}  // namespace depthmot::depth
