#pragma once
// Tensor: a cheap, shared handle over a strided view of a Storage.
//
// Layout: element (i0, ..., in) lives at data + (offset + sum_k ik * strides[k]) * dtype_size.
// Strides count elements. Views (view, permute, narrow, expand, ...) share storage and never copy;
// expanded dimensions have stride 0. Every op is differentiable when grad mode is on and an input
// requires grad: the result then carries a grad_fn node (see core/autograd/node.h).

#include <cstdint>
#include <functional>
#include <initializer_list>
#include <iosfwd>
#include <memory>
#include <vector>

#include "core/dtype.h"
#include "core/shape.h"
#include "core/storage.h"

namespace depthmot::core {

class Node;
class Tensor;

/// The shared state behind a Tensor handle.
struct TensorImpl {
  std::shared_ptr<Storage> storage;
  Shape sizes;
  Shape strides;
  int64_t offset = 0;
  DType dtype = DType::Float32;
  // Autograd.
  bool requires_grad = false;
  std::shared_ptr<TensorImpl> grad;      // accumulated gradient of a leaf
  std::shared_ptr<Node> grad_fn;         // node that produced this tensor (null for leaves)
  std::weak_ptr<Node> grad_accumulator;  // cached AccumulateGrad node of a leaf
  // A leaf's hooks, run by its AccumulateGrad node once a backward pass has added into its grad.
  std::vector<std::function<void(const Tensor&)>> post_accumulate_grad_hooks;
};

class Tensor {
 public:
  Tensor() = default;
  explicit Tensor(std::shared_ptr<TensorImpl> impl) : impl_(std::move(impl)) {}

  bool defined() const { return impl_ != nullptr; }
  const Shape& sizes() const { return impl_->sizes; }
  const Shape& strides() const { return impl_->strides; }
  int64_t size(int64_t dim) const;
  int64_t stride(int64_t dim) const;
  int64_t dim() const { return int64_t(impl_->sizes.size()); }
  int64_t numel() const { return shape_numel(impl_->sizes); }
  int64_t offset() const { return impl_->offset; }
  DType dtype() const { return impl_->dtype; }
  bool is_contiguous() const;
  const std::shared_ptr<Storage>& storage() const { return impl_->storage; }
  TensorImpl* impl() const { return impl_.get(); }
  const std::shared_ptr<TensorImpl>& impl_ptr() const { return impl_; }
  /// True when both handles refer to the same TensorImpl.
  bool is_same(const Tensor& other) const { return impl_ == other.impl_; }

  /// Pointer to element (0, ..., 0); checks that T matches the dtype.
  template <class T>
  T* data() const;
  void* raw_data() const;

  /// Element access (slow; for tests and small host-side logic). Values convert through double.
  double at(std::initializer_list<int64_t> index) const;
  void set(std::initializer_list<int64_t> index, double value) const;
  /// The single element of a one-element tensor.
  double item() const;
  /// All elements in row-major order, converted to T.
  template <class T>
  std::vector<T> to_vector() const;

  // Views (share storage; differentiable).
  Tensor view(const Shape& sizes) const;     // one size may be -1; requires compatible strides
  Tensor reshape(const Shape& sizes) const;  // a view when possible, else a contiguous copy
  Tensor flatten(int64_t start_dim = 0, int64_t end_dim = -1) const;
  Tensor permute(const std::vector<int64_t>& dims) const;
  Tensor transpose(int64_t dim0, int64_t dim1) const;
  Tensor t() const;  // transpose of a 2-D tensor
  Tensor narrow(int64_t dim, int64_t start, int64_t length) const;
  /// Python-style slice [start:end:step] of one dim (negative start/end count from the end, clamped).
  Tensor slice(int64_t dim, int64_t start, int64_t end, int64_t step = 1) const;
  Tensor select(int64_t dim, int64_t index) const;
  Tensor expand(const Shape& sizes) const;  // -1 keeps a size; new leading dims allowed
  Tensor expand_as(const Tensor& other) const { return expand(other.sizes()); }
  Tensor unsqueeze(int64_t dim) const;
  Tensor squeeze() const;
  Tensor squeeze(int64_t dim) const;

