#include "depth/models.h"

#include <cstdio>
#include <stdexcept>

#include "core/io/pth.h"
#include "depth/dla_depth.h"
#include "nn/dla.h"

namespace depthmot::depth {

std::vector<std::string> arch_names() {
  return {"fairmot-dla34", "depthmot-dla34"};
}

Model make_model(const std::string& arch, int64_t num_classes) {
  Model m;
  m.arch = arch;
  if (arch == "fairmot-dla34") {
    nn::DLASegOptions o;
    if (num_classes > 0) o.heads[0].second = num_classes;
    auto net = std::make_shared<nn::DLASeg>(o);
    m.fairmot = net.get();
    m.module = net;
  } else if (arch == "depthmot-dla34") {
    depth::DLADepthOptions o;
    if (num_classes > 0) o.heads[0].second = num_classes;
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

std::string load_weights(Model& model, const std::string& path, bool strict) {
  core::io::CheckpointInfo info;
  const auto tensors = core::io::load_checkpoint(path, &info);
  const nn::LoadReport report = model.module->load_state_dict(tensors, strict, unused_prefixes(model.arch));
  int64_t unused = 0;
  for (const auto& [key, t] : tensors)
    for (const auto& p : unused_prefixes(model.arch))
      if (key.compare(0, p.size(), p) == 0) ++unused;
  if (!strict && !report.ok())
    std::fprintf(stderr, "non-strict load of '%s' skipped:\n%s", path.c_str(), report.describe().c_str());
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

}  // namespace depthmot::depth
