// Parser::check_outputs: no output of a run may destroy or change one of its inputs (cli.h, writes()).
#include <filesystem>
#include <system_error>

#include "apps/cli/cli.h"
#include "apps/cli/text.h"

namespace depthmot::cli {

namespace {

namespace fs = std::filesystem;
using detail::in_quotes;

// Absolute, normalised, symbolic links of the existing part resolved, no trailing separator.
fs::path resolved(const std::string& path) {
  std::error_code ec;
  fs::path p = fs::weakly_canonical(fs::absolute(path, ec), ec);
  if (ec) p = fs::absolute(path).lexically_normal();
  if (!p.has_filename() && p.has_parent_path() && p != p.root_path()) p = p.parent_path();
  return p;
}

// True when `path` is `dir` or lies below it.
bool within(const fs::path& path, const fs::path& dir) {
  auto p = path.begin();
  for (auto d = dir.begin(); d != dir.end(); ++d, ++p)
    if (p == path.end() || *p != *d) return false;
  return true;
}

bool same_file(const fs::path& a, const fs::path& b) {
  if (a == b) return true;
  std::error_code ec;
  return fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec);  // hard links too
}

struct Use {
  std::string option, value;
  fs::path path;
  PathKind kind;  // outputs: file or folder
};

}  // namespace

void Parser::check_outputs() const {
  std::vector<Use> inputs, outputs;
  for (const auto& o : options_) {
    if (!o->given_ || (!o->must_exist_ && !o->writes_) || o->updated_by_outputs_) continue;
    for (const std::string& v : o->binding_.load()) {
      if (v.empty()) continue;
      if (o->writes_)
        outputs.push_back({o->name_, v, resolved(v), o->writes_(v)});
      else
        inputs.push_back({o->name_, v, resolved(v), PathKind::kAny});
    }
  }
  for (size_t a = 0; a < outputs.size(); ++a) {
    const Use& out = outputs[a];
    const std::string what = out.option + " " + in_quotes(out.value);
    for (size_t b = 0; b < a; ++b)
      if (same_file(outputs[b].path, out.path) ||
          (out.kind == PathKind::kDirectory && within(outputs[b].path, out.path)) ||
          (outputs[b].kind == PathKind::kDirectory && within(out.path, outputs[b].path)))
        throw UsageError(what + " and " + outputs[b].option + " " + in_quotes(outputs[b].value) +
                         " are one path: one output would overwrite the other");
    for (const Use& in : inputs) {
      const std::string input = in.option + " " + in_quotes(in.value);
      std::error_code ec;
      if (same_file(out.path, in.path))
        throw UsageError(what + " is also " + input + ": writing it would destroy an input of this run");
      if (out.kind != PathKind::kDirectory) continue;
      if (fs::is_directory(in.path, ec) && within(out.path, in.path))
        throw UsageError(what + " lies inside the input folder " + input +
                         ": filling it would change an input of this run; choose a folder outside it");
      if (within(in.path, out.path))
        throw UsageError(what + " holds the input " + input +
                         ": filling that folder could overwrite it; choose another folder");
    }
  }
}

}  // namespace depthmot::cli