  /// This tensor if contiguous, else a contiguous copy (differentiable).
  Tensor contiguous() const;
  /// A contiguous copy with its own storage (differentiable).
  Tensor clone() const;
  /// Conversion to another dtype (differentiable between floating dtypes); returns *this if equal.
  Tensor to(DType dtype) const;

  // Autograd.
  bool requires_grad() const { return impl_->requires_grad; }
  /// Marks a leaf as requiring grad; throws for non-leaves and non-floating dtypes.
  Tensor& set_requires_grad(bool requires_grad = true);
  bool is_leaf() const { return impl_->grad_fn == nullptr; }
  const std::shared_ptr<Node>& grad_fn() const { return impl_->grad_fn; }
  Tensor grad() const { return Tensor(impl_->grad); }
  void set_grad(const Tensor& grad) const;
  /// Drops the accumulated gradient (PyTorch's zero_grad(set_to_none=True)).
  void reset_grad() const { impl_->grad.reset(); }
  /// Runs `hook(leaf)` each time a backward pass has accumulated into this leaf's grad: once per pass,
  /// after every path to the leaf has been summed (PyTorch's register_post_accumulate_grad_hook). Data
  /// parallelism starts a gradient's reduction from it while the rest of backward runs. Leaves that
  /// require grad only; the hook gets the leaf and must not hold a handle to it (a cycle).
  void register_post_accumulate_grad_hook(std::function<void(const Tensor&)> hook) const;
  void clear_post_accumulate_grad_hooks() const { impl_->post_accumulate_grad_hooks.clear(); }
  /// A tensor sharing storage, cut from the graph.
  Tensor detach() const;
  /// Backpropagates from this tensor. `grad` defaults to 1 for one-element tensors.
  void backward(const Tensor& grad = Tensor(), bool retain_graph = false) const;

  // In-place updates: no autograd; refused on tensors that require grad while grad mode is on.
  // Handles share state, so these are const like PyTorch's.
  const Tensor& fill_(double value) const;
  const Tensor& zero_() const { return fill_(0.0); }
  const Tensor& copy_(const Tensor& src) const;  // src broadcasts to this shape; dtypes may differ
  const Tensor& add_(const Tensor& other, double alpha = 1.0) const;
  const Tensor& mul_(double value) const;

 private:
  std::shared_ptr<TensorImpl> impl_;
};

std::ostream& operator<<(std::ostream& os, const Tensor& t);

// Creation. Shapes are row-major; new tensors are contiguous.
Tensor empty(const Shape& sizes, DType dtype = DType::Float32);
Tensor zeros(const Shape& sizes, DType dtype = DType::Float32);
Tensor ones(const Shape& sizes, DType dtype = DType::Float32);
Tensor full(const Shape& sizes, double value, DType dtype = DType::Float32);
Tensor scalar_tensor(double value, DType dtype = DType::Float32);  // 0-dim
Tensor empty_like(const Tensor& t);
Tensor zeros_like(const Tensor& t);
Tensor ones_like(const Tensor& t);
Tensor full_like(const Tensor& t, double value);
/// [start, end) with `step`; Int64 by default as in PyTorch for integer arguments.
Tensor arange(double start, double end, double step = 1.0, DType dtype = DType::Int64);
Tensor arange(int64_t end, DType dtype = DType::Int64);
/// Copies `values` into a new tensor of the given shape (default: 1-D; use scalar_tensor for 0-dim).
template <class T>
Tensor from_vector(const std::vector<T>& values, Shape sizes = {});
/// Wraps external memory without copying; the caller keeps it alive unless `deleter` frees it.
Tensor from_blob(void* data, const Shape& sizes, DType dtype, std::function<void(void*)> deleter = {});
Tensor from_blob(void* data, const Shape& sizes, const Shape& strides, DType dtype,
                 std::function<void(void*)> deleter = {});

class Generator;
/// Uniform [0, 1) and standard normal samples; `gen` defaults to the global generator.
Tensor rand(const Shape& sizes, DType dtype = DType::Float32, Generator* gen = nullptr);
Tensor randn(const Shape& sizes, DType dtype = DType::Float32, Generator* gen = nullptr);
/// Integers uniform in [low, high), Int64.
Tensor randint(int64_t low, int64_t high, const Shape& sizes, Generator* gen = nullptr);

}  // namespace depthmot::core
