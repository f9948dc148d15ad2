#include "depth/models.h"

#include <cstdio>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/io/pth.h"
#include "core/shape.h"
#include "depth/dla_depth.h"
#include "nn/dla.h"

namespace depthmot::depth {

std::vector<std::string> arch_names() {
  return {"fairmot-dla34", "depthmot-dla34"};
}

Model make_model(const std::string& arch, int64_t num_classes, int64_t reid_dim) {
  Model m;
  m.arch = arch;
  if (reid_dim < 0)
    throw std::invalid_argument("[make_model] expected an embedding dimension >= 0, got " +
                                std::to_string(reid_dim));
  if (arch == "fairmot-dla34") {
    nn::DLASegOptions o;
    if (num_classes > 0) o.heads[0].second = num_classes;
    if (reid_dim > 0) o.heads[2].second = reid_dim;  // hm, wh, id, reg
    auto net = std::make_shared<nn::DLASeg>(o);
    m.fairmot = net.get();
    m.module = net;
  } else if (arch == "depthmot-dla34") {
    depth::DLADepthOptions o;
    if (num_classes > 0) o.heads[0].second = num_classes;
    if (reid_dim > 0) o.heads.insert(o.heads.begin() + 2, {"id", reid_dim});  // FairMOT's order
    auto net = std::make_shared<depth::DLADepth>(o);
    m.depthmot = net.get();
    m.module = net;
  } else {
    std::string names;
    for (const auto& n : arch_names()) names += (names.empty() ? "" : ", ") + n;
    throw std::invalid_argument("[make_model] expected an architecture among " + names + ", got '" + arch +
                                "'");
  }
  return m;
}

std::vector<std::string> unused_prefixes(const std::string& arch) {
  if (arch == "depthmot-dla34") return {"base.fc.", "pose_encoder.encoder.fc."};
  return {"base.fc."};
}

namespace {

// The heatmap classes of a checkpoint: the rows of its last hm convolution, 0 without one.
int64_t classes_of(const std::map<std::string, core::Tensor>& tensors) {
  const auto it = tensors.find("hm.2.weight");
  return it == tensors.end() || it->second.dim() != 4 ? 0 : it->second.size(0);
}

// The embedding dimension of a checkpoint's ID head (id.2.weight rows), 0 without one.
int64_t reid_dim_of(const std::map<std::string, core::Tensor>& tensors) {
  const auto it = tensors.find("id.2.weight");
  return it == tensors.end() || it->second.dim() != 4 ? 0 : it->second.size(0);
}

std::string load_tensors(Model& model, const std::map<std::string, core::Tensor>& tensors,
                         const core::io::CheckpointInfo& info, const std::string& path, bool strict) {
  const nn::LoadReport report = model.module->load_state_dict(tensors, strict, unused_prefixes(model.arch));
  int64_t unused = 0;
  for (const auto& [key, t] : tensors)
    for (const auto& p : unused_prefixes(model.arch))
      if (key.compare(0, p.size(), p) == 0) ++unused;
  if (!strict && !report.ok())
    std::fprintf(stderr, "non-strict load of '%s' skipped:\n%s", path.c_str(), report.summary().c_str());
  std::string summary =
      "loaded " + std::to_string(report.loaded) + " tensors from " + path + " (" + info.format;
  if (!info.container.empty()) summary += ", " + info.container;
  if (info.had_module_prefix) summary += ", 'module.' stripped";
  summary += ")";
  if (unused) summary += "; " + std::to_string(unused) + " unused classifier tensors ignored";
  if (!info.skipped.empty())
    summary += "; " + std::to_string(info.skipped.size()) + " non-tensor entries ignored";
  return summary;
}

}  // namespace

std::string load_weights(Model& model, const std::string& path, bool strict) {
  core::io::CheckpointInfo info;
  return load_tensors(model, core::io::load_checkpoint(path, &info), info, path, strict);
}

Model load_model(const std::string& arch, const std::string& path, int64_t num_classes, bool strict,
                 std::string* summary) {
  core::io::CheckpointInfo info;
  const auto tensors = core::io::load_checkpoint(path, &info);
  Model model = make_model(arch, num_classes > 0 ? num_classes : classes_of(tensors), reid_dim_of(tensors));
  const std::string text = load_tensors(model, tensors, info, path, strict);
  if (summary) *summary = text;
  return model;
}

bool inspect_checkpoint(const std::string& path, const std::string& arch, int64_t num_classes,
                        std::FILE* out) {
  core::io::CheckpointInfo info;
  const auto tensors = core::io::load_checkpoint(path, &info);
  int64_t numel = 0;
  for (const auto& [name, t] : tensors) numel += t.numel();
  std::fprintf(out, "%s: %s, %zu tensors, %lld elements%s%s\n", path.c_str(), info.format.c_str(),
               tensors.size(), static_cast<long long>(numel),
               info.container.empty() ? "" : (", in '" + info.container + "'").c_str(),
               info.had_module_prefix ? ", 'module.' prefix stripped" : "");
  for (const auto& s : info.skipped) std::fprintf(out, "skipped non-tensor entry: %s\n", s.c_str());
  for (const auto& [name, t] : tensors)
    std::fprintf(out, "%-60s %-20s %s\n", name.c_str(), core::shape_str(t.sizes()).c_str(),
                 core::dtype_name(t.dtype()));
  if (arch.empty()) return true;

  Model model = make_model(arch, num_classes > 0 ? num_classes : classes_of(tensors), reid_dim_of(tensors));
  const nn::LoadReport report = model.module->load_state_dict(tensors, false, unused_prefixes(arch));
  std::fprintf(out, "\nagainst %s (%zu state_dict entries): %lld match\n", arch.c_str(),
               model.module->state_dict().size(), static_cast<long long>(report.loaded));
  for (const auto& [name, t] : tensors)
    for (const auto& p : unused_prefixes(arch))
      if (name.compare(0, p.size(), p) == 0)
        std::fprintf(out, "unused by %s: %s\n", arch.c_str(), name.c_str());
  if (report.ok()) {
    std::fprintf(out, "a strict load succeeds\n");
    return true;
  }
  std::fprintf(out, "%s", report.describe().c_str());
  return false;
}

std::map<std::string, core::Tensor> raw_outputs(Model& model, const core::Tensor& x,
                                                const core::Tensor& prev) {
  core::NoGradGuard no_grad;
  if (model.fairmot) return model.fairmot->forward_heads(x);
  DLADepthOutputs o = model.depthmot->forward_all(x);
  std::map<std::string, core::Tensor> out = o.heads;
  for (size_t s = 0; s < o.disps.size(); ++s) out["disp_" + std::to_string(s)] = o.disps[s];
  if (prev.defined()) {
    DLADepthPose pose = model.depthmot->forward_pose(prev, x, false);
    out["axisangle"] = pose.axisangle;
    out["translation"] = pose.translation;
    out["transform"] = pose.transform;
  }
  return out;
}

}  // namespace depthmot::depth
