#include "nn/module.h"

#include <algorithm>
#include <cstdint>
#include <sstream>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/shape.h"

namespace depthmot::nn {

namespace {

void check_name(const Module& m, const std::string& name, const char* what) {
  if (name.empty() || name.find('.') != std::string::npos)
    throw std::invalid_argument("[" + m.type_name() + "] " + what + " name '" + name +
                                "' must be non-empty and contain no '.'");
}

template <class List>
bool has(const List& list, const std::string& name) {
  for (const auto& [n, v] : list)
    if (n == name) return true;
  return false;
}

std::string join(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}

}  // namespace

Tensor Module::forward(const Tensor&) {
  throw std::logic_error("[" + type_name_ + "] has no single-input forward");
}

namespace {

void list_keys(std::ostringstream& s, const std::vector<std::string>& keys, const char* what,
               size_t max_listed) {
  if (keys.empty()) return;
  s << keys.size() << " " << what << ":";
  if (keys.size() <= max_listed) {
    for (const auto& k : keys) s << "\n  " << k;
  } else {  // per top-level module, in order of first appearance
    std::vector<std::pair<std::string, size_t>> groups;
    for (const auto& k : keys) {
      const std::string top = k.substr(0, k.find_first_of(".:"));
      auto it = std::find_if(groups.begin(), groups.end(), [&](const auto& g) { return g.first == top; });
      if (it == groups.end())
        groups.emplace_back(top, 1);
      else
        ++it->second;
    }
    for (const auto& [top, n] : groups) s << "\n  " << top << ".* (" << n << ")";
  }
  s << "\n";
}

}  // namespace

std::string LoadReport::describe() const {
  return summary(SIZE_MAX);
}

std::string LoadReport::summary(size_t max_listed) const {
  std::ostringstream s;
  list_keys(s, missing, "missing key(s)", max_listed);
  list_keys(s, unexpected, "unexpected key(s)", max_listed);
  list_keys(s, wrong_shape, "key(s) with the wrong shape", max_listed);
  return s.str();
}

Tensor Module::register_parameter(const std::string& name, Tensor value, bool requires_grad) {
  check_name(*this, name, "parameter");
  if (has(params_, name) || has(buffers_, name) || has(children_, name))
    throw std::invalid_argument("[" + type_name_ + "] '" + name + "' is already registered");
  if (value.defined()) value.set_requires_grad(requires_grad);
  params_.emplace_back(name, std::move(value));
  return params_.back().second;
}

Tensor Module::register_buffer(const std::string& name, Tensor value) {
  check_name(*this, name, "buffer");
  if (has(params_, name) || has(buffers_, name) || has(children_, name))
    throw std::invalid_argument("[" + type_name_ + "] '" + name + "' is already registered");
  buffers_.emplace_back(name, std::move(value));
  return buffers_.back().second;
}

void Module::add_child(const std::string& name, std::shared_ptr<Module> child) {
  check_name(*this, name, "module");
  if (!child) throw std::invalid_argument("[" + type_name_ + "] module '" + name + "' is null");
  if (has(params_, name) || has(buffers_, name) || has(children_, name))
    throw std::invalid_argument("[" + type_name_ + "] '" + name + "' is already registered");
  child->train(training_);
  children_.emplace_back(name, std::move(child));
}

std::vector<std::pair<std::string, const Module*>> Module::named_modules() const {
  std::vector<std::pair<std::string, const Module*>> out;
  // Explicit stack, pre-order (children pushed in reverse so they pop in order).
  std::vector<std::pair<std::string, const Module*>> stack{{"", this}};
  while (!stack.empty()) {
    auto [prefix, m] = stack.back();
    stack.pop_back();
    out.emplace_back(prefix, m);
    for (auto it = m->children_.rbegin(); it != m->children_.rend(); ++it)
      stack.emplace_back(join(prefix, it->first), it->second.get());
  }
  return out;
}

NamedTensors Module::named_parameters() const {
  NamedTensors out;
  for (const auto& [prefix, m] : named_modules())
    for (const auto& [name, t] : m->params_)
      if (t.defined()) out.emplace_back(join(prefix, name), t);
  return out;
}

NamedTensors Module::named_buffers() const {
  NamedTensors out;
  for (const auto& [prefix, m] : named_modules())
    for (const auto& [name, t] : m->buffers_)
      if (t.defined()) out.emplace_back(join(prefix, name), t);
  return out;
}

std::vector<Tensor> Module::parameters() const {
  std::vector<Tensor> out;
  for (auto& [name, t] : named_parameters()) out.push_back(t);
  return out;
}

std::vector<std::pair<std::string, std::shared_ptr<Module>>> Module::named_children() const {
  return children_;
}

NamedTensors Module::state_dict() const {
  NamedTensors out;
  for (const auto& [prefix, m] : named_modules()) {
    for (const auto& [name, t] : m->params_)
      if (t.defined()) out.emplace_back(join(prefix, name), t);
    for (const auto& [name, t] : m->buffers_)
      if (t.defined()) out.emplace_back(join(prefix, name), t);
  }
  return out;
}

LoadReport Module::load_state_dict(const std::map<std::string, Tensor>& tensors, bool strict,
                                   const std::vector<std::string>& ignore_prefixes) {
  LoadReport report;
  const NamedTensors own = state_dict();
  std::map<std::string, Tensor> mine(own.begin(), own.end());
  auto ignored = [&](const std::string& key) {
    for (const auto& p : ignore_prefixes)
      if (key.compare(0, p.size(), p) == 0) return true;
    return false;
  };
  std::vector<std::pair<Tensor, Tensor>> copies;  // (destination, source)
  for (const auto& [key, dst] : own) {
    auto it = tensors.find(key);
    if (it == tensors.end()) {
      report.missing.push_back(key);
      continue;
    }
    const Tensor& src = it->second;
    if (src.sizes() != dst.sizes()) {
      report.wrong_shape.push_back(key + ": file " + core::shape_str(src.sizes()) + " vs model " +
                                   core::shape_str(dst.sizes()));
      continue;
    }
    copies.emplace_back(dst, src);
  }
  for (const auto& [key, t] : tensors)
    if (!mine.count(key) && !ignored(key)) report.unexpected.push_back(key);
  if (strict && !report.ok())
    throw std::runtime_error("[load_state_dict] the checkpoint does not match the " + type_name_ + ":\n" +
                             report.describe());
  core::NoGradGuard no_grad;
  for (const auto& [dst, src] : copies) dst.copy_(src);
  report.loaded = int64_t(copies.size());
  return report;
}

void Module::train(bool on) {
  for (const auto& [prefix, m] : named_modules()) const_cast<Module*>(m)->training_ = on;
}

void Module::zero_grad() {
  for (const Tensor& p : parameters()) p.reset_grad();
}

void Module::set_requires_grad(bool on) {
  for (const auto& [prefix, m] : named_modules())
    for (auto& [name, t] : const_cast<Module*>(m)->params_)
      if (t.defined()) t.set_requires_grad(on);
}

}  // namespace depthmot::nn
