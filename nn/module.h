#pragma once
// nn::Module: PyTorch's module tree. A module owns parameters, buffers and child modules, each in the
// order registered; names join with '.' into PyTorch's state_dict keys (children of Sequential /
// ModuleList are named "0", "1", ...), so checkpoints written by PyTorch load by name.
//
// state_dict order is PyTorch's: a module's own parameters, then its own buffers, then each child's
// entries in registration order (pre-order walk).

#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"

namespace depthmot::nn {

using core::Tensor;

/// Named tensors in state_dict order.
using NamedTensors = std::vector<std::pair<std::string, Tensor>>;

/// What load_state_dict found: keys the module has but the file lacks, keys the file has but the module
/// lacks, keys present in both with different shapes ("name: file [a, b] vs model [c, d]"), and keys
/// loaded.
struct LoadReport {
  std::vector<std::string> missing, unexpected, wrong_shape;
  int64_t loaded = 0;
  bool ok() const { return missing.empty() && unexpected.empty() && wrong_shape.empty(); }
  /// One line per problem, for messages.
  std::string describe() const;
  /// As describe(), but a list longer than `max_listed` is shown per top-level module, e.g.
  /// "  pose_encoder.* (122)": for the notice of a non-strict load, where whole modules start fresh.
  std::string summary(size_t max_listed = 8) const;
};

class Module {
 public:
  explicit Module(std::string type_name = "Module") : type_name_(std::move(type_name)) {}
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  const std::string& type_name() const { return type_name_; }

  /// The single-input forward of layers and Sequential; modules with other signatures define their own
  /// and keep this one, which throws std::logic_error naming the module type.
  virtual Tensor forward(const Tensor& x);

  /// Registers a parameter (requires_grad set) / a buffer and returns the handle (it shares the
  /// registered tensor: keep it as a member, update values in place with copy_). Names must be unique
  /// within the module and contain no '.'; std::invalid_argument otherwise.
  Tensor register_parameter(const std::string& name, Tensor value, bool requires_grad = true);
  Tensor register_buffer(const std::string& name, Tensor value);
  /// Registers a child and returns it.
  template <class M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> child) {
    add_child(name, child);
    return child;
  }

  /// Pre-order walks with dotted names (prefix "" at the root).
  NamedTensors named_parameters() const;
  NamedTensors named_buffers() const;
  std::vector<Tensor> parameters() const;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> named_children() const;
  std::vector<std::pair<std::string, const Module*>> named_modules() const;  // includes "" = this
  /// Parameters and buffers in PyTorch's state_dict order.
  NamedTensors state_dict() const;

  /// Copies tensors by name into the parameters / buffers (values copied in place, dtype converted when
  /// the file holds another floating dtype; the autograd graph is not recorded). strict: throws
  /// std::runtime_error listing missing / unexpected / wrong-shape keys and changes nothing; non-strict:
  /// loads what matches and returns the report. Keys in `ignore_prefixes` (e.g. "base.fc.") are never
  /// reported as unexpected.
  LoadReport load_state_dict(const std::map<std::string, Tensor>& tensors, bool strict = true,
                             const std::vector<std::string>& ignore_prefixes = {});

  /// Training mode for this module and every descendant (BatchNorm uses batch statistics in training).
  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const { return training_; }
  /// Resets .grad of every parameter.
  void zero_grad();
  /// Freezing: requires_grad of every parameter below this module.
  void set_requires_grad(bool on);

 protected:
  void add_child(const std::string& name, std::shared_ptr<Module> child);

 private:
  std::string type_name_;
  bool training_ = true;
  std::vector<std::pair<std::string, Tensor>> params_, buffers_;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> children_;
};

}  // namespace depthmot::nn
